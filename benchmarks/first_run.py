"""Benchmark of a fresh install's first ``generate``: with the numba cache empty, after
``grasptune warmup``, and warm.

Each measurement is the whole command in a new process (``NUMBA_CACHE_DIR`` pointing at a new,
empty folder stands in for a fresh install): the cold command compiles every kernel it meets;
``warmup`` then compiles them all; a command after it, and a second command, read the cache.
For the warm command it also prints the part its own step timer covers (``time: ... total``:
loading the mesh, sampling, closing regions, writing) and, in another new process, how long
importing the modules ``generate`` uses takes on its own.

Run from the repository root with nothing else running (2 cores)::

    .venv/bin/python benchmarks/first_run.py
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from record import add_record_options, command_line, record_section, snapshot

REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_OUT = REPO_ROOT / "benchmarks" / "results"
SHARED = REPO_ROOT.parent / "shared" / "objects"
GRASPTUNE = REPO_ROOT / ".venv" / "bin" / "grasptune"


#: What ``generate`` imports: the CLI, then the modules of its steps.
GENERATE_IMPORTS = (
    "import grasptune.cli, grasptune.pipeline, grasptune.io.mesh, grasptune.io.dataset, "
    "grasptune.samplers.orientation, grasptune.geometry.closing_region"
)


def timed(command: list[str], env: dict) -> tuple[float, str]:
    """Seconds of ``command`` in a new process, and what it printed (stdout, then stderr)."""
    started = time.perf_counter()
    done = subprocess.run(command, check=True, capture_output=True, env=env, text=True)
    return time.perf_counter() - started, done.stdout + done.stderr


def generate(mesh: Path, out: Path, env: dict) -> tuple[float, float]:
    """Seconds of the whole ``grasptune generate`` of ``mesh`` into ``out``, and the total of
    the command's own step timer."""
    seconds, printed = timed([str(GRASPTUNE), "generate", str(mesh), "--out", str(out)], env)
    steps = re.search(r"total\s+([\d.]+)s", " ".join(printed.split()))
    return seconds, float(steps.group(1)) if steps else float("nan")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", nargs="+", default=["048_hammer", "006_mustard_bottle"])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    add_record_options(parser, "first_run")
    args = parser.parse_args()
    started = snapshot()
    rows = []
    for name in args.objects:
        mesh = SHARED / f"{name}.obj"
        with tempfile.TemporaryDirectory() as work:
            work = Path(work)

            cold_env = {**os.environ, "NUMBA_CACHE_DIR": str(work / "cold-cache")}
            cold, _ = generate(mesh, work / "cold.h5", cold_env)
            warm, steps = generate(mesh, work / "warm.h5", cold_env)
            imports, _ = timed([sys.executable, "-c", GENERATE_IMPORTS], cold_env)
            fresh_env = {**os.environ, "NUMBA_CACHE_DIR": str(work / "fresh-cache")}
            warmup, _ = timed([str(GRASPTUNE), "warmup"], fresh_env)
            after, _ = generate(mesh, work / "after.h5", fresh_env)
        rows.append(
            {
                "object": name,
                "cold": cold,
                "warmup": warmup,
                "after_warmup": after,
                "warm": warm,
                "warm_steps": steps,
                "imports": imports,
            }
        )
        print(
            f"{name}: first generate, empty cache {cold:.2f} s; warmup {warmup:.2f} s, then "
            f"generate {after:.2f} s; warm generate {warm:.2f} s (its timed steps {steps:.2f} s; "
            f"importing its modules alone {imports:.2f} s)",
            flush=True,
        )
    print(f"machine: {platform.processor() or platform.machine()}, Python {sys.version.split()[0]}")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "first_run.json").write_text(json.dumps(rows, indent=1) + "\n")
    if not args.no_record:
        lines = [
            "| object | first generate, empty cache | warmup | generate after warmup | warm "
            "generate | its timed steps | importing its modules alone |",
            "|---|---|---|---|---|---|---|",
            *(
                f"| {r['object']} | {r['cold']:.2f} s | {r['warmup']:.2f} s | "
                f"{r['after_warmup']:.2f} s | {r['warm']:.2f} s | {r['warm_steps']:.2f} s | "
                f"{r['imports']:.2f} s |"
                for r in rows
            ),
        ]
        record_section(args.record_as, "\n".join(lines), command_line(__file__), snapshot=started)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
