"""Benchmark of fine-tuning: success, ceiling and ranking gap before and after, per novel object.

For every novel object (not in the base model's training set: the five shared scans held out of
it and procedurally generated pybullet objects), with its real mass (published YCB masses; the
URDF's for pybullet objects):

* generates 6,500 grasps (orientation method, ``--mass``) and simulates them at 25 N;
* fine-tunes the base model on them, once per variant of the fine-tuning data (the ablation):

  - ``dataset``: the dataset's grasps with their simulation labels, no table views;
  - ``views_fc``: + 48 table views' candidates labelled by force closure on the true mesh;
  - ``views_exec_nominal``: + the same candidates executed in MuJoCo at nominal physics;
  - ``views_exec``: + executed under physics drawn per view;
  - ``views_exec_96`` (the default of ``finetune``), ``views_exec_192``: the same with twice
    and four times the table views;
  - ``views_fc_96``, ``views_exec_96_nominal``: ``views_fc`` and ``views_exec_nominal`` with
    the default's 96 views (the ablation at the default's size);
  - ``views_exec_rank``: ``views_exec`` plus the within-view ranking loss (``rank_weight`` 1);
  - ``views_exec_96_distill``: ``views_exec_96`` with the replay's targets the base model's own
    predictions (``replay_distill`` 1);
  - ``views_exec_2x48``: ``finetune --rounds 2``: two chained fine-tunes of 48 new views each,
    the second starting from the first's model, whose picks choose its views' top candidates
    (as many executions as ``views_exec_96``, labelling the picks the fine-tuned model makes);
  - ``views_exec_3x32``: ``finetune --rounds 3``, three rounds of 32 views;
  - ``views_exec_96_slip3``: ``views_exec_96`` with a held pick whose object slid more than
    3 mm in the fingers labelled mid, not good (``scene_slip_mid``);
  - ``views_exec_96_gravity``: ``views_exec_96`` with the network's gravity input added
    (``finetune_model(gravity_input=True)``);
  - ``views_exec_24x4``, ``views_exec_48x2``: as many executions as ``views_exec_96``, on
    fewer views, each view's candidates picked under 4 (2) physics draws
    (``DataOptions.scene_draws``);
  - ``views_exec_96_6ep``: ``views_exec_96`` trained for 6 epochs (as many as the two rounds);
  - ``views_exec_96_centreline``: ``views_exec_96`` on a dataset generated with the labels
    before issue 15 (``generate --contacts centre-line --normal-radius 0``: contacts where the
    closing axis meets the surface, each with its triangle's normal), the A/B of the labels;

  with ``--seeds``, each variant is fine-tuned once per seed (views, validation split,
  shuffling and dropout), and every model meets the same evaluation trials: a fine-tune's
  result varies from seed to seed by several points, which one seed cannot tell from a change;

* evaluates the base model and every fine-tuned one on the same ``--trials`` trials (paired:
  same poses, views, candidates and physics), under ``--physics`` (``perturbed`` by default:
  friction, mass, force cap, camera and depth noise drawn per trial from ranges wider than the
  training's), executing ``--ceiling`` further candidates per trial for the ceiling and the
  ranking gap (:mod:`grasptune.evaluation.trials`); McNemar's exact test per object and pooled;
* evaluates the base model and each object's ``--headline`` models (``views_exec_96`` by default)
  on objects of the base set (the replay must hold them).

Training scenes use the generators ``default_rng(seed + i)`` of ``finetune``; the evaluation uses
``default_rng([eval_seed, trial])`` with ``--eval-seed`` (default 1000) so no evaluation trial
reuses a training scene's stream. Timings are reported, never asserted. Run from the repository
root with nothing else running (2 cores)::

    .venv/bin/python benchmarks/finetune.py --trials 100
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

from record import add_record_options, command_line, record_section, snapshot

REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_OUT = REPO_ROOT / "benchmarks" / "results"
NOVEL = (
    "006_mustard_bottle",
    "010_potted_meat_can",
    "048_hammer",
    "061_foam_brick",
    "065-a_cups",
    "pybullet_000",
    "pybullet_003",
    "pybullet_009",
)
REGRESSION = ("005_tomato_soup_can", "009_gelatin_box", "013_apple", "037_scissors")
EXECUTED = {"scene_labels": "executed", "scene_physics": "training"}
"""Table-view candidates executed in MuJoCo under physics drawn per view."""
VARIANTS = {
    "dataset": {"scene_views": 0},
    "views_fc": {"scene_labels": "force-closure", "scene_views": 48},
    "views_exec_nominal": {
        "scene_labels": "executed",
        "scene_physics": "nominal",
        "scene_views": 48,
    },
    "views_exec": {**EXECUTED, "scene_views": 48},
    "views_exec_96": {**EXECUTED, "scene_views": 96},
    "views_fc_96": {"scene_labels": "force-closure", "scene_views": 96},
    "views_exec_96_nominal": {
        "scene_labels": "executed",
        "scene_physics": "nominal",
        "scene_views": 96,
    },
    "views_exec_192": {**EXECUTED, "scene_views": 192},
    "views_exec_rank": {**EXECUTED, "scene_views": 48, "train": {"rank_weight": 1.0}},
    "views_exec_96_distill": {**EXECUTED, "scene_views": 96, "train": {"replay_distill": 1.0}},
    "views_exec_2x48": {**EXECUTED, "scene_views": 96, "rounds": 2},
    "views_exec_3x32": {**EXECUTED, "scene_views": 96, "rounds": 3},
    "views_exec_96_slip3": {**EXECUTED, "scene_views": 96, "scene_slip_mid": 0.003},
    "views_exec_96_gravity": {**EXECUTED, "scene_views": 96, "gravity_input": True},
    "views_exec_24x4": {**EXECUTED, "scene_views": 24, "scene_draws": 4},
    "views_exec_48x2": {**EXECUTED, "scene_views": 48, "scene_draws": 2},
    "views_exec_96_6ep": {**EXECUTED, "scene_views": 96, "train": {"epochs": 6}},
    "views_exec_96_centreline": {**EXECUTED, "scene_views": 96, "contacts": "centre-line"},
}
HEADLINE = "views_exec_96"
STAGE = ("train", "rounds", "gravity_input", "contacts")
"""Keys of a variant that are not :class:`DataOptions` fields."""


def dataset(work: Path, name: str, contacts: str = "pads") -> tuple[Path, Path, float | None]:
    """The object's mesh, its simulated orientation dataset (made when missing) and mass.

    ``contacts`` "centre-line" makes the dataset with the labels before issue 15: centre-line
    contacts with their triangles' normals (``normal_radius`` 0)."""
    from grasptune.io.dataset import sim_groups
    from grasptune.pipeline import GenerateConfig, generate
    from grasptune.sim.runner import SimulateConfig, simulate
    from novel_objects import object_file

    mesh, mass = object_file(name, work)
    suffix = "" if contacts == "pads" else "_centreline"
    path = work / f"{name}_orientation_mass{suffix}.h5"
    if not path.exists():
        print(f"  generating {path.name} (mass {mass} kg)", flush=True)
        options = {} if contacts == "pads" else {"contact_model": contacts, "normal_radius": 0.0}
        generate(mesh, path, GenerateConfig(mass=mass, **options))
    if not sim_groups(path):
        print(f"  simulating {path.name}", flush=True)
        simulate(path, SimulateConfig())
    return mesh, path, mass


