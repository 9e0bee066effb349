"""Benchmark of tabletop picks: batched ``execute_grasps`` against the per-step loop it replaced.

For each object (published mass), a few random stable poses are settled and seen by the
evaluation's camera; up to ``--per-view`` GPG candidates of each view are executed

* with :func:`grasptune.sim.tabletop.execute_grasps`, all candidates of a view as one batched
  ``mujoco.rollout`` (1 thread and 2 threads), and
* with the ``execute_grasp`` of the baseline commit (default ``5fd8715``, the last with the
  per-step Python loop), checked out in a temporary git worktree and run in a child process on
  the same poses and candidates,

and prints picks/s of each and how often the two engines agree on the outcome (held or not). The
engines differ in one rule: the batched close is judged stalled over whole chunks of the
protocol's settle time, the loop over any window of that length.

Run from the repository root with nothing else running (2 cores)::

    .venv/bin/python benchmarks/tabletop.py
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
OBJECTS = ("048_hammer", "010_potted_meat_can", "061_foam_brick")

CHILD = """
import json, sys, time, numpy as np
from grasptune.gripper import load_gripper
from grasptune.io.mesh import load_object
from grasptune.sim.tabletop import TabletopSim
data = np.load(sys.argv[1])
mesh = load_object(sys.argv[2]).mesh
sim = TabletopSim(mesh, load_gripper("franka"), mass=float(sys.argv[3]))
results = []
started = time.perf_counter()
for pose, grasps in zip(data["object_poses"], data["grasps"]):
    for grasp in grasps:
        if np.isfinite(grasp).all():
            results.append(sim.execute(pose, grasp).success)
print(json.dumps({"seconds": time.perf_counter() - started, "held": results}))
"""


def scenes(mesh, mass: float, views: int, per_view: int, seed: int):
    """(V, 4, 4) settled poses and (V, per_view, 4, 4) candidates (NaN-padded)."""
    from grasptune.gripper import load_gripper
    from grasptune.plan.cloud import capture_cloud
    from grasptune.plan.planner import view_candidates
    from grasptune.sensing.render import Renderer
    from grasptune.sensing.views import table_scene, view_camera
    from grasptune.sim.tabletop import TabletopSim

    gripper = load_gripper("franka")
    sim = TabletopSim(mesh, gripper, mass=mass)
    rng = np.random.default_rng(seed)
    poses, grasps = [], []
    while len(poses) < views:
        pose = sim.sample_pose(rng)
        scene = table_scene(mesh.vertices, mesh.faces, pose)
        camera = view_camera(scene.vertices.mean(axis=0), rng)
        cloud = capture_cloud(scene, camera, rng, renderer=Renderer(scene))
        candidates = view_candidates(cloud, gripper, rng)
        chosen = rng.permutation(len(candidates))[:per_view]
        padded = np.full((per_view, 4, 4), np.nan)
        padded[: len(chosen)] = candidates.poses[chosen]
        poses.append(pose)
        grasps.append(padded)
    return sim, np.stack(poses), np.stack(grasps)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--objects", nargs="*", default=list(OBJECTS))
    parser.add_argument("--views", type=int, default=4)
    parser.add_argument("--per-view", type=int, default=56)
    parser.add_argument("--baseline-commit", default="5fd8715")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    add_record_options(parser, "tabletop")
    args = parser.parse_args()
    started = snapshot()
    sys.path.insert(0, str(Path(__file__).parent))
    from grasptune.io.mesh import load_object
    from novel_objects import object_file

    args.out.mkdir(parents=True, exist_ok=True)
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=REPO_ROOT
    ).stdout.strip()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        worktree = Path(tmp) / "baseline"
        subprocess.run(
            ["git", "worktree", "add", "--detach", str(worktree), args.baseline_commit],
            check=True,
            cwd=REPO_ROOT,
            capture_output=True,
        )
        try:
            for name in args.objects:
                path, mass = object_file(name, args.out)
                mass = mass or 0.1
                mesh = load_object(path).mesh
                sim, poses, grasps = scenes(mesh, mass, args.views, args.per_view, args.seed)
                row = {"object": name, "mass": mass}
                for threads in (1, 2):
                    held = []
                    started = time.perf_counter()
                    for pose, batch in zip(poses, grasps):
                        batch = batch[np.isfinite(batch).all(axis=(1, 2))]
                        held += [o.success for o in sim.execute_many(pose, batch, threads=threads)]
                    row[f"batched_{threads}t_s"] = time.perf_counter() - started
                row["picks"] = len(held)
                saved = Path(tmp) / f"{name}.npz"
                np.savez(saved, object_poses=poses, grasps=grasps)
                child = subprocess.run(
                    [sys.executable, "-c", CHILD, str(saved), str(path), str(mass)],
                    capture_output=True,
                    text=True,
                    env={"PYTHONPATH": str(worktree / "src"), "PATH": "/usr/bin:/bin"},
                    check=True,
                )
                loop = json.loads(child.stdout.strip().splitlines()[-1])
                row["loop_s"] = loop["seconds"]
                row["agree"] = float(np.mean(np.array(loop["held"]) == np.array(held)))
                row["held_batched"] = int(sum(held))
                row["held_loop"] = int(sum(loop["held"]))
                rows.append(row)
                print(
                    f"{name}: {row['picks']} picks; loop {row['picks'] / row['loop_s']:.1f}/s, "
                    f"batched {row['picks'] / row['batched_1t_s']:.1f}/s (1 thread), "
                    f"{row['picks'] / row['batched_2t_s']:.1f}/s (2 threads); held "
                    f"{row['held_loop']} vs {row['held_batched']}, agreement {row['agree']:.1%}",
                    flush=True,
                )
        finally:
            subprocess.run(
                ["git", "worktree", "remove", "--force", str(worktree)],
                cwd=REPO_ROOT,
                capture_output=True,
            )
    results = {
        "commit": commit,
        "baseline_commit": args.baseline_commit,
        "machine": {"platform": platform.platform(), "python": sys.version.split()[0]},
        "rows": rows,
    }
    (args.out / "tabletop.json").write_text(json.dumps(results, indent=2) + "\n")
    print(markdown(results))
    if not args.no_record:
        record_section(args.record_as, markdown(results), command_line(__file__), snapshot=started)
    return 0


def markdown(results: dict) -> str:
    lines = [
        f"Tabletop picks per second at commit {results['commit']} (loop: commit "
        f"{results['baseline_commit']}), same poses and candidates:",
        "",
        "| object (mass) | picks | loop /s | batched 1 thread /s | batched 2 threads /s | "
        "speed-up (2 threads) | held loop / batched | outcome agreement |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in results["rows"]:
        n = r["picks"]
        lines.append(
            f"| {r['object']} ({1000 * r['mass']:.0f} g) | {n} | {n / r['loop_s']:.1f} | "
            f"{n / r['batched_1t_s']:.1f} | {n / r['batched_2t_s']:.1f} | "
            f"{r['loop_s'] / r['batched_2t_s']:.1f}× | {r['held_loop']} / {r['held_batched']} | "
            f"{r['agree']:.0%} |"
        )
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.exit(main())
