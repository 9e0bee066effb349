"""Issue 13: the evaluation's ceiling, perturbed physics, real masses and executed labels."""

from __future__ import annotations

import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import trimesh

from grasptune.evaluation.statistics import mcnemar_exact, paired_comparison, pooled_comparison
from grasptune.evaluation.trials import EvaluateConfig, evaluate_object
from grasptune.gripper import load_gripper
from grasptune.learn.labels import BAD, GOOD
from grasptune.learn.variation import NOMINAL_DRAW, PERTURBED, TRAINING, evaluation_draw
from grasptune.plan.scoring import ForceClosureScorer
from grasptune.sim.tabletop import TabletopSim

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

FRANKA = load_gripper("franka")


def top_down(origin, closing=(1.0, 0.0, 0.0)) -> np.ndarray:
    """(4, 4) world grasp pose approaching along world −z, closing along ``closing``."""
    x = np.array([0.0, 0.0, -1.0])
    y = np.asarray(closing, float)
    pose = np.eye(4)
    pose[:3, :3] = np.column_stack([x, y, np.cross(x, y)])
    pose[:3, 3] = origin
    return pose


@pytest.fixture(scope="module")
def brick():
    mesh = trimesh.creation.box((0.05, 0.065, 0.05))
    mesh.metadata["mass"] = 0.2
    return mesh


@pytest.fixture(scope="module")
def brick_trials(brick):
    """The same three trials with no further candidates and with four, perturbed physics."""
    scorers = {"fc": ForceClosureScorer(), "worst": ForceClosureScorer(worst=True)}
    config = EvaluateConfig(trials=3, seed=5, physics="perturbed")
    without = evaluate_object(brick, scorers, config)
    with_k = evaluate_object(brick, scorers, replace(config, ceiling=4))
    return without, with_k


def test_ceiling_equals_success_without_further_candidates(brick_trials):
    without, _ = brick_trials
    for summary in without.values():
        assert summary["ceiling_trials"] == summary["successes"]
        assert summary["ranking_gap"] == 0
        assert summary["no_success"] == summary["trials"] - summary["successes"]


def test_ceiling_is_at_least_success_and_the_pick_does_not_change(brick_trials):
    without, with_k = brick_trials
    for name, summary in with_k.items():
        assert summary["ceiling_trials"] >= summary["successes"]
        assert summary["ranking_gap"] == summary["ceiling_trials"] - summary["successes"]
        assert summary["no_success"] == summary["trials"] - summary["ceiling_trials"]
        for a, b in zip(without[name]["records"], summary["records"]):
            # the pick's outcome does not depend on what else its batch executed
            assert (a["pick"], a["success"], a["reason"]) == (b["pick"], b["success"], b["reason"])
            assert b["any_success"] >= b["success"]
            assert b["executed"] <= 1 + 4


def test_every_trial_records_how_wide_the_brick_lay(brick_trials):
    """The 50 x 65 x 50 mm brick rests 50 mm wide in any pose, within the hand's 80 mm."""
    _, with_k = brick_trials
    for summary in with_k.values():
        for r in summary["records"]:
            assert abs(r["span_at_centre"] - 0.05) < 1e-3 and not r["wider_than_opening"]
        assert summary["wider_than_opening"]["trials"] == 0
        assert summary["within_opening"]["successes"] == summary["successes"]
        assert summary["within_opening"]["ranking_gap"] == summary["ranking_gap"]


def test_the_worst_ranking_leaves_a_gap_the_reference_closes(brick_trials):
    _, with_k = brick_trials
    fc, worst = with_k["fc"], with_k["worst"]
    assert fc["successes"] == fc["trials"]  # a brick on a table: the best force closure holds
    assert worst["ranking_gap"] >= 1  # the worst pick fails where a better candidate held


