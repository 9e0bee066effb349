"""Benchmark of fine-tuning: grasp success in simulation before and after, per novel object.

The paper's table (real robot, 3 trials per object, before/after fine-tuning) in simulation with
many more trials. For every novel object (left out of the base model's training set):

* fine-tunes the base model on the object's data, three ways (the ablation):
  (a) antipodal grasps + force-closure labels, (b) orientation-sampled + force closure,
  (c) orientation-sampled + force closure + simulation rescoring (the method); each fine-tune is
  timed;
* evaluates, paired (same poses, same views, same candidates), the base model, (a), (b), (c) and a
  reference ranking by force closure on the true mesh, ``--trials`` per object
  (:mod:`grasptune.learn.evaluate`);
* then evaluates every (c) model and the base model on objects of the base set to show whether
  fine-tuning on one object costs the others (> 5 points is a regression).

The datasets come from ``benchmarks/results/simulation_work/`` (``benchmarks/simulation.py``
leaves them there: 6,500 grasps per object and method, simulated at 25 N); missing ones are made
with the same settings. Timings are reported, never asserted. Run from the repository root with
nothing else running (2 cores)::

    .venv/bin/python benchmarks/finetune.py --trials 30
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_OBJECTS = REPO_ROOT.parent / "shared" / "objects"
DEFAULT_OUT = REPO_ROOT / "benchmarks" / "results"
NOVEL = ("006_mustard_bottle", "010_potted_meat_can", "048_hammer", "061_foam_brick", "065-a_cups")
REGRESSION = ("002_master_chef_can", "005_tomato_soup_can", "009_gelatin_box", "013_apple")
VARIANTS = {
    "a_antipodal_fc": ("antipodal", "friction"),
    "b_orientation_fc": ("orientation", "friction"),
    "c_orientation_fc_sim": ("orientation", "auto"),
}
REGRESSION_POINTS = 0.05


def dataset(work: Path, objects: Path, name: str, method: str) -> Path:
    """The object's dataset for ``method`` with simulation scores (made when missing)."""
    from grasptune.io.dataset import sim_groups
    from grasptune.pipeline import GenerateConfig, generate
    from grasptune.sim.runner import SimulateConfig, simulate

    path = work / f"{name}_{method}.h5"
    if not path.exists():
        print(f"  generating {path.name}", flush=True)
        generate(objects / f"{name}.obj", path, GenerateConfig(method=method))
    if not sim_groups(path):
        print(f"  simulating {path.name}", flush=True)
        simulate(path, SimulateConfig())
    return path


