"""The network's gravity input: added at zero weight, it learns what the centroid alone cannot."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from conftest import facing_walls
from grasptune.learn.data import GraspExamples, replay_examples
from grasptune.learn.labels import BAD, GOOD
from grasptune.learn.model import (
    ModelConfig,
    add_gravity_input,
    build_model,
    with_context_width,
)
from grasptune.learn.train import TrainConfig, evaluate_examples, fit
from grasptune.plan.scoring import gravity_in_grasp_frames

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


def hanging_or_levered(count: int, rng: np.random.Generator, points: int = 64) -> GraspExamples:
    """The same two walls between the pads and the same centroid, 6 cm along the approach, in
    every example; the hand comes from above (gravity along the approach: the object hangs
    below the pads, good) or from the side (gravity across it: the weight levers the object
    about the closing axis, bad)."""
    pts = facing_walls(count, rng, points)
    labels = rng.integers(0, 2, count) * GOOD
    centroid = np.array([0.06, 0.0, 0.0]) + rng.normal(0, 0.003, (count, 3))
    gravity = np.where((labels == GOOD)[:, None], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0])
    context = np.concatenate([centroid, gravity], axis=1).astype(np.float32)
    return GraspExamples(pts, context, labels.astype(np.int64), np.zeros(count, np.int64), ["toy"])


def test_gravity_is_the_world_down_direction_in_each_grasp_frame():
    # a hand from above: approach (grasp x) down the world z, closing along world y
    from_above = np.eye(4)
    from_above[:3, :3] = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
    from_side = np.eye(4)  # approach along world x, closing along world y, z up
    gravity = gravity_in_grasp_frames(np.stack([from_above, from_side]))
    np.testing.assert_allclose(gravity, [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0]], atol=1e-12)


def test_an_added_gravity_input_changes_no_score_until_trained(rng):
    model = build_model(ModelConfig())
    model.eval()
    grown = add_gravity_input(model)
    assert grown.config.gravity_input and not model.config.gravity_input
    grown.eval()
    points = torch.from_numpy(rng.normal(0, 0.01, (8, 100, 3)).astype(np.float32))
    context = torch.from_numpy(rng.normal(0, 0.03, (8, 6)).astype(np.float32))
    with torch.no_grad():
        torch.testing.assert_close(grown(points, context), model(points, context[:, :3]))
    assert add_gravity_input(grown) is grown
    with pytest.raises(Exception, match="centroid input"):
        add_gravity_input(build_model(ModelConfig(centroid_input=False)))


def test_only_a_model_with_gravity_tells_a_hanging_grasp_from_a_levered_one(rng, tmp_path):
    train, val = hanging_or_levered(1024, rng), hanging_or_levered(256, rng)
    config = TrainConfig(epochs=4, learning_rate=3e-3, batch_size=64, seed=0, train_points=64)
    accuracy = {}
    for gravity in (False, True):
        torch.manual_seed(0)
        model = build_model(ModelConfig(num_points=64, gravity_input=gravity))
        fit(model, train, {}, config, out=Path(tmp_path / f"g{gravity}.pt"), key=str(gravity))
        accuracy[gravity] = evaluate_examples(model, val)["accuracy"]
    assert accuracy[True] > 0.9  # measured 1.0
    assert accuracy[False] < 0.7  # the same points and centroid: a coin toss (measured 0.46)
    assert set(np.unique(train.labels)) == {BAD, GOOD}


def test_contexts_without_gravity_read_as_zero_gravity(rng):
    padded = with_context_width(np.ones((4, 3), np.float32))
    assert padded.shape == (4, 6) and np.all(padded[:, 3:] == 0) and np.all(padded[:, :3] == 1)
    replay = {  # a replay set written before gravity was kept: centroids only
        "points_u8": np.zeros((4, 16, 3), np.uint8),
        "centroids": np.ones((4, 3), np.float32),
        "box": np.array([[-0.01, -0.04, -0.01], [0.01, 0.04, 0.01]], np.float32),
        "labels": np.zeros(4, np.int64),
        "source": np.zeros(4, np.int64),
        "names": ["old"],
    }
    assert replay_examples(replay, 16, rng).centroids.shape == (4, 6)
