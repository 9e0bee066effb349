"""Measurements behind the learning stage's design choices, printed in one run.

1. Training throughput of the PointNet classifier (examples/s, batch 64, 2 threads): PointNetGPD's
   widths (per-point 64-128-1024, head 512-256) against ours (64-128-256, head 256-128), the
   per-point layers as ``Conv1d`` (PointNetGPD) or ``Linear`` (ours), at P = 750 and 256 points.
2. Distinct points in single-view training regions (:func:`grasptune.learn.views.view_regions`)
   on one dataset: why training steps use 256 of the 750 points.
3. The online sampler's hidden-finger test (:func:`grasptune.plan.candidates.sample_candidates`):
   over 8 views per object, the share of GPG's hands that collide with the true mesh, and of the
   collision-free force-closed (μ ≤ 0.5 on the truth) hands, that the test keeps.

Timings are reported, never asserted. Run from the repository root with nothing else running::

    .venv/bin/python benchmarks/learning.py
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from record import add_record_options, command_line, record_section, snapshot

REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_OBJECTS = REPO_ROOT.parent / "shared" / "objects"
DEFAULT_DATASET = (
    REPO_ROOT / "benchmarks" / "results" / "simulation_work" / "006_mustard_bottle_orientation.h5"
)
HIDDEN_OBJECTS = ("061_foam_brick", "006_mustard_bottle", "010_potted_meat_can")


def throughput(point_widths, head_widths, conv: bool, points: int, steps: int = 6) -> float:
    import torch
    from torch import nn

    layers: list[nn.Module] = []
    width = 3
    for w in point_widths:
        layers += [nn.Conv1d(width, w, 1) if conv else nn.Linear(width, w), nn.BatchNorm1d(w)]
        layers.append(nn.ReLU())
        width = w
    body = nn.Sequential(*layers)
    head: list[nn.Module] = []
    for w in head_widths:
        head += [nn.Linear(width, w), nn.BatchNorm1d(w), nn.ReLU()]
        width = w
    head.append(nn.Linear(width, 3))
    head_net = nn.Sequential(*head)
    optimiser = torch.optim.Adam([*body.parameters(), *head_net.parameters()])
    x = torch.randn(64, points, 3) * 0.02
    y = torch.randint(0, 3, (64,))

    def step() -> None:
        if conv:
            features = body(x.transpose(1, 2)).amax(dim=2)
        else:
            features = body(x.reshape(-1, 3)).reshape(64, points, -1).amax(dim=1)
        loss = nn.functional.cross_entropy(head_net(features), y)
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()

    for _ in range(2):
        step()
    started = time.perf_counter()
    for _ in range(steps):
        step()
    return 64 * steps / (time.perf_counter() - started)


def markdown_table(columns: list[str], rows: list[list[str]]) -> str:
    """A GitHub Markdown table."""
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    return "\n".join(lines + ["| " + " | ".join(row) + " |" for row in rows])


HIDDEN_COLUMNS = [
    "object",
    "hands",
    "collide with truth",
    "kept of those",
    "good",
    "kept of good",
    "views with a good hand kept",
]


def hidden_fingers(objects: Path, names, views: int) -> list[list[str]]:
    """Prints the hidden-finger test per object; returns its rows (``HIDDEN_COLUMNS``)."""
    from grasptune.evaluation.trials import load_evaluation_object
    from grasptune.geometry.collision import collides
    from grasptune.geometry.point_grid import build_grid
    from grasptune.geometry.surface import sample_even
    from grasptune.gripper import load_gripper
    from grasptune.plan.candidates import hidden_finger_points, sample_candidates
    from grasptune.plan.cloud import capture_cloud, preprocess_cloud
    from grasptune.plan.scoring import KnownObject, true_min_friction
    from grasptune.sensing.render import Renderer
    from grasptune.sensing.views import table_scene, view_camera
    from grasptune.sim.tabletop import TabletopSim

    gripper = load_gripper("franka")
    rows = []
    print("\nhidden-finger test (8 settled poses and views per object, seed 0):")
    print("object | hands | collide with truth | kept of those | good | kept of good | views")
    for name in names:
        mesh = load_evaluation_object(objects / f"{name}.obj")
        sim = TabletopSim(mesh, gripper)
        surface = sample_even(mesh, 0.002, np.random.default_rng(0)).points
        totals = np.zeros(5)
        views_with_good = [0, 0]
        for trial in range(views):
            rng = np.random.default_rng([0, trial])
            pose = sim.sample_pose(rng)
            scene = table_scene(mesh.vertices, mesh.faces, pose)
            camera = view_camera(scene.vertices.mean(axis=0), rng)
            cloud = preprocess_cloud(capture_cloud(scene, camera, rng, renderer=Renderer(scene)))
            hands = sample_candidates(cloud, gripper, rng, max_hidden_points=None)
            rot, org = hands.poses[:, :3, :3], hands.poses[:, :3, 3]
            truth = build_grid(surface @ pose[:3, :3].T + pose[:3, 3], 0.005)
            hit = collides(truth, rot, org, gripper.boxes().collision)
            mu = true_min_friction(hands, KnownObject(mesh, pose, gripper.max_opening))
            good = ~hit & (mu <= 0.5)
            kept = hidden_finger_points(cloud, rot, org, gripper).max(axis=1) == 0
            totals += [len(hands), hit.sum(), (hit & kept).sum(), good.sum(), (good & kept).sum()]
            views_with_good[0] += bool(good.any())
            views_with_good[1] += bool((good & kept).any())
        n, h, hk, g, gk = totals
        print(
            f"{name} | {n:.0f} | {h / n:.0%} | {hk / max(h, 1):.0%} | {g:.0f} | "
            f"{gk / max(g, 1):.0%} | good hand kept in {views_with_good[1]} of the "
            f"{views_with_good[0]} views that had one"
        )
        rows.append(
            [
                name,
                f"{n:.0f}",
                f"{h / n:.0%}",
                f"{hk / max(h, 1):.0%}",
                f"{g:.0f}",
                f"{gk / max(g, 1):.0%}",
                f"{views_with_good[1]} of the {views_with_good[0]} that had one",
            ]
        )
    return rows


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--objects", type=Path, default=DEFAULT_OBJECTS)
    parser.add_argument("--dataset", type=Path, default=DEFAULT_DATASET)
    parser.add_argument("--views", type=int, default=8)
    add_record_options(parser, "learning")
    args = parser.parse_args()
    started = snapshot()

    import torch

    torch.set_num_threads(2)
    rates_rows = []
    print("training throughput, examples/s (batch 64, 2 threads):")
    print("widths | layers | P=750 | P=256")
    for widths, head, label in (
        ((64, 128, 1024), (512, 256), "PointNetGPD 64-128-1024 / 512-256"),
        ((64, 128, 256), (256, 128), "ours 64-128-256 / 256-128"),
    ):
        for conv in (True, False):
            rates = [throughput(widths, head, conv, p) for p in (750, 256)]
            kind = "Conv1d" if conv else "Linear"
            print(f"{label} | {kind} | {rates[0]:.0f} | {rates[1]:.0f}")
            rates_rows.append([label, kind, f"{rates[0]:.0f}", f"{rates[1]:.0f}"])
    sections = [
        "Training throughput, examples/s (batch 64, 2 threads):",
        "",
        markdown_table(["widths", "layers", "P=750", "P=256"], rates_rows),
        "",
    ]

    if args.dataset.exists():
        from grasptune.io.dataset import read_gripper, read_mesh, read_scores
        from grasptune.learn.views import view_regions

        regions = view_regions(
            read_mesh(args.dataset),
            read_scores(args.dataset)["poses"],
            read_gripper(args.dataset).boxes().closing_region,
            750,
            np.random.default_rng(0),
        )
        q = np.percentile(regions.counts, [5, 25, 50, 75, 95])
        print(
            f"\nsingle-view regions of {args.dataset.name}: distinct points "
            + ", ".join(f"p{p} {v:.0f}" for p, v in zip((5, 25, 50, 75, 95), q))
        )
        sections += [
            "Distinct points in single-view training regions (percentiles):",
            "",
            markdown_table(
                ["dataset", "p5", "p25", "p50", "p75", "p95"],
                [[args.dataset.name, *(f"{v:.0f}" for v in q)]],
            ),
            "",
        ]
    else:
        print(f"\n{args.dataset} missing (made by benchmarks/simulation.py): region counts skipped")
        sections += [f"`{args.dataset.name}` missing: region counts skipped.", ""]

    hidden = hidden_fingers(args.objects, HIDDEN_OBJECTS, args.views)
    sections += [
        f"Hidden-finger test ({args.views} settled poses and views per object, seed 0):",
        "",
        markdown_table(HIDDEN_COLUMNS, hidden),
    ]
    if not args.no_record:
        record_section(
            args.record_as, "\n".join(sections), command_line(__file__), snapshot=started
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
