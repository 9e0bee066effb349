"""How much of the ranking gap a ranker could close: the ceiling under other physics draws.

The evaluation's ceiling (``evaluate --ceiling K``) counts a trial when the pick or any of K
reference candidates held under *that trial's* physics draw (friction, mass, force cap). A
ranker does not know the draw, so part of that ceiling is luck: of seven candidates that each
hold half of the time, one holds in almost every trial. This benchmark replays the fine-tuning
benchmark's trials (same seeds, poses, views and candidates) and executes the models' picks and
the K reference candidates under ``--draws`` further physics draws from the same perturbed
ranges, giving each candidate its hold rate. Per object it prints:

* ``pick``: each model's success in the trials themselves (as ``benchmarks/finetune.py``) and
  its expected success (the mean hold rate of its pick over the further draws);
* ``any of K + 1``: the evaluation's ceiling (some candidate held under the trial's draw);
* ``best expected``: a ranker that knows each candidate's hold rate, cross-fitted: the
  candidate with the highest rate over the first half of the draws, its rate over the second
  half (no selection bias);
* ``best, clairvoyant``: the largest rate over all draws (biased up: the bound).

The expected ranking gap (best expected − a model's expected success) is what a model that
cannot see the draw can close. Run from the repository root with nothing else running::

    .venv/bin/python benchmarks/ceiling_draws.py --novel 010_potted_meat_can \
        --models base 010_potted_meat_can_views_exec_96_s0.pt
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from record import add_record_options, command_line, record_section, snapshot

REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_WORK = REPO_ROOT / "benchmarks" / "results" / "finetune_work"


def replay_object(name, models, trials, ceiling, draws, eval_seed, work):
    """Per model: success and expected success of its picks; the object's ceilings."""
    from grasptune.evaluation.trials import (
        EvaluateConfig,
        ceiling_order,
        load_evaluation_object,
        trial_view,
    )
    from grasptune.geometry.surface import sample_even
    from grasptune.gripper import load_gripper
    from grasptune.learn.model import load_default_or
    from grasptune.learn.truth import TRUTH_SPACING
    from grasptune.learn.variation import PERTURBED
    from grasptune.plan.cloud import capture_cloud
    from grasptune.plan.planner import view_candidates
    from grasptune.plan.scoring import KnownObject, NetworkScorer
    from grasptune.sensing.render import Renderer
    from grasptune.sensing.sensor import get_sensor
    from grasptune.sim.tabletop import TabletopSim
    from novel_objects import object_file

    mesh_path, mass = object_file(name, work)
    mesh = load_evaluation_object(mesh_path)
    config = EvaluateConfig(trials=trials, seed=eval_seed, ceiling=ceiling, physics="perturbed")
    gripper = load_gripper(config.gripper)
    sim = TabletopSim(mesh, gripper, mass=mass)
    surface = sample_even(mesh, TRUTH_SPACING, np.random.default_rng(0)).points
    boxes = gripper.boxes().collision
    sensor = get_sensor("d435")
    scorers = {
        m: NetworkScorer(load_default_or(None if m == "base" else work / m).model) for m in models
    }
    rows = []
    for trial in range(trials):
        view = trial_view(sim, mesh, config, trial, sensor)
        cloud = capture_cloud(
            view.scene, view.camera, view.rng, view.sensor, renderer=Renderer(view.scene)
        )
        candidates = view_candidates(cloud, gripper, view.rng, config.num_samples)
        if candidates is None or len(candidates) == 0:
            rows.append(None)
            continue
        known = KnownObject(mesh, view.pose, gripper.max_opening, surface, boxes)
        picks = {m: int(np.argmax(s(candidates, known))) for m, s in scorers.items()}
        further = ceiling_order(candidates, known)[: ceiling + len(scorers)]
        chosen = np.unique(np.concatenate([list(picks.values()), further]))
        held = np.zeros((draws + 1, len(chosen)), dtype=bool)  # row 0: the trial's own draw
        for d in range(draws + 1):
            draw = (
                view.draw
                if d == 0
                else PERTURBED.draw(np.random.default_rng([eval_seed, trial, 100 + d]))
            )
            with sim.physics(draw.physics):
                held[d] = [o.success for o in sim.execute_many(view.pose, candidates.poses[chosen])]
        position = {int(c): i for i, c in enumerate(chosen)}
        rows.append(
            {
                "picks": {m: position[p] for m, p in picks.items()},
                "further": [position[int(f)] for f in further],
                "held": held,
            }
        )
    return rows


def summarise(rows, models, ceiling, draws):
    """Counts over the trials (each a share of trials, in trials: 0–N)."""
    half = 1 + draws // 2
    out = {m: {"success": 0.0, "expected": 0.0} for m in models}
    any_k = best_expected = clairvoyant = 0.0
    for row in rows:
        if row is None:
            continue
        held = row["held"]
        rate = held[1:].mean(axis=0)
        for m in models:
            p = row["picks"][m]
            out[m]["success"] += held[0, p]
            out[m]["expected"] += rate[p]
            others = [i for i in row["further"] if i != p][:ceiling]
            out[m].setdefault("any", 0.0)
            out[m]["any"] += bool(held[0, p] or held[0, others].any())
        pool = sorted(set(row["further"][:ceiling]) | set(row["picks"].values()))
        first, second = held[1:half, pool].mean(axis=0), held[half:, pool].mean(axis=0)
        best_expected += second[int(np.argmax(first))]
        clairvoyant += rate[pool].max()
        any_k += bool(held[0, row["further"][:ceiling]].any())
    return out, {"any_reference": any_k, "best_expected": best_expected, "clairvoyant": clairvoyant}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--novel", nargs="+", required=True)
    parser.add_argument(
        "--models",
        nargs="+",
        default=["base"],
        help="base, or model files in --work; an object meets base and the files named after it",
    )
    parser.add_argument("--work", type=Path, default=DEFAULT_WORK)
    parser.add_argument("--trials", type=int, default=100)
    parser.add_argument("--ceiling", type=int, default=6)
    parser.add_argument("--draws", type=int, default=10)
    parser.add_argument("--eval-seed", type=int, default=1000)
    add_record_options(parser, "ceiling_draws")
    args = parser.parse_args()
    code = snapshot()
    sys.path.insert(0, str(Path(__file__).parent))
    lines = [
        f"{args.trials} trials per object (evaluation seed {args.eval_seed}, perturbed physics), "
        f"K = {args.ceiling} reference candidates, {args.draws} further physics draws per trial.",
        "",
        "| object | model | success | expected success | any of K + 1 (trial's draw) | "
        "best expected (cross-fitted) | best, clairvoyant | expected gap |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name in args.novel:
        started = time.perf_counter()
        models = [m for m in args.models if m == "base" or m.startswith(name + "_")]
        rows = replay_object(
            name, models, args.trials, args.ceiling, args.draws, args.eval_seed, args.work
        )
        per_model, ceilings = summarise(rows, models, args.ceiling, args.draws)
        for m, s in per_model.items():
            label = m.removeprefix(name + "_").removesuffix(".pt")
            lines.append(
                f"| {name} | {label} | {s['success']:.0f} | "
                f"{s['expected']:.1f} | {s['any']:.0f} | {ceilings['best_expected']:.1f} | "
                f"{ceilings['clairvoyant']:.1f} | {ceilings['best_expected'] - s['expected']:.1f} |"
            )
        print(f"{name}: {time.perf_counter() - started:.0f} s", flush=True)
    text = "\n".join(lines)
    print(text)
    if not args.no_record:
        record_section(args.record_as, text, command_line(__file__), snapshot=code)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