def test_perturbed_physics_is_seeded_and_paired(brick_trials):
    _, with_k = brick_trials
    fc, worst = with_k["fc"]["records"], with_k["worst"]["records"]
    for a, b in zip(fc, worst):
        assert a["physics"] == b["physics"]  # both models meet the same physics per trial
    for a, b in zip(fc, worst):
        assert a["camera"] == b["camera"]  # and the same camera
        # the camera drawn from the perturbed ranges, as the record says it
        assert PERTURBED.distance[0] - 1e-9 <= a["camera"]["distance"] <= PERTURBED.distance[1]
        lo, hi = PERTURBED.elevation_deg
        assert lo - 1e-6 <= a["camera"]["elevation_deg"] <= hi + 1e-6
    frictions = [r["physics"]["friction"] for r in fc]
    assert len(set(frictions)) == len(frictions)
    assert evaluation_draw("perturbed", 5, 1) == evaluation_draw("perturbed", 5, 1)
    assert evaluation_draw("perturbed", 5, 1) != evaluation_draw("perturbed", 6, 1)
    assert evaluation_draw("nominal", 5, 1) is NOMINAL_DRAW
    draws = [PERTURBED.draw(np.random.default_rng(i)) for i in range(200)]
    friction = np.array([d.physics.friction for d in draws])
    assert PERTURBED.friction[0] <= friction.min() and friction.max() <= PERTURBED.friction[1]
    # the evaluation reaches frictions the training's views never draw
    assert (friction < TRAINING.friction[0]).any() and (friction > TRAINING.friction[1]).any()
    offsets = np.array([np.linalg.norm(d.aim_offset) for d in draws])
    assert offsets.max() <= PERTURBED.aim_offset + 1e-12


def test_mcnemar_exact_and_the_regression_rule():
    assert mcnemar_exact(8, 1) == pytest.approx(2 * 10 / 512)
    assert mcnemar_exact(0, 0) == 1.0
    before = [{"trial": t, "success": t < 50} for t in range(100)]
    after = [{"trial": t, "success": t < 40} for t in range(100)]
    paired = paired_comparison(before, after)
    assert (paired["gains"], paired["losses"]) == (0, 10)
    assert paired["regression"] and paired["p_value"] < 0.01
    same = paired_comparison(before, before)
    assert not same["regression"] and same["p_value"] == 1.0
    # pooled over objects: the summed gains and losses, tested once
    better = paired_comparison(after, before)
    pooled = pooled_comparison([paired, same, better])
    assert (pooled["trials"], pooled["gains"], pooled["losses"]) == (300, 10, 10)
    assert pooled["p_value"] == 1.0
    assert pooled_comparison([paired])["p_value"] == paired["p_value"]


def test_executed_pick_labels_on_a_box(brick):
    sim = TabletopSim(brick, FRANKA, mass=0.2)
    rest = sim.settle(np.eye(4) + _lift(0.025))
    top = rest[2, 3] + 0.025
    half_pad = FRANKA.pad_length / 2
    centred = top_down([rest[0, 3], rest[1, 3], top - half_pad - 0.005])
    through_table = top_down([rest[0, 3] - 0.12, rest[1, 3], 0.0], closing=(0.0, 1.0, 0.0))
    beside = top_down([rest[0, 3] + 0.12, rest[1, 3], 0.03])
    outcomes = sim.execute_many(rest, np.stack([centred, through_table, beside]))
    assert outcomes[0].reason == "held", outcomes[0]
    assert outcomes[1].reason == "blocked" and outcomes[1].blocked_by == "table_grasp"
    assert outcomes[2].reason == "missed"
    # a batch of one gives the same outcomes
    assert [sim.execute(rest, p) for p in (centred, through_table, beside)] == outcomes


def _lift(height: float) -> np.ndarray:
    offset = np.zeros((4, 4))
    offset[2, 3] = height
    return offset


