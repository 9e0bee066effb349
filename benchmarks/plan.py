"""Benchmark of ``grasptune plan``: time from a depth image to ranked grasps, and the planner's
pick against the evaluation's pick on the same views.

For each shared object (published mass) and each of ``--trials`` evaluation trials, the trial's
view is re-made exactly as :func:`grasptune.evaluation.trials.evaluate_object` makes it
(settled pose, physics draw, camera, sensor noise, one 640 × 480 depth render) and written as
files a robot would give: a 16-bit depth PNG, an intrinsics JSON, a camera-pose JSON. The
planner reads those files (:mod:`grasptune.plan.files`) and plans with the table given as the
base's z = 0 and the rest of the trial's random stream; its top grasp is executed in the
tabletop simulator under the trial's physics. The evaluation runs the same trials with the same
model; the benchmark prints how often the planner's pick is the evaluation's pick and its
outcome the evaluation's outcome (the same code, so both should be every trial).

Timing: the planner's time per view, warm (the mean over every view, the network loaded once),
and the whole ``grasptune plan`` command on one view from a fresh process (imports, model
loading and the JSON included), both on this machine.

Run from the repository root with nothing else running (2 cores)::

    .venv/bin/python benchmarks/plan.py
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from record import add_record_options, command_line, record_section, snapshot

REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_OUT = REPO_ROOT / "benchmarks" / "results"
OBJECTS = (
    "048_hammer",
    "010_potted_meat_can",
    "061_foam_brick",
    "065-a_cups",
    "006_mustard_bottle",
    "013_apple",
    "037_scissors",
    "003_cracker_box",
)


def write_view(folder: Path, depth_counts, intrinsics, camera_to_base) -> dict[str, Path]:
    """The files of one view: depth PNG (mm), intrinsics JSON, camera pose JSON."""
    from grasptune.reconstruct.capture import write_image
    from grasptune.sensing.sensor import DEPTH_UNIT

    folder.mkdir(parents=True, exist_ok=True)
    files = {
        k: folder / n
        for k, n in (
            ("depth", "depth.png"),
            ("intrinsics", "camera.json"),
            ("pose", "camera_pose.json"),
        )
    }
    write_image(files["depth"], depth_counts)
    files["intrinsics"].write_text(json.dumps({**intrinsics.to_dict(), "depth_scale": DEPTH_UNIT}))
    files["pose"].write_text(json.dumps(np.asarray(camera_to_base).tolist()))
    return files


def compare_object(name: str, trials: int, seed: int, work: Path) -> dict:
    """The planner against the evaluation on ``trials`` trials of one object."""
    sys.path.insert(0, str(Path(__file__).parent))
    from grasptune.evaluation.trials import EvaluateConfig, evaluate_object, trial_view
    from grasptune.io.mesh import load_object
    from grasptune.learn.model import load_default_or
    from grasptune.plan import files as plan_files
    from grasptune.plan.planner import GraspPlanner
    from grasptune.plan.scoring import NetworkScorer
    from grasptune.sensing.camera import D435_COLOUR_640
    from grasptune.sensing.render import Renderer
    from grasptune.sensing.sensor import get_sensor
    from grasptune.sim.tabletop import TabletopSim
    from novel_objects import object_file

    path, mass = object_file(name, work)
    mesh = load_object(path).mesh
    base = load_default_or(None)
    config = EvaluateConfig(trials=trials, seed=seed, ceiling=0, mass=mass)
    summary = evaluate_object(mesh, {"base": NetworkScorer(base.model)}, config, name=name)
    records = summary["base"]["records"]
    sim = TabletopSim(mesh, base_gripper(), mass=mass)
    sensor = get_sensor("d435")
    rows, seconds = [], []
    for trial in range(trials):
        trial_world = trial_view(sim, mesh, config, trial, sensor)
        rng, draw, pose, scene = (
            trial_world.rng,
            trial_world.draw,
            trial_world.pose,
            trial_world.scene,
        )
        camera, trial_sensor = trial_world.camera, trial_world.sensor
        view = Renderer(scene).render(D435_COLOUR_640, camera, trial_sensor, rng)
        written = write_view(
            work / "views" / name / f"{trial:03d}", view.depth, D435_COLOUR_640, camera
        )
        intrinsics, scale = plan_files.read_intrinsics(written["intrinsics"])
        depth = plan_files.read_depth(written["depth"], intrinsics, scale)
        camera_pose = plan_files.read_pose(written["pose"])
        planner = GraspPlanner(base, "franka", sensor=trial_sensor)
        started = time.perf_counter()
        planned = planner.plan(
            depth=depth,
            intrinsics=intrinsics,
            camera_pose=camera_pose,
            table=[0.0, 0.0, 1.0, 0.0],
            top=10,
            rng=rng,
        )
        seconds.append(time.perf_counter() - started)
        record = records[trial]
        row = {
            "trial": trial,
            "evaluation_pick": record.get("pick"),
            "evaluation_success": bool(record["success"]),
        }
        if len(planned):
            with sim.physics(draw.physics):
                outcome = sim.execute_many(pose, planned.poses_base[:1])[0]
            row.update(
                plan_pick=int(planned.candidate_index[0]), plan_success=bool(outcome.success)
            )
        else:
            row.update(plan_pick=None, plan_success=False)
        rows.append(row)
    same_pick = sum(r["plan_pick"] == r["evaluation_pick"] for r in rows)
    same_outcome = sum(r["plan_success"] == r["evaluation_success"] for r in rows)
    return {
        "object": name,
        "trials": trials,
        "same_pick": same_pick,
        "same_outcome": same_outcome,
        "evaluation_successes": sum(r["evaluation_success"] for r in rows),
        "plan_successes": sum(r["plan_success"] for r in rows),
        "plan_seconds": seconds,
        "rows": rows,
    }


def base_gripper():
    from grasptune.gripper import load_gripper

    return load_gripper("franka")


def cold_command(view: dict[str, Path], out: Path) -> float:
    """Seconds of the whole ``grasptune plan`` command on one view, fresh process."""
    command = [
        str(REPO_ROOT / ".venv" / "bin" / "grasptune"),
        "plan",
        "--depth",
        str(view["depth"]),
        "--intrinsics",
        str(view["intrinsics"]),
        "--camera-pose",
        str(view["pose"]),
        "--table",
        "0,0,1,0",
        "--out",
        str(out),
        "--overwrite",
    ]
    started = time.perf_counter()
    subprocess.run(command, check=True, capture_output=True)
    return time.perf_counter() - started


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", nargs="+", default=list(OBJECTS))
    parser.add_argument("--trials", type=int, default=6)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    add_record_options(parser, "plan")
    args = parser.parse_args()
    started = snapshot()
    work = Path(tempfile.mkdtemp(prefix="plan-bench-"))
    results = [compare_object(n, args.trials, args.seed, work) for n in args.objects]
    first = work / "views" / args.objects[0] / "000"
    view = {
        "depth": first / "depth.png",
        "intrinsics": first / "camera.json",
        "pose": first / "camera_pose.json",
    }
    cold = [cold_command(view, work / "cold.json") for _ in range(3)]
    print(f"machine: {platform.processor() or platform.machine()}, Python {sys.version.split()[0]}")
    print(
        f"{'object':<22} {'trials':>6} {'same pick':>10} {'same outcome':>13} "
        f"{'held (eval)':>12} {'held (plan)':>12} {'plan s/view':>12}"
    )
    total = {"trials": 0, "same_pick": 0, "same_outcome": 0}
    every = []
    lines = [
        "| object | trials | same pick | same outcome | held (evaluation) | held (plan) "
        "| plan s/view |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in results:
        every += r["plan_seconds"]
        for k in total:
            total[k] += r[k]
        print(
            f"{r['object']:<22} {r['trials']:>6} {r['same_pick']:>10} {r['same_outcome']:>13} "
            f"{r['evaluation_successes']:>12} {r['plan_successes']:>12} "
            f"{np.mean(r['plan_seconds']):>12.3f}"
        )
        lines.append(
            f"| {r['object']} | {r['trials']} | {r['same_pick']} | {r['same_outcome']} | "
            f"{r['evaluation_successes']} | {r['plan_successes']} | "
            f"{np.mean(r['plan_seconds']):.3f} |"
        )
    summary = [
        f"all: same pick {total['same_pick']}/{total['trials']}, same outcome "
        f"{total['same_outcome']}/{total['trials']}",
        f"plan per 640x480 view, warm: mean {np.mean(every):.3f} s, median "
        f"{np.median(every):.3f} s, max {np.max(every):.3f} s over {len(every)} views",
        f"grasptune plan command, fresh process (imports, model, JSON): "
        f"{', '.join(f'{c:.2f}' for c in cold)} s",
    ]
    for line in summary:
        print(line)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "plan.json").write_text(json.dumps({"objects": results, "cold": cold}, indent=1))
    if not args.no_record:
        caption = (
            f"{len(results)} objects, {args.trials} evaluation trials each (seed {args.seed}), "
            f"on {platform.processor() or platform.machine()}:"
        )
        body = "\n".join([caption, "", *lines, "", *(f"- {line}" for line in summary)])
        record_section(args.record_as, body, command_line(__file__), snapshot=started)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
