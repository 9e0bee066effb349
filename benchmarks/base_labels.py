"""Benchmark of two base models on the novel objects: does a base on other labels rank better?

Both models score the same paired tabletop trials of each novel object (the five shared scans
held out of the base set, at their published masses, perturbed physics, the fine-tuning
benchmark's evaluation seed): per object and pooled, the successes, the ceiling (trials where
one of the pick or the next ``--ceiling`` candidates held) and the ranking gap (a success
existed, the pick failed), with McNemar's exact test on the paired picks. No fine-tuning.

Made for the labels of schema 2 (pad contacts, neighbourhood normals): build the other base
as ``make base-model`` does, with its output paths changed, then::

    .venv/bin/python benchmarks/base_labels.py --other build/base_v2.pt --trials 60
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from record import add_record_options, command_line, record_section, snapshot

REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_OUT = REPO_ROOT / "benchmarks" / "results"
NOVEL = ("006_mustard_bottle", "010_potted_meat_can", "048_hammer", "061_foam_brick", "065-a_cups")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--other", type=Path, required=True, help="the base model to compare")
    parser.add_argument("--name", default="other", help="what to call it in the tables")
    parser.add_argument("--objects", nargs="+", default=list(NOVEL))
    parser.add_argument("--trials", type=int, default=60)
    parser.add_argument("--ceiling", type=int, default=6)
    parser.add_argument("--physics", default="perturbed")
    parser.add_argument("--eval-seed", type=int, default=1000)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    add_record_options(parser, "base_labels")
    args = parser.parse_args()
    started = snapshot()
    sys.path.insert(0, str(Path(__file__).parent))

    from grasptune.evaluation.statistics import paired_comparison, pooled_comparison
    from grasptune.evaluation.trials import EvaluateConfig, evaluate_object, load_evaluation_object
    from grasptune.learn.model import load_default_or
    from grasptune.plan.scoring import NetworkScorer
    from novel_objects import object_file

    shipped = load_default_or(None)
    other = load_default_or(args.other)
    scorers = {"shipped": NetworkScorer(shipped.model), args.name: NetworkScorer(other.model)}
    lines = [
        "| object | trials | shipped | "
        + args.name
        + " | ceiling | gap shipped | gap "
        + args.name
        + " | gains / losses | p |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    gaps = {k: 0 for k in scorers}
    results = {}
    for name in args.objects:
        mesh, mass = object_file(name, args.out)
        config = EvaluateConfig(
            trials=args.trials,
            seed=args.eval_seed,
            ceiling=args.ceiling,
            physics=args.physics,
            mass=mass,
        )
        summary = evaluate_object(load_evaluation_object(mesh), scorers, config, name=name)
        paired = paired_comparison(summary["shipped"]["records"], summary[args.name]["records"])
        a, b = summary["shipped"], summary[args.name]
        for k in scorers:
            gaps[k] += summary[k]["ranking_gap"]
        lines.append(
            f"| {name} | {paired['trials']} | {a['successes']} | {b['successes']} | "
            f"{a['ceiling_trials']} | {a['ranking_gap']} | {b['ranking_gap']} | "
            f"{paired['gains']} / {paired['losses']} | {paired['p_value']:.3f} |"
        )
        print(lines[-1], flush=True)
        results[name] = {
            "paired": paired,
            **{k: {x: v for x, v in s.items() if x != "records"} for k, s in summary.items()},
        }
    pooled = pooled_comparison(r["paired"] for r in results.values())
    summary_line = (
        f"pooled over {pooled['trials']} trials: {args.name} gains {pooled['gains']}, loses "
        f"{pooled['losses']} (McNemar p = {pooled['p_value']:.3f}); ranking gap shipped "
        f"{gaps['shipped']}, {args.name} {gaps[args.name]}"
    )
    print(summary_line)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "base_labels.json").write_text(json.dumps(results, indent=1, default=str))
    if not args.no_record:
        caption = (
            f"The shipped base model (`{shipped.path.name}`) against `{args.other}`, "
            f"{args.trials} paired trials per object, {args.physics} physics, evaluation seed "
            f"{args.eval_seed}, ceiling K = {args.ceiling}:"
        )
        body = "\n".join([caption, "", *lines, "", f"- {summary_line}"])
        record_section(args.record_as, body, command_line(__file__), snapshot=started)
    return 0


if __name__ == "__main__":
    sys.exit(main())