def rate(summary: dict) -> str:
    lo, hi = summary["ci95"]
    share = f"{summary['success_rate']:.0%}, {lo:.0%}–{hi:.0%}"
    return f"{summary['successes']}/{summary['trials']} ({share})"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--objects", type=Path, default=DEFAULT_OBJECTS)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--base", type=Path, default=None, help="default: the shipped model")
    parser.add_argument("--novel", nargs="*", default=list(NOVEL))
    parser.add_argument("--regression", nargs="*", default=list(REGRESSION))
    parser.add_argument("--trials", type=int, default=30)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--variants", nargs="*", default=list(VARIANTS))
    args = parser.parse_args()

    from grasptune.learn.evaluate import (
        EvaluateConfig,
        ForceClosureScorer,
        NetworkScorer,
        evaluate_object,
        load_evaluation_object,
    )
    from grasptune.learn.stages import DataOptions, finetune_model, load_default_or

    work = args.out / "simulation_work"
    models_dir = args.out / "finetune_models"
    work.mkdir(parents=True, exist_ok=True)
    models_dir.mkdir(parents=True, exist_ok=True)
    base = load_default_or(args.base)
    config = EvaluateConfig(trials=args.trials, seed=args.seed)
    results: dict = {
        "machine": {"platform": platform.platform(), "python": sys.version.split()[0]},
        "base": str(base.path),
        "base_objects": base.meta.get("objects", []),
        "trials": args.trials,
        "seed": args.seed,
        "novel": {},
        "regression": {},
    }
    tuned_c: dict[str, object] = {}
    for name in args.novel:
        print(f"{name}", flush=True)
        if name in results["base_objects"]:
            print(f"  warning: {name} is in the base model's training set", flush=True)
        entry: dict = {"finetune": {}}
        scorers = {"base": NetworkScorer(base.model)}
        for variant in args.variants:
            method, labels = VARIANTS[variant]
            path = dataset(work, args.objects, name, method)
            out = models_dir / f"{name}_{variant}.pt"
            started = time.perf_counter()
            result = finetune_model(
                [path],
                out,
                base=base.path,
                data=DataOptions(labels=labels),
                overwrite=True,
            )
            wall = time.perf_counter() - started
            last = result.history[-1]
            entry["finetune"][variant] = {
                "wall_s": wall,
                "labels": result.meta["sources"][0]["labels"],
                "grasps": result.meta["sources"][0]["grasps"],
                "classes": result.meta["sources"][0]["classes"],
                "val": last["val"],
                "replay_val": last["replay_val"],
            }
            print(
                f"  fine-tune {variant}: {wall:.0f} s, val bal.acc "
                f"{last['val']['balanced_accuracy']:.3f}, replay bal.acc "
                f"{last['replay_val']['balanced_accuracy']:.3f}",
                flush=True,
            )
            loaded = load_default_or(out)
            scorers[variant] = NetworkScorer(loaded.model)
            if variant == "c_orientation_fc_sim":
                tuned_c[name] = loaded.model
        scorers["force_closure_truth"] = ForceClosureScorer()
        mesh = load_evaluation_object(args.objects / f"{name}.obj")
        started = time.perf_counter()
        summary = evaluate_object(mesh, scorers, config, name=name)
        entry["evaluate_wall_s"] = time.perf_counter() - started
        for scorer_name, s in summary.items():
            s.pop("records")
            print(f"  {scorer_name}: {rate(s)} {s['reasons']}", flush=True)
        entry["success"] = summary
        results["novel"][name] = entry
        write(args.out, results)

    if tuned_c and args.regression:
        scorers = {"base": NetworkScorer(base.model)}
        scorers.update({f"tuned_{n}": NetworkScorer(m) for n, m in tuned_c.items()})
        for name in args.regression:
            print(f"regression {name}", flush=True)
            mesh = load_evaluation_object(args.objects / f"{name}.obj")
            summary = evaluate_object(mesh, scorers, config, name=name)
            for scorer_name, s in summary.items():
                s.pop("records")
                print(f"  {scorer_name}: {rate(s)}", flush=True)
            results["regression"][name] = summary
            write(args.out, results)
    write(args.out, results)
    return 0


def write(out: Path, results: dict) -> None:
    (out / "finetune.json").write_text(json.dumps(results, indent=2) + "\n")
    (out / "finetune.md").write_text(markdown(results))


def markdown(results: dict) -> str:
    lines = [
        f"Grasp success in simulation, {results['trials']} trials per object, seed "
        f"{results['seed']} (paired: every model meets the same poses and views).",
        "",
        "| novel object | base | (a) antipodal+FC | (b) orientation+FC | (c) +simulation | "
        "FC on truth | fine-tune (c) |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, entry in results["novel"].items():
        s = entry["success"]

        def cell(key: str, s=s) -> str:
            return rate(s[key]) if key in s else "–"

        ft = entry["finetune"].get("c_orientation_fc_sim", {})
        lines.append(
            f"| {name} | {cell('base')} | {cell('a_antipodal_fc')} | {cell('b_orientation_fc')}"
            f" | {cell('c_orientation_fc_sim')} | {cell('force_closure_truth')} | "
            f"{ft.get('wall_s', float('nan')):.0f} s |"
        )
    if results["regression"]:
        tuned = [k for k in next(iter(results["regression"].values())) if k != "base"]
        lines += [
            "",
            "Other objects (in the base set): base model against each (c) model "
            f"(regression: more than {REGRESSION_POINTS:.0%} lower).",
            "",
            "| object | base | " + " | ".join(t.removeprefix("tuned_") for t in tuned) + " |",
            "|---|---|" + "---|" * len(tuned),
        ]
        for name, s in results["regression"].items():
            b = s["base"]["success_rate"]
            cells = []
            for t in tuned:
                r = s[t]["success_rate"]
                flag = " ⚠" if r < b - REGRESSION_POINTS else ""
                cells.append(f"{r:.0%}{flag}")
            lines.append(f"| {name} | {b:.0%} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    raise SystemExit(main())
