"""Benchmark of contact normals and pad contacts: how right are the force-closure labels?

Part 1, primitives with scan-like noise (a box, a cylinder, a sphere, triangulated at 1.5-3 mm,
every vertex moved by Gaussian noise of ``--noise`` mm per axis). Grasps are sampled by the
orientation method with three contact models:

- ``before``: Dex-Net's centre-line contacts with each contact triangle's normal (grasptune's
  labels before schema 2);
- ``normals``: the same contacts with the normal of the surrounding 2 mm of surface;
- ``pads`` (the default now): contacts where the pads first touch, with those normals.

Each grasp's label is checked against two truths, both with the exact shape's analytic normals:
``same contacts``, force closure at the contacts the label was computed at (how right the label
is about the contacts it names: the normals' error alone), and ``exact pads``, force closure
where rigid pads first touch the exact shape (its finely triangulated copy, through the same
exact pad sweep: what real pads meet). Where the pads meet the exact shape inside their rims
(a tangent point, an edge across the pad) the true contact normal is the pad's own; where a
pad's rim touches, the analytic surface normal (of the face nearest to the contact, on an
edge). Reported: the share of "good" labels (μ ≤ 0.5) that
are not good in truth, the share of grasps whose PointNetGPD sweep bucket equals the truth's, and
the median error of the worst contact angle.

The noise is "scan-like" when the triangles' normals deviate from their 2 mm neighbourhood as
much as on the shared YCB scans: a median of 0.7-2.7° there, 1.8-2.3° on these primitives at
0.05 mm (the default), 2.8-4.5° at 0.1 mm.

Part 2, the shared scans: the share of pad contacts whose triangle's normal is more than 20° off
the surface normal now used, how the μ distribution moves (old labels against new), and the cost
of the change in warm sampling time (in-process :func:`grasptune.pipeline.sample_grasps`, the
same seed, after one warm-up run).

Part 3, physics that agrees with the labels: on a few scans (published masses, 1,500 grasps),
the simulated held rate per labelled-μ bucket, under the trial protocol's impratio of 10 (before)
and 100 (now, see :class:`grasptune.sim.protocol.SimProtocol`), with the outcome agreement,
the ``no_stall`` count and trials per second of each.

Run from the repository root (2 cores: nothing else running)::

    .venv/bin/python benchmarks/contacts.py
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np
import trimesh

from record import add_record_options, command_line, record_section, snapshot

REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_OBJECTS = REPO_ROOT.parent / "shared" / "objects"
DEFAULT_OUT = REPO_ROOT / "benchmarks" / "results"
GOOD = 0.5
MODELS = {
    "before": {"contact_model": "centre-line", "normal_radius": 0.0},
    "normals": {"contact_model": "centre-line"},
    "pads": {},
}


#: The primitives, metres: the box's half extents, the cylinder's radius and half height, the
#: sphere's radius.
BOX_HALF = np.array([0.03, 0.02, 0.04])
CYLINDER_RADIUS, CYLINDER_HALF_HEIGHT = 0.03, 0.045
SPHERE_RADIUS = 0.035


def primitive(name: str) -> tuple[trimesh.Trimesh, trimesh.Trimesh]:
    """(coarse 1.5-3 mm triangulation, fine copy for the truth) of a primitive at the origin."""
    if name == "box":
        exact = trimesh.creation.box(extents=2 * BOX_HALF)
        coarse = exact
    elif name == "cylinder":
        size = {"radius": CYLINDER_RADIUS, "height": 2 * CYLINDER_HALF_HEIGHT}
        exact = trimesh.creation.cylinder(**size, sections=1024)
        coarse = trimesh.creation.cylinder(**size, sections=80)
    elif name == "sphere":
        exact = trimesh.creation.icosphere(subdivisions=7, radius=SPHERE_RADIUS)
        coarse = trimesh.creation.icosphere(subdivisions=4, radius=SPHERE_RADIUS)
    else:
        raise ValueError(name)
    vertices, faces = trimesh.remesh.subdivide_to_size(coarse.vertices, coarse.faces, 0.003)
    coarse = trimesh.Trimesh(vertices, faces)
    coarse.merge_vertices()
    return coarse, exact


def _box_gaps(points: np.ndarray) -> np.ndarray:
    """(M, 3) distance of each of (M, 3) points inside the exact box to its face along each axis,
    metres."""
    return BOX_HALF - np.abs(points)


def _radial(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The (M, 3) points' components across the cylinder's axis (z), and their lengths (M,)."""
    radial = points.copy()
    radial[:, 2] = 0.0
    return radial, np.linalg.norm(radial, axis=-1)


