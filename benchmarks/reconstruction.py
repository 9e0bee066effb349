"""Benchmark of RGB-D reconstruction on the shared YCB scans, checked against the true meshes.

For every object: a capture plan sized by the object (its bounding sphere fills 70 % of the
narrower field of view), a synthetic D435-like capture rendered from the true mesh standing on a
table, and ``fuse`` of that capture; the reconstruction is compared with the true mesh (mean
Chamfer distance, 95th percentile, volume difference) and timed. The same is repeated with 16 and
8 views and with the depth noise σ doubled and quadrupled. Finally grasps are generated on the
32-view reconstruction (``grasptune.pipeline.generate``, as ``grasptune generate`` does) and
judged on the *true* mesh exactly as ``generate`` judges its own grasps (:class:`TruthJudge`):
the open gripper must hold none of generate's surface samples of the true mesh, and each finger,
closed along the grasp's closing axis, must meet the true surface at contacts force-closed at
μ ≤ 2 with the true face normals. The headline is ``generate``'s default on a reconstruction (the
sidecar's friction limit, 1.6, and contacts only on observed surface,
:mod:`grasptune.reconstruct.observed`); beside it (``GRASP_SETTINGS``) grasps generated on any
surface and at μ ≤ 2, and grasps generated on the true mesh itself (the check's floor: 100 % by
construction; with 1 mm samples, the sampling's own leak). Every failure is given one cause
(:func:`failure_causes`).

Figures are printed and written to ``benchmarks/results/reconstruction.{json,md}``. Run from the
repository root (alone on the machine: ``flock /tmp/grasptune-bench.lock ...``)::

    .venv/bin/python benchmarks/reconstruction.py --only 006_mustard_bottle 014_lemon
    .venv/bin/python benchmarks/reconstruction.py --grasps-only   # 32 views only: no 16/8/noise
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

from record import add_record_options, command_line, record_section, snapshot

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
#: Grasps on the truth for the 32-view capture: (label, friction limit of generation, contacts
#: only on observed surface). The headline (generate's own default on a reconstruction: the
#: sidecar's limit and the check) comes from ``generate``.
GRASP_SETTINGS = (
    ("any surface, mu <= 2 (before)", MAX_FRICTION, False),
    ("any surface, mu <= 1.6", 1.6, False),
    ("observed, mu <= 2", MAX_FRICTION, True),
)
DEFAULT_LABEL = "observed, mu <= 1.6 (default)"
#: Failure causes, in the order a failing grasp is given the first that applies.
CAUSES = ("unobserved_contact", "collision", "no_contact_pair", "friction")


class TruthJudge:
    """The true mesh, prepared to judge grasps exactly as ``grasptune generate`` judges them on it.

    Collision: the open gripper must hold none of the surface samples that ``generate`` itself
    would draw on the true mesh (its 3 mm even cloud, the same seed), the test it applies to its
    own grasps; a stricter test with 1 mm samples is reported beside it. Contacts: each finger
    closes along the grasp's closing axis from the open pose and stops at the first true surface
    it meets; the contacts must be between ``min_width`` and the usable opening apart and
    force-closed at ``MAX_FRICTION`` with the true mesh's *face* normals there
    (``RayCaster.face_normals``; ``generate``'s own default is the mean normal within 2 mm).
    """

    def __init__(self, truth, gripper_name: str = "franka", seed: int = 0):
        import open3d as o3d

        from grasptune.geometry.point_grid import build_grid
        from grasptune.geometry.surface import sample_dense
        from grasptune.gripper import load_gripper
        from grasptune.samplers.candidates import SamplerContext, SamplingOptions

        self.truth = truth
        self.gripper = load_gripper(gripper_name)
        surface_rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(3)[0])
        self.context = SamplerContext(truth, self.gripper, SamplingOptions(), surface_rng)
        dense = sample_dense(truth, 0.001, np.random.default_rng(0))
        self.dense_grid = build_grid(dense.points, 0.005)
        self.scene = o3d.t.geometry.RaycastingScene()
        self.centre = truth.bounds.mean(axis=0)
        self.scene.add_triangles(o3d.core.Tensor((truth.vertices - self.centre).astype(np.float32)),
                                 o3d.core.Tensor(truth.faces.astype(np.uint32)))  # fmt: skip

    def judge(self, grasps, max_friction: float = MAX_FRICTION) -> dict:
        """Per grasp (N,) arrays: free, free_1mm, closed (contacts found), mu, force_closed."""
        import open3d as o3d

        from grasptune.geometry.collision import collides
        from grasptune.geometry.force_closure import min_friction

        n = len(grasps)
        ctx = self.context
        free = ~collides(ctx.grid, grasps.rotations, grasps.origins, ctx.boxes)
        free_1mm = ~collides(self.dense_grid, grasps.rotations, grasps.origins,
                             self.gripper.boxes().collision)  # fmt: skip
        y = grasps.rotations[:, :, 1]
        half = self.gripper.max_opening / 2
        starts = np.concatenate([grasps.origins - half * y, grasps.origins + half * y])
        dirs = np.concatenate([y, -y])
        rays = np.hstack([starts - self.centre, dirs]).astype(np.float32)
        ans = self.scene.cast_rays(o3d.core.Tensor(rays))
        t = ans["t_hit"].numpy().astype(float)
        face = ans["primitive_ids"].numpy().astype(np.int64)
        hit = np.isfinite(t)
        normals = np.full((2 * n, 3), np.nan)
        normals[hit] = np.asarray(self.truth.face_normals)[face[hit]]
        reach = np.where(hit, t, 0.0)  # misses (inf) are left out below
        contacts = np.stack([starts[:n] + reach[:n, None] * y, starts[n:] - reach[n:, None] * y], 1)
        width = 2 * half - t[:n] - t[n:]
        closed = hit[:n] & hit[n:] & (width >= ctx.options.min_width) & (width <= ctx.max_width)
        mu = np.full(n, np.inf)
        mu[closed] = min_friction(contacts[closed], np.stack([normals[:n], normals[n:]], 1)[closed])
        return {"free": free, "free_1mm": free_1mm, "closed": closed, "mu": mu,
                "force_closed": mu <= max_friction}  # fmt: skip

    def normal_error_deg(self, points: np.ndarray, normals: np.ndarray) -> np.ndarray:
        """(N,) angle, degrees, between each of ``normals`` (N, 3) and the true face normal at
        the true surface point nearest to each of ``points`` (N, 3)."""
        import open3d as o3d

        query = o3d.core.Tensor((points - self.centre).astype(np.float32))
        face = self.scene.compute_closest_points(query)["primitive_ids"].numpy().astype(np.int64)
        true = np.asarray(self.truth.face_normals)[face]
        cosine = np.einsum("ij,ij->i", true, normals / np.linalg.norm(normals, axis=1)[:, None])
        return np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0)))


def failure_causes(grasps, verdict: dict, judge: TruthJudge, observed=None) -> dict:
    """Share of all grasps failing on the truth for each of ``CAUSES``, each failure counted
    once, under the first cause that applies: a contact more than the check's radius (2 mm)
    from every depth point of the capture (``observed``, the reconstruction's
    :class:`~grasptune.reconstruct.observed.ObservedSurface`), the open gripper colliding with the
    truth, no valid contact pair on the truth (a finger misses, or contacts closer than 2.5 mm
    or wider than the opening: thin walls), not force-closed at μ ≤ 2 on the truth. Also the
    median normal error at observed contacts (the reconstruction's face normal against the
    truth's at the nearest true point), for all grasps and for those failing on friction."""
    good = verdict["free"] & verdict["force_closed"]
    fail = ~good
    n = len(grasps)
    contacts = grasps.contacts.reshape(-1, 3)
    if observed is not None:
        radius = observed.radius
        seen = (observed.distance(contacts) <= radius).reshape(-1, 2)
    else:
        seen = np.ones((n, 2), dtype=bool)
    unobserved = fail & ~seen.all(axis=1)
    rest = fail & ~unobserved
    collision = rest & ~verdict["free"]
    rest &= verdict["free"]
    no_pair = rest & ~verdict["closed"]
    friction = rest & verdict["closed"]
    error = judge.normal_error_deg(contacts, grasps.normals.reshape(-1, 3)).reshape(-1, 2)
    at_seen = error[seen]
    at_friction = error[friction[:, None] & seen]

    def share(mask):
        return float(mask.sum() / n) if n else None

    return {
        "unobserved_contact": share(unobserved), "collision": share(collision),
        "no_contact_pair": share(no_pair), "friction": share(friction),
        "contacts_observed": share(seen.all(axis=1)),
        "normal_error_deg_median": float(np.median(at_seen)) if at_seen.size else None,
        "normal_error_deg_median_friction_failures": float(np.median(at_friction))
        if at_friction.size else None,
    }  # fmt: skip


def on_truth_summary(grasps, verdict: dict) -> dict:
    """Shares of grasps that pass on the truth, and how far μ and the normals moved."""
    good = verdict["free"] & verdict["force_closed"]
    closed = verdict["closed"]
    out = {
        "grasps": len(grasps),
        "both": float(np.mean(good)),
        "both_1mm": float(np.mean(verdict["free_1mm"] & verdict["force_closed"])),
        "collision_free": float(np.mean(verdict["free"])),
        "collision_free_1mm": float(np.mean(verdict["free_1mm"])),
        "force_closed": float(np.mean(verdict["force_closed"])),
        "contacts_found": float(np.mean(closed)),
        "median_abs_mu_change": float(np.median(np.abs(verdict["mu"][closed]
                                                       - grasps.min_friction[closed])))
        if closed.any() else None,
    }  # fmt: skip
    # Of the grasps needing at most m on the reconstruction, the share good on the truth
    # (a post-hoc look at margins; the generated margin setting is run separately).
    for m in (1.8, 1.6, 1.4, 1.2, 1.0):
        keep = grasps.min_friction <= m
        out[f"both_if_rec_mu_le_{m:g}"] = float(np.mean(good[keep])) if keep.any() else None
    return out


def sample_grasps(
    mesh_path: Path, num_grasps: int, max_friction: float, seed: int = 0, observed=None
):
    """The grasps ``generate`` would make with its friction limit (and normal filter) at
    ``max_friction`` and the observed-surface check ``observed`` (None: none): the same seeds,
    sampler and options otherwise. Returns the grasps and the funnel."""
    from grasptune.gripper import load_gripper
    from grasptune.io.mesh import load_object
    from grasptune.samplers.candidates import SamplerContext, SamplingOptions
    from grasptune.samplers.orientation import OrientationOptions, sample_orientation_grasps

    surface_rng, sampler_rng, _ = (
        np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(3)
    )
    obj = load_object(mesh_path)
    context = SamplerContext(obj.mesh, load_gripper("franka"),
                             SamplingOptions(max_friction=max_friction), surface_rng,
                             observed)  # fmt: skip
    options = OrientationOptions(normal_filter_friction=max_friction)
    result = sample_orientation_grasps(context, num_grasps, sampler_rng, options)
    return result.grasps, result.funnel.to_dict()


def grasp_settings(name, truth, judge, rec_path, observed, work, num_grasps) -> dict:
    """Grasps on the truth for the reference capture under each of ``GRASP_SETTINGS``, and for
    grasps generated on the true mesh itself (the check's own floor). ``observed``: the
    reconstruction's observed surface (``sidecar_observation(rec_path)``)."""
    results = {}
    truth_path = work / f"{name}_truth.obj"
    truth.export(truth_path)
    own, _ = sample_grasps(truth_path, num_grasps, MAX_FRICTION)
    results["truth's own grasps"] = on_truth_summary(own, judge.judge(own))
    for label, max_friction, observed_only in GRASP_SETTINGS:
        check = observed if observed_only else None
        start = time.perf_counter()
        grasps, funnel = sample_grasps(rec_path, num_grasps, max_friction, observed=check)
        sample_s = time.perf_counter() - start
        verdict = judge.judge(grasps)
        results[label] = {**on_truth_summary(grasps, verdict),
                          "causes": failure_causes(grasps, verdict, judge, observed),
                          "max_friction": max_friction, "observed_only": observed_only,
                          "funnel": funnel, "sample_s": sample_s}  # fmt: skip
    return results


def run_object(path: Path, work: Path, num_grasps: int, settings=SETTINGS) -> dict:
    from grasptune.errors import GrasptuneError
    from grasptune.io.dataset import read_grasps
    from grasptune.io.mesh import load_object
    from grasptune.pipeline import (
        GenerateConfig,
        default_max_friction,
        generate,
        sidecar_observation,
    )
    from grasptune.reconstruct.capture import read_capture
    from grasptune.reconstruct.compare import compare_meshes
    from grasptune.reconstruct.fusion import FusionConfig, fuse
    from grasptune.reconstruct.observed import OBSERVED_RADIUS
    from grasptune.reconstruct.output import write_reconstruction
    from grasptune.reconstruct.plan import plan_views
    from grasptune.reconstruct.synthetic import render_capture
    from grasptune.sensing.sensor import get_sensor

    obj = load_object(path)
    mesh = obj.mesh
    centre = mesh.bounds.mean(axis=0)
    size = 2 * float(np.linalg.norm(mesh.vertices - centre, axis=1).max())
    row = {"object": obj.name, "true_watertight": obj.watertight, "size_m": size, "settings": {}}
    for label, views, noise in settings:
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
            # As `grasptune generate rec.obj` does: the sidecar's friction limit, the check.
            config = GenerateConfig(num_grasps=num_grasps, seed=0,
                                    max_friction=default_max_friction(out)[0])  # fmt: skip
            start = time.perf_counter()
            gen = generate(out, dataset, config)
            entry["generate_s"] = time.perf_counter() - start
            entry["grasps_generated"] = int(gen.funnel["kept"])
            entry["generate_funnel"] = gen.funnel
            entry["generate_max_friction"] = config.max_friction
            share = float(np.mean(rec.vertex_observation <= OBSERVED_RADIUS))
            entry["observed_vertex_share"] = share
            judge = TruthJudge(truth)
            grasps, _ = read_grasps(dataset)
            verdict = judge.judge(grasps)
            observed = sidecar_observation(out)
            entry["on_truth"] = {**on_truth_summary(grasps, verdict),
                                 "causes": failure_causes(grasps, verdict, judge,
                                                          observed)}  # fmt: skip
            row["grasps"] = grasp_settings(obj.name, truth, judge, out, observed, work,
                                           num_grasps)  # fmt: skip
            row["grasps"][DEFAULT_LABEL] = entry["on_truth"]
        else:
            shutil.rmtree(folder)
        row["settings"][label] = entry
    return row


def table_head(caption: str, labels) -> list[str]:
    """The lines that open a per-object table: a blank line, ``caption``, a blank line, the
    header row (an ``object`` column, then ``labels``) and its rule."""
    return ["", caption, "", "| object | " + " | ".join(labels) + " |",
            "|---|" + "---|" * len(labels)]  # fmt: skip


def markdown(rows: list[dict]) -> str:
    ref_label = SETTINGS[0][0]
    lines = [
        "| object | Chamfer mm (32 / 16 / 8 views) | Chamfer mm (2x / 4x noise) | p95 mm | "
        "volume diff | fuse s | observed vertices | grasps on truth (default) | grasps |",
        "|---|---|---|---|---|---|---|---|---|",
    ]

    def chamfer(s, label):
        value = s.get(label, {}).get("chamfer_mm")
        return "-" if label not in s else "failed" if value is None else f"{value:.2f}"

    for row in rows:
        s = row["settings"]
        ref = s[ref_label]
        truth = ref.get("on_truth", {})
        lines.append(
            f"| {row['object']} | {chamfer(s, '32 views')} / {chamfer(s, '16 views')} / "
            f"{chamfer(s, '8 views')} | {chamfer(s, '32 views, 2x noise')} / "
            f"{chamfer(s, '32 views, 4x noise')} | {ref['p95_mm']:.2f} | "
            f"{ref['volume_error']:+.1%} | {ref['fuse_s']:.1f} | "
            f"{ref['observed_vertex_share']:.0%} | {truth.get('both', float('nan')):.1%} | "
            f"{ref['grasps_generated']} |"
        )

    def mean(label, key="chamfer_mm"):
        values = [r["settings"].get(label, {}).get(key) for r in rows]
        values = [v for v in values if v is not None]
        return f"{np.mean(values):.2f}" if values else "-"

    vol = [abs(r["settings"][ref_label]["volume_error"]) for r in rows]
    share = [r["settings"][ref_label]["on_truth"]["both"] for r in rows]
    fuse_s = [r["settings"][ref_label]["fuse_s"] for r in rows]
    counts = [r["settings"][ref_label]["grasps_generated"] for r in rows]
    observed = [r["settings"][ref_label]["observed_vertex_share"] for r in rows]
    lines.append(
        f"| **mean** | {mean('32 views')} / {mean('16 views')} / {mean('8 views')} "
        f"| {mean('32 views, 2x noise')} / {mean('32 views, 4x noise')} | "
        f"{mean(ref_label, 'p95_mm')} | {np.mean(vol):.1%} (abs) | "
        f"{np.mean(fuse_s):.1f} (max {np.max(fuse_s):.1f}) | {np.mean(observed):.0%} | "
        f"{np.mean(share):.1%} (min {np.min(share):.1%}) | min {np.min(counts)} |"
    )
    labels = ["truth's own grasps"] + [g[0] for g in GRASP_SETTINGS] + [DEFAULT_LABEL]
    lines += table_head(
        "Grasps on the truth (collision-free with generate's own samples and force-closed at "
        "mu <= 2); in brackets force-closed alone / free of 1 mm samples too; then the grasps "
        "kept:",
        labels,
    )

    def cell(g):
        return (f"{g['both']:.1%} ({g['force_closed']:.1%} / {g['both_1mm']:.1%}), "
                f"{g['grasps']}")  # fmt: skip

    for row in rows:
        lines.append(f"| {row['object']} | " + " | ".join(cell(row["grasps"][k]) for k in labels)
                     + " |")  # fmt: skip
    means = []
    for k in labels:
        b = [r["grasps"][k]["both"] for r in rows]
        f = [r["grasps"][k]["force_closed"] for r in rows]
        s1 = [r["grasps"][k]["both_1mm"] for r in rows]
        means.append(
            f"{np.mean(b):.1%} ({np.mean(f):.1%} / {np.mean(s1):.1%}), min {np.min(b):.1%}"
        )
    lines.append("| **mean** | " + " | ".join(means) + " |")

    causes_of = (GRASP_SETTINGS[0][0], DEFAULT_LABEL)
    lines += table_head(
        "Why grasps fail on the truth (share of all grasps; each failure under the first cause "
        "that applies: a contact > 2 mm from every depth point / collision / no valid contact "
        "pair (thin wall, miss) / friction), median normal error at observed contacts (at the "
        "friction failures):",
        causes_of,
    )

    def causes(g):
        c = g["causes"]
        shares = " / ".join(f"{100 * c[k]:.1f}" for k in CAUSES)
        err, err_f = c["normal_error_deg_median"], c["normal_error_deg_median_friction_failures"]
        err_f = "-" if err_f is None else f"{err_f:.1f}"
        return f"{shares} %; {err:.1f}° ({err_f}°)"

    for row in rows:
        lines.append(f"| {row['object']} | "
                     + " | ".join(causes(row["grasps"][k]) for k in causes_of) + " |")  # fmt: skip
    means = []
    for k in causes_of:
        c = [r["grasps"][k]["causes"] for r in rows]
        means.append(" / ".join(f"{100 * np.mean([x[m] for x in c]):.1f}" for m in CAUSES) + " %")
    lines.append("| **mean** | " + " | ".join(means) + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", type=Path, default=DEFAULT_OBJECTS)
    parser.add_argument("--only", nargs="*", help="object names (file stems) to run")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--num-grasps", type=int, default=1000)
    parser.add_argument("--grasps-only", action="store_true",
                        help="the 32-view capture only (no 16 / 8 views, no noise)")  # fmt: skip
    add_record_options(parser, "reconstruction")
    args = parser.parse_args()
    started = snapshot()
    settings = SETTINGS[:1] if args.grasps_only else SETTINGS
    paths = sorted(args.objects.glob("*.obj"))
    if args.only:
        paths = [p for p in paths if p.stem in args.only]
    # The commit the code ran from (taken now: others may commit while it runs).
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO_ROOT,
                            capture_output=True, text=True).stdout.strip()  # fmt: skip
    rows = []
    with tempfile.TemporaryDirectory(prefix="grasptune-recon-") as tmp:
        for path in paths:
            start = time.perf_counter()
            row = run_object(path, Path(tmp), args.num_grasps, settings)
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
    meta = {"commit": commit, "machine": platform.processor() or platform.machine(),
            "settings": settings, "num_grasps": args.num_grasps,
            "grasp_settings": GRASP_SETTINGS, "default_label": DEFAULT_LABEL,
            "targets": {"chamfer_mm": TARGET_CHAMFER_MM, "grasp_share": TARGET_GRASP_SHARE,
                        "fuse_s": TARGET_FUSE_S}}  # fmt: skip
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "reconstruction.json").write_text(json.dumps({**meta, "objects": rows}, indent=1))
    scope = f"{len(rows)} objects, " + ("32 views only" if args.grasps_only else "all settings")
    (args.out / "reconstruction.md").write_text(f"commit {commit} ({scope})\n\n{table}\n")
    if not args.no_record:
        body = f"{scope}, {args.num_grasps} grasps per reconstruction:\n\n{table}"
        record_section(args.record_as, body, command_line(__file__), snapshot=started)


if __name__ == "__main__":
    main()
