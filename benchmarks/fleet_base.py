"""Does a broader base model rank better on novel objects? A base model trained on the base set
(the shared scans minus the novel ones) against one trained the same way on the base set plus a
fleet of pybullet ``random_urdfs`` objects.

1. The fleet: the first ``--fleet`` objects of pybullet's ``random_urdfs`` (the novel pybullet
   objects left out), each a URDF giving its mesh, scale and mass, read from the pybullet wheel
   (nothing redistributed).
2. ``grasptune batch`` over the base set (6,500 grasps per object) and the fleet
   (``--fleet-grasps`` each): antipodal datasets without simulation, the recipe of
   ``make base-model``. Objects per hour are printed.
3. Two base models with ``make base-model``'s training options (friction labels, at most 3,000
   grasps per object, 12 force-closure table views with every candidate, 5 epochs; ``--seed``):
   ``base set`` (the control: today's code on today's objects) and ``base set + fleet``.
4. Paired evaluation (same poses, views, candidates and physics draws for every model) of the
   shipped base model, the control and the broader model on the novel objects (ceiling K,
   ranking gap, McNemar against the control) and on objects of the base set (a regression
   check).

Run from the repository root with nothing else running (2 cores)::

    .venv/bin/python benchmarks/fleet_base.py
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

from record import add_record_options, command_line, record_section, snapshot

REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_OUT = REPO_ROOT / "benchmarks" / "results"
BASE_GRASPS = 6500
#: ``make base-model``'s training options.
TRAIN_OPTIONS = {
    "labels": "friction",
    "max_grasps": 3000,
    "scene_views": 12,
    "scene_candidates": 0,
    "scene_labels": "force-closure",
}
TRAIN_EPOCHS = 5
SHIPPED, CONTROL, BROADER = "shipped", "base set", "base set + fleet"
"""The models compared: the shipped base, one on the base set, one on the base set and fleet."""
BROADER_AGAINST_SHIPPED = "fleet against shipped"
"""The key of the broader model's paired comparison with the shipped one (the others are
against the control)."""


def base_set() -> list[Path]:
    """The shared scans of the shipped base model's training set (``make base-model``)."""
    from grasptune.learn.model import load_default_or
    from novel_objects import SHARED_OBJECTS

    names = load_default_or(None).meta["objects"]
    return [SHARED_OBJECTS / f"{name}.obj" for name in names]


def batch(sources: list[Path], out: Path, num_grasps: int) -> tuple[list[Path], float]:
    """Antipodal datasets (no simulation) of every object, and the batch's wall time (s)."""
    from grasptune.batch.objects import batch_objects
    from grasptune.batch.runner import BatchConfig, run_batch
    from grasptune.pipeline import GenerateConfig

    config = BatchConfig(
        GenerateConfig(method="antipodal", num_grasps=num_grasps, seed=0), simulate=None
    )
    result = run_batch(batch_objects(sources), out, config)
    if result.failed:
        errors = {n: result.entries[n]["error"] for n in result.failed}
        print(f"  failed objects (left out): {errors}", flush=True)
    done = sorted(set(result.entries) - set(result.failed))
    return [out / f"{name}.h5" for name in done], result.seconds


def train(datasets: list[Path], out: Path, seed: int) -> float:
    """Train a base model with ``make base-model``'s options and ``seed`` (subsets, views and
    weights); its wall time (s), 0 if cached."""
    from grasptune.learn.stages import DataOptions, train_model
    from grasptune.learn.train import TrainConfig

    if out.exists():
        return 0.0
    started = time.perf_counter()
    train_model(
        datasets,
        out,
        train_config=TrainConfig(epochs=TRAIN_EPOCHS, seed=seed),
        data=DataOptions(**TRAIN_OPTIONS, seed=seed),
    )
    return time.perf_counter() - started


