"""Benchmark of ``grasptune generate``: the orientation method against the antipodal baseline.

For every object mesh in a folder it runs the whole command, ``grasptune generate <obj> --method
orientation`` and then ``--method antipodal``, back to back as child processes, measuring each
command's wall time and peak resident memory (``os.wait4``'s per-child ``ru_maxrss``). It then
reads the datasets the commands wrote and reports, per object and method: grasps kept, times,
grasps per second, memory, the minimal friction coefficients (μ) of the grasps, approach-direction
coverage, and between the two methods the ratio of grasps per second and the Wasserstein distance
of their μ distributions. Figures are printed as tables and saved as ``results.json``,
``results.md`` and one PNG of μ histograms per object in the output folder.

Timings are reported, never asserted. Run from the repository root::

    .venv/bin/python benchmarks/generation.py --only 014_lemon robosuite_can
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shutil
import subprocess
import sys
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from record import add_record_options, command_line, record_section, snapshot

REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_OBJECTS = REPO_ROOT.parent / "shared" / "objects"
DEFAULT_OUT = REPO_ROOT / "benchmarks" / "results"
METHODS = ("orientation", "antipodal")
MESH_SUFFIXES = (".obj", ".ply", ".stl", ".off", ".glb")
#: PointNetGPD's friction sweep (grasptune.constants.POINTNETGPD_FRICTION_SWEEP), marked on plots.
SWEEP_LEVELS = (0.4, 0.45, 0.5, 0.8, 1.2, 1.6, 2.0)
#: Largest μ that is labelled: every kept grasp should be force-closed at it.
MAX_FRICTION = 2.0
#: Targets counted in the summary: wall seconds and peak memory of one command.
TARGET_WALL_S = 3.0
TARGET_PEAK_MB = 2048.0
WARMUP_GRASPS = 50
#: Approach-coverage bins: the two asked for, and a finer one that does not saturate at N ≈ 6500.
COVERAGE_BINS = (200, 50, 1000)


@dataclass
class CommandRun:
    """One child process: its command line, exit status, wall time and resource usage."""

    argv: list[str]
    returncode: int
    wall_s: float
    peak_rss_mb: float
    user_s: float
    sys_s: float
    stderr_tail: str = ""


@dataclass
class MethodResult:
    """What one method did on one object: the command's cost and the dataset's figures."""

    method: str
    run: CommandRun
    ok: bool
    error: str | None = None
    grasps: int = 0
    timings: dict[str, float] = field(default_factory=dict)
    funnel: dict[str, Any] = field(default_factory=dict)
    mu_median: float | None = None
    mu_share_le_05: float | None = None
    force_closed_share: float | None = None
    coverage: dict[str, float] = field(default_factory=dict)
    distinct_approaches: int | None = None
    distinct_contact_pairs: int | None = None

    @property
    def sample_s(self) -> float | None:
        return self.timings.get("sample")

    @property
    def outside_s(self) -> float | None:
        """Wall time of the command outside the pipeline's own timer (start-up, imports)."""
        total = self.timings.get("total")
        return self.run.wall_s - total if self.ok and total is not None else None

    @property
    def grasps_per_s(self) -> float | None:
        """Grasps kept per second of the whole command (process start to exit)."""
        return self.grasps / self.run.wall_s if self.ok and self.run.wall_s > 0 else None

    @property
    def sample_grasps_per_s(self) -> float | None:
        """Grasps kept per second of the sample step alone."""
        return self.grasps / self.sample_s if self.ok and self.sample_s else None

    def targets(self, num_grasps: int) -> dict[str, bool]:
        """Whether this run meets each target (enough grasps, fast enough, small enough)."""
        return {
            "grasps": self.ok and self.grasps >= num_grasps,
            "wall": self.ok and self.run.wall_s <= TARGET_WALL_S,
            "memory": self.ok and self.run.peak_rss_mb <= TARGET_PEAK_MB,
        }

    def to_dict(self, num_grasps: int) -> dict[str, Any]:
        return {
            "method": self.method,
            "ok": self.ok,
            "error": self.error,
            "command": asdict(self.run),
            "grasps": self.grasps,
            "timings_s": self.timings,
            "funnel": self.funnel,
            "grasps_per_s_command": self.grasps_per_s,
            "grasps_per_s_sample": self.sample_grasps_per_s,
            "min_friction_median": self.mu_median,
            "min_friction_share_le_0.5": self.mu_share_le_05,
            "force_closed_share_mu_le_2": self.force_closed_share,
            "approach_coverage": self.coverage,
            "distinct_approach_directions": self.distinct_approaches,
            "distinct_contact_pairs": self.distinct_contact_pairs,
            "command_s_outside_pipeline_timer": self.outside_s,
            "targets": self.targets(num_grasps),
        }


