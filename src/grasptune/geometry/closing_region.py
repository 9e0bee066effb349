"""Closing regions: the object points between the open fingers, in the grasp frame.

The closing region of a grasp is the box swept by the pads (``DESIGN.md``). Its points, taken from
the dense surface cloud and expressed in the grasp frame, are what a PointNetGPD-style network sees.
They are resampled to a fixed count P as PointNetGPD does: without replacement when the region has
at least P points, otherwise all of them plus draws with replacement.

The same points give the closing asymmetry of the method's "stable grasp": with the fingers open
at y = ±W/2, finger 1 (−y side) travels d1 = y_min + W/2 to its first contact and finger 2
travels d2 = W/2 − y_max, so the weight is w = 1 − |d1 − d2| / W (``DESIGN.md``).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit, prange

from grasptune.geometry.box_query import box_cell_range, box_centre, cell_outside_box
from grasptune.geometry.point_grid import PointGrid


class ClosingRegions(NamedTuple):
    """Closing regions of M grasps.

    Attributes:
        points: (M, P, 3) float32, metres, grasp frame, resampled to P points (zeros if empty).
        counts: (M,) int, points in the region before resampling.
        finger_travel: (M, 2) float, metres, d1 and d2 (W/2 each when the region is empty).
        asymmetry_weight: (M,) float in [0, 1], 1 for a perfectly symmetric closing.
    """

    points: np.ndarray
    counts: np.ndarray
    finger_travel: np.ndarray
    asymmetry_weight: np.ndarray


@njit(cache=True, inline="always")
def visit_box(points, cell_start, grid_origin, cell, dims, rot, origin, lo_box, hi_box, out, n0,
              whole_cells=False):  # fmt: skip
    """Write the grasp-frame coordinates of the points inside the box into ``out[n0:]``.

    With ``out`` of length 0 only counts; with a fourth column, the point's index in the grid is
    written there too. Returns the new count. With ``whole_cells`` it counts, without testing
    them, every point of the cells that meet the box (at least the box's own: a buffer size).
    """
    centre_local = (lo_box + hi_box) * 0.5
    half = (hi_box - lo_box) * 0.5
    cx, cy, cz = box_centre(rot, centre_local, origin)
    x0, x1, y0, y1, z0, z1 = box_cell_range(rot, cx, cy, cz, half, grid_origin, cell, dims)
    n = n0
    for ix in range(x0, x1 + 1):
        for iy in range(y0, y1 + 1):
            for iz in range(z0, z1 + 1):
                c = (ix * dims[1] + iy) * dims[2] + iz
                if cell_start[c] == cell_start[c + 1]:
                    continue
                if cell_outside_box(ix, iy, iz, grid_origin, cell, rot, cx, cy, cz, half):
                    continue
                if whole_cells:
                    n += cell_start[c + 1] - cell_start[c]
                    continue
                for k in range(cell_start[c], cell_start[c + 1]):
                    px = points[k, 0] - origin[0]
                    py = points[k, 1] - origin[1]
                    pz = points[k, 2] - origin[2]
                    qx = rot[0, 0] * px + rot[1, 0] * py + rot[2, 0] * pz
                    qy = rot[0, 1] * px + rot[1, 1] * py + rot[2, 1] * pz
                    qz = rot[0, 2] * px + rot[1, 2] * py + rot[2, 2] * pz
                    if (
                        lo_box[0] <= qx <= hi_box[0]
                        and lo_box[1] <= qy <= hi_box[1]
                        and lo_box[2] <= qz <= hi_box[2]
                    ):
                        if out.shape[0] > 0:
                            out[n, 0] = qx
                            out[n, 1] = qy
                            out[n, 2] = qz
                            if out.shape[1] > 3:
                                out[n, 3] = k
                        n += 1
    return n


@njit(cache=True, parallel=True)
def _fill_regions(points, cell_start, grid_origin, cell, dims, rotations, origins, box, uniforms,
                  out_points, out_counts, out_extent):  # fmt: skip
    """Per grasp g: the region's point count into ``out_counts[g]``, its y extent (min, max)
    into ``out_extent[g]`` and P = ``uniforms.shape[1]`` resampled points into
    ``out_points[g]`` (rows of an empty region are left as they are)."""
    num_out = uniforms.shape[1]
    no_points = np.empty((0, 3), np.float64)
    for g in prange(rotations.shape[0]):
        # The points of the cells meeting the box: at least the region's, a buffer size.
        held = visit_box(
            points, cell_start, grid_origin, cell, dims, rotations[g], origins[g],
            box[0], box[1], no_points, 0, True,
        )  # fmt: skip
        if held == 0:
            out_counts[g] = 0
            continue
        buffer = np.empty((held, 3), np.float64)
        n = visit_box(
            points, cell_start, grid_origin, cell, dims, rotations[g], origins[g],
            box[0], box[1], buffer, 0,
        )  # fmt: skip
        out_counts[g] = n
        if n == 0:
            continue
        y_min, y_max = buffer[0, 1], buffer[0, 1]
        for k in range(1, n):
            y_min = min(y_min, buffer[k, 1])
            y_max = max(y_max, buffer[k, 1])
        out_extent[g, 0] = y_min
        out_extent[g, 1] = y_max
        # Partial Fisher-Yates: the first min(n, P) entries become a sample without replacement.
        take = min(n, num_out)
        for j in range(take):
            pick = j + min(int(uniforms[g, j] * (n - j)), n - j - 1)
            for a in range(3):
                tmp = buffer[j, a]
                buffer[j, a] = buffer[pick, a]
                buffer[pick, a] = tmp
            for a in range(3):
                out_points[g, j, a] = buffer[j, a]
        for j in range(take, num_out):  # too few points: draw the rest with replacement
            pick = min(int(uniforms[g, j] * n), n - 1)
            for a in range(3):
                out_points[g, j, a] = buffer[pick, a]


def closing_regions(
    grid: PointGrid,
    rotations: np.ndarray,
    origins: np.ndarray,
    region_box: np.ndarray,
    num_points: int,
    rng: np.random.Generator,
    chunk: int = 2048,
) -> ClosingRegions:
    """Extract and resample the closing regions of M grasps.

    Args:
        grid: the dense object cloud, metres, object frame.
        rotations: (M, 3, 3) grasp rotations in the object frame.
        origins: (M, 3) grasp origins (closing-region centres), metres, object frame.
        region_box: (2, 3) the closing region's (lo, hi) corners in the grasp frame, metres.
        num_points: P, points per resampled region.
        rng: draws the resampling.
        chunk: grasps per kernel call (bounds the temporary memory).
    """
    m = len(rotations)
    width = float(region_box[1, 1] - region_box[0, 1])
    points = np.zeros((m, num_points, 3), dtype=np.float32)
    counts = np.zeros(m, dtype=np.int64)
    extent = np.zeros((m, 2))
    box = np.ascontiguousarray(region_box, dtype=np.float64)
    args = (grid.points, grid.cell_start, grid.origin, grid.cell_size, grid.dims)
    for start in range(0, m, chunk):
        stop = min(start + chunk, m)
        rot = np.ascontiguousarray(rotations[start:stop], dtype=np.float64)
        org = np.ascontiguousarray(origins[start:stop], dtype=np.float64)
        uniforms = rng.random((stop - start, num_points))
        _fill_regions(
            *args, rot, org, box, uniforms, points[start:stop], counts[start:stop],
            extent[start:stop],
        )  # fmt: skip
    travel = np.stack([extent[:, 0] + width / 2, width / 2 - extent[:, 1]], axis=-1)
    travel[counts == 0] = width / 2
    weight = np.clip(1.0 - np.abs(travel[:, 0] - travel[:, 1]) / width, 0.0, 1.0)
    return ClosingRegions(points, counts, travel, weight)