def evaluate(name: str, models: dict[str, Path | None], args, ceiling: int, work: Path) -> dict:
    """Every model's summary on one object's paired trials (``ceiling`` further candidates per
    trial), with paired comparisons against the control."""
    from grasptune.evaluation.statistics import paired_comparison
    from grasptune.evaluation.trials import EvaluateConfig, evaluate_object, load_evaluation_object
    from grasptune.learn.model import load_default_or
    from grasptune.plan.scoring import NetworkScorer
    from novel_objects import object_file

    mesh_path, mass = object_file(name, work)
    config = EvaluateConfig(
        trials=args.trials,
        seed=args.eval_seed,
        ceiling=ceiling,
        physics=args.physics,
        mass=mass,
    )
    scorers = {key: NetworkScorer(load_default_or(path).model) for key, path in models.items()}
    started = time.perf_counter()
    summary = evaluate_object(load_evaluation_object(mesh_path), scorers, config, name=name)
    records = {key: s.pop("records") for key, s in summary.items()}
    paired = {key: paired_comparison(records[CONTROL], records[key]) for key in (SHIPPED, BROADER)}
    paired[BROADER_AGAINST_SHIPPED] = paired_comparison(records[SHIPPED], records[BROADER])
    return {
        "mass": mass,
        "ceiling_k": ceiling,
        "wall_s": time.perf_counter() - started,
        "success": summary,
        "paired": paired,
        "records": records,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--fleet", type=int, default=50, help="fleet objects")
    parser.add_argument("--fleet-grasps", type=int, default=1000, help="grasps per fleet object")
    parser.add_argument("--trials", type=int, default=100)
    parser.add_argument("--ceiling", type=int, default=6)
    parser.add_argument("--physics", default="perturbed")
    parser.add_argument("--seed", type=int, default=0, help="training seed of both models")
    parser.add_argument("--eval-seed", type=int, default=1000)
    parser.add_argument(
        "--novel", nargs="*", default=None, help="default: the fine-tuning benchmark's"
    )
    parser.add_argument(
        "--regression", nargs="*", default=None, help="default: the fine-tuning benchmark's"
    )
    parser.add_argument("--tag", default="fleet_base", help="name of the results files")
    add_record_options(parser, "fleet_base")
    args = parser.parse_args()
    code = snapshot()
    sys.path.insert(0, str(Path(__file__).parent))
    from finetune import NOVEL, REGRESSION
    from novel_objects import fleet

    novel = list(NOVEL) if args.novel is None else args.novel
    regression = list(REGRESSION) if args.regression is None else args.regression
    work = args.out / "fleet_work"
    work.mkdir(parents=True, exist_ok=True)
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=REPO_ROOT
    ).stdout.strip()
    results: dict = {
        "command": " ".join(["benchmarks/fleet_base.py", *sys.argv[1:]]),
        "commit": commit,
        "trials": args.trials,
        "ceiling_k": args.ceiling,
        "physics": args.physics,
        "eval_seed": args.eval_seed,
        "models": [SHIPPED, CONTROL, BROADER],
        "train": {**TRAIN_OPTIONS, "epochs": TRAIN_EPOCHS, "seed": args.seed},
        "novel": {},
        "regression": {},
    }

    print("batch: base set", flush=True)
    base_data, base_wall = batch(base_set(), work / "base", BASE_GRASPS)
    print(f"  {len(base_data)} objects in {base_wall:.0f} s", flush=True)
    print(f"batch: fleet of {args.fleet}", flush=True)
    fleet_data, fleet_wall = batch(fleet(args.out, args.fleet), work / "fleet", args.fleet_grasps)
    print(f"  {len(fleet_data)} objects in {fleet_wall:.0f} s", flush=True)
    results["batch"] = {
        "base set": {"objects": len(base_data), "grasps": BASE_GRASPS, "wall_s": base_wall},
        "fleet": {"objects": len(fleet_data), "grasps": args.fleet_grasps, "wall_s": fleet_wall},
    }

    models: dict[str, Path | None] = {
        SHIPPED: None,
        CONTROL: work / f"base_set_s{args.seed}.pt",
        BROADER: work / f"base_set_fleet{len(fleet_data)}_s{args.seed}.pt",
    }
    results["training"] = {}
    for key, data in ((CONTROL, base_data), (BROADER, base_data + fleet_data)):
        print(f"train: {key} ({len(data)} objects)", flush=True)
        wall = train(data, models[key], args.seed)
        from grasptune.learn.model import load_default_or

        meta = load_default_or(models[key]).meta
        results["training"][key] = {
            "objects": len(data),
            "wall_s": wall,
            "examples": sum(meta["class_counts"].values()),
            "validation": meta["history"][-1],
        }
        print(f"  {wall:.0f} s", flush=True)
        _write(args.out, args.tag, results)

    for group, names in (("novel", novel), ("regression", regression)):
        for name in names:
            print(f"{group} {name}", flush=True)
            ceiling = args.ceiling if group == "novel" else 0
            entry = evaluate(name, models, args, ceiling, args.out / "finetune_work")
            results[group][name] = entry
            print(
                "  "
                + ", ".join(
                    f"{k} {s['successes']} (gap {s['ranking_gap']})"
                    for k, s in entry["success"].items()
                ),
                flush=True,
            )
            _write(args.out, args.tag, results)

    from grasptune.evaluation.statistics import pooled_comparison

    results["pooled"] = {
        key: pooled_comparison(e["paired"][key] for e in results["novel"].values())
        for key in (SHIPPED, BROADER, BROADER_AGAINST_SHIPPED)
    }
    _write(args.out, args.tag, results)
    print(markdown(results))
    if not args.no_record:
        record_section(args.record_as, markdown(results), command_line(__file__), snapshot=code)
    return 0


