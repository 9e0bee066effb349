"""Benchmark of RGB-D reconstruction on the shared YCB scans, checked against the true meshes.

For every object: a capture plan sized by the object (its bounding sphere fills 70 % of the
narrower field of view), a synthetic D435-like capture rendered from the true mesh standing on a
table, and ``fuse`` of that capture; the reconstruction is compared with the true mesh (mean
Chamfer distance, 95th percentile, volume difference) and timed. The same is repeated with 16 and
8 views and with the depth noise σ doubled and quadrupled. Finally grasps are generated on the
32-view reconstruction (``grasptune.pipeline.generate``, as ``grasptune generate`` does) and
checked on the *true* mesh: the open gripper must hold no true-surface point (1 mm samples), and
closing each finger along the grasp's closing axis onto the true surface must give contacts
that are force-closed at μ ≤ 2 (the sampler's own limit).

Figures are printed and written to ``benchmarks/results/reconstruction.{json,md}``. Run from the
repository root (alone on the machine: ``flock /tmp/grasptune-bench.lock ...``)::

    .venv/bin/python benchmarks/reconstruction.py --only 006_mustard_bottle 014_lemon
"""

from __future__ import annotations

import argparse
import json
import platform
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_OBJECTS = REPO_ROOT.parent / "shared" / "objects"
DEFAULT_OUT = REPO_ROOT / "benchmarks" / "results"
TARGET_CHAMFER_MM = 2.0
TARGET_GRASP_SHARE = 0.90
TARGET_FUSE_S = 60.0
#: (label, views, noise scale); the first is the reference setting.
SETTINGS = (("32 views", 32, 1.0), ("16 views", 16, 1.0), ("8 views", 8, 1.0),
            ("32 views, 2x noise", 32, 2.0), ("32 views, 4x noise", 32, 4.0))  # fmt: skip
MAX_FRICTION = 2.0


def check_grasps_on_truth(dataset: Path, truth, gripper_name: str) -> dict:
    """Share of a dataset's grasps that are collision-free and force-closed on ``truth``."""
    import open3d as o3d

    from grasptune.geometry.collision import collides
    from grasptune.geometry.force_closure import min_friction
    from grasptune.geometry.point_grid import build_grid
    from grasptune.geometry.surface import sample_dense
    from grasptune.gripper import load_gripper
    from grasptune.io.dataset import read_grasps

    gripper = load_gripper(gripper_name)
    grasps, _ = read_grasps(dataset)
    n = len(grasps)
    dense = sample_dense(truth, 0.001, np.random.default_rng(0))
    hit = collides(build_grid(dense.points, 0.005), grasps.rotations, grasps.origins,
                   gripper.boxes().collision)  # fmt: skip
    scene = o3d.t.geometry.RaycastingScene()
    centre = truth.bounds.mean(axis=0)
    scene.add_triangles(o3d.core.Tensor((truth.vertices - centre).astype(np.float32)),
                        o3d.core.Tensor(truth.faces.astype(np.uint32)))  # fmt: skip
    y = grasps.rotations[:, :, 1]
    half = gripper.max_opening / 2
    starts = np.concatenate([grasps.origins - half * y, grasps.origins + half * y]) - centre
    dirs = np.concatenate([y, -y])
    ans = scene.cast_rays(o3d.core.Tensor(np.hstack([starts, dirs]).astype(np.float32)))
    t = ans["t_hit"].numpy().astype(float)
    normals = ans["primitive_normals"].numpy().astype(float)
    t_minus, t_plus = t[:n], t[n:]
    contacts = np.stack([starts[:n] + t_minus[:, None] * y, starts[n:] - t_plus[:, None] * y], 1)
    mu = np.full(n, np.inf)
    closes = np.isfinite(t_minus) & np.isfinite(t_plus) & (t_minus + t_plus < 2 * half)
    mu[closes] = min_friction(contacts[closes], np.stack([normals[:n], normals[n:]], 1)[closes])
    force_closed = mu <= MAX_FRICTION
    good = ~hit & force_closed
    return {
        "grasps": n,
        "collision_free": float(np.mean(~hit)),
        "force_closed": float(np.mean(force_closed)),
        "both": float(np.mean(good)),
        "median_abs_mu_change": float(np.median(np.abs(mu[closes] - grasps.min_friction[closes])))
        if closes.any() else None,
    }  # fmt: skip