def rate(summary: dict) -> str:
    lo, hi = summary["ci95"]
    return f"{summary['successes']}/{summary['trials']} ({lo:.0%}–{hi:.0%})"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--base", type=Path, default=None, help="default: the shipped model")
    parser.add_argument("--novel", nargs="*", default=list(NOVEL))
    parser.add_argument("--regression", nargs="*", default=list(REGRESSION))
    parser.add_argument("--trials", type=int, default=100)
    parser.add_argument("--ceiling", type=int, default=6)
    parser.add_argument("--physics", default="perturbed")
    parser.add_argument("--seed", type=int, default=0, help="fine-tuning seed")
    parser.add_argument(
        "--seeds",
        type=int,
        nargs="+",
        default=None,
        help="several fine-tuning seeds: one model per variant and seed, each evaluated on the "
        "same trials (columns VARIANT@SEED); overrides --seed",
    )
    parser.add_argument("--eval-seed", type=int, default=1000)
    parser.add_argument("--variants", nargs="*", default=list(VARIANTS))
    parser.add_argument(
        "--headline",
        nargs="+",
        default=[HEADLINE],
        choices=list(VARIANTS),
        help=f"the variants whose models are checked on the base set (default {HEADLINE})",
    )
    parser.add_argument("--tag", default="finetune", help="name of the results files")
    add_record_options(parser, "finetune")
    args = parser.parse_args()
    code = snapshot()  # the code this run measures, taken before it starts
    seeds = args.seeds or [args.seed]
    # one model per variant and seed; a single seed keeps the variant's name as its key
    model_of = {
        (v if len(seeds) == 1 else f"{v}@{seed}"): (v, seed)
        for v in args.variants
        for seed in seeds
    }
    keys = list(model_of)
    sys.path.insert(0, str(Path(__file__).parent))

    from grasptune.evaluation.statistics import paired_comparison, pooled_comparison
    from grasptune.evaluation.trials import EvaluateConfig, evaluate_object, load_evaluation_object
    from grasptune.learn.model import load_default_or
    from grasptune.learn.stages import DataOptions, finetune_model
    from grasptune.learn.train import FINETUNE_DEFAULTS
    from grasptune.plan.scoring import NetworkScorer
    from novel_objects import object_file

    work = args.out / "finetune_work"
    work.mkdir(parents=True, exist_ok=True)
    base = load_default_or(args.base)
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=REPO_ROOT
    ).stdout.strip()
    results: dict = {
        "command": " ".join(["benchmarks/finetune.py", *sys.argv[1:]]),
        "commit": commit,
        "machine": {"platform": platform.platform(), "python": sys.version.split()[0]},
        "base": str(base.path),
        "trials": args.trials,
        "ceiling_k": args.ceiling,
        "physics": args.physics,
        "seed": seeds if len(seeds) > 1 else seeds[0],
        "eval_seed": args.eval_seed,
        "variants": keys,
        "headline": args.headline,
        "novel": {},
        "regression": {},
    }
    headline: dict[str, object] = {}
    for name in args.novel:
        print(name, flush=True)
        if name in base.meta.get("objects", []):
            print(f"  warning: {name} is in the base model's training set", flush=True)
        mesh_path, path, mass = dataset(work, name)
        entry: dict = {"mass": mass, "finetune": {}}
        scorers = {"base": NetworkScorer(base.model)}
        for key in keys:
            variant, seed = model_of[key]
            out = work / f"{name}_{variant}_s{seed}.pt"
            started = time.perf_counter()
            if not out.exists():
                spec = VARIANTS[variant]
                source_path = path
                if "contacts" in spec:
                    source_path = dataset(work, name, spec["contacts"])[1]
                finetune_model(
                    [source_path],
                    out,
                    base=base.path,
                    train_config=replace(FINETUNE_DEFAULTS, seed=seed, **spec.get("train", {})),
                    data=DataOptions(
                        seed=seed, **{k: v for k, v in spec.items() if k not in STAGE}
                    ),
                    rounds=spec.get("rounds", 1),
                    gravity_input=spec.get("gravity_input", False),
                    overwrite=True,
                )
            loaded = load_default_or(out)
            source = loaded.meta["sources"][0]
            entry["finetune"][key] = {
                "wall_s": time.perf_counter() - started,
                "classes": source["classes"],
                "scene_outcomes": source.get("scene_outcomes"),
            }
            print(f"  fine-tune {key}: {time.perf_counter() - started:.0f} s", flush=True)
            scorers[key] = NetworkScorer(loaded.model)
            if variant in args.headline:
                single = len(args.headline) == 1 and len(seeds) == 1
                headline[name if single else f"{name}:{key}"] = loaded.model
        config = EvaluateConfig(
            trials=args.trials,
            seed=args.eval_seed,
            ceiling=args.ceiling,
            physics=args.physics,
            mass=mass,
        )
        started = time.perf_counter()
        summary = evaluate_object(load_evaluation_object(mesh_path), scorers, config, name=name)
        entry["evaluate_wall_s"] = time.perf_counter() - started
        entry["paired"] = {
            v: paired_comparison(summary["base"]["records"], summary[v]["records"]) for v in keys
        }
        entry["records"] = {k: s.pop("records") for k, s in summary.items()}
        entry["success"] = summary
        for scorer_name, s in summary.items():
            print(
                f"  {scorer_name}: {rate(s)} ceiling {s['ceiling_trials']} gap "
                f"{s['ranking_gap']} {s['reasons']}",
                flush=True,
            )
        results["novel"][name] = entry
        write(args.out, args.tag, results)

    if headline and args.regression:
        scorers = {"base": NetworkScorer(base.model)}
        scorers.update({f"tuned_{n}": NetworkScorer(m) for n, m in headline.items()})
        for name in args.regression:
            print(f"regression {name}", flush=True)
            mesh_path, mass = object_file(name, work)
            config = EvaluateConfig(
                trials=args.trials, seed=args.eval_seed, physics=args.physics, mass=mass
            )
            summary = evaluate_object(load_evaluation_object(mesh_path), scorers, config)
            entry = {
                "mass": mass,
                "paired": {
                    k: paired_comparison(summary["base"]["records"], s["records"])
                    for k, s in summary.items()
                    if k != "base"
                },
            }
            for s in summary.values():
                s.pop("records")
            entry["success"] = summary
            results["regression"][name] = entry
            print("  " + ", ".join(f"{k} {s['successes']}" for k, s in summary.items()))
            write(args.out, args.tag, results)

    results["pooled"] = {
        v: pooled_comparison(e["paired"][v] for e in results["novel"].values()) for v in keys
    }
    write(args.out, args.tag, results)
    print(markdown(results))
    if not args.no_record:
        record_section(args.record_as, markdown(results), command_line(__file__), snapshot=code)
    return 0


