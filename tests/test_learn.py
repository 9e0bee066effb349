"""The grasp network: shapes, labels, training that learns, files, resume, views, evaluation."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
import torch
import trimesh

from conftest import facing_walls
from grasptune.cli import main
from grasptune.errors import GrasptuneError
from grasptune.evaluation.statistics import wilson_interval
from grasptune.evaluation.trials import EvaluateConfig, evaluate_object
from grasptune.geometry.rotations import fibonacci_sphere
from grasptune.learn.data import GraspExamples, make_replay, replay_examples
from grasptune.learn.labels import BAD, GOOD, MID, class_scores, friction_classes, sim_classes
from grasptune.learn.model import (
    ModelConfig,
    build_model,
    count_parameters,
    load_model,
    resample_points,
    save_model,
)
from grasptune.learn.train import TrainConfig, evaluate_examples, fit, partial_path
from grasptune.learn.views import view_regions, visibility
from grasptune.plan.scoring import ForceClosureScorer, NetworkScorer

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

BOX = np.array([[-0.0089, -0.04, -0.009], [0.0089, 0.04, 0.009]])  # a Franka-like region box


def toy_examples(count: int, rng: np.random.Generator, points: int = 64) -> GraspExamples:
    """Good: two walls facing the pads (y = ±w/2); bad: one wall tilted 60° off the closing axis
    through the origin. Both with 1 mm noise, random widths."""
    half = rng.uniform(0.01, 0.03, count)
    u = rng.uniform(-1, 1, (count, points, 2)) * np.array([0.0089, 0.009])
    side = rng.choice([-1.0, 1.0], (count, points))
    good = np.stack([u[..., 0], side * half[:, None], u[..., 1]], axis=-1)
    s = rng.uniform(-0.03, 0.03, (count, points))
    bad = np.stack([u[..., 0] + 0.5 * s, 0.866 * s, u[..., 1]], axis=-1)
    labels = rng.integers(0, 2, count) * GOOD  # BAD or GOOD
    pts = np.where((labels == GOOD)[:, None, None], good, bad)
    pts = (pts + rng.normal(0, 0.001, pts.shape)).astype(np.float32)
    centroids = rng.normal(0, 0.03, (count, 3)).astype(np.float32)  # says nothing of the class
    return GraspExamples(
        pts, centroids, labels.astype(np.int64), np.zeros(count, np.int64), ["toy"]
    )


def centred_examples(count: int, rng: np.random.Generator, points: int = 64) -> GraspExamples:
    """One kind of region (two walls facing the pads) everywhere; good when the object's centroid
    is within 3 cm of the grasp, bad when it is 6-12 cm away (a grasp at a long object's end)."""
    pts = facing_walls(count, rng, points)
    labels = rng.integers(0, 2, count) * GOOD
    direction = rng.normal(size=(count, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    distance = np.where(labels == GOOD, rng.uniform(0, 0.03, count), rng.uniform(0.06, 0.12, count))
    centroids = (direction * distance[:, None]).astype(np.float32)
    return GraspExamples(
        pts, centroids, labels.astype(np.int64), np.zeros(count, np.int64), ["toy"]
    )


def test_model_maps_regions_to_class_logits_for_any_point_count():
    model = build_model(ModelConfig())
    model.eval()
    with torch.no_grad():
        assert model(torch.zeros(4, 750, 3), torch.zeros(4, 3)).shape == (4, 3)
        assert model(torch.zeros(2, 100, 3), torch.zeros(2, 3)).shape == (2, 3)
        with pytest.raises(GrasptuneError, match="centroid"):
            model(torch.zeros(2, 100, 3))
    assert count_parameters(model) < 500_000  # ships with the package (< 2 MB)
    plain = build_model(ModelConfig(centroid_input=False))  # PointNetGPD's input only
    plain.eval()
    with torch.no_grad():
        assert plain(torch.zeros(4, 750, 3)).shape == (4, 3)


@pytest.mark.slow
def test_the_centroid_input_tells_apart_regions_that_look_alike(tmp_path):
    rng = np.random.default_rng(3)
    train, val = centred_examples(1024, rng), centred_examples(256, rng)
    config = TrainConfig(epochs=4, learning_rate=3e-3, train_points=64, threads=1)
    accuracy = {}
    for with_centroid in (True, False):
        torch.manual_seed(0)
        model = build_model(ModelConfig(num_points=64, centroid_input=with_centroid))
        fit(model, train, {"val": val}, config, out=tmp_path / f"{with_centroid}.pt", key="k")
        accuracy[with_centroid] = evaluate_examples(model, val)["accuracy"]
    assert accuracy[True] > 0.9  # the centroid says which grasps are near the object's middle
    assert accuracy[False] < 0.65  # the regions alone cannot: about a coin toss


def test_max_pool_ignores_point_order_and_repeats():
    rng = np.random.default_rng(0)
    model = build_model(ModelConfig())
    model.eval()
    points = rng.normal(0, 0.01, (1, 50, 3)).astype(np.float32)
    shuffled = points[:, rng.permutation(50)]
    repeated = np.concatenate([points, points[:, :20]], axis=1)
    centroid = torch.zeros(1, 3)
    with torch.no_grad():
        a, b, c = (model(torch.from_numpy(p), centroid) for p in (points, shuffled, repeated))
    assert torch.allclose(a, b, atol=1e-6) and torch.allclose(a, c, atol=1e-6)


def test_pointnetgpd_friction_classes():
    mu = np.array([0.1, 0.5, 0.51, 1.19, 1.2, 2.0, np.inf, np.nan])
    assert friction_classes(mu).tolist() == [GOOD, GOOD, MID, MID, BAD, BAD, BAD, BAD]


def test_failed_trials_are_bad_and_unsimulated_keep_their_friction_class():
    from grasptune.learn.labels import DISTURBED_FAILURES, LOST_FAILURES
    from grasptune.types import FAILURE_REASONS

    code = {name: i for i, name in enumerate(FAILURE_REASONS)}
    # every failure is either lost or disturbed
    assert sorted(LOST_FAILURES + DISTURBED_FAILURES) == sorted(FAILURE_REASONS[1:])
    mu = np.array([0.3, 0.3, 0.3, 0.8, 0.3, 0.8, 1.5, 0.3])
    failure = [code[n] for n in ("held", "dropped", "escaped", "held", "pushed", "turned")]
    failure = np.array([*failure, code["held"], -1])  # ..., held at μ 1.5, not simulated
    assert sim_classes(mu, failure).tolist() == [GOOD, BAD, BAD, MID, GOOD, MID, BAD, GOOD]


def test_class_scores_rank_good_above_mid_above_bad():
    probabilities = np.eye(3)  # bad, mid, good
    assert class_scores(probabilities).tolist() == [0.0, 0.5, 1.0]


def test_training_lowers_the_loss_and_separates_a_toy_set(tmp_path):
    rng = np.random.default_rng(0)
    train, val = toy_examples(640, rng), toy_examples(200, rng)
    torch.manual_seed(0)
    model = build_model(ModelConfig(num_points=64))
    before = evaluate_examples(model, val)["loss"]
    history = fit(
        model,
        train,
        {"val": val},
        TrainConfig(epochs=3, learning_rate=3e-3, train_points=64, threads=1),
        out=tmp_path / "toy.pt",
        key="toy",
    )
    after = history[-1]["val"]
    assert after["loss"] < 0.5 * before
    assert after["accuracy"] > 0.9
    assert history[-1]["train_loss"] < history[0]["train_loss"]
    assert partial_path(tmp_path / "toy.pt").exists()  # the per-epoch checkpoint
    # each epoch records the rate it trained at (halved every decay_every epochs, 3 by default)
    assert [h["learning_rate"] for h in history] == [3e-3, 3e-3, 3e-3]


def test_interrupted_training_resumes_to_the_same_weights(tmp_path):
    rng = np.random.default_rng(1)
    train, val = toy_examples(256, rng), toy_examples(64, rng)
    config = TrainConfig(epochs=3, train_points=64, threads=1)

    def fresh():
        torch.manual_seed(0)
        return build_model(ModelConfig(num_points=64))

    whole = fresh()
    fit(whole, train, {"val": val}, config, out=tmp_path / "a.pt", key="k")

    def stop_after_first(record):
        if record["epoch"] == 1:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        fit(fresh(), train, {"val": val}, config, out=tmp_path / "b.pt", key="k",
            on_epoch=stop_after_first)  # fmt: skip
    resumed = fresh()
    history = fit(resumed, train, {"val": val}, config, out=tmp_path / "b.pt", key="k")
    assert [h.get("resumed", False) for h in history] == [True, False, False]
    for p, q in zip(whole.state_dict().values(), resumed.state_dict().values()):
        assert torch.allclose(p.float(), q.float(), atol=1e-6)


def test_the_thread_count_is_part_of_what_decides_a_model():
    """Float sums follow the thread count, and so do the weights: a checkpoint written with one
    count is not resumed with another, and a model file says which it was trained with."""
    from grasptune.learn.train import config_dict

    assert config_dict(TrainConfig(threads=1)) != config_dict(TrainConfig(threads=2))
    assert config_dict(TrainConfig())["threads"] == torch.get_num_threads()


def test_model_file_round_trip_and_bad_files(tmp_path):
    model = build_model(ModelConfig())
    model.eval()
    save_model(tmp_path / "m.pt", model, {"kind": "test"}, {"x": np.arange(3)})
    loaded = load_model(tmp_path / "m.pt")
    x, c = torch.randn(3, 750, 3) * 0.01, torch.randn(3, 3) * 0.05
    with torch.no_grad():
        assert torch.allclose(model(x, c), loaded.model(x, c))
    assert loaded.meta["kind"] == "test"
    # readable by others as any file the user writes (mkstemp alone would leave it 0600)
    umask = os.umask(0o022)
    try:
        save_model(tmp_path / "shared.pt", model, {})
    finally:
        os.umask(umask)
    assert (tmp_path / "shared.pt").stat().st_mode & 0o777 == 0o644
    assert not list(tmp_path.glob(".*.tmp"))
    # a file written before the centroid input existed: its config has no such keys
    plain = build_model(ModelConfig(centroid_input=False))
    plain.eval()
    save_model(tmp_path / "old.pt", plain, {})
    payload = torch.load(tmp_path / "old.pt", weights_only=False)
    for key in ("centroid_input", "centroid_width"):
        del payload["config"][key]
    torch.save(payload, tmp_path / "old.pt")
    old = load_model(tmp_path / "old.pt")
    assert not old.model.config.centroid_input
    with torch.no_grad():
        assert torch.allclose(plain(x), old.model(x))
    (tmp_path / "junk.pt").write_text("not a model")
    with pytest.raises(GrasptuneError, match="not a grasptune model"):
        load_model(tmp_path / "junk.pt")
    with pytest.raises(GrasptuneError, match="does not exist"):
        load_model(tmp_path / "missing.pt")


def test_arrays_kept_in_a_model_file_take_their_own_size_and_come_back_as_arrays(tmp_path):
    model = build_model(ModelConfig())
    points = np.random.default_rng(0).integers(0, 256, (1000, 256, 3), dtype=np.uint8)  # 768 kB
    extra = {"replay": {"points_u8": points, "names": ["a"]}, "x": [np.arange(3)]}
    save_model(tmp_path / "m.pt", model, {}, extra)
    weights = tmp_path / "w.pt"
    save_model(weights, model, {})
    assert (tmp_path / "m.pt").stat().st_size - weights.stat().st_size < 1.05 * points.nbytes
    loaded = load_model(tmp_path / "m.pt").extra
    assert isinstance(loaded["replay"]["points_u8"], np.ndarray)
    np.testing.assert_array_equal(loaded["replay"]["points_u8"], points)
    assert loaded["replay"]["names"] == ["a"] and isinstance(loaded["x"][0], np.ndarray)
    # a file written with the arrays pickled as arrays reads the same
    payload = torch.load(tmp_path / "m.pt", weights_only=False)
    payload["extra"]["replay"]["points_u8"] = points
    torch.save(payload, tmp_path / "old.pt")
    np.testing.assert_array_equal(
        load_model(tmp_path / "old.pt").extra["replay"]["points_u8"], points
    )


def test_replay_set_is_compact_and_close_to_the_original():
    from grasptune.learn.data import REPLAY_POINTS

    rng = np.random.default_rng(2)
    examples = toy_examples(300, rng)
    replay = make_replay(examples, 100, BOX, rng)
    assert replay["points_u8"].dtype == np.uint8 and len(replay["labels"]) == 100
    assert replay_examples(replay, 64, rng).points.shape == (100, 64, 3)
    # Every grasp kept (per_object >= count): the 64 originals come back first, each within
    # half an 8-bit step of the box (0.16 mm along the 80 mm closing axis) once clipped to it.
    whole = make_replay(examples, 300, BOX, rng)
    back = replay_examples(whole, REPLAY_POINTS, rng).points[:, :64]
    np.testing.assert_array_equal(whole["labels"], examples.labels)
    half_step = (BOX[1] - BOX[0]) / 255 / 2
    expected = np.clip(examples.points, BOX[0], BOX[1])
    assert np.all(np.abs(back - expected) <= half_step + 1e-7)


def test_replay_keeps_table_views_at_their_share_per_object():
    rng = np.random.default_rng(4)
    examples = toy_examples(600, rng)
    source = np.repeat([0, 1], 300)
    view = np.where(np.arange(600) % 3 == 0, np.arange(600) // 10, -1)  # a third are views'
    view[300:] = -1  # the second object has no table views
    examples = GraspExamples(examples.points, examples.centroids, examples.labels, source,
                             ["a", "b"], view=view)  # fmt: skip
    replay = make_replay(examples, 120, BOX, rng, view_share=0.5)
    first = replay["source"] == 0
    assert first.sum() == 120 and (~first).sum() == 120
    # a replayed example is found again by its centroid (all distinct)
    index = [np.flatnonzero((examples.centroids == c).all(axis=1))[0] for c in replay["centroids"]]
    from_views = examples.is_table_view()[index]
    assert from_views[first].sum() == 60 and from_views[~first].sum() == 0
    # fewer views than the share asks for: all of them, the rest from the others
    few = make_replay(examples, 290, BOX, rng, view_share=0.9)
    index = [np.flatnonzero((examples.centroids == c).all(axis=1))[0] for c in few["centroids"]]
    assert examples.is_table_view()[index][few["source"] == 0].sum() == 100


def test_resample_points_keeps_every_point_when_upsampling():
    rng = np.random.default_rng(3)
    points = rng.normal(size=(2, 10, 3))
    out = resample_points(points, 25, rng)
    assert out.shape == (2, 25, 3)
    np.testing.assert_allclose(out[:, :10], points.astype(np.float32))


def test_a_view_from_above_sees_only_the_top_of_a_box(rng):
    box = trimesh.creation.box((0.04, 0.06, 0.08))
    points, faces = trimesh.sample.sample_surface_even(box, 2000, seed=1)
    normals = box.face_normals[faces]
    seen = visibility(box, points, normals, np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]))
    assert np.all(points[seen[0], 2] > 0.04 - 1e-6) and seen[0].sum() > 50
    assert np.all(points[seen[1], 2] < -0.04 + 1e-6)


def test_a_single_view_never_shows_both_walls_a_grasp_closes_on(rng):
    box = trimesh.creation.box((0.04, 0.06, 0.08))
    # Approach along -x (palm at +x), closing across the 6 cm side (y), region at the centre: the
    # camera is on the palm's side, and no direction sees both y = +3 cm and y = -3 cm faces.
    pose = np.eye(4)
    pose[:3, :3] = np.array([[-1.0, 0, 0], [0, 1, 0], [0, 0, -1]])  # columns x, y, z
    poses = np.repeat(pose[None], 60, axis=0)
    regions = view_regions(box, poses, BOX, 200, rng)
    assert np.mean(regions.counts > 10) > 0.5  # views straight along x or z see no wall
    world_y = regions.points[..., 1]  # the grasp's y is the world's y here
    near_plus, near_minus = (world_y > 0.027).any(axis=1), (world_y < -0.027).any(axis=1)
    assert not np.any(near_plus & near_minus)
    assert np.any(near_plus) and np.any(near_minus)  # each wall seen from some view
    # The centroid input: the mean of what the view shows, here in the grasp frame, so back in the
    # box frame one point per view, on the camera's side of the box's centre.
    world = regions.centroids @ pose[:3, :3].T + pose[:3, 3]
    for v in np.unique(regions.view):
        mine = world[regions.view == v]
        np.testing.assert_allclose(mine, mine[:1].repeat(len(mine), 0), atol=1e-6)
        direction = fibonacci_sphere(32)[v]
        assert mine[0] @ direction > 0  # shifted towards the camera, which sees that side
        assert np.all(np.abs(mine[0]) < [0.02, 0.03, 0.04])  # inside the box


def test_wilson_interval_known_values():
    lo, hi = wilson_interval(0, 30)
    assert lo == 0.0 and hi == pytest.approx(0.1135, abs=1e-3)
    lo, hi = wilson_interval(15, 30)
    assert lo == pytest.approx(0.3315, abs=1e-3) and hi == pytest.approx(0.6685, abs=1e-3)
    assert wilson_interval(30, 30)[1] == 1.0  # exactly, as scipy's binomtest gives
    assert wilson_interval(0, 3)[0] == 0.0


@pytest.mark.slow
def test_grasping_a_box_succeeds_with_force_closure_ranking_and_fails_with_the_worst():
    # 4 x 5 x 10 cm: in every resting pose some side fits the 8 cm opening with room to spare
    box = trimesh.creation.box((0.04, 0.05, 0.10))
    results = evaluate_object(
        box,
        {"best": ForceClosureScorer(), "worst": ForceClosureScorer(worst=True)},
        EvaluateConfig(trials=8, seed=0),
        name="box",
    )
    assert results["best"]["successes"] >= 7
    assert results["worst"]["successes"] <= 2
    assert results["best"]["trials"] == 8 and len(results["best"]["records"]) == 8


@pytest.mark.slow
def test_train_finetune_evaluate_through_the_cli(box_and_can_datasets, tmp_path, capsys):
    box, can = box_and_can_datasets
    base = tmp_path / "base.pt"
    fast = ["--epochs", "1", "--scene-views", "2"]
    assert main(["train", str(can), "--out", str(base), *fast]) == 0
    assert main(["train", str(can), "--out", str(base), *fast]) == 2  # exists
    assert "--overwrite" in capsys.readouterr().err
    tuned = tmp_path / "box.pt"
    assert main(["finetune", str(box), "--base", str(base), "--out", str(tuned), *fast]) == 0
    meta = load_model(tuned).meta
    assert meta["kind"] == "finetuned" and meta["objects"] == ["box"]
    assert meta["parent_objects"] == ["can"]
    assert "replay_val" in meta["history"][0]
    assert not partial_path(tuned).exists()
    capsys.readouterr()
    mesh = tmp_path / "brick.obj"
    trimesh.creation.box((0.05, 0.07, 0.05)).export(mesh)
    args = ["evaluate", str(mesh), "--model", str(tuned), "--trials", "2", "--seed", "0"]
    assert main([*args, "--json"]) == 0
    table = json.loads(capsys.readouterr().out)
    assert table["model"] == str(tuned)
    entry = table["objects"]["brick"]
    assert entry["trials"] == 2 and 0 <= entry["successes"] <= 2
    assert entry["success_rate"] == entry["successes"] / 2
    lo, hi = entry["ci95"]
    assert 0 <= lo <= entry["success_rate"] <= hi <= 1


def test_cli_errors_are_clear(box_and_can_datasets, tmp_path, capsys):
    box, _ = box_and_can_datasets
    assert main(["train", str(box), "--out", str(tmp_path / "m.txt")]) == 2  # before any work
    assert "must end in .pt" in capsys.readouterr().err
    assert main(["train", str(box), "--out", str(tmp_path / "m.pt"), "--labels", "x"]) == 2
    assert "labels must be one of" in capsys.readouterr().err
    assert main(["train", str(box), "--out", str(tmp_path / "m.pt"), "--labels", "sim"]) == 2
    assert "no simulation results" in capsys.readouterr().err
    assert main(["finetune", str(box), "--out", str(tmp_path / "m.pt"), "--scene-views", "-1"]) == 2
    assert "--scene-views (scene_views) must be 0 or more" in capsys.readouterr().err
    mesh = tmp_path / "b.obj"
    trimesh.creation.box((0.05, 0.05, 0.05)).export(mesh)
    assert main(["evaluate", str(mesh), "--model", str(tmp_path / "none.pt")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["evaluate", str(mesh), "--scorer", "magic"]) == 2
    assert "--scorer must be one of" in capsys.readouterr().err
    assert main(["evaluate", str(mesh), "--scorer", "force-closure", "--model", "m.pt"]) == 2
    assert "--model applies to --scorer model" in capsys.readouterr().err
    assert main(["evaluate", str(mesh), "--units", "mm", "--trials", "1"]) == 2  # 0.09 mm
    assert "mm across" in capsys.readouterr().err
    # one object given twice (by path, or a copy) would leak its held-out grasps into training
    copy = tmp_path / "copy.h5"
    copy.write_bytes(box.read_bytes())
    for args in (["train", str(box), str(box)], ["finetune", str(box), str(copy)]):
        assert main([*args, "--out", str(tmp_path / "m.pt"), "--scene-views", "0"]) == 2
        assert "are the same dataset; give each object once" in capsys.readouterr().err
    # replaying another gripper's datasets
    rq = tmp_path / "rq.h5"
    assert main(["generate", str(mesh), "--out", str(rq), "--num-grasps", "30",
                 "--gripper", "robotiq_2f85"]) == 0  # fmt: skip
    capsys.readouterr()
    args = ["finetune", str(box), "--out", str(tmp_path / "m.pt"), "--replay", str(rq)]
    assert main([*args, "--scene-views", "0"]) == 2
    assert "--replay datasets were made for gripper 'robotiq_2f85'" in capsys.readouterr().err
    assert not (tmp_path / "m.pt").exists()


def test_a_replay_set_holds_an_object_once_after_fine_tuning_on_it_again():
    from grasptune.learn.stages import _merge_replay

    def replay(names, sources):
        n = len(sources)
        return {
            "points_u8": np.full((n, 4, 3), len(names), np.uint8),
            "centroids": np.zeros((n, 6), np.float32),
            "box": np.zeros((2, 3)),
            "labels": np.arange(n),
            "source": np.array(sources),
            "names": names,
        }

    merged = _merge_replay(replay(["a", "b", "c"], [0, 1, 1, 2]), replay(["b"], [0, 0, 0]))
    assert merged["names"] == ["a", "c", "b"]
    assert merged["source"].tolist() == [0, 1, 2, 2, 2]  # a, c, then the new b's three
    assert merged["labels"].tolist() == [0, 3, 0, 1, 2]


def test_network_scorer_equals_the_network_on_the_full_750_points():
    from grasptune.learn.model import predict_probabilities
    from grasptune.plan.candidates import Candidates

    rng = np.random.default_rng(4)
    torch.manual_seed(0)
    model = build_model(ModelConfig())
    model.eval()
    m = 300
    counts = rng.integers(18, 400, m)
    distinct = rng.normal(0, 0.01, (m, 750, 3)).astype(np.float32)
    # as closing_regions lays them out: n distinct points first, then repeats of them
    repeats = rng.integers(0, counts[:, None], (m, 750))
    index = np.where(np.arange(750) < counts[:, None], np.arange(750), repeats)
    points = np.take_along_axis(distinct, index[..., None], axis=1)
    centroids = rng.normal(0, 0.05, (m, 3)).astype(np.float32)
    candidates = Candidates(
        np.tile(np.eye(4), (m, 1, 1)), points, counts, np.zeros(m, int), np.zeros(m),
        np.zeros(m), np.zeros(m), np.ones(m), 0.08, centroids,
    )  # fmt: skip
    scores = NetworkScorer(model, group=64)(candidates, None)
    full = class_scores(predict_probabilities(model, points, centroids))
    np.testing.assert_allclose(scores, full, atol=1e-5)
    assert np.all((scores >= 0) & (scores <= 1))


def test_shipped_base_model_loads_if_present():
    from grasptune.learn.model import default_model_path

    path = default_model_path()
    if not Path(path).exists():
        pytest.skip("no shipped base model in this checkout")
    loaded = load_model(path)
    assert loaded.meta["kind"] == "base" and "replay" in loaded.extra
    # Weights about 1 MB; the replay 15 objects x 800 examples x 256 points x 3 bytes.
    assert path.stat().st_size < 12_000_000


def test_collision_negatives_all_collide_with_the_object(franka, rng):
    from grasptune.geometry.collision import collides_oracle
    from grasptune.learn.data import collision_negatives

    box = trimesh.creation.box((0.04, 0.06, 0.10))
    # Grasps closing across the 4 cm side at the box centre: collision-free.
    pose = np.eye(4)
    pose[:3, :3] = np.array([[0.0, 1, 0], [1, 0, 0], [0, 0, -1]])  # x along +y, y along +x
    pose[:3, 3] = [0.0, -0.01, 0.0]
    poses = np.repeat(pose[None], 50, axis=0)
    dense = trimesh.sample.sample_surface_even(box, 20000, seed=0)[0]
    boxes = franka.boxes().collision
    assert not collides_oracle(dense, poses[:1, :3, :3], poses[:1, :3, 3], boxes).any()
    negatives = collision_negatives(box, poses, franka, 30, rng)
    assert 10 <= len(negatives) <= 30
    assert collides_oracle(dense, negatives[:, :3, :3], negatives[:, :3, 3], boxes).all()


@pytest.mark.slow
def test_finetune_and_evaluate_default_to_the_shipped_model(box_and_can_datasets, tmp_path, capsys):
    from grasptune.learn.model import default_model_path

    if not default_model_path().exists():
        pytest.skip("no shipped base model in this checkout")
    box, _ = box_and_can_datasets
    out = tmp_path / "box.pt"
    assert (
        main(["finetune", str(box), "--out", str(out), "--epochs", "1", "--scene-views", "1"]) == 0
    )
    meta = load_model(out).meta
    assert Path(meta["parent"]["path"]) == default_model_path()
    assert "061_foam_brick" not in meta["parent_objects"]  # held out as a novel object
    capsys.readouterr()
    mesh = tmp_path / "brick.obj"
    trimesh.creation.box((0.05, 0.07, 0.05)).export(mesh)
    assert main(["evaluate", str(mesh), "--trials", "1", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["model"] == str(default_model_path())


def test_scene_examples_label_hidden_collisions_bad(franka, rng):
    from grasptune.learn.scenes import scene_examples

    brick = trimesh.creation.box((0.05, 0.075, 0.05))
    points, centroids, labels, info, views = scene_examples(
        brick, franka, 3, 128, rng, labels="force-closure", per_view=200
    )
    assert points.shape == (len(labels), 128, 3) and info["scene_candidates"] == len(labels)
    assert views.shape == labels.shape and set(views.tolist()) <= {0, 1, 2}
    assert centroids.shape == (len(labels), 6) and np.all(np.isfinite(centroids))
    # a hand's region lies between its pads; the seen brick's centroid is within its size
    assert np.all(np.linalg.norm(centroids[:, :3], axis=1) < 0.1)
    # then gravity in the grasp frame, a unit vector
    np.testing.assert_allclose(np.linalg.norm(centroids[:, 3:], axis=1), 1.0, atol=1e-5)
    hidden = info["scene_outcomes"]["hidden"]
    assert 0 < hidden < len(labels)  # some hands hit the hidden side
    assert np.sum(labels == BAD) >= hidden
    assert np.any(labels == GOOD)  # a box has force-closed, collision-free hands too


def test_datasets_of_two_grippers_cannot_train_one_model(box_and_can_datasets, tmp_path, capsys):
    box, _ = box_and_can_datasets
    mesh = tmp_path / "small.obj"
    trimesh.creation.box((0.03, 0.04, 0.06)).export(mesh)
    other = tmp_path / "small.h5"
    args = ["generate", str(mesh), "--out", str(other), "--gripper", "robotiq_2f85"]
    assert main([*args, "--num-grasps", "50"]) == 0
    capsys.readouterr()
    assert main(["train", str(box), str(other), "--out", str(tmp_path / "m.pt")]) == 2
    assert "different grippers" in capsys.readouterr().err


@pytest.mark.slow
def test_finetune_can_replay_given_datasets(box_and_can_datasets, tmp_path):
    box, can = box_and_can_datasets
    base = tmp_path / "base.pt"
    fast = ["--epochs", "1", "--scene-views", "0"]
    assert main(["train", str(can), "--out", str(base), *fast]) == 0
    out = tmp_path / "tuned.pt"
    args = ["finetune", str(box), "--base", str(base), "--out", str(out), "--replay", str(can)]
    assert main([*args, *fast]) == 0
    history = load_model(out).meta["history"]
    assert history[0]["replay_val"]["loss"] > 0


def test_interrupted_training_command_exits_130_and_says_a_rerun_continues(
    box_and_can_datasets, tmp_path, capsys, monkeypatch
):
    import grasptune.learn.stages as stages

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(stages, "fit", interrupted)
    box, _ = box_and_can_datasets
    out = tmp_path / "m.pt"
    assert main(["train", str(box), "--out", str(out), "--scene-views", "0"]) == 130
    assert "re-run continues" in capsys.readouterr().err
    assert not out.exists()


def test_gravity_torque_is_about_the_closing_axis_only():
    from grasptune.learn.scenes import gravity_torque

    pose = np.eye(4)  # approach along world x, closing along world y
    closing = pose[:3, 1]
    side = np.array([1.0, 0.0, 0.0])  # horizontal and across the closing axis
    poses = pose[None]
    # 10 cm off the closing axis, horizontally: the weight turns the object about it
    assert gravity_torque(poses, 0.1 * side, 1.0)[0] == pytest.approx(0.981)
    # along the closing axis, or straight below the grasp: no torque about it
    assert gravity_torque(poses, 0.1 * closing, 1.0)[0] == pytest.approx(0.0, abs=1e-12)
    assert gravity_torque(poses, np.array([0.0, 0.0, -0.1]), 1.0)[0] == pytest.approx(
        0.0, abs=1e-12
    )
    # one centre per grasp gives each grasp's torque
    centres = np.stack([0.1 * side, 0.1 * closing])
    np.testing.assert_allclose(
        gravity_torque(np.stack([pose, pose]), centres, 1.0), [0.981, 0.0], atol=1e-12
    )


def test_view_groups_are_the_views_with_two_labels():
    from grasptune.learn.train import view_groups

    labels = np.array([GOOD, BAD, GOOD, GOOD, BAD, BAD, GOOD])
    examples = GraspExamples(
        np.zeros((7, 4, 3), np.float32), np.zeros((7, 3), np.float32), labels,
        np.array([0, 0, 0, 0, 1, 1, 1]), ["a", "b"],
        view=np.array([0, 0, 1, -1, 0, 0, 1]),
    )  # fmt: skip
    groups = [g.tolist() for g in view_groups(examples)]
    # (a, view 0) has GOOD and BAD; (a, view 1) and (b, view 1) one label; (b, view 0) only BAD.
    assert groups == [[0, 1]]


@pytest.mark.slow
def test_the_ranking_loss_orders_candidates_within_their_views(tmp_path):
    """Regions that look alike, told apart by the centroid: with the within-view ranking loss
    the held candidate of each view scores above the dropped ones of the same view."""
    from grasptune.learn.model import predict_probabilities
    from grasptune.learn.train import view_groups

    rng = np.random.default_rng(5)
    train, val = centred_examples(768, rng), centred_examples(256, rng)
    train = GraspExamples(
        train.points, train.centroids, train.labels, train.source, train.names,
        view=np.arange(len(train)) // 8,
    )  # fmt: skip
    val = GraspExamples(
        val.points, val.centroids, val.labels, val.source, val.names,
        view=np.arange(len(val)) // 8,
    )  # fmt: skip
    config = TrainConfig(epochs=4, learning_rate=3e-3, train_points=64, threads=1, rank_weight=1.0)
    torch.manual_seed(0)
    model = build_model(ModelConfig(num_points=64))
    history = fit(model, train, {"val": val}, config, out=tmp_path / "r.pt", key="k", views=train)
    assert all(np.isfinite(h["rank_loss"]) for h in history)
    scores = class_scores(predict_probabilities(model, val.points, val.centroids))
    right = [
        (scores[g][val.labels[g] == GOOD][:, None] > scores[g][val.labels[g] == BAD][None]).mean()
        for g in view_groups(val)
    ]
    assert np.mean(right) > 0.85


def test_ranking_steps_raise_the_better_candidates_of_a_view():
    """The loss's sign: a few steps on one view's candidates move the better ones' scores
    above the worse ones' (random regions, so only the ranking loss can do it)."""
    from grasptune.learn.model import predict_probabilities
    from grasptune.learn.train import _ranking_pass

    rng = np.random.default_rng(2)
    points = rng.normal(0, 0.01, (8, 64, 3)).astype(np.float32)
    labels = np.array([GOOD, BAD, BAD, GOOD, BAD, MID, BAD, GOOD])
    views = GraspExamples(
        points, np.zeros((8, 3), np.float32), labels, np.zeros(8, np.int64), ["x"],
        view=np.zeros(8, np.int64),
    )  # fmt: skip
    torch.manual_seed(0)
    model = build_model(ModelConfig(num_points=64))
    optimiser = torch.optim.Adam(model.parameters(), lr=1e-2)

    def gap() -> float:
        scores = class_scores(predict_probabilities(model, points, views.centroids))
        return float(scores[labels == GOOD].min() - scores[labels == BAD].max())

    before = gap()
    losses = [_ranking_pass(model, views, 1.0, optimiser, rng) for _ in range(40)]
    assert losses[-1] < losses[0]
    assert gap() > max(before, 0.0)


def test_replay_distillation_keeps_the_starting_models_predictions(tmp_path):
    """Replayed regions whose stored labels are noise, and new data that contradicts what the
    model knew: trained on the replay's labels the model forgets the old task; with
    ``replay_distill`` 1 the targets are its own starting predictions, so it keeps most of it
    (and the labels do not enter at all)."""
    import copy

    from grasptune.learn.model import predict_probabilities

    rng = np.random.default_rng(11)
    torch.manual_seed(0)
    parent = build_model(ModelConfig(num_points=64))
    known = toy_examples(512, rng)
    fit(parent, known, {}, TrainConfig(epochs=3, learning_rate=3e-3, train_points=64,
        threads=1), out=tmp_path / "p.pt", key="p")  # fmt: skip
    replay = toy_examples(256, rng)
    noisy = GraspExamples(replay.points, replay.centroids, rng.permutation(replay.labels),
                          replay.source, replay.names)  # fmt: skip
    new = centred_examples(256, rng)
    before = predict_probabilities(parent, replay.points, replay.centroids)

    def tuned(distill: float, replay_set: GraspExamples, name: str):
        model = copy.deepcopy(parent)
        config = TrainConfig(epochs=2, learning_rate=3e-3, train_points=64, threads=1,
                             replay_distill=distill)  # fmt: skip
        fit(model, new, {}, config, out=tmp_path / f"{name}.pt", key=name, replay=replay_set)
        return model, predict_probabilities(model, replay.points, replay.centroids)

    def drift(after: np.ndarray) -> float:
        return float(np.mean(np.sum(before * np.log(before / np.maximum(after, 1e-9)), axis=1)))

    labelled_model, labelled = tuned(0.0, noisy, "labels")
    distilled_model, distilled = tuned(1.0, noisy, "distil")
    _, clean_labels = tuned(1.0, replay, "clean")
    assert drift(distilled) < 0.5 * drift(labelled)
    np.testing.assert_allclose(distilled, clean_labels, atol=1e-5)  # labels unused at 1
    val = toy_examples(256, rng)
    kept = evaluate_examples(distilled_model, val)["accuracy"]  # measured 0.82 (parent: 1.0)
    assert kept > evaluate_examples(labelled_model, val)["accuracy"] + 0.2  # 0.52: forgotten
    with pytest.raises(GrasptuneError, match="replay_distill"):
        TrainConfig(replay_distill=1.5)


@pytest.mark.slow
def test_remake_replay_keeps_the_weights_and_draws_views_and_grasps(box_and_can_datasets, tmp_path):
    from grasptune.learn.stages import DataOptions, remake_replay

    box, can = box_and_can_datasets
    base = tmp_path / "base.pt"
    assert main(["train", str(can), "--out", str(base), "--epochs", "1", "--scene-views", "0"]) == 0
    before = load_model(base)
    data = DataOptions(labels="friction", scene_views=2, scene_labels="force-closure")
    out = tmp_path / "remade.pt"
    result = remake_replay(base, [can], out, data, per_object=60)
    after = load_model(out)
    for name, tensor in before.model.state_dict().items():
        assert torch.equal(tensor, after.model.state_dict()[name])
    replay = after.extra["replay"]
    assert len(replay["labels"]) == 60 and replay["names"] == ["can"]
    assert result.meta["replay"]["per_object"] == 60
    with pytest.raises(GrasptuneError, match="not trained on box"):
        remake_replay(base, [box], tmp_path / "other.pt", data)


def test_auto_labels_say_which_datasets_are_labelled_by_force_closure(box_and_can_datasets, capsys):
    from grasptune.learn.commands import _note_label_sources

    box, can = box_and_can_datasets
    _note_label_sources([box, can], "auto")
    err = " ".join(capsys.readouterr().err.split())  # the console wraps long lines
    assert "hold no simulation results: labelled by force closure" in err and "box.h5" in err
    _note_label_sources([box], "friction")
    assert capsys.readouterr().err == ""
