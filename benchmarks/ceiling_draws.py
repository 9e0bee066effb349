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
  half (no selection bias).

The figures are ``evaluate --ceiling K --ceiling-draws R``'s
(:class:`grasptune.evaluation.trials.EvaluateConfig`).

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

from record import add_record_options, command_line, record_section, snapshot

REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_WORK = REPO_ROOT / "benchmarks" / "results" / "finetune_work"


def evaluate_drawn(name, models, trials, ceiling, draws, eval_seed, work):
    """Each model's summary (:func:`grasptune.evaluation.trials.summarise`) with ceiling draws."""
    from grasptune.evaluation.trials import EvaluateConfig, evaluate_object, load_evaluation_object
    from grasptune.learn.model import load_default_or
    from grasptune.plan.scoring import NetworkScorer
    from novel_objects import object_file

    mesh_path, mass = object_file(name, work)
    config = EvaluateConfig(
        trials=trials,
        seed=eval_seed,
        ceiling=ceiling,
        physics="perturbed",
        mass=mass,
        ceiling_draws=draws,
    )
    scorers = {
        m: NetworkScorer(load_default_or(None if m == "base" else work / m).model) for m in models
    }
    return evaluate_object(load_evaluation_object(mesh_path), scorers, config, name=name)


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
        "best expected (cross-fitted) | expected gap |",
        "|---|---|---|---|---|---|---|",
    ]
    for name in args.novel:
        started = time.perf_counter()
        models = [m for m in args.models if m == "base" or m.startswith(name + "_")]
        summaries = evaluate_drawn(
            name, models, args.trials, args.ceiling, args.draws, args.eval_seed, args.work
        )
        for m, s in summaries.items():
            label = m.removeprefix(name + "_").removesuffix(".pt")
            lines.append(
                f"| {name} | {label} | {s['successes']} | {s['expected_success']:.1f} | "
                f"{s['ceiling_trials']} | {s['best_expected']:.1f} | {s['expected_gap']:.1f} |"
            )
        print(f"{name}: {time.perf_counter() - started:.0f} s", flush=True)
    text = "\n".join(lines)
    print(text)
    if not args.no_record:
        record_section(args.record_as, text, command_line(__file__), snapshot=code)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