def run_object(path: Path, work: Path, num_grasps: int) -> dict:
    from grasptune.errors import GrasptuneError
    from grasptune.io.mesh import load_object
    from grasptune.pipeline import GenerateConfig, generate
    from grasptune.reconstruct.capture import read_capture
    from grasptune.reconstruct.compare import compare_meshes
    from grasptune.reconstruct.fusion import FusionConfig, fuse
    from grasptune.reconstruct.output import write_reconstruction
    from grasptune.reconstruct.plan import plan_views
    from grasptune.reconstruct.render import render_capture
    from grasptune.reconstruct.sensor import get_sensor

    obj = load_object(path)
    mesh = obj.mesh
    centre = mesh.bounds.mean(axis=0)
    size = 2 * float(np.linalg.norm(mesh.vertices - centre, axis=1).max())
    row = {"object": obj.name, "true_watertight": obj.watertight, "size_m": size, "settings": {}}
    for label, views, noise in SETTINGS:
        folder = work / f"{obj.name}_{views}_{noise:g}"
        plan = plan_views(views, object_size=size)
        start = time.perf_counter()
        render_capture(mesh.vertices, mesh.faces, plan, get_sensor("d435", noise), folder,
                       np.random.default_rng(0))  # fmt: skip
        render_s = time.perf_counter() - start
        capture = read_capture(folder)
        config = FusionConfig()
        start = time.perf_counter()
        try:
            rec = fuse(capture, config)
        except GrasptuneError as exc:  # reported, and the run goes on
            row["settings"][label] = {"views": views, "noise_scale": noise, "error": str(exc)}
            shutil.rmtree(folder)
            continue
        fuse_s = time.perf_counter() - start
        truth = mesh.copy()
        truth.apply_transform(np.array(capture.scene["object_to_world"]))
        result = compare_meshes(rec.mesh(), truth, np.random.default_rng(0))
        entry = {
            "views": views, "noise_scale": noise, "distance_m": plan.distance,
            "chamfer_mm": result.chamfer * 1000, "to_truth_mm": result.to_truth * 1000,
            "from_truth_mm": result.from_truth * 1000, "p95_mm": result.p95 * 1000,
            "volume_error": result.volume_error, "watertight": bool(rec.mesh().is_watertight),
            "faces": len(rec.faces), "fuse_s": fuse_s, "render_s": render_s,
            "fuse_steps_s": rec.timings,
        }  # fmt: skip
        if label == SETTINGS[0][0]:
            out = work / f"{obj.name}_rec.obj"
            write_reconstruction(rec, capture, config, out)
            loaded = load_object(out)
            entry["loads_watertight"] = loaded.watertight
            dataset = work / f"{obj.name}_rec.h5"
            start = time.perf_counter()
            gen = generate(out, dataset, GenerateConfig(num_grasps=num_grasps, seed=0))
            entry["generate_s"] = time.perf_counter() - start
            entry["grasps_generated"] = int(gen.funnel["kept"])
            entry["on_truth"] = check_grasps_on_truth(dataset, truth, "franka")
        else:
            shutil.rmtree(folder)
        row["settings"][label] = entry
    return row


def markdown(rows: list[dict]) -> str:
    head = [SETTINGS[0][0]]
    lines = [
        "| object | Chamfer mm (32 / 16 / 8 views) | Chamfer mm (2x / 4x noise) | p95 mm | "
        "volume diff | fuse s | grasps on truth: free & closed |",
        "|---|---|---|---|---|---|---|",
    ]
    del head
    for row in rows:
        s = row["settings"]
        ref = s[SETTINGS[0][0]]
        truth = ref.get("on_truth", {})
        lines.append(
            f"| {row['object']} | {ref['chamfer_mm']:.2f} / {s['16 views']['chamfer_mm']:.2f} / "
            f"{s['8 views']['chamfer_mm']:.2f} | {s['32 views, 2x noise']['chamfer_mm']:.2f} / "
            f"{s['32 views, 4x noise']['chamfer_mm']:.2f} | {ref['p95_mm']:.2f} | "
            f"{ref['volume_error']:+.1%} | {ref['fuse_s']:.1f} | "
            f"{truth.get('both', float('nan')):.1%} ({truth.get('grasps', 0)}) |"
        )
    means = {
        label: float(np.mean([r["settings"][label]["chamfer_mm"] for r in rows]))
        for label, _, _ in SETTINGS
    }
    vol = [abs(r["settings"][SETTINGS[0][0]]["volume_error"]) for r in rows]
    share = [r["settings"][SETTINGS[0][0]]["on_truth"]["both"] for r in rows]
    fuse_s = [r["settings"][SETTINGS[0][0]]["fuse_s"] for r in rows]
    lines.append(
        f"| **mean** | {means['32 views']:.2f} / {means['16 views']:.2f} / {means['8 views']:.2f} "
        f"| {means['32 views, 2x noise']:.2f} / {means['32 views, 4x noise']:.2f} | | "
        f"{np.mean(vol):.1%} (abs) | {np.mean(fuse_s):.1f} (max {np.max(fuse_s):.1f}) | "
        f"{np.mean(share):.1%} (min {np.min(share):.1%}) |"
    )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", type=Path, default=DEFAULT_OBJECTS)
    parser.add_argument("--only", nargs="*", help="object names (file stems) to run")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--num-grasps", type=int, default=1000)
    args = parser.parse_args()
    paths = sorted(args.objects.glob("*.obj"))
    if args.only:
        paths = [p for p in paths if p.stem in args.only]
    rows = []
    with tempfile.TemporaryDirectory(prefix="grasptune-recon-") as tmp:
        for path in paths:
            start = time.perf_counter()
            row = run_object(path, Path(tmp), args.num_grasps)
            ref = row["settings"][SETTINGS[0][0]]
            print(
                f"{row['object']:24s} chamfer {ref['chamfer_mm']:.2f} mm  "
                f"volume {ref['volume_error']:+.1%}  fuse {ref['fuse_s']:.1f} s  "
                f"grasps ok on truth {ref['on_truth']['both']:.1%}  "
                f"({time.perf_counter() - start:.0f} s)",
                flush=True,
            )
            rows.append(row)
    table = markdown(rows)
    print(table)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO_ROOT,
                            capture_output=True, text=True).stdout.strip()  # fmt: skip
    meta = {"commit": commit, "machine": platform.processor() or platform.machine(),
            "settings": SETTINGS, "num_grasps": args.num_grasps,
            "targets": {"chamfer_mm": TARGET_CHAMFER_MM, "grasp_share": TARGET_GRASP_SHARE,
                        "fuse_s": TARGET_FUSE_S}}  # fmt: skip
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "reconstruction.json").write_text(json.dumps({**meta, "objects": rows}, indent=1))
    (args.out / "reconstruction.md").write_text(f"commit {commit}\n\n{table}\n")


if __name__ == "__main__":
    main()