@dataclass
class ObjectResult:
    """Both methods on one object, and how they compare."""

    name: str
    path: Path
    methods: dict[str, MethodResult]
    friction_distance: float | None = None
    friction_distance_reseeded: float | None = None
    plot: str | None = None

    def ratio(self, attribute: str) -> float | None:
        """orientation / antipodal of a per-method figure (> 1: the method is faster)."""
        a = getattr(self.methods["orientation"], attribute)
        b = getattr(self.methods["antipodal"], attribute)
        return a / b if a and b else None


# --------------------------------------------------------------------------------------------
# Running commands


def grasptune_executable() -> Path:
    """The ``grasptune`` console script of the interpreter running this benchmark."""
    exe = Path(sys.executable).parent / "grasptune"
    if not exe.is_file():
        raise SystemExit(f"no grasptune script next to {sys.executable}; install the package")
    return exe


def run_measured(argv: list[str], log: Path, timeout_s: float) -> CommandRun:
    """Run ``argv`` as a child, returning its wall time and its own peak RSS (``os.wait4``).

    stdout and stderr go to ``log`` (a file, so a full pipe can never stall the child). The
    child is killed after ``timeout_s``.
    """
    with open(log, "wb") as sink:
        start = time.perf_counter()
        proc = subprocess.Popen(argv, stdout=sink, stderr=subprocess.STDOUT)
        killer = threading.Timer(timeout_s, proc.kill)
        killer.start()
        try:
            _, status, usage = os.wait4(proc.pid, 0)
        finally:
            killer.cancel()
        wall = time.perf_counter() - start
    proc.returncode = os.waitstatus_to_exitcode(status)  # wait4 reaped it; tell Popen
    tail = log.read_text(errors="replace").strip().splitlines()[-5:]
    return CommandRun(
        argv=[str(a) for a in argv],
        returncode=proc.returncode,
        wall_s=wall,
        peak_rss_mb=usage.ru_maxrss / 1024.0,  # KiB on Linux
        user_s=usage.ru_utime,
        sys_s=usage.ru_stime,
        stderr_tail="\n".join(tail),
    )


def generate_argv(obj: Path, out: Path, method: str, args: argparse.Namespace) -> list[str]:
    """The full ``grasptune generate`` command line for one object and method."""
    return [
        str(grasptune_executable()),
        "generate",
        str(obj),
        "--method",
        method,
        "--out",
        str(out),
        "--num-grasps",
        str(args.num_grasps),
        "--seed",
        str(args.seed),
        "--gripper",
        args.gripper,
        "--overwrite",
    ]


def warm_up(obj: Path, work: Path, args: argparse.Namespace) -> list[CommandRun]:
    """One small untimed generate per method, so numba's on-disk cache is compiled."""
    small = argparse.Namespace(**{**vars(args), "num_grasps": WARMUP_GRASPS})
    runs = []
    for method in METHODS:
        out = work / f"warmup_{method}.h5"
        run = run_measured(
            generate_argv(obj, out, method, small), work / f"warmup_{method}.log", args.timeout
        )
        out.unlink(missing_ok=True)
        runs.append(run)
    return runs


# --------------------------------------------------------------------------------------------
# Reading datasets


def read_dataset(path: Path) -> dict[str, Any]:
    """The figures the benchmark needs from one dataset written by ``grasptune generate``."""
    import h5py

    with h5py.File(path, "r") as f:
        g = f["grasps"]
        return {
            "timings": json.loads(g.attrs["timings"]),
            "funnel": json.loads(g.attrs["funnel"]),
            "min_friction": f["scores/force_closure/min_friction"][()],
            "approaches": g["poses"][:, :3, 0],
            "contacts": g["contacts"][()],
        }


