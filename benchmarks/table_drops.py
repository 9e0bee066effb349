"""What tells a held table pick from a dropped one: torque, force closure, or the network.

For one object on ``--views`` random table views (stable pose, camera and physics drawn as the
fine-tuning views are: ``learn/variation.py: TRAINING``), ``--per-view`` random GPG candidates
per view are executed in MuJoCo (``sim/tabletop.py``). Each candidate's held/dropped outcome is
set against:

* the torque of the object's weight about the closing axis (``learn/scenes.py:
  gravity_torque``), from the true centre of mass and from the visible centroid the network
  sees;
* the smallest friction at which the *true* mesh force-closes the grasp (``learn/truth.py``);
* the score of each model given (``base``: the shipped model; or model files).

It prints held rates by torque and by μ, the hand's final opening of held and dropped picks,
and each predictor's AUC (the chance that a held candidate ranks above a dropped one). Run from
the repository root with nothing else running::

    .venv/bin/python benchmarks/table_drops.py --object 010_potted_meat_can --models base
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time
from pathlib import Path

import numpy as np

from record import add_record_options, command_line, record_section, snapshot

REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_WORK = REPO_ROOT / "benchmarks" / "results" / "finetune_work"
TORQUE_BINS = (0.0, 0.05, 0.1, 0.2, np.inf)
MU_BINS = (0.0, 0.3, 0.5, 1.0, 2.0, np.inf)


def auc(score: np.ndarray, positive: np.ndarray) -> float:
    """Probability that a positive ranks above a negative (ties count half)."""
    from scipy.stats import rankdata

    ranks = rankdata(score)
    pos, neg = int(positive.sum()), int((~positive).sum())
    return float((ranks[positive].sum() - pos * (pos + 1) / 2) / (pos * neg))


def execute_views(name: str, models: list[str], views: int, per_view: int, seed: int, work: Path):
    """Per executed candidate: outcome, torques, true μ, final opening and model scores."""
    from grasptune.evaluation.trials import load_evaluation_object
    from grasptune.gripper import load_gripper
    from grasptune.learn.model import load_default_or
    from grasptune.learn.scenes import gravity_torque
    from grasptune.learn.truth import min_friction_on_truth
    from grasptune.learn.variation import TRAINING
    from grasptune.plan.cloud import capture_cloud
    from grasptune.plan.planner import view_candidates
    from grasptune.plan.scoring import NetworkScorer
    from grasptune.sensing.render import Renderer
    from grasptune.sensing.views import table_scene, view_camera
    from grasptune.sim.protocol import DEFAULT_DENSITY
    from grasptune.sim.scene import object_inertia
    from grasptune.sim.tabletop import TabletopSim, sample_resting_pose
    from novel_objects import object_file

    mesh_path, mass = object_file(name, work)
    mesh = load_evaluation_object(mesh_path)
    gripper = load_gripper("franka")
    inertia = object_inertia(mesh, mass=mass, density=None if mass else DEFAULT_DENSITY)
    sim = TabletopSim(mesh, gripper, mass=inertia.mass)
    scorers = {
        m: NetworkScorer(load_default_or(None if m == "base" else work / m).model) for m in models
    }
    rng, physics_rng = np.random.default_rng(seed), np.random.default_rng([seed, 1])
    columns: dict[str, list] = {
        k: [] for k in ("reason", "torque", "torque_seen", "mu", "opening", *scorers)
    }
    for _ in range(views):
        draw = TRAINING.draw(physics_rng)
        pose = sample_resting_pose(mesh, rng)
        with sim.physics(draw.physics):
            pose = sim.settle(pose)
        scene = table_scene(mesh.vertices, mesh.faces, pose)
        camera = view_camera(scene.vertices.mean(axis=0), rng)
        cloud = capture_cloud(scene, camera, rng, renderer=Renderer(scene))
        candidates = view_candidates(cloud, gripper, rng)
        if candidates is None or len(candidates) == 0:
            continue
        index = rng.choice(len(candidates), size=min(per_view, len(candidates)), replace=False)
        poses = candidates.poses[index]
        with sim.physics(draw.physics):
            outcomes = sim.execute_many(pose, poses)
        centre = pose[:3, :3] @ inertia.com + pose[:3, 3]
        seen = np.einsum("mij,mj->mi", poses[:, :3, :3], candidates.centroids[index])
        seen += poses[:, :3, 3]
        columns["reason"] += [o.reason for o in outcomes]
        columns["opening"] += [o.opening for o in outcomes]
        columns["torque"] += list(gravity_torque(poses, centre, inertia.mass))
        columns["torque_seen"] += list(gravity_torque(poses, seen, inertia.mass))
        columns["mu"] += list(min_friction_on_truth(poses, mesh, pose, gripper.max_opening))
        for m, scorer in scorers.items():
            columns[m] += list(np.asarray(scorer(candidates, None))[index])
    return {k: np.asarray(v) for k, v in columns.items()}, inertia.mass


def table(name: str, data: dict, mass: float, models: list[str]) -> str:
    reason = data["reason"]
    held = reason == "held"
    decided = np.isin(reason, ["held", "dropped"])
    counts = ", ".join(f"{r} {int((reason == r).sum())}" for r in np.unique(reason))
    mu = np.where(np.isfinite(data["mu"]), data["mu"], np.inf)
    lines = [
        f"{name} ({mass * 1000:.0f} g): {len(reason)} executed candidates ({counts}).",
        "",
        "| torque of the weight about the closing axis, N m | held (true centre of mass) | "
        "held (visible centroid) |",
        "|---|---|---|",
    ]
    for lo, hi in itertools.pairwise(TORQUE_BINS):
        a = decided & (data["torque"] >= lo) & (data["torque"] < hi)
        b = decided & (data["torque_seen"] >= lo) & (data["torque_seen"] < hi)
        lines.append(f"| {lo}–{hi} | {held[a].sum()}/{a.sum()} | {held[b].sum()}/{b.sum()} |")
    lines += ["", "| μ at which the true mesh force-closes | held |", "|---|---|"]
    for lo, hi in itertools.pairwise(MU_BINS):
        a = decided & (mu >= lo) & (mu < hi)
        lines.append(f"| {lo}–{hi} | {held[a].sum()}/{a.sum()} |")
    opening = data["opening"] * 1000
    lines += [
        "",
        f"Final opening between the pads, median: held {np.median(opening[held]):.1f} mm, "
        f"dropped {np.median(opening[reason == 'dropped']):.1f} mm.",
        "",
        "| predictor | AUC, held against dropped |",
        "|---|---|",
    ]
    y = held[decided]
    lines += [
        f"| low torque, true centre of mass | {auc(-data['torque'][decided], y):.3f} |",
        f"| low torque, visible centroid | {auc(-data['torque_seen'][decided], y):.3f} |",
        f"| low μ on the true mesh | {auc(-mu[decided], y):.3f} |",
    ]
    for m in models:
        label = m.removeprefix(name + "_").removesuffix(".pt")
        lines.append(f"| network: {label} | {auc(data[m][decided], y):.3f} |")
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--object", required=True)
    parser.add_argument("--models", nargs="+", default=["base"], help="base, or files in --work")
    parser.add_argument("--work", type=Path, default=DEFAULT_WORK)
    parser.add_argument("--views", type=int, default=24)
    parser.add_argument("--per-view", type=int, default=56)
    parser.add_argument("--seed", type=int, default=77)
    add_record_options(parser, "table_drops")
    args = parser.parse_args()
    code = snapshot()
    sys.path.insert(0, str(Path(__file__).parent))
    started = time.perf_counter()
    data, mass = execute_views(
        args.object, args.models, args.views, args.per_view, args.seed, args.work
    )
    text = table(args.object, data, mass, args.models)
    print(text)
    print(f"{time.perf_counter() - started:.0f} s")
    if not args.no_record:
        record_section(args.record_as, text, command_line(__file__), snapshot=code)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
