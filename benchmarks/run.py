"""The whole ``grasptune run`` for one object, mesh to evaluated fine-tuned model, timed per stage.

Runs ``grasptune run OBJECT --out <fresh folder>`` as a child process with the defaults (6,500
grasps, simulation of every grasp at 25 N, fine-tuning of the shipped base model, 30 paired
evaluation trials of base and fine-tuned model, report), then a second time on the same folder
(every stage up to date: the cost of a resumed run). Prints the time of each stage from
``summary.json``, the whole command's wall time (imports included) against the issue's
10-minute target and the paper's 1.2 h for generation alone, the antipodal baseline's
generation time against the method's, and the run's results. Writes ``results/run.{md,json}``.

With ``--captures``, the run starts from RGB-D captures instead: a 32-view plan sized for the
object and a synthetic D435-like capture of the mesh are made first (untimed, as a robot would
deliver them), and ``run`` gets the capture folder, so it reconstructs the mesh before generating
(and evaluates on the true mesh the capture records).

Timings are reported, never asserted. Run from the repository root with nothing else running::

    .venv/bin/python benchmarks/run.py --mass 0.665          # the bundled hammer (make demo)
    .venv/bin/python benchmarks/run.py --captures            # ... from a synthetic capture
    .venv/bin/python benchmarks/run.py --object examples/006_mustard_bottle.obj --mass 0.603
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from record import add_record_options, command_line, record_section, snapshot

REPO_ROOT = Path(__file__).resolve().parent.parent
RESULTS = REPO_ROOT / "benchmarks" / "results"
PAPER_GENERATION_S = 1.2 * 3600  # the paper: 1.2 h of grasp generation per object
TARGET_S = 600.0  # the issue: the whole run in at most 10 minutes


def _commit() -> str:
    try:
        return subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=REPO_ROOT,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def timed_run(command: list[str]) -> float:
    started = time.perf_counter()
    result = subprocess.run(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    elapsed = time.perf_counter() - started
    if result.returncode != 0:
        sys.exit(f"grasptune run failed ({result.returncode}):\n{result.stderr[-3000:]}")
    return elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--object", type=Path, default=REPO_ROOT / "examples/048_hammer.obj")
    parser.add_argument("--trials", type=int, default=30)
    parser.add_argument("--keep", type=Path, help="Keep the run folder here.")
    parser.add_argument("--captures", action="store_true", help="Start from a synthetic capture.")
    add_record_options(parser, None, "run, or run_captures with --captures")
    args, extra = parser.parse_known_args()
    commit = _commit()  # taken now: others may commit while it runs
    started = snapshot()

    grasptune = str(Path(sys.executable).with_name("grasptune"))
    work = Path(tempfile.mkdtemp(prefix="grasptune-run-"))
    run_dir = work / args.object.stem
    source = args.object
    if args.captures:
        from grasptune.io.mesh import load_object

        # in metres, as render-capture will load it (a millimetre mesh is rescaled)
        size = float(np.linalg.norm(load_object(args.object).mesh.extents))
        plan, source = work / "plan.json", work / f"{args.object.stem}_captures"
        for step in (
            ["capture-plan", "--views", "32", "--object-size", f"{size:.3f}", "--out", str(plan)],
            ["render-capture", str(args.object), "--plan", str(plan), "--out", str(source)],
        ):
            subprocess.run([grasptune, *step], check=True, capture_output=True)
    command = [grasptune, "run", str(source), "--out", str(run_dir)]
    command += ["--trials", str(args.trials), *extra]
    print(f"{platform.node()}: {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f}")
    print("$ " + " ".join(command))
    first = timed_run(command)
    second = timed_run(command)
    summary = json.loads((run_dir / "summary.json").read_text())
    report_bytes = (run_dir / "report.html").stat().st_size

    start = "a synthetic 32-view capture of " if args.captures else ""
    lines = [f"commit {commit}, {start}{args.object.name}, {os.cpu_count()} CPUs", ""]
    lines += ["| stage | wall s |", "|---|---|"]
    for name, stage in summary["stages"].items():
        lines.append(f"| {name} | {stage['wall_s']:.1f} |")
    stage_sum = sum(s["wall_s"] for s in summary["stages"].values())
    lines.append(f"| **all stages** | **{stage_sum:.1f}** |")
    lines.append(f"| whole command (imports, start-up) | {first:.1f} |")
    lines.append(f"| second run, every stage up to date | {second:.1f} |")
    lines.append("")
    generation = summary["generate"]["wall_s"]
    lines.append(
        f"- whole run {first / 60:.1f} min against the 10-minute target "
        f"({first / TARGET_S:.2f} of it); the paper's generation alone takes 1.2 h, "
        f"{PAPER_GENERATION_S / first:.0f}x this whole run and "
        f"{PAPER_GENERATION_S / generation:.0f}x this generation ({generation:.1f} s)"
    )
    if summary.get("baseline"):
        base = summary["baseline"]
        lines.append(
            f"- generation of {summary['num_grasps']:,} grasps: method {generation:.1f} s "
            f"(sampling {summary['generate']['sample_s']:.2f} s), antipodal baseline "
            f"{base['wall_s']:.1f} s (sampling {base['sample_s']:.2f} s) for "
            f"{base['num_grasps']:,}; ratio {base['wall_s'] / generation:.2f}"
        )
    sim = summary["sim"]
    lines.append(
        f"- simulation: {sim['held']:,} of {sim['trials']:,} held ({summary['held_rate']:.1%}), "
        f"{sim['trials_per_second']:.0f} trials/s"
    )
    if summary.get("reconstruction"):
        rec = summary["reconstruction"]
        lines.append(
            f"- reconstruction: {rec['frames']} frames -> {rec['faces']:,} faces, watertight "
            f"{rec['watertight']}; generate's funnel: {summary['funnel']['removed']}"
        )
    evaluation = summary["evaluation"]
    lines.append(f"- evaluated on {evaluation['object_why']}")
    for key, label in (("before", "base model"), ("after", "fine-tuned")):
        s = evaluation[key]
        lines.append(
            f"- {label}: {s['successes']}/{s['trials']} = {s['success_rate']:.0%} "
            f"(95 % CI {s['ci95'][0]:.0%}-{s['ci95'][1]:.0%}), ceiling "
            f"{s['ceiling_trials']}/{s['trials']} (K = {s['ceiling_k']}), ranking gap "
            f"{s['ranking_gap']}, reasons {s['reasons']}"
        )
    paired = evaluation.get("paired")
    if paired:
        lines.append(
            f"- paired, fine-tuned against base: won {paired['gains']}, lost {paired['losses']} "
            f"(McNemar exact p = {paired['p_value']:.2g}); {evaluation['physics']} physics"
        )
    lines.append(f"- report.html: {report_bytes / 1e6:.1f} MB")
    text = "\n".join(lines)
    print(text)
    RESULTS.mkdir(parents=True, exist_ok=True)
    name = "run_captures" if args.captures else "run"
    (RESULTS / f"{name}.md").write_text(text + "\n")
    record = {
        "commit": commit,
        "object": str(args.object),
        "command_s": first,
        "resumed_s": second,
        "report_bytes": report_bytes,
        "summary": summary,
    }
    (RESULTS / f"{name}.json").write_text(json.dumps(record, indent=1) + "\n")
    if args.keep:
        shutil.copytree(run_dir, args.keep, dirs_exist_ok=True)
    shutil.rmtree(work, ignore_errors=True)
    if not args.no_record:
        record_section(args.record_as or name, text, command_line(__file__), snapshot=started)


if __name__ == "__main__":
    main()