def _distinct_rows(values: np.ndarray, decimals: int = 6) -> int:
    """Number of distinct rows of ``values`` (rounded, to merge float noise)."""
    return len(np.unique(np.round(values, decimals), axis=0)) if len(values) else 0


def evaluate(method: str, run: CommandRun, dataset: Path) -> tuple[MethodResult, np.ndarray]:
    """A method's figures from its command run and dataset; also its μ values (for W1, plots)."""
    from grasptune.metrics import approach_coverage

    if run.returncode != 0 or not dataset.is_file():
        last = run.stderr_tail.splitlines()[-1] if run.stderr_tail else ""
        error = f"exit status {run.returncode}: {last}"
        return MethodResult(method, run, ok=False, error=error), np.empty(0)
    data = read_dataset(dataset)
    mu = np.asarray(data["min_friction"], dtype=float)
    n = len(mu)
    result = MethodResult(
        method,
        run,
        ok=True,
        grasps=n,
        timings={k: float(v) for k, v in data["timings"].items()},
        funnel=data["funnel"],
        mu_median=float(np.median(mu)) if n else None,
        mu_share_le_05=float(np.mean(mu <= 0.5)) if n else None,
        force_closed_share=float(np.mean(mu <= MAX_FRICTION)) if n else None,
        coverage={str(b): approach_coverage(data["approaches"], b) for b in COVERAGE_BINS},
        distinct_approaches=_distinct_rows(data["approaches"]),
        distinct_contact_pairs=_distinct_rows(data["contacts"].reshape(n, -1)),
    )
    return result, mu


def benchmark_object(obj: Path, work: Path, args: argparse.Namespace) -> ObjectResult:
    """Both methods on one object, back to back, and the comparison of their μ values."""
    import h5py

    from grasptune.metrics import friction_distance

    methods: dict[str, MethodResult] = {}
    mus: dict[str, np.ndarray] = {}
    for method in METHODS:
        out = work / f"{obj.stem}_{method}.h5"
        out.unlink(missing_ok=True)
        argv = generate_argv(obj, out, method, args)
        run = run_measured(argv, work / f"{obj.stem}_{method}.log", args.timeout)
        methods[method], mus[method] = evaluate(method, run, out)
        if not args.keep_datasets:
            out.unlink(missing_ok=True)
    result = ObjectResult(obj.stem, obj, methods)
    a, b = mus["orientation"], mus["antipodal"]
    if len(a) and len(b):
        result.friction_distance = friction_distance(a, b)
    # Noise floor of W1: the method against itself with the next seed (untimed).
    out = work / f"{obj.stem}_orientation_reseeded.h5"
    reseeded = argparse.Namespace(**{**vars(args), "seed": args.seed + 1})
    run = run_measured(generate_argv(obj, out, "orientation", reseeded), out.with_suffix(".log"),
                       args.timeout)  # fmt: skip
    if run.returncode == 0 and len(a):
        with h5py.File(out) as f:
            result.friction_distance_reseeded = friction_distance(
                a, f["scores/force_closure/min_friction"][()]
            )
    out.unlink(missing_ok=True)
    result.plot = plot_friction(result, mus, args.out_dir)
    return result


# --------------------------------------------------------------------------------------------
# Plots