def write(out: Path, tag: str, results: dict) -> None:
    (out / f"{tag}.json").write_text(json.dumps(results, indent=1) + "\n")
    (out / f"{tag}.md").write_text(markdown(results))


def closed_share(base: dict, tuned: dict) -> str:
    """Share of the base model's ranking gap that the tuned model closed (gap points)."""
    gap = base["ranking_gap"]
    if gap == 0:
        return "–"
    return f"{(gap - tuned['ranking_gap']) / gap:+.0%}"


def markdown(results: dict) -> str:
    variants = results["variants"]
    lines = [
        f"`{results['command']}` at commit {results['commit']}: {results['trials']} paired trials "
        f"per object, {results['physics']} physics, ceiling K = {results['ceiling_k']}, "
        f"evaluation seed {results['eval_seed']}, fine-tuning seed(s) {results['seed']}.",
        "",
        "Success (95 % CI), ceiling and ranking gap (trials where an executed candidate held "
        "but the pick failed), base model against each fine-tuned variant; each model's "
        "ceiling is its own (its pick and the first K other candidates); p: McNemar exact, "
        "paired with the base.",
        "",
        "| object (mass) | base | ceiling | gap | "
        + " | ".join(f"{v} | ceiling / gap (closed) | p" for v in variants)
        + " |",
        "|---|---|---|---|" + "---|---|---|" * len(variants),
    ]
    for name, entry in results["novel"].items():
        s = entry["success"]
        b = s["base"]
        mass = entry["mass"]
        cells = [
            f"{name} ({'density' if mass is None else f'{1000 * mass:.0f} g'})",
            rate(b),
            f"{b['ceiling_trials']}",
            f"{b['ranking_gap']}",
        ]
        for v in variants:
            t = s[v]
            cells += [
                rate(t),
                f"{t['ceiling_trials']} / {t['ranking_gap']} ({closed_share(b, t)})",
                f"{entry['paired'][v]['p_value']:.2g}",
            ]
        lines.append("| " + " | ".join(cells) + " |")
    split = {
        name: entry["success"]
        for name, entry in results["novel"].items()
        if entry["success"]["base"].get("wider_than_opening", {}).get("trials")
    }
    if split:
        lines += [
            "",
            "Where the resting object was, between pads at its centre of mass, wider than the "
            "gripper opens for every horizontal closing axis (a gripper limit, "
            "`geometry/footprint.py`) and where it was not: successes / ceiling / ranking gap.",
            "",
            "| object | pose | trials | base | " + " | ".join(variants) + " |",
            "|---|---|---|---|" + "---|" * len(variants),
        ]
        for name, s in split.items():
            for key, label in (("wider_than_opening", "wider"), ("within_opening", "within")):
                part = s["base"][key]
                cells = [name, label, str(part["trials"])]
                for scorer in ("base", *variants):
                    p = s[scorer][key]
                    cells.append(f"{p['successes']} / {p['ceiling_trials']} / {p['ranking_gap']}")
                lines.append("| " + " | ".join(cells) + " |")
    if results.get("pooled"):
        lines += ["", "Pooled over the novel objects (paired trials won / lost, against the base):"]
        lines.append("")
        for v, p in results["pooled"].items():
            lines.append(f"- {v}: +{p['gains']} / −{p['losses']}, p = {p['p_value']:.2g}")
    if results["regression"]:
        tuned = [k for k in next(iter(results["regression"].values()))["success"] if k != "base"]
        lines += [
            "",
            "Objects of the base set: the base model against each object's "
            f"{' and '.join(results.get('headline', [HEADLINE]))} model (⚠: a paired loss with "
            "p < 0.05 or more than 5 points).",
            "",
            "| object | base | " + " | ".join(t.removeprefix("tuned_") for t in tuned) + " |",
            "|---|---|" + "---|" * len(tuned),
        ]
        for name, entry in results["regression"].items():
            s = entry["success"]
            cells = []
            for t in tuned:
                flag = " ⚠" if entry["paired"][t]["regression"] else ""
                cells.append(f"{s[t]['successes']}{flag}")
            lines.append(f"| {name} | {s['base']['successes']} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    raise SystemExit(main())