def _nearer_cap(points: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """(M,) whether the exact cylinder's cap is nearer to each point than its side."""
    return CYLINDER_HALF_HEIGHT - np.abs(points[:, 2]) < CYLINDER_RADIUS - radius


def analytic_normals(name: str, points: np.ndarray) -> np.ndarray:
    """Outward normals of the exact primitive at (M, 3) points on (or just inside) it: of the
    nearest face (by distance, so that a point 0.1 mm inside an edge gets the face it is nearer
    to whatever the box's extents)."""
    if name == "sphere":
        return points / np.linalg.norm(points, axis=-1, keepdims=True)
    if name == "box":
        axis = np.argmin(_box_gaps(points), axis=-1)
        out = np.zeros_like(points)
        out[np.arange(len(points)), axis] = np.sign(points[np.arange(len(points)), axis])
        return out
    radial, r = _radial(points)
    cap = _nearer_cap(points, r)
    out = radial / np.maximum(r, 1e-12)[:, None]
    out[cap] = np.array([0.0, 0.0, 1.0]) * np.sign(points[cap, 2])[:, None]
    return out


#: A truth contact within this of two of the exact shape's faces lies on their edge, metres
#: (half the pads' snap distance).
EDGE_TOLERANCE = 0.0005


def _edge_normals(name: str, points: np.ndarray) -> np.ndarray:
    """(M, 3) the exact shape's outward normal of the second face whose surface passes within
    EDGE_TOLERANCE of each point (on an edge of the box or a rim of the cylinder's caps),
    zero where there is none (a face, the sphere)."""
    out = np.zeros_like(points)
    if name == "box":
        gap = _box_gaps(points)
        order = np.argsort(gap, axis=1, kind="stable")
        rows = np.arange(len(points))
        second = order[:, 1]
        edge = gap[rows, second] <= EDGE_TOLERANCE
        out[rows[edge], second[edge]] = np.sign(points[rows[edge], second[edge]])
    elif name == "cylinder":
        radial, r = _radial(points)
        edge = (np.abs(CYLINDER_RADIUS - r) <= EDGE_TOLERANCE) & (
            np.abs(CYLINDER_HALF_HEIGHT - np.abs(points[:, 2])) <= EDGE_TOLERANCE
        )
        cap = _nearer_cap(points, r)  # the nearest is the cap: the other is radial
        other = np.where(
            cap[:, None],
            radial / np.maximum(r, 1e-12)[:, None],
            np.array([0.0, 0.0, 1.0]) * np.sign(points[:, 2])[:, None],
        )
        out[edge] = other[edge]
    return out


def rim_truth_normals(name: str, points: np.ndarray, rims: np.ndarray) -> np.ndarray:
    """(M, 3) the exact contact normal where a pad's straight rim, direction ``rims`` (M, 3;
    zero: a corner of the pad), presses on the exact shape at ``points``: on a face its normal;
    on an edge whose two faces lean opposite ways along the rim, the combination of their
    normals perpendicular to it (perpendicular to both the edge and the rim); otherwise the
    nearest face's normal."""
    first = analytic_normals(name, points)
    second = _edge_normals(name, points)
    lean_a = np.sum(first * rims, axis=-1)
    lean_b = np.sum(second * rims, axis=-1)
    crossing = np.any(second != 0, axis=-1) & (lean_a * lean_b < 0)
    combined = np.abs(lean_b)[:, None] * first + np.abs(lean_a)[:, None] * second
    combined /= np.maximum(np.linalg.norm(combined, axis=-1, keepdims=True), 1e-12)
    return np.where(crossing[:, None], combined, first)


def noisy(mesh: trimesh.Trimesh, sigma: float, rng: np.random.Generator) -> trimesh.Trimesh:
    return trimesh.Trimesh(mesh.vertices + rng.normal(0, sigma, mesh.vertices.shape), mesh.faces)


def _facing(grasps) -> np.ndarray:
    """(N, 2, 3) the outward normal each pad presses against: ∓ the closing axis."""
    closing = grasps.rotations[:, :, 1]
    return np.stack([-closing, closing], axis=1)


def truth_at_contacts(name, grasps, rims=None) -> np.ndarray:
    """μ at each grasp's stored contacts with the exact shape's analytic normals there (where
    a pad's straight rim touched, ``rims`` (N, 2, 3), the exact normal perpendicular to it),
    except at pad contacts whose label took the pad's own normal (the object met the pad's face
    inside its rim), which keep it: (N,)."""
    from grasptune.geometry.force_closure import min_friction

    points = grasps.contacts.reshape(-1, 3)
    if rims is None:
        normals = analytic_normals(name, points).reshape(-1, 2, 3)
    else:
        normals = rim_truth_normals(name, points, rims.reshape(-1, 3)).reshape(-1, 2, 3)
    facing = _facing(grasps)
    pad_normal = np.all(np.isclose(grasps.normals, facing, atol=1e-12), axis=-1, keepdims=True)
    return min_friction(grasps.contacts, np.where(pad_normal, facing, normals))


def truth_pads(name, exact_triangles, grasps, region_box, depth) -> np.ndarray:
    """μ where rigid pads first touch the exact shape: the analytic normal where a pad's rim
    touches, the pad's own where the shape meets the pad's face (geometry/pads.py): (N,)."""
    from grasptune.geometry.force_closure import min_friction
    from grasptune.geometry.pads import pad_contacts, rim_directions

    pads = pad_contacts(exact_triangles, grasps.rotations, grasps.origins, region_box, depth)
    contacts = np.nan_to_num(pads.contacts)
    rims = rim_directions(grasps.rotations, pads).reshape(-1, 3)
    normals = rim_truth_normals(name, contacts.reshape(-1, 3), rims).reshape(-1, 2, 3)
    normals = np.where(pads.on_rim[..., None], normals, _facing(grasps))
    return np.where(pads.found, min_friction(contacts, normals), np.inf)


def label_quality(mu: np.ndarray, truth: np.ndarray) -> dict:
    from grasptune.constants import POINTNETGPD_FRICTION_SWEEP
    from grasptune.geometry.force_closure import sweep_labels

    good = mu <= GOOD
    labels = sweep_labels(mu, POINTNETGPD_FRICTION_SWEEP)
    true_labels = sweep_labels(truth, POINTNETGPD_FRICTION_SWEEP)
    return {
        "grasps": len(mu),
        "good": int(good.sum()),
        "false_good": float(np.mean(truth[good] > GOOD)) if good.any() else float("nan"),
        "false_good_count": int(np.sum(truth[good] > GOOD)),
        "bucket_agreement": float(np.mean(labels == true_labels)),
        "median_abs_angle_error_deg": float(
            np.degrees(np.median(np.abs(np.arctan(mu) - np.arctan(np.minimum(truth, 1e6)))))
        ),
    }


def primitives_part(noise_mm: list[float], grasps_per: int, seed: int) -> list[dict]:
    from grasptune.geometry.pads import pad_contacts, rim_directions, surface_triangles
    from grasptune.gripper import load_gripper
    from grasptune.samplers.candidates import SamplerContext, SamplingOptions
    from grasptune.samplers.orientation import sample_orientation_grasps

    gripper = load_gripper("franka")
    region_box = gripper.boxes().closing_region
    rows = []
    for name in ("box", "cylinder", "sphere"):
        coarse, exact = primitive(name)
        edges = coarse.edges_unique_length
        exact_triangles = surface_triangles(exact)
        for sigma in noise_mm:
            mesh = noisy(coarse, sigma / 1000, np.random.default_rng(seed + 1))
            for model, options in MODELS.items():
                sampling = SamplingOptions(**options)
                context = SamplerContext(mesh, gripper, sampling, np.random.default_rng(seed + 2))
                grasps = sample_orientation_grasps(
                    context, grasps_per, np.random.default_rng(seed + 3)
                ).grasps
                mu = grasps.min_friction
                row = {
                    "object": name,
                    "noise_mm": sigma,
                    "edge_mm": [float(np.quantile(edges, q) * 1000) for q in (0.1, 0.9)],
                    "model": model,
                }
                rims = None
                if sampling.contact_model == "pads":  # the rims the label's pads touched
                    pads = pad_contacts(context.triangles, grasps.rotations, grasps.origins,
                                        region_box, sampling.pad_depth)  # fmt: skip
                    rims = rim_directions(grasps.rotations, pads)
                truths = {
                    "same contacts": truth_at_contacts(name, grasps, rims),
                    "exact pads": truth_pads(
                        name, exact_triangles, grasps, region_box, sampling.pad_depth
                    ),
                }
                for truth_name, truth in truths.items():
                    rows.append({**row, "truth": truth_name, **label_quality(mu, truth)})
                    print(json.dumps(rows[-1]), flush=True)
    return rows


def scans_part(objects: Path, names: list[str] | None, seed: int) -> list[dict]:
    from grasptune.io.mesh import load_object
    from grasptune.pipeline import GenerateConfig, sample_grasps

    paths = sorted(p for p in objects.glob("*.obj"))
    if names:
        paths = [p for p in paths if p.stem in names]
    rows = []
    warm = False
    for path in paths:
        obj = load_object(path)
        made = {}
        for model in ("before", "pads"):
            config = GenerateConfig(seed=seed, **MODELS[model])
            if not warm:
                sample_grasps(obj, config)  # compiles and loads kernels once
                warm = True
            start = time.perf_counter()
            made[model] = sample_grasps(obj, config)
            made[model + "_s"] = time.perf_counter() - start
        grasps = made["pads"].grasps
        _, _, faces = obj.mesh.nearest.on_surface(grasps.contacts.reshape(-1, 3))
        triangle = obj.mesh.face_normals[faces]
        cos = np.sum(triangle * grasps.normals.reshape(-1, 3), axis=-1)
        off = np.degrees(np.arccos(np.clip(cos, -1, 1)))
        before, after = made["before"].grasps.min_friction, grasps.min_friction
        quantiles = (0.1, 0.25, 0.5, 0.75, 0.9)
        row = {
            "object": path.stem,
            "triangle_off_20deg": float(np.mean(off > 20)),
            "mu_before": [float(np.quantile(before, q)) for q in quantiles],
            "mu_after": [float(np.quantile(after, q)) for q in quantiles],
            "good_before": float(np.mean(before <= GOOD)),
            "good_after": float(np.mean(after <= GOOD)),
            "grasps_before": len(before),
            "grasps_after": len(after),
            "sample_s_before": made["before_s"],
            "sample_s_after": made["pads_s"],
        }
        rows.append(row)
        print(json.dumps(row), flush=True)
    return rows


SIM_OBJECTS = (("006_mustard_bottle", 0.603), ("052_extra_large_clamp", 0.202),
               ("013_apple", 0.068), ("061_foam_brick", 0.028))  # fmt: skip
BUCKETS = ((0.0, 0.4), (0.4, 1.0), (1.0, 2.0))


def _mean_where(values: np.ndarray, mask: np.ndarray) -> float:
    return float(values[mask].mean()) if mask.any() else float("nan")


def physics_part(objects: Path, num_grasps: int, seed: int, work: Path) -> list[dict]:
    import shutil

    from grasptune.io.dataset import read_scores, read_sim
    from grasptune.pipeline import GenerateConfig, generate
    from grasptune.sim.protocol import SimProtocol
    from grasptune.sim.runner import SimulateConfig, simulate

    rows = []
    for name, mass in SIM_OBJECTS:
        base = work / f"{name}.h5"
        config = GenerateConfig(num_grasps=num_grasps, seed=seed, mass=mass)
        generate(objects / f"{name}.obj", base, config, overwrite=True)
        simulate(base, SimulateConfig(limit=50))  # decomposes once (cached) and warms up
        mu = read_scores(base)["min_friction"]
        row = {"object": name, "grasps": len(mu)}
        held = {}
        for impratio in (10.0, 100.0):
            path = work / f"{name}_{impratio:g}.h5"
            shutil.copyfile(base, path)
            start = time.perf_counter()
            simulate(path, SimulateConfig(protocol=SimProtocol(impratio=impratio)), overwrite=True)
            seconds = time.perf_counter() - start
            result = read_sim(path)
            held[impratio] = np.asarray(result["held"], bool)
            reasons = list(result["attrs"]["failure_reasons"])
            failure = np.asarray(result["failure"])
            row[f"impratio_{impratio:g}"] = {
                "held": float(held[impratio].mean()),
                "no_stall": int(np.sum(failure == reasons.index("no_stall"))),
                "trials_per_s": len(mu) / seconds,
                "held_by_mu": [
                    _mean_where(held[impratio], (mu > lo) & (mu <= hi)) for lo, hi in BUCKETS
                ],
            }
        row["bucket_sizes"] = [int(np.sum((mu > lo) & (mu <= hi))) for lo, hi in BUCKETS]
        row["agreement"] = float(np.mean(held[10.0] == held[100.0]))
        rows.append(row)
        print(json.dumps(row), flush=True)
    return rows


def render(
    primitive_rows: list[dict], scan_rows: list[dict], physics_rows: list[dict], grasps: int
) -> tuple[str, list[str]]:
    from grasptune.evaluation.statistics import wilson_interval

    lines = [
        f"Primitives with scan-like noise ({grasps:,} orientation-method grasps each; "
        f'"good" = μ ≤ {GOOD}; truth: the exact shape with analytic normals; the share of good '
        "labels not good in truth with its 95 % Wilson interval):",
        "",
        "| object | noise (mm) | contacts, normals | truth | good | good not good in truth "
        "| same PointNetGPD bucket | median angle error |",
        "|---|---|---|---|---|---|---|---|",
    ]
    names = {"before": "centre line, triangle", "normals": "centre line, 2 mm",
             "pads": "pads, 2 mm"}  # fmt: skip
    for r in primitive_rows:
        low, high = wilson_interval(r["false_good_count"], r["good"])
        lines.append(
            f"| {r['object']} | {r['noise_mm']:g} | {names[r['model']]} | {r['truth']} | "
            f"{r['good']} | {r['false_good']:.1%} ({low:.1%}–{high:.1%}) | "
            f"{r['bucket_agreement']:.1%} | "
            f"{r['median_abs_angle_error_deg']:.2f}° |"
        )
    lines += [
        "",
        "Shared scans (6,500 grasps, seed 0; μ quantiles q10/q50/q90; sampling seconds warm, "
        "in-process):",
        "",
        "| object | triangle > 20° off | μ before | μ after | μ ≤ 0.5 before | μ ≤ 0.5 after "
        "| sample s before | after |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in scan_rows:
        b, a = r["mu_before"], r["mu_after"]
        lines.append(
            f"| {r['object']} | {r['triangle_off_20deg']:.1%} | {b[0]:.2f}/{b[2]:.2f}/{b[4]:.2f} "
            f"| {a[0]:.2f}/{a[2]:.2f}/{a[4]:.2f} | {r['good_before']:.1%} | "
            f"{r['good_after']:.1%} | {r['sample_s_before']:.2f} | {r['sample_s_after']:.2f} |"
        )
    if physics_rows:
        lines += [
            "",
            "Held in simulation by labelled μ (published masses, default protocol, impratio 10 "
            "→ 100):",
            "",
            "| object | grasps per μ bucket (≤ 0.4 / ≤ 1 / ≤ 2) | held ≤ 0.4 | held ≤ 1 "
            "| held ≤ 2 | held, all | no_stall | trials/s | same outcome |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for r in physics_rows:
            a, b = r["impratio_10"], r["impratio_100"]
            cells = [f"{x:.2f} → {y:.2f}" for x, y in zip(a["held_by_mu"], b["held_by_mu"])]
            lines.append(
                f"| {r['object']} | {' / '.join(map(str, r['bucket_sizes']))} | "
                + " | ".join(cells)
                + f" | {a['held']:.1%} → {b['held']:.1%} | {a['no_stall']} → {b['no_stall']} | "
                f"{a['trials_per_s']:.0f} → {b['trials_per_s']:.0f} | {r['agreement']:.1%} |"
            )
    summary = []
    for model, truth in (("before", "same contacts"), ("normals", "same contacts"),
                         ("pads", "same contacts"), ("before", "exact pads"),
                         ("pads", "exact pads")):  # fmt: skip
        picked = [r for r in primitive_rows if r["model"] == model and r["truth"] == truth]
        if picked:
            summary.append(
                f"{names[model]} against {truth} truth: good labels not good in truth "
                f"{max(r['false_good'] for r in picked):.1%} at worst, same bucket "
                f"{min(r['bucket_agreement'] for r in picked):.1%} at worst"
            )
    if scan_rows:
        off = np.mean([r["triangle_off_20deg"] for r in scan_rows])
        cost = np.median([r["sample_s_after"] / r["sample_s_before"] for r in scan_rows])
        summary.append(
            f"scans: mean share of contacts whose triangle is > 20° off the surface normal "
            f"{off:.1%}; sampling time after/before, median ratio {cost:.2f}"
        )
    return "\n".join(lines), summary


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--noise", type=float, nargs="+", default=[0.05, 0.1], help="mm")
    parser.add_argument("--grasps", type=int, default=6000, help="per primitive and noise level")
    parser.add_argument("--objects", type=Path, default=DEFAULT_OBJECTS)
    parser.add_argument("--only", nargs="*", help="shared objects to use (default all)")
    parser.add_argument("--no-scans", action="store_true")
    parser.add_argument("--no-physics", action="store_true")
    parser.add_argument("--sim-grasps", type=int, default=1500)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    add_record_options(parser, "contacts")
    args = parser.parse_args()
    started = snapshot()
    primitive_rows = primitives_part(args.noise, args.grasps, args.seed)
    scan_rows = [] if args.no_scans else scans_part(args.objects, args.only, args.seed)
    physics_rows = []
    if not args.no_physics:
        import tempfile

        work = Path(tempfile.mkdtemp(prefix="contacts-bench-"))
        physics_rows = physics_part(args.objects, args.sim_grasps, args.seed, work)
    body, summary = render(primitive_rows, scan_rows, physics_rows, args.grasps)
    print(body)
    for line in summary:
        print(line)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "contacts.json").write_text(
        json.dumps(
            {"primitives": primitive_rows, "scans": scan_rows, "physics": physics_rows}, indent=1
        )
    )
    if not args.no_record:
        caption = (
            f"On {platform.processor() or platform.machine()}, Python {sys.version.split()[0]}:"
        )
        text = "\n".join([caption, "", body, "", *(f"- {line}" for line in summary)])
        record_section(args.record_as, text, command_line(__file__), snapshot=started)
    return 0


if __name__ == "__main__":
    sys.exit(main())