def test_executed_scene_labels_on_a_box(brick, rng):
    from grasptune.learn.scenes import scene_examples

    _, _, labels, info, views = scene_examples(brick, FRANKA, 2, 64, rng)
    assert len(views) == len(labels) and set(views.tolist()) <= {0, 1}
    assert set(np.unique(labels)) <= {BAD, GOOD}
    outcomes = info["scene_outcomes"]
    executed = sum(v for k, v in outcomes.items() if k != "decomposition")
    assert executed == len(labels) == info["scene_candidates"]
    assert np.sum(labels == GOOD) == outcomes.get("held", 0) > 0
    assert info["scene_mass"] == pytest.approx(0.2)  # the mesh's mass, not a density


def test_scene_draws_label_each_candidate_once_per_physics_draw(brick):
    from grasptune.learn.scenes import scene_examples

    def examples(draws):
        return scene_examples(
            brick, FRANKA, 1, 64, np.random.default_rng(3), per_view=16, draws=draws
        )

    points_1, contexts_1, labels_1, info_1, _ = examples(1)
    points_3, contexts_3, labels_3, info_3, views_3 = examples(3)
    n = len(labels_1)
    assert n > 0 and info_3["scene_draws"] == 3 and info_1["scene_draws"] == 1
    assert len(labels_3) == 3 * n == info_3["scene_candidates"]  # no decomposition artefacts
    assert set(views_3.tolist()) == {0}
    # the first draw is the one draws=1 makes: the same candidates, regions and outcomes
    np.testing.assert_array_equal(points_3[:n], points_1)
    np.testing.assert_array_equal(contexts_3[:n], contexts_1)
    np.testing.assert_array_equal(labels_3[:n], labels_1)
    # every draw labels the same regions
    for k in (1, 2):
        np.testing.assert_array_equal(points_3[k * n : (k + 1) * n], points_1)
    executed = sum(v for key, v in info_3["scene_outcomes"].items() if key != "decomposition")
    assert executed == 3 * n


def test_dataset_mass_reaches_the_simulation(tmp_path):
    import mujoco

    from grasptune.evaluation.trials import load_evaluation_object
    from grasptune.io.dataset import object_mass, read_mesh, read_sim
    from grasptune.pipeline import GenerateConfig, generate
    from grasptune.sim.runner import SimulateConfig, simulate

    mesh_path = tmp_path / "brick.obj"
    trimesh.creation.box((0.05, 0.065, 0.05)).export(mesh_path)
    dataset = tmp_path / "brick.h5"
    generate(mesh_path, dataset, GenerateConfig(num_grasps=40, mass=0.8))
    assert object_mass(dataset) == pytest.approx(0.8)
    simulate(dataset, SimulateConfig(limit=8))
    assert read_sim(dataset)["attrs"]["mass"] == pytest.approx(0.8)
    mesh = load_evaluation_object(dataset)
    assert mesh.metadata["mass"] == pytest.approx(0.8)
    # the weight the table carries in the tabletop simulation is the dataset's mass times g
    sim = TabletopSim(mesh, FRANKA, mass=mesh.metadata["mass"])
    sim.settle(_lift(0.025) + np.eye(4))
    model, data = sim.scene.model, sim.data
    force = np.zeros(6)
    normal = 0.0
    for i in range(data.ncon):
        mujoco.mj_contactForce(model, data, i, force)
        normal += abs(force[0]) * abs(data.contact.frame[i][2])
    assert normal == pytest.approx(0.8 * 9.81, rel=0.03)
    assert read_mesh(dataset).metadata["mass"] == pytest.approx(0.8)


