"""Benchmark of where a simulated grasp trial's time goes, and what fewer steps would change.

For a few shared scans at their published masses (1,000 orientation-sampled grasps each, the
default trial protocol, ``RolloutEngine`` on 2 threads):

1. **Throughput and steps**: trials/s, simulated seconds per trial (all, and held ones: a held
   trial runs its whole close and move), so steps per trial at the 2 ms timestep.
2. **Step cost**: MuJoCo's own timers over 40 trials stepped one at a time with ``mj_step``
   (microseconds per step: the whole step, collision, the constraint solver), and the ceiling
   these imply on 2 cores:
   2 / (seconds per step × steps per trial).
3. **Fewer steps**: the same trials at a 3 ms and a 4 ms timestep (contacts stay at two
   timesteps' stiffness), against a noise floor, the same trials with the pads' friction changed
   by 0.1 %: the share of trials whose held/failed outcome differs from the protocol's.

Run from the repository root, nothing else running (2 cores)::

    .venv/bin/python benchmarks/sim_speed.py
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from record import add_record_options, command_line, record_section, snapshot

REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_OBJECTS = REPO_ROOT.parent / "shared" / "objects"
OBJECTS = (("006_mustard_bottle", 0.603), ("052_extra_large_clamp", 0.202),
           ("013_apple", 0.068), ("061_foam_brick", 0.028))  # fmt: skip
#: Variants of the protocol: name -> changed fields. "noise floor" moves the pads' friction by
#: 0.1 %, which no label should depend on.
VARIANTS = {
    "protocol": {},
    "noise floor": {"friction": 1.001},
    "3 ms steps": {"timestep": 0.003},
    "4 ms steps": {"timestep": 0.004},
}
PROFILED_TRIALS = 40


def step_costs(scene, setup) -> dict:
    """MuJoCo's timers over the first trials, stepped one at a time under the engine's rules
    (:func:`grasptune.sim.engine.run_trial_loop`)."""
    import mujoco

    from grasptune.sim.engine import run_trial_loop

    data = mujoco.MjData(scene.model)
    run_trial_loop(scene, setup.take(slice(0, PROFILED_TRIALS)), data=data)
    timer = mujoco.mjtTimer

    def micro(which) -> float:
        t = data.timer[which]
        return t.duration / max(t.number, 1) * 1e6

    return {
        "us_step": micro(timer.mjTIMER_STEP),
        "us_collision": micro(timer.mjTIMER_POS_COLLISION),
        "us_solver": micro(timer.mjTIMER_CONSTRAINT),
        "profiled_steps": int(data.timer[timer.mjTIMER_STEP].number),
    }


def run_object(objects: Path, name: str, mass: float, trials: int, work: Path) -> dict:
    from grasptune.io.dataset import read_gripper, read_mesh, read_scores
    from grasptune.pipeline import GenerateConfig, generate
    from grasptune.sim.decompose import DecompositionOptions, decompose
    from grasptune.sim.engine import RolloutEngine
    from grasptune.sim.protocol import SimProtocol
    from grasptune.sim.scene import build_scene, object_inertia
    from grasptune.sim.trial import make_setup

    path = work / f"{name}.h5"
    generate(objects / f"{name}.obj", path, GenerateConfig(num_grasps=trials, seed=0, mass=mass))
    mesh, gripper, scores = read_mesh(path), read_gripper(path), read_scores(path)
    parts = decompose(mesh, DecompositionOptions())
    inertia = object_inertia(mesh, mass=mass)
    n = min(trials, len(scores["poses"]))
    setup = make_setup(scores["poses"][:n], scores["finger_travel"][:n], gripper.max_opening)
    row: dict = {"object": name, "mass": mass, "trials": n, "variants": {}}
    reference = None
    for variant, changes in VARIANTS.items():
        protocol = replace(SimProtocol(), **changes).for_gripper(gripper)
        scene = build_scene(parts, inertia, gripper, protocol)
        engine = RolloutEngine(threads=2)
        engine.run(scene, setup.take(slice(0, 16)))  # warms the threads up
        engine = RolloutEngine(threads=2)
        start = time.perf_counter()
        outcomes = engine.run(scene, setup)
        seconds = time.perf_counter() - start
        held = outcomes.held
        if reference is None:
            reference = held
            row["step_costs"] = step_costs(scene, setup)
        sim_time = outcomes.sim_time
        row["variants"][variant] = {
            "trials_per_s": n / seconds,
            "held": float(held.mean()),
            "changed": float(np.mean(held != reference)),
            "sim_s_per_trial": float(sim_time.mean()),
            "sim_s_per_held": float(sim_time[held].mean()) if held.any() else float("nan"),
            "steps_per_trial": float(sim_time.mean() / protocol.timestep),
            "physics_share": engine.timings.get("physics", 0.0) / seconds,
        }
    costs, nominal = row["step_costs"], row["variants"]["protocol"]
    row["ceiling_trials_per_s"] = 2.0 / (costs["us_step"] * 1e-6 * nominal["steps_per_trial"])
    print(json.dumps(row), flush=True)
    return row


def render(rows: list[dict]) -> str:
    lines = [
        "Throughput and step cost (the protocol: 2 ms steps; the ceiling is 2 cores / (µs per "
        "step × steps per trial)):",
        "",
        "| object (mass) | trials/s | held | sim s per trial / held | steps per trial "
        "| µs per step: all / collision / solver | ceiling trials/s |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        v, c = r["variants"]["protocol"], r["step_costs"]
        lines.append(
            f"| {r['object']} ({r['mass'] * 1000:.0f} g) | {v['trials_per_s']:.0f} | "
            f"{v['held']:.1%} | {v['sim_s_per_trial']:.2f} / {v['sim_s_per_held']:.2f} | "
            f"{v['steps_per_trial']:.0f} | {c['us_step']:.1f} / {c['us_collision']:.1f} / "
            f"{c['us_solver']:.1f} | {r['ceiling_trials_per_s']:.0f} |"
        )
    names = [v for v in VARIANTS if v != "protocol"]
    lines += [
        "",
        "Fewer steps: trials/s, held share and the share of trials whose held/failed outcome "
        "changes against the protocol's (the noise floor changes only the pads' friction by "
        "0.1 %):",
        "",
        "| object | " + " | ".join(names) + " |",
        "|---|" + "---|" * len(names),
    ]
    for r in rows:
        cells = []
        for name in names:
            v = r["variants"][name]
            cells.append(f"{v['trials_per_s']:.0f}/s, held {v['held']:.1%}, changed "
                         f"{v['changed']:.1%}")  # fmt: skip
        lines.append(f"| {r['object']} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", type=Path, default=DEFAULT_OBJECTS)
    parser.add_argument("--trials", type=int, default=1000)
    parser.add_argument("--only", nargs="*", default=None, help="object names")
    parser.add_argument("--out", type=Path, default=REPO_ROOT / "benchmarks" / "results")
    add_record_options(parser, "sim_speed")
    args = parser.parse_args(argv)
    if not args.objects.is_dir():
        print(f"no objects at {args.objects}", file=sys.stderr)
        return 2
    started = snapshot()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, mass in OBJECTS:
            if args.only and name not in args.only:
                continue
            rows.append(run_object(args.objects, name, mass, args.trials, Path(tmp)))
    text = render(rows)
    print(text)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "sim_speed.json").write_text(json.dumps(rows, indent=1))
    if not args.no_record:
        record_section(args.record_as, text, command_line(__file__, argv), snapshot=started)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
