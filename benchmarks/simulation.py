"""Benchmark of ``grasptune simulate``: trial throughput, and the failure rate at 25 N per method.

For every object mesh in a folder it generates 6,500 grasps with the orientation method and with
the antipodal baseline (``grasptune.pipeline.generate``), decomposes the object with a cold cache
(time, part count and how far the parts bulge out of the mesh), and simulates every grasp of both
datasets (``grasptune.sim.runner.simulate``, 2 threads), recording trials/s, steps/s, the share
of time spent stepping physics, the held rate and the count of every outcome. The paper's claim
is printed side by side: the fraction of antipodal and of orientation-sampled grasps that fail at
25 N. One PNG per object shows the force-closure quality before and the rescored quality after.

On the first object it also measures the engines against each other in the same run: a plain
Python ``mj_step`` loop, ``mujoco.rollout`` on one thread and on two.

Timings are reported, never asserted. Run from the repository root (2 cores: nothing else
running)::

    .venv/bin/python benchmarks/simulation.py --only 006_mustard_bottle 024_bowl
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from record import add_record_options, command_line, record_section, snapshot

REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_OBJECTS = REPO_ROOT.parent / "shared" / "objects"
DEFAULT_OUT = REPO_ROOT / "benchmarks" / "results"
METHODS = ("antipodal", "orientation")
TARGET_TRIALS_PER_S = 150.0
PAPER_FAILED = 35_659 / 84_500  # 13 YCB objects x 6,500 antipodal grasps
#: Outcomes decided in the close phase, the paper's "failed after closing".
CLOSE_FAILURES = ("escaped", "no_stall", "pushed", "turned")


def find_objects(folder: Path, only: list[str] | None) -> list[Path]:
    objects = sorted(folder.glob("*.obj"))
    if only:
        objects = [p for p in objects if p.stem in only]
        missing = set(only) - {p.stem for p in objects}
        if missing:
            raise SystemExit(f"not found in {folder}: {', '.join(sorted(missing))}")
    return objects


def engine_probe(dataset: Path, trials: int) -> dict[str, float]:
    """Trials/s of the plain step loop and of rollout on 1 and 2 threads, same trials."""
    from grasptune.io.dataset import read_gripper, read_mesh, read_scores
    from grasptune.sim.decompose import decompose
    from grasptune.sim.engine import RolloutEngine, run_trial_loop
    from grasptune.sim.protocol import DEFAULT_DENSITY, SimProtocol
    from grasptune.sim.scene import build_scene, object_inertia
    from grasptune.sim.trial import make_setup

    mesh, gripper, scores = read_mesh(dataset), read_gripper(dataset), read_scores(dataset)
    scene = build_scene(
        decompose(mesh), object_inertia(mesh, density=DEFAULT_DENSITY), gripper, SimProtocol()
    )
    setup = make_setup(
        scores["poses"][:trials], scores["finger_travel"][:trials], gripper.max_opening
    )
    rates = {}
    start = time.perf_counter()
    reference = run_trial_loop(scene, setup)
    rates["python mj_step loop"] = trials / (time.perf_counter() - start)
    for threads in (1, 2):
        start = time.perf_counter()
        out = RolloutEngine(threads=threads).run(scene, setup)
        rates[f"rollout, {threads} thread{'s' * (threads > 1)}"] = trials / (
            time.perf_counter() - start
        )
        if not np.array_equal(out.failure, reference.failure):
            raise RuntimeError("the batched engine disagrees with the plain step loop")
    return rates


def plot_rescore(name: str, data: dict[str, dict[str, np.ndarray]], out_dir: Path) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(data), figsize=(5.2 * len(data), 3.6), squeeze=False)
    bins = np.linspace(0, 1, 26)
    for ax, (method, d) in zip(axes[0], data.items()):
        held = d["held"]
        ax.hist(d["fc_quality"], bins=bins, alpha=0.55, label=f"force closure (all {len(held)})")
        ax.hist(
            d["score"][held],
            bins=bins,
            alpha=0.55,
            label=f"rescored ({held.sum()} held, {(~held).sum()} removed)",
        )
        ax.set_title(f"{name}: {method}")
        ax.set_xlabel("quality (1 - mu/2 before; x asymmetry x motion after)")
        ax.set_ylabel("grasps")
        ax.legend(fontsize=8)
    fig.tight_layout()
    path = out_dir / f"{name}_rescore.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path.name


def benchmark_object(obj: Path, work: Path, args: argparse.Namespace) -> dict[str, Any]:
    from grasptune.io.dataset import read_mesh, read_scores, read_sim
    from grasptune.pipeline import GenerateConfig, generate
    from grasptune.sim.decompose import decompose, outward_deviation
    from grasptune.sim.runner import SimulateConfig, simulate
    from grasptune.sim.scoring import force_closure_quality

    row: dict[str, Any] = {"object": obj.stem}
    datasets = {}
    for method in METHODS:
        out = work / f"{obj.stem}_{method}.h5"
        config = GenerateConfig(method=method, num_grasps=args.num_grasps, seed=args.seed)
        generate(obj, out, config, overwrite=True)
        datasets[method] = out
    mesh = read_mesh(datasets["orientation"])
    parts = decompose(mesh)  # cold: the cache folder is fresh for this run
    deviation = outward_deviation(mesh, parts)
    row["parts"] = len(parts)
    row["decompose_s"] = parts.seconds if not parts.cached else None
    row["bulge_p95_mm"] = float(np.percentile(deviation, 95) * 1000) if len(deviation) else 0.0
    row["bulge_max_mm"] = float(deviation.max() * 1000) if len(deviation) else 0.0
    plots = {}
    for method, path in datasets.items():
        config = SimulateConfig(workers=args.workers, limit=args.trials)
        result = simulate(path, config)
        sim = read_sim(path)
        scores = read_scores(path)
        n = len(result.outcomes)
        t = result.timings
        setup_s = t["total"] - t.get("simulate.physics", 0.0)
        counts = result.outcomes.reasons()
        started = n - counts["blocked"]
        close_failed = sum(counts[k] for k in CLOSE_FAILURES)
        row[method] = {
            "trials": n,
            "started": started,
            "failed_after_closing": close_failed / max(started, 1),
            "failed_started": (started - counts["held"]) / max(started, 1),
            "held_rate": result.held_rate,
            "failed_rate": 1.0 - result.held_rate,
            "outcomes": result.outcomes.reasons(),
            "trials_per_s": result.trials_per_second,
            "steps_per_s": result.steps_per_second,
            "physics_share": t.get("simulate.physics", 0.0) / t["total"],
            "setup_s": setup_s,
            "wall_s": t["total"],
            "mean_score": float(result.score.mean()),
            "mean_fc_quality": float(force_closure_quality(scores["min_friction"][:n]).mean()),
        }
        plots[method] = {
            "held": sim["held"][:n],
            "score": sim["score"][:n],
            "fc_quality": force_closure_quality(scores["min_friction"][:n]),
        }
    row["plot"] = plot_rescore(obj.stem, plots, args.out_dir)
    return row


def print_table(rows: list[dict[str, Any]], probe: dict[str, float] | None) -> str:
    lines = []
    head = (
        "| object | parts | CoACD s | bulge p95 / max mm | trials/s | steps/s | physics share "
        "| blocked a / o | failed after closing a / o | failed in all a / o |"
    )
    lines.append(head)
    lines.append("|" + "---|" * 10)

    def pair(r, key):
        return f"{r['antipodal'][key]:.1%} / {r['orientation'][key]:.1%}"

    for r in rows:
        a, o = r["antipodal"], r["orientation"]
        dec = f"{r['decompose_s']:.1f}" if r["decompose_s"] is not None else "cached"
        lines.append(
            f"| {r['object']} | {r['parts']} | {dec} | {r['bulge_p95_mm']:.1f} / "
            f"{r['bulge_max_mm']:.1f} | {o['trials_per_s']:.0f} | {o['steps_per_s']:,.0f} | "
            f"{o['physics_share']:.0%} | {a['outcomes']['blocked'] / a['trials']:.1%} / "
            f"{o['outcomes']['blocked'] / o['trials']:.1%} | {pair(r, 'failed_after_closing')} | "
            f"{pair(r, 'failed_rate')} |"
        )
    if rows:

        def total(method, names):
            return sum(r[method]["outcomes"][k] for r in rows for k in names)

        def share(method, names, of):
            return total(method, names) / max(1, sum(r[method][of] for r in rows))

        every = list(rows[0]["orientation"]["outcomes"])
        failed = [k for k in every if k != "held"]
        rates = [r[m]["trials_per_s"] for r in rows for m in METHODS]
        lines.append(
            f"| **all {len(rows)}** | {np.mean([r['parts'] for r in rows]):.0f} | "
            f"max {max((r['decompose_s'] or 0) for r in rows):.1f} | | "
            f"{min(rates):.0f}-{max(rates):.0f} | | "
            f"{np.mean([r['orientation']['physics_share'] for r in rows]):.0%} | "
            f"{share('antipodal', ['blocked'], 'trials'):.1%} / "
            f"{share('orientation', ['blocked'], 'trials'):.1%} | "
            f"**{share('antipodal', CLOSE_FAILURES, 'started'):.1%} / "
            f"{share('orientation', CLOSE_FAILURES, 'started'):.1%}** | "
            f"{share('antipodal', failed, 'trials'):.1%} / "
            f"{share('orientation', failed, 'trials'):.1%} |"
        )
    lines.append("")
    lines.append(
        f"Paper: {PAPER_FAILED:.1%} of 84,500 antipodal grasps failed after closing. Here "
        "'failed after closing' counts escaped, no_stall, pushed and turned among the trials "
        "that could start (not blocked); 'failed in all' counts every outcome but held."
    )
    lines.append("")
    outcome_names = list(rows[0]["orientation"]["outcomes"]) if rows else []
    lines.append(
        "| object | method | " + " | ".join(outcome_names) + " | mean fc quality | mean rescored |"
    )
    lines.append("|" + "---|" * (len(outcome_names) + 4))
    for r in rows:
        for m in METHODS:
            d = r[m]
            shares = " | ".join(f"{d['outcomes'][k] / d['trials']:.1%}" for k in outcome_names)
            lines.append(
                f"| {r['object']} | {m} | {shares} | {d['mean_fc_quality']:.3f} | "
                f"{d['mean_score']:.3f} |"
            )
    if probe:
        lines.append("")
        lines.append("| engine (same trials, same run) | trials/s | ratio to the step loop |")
        lines.append("|---|---|---|")
        base = probe["python mj_step loop"]
        for k, v in probe.items():
            lines.append(f"| {k} | {v:.0f} | {v / base:.2f}x |")
    text = "\n".join(lines)
    print(text)
    return text


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--objects", type=Path, default=DEFAULT_OBJECTS)
    parser.add_argument("--only", nargs="+", metavar="NAME")
    parser.add_argument("--num-grasps", type=int, default=6500)
    parser.add_argument("--trials", type=int, default=None, help="simulate only the first N")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--probe-trials", type=int, default=300)
    parser.add_argument("--out-dir", type=Path, default=DEFAULT_OUT)
    add_record_options(parser, "simulation")
    args = parser.parse_args(argv)
    started = snapshot()
    args.out_dir.mkdir(parents=True, exist_ok=True)
    work = args.out_dir / "simulation_work"
    work.mkdir(exist_ok=True)
    cache = work / "cache"
    if cache.exists():
        import shutil

        shutil.rmtree(cache)
    os.environ["GRASPTUNE_CACHE"] = str(cache)
    objects = find_objects(args.objects, args.only)
    rows, probe = [], None
    for i, obj in enumerate(objects):
        start = time.perf_counter()
        rows.append(benchmark_object(obj, work, args))
        print(
            f"[{i + 1}/{len(objects)}] {obj.stem}: {time.perf_counter() - start:.0f}s", flush=True
        )
        if i == 0 and args.probe_trials:
            probe = engine_probe(work / f"{obj.stem}_orientation.h5", args.probe_trials)
    text = print_table(rows, probe)
    (args.out_dir / "simulation.md").write_text(text + "\n")
    meta = {
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "cpus": os.cpu_count(),
        "args": {k: str(v) for k, v in vars(args).items()},
    }
    with open(args.out_dir / "simulation.json", "w") as f:
        json.dump({"meta": meta, "objects": rows, "engine_probe": probe}, f, indent=2)
    if not args.no_record:
        record_section(args.record_as, text, command_line(__file__, argv), snapshot=started)
    return 0


if __name__ == "__main__":
    sys.exit(main())