def plot_friction(result: ObjectResult, mus: dict[str, np.ndarray], out_dir: Path) -> str | None:
    """Step histograms of both methods' μ with the PointNetGPD sweep marked; returns the file."""
    if not any(len(m) for m in mus.values()):
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.0, 4.0), dpi=120)
    bins = np.linspace(0.0, MAX_FRICTION, 41)
    for method, colour in zip(METHODS, ("tab:blue", "tab:orange"), strict=True):
        mu = mus[method]
        if not len(mu):
            continue
        ax.hist(
            mu,
            bins=bins,
            weights=np.full(len(mu), 1.0 / len(mu)),
            histtype="step",
            linewidth=1.8,
            color=colour,
            label=f"{method} (n={len(mu)}, median {np.median(mu):.2f})",
        )
    ax.set_ylim(0.0, ax.get_ylim()[1] * 1.15)  # headroom for the sweep labels
    for level in SWEEP_LEVELS:
        ax.axvline(level, color="0.5", linestyle=":", linewidth=1.0)
        ax.text(
            level + 0.01,
            0.99,
            f"μ={level:g}",
            transform=ax.get_xaxis_transform(),
            rotation=90,
            ha="left",
            va="top",
            fontsize=7,
            color="0.35",
        )
    w1 = "n/a" if result.friction_distance is None else f"{result.friction_distance:.3f}"
    ax.set_title(f"{result.name}: minimal friction μ, Wasserstein distance {w1}")
    ax.set_xlabel("minimal friction coefficient μ for force closure")
    ax.set_ylabel("share of grasps per bin")
    ax.set_xlim(0.0, MAX_FRICTION + 0.05)
    ax.legend(loc="lower center", fontsize=8, framealpha=0.9)
    fig.tight_layout()
    path = out_dir / f"{result.name}_min_friction.png"
    fig.savefig(path)
    plt.close(fig)
    return path.name


# --------------------------------------------------------------------------------------------
# Tables


def _f(value: float | None, fmt: str) -> str:
    return "—" if value is None or (isinstance(value, float) and math.isnan(value)) else fmt % value


def _mean(values: list[float | None]) -> float | None:
    values = [v for v in values if v is not None]
    return float(np.mean(values)) if values else None


def _geomean(values: list[float | None]) -> float | None:
    values = [v for v in values if v]
    return float(np.exp(np.mean(np.log(values)))) if values else None


def _yes(flag: bool) -> str:
    return "yes" if flag else "NO"


METHOD_COLUMNS = (
    "object",
    "method",
    "grasps",
    "wall s",
    "sample s",
    "grasps/s cmd",
    "grasps/s sample",
    "peak MB",
    "μ median",
    "μ≤0.5",
    "μ≤2 (check)",
    "cov 200",
    "cov 50",
    "≥N",
    f"≤{TARGET_WALL_S:g}s",
    f"≤{TARGET_PEAK_MB / 1024:g}GB",
)

COMPARE_COLUMNS = (
    "object",
    "grasps/s cmd o/a",
    "grasps/s sample o/a",
    "W1 min-μ o:a",
    "W1 o:o' (noise)",
    "cov 200 o−a",
    "cov 1000 o−a",
)


def method_rows(results: list[ObjectResult], num_grasps: int) -> list[list[str]]:
    """Rows of the per-object, per-method table, ending with one summary row per method."""
    rows = []
    for res in results:
        for method in METHODS:
            m = res.methods[method]
            if not m.ok:
                row = [res.name, method, "failed", _f(m.run.wall_s, "%.2f")]
                row += [""] * (len(METHOD_COLUMNS) - len(row) - 3) + ["NO"] * 3
                rows.append(row)
                continue
            t = m.targets(num_grasps)
            rows.append(
                [
                    res.name,
                    method,
                    f"{m.grasps}",
                    _f(m.run.wall_s, "%.2f"),
                    _f(m.sample_s, "%.2f"),
                    _f(m.grasps_per_s, "%.0f"),
                    _f(m.sample_grasps_per_s, "%.0f"),
                    _f(m.run.peak_rss_mb, "%.0f"),
                    _f(m.mu_median, "%.3f"),
                    _f(m.mu_share_le_05, "%.3f"),
                    _f(m.force_closed_share, "%.3f"),
                    _f(m.coverage.get("200"), "%.3f"),
                    _f(m.coverage.get("50"), "%.3f"),
                    _yes(t["grasps"]),
                    _yes(t["wall"]),
                    _yes(t["memory"]),
                ]
            )
    n = len(results)
    for method in METHODS:
        ms = [r.methods[method] for r in results]
        ok = [m for m in ms if m.ok]
        hits = {k: sum(m.targets(num_grasps)[k] for m in ms) for k in ("grasps", "wall", "memory")}
        total_grasps = sum(m.grasps for m in ok)
        total_wall = sum(m.run.wall_s for m in ok)
        total_sample = sum(m.sample_s or 0.0 for m in ok)
        rows.append(
            [
                f"ALL ({len(ok)}/{n} ok)",
                method,
                f"{total_grasps} Σ",
                f"{total_wall:.2f} Σ",
                f"{total_sample:.2f} Σ",
                _f(total_grasps / total_wall if total_wall else None, "%.0f"),
                _f(total_grasps / total_sample if total_sample else None, "%.0f"),
                _f(max((m.run.peak_rss_mb for m in ok), default=None), "%.0f max"),
                _f(_mean([m.mu_median for m in ok]), "%.3f"),
                _f(_mean([m.mu_share_le_05 for m in ok]), "%.3f"),
                _f(_mean([m.force_closed_share for m in ok]), "%.3f"),
                _f(_mean([m.coverage.get("200") for m in ok]), "%.3f"),
                _f(_mean([m.coverage.get("50") for m in ok]), "%.3f"),
                f"{hits['grasps']}/{n}",
                f"{hits['wall']}/{n}",
                f"{hits['memory']}/{n}",
            ]
        )
    return rows


