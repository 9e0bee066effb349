"""Benchmark of ``grasptune batch``: objects per hour locally, through a local Ray, and the
scaling from one to two nodes of a local Ray cluster.

Every object is generated (6,500 grasps) and every grasp simulated. The modes, one after another:

* ``local``: the batch's local loop (simulation on ``--workers`` threads);
* ``ray``: ``--ray local`` (one task per object, ``--workers`` CPUs);
* ``cluster1`` / ``cluster2``: a ``ray.cluster_utils.Cluster`` of one and of two nodes with one
  CPU each, on the first ``--cluster-objects`` objects (the scaling from 1 to N nodes).

Run from the repository root with nothing else running (2 cores)::

    .venv/bin/python benchmarks/batch.py
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import tempfile
import time
from pathlib import Path

from record import add_record_options, command_line, record_section, snapshot

REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_OUT = REPO_ROOT / "benchmarks" / "results"
SHARED = REPO_ROOT.parent / "shared" / "objects"


def run_mode(mode: str, objects, num_grasps: int, workers: int, work: Path) -> dict:
    from grasptune.batch.runner import BatchConfig, run_batch
    from grasptune.pipeline import GenerateConfig
    from grasptune.sim.runner import SimulateConfig

    generate = GenerateConfig(num_grasps=num_grasps)
    address = None
    cluster = None
    if mode == "ray":
        address = "local"
    elif mode.startswith("cluster"):
        import ray
        from ray.cluster_utils import Cluster

        nodes = int(mode.removeprefix("cluster"))
        cluster = Cluster(
            initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False}
        )
        for _ in range(nodes - 1):
            cluster.add_node(num_cpus=1)
        ray.init(address=cluster.address, include_dashboard=False, log_to_driver=False)
        address = cluster.address
    config = BatchConfig(generate, SimulateConfig(workers=workers), ray=address, workers=workers)
    started = time.perf_counter()
    try:
        result = run_batch(objects, work / mode, config)
    finally:
        if cluster is not None:
            import ray

            ray.shutdown()
            cluster.shutdown()
    seconds = time.perf_counter() - started
    entries = result.entries.values()
    trials = sum(e.get("simulated") or 0 for e in entries)
    return {
        "mode": mode,
        "objects": len(objects),
        "done": sum(e["status"] == "done" for e in entries),
        "seconds": seconds,
        "objects_per_hour": 3600 * len(objects) / seconds,
        "trials": trials,
        "held": sum(e.get("held") or 0 for e in entries),
        "per_object": {n: e.get("seconds") for n, e in result.entries.items()},
    }


def main() -> int:
    sys.path.insert(0, str(Path(__file__).parent))
    from grasptune.batch.objects import batch_objects
    from novel_objects import shared_masses

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", nargs="+", default=[str(SHARED)])
    parser.add_argument(
        "--fleet",
        type=int,
        metavar="N",
        help="instead of --objects, the first N objects of pybullet's random_urdfs (the wheel "
        "is pip-downloaded into --out and the objects extracted there)",
    )
    parser.add_argument("--num-grasps", type=int, default=6500)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--modes", nargs="+", default=["local", "ray", "cluster1", "cluster2"])
    parser.add_argument("--cluster-objects", type=int, default=4)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    add_record_options(parser, "batch")
    args = parser.parse_args()
    started = snapshot()
    masses = shared_masses()
    sources = args.objects
    if args.fleet:
        from novel_objects import fleet

        sources = [str(path) for path in fleet(args.out.resolve(), args.fleet)]
    objects = batch_objects(sources, masses)
    work = Path(tempfile.mkdtemp(prefix="batch-bench-"))
    rows = []
    for mode in args.modes:
        chosen = objects[: args.cluster_objects] if mode.startswith("cluster") else objects
        row = run_mode(mode, chosen, args.num_grasps, args.workers, work)
        rows.append(row)
        print(
            f"{mode:<9} {row['done']}/{row['objects']} objects in {row['seconds']:.0f} s: "
            f"{row['objects_per_hour']:.0f} objects/h, {row['trials'] / row['seconds']:.0f} "
            f"trials/s, {row['held']}/{row['trials']} held",
            flush=True,
        )
    print(f"machine: {platform.processor() or platform.machine()}, Python {sys.version.split()[0]}")
    by_mode = {r["mode"]: r for r in rows}
    if "cluster1" in by_mode and "cluster2" in by_mode:
        speedup = by_mode["cluster1"]["seconds"] / by_mode["cluster2"]["seconds"]
        print(f"cluster scaling 1 -> 2 nodes (1 CPU each): {speedup:.2f}x")
        per_node = by_mode["cluster1"]["objects_per_hour"]
        print(
            f"projection: 8,000 objects at {per_node:.0f} objects/h per 1-CPU node: "
            f"{8000 / per_node:.0f} node-hours (e.g. {8000 / per_node / 64:.1f} h on 64 CPUs)"
        )
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "batch.json").write_text(json.dumps(rows, indent=1) + "\n")
    if not args.no_record:
        record_section(args.record_as, markdown(rows), command_line(__file__), snapshot=started)
    return 0


def markdown(rows: list[dict]) -> str:
    """The modes' table, and the cluster's scaling when both cluster modes ran."""
    lines = [
        "| mode | objects | seconds | objects/h | trials/s (whole batch) | held |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['mode']} | {r['done']}/{r['objects']} | {r['seconds']:.0f} | "
            f"{r['objects_per_hour']:.0f} | {r['trials'] / r['seconds']:.0f} | "
            f"{r['held']:,}/{r['trials']:,} |"
        )
    by_mode = {r["mode"]: r for r in rows}
    if "cluster1" in by_mode and "cluster2" in by_mode:
        speedup = by_mode["cluster1"]["seconds"] / by_mode["cluster2"]["seconds"]
        lines += ["", f"Scaling from 1 to 2 nodes (1 CPU each): {speedup:.2f}×."]
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