@pytest.mark.slow
def test_finetuning_on_executed_labels_ranks_held_above_dropped():
    from grasptune.learn.data import GraspExamples, replay_examples
    from grasptune.learn.labels import class_scores
    from grasptune.learn.model import load_default_or, predict_probabilities
    from grasptune.learn.scenes import scene_examples
    from grasptune.learn.train import FINETUNE_DEFAULTS, fit

    # A long heavy bar: held near its centre, turned out of the pads further out, although the
    # closing regions look alike (only the centroid input tells them apart).
    bar = trimesh.creation.box((0.3, 0.03, 0.03))
    bar.metadata["mass"] = 1.0
    train = scene_examples(bar, FRANKA, 8, 256, np.random.default_rng(0), physics="nominal")
    test = scene_examples(
        bar, FRANKA, 3, 256, np.random.default_rng(1), physics="nominal", per_view=120
    )
    loaded = load_default_or(None)
    model = loaded.model

    def auc() -> float:
        scores = class_scores(predict_probabilities(model, test[0], test[1]))
        good, bad = scores[test[2] == GOOD], scores[test[2] == BAD]
        return float((good[:, None] > bad[None, :]).mean())

    before = auc()
    examples = GraspExamples(train[0], train[1], train[2], np.zeros(len(train[2]), int), ["bar"])
    replay = replay_examples(loaded.extra["replay"], 256, np.random.default_rng(0))
    with tempfile.TemporaryDirectory() as folder:
        config = replace(FINETUNE_DEFAULTS, epochs=2)
        fit(model, examples, {}, config, out=Path(folder) / "m.pt", key="t", replay=replay)
    after = auc()
    assert after > before + 0.05, (before, after)
    assert after > 0.7, (before, after)


def test_ceiling_draws_give_hold_rates_without_changing_the_trials(brick, brick_trials):
    _, with_k = brick_trials
    scorers = {"fc": ForceClosureScorer(), "worst": ForceClosureScorer(worst=True)}
    config = EvaluateConfig(trials=3, seed=5, physics="perturbed", ceiling=4, ceiling_draws=4)
    drawn = evaluate_object(brick, scorers, config)
    for name, summary in drawn.items():
        # the trials themselves are those of the run without further draws
        keys = ("success", "reason", "pick", "any_success")
        assert [[r[k] for k in keys] for r in summary["records"]] == [
            [r[k] for k in keys] for r in with_k[name]["records"]
        ]
        for r in summary["records"]:
            assert 0.0 <= r["expected"] <= 1.0 and 0.0 <= r["best_expected"] <= 1.0
        assert summary["expected_gap"] == pytest.approx(
            summary["best_expected"] - summary["expected_success"]
        )
    # the centred, force-closed grasps of a 200 g brick hold under most draws; the best
    # candidate is the same for both scorers (it is chosen among the same candidates)
    assert drawn["fc"]["expected_success"] >= drawn["worst"]["expected_success"]
    assert drawn["fc"]["best_expected"] == drawn["worst"]["best_expected"] >= 2.0
    again = evaluate_object(brick, scorers, config)
    assert [r["expected"] for r in again["fc"]["records"]] == [
        r["expected"] for r in drawn["fc"]["records"]
    ]


def test_ceiling_draws_need_two_draws_and_perturbed_physics():
    with pytest.raises(Exception, match="at least 2"):
        EvaluateConfig(physics="perturbed", ceiling_draws=1)
    with pytest.raises(Exception, match="perturbed"):
        EvaluateConfig(physics="nominal", ceiling_draws=4)


def test_training_scenes_draw_nothing_an_evaluation_trial_draws():
    """Issue 13: training scenes never reuse the evaluation's seeds, by construction. numpy
    pads a seed with zeros, so ``default_rng(s)`` is ``default_rng([s, 0])``, evaluation trial
    0's stream; the training stream has a spawn key, which no evaluation stream has."""
    from grasptune.learn.data import training_stream

    assert np.array_equal(
        np.random.default_rng(1000).random(8), np.random.default_rng([1000, 0]).random(8)
    )
    seeds = (0, 5, 1000)
    evaluation = {
        tuple(np.random.default_rng(key).random(4))
        for s in seeds
        for t in range(300)
        for key in ([s, t], [s, t, 7], [s, t, 101], [s, t, 102])
    }
    for seed in seeds:
        assert tuple(training_stream(seed).random(4)) not in evaluation
