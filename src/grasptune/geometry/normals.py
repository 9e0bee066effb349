"""Contact normals from the surface around a contact, not from the one triangle it lies on.

On a scanned mesh (1-3 mm triangles that follow the scan's noise) a single triangle's normal is
often tens of degrees off the surface a finger pad presses on, and force closure computed from it
is wrong in a large share of grasps. Here the normal at a point is the area-weighted mean of the
face normals of the surface within ``radius`` of it (2 mm by default, about a ninth of a pad's
side, :data:`grasptune.constants.CONTACT_NORMAL_RADIUS`), estimated from a dense uniform cloud of
surface samples that carry their face's normal (uniform by area, so a plain mean of the samples'
normals is an area-weighted mean of the faces').

Two passes keep the mean to one side of the surface:

1. the samples whose normal points the same way as a *reference* normal (dot product > 0): the
   triangle's own normal, or the direction a pad comes from. The far side of a thin wall (a mug's
   wall, a box's lid) lies within the radius but faces the other way, so it is never averaged in;
2. the same samples weighted by ``cos(θ)^KEEP_POWER``, θ their angle to the first mean
   (:data:`KEEP_POWER`: a sample 30° off counts a third, 45° off a sixteenth): this leans the mean
   towards the face that holds most of the neighbourhood, so a contact 1 mm from a box's edge
   gets close to its face's normal, not the mean of the two faces, while the result changes
   smoothly with the contact's place (a hard cut would flip between the faces from one sample
   to the next).

Where no sample passes, the reference is returned (count 0).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numba import njit, prange

from grasptune.geometry.point_grid import PointGrid, build_grid
from grasptune.geometry.surface import sample_count, sample_uniform

if TYPE_CHECKING:
    import trimesh

#: The second pass weighs each sample by the cosine of its angle to the first mean to this power.
KEEP_POWER = 8

#: Spacing of the normal cloud's samples, metres: four per mm², about 50 within a 2 mm radius.
NORMAL_SAMPLE_SPACING = 0.0005


#: The normal cloud's grid has at most this many cells along its longest side.
MAX_CELLS_PER_AXIS = 200


class NormalCloud(NamedTuple):
    """Surface samples with their faces' outward normals, bucketed for radius queries.

    Attributes:
        grid: the samples' grid (cells of at least ``radius``), metres, object frame.
        normals: (S, 3) unit outward normals, in the grid's sorted order.
        radius: the neighbourhood radius, metres.
    """

    grid: PointGrid
    normals: np.ndarray
    radius: float


def normal_cloud(
    mesh: trimesh.Trimesh,
    radius: float,
    rng: np.random.Generator,
    spacing: float = NORMAL_SAMPLE_SPACING,
) -> NormalCloud:
    """Sample ``mesh`` uniformly (one point per ``spacing``² of area) for normal queries.

    Args:
        mesh: the object, metres.
        radius: the neighbourhood radius, metres (> 0).
        rng: draws the samples.
        spacing: metres; the cloud has about area / spacing² points.
    """
    if not (np.isfinite(radius) and radius > 0):
        raise ValueError(f"the normal radius must be a positive length, got {radius}")
    samples = sample_uniform(mesh, sample_count(mesh.area, spacing, least=64), rng)
    # Cells of one radius, or coarser on a large object so that the dense grid stays small.
    cell = max(radius, float(np.ptp(samples.points, axis=0).max()) / MAX_CELLS_PER_AXIS)
    grid = build_grid(samples.points, cell)
    normals = np.ascontiguousarray(samples.normals[grid.order], dtype=np.float64)
    return NormalCloud(grid, normals, float(radius))


@njit(cache=True, inline="always")
def _mean_normal(points, normals, cell_start, grid_origin, cell, dims, q, ref, radius, power):
    """Sum of the unit normals within ``radius`` of ``q`` that face like ``ref`` (positive dot
    product), each weighted by that dot product to ``power``: (sx, sy, sz, count)."""
    r2 = radius * radius
    lo = np.empty(3, np.int64)
    hi = np.empty(3, np.int64)
    for a in range(3):
        lo[a] = max(int(np.floor((q[a] - radius - grid_origin[a]) / cell)), 0)
        hi[a] = min(int(np.floor((q[a] + radius - grid_origin[a]) / cell)), dims[a] - 1)
    sx, sy, sz = 0.0, 0.0, 0.0
    n = 0
    for ix in range(lo[0], hi[0] + 1):
        for iy in range(lo[1], hi[1] + 1):
            for iz in range(lo[2], hi[2] + 1):
                c = (ix * dims[1] + iy) * dims[2] + iz
                for k in range(cell_start[c], cell_start[c + 1]):
                    dx = points[k, 0] - q[0]
                    dy = points[k, 1] - q[1]
                    dz = points[k, 2] - q[2]
                    if dx * dx + dy * dy + dz * dz > r2:
                        continue
                    dot = normals[k, 0] * ref[0] + normals[k, 1] * ref[1] + normals[k, 2] * ref[2]
                    if dot <= 0.0:
                        continue
                    w = dot**power
                    sx += w * normals[k, 0]
                    sy += w * normals[k, 1]
                    sz += w * normals[k, 2]
                    n += 1
    return sx, sy, sz, n


@njit(cache=True, parallel=True)
def _neighbourhood_normals(
    points, normals, cell_start, grid_origin, cell, dims, queries, references, radius, power,
    out, counts,
):  # fmt: skip
    for i in prange(queries.shape[0]):
        q = queries[i]
        ref = references[i]
        out[i, 0], out[i, 1], out[i, 2] = ref[0], ref[1], ref[2]
        counts[i] = 0
        if not (np.isfinite(q[0]) and np.isfinite(q[1]) and np.isfinite(q[2])):
            continue
        sx, sy, sz, n = _mean_normal(
            points, normals, cell_start, grid_origin, cell, dims, q, ref, radius, 0
        )
        length = math.sqrt(sx * sx + sy * sy + sz * sz)
        if n == 0 or length == 0.0:
            continue
        first = np.array([sx / length, sy / length, sz / length])
        sx, sy, sz, n = _mean_normal(
            points, normals, cell_start, grid_origin, cell, dims, q, first, radius, power
        )
        length = math.sqrt(sx * sx + sy * sy + sz * sz)
        if n == 0 or length == 0.0:
            out[i, 0], out[i, 1], out[i, 2] = first[0], first[1], first[2]
            continue
        out[i, 0], out[i, 1], out[i, 2] = sx / length, sy / length, sz / length
        counts[i] = n


def neighbourhood_normals(
    cloud: NormalCloud, points: np.ndarray, references: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The surface normal around each point (see the module docstring).

    Args:
        cloud: the object's :class:`NormalCloud`.
        points: (M, 3) query points on (or within a fraction of the radius of) the surface,
            metres, object frame. Non-finite rows get their reference back.
        references: (M, 3) unit vectors on the side the normal must face: the triangle's normal,
            or minus the direction a pad moves in.

    Returns:
        normals (M, 3) unit, outward; counts (M,) int, samples in the final mean (0: reference
        returned).
    """
    points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    references = np.ascontiguousarray(references, dtype=np.float64).reshape(-1, 3)
    if points.shape != references.shape:
        raise ValueError(f"points {points.shape} and references {references.shape} differ")
    out = np.empty_like(points)
    counts = np.zeros(len(points), dtype=np.int64)
    if len(points):
        grid = cloud.grid
        _neighbourhood_normals(
            grid.points, cloud.normals, grid.cell_start, grid.origin, grid.cell_size, grid.dims,
            points, np.nan_to_num(references), cloud.radius, KEEP_POWER, out, counts,
        )  # fmt: skip
    return out, counts