def compare_rows(results: list[ObjectResult]) -> list[list[str]]:
    """Rows of the orientation-vs-antipodal table, ending with a summary row."""

    def cov_diff(res: ObjectResult, bins: str) -> float | None:
        o, a = res.methods["orientation"], res.methods["antipodal"]
        return o.coverage[bins] - a.coverage[bins] if o.ok and a.ok else None

    rows = []
    for res in results:
        rows.append(
            [
                res.name,
                _f(res.ratio("grasps_per_s"), "%.2f"),
                _f(res.ratio("sample_grasps_per_s"), "%.2f"),
                _f(res.friction_distance, "%.4f"),
                _f(res.friction_distance_reseeded, "%.4f"),
                _f(cov_diff(res, "200"), "%+.3f"),
                _f(cov_diff(res, "1000"), "%+.3f"),
            ]
        )
    rows.append(
        [
            "ALL (geo-mean / mean)",
            _f(_geomean([r.ratio("grasps_per_s") for r in results]), "%.2f"),
            _f(_geomean([r.ratio("sample_grasps_per_s") for r in results]), "%.2f"),
            _f(_mean([r.friction_distance for r in results]), "%.4f"),
            _f(_mean([r.friction_distance_reseeded for r in results]), "%.4f"),
            _f(_mean([cov_diff(r, "200") for r in results]), "%+.3f"),
            _f(_mean([cov_diff(r, "1000") for r in results]), "%+.3f"),
        ]
    )
    return rows


DIAGNOSTIC_COLUMNS = (
    "object",
    "method",
    "tried",
    "distinct",
    "approach dirs",
    "contact pairs",
    "cov 1000",
    "outside timer s",
    "CPU s",
)


def diagnostic_rows(results: list[ObjectResult]) -> list[list[str]]:
    """Rows of the table that helps read the others: funnel size, distinct values, overheads.

    ``approach dirs`` and ``contact pairs`` count distinct approach directions and contact pairs
    among the kept grasps; ``outside timer s`` is the command's wall time not covered by the
    ``total`` stored in the dataset (interpreter start-up, imports, and the write step, which the
    stored timings leave out); ``CPU s`` is the child's user + system time.
    """
    rows = []
    for res in results:
        for method in METHODS:
            m = res.methods[method]
            if not m.ok:
                rows.append([res.name, method, "failed"] + [""] * (len(DIAGNOSTIC_COLUMNS) - 3))
                continue
            rows.append(
                [
                    res.name,
                    method,
                    f"{m.funnel.get('tried', 0):,}",
                    f"{m.funnel.get('distinct', 0):,}",
                    f"{m.distinct_approaches:,}",
                    f"{m.distinct_contact_pairs:,}",
                    _f(m.coverage.get("1000"), "%.3f"),
                    _f(m.outside_s, "%.2f"),
                    _f(m.run.user_s + m.run.sys_s, "%.2f"),
                ]
            )
    return rows