def _write(out: Path, tag: str, results: dict) -> None:
    (out / f"{tag}.json").write_text(json.dumps(results, indent=1, default=str) + "\n")


def markdown(results: dict) -> str:
    """The run's tables."""
    b = results["batch"]
    lines = [
        f"`{results['command']}` at commit {results['commit']}: {results['trials']} paired trials "
        f"per object, {results['physics']} physics, ceiling K = {results['ceiling_k']}, "
        f"evaluation seed {results['eval_seed']}, training seed {results['train']['seed']}.",
        "",
        "| batch (antipodal, no simulation) | objects | grasps each | seconds | objects/h |",
        "|---|---|---|---|---|",
    ]
    for key, row in b.items():
        rate = 3600 * row["objects"] / row["wall_s"] if row["wall_s"] else float("nan")
        lines.append(
            f"| {key} | {row['objects']} | {row['grasps']:,} | {row['wall_s']:.0f} | {rate:.0f} |"
        )
    lines += ["", "| model | objects | training s | examples |", "|---|---|---|---|"]
    for key, row in results["training"].items():
        lines.append(f"| {key} | {row['objects']} | {row['wall_s']:.0f} | {row['examples']} |")
    models = results["models"]
    lines += [
        "",
        "Success, ceiling and ranking gap per model (objects of the base set: no further "
        f"candidates, no ceiling); p: McNemar exact, paired with the `{CONTROL}` model (the "
        "control).",
        "",
        "| object (mass) | ceiling | "
        + " | ".join(f"{m} | gap" for m in models)
        + " | p (fleet) |",
        "|---|---|" + "---|---|" * len(models) + "---|",
    ]
    for group in ("novel", "regression"):
        for name, entry in results[group].items():
            s = entry["success"]
            mass = entry["mass"]
            label = f"{name} ({'density' if mass is None else f'{1000 * mass:.0f} g'})"
            if group == "regression":
                label += ", base set"
            ceiling = max(v["ceiling_trials"] for v in s.values()) if entry["ceiling_k"] else "–"
            cells = [label, str(ceiling)]
            for m in models:
                cells += [str(s[m]["successes"]), str(s[m]["ranking_gap"])]
            fleet_pair = entry["paired"][BROADER]
            flag = " ⚠" if fleet_pair["regression"] else ""
            cells.append(f"{fleet_pair['p_value']:.2g}{flag}")
            lines.append("| " + " | ".join(cells) + " |")
    if results.get("pooled"):
        lines += [
            "",
            "Pooled over the novel objects, paired trials won / lost against the control (the "
            "last line: the fleet model against the shipped one):",
            "",
        ]
        for key, p in results["pooled"].items():
            lines.append(f"- {key}: +{p['gains']} / −{p['losses']}, p = {p['p_value']:.2g}")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    raise SystemExit(main())
