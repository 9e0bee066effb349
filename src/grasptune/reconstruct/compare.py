"""A reconstruction against the true mesh: surface distance and volume.

**Chamfer distance** here is the symmetric mean of nearest-surface distances: ``count`` points
drawn uniformly by area on each mesh, each point's distance to the nearest point of the *other
mesh's surface* (exact point-to-triangle distance, not point-to-sample), and the mean of the two
directions' means, in metres. The 95th percentile of all those distances is reported too.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from grasptune.extras import require
from grasptune.geometry.surface import sample_uniform

if TYPE_CHECKING:
    import trimesh


class SurfaceComparison(NamedTuple):
    """Distances between two surfaces, metres; volumes in m³.

    Attributes:
        chamfer: mean of the two directions' mean distances.
        to_truth: mean distance from reconstruction samples to the true surface.
        from_truth: mean distance from true-surface samples to the reconstruction.
        p95: 95th percentile of both directions' distances together.
        volume: enclosed volume of the reconstruction.
        true_volume: enclosed volume of the truth (NaN when it is not closed).
        volume_error: (volume - true_volume) / true_volume.
    """

    chamfer: float
    to_truth: float
    from_truth: float
    p95: float
    volume: float
    true_volume: float
    volume_error: float


def surface_distance(points: np.ndarray, mesh: trimesh.Trimesh) -> np.ndarray:
    """Distance from (N, 3) points (metres) to the nearest point of ``mesh``: (N,) metres."""
    o3d = require("open3d", "comparing a reconstruction with its true mesh")

    scene = o3d.t.geometry.RaycastingScene()
    centre = mesh.bounds.mean(axis=0)  # float32 precision relative to the object
    scene.add_triangles(
        o3d.core.Tensor((mesh.vertices - centre).astype(np.float32)),
        o3d.core.Tensor(np.asarray(mesh.faces, dtype=np.uint32)),
    )
    query = o3d.core.Tensor((points - centre).astype(np.float32))
    return scene.compute_distance(query).numpy().astype(np.float64)


def compare_meshes(
    reconstruction: trimesh.Trimesh,
    truth: trimesh.Trimesh,
    rng: np.random.Generator,
    count: int = 20_000,
) -> SurfaceComparison:
    """Chamfer distance and volumes of two meshes in the same frame (metres)."""
    a = sample_uniform(reconstruction, count, rng).points
    b = sample_uniform(truth, count, rng).points
    to_truth = surface_distance(a, truth)
    from_truth = surface_distance(b, reconstruction)
    volume = float(reconstruction.volume)
    true_volume = float(truth.volume) if truth.is_watertight else float("nan")
    return SurfaceComparison(
        chamfer=float(0.5 * (to_truth.mean() + from_truth.mean())),
        to_truth=float(to_truth.mean()),
        from_truth=float(from_truth.mean()),
        p95=float(np.percentile(np.concatenate([to_truth, from_truth]), 95)),
        volume=volume,
        true_volume=true_volume,
        volume_error=(volume - true_volume) / true_volume if truth.is_watertight else float("nan"),
    )