def print_table(
    title: str, columns: tuple[str, ...], rows: list[list[str]], summary: int, labels: int = 2
) -> None:
    """Print one table with rich: ``labels`` text columns, then figures; the last ``summary``
    rows are set off as totals."""
    from rich.console import Console
    from rich.table import Table

    table = Table(title=title, title_justify="left", show_lines=False)
    for i, col in enumerate(columns):
        table.add_column(col, justify="left" if i < labels else "right", no_wrap=i < labels)
    for i, row in enumerate(rows):
        table.add_row(*row, end_section=i == len(rows) - summary - 1)
    Console(width=max(160, shutil.get_terminal_size().columns), highlight=False).print(table)


def markdown_table(columns: tuple[str, ...], rows: list[list[str]]) -> str:
    """A GitHub markdown table."""
    lines = ["| " + " | ".join(columns) + " |", "|" + "|".join("---" for _ in columns) + "|"]
    lines += ["| " + " | ".join(c.replace("|", "\\|") for c in row) + " |" for row in rows]
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------
# Main


def environment() -> dict[str, Any]:
    """Where the figures came from (machine, versions, commit)."""
    import numba

    import grasptune

    try:
        commit = subprocess.run(
            ["git", "-C", str(REPO_ROOT), "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
        dirty = bool(
            subprocess.run(
                ["git", "-C", str(REPO_ROOT), "status", "--porcelain", "--untracked-files=no"],
                capture_output=True,
                text=True,
                check=True,
            ).stdout.strip()
        )
    except (OSError, subprocess.CalledProcessError):
        commit, dirty = None, None
    return {
        "machine": platform.machine(),
        "platform": platform.platform(),
        "cpu_count": os.cpu_count(),
        "load_average": os.getloadavg(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numba": numba.__version__,
        "grasptune": grasptune.__version__,
        "commit": commit,
        "dirty": dirty,
    }


def find_objects(folder: Path, only: list[str] | None) -> list[Path]:
    """Mesh files in ``folder`` (sorted), restricted to the stems or file names in ``only``."""
    if not folder.is_dir():
        raise SystemExit(f"objects folder not found: {folder}")
    meshes = sorted(p for p in folder.iterdir() if p.suffix.lower() in MESH_SUFFIXES)
    if only:
        wanted = set(only)
        meshes = [p for p in meshes if p.stem in wanted or p.name in wanted]
        missing = wanted - {p.stem for p in meshes} - {p.name for p in meshes}
        if missing:
            raise SystemExit(f"not in {folder}: {', '.join(sorted(missing))}")
    if not meshes:
        raise SystemExit(f"no meshes ({', '.join(MESH_SUFFIXES)}) in {folder}")
    return meshes


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--objects", type=Path, default=DEFAULT_OBJECTS, help="mesh folder")
    parser.add_argument("--only", nargs="+", metavar="NAME", help="object names (file stems)")
    parser.add_argument("--num-grasps", type=int, default=6500)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--gripper", default="franka")
    parser.add_argument("--out-dir", type=Path, default=DEFAULT_OUT)
    parser.add_argument(
        "--warmup",
        action=argparse.BooleanOptionalAction,
        default=True,
        help=f"first run one untimed {WARMUP_GRASPS}-grasp generate per method (default: on)",
    )
    parser.add_argument(
        "--keep-datasets", action="store_true", help="keep the .h5 files in OUT_DIR/datasets"
    )
    parser.add_argument("--timeout", type=float, default=600.0, help="seconds per command")
    add_record_options(parser, "generation")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    started = snapshot()
    objects = find_objects(args.objects, args.only)
    args.out_dir.mkdir(parents=True, exist_ok=True)
    work = args.out_dir / "datasets"
    work.mkdir(exist_ok=True)
    env = environment()
    print(
        f"grasptune generate benchmark: {len(objects)} object(s), {args.num_grasps} grasps, "
        f"seed {args.seed}, gripper {args.gripper}; {env['cpu_count']} CPUs, "
        f"load {env['load_average'][0]:.2f}, commit {env['commit']}"
        + (" (dirty)" if env["dirty"] else "")
    )
    warmup = []
    if args.warmup:
        warmup = warm_up(objects[0], work, args)
        print(
            f"warm-up: one untimed {WARMUP_GRASPS}-grasp generate per method on {objects[0].stem} "
            "(compiles numba's on-disk cache), so the timings below are steady-state: "
            + ", ".join(f"{m} {r.wall_s:.2f}s" for m, r in zip(METHODS, warmup, strict=True))
        )
    else:
        print("no warm-up: the first command may include numba compilation")
    print(
        "each object: orientation then antipodal, back to back; wall = whole command; "
        "peak = child's max RSS"
    )

    results = []
    for obj in objects:
        res = benchmark_object(obj, work, args)
        o, a = res.methods["orientation"], res.methods["antipodal"]
        print(f"  {res.name}: orientation {o.run.wall_s:.2f}s, antipodal {a.run.wall_s:.2f}s")
        results.append(res)

    rows_m = method_rows(results, args.num_grasps)
    rows_c = compare_rows(results)
    rows_d = diagnostic_rows(results)
    print_table(f"per object and method (N = {args.num_grasps})", METHOD_COLUMNS, rows_m, 2)
    print_table(
        "orientation (o) vs antipodal (a); ratio > 1: orientation faster",
        COMPARE_COLUMNS,
        rows_c,
        summary=1,
        labels=1,
    )
    print_table("diagnostics (see diagnostic_rows)", DIAGNOSTIC_COLUMNS, rows_d, 0)

    record = {
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "arguments": {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()},
        "environment": env,
        "targets": {"grasps": args.num_grasps, "wall_s": TARGET_WALL_S, "peak_mb": TARGET_PEAK_MB},
        "warmup": [asdict(r) for r in warmup],
        "objects": [
            {
                "name": r.name,
                "path": str(r.path),
                "methods": {m: r.methods[m].to_dict(args.num_grasps) for m in METHODS},
                "ratio_grasps_per_s_command": r.ratio("grasps_per_s"),
                "ratio_grasps_per_s_sample": r.ratio("sample_grasps_per_s"),
                "friction_distance_w1": r.friction_distance,
                "friction_distance_w1_reseeded": r.friction_distance_reseeded,
                "plot": r.plot,
            }
            for r in results
        ],
    }
    (args.out_dir / "results.json").write_text(json.dumps(record, indent=2) + "\n")
    md = [
        "# grasptune generate benchmark",
        "",
        f"{record['created']}, {env['platform']}, {env['cpu_count']} CPUs, commit "
        f"{env['commit']}{' (dirty)' if env['dirty'] else ''}; N = {args.num_grasps}, "
        f"seed {args.seed}, gripper {args.gripper}; warm-up {'on' if args.warmup else 'off'}.",
        "",
        markdown_table(METHOD_COLUMNS, rows_m),
        "",
        markdown_table(COMPARE_COLUMNS, rows_c),
        "",
        markdown_table(DIAGNOSTIC_COLUMNS, rows_d),
        "",
    ]
    (args.out_dir / "results.md").write_text("\n".join(md))
    if not args.keep_datasets:
        shutil.rmtree(work, ignore_errors=True)
    for res in results:
        for method in METHODS:
            if not res.methods[method].ok:
                print(f"FAILED {res.name} {method}: {res.methods[method].error}")
    plots = sum(r.plot is not None for r in results)
    print(f"wrote {args.out_dir}/results.json, results.md and {plots} plot(s)")
    ok = all(m.ok for r in results for m in r.methods.values())
    if ok and not args.no_record:
        section = [
            f"N = {args.num_grasps}, seed {args.seed}, gripper {args.gripper}, warm-up "
            f"{'on' if args.warmup else 'off'}, {len(results)} object(s).",
            "",
            f"Per object and method (N = {args.num_grasps}):",
            "",
            markdown_table(METHOD_COLUMNS, rows_m),
            "",
            "Orientation (o) vs antipodal (a); ratio > 1: orientation faster:",
            "",
            markdown_table(COMPARE_COLUMNS, rows_c),
            "",
            "Diagnostics:",
            "",
            markdown_table(DIAGNOSTIC_COLUMNS, rows_d),
        ]
        record_section(
            args.record_as, "\n".join(section), command_line(__file__, argv), snapshot=started
        )
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
