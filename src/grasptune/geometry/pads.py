"""Where the pads of a closing parallel-jaw hand first touch the object.

Each pad is the L × H face of a finger (x ∈ [−L/2, L/2], z ∈ [−H/2, H/2] in the grasp frame)
that moves along the closing axis from y = ∓W/2 towards the origin. Over its whole face, not
only along the centre line, the first object points it meets are those of the closing region
(:mod:`grasptune.geometry.closing_region`: the dense cloud inside the box the pads sweep) at the
region's extreme y: the smallest for the −y pad, the largest for the +y pad. The points within
``depth`` of that extreme (:data:`grasptune.constants.PAD_CONTACT_DEPTH`, 0.5 mm: a rubber pad's
give) are the pad's *contact patch*: a flat face pressed flat gives a large patch, a curved face a
small one, a face tilted against the pad a strip along the pad's edge.

Which way a contact pushes follows from where the first point lies. Inside the pad's face, the
first point is a local extreme of the object along y: a smooth surface's tangent point (normal
along ∓y) or an edge, a corner or a bump pressing on the flat pad (whose normal cone holds ∓y),
so the contact normal is the pad's own. Only where the pad's rim meets the object first, its
edge pressing on a face that leans against it (a wedge), is the contact normal the surface's.
``on_rim`` tells the two apart: the pad's extreme over its face is more than
:data:`RIM_LEAD` ahead of its extreme over the face less a :data:`RIM_WIDTH` border (a face
leaning by α leads by RIM_WIDTH · tan α; an edge across the pad, or a tangent point, leads by
nothing). ``rim_axes`` says which side of the rim it is (the first point's place in the border),
so that where that side crosses an edge of the object the normal can be taken perpendicular to
both (:func:`grasptune.geometry.normals.rim_normals`).

The contact of a pad is its patch's centroid (the centre of the pad's pressure), or, where no
patch point lies within :data:`SNAP_DISTANCE` of it (a patch made of separate pieces, a handle and
a body side by side, whose centroid is in the air between them), the patch point nearest it, so
that the contact is always within that distance of the surface. The width where the fingers
stop is ``y_max − y_min``, which is at least the distance between the two centre-line hits and
larger on a curved or tilted surface.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit, prange

from grasptune.geometry.closing_region import count_in_boxes, visit_box
from grasptune.geometry.point_grid import PointGrid

#: A patch's centroid farther than this from every patch point is replaced by the nearest
#: one, metres: the dense cloud's spacing, so a connected patch keeps its centroid and no
#: contact lies farther than this from the surface.
SNAP_DISTANCE = 0.001

#: Width of the pad's border for :data:`RIM_LEAD`, metres: the dense cloud's spacing.
RIM_WIDTH = 0.001

#: The pad's rim touches first when its extreme leads the inner face's by more than this,
#: metres: a face leaning more than atan(0.1) ≈ 5.7° against the pad (less presses flat within
#: the pad's give, so the pad's normal is right to within that angle).
RIM_LEAD = 0.0001


class PadContacts(NamedTuple):
    """The pads' first contacts of M grasps.

    Attributes:
        contacts: (M, 2, 3) contact of the −y pad and of the +y pad, metres, object frame
            (NaN where ``found`` is False).
        local: (M, 2, 3) the same in each grasp's frame.
        patch_counts: (M, 2) int, cloud points in each pad's contact patch.
        points: (M, 2) int, index of each contact in the grid's sorted points (-1: none).
        widths: (M,) metres, ``y_max − y_min`` of the region's points (0 where not found).
        found: (M,) bool, the closing region holds at least one point.
        on_rim: (M, 2) bool, the pad's rim touches first (the contact normal is the surface's,
            not the pad's).
        rim_axes: (M, 2) int, the grasp-frame axis along which the touching rim runs: 0 (x) when
            the first point lies in the border along a z side of the pad, 2 (z) along an x
            side, -1 in a corner of the border or where the rim does not touch.
    """

    contacts: np.ndarray
    local: np.ndarray
    patch_counts: np.ndarray
    points: np.ndarray
    widths: np.ndarray
    found: np.ndarray
    on_rim: np.ndarray
    rim_axes: np.ndarray


@njit(cache=True, inline="always")
def _patch_contact(buffer, n, extreme, side, depth, snap, out):
    """Write into ``out`` (3,) the pad's contact (see the module docstring); return the patch's
    count and the grid index of its point nearest the centroid.

    ``side`` −1: the patch is y <= extreme + depth; +1: y >= extreme − depth.
    """
    cx, cy, cz = 0.0, 0.0, 0.0
    count = 0
    for k in range(n):
        if side * (buffer[k, 1] - extreme) >= -depth:
            cx += buffer[k, 0]
            cy += buffer[k, 1]
            cz += buffer[k, 2]
            count += 1
    cx /= count
    cy /= count
    cz /= count
    best = np.inf
    index = -1
    for k in range(n):
        if side * (buffer[k, 1] - extreme) >= -depth:
            d = (buffer[k, 0] - cx) ** 2 + (buffer[k, 1] - cy) ** 2 + (buffer[k, 2] - cz) ** 2
            if d < best:
                best = d
                index = k
    if best <= snap * snap:
        out[0], out[1], out[2] = cx, cy, cz
    else:
        out[0], out[1], out[2] = buffer[index, 0], buffer[index, 1], buffer[index, 2]
    return count, int(buffer[index, 3])


@njit(cache=True, inline="always")
def _rim_axis(x, z, inner_lo, inner_hi):
    """The grasp-frame axis of the rim beside a border point at (x, z): 0 beyond a z side, 2
    beyond an x side, -1 in a corner (both) or inside."""
    beyond_x = x < inner_lo[0] or x > inner_hi[0]
    beyond_z = z < inner_lo[1] or z > inner_hi[1]
    if beyond_x and not beyond_z:
        return 2
    if beyond_z and not beyond_x:
        return 0
    return -1


@njit(cache=True, parallel=True)
def _fill_pads(points, cell_start, grid_origin, cell, dims, rotations, origins, box, offsets, depth,
               inner_lo, inner_hi, out_local, out_counts, out_points, out_width,
               out_rim, out_axes):  # fmt: skip
    for g in prange(rotations.shape[0]):
        n = offsets[g + 1] - offsets[g]
        if n == 0:
            continue
        buffer = np.empty((n, 4), np.float64)
        visit_box(
            points, cell_start, grid_origin, cell, dims, rotations[g], origins[g],
            box[0], box[1], buffer, 0,
        )  # fmt: skip
        y_min, y_max = buffer[0, 1], buffer[0, 1]
        k_min, k_max = 0, 0
        in_min, in_max = np.inf, -np.inf  # the extremes over the face less its border
        for k in range(n):
            y = buffer[k, 1]
            if y < y_min:
                y_min, k_min = y, k
            if y > y_max:
                y_max, k_max = y, k
            if (
                inner_lo[0] <= buffer[k, 0] <= inner_hi[0]
                and inner_lo[1] <= buffer[k, 2] <= inner_hi[1]
            ):
                in_min = min(in_min, y)
                in_max = max(in_max, y)
        out_width[g] = y_max - y_min
        out_rim[g, 0] = in_min - y_min > RIM_LEAD
        out_rim[g, 1] = y_max - in_max > RIM_LEAD
        if out_rim[g, 0]:
            out_axes[g, 0] = _rim_axis(buffer[k_min, 0], buffer[k_min, 2], inner_lo, inner_hi)
        if out_rim[g, 1]:
            out_axes[g, 1] = _rim_axis(buffer[k_max, 0], buffer[k_max, 2], inner_lo, inner_hi)
        out_counts[g, 0], out_points[g, 0] = _patch_contact(
            buffer, n, y_min, -1.0, depth, SNAP_DISTANCE, out_local[g, 0]
        )
        out_counts[g, 1], out_points[g, 1] = _patch_contact(
            buffer, n, y_max, 1.0, depth, SNAP_DISTANCE, out_local[g, 1]
        )


def pad_contacts(
    grid: PointGrid,
    rotations: np.ndarray,
    origins: np.ndarray,
    region_box: np.ndarray,
    depth: float,
) -> PadContacts:
    """The first contacts of both pads of M grasps (see the module docstring).

    Args:
        grid: the dense object cloud, metres, object frame.
        rotations: (M, 3, 3) grasp rotations in the object frame.
        origins: (M, 3) grasp origins, metres, object frame.
        region_box: (2, 3) the closing region's (lo, hi) corners in the grasp frame, metres.
        depth: metres; points this close to a pad's first contact are in its patch.
    """
    m = len(rotations)
    rotations = np.ascontiguousarray(rotations, dtype=np.float64).reshape(m, 3, 3)
    origins = np.ascontiguousarray(origins, dtype=np.float64).reshape(m, 3)
    box = np.ascontiguousarray(region_box, dtype=np.float64)
    local = np.full((m, 2, 3), np.nan)
    counts = np.zeros((m, 2), dtype=np.int64)
    points = np.full((m, 2), -1, dtype=np.int64)
    widths = np.zeros(m)
    on_rim = np.zeros((m, 2), dtype=np.bool_)
    rim_axes = np.full((m, 2), -1, dtype=np.int64)
    if m:
        args = (grid.points, grid.cell_start, grid.origin, grid.cell_size, grid.dims)
        n = count_in_boxes(*args, rotations, origins, box)
        offsets = np.zeros(m + 1, dtype=np.int64)
        np.cumsum(n, out=offsets[1:])
        inner_lo = box[0, [0, 2]] + RIM_WIDTH
        inner_hi = box[1, [0, 2]] - RIM_WIDTH
        _fill_pads(*args, rotations, origins, box, offsets, float(depth), inner_lo, inner_hi,
                   local, counts, points, widths, on_rim, rim_axes)  # fmt: skip
    found = counts.min(axis=1) > 0 if m else np.zeros(0, dtype=bool)
    contacts = np.einsum("mij,mkj->mki", rotations, local) + origins[:, None, :]
    return PadContacts(contacts, local, counts, points, widths, found, on_rim, rim_axes)


def rim_directions(rotations: np.ndarray, pads: PadContacts) -> np.ndarray:
    """(M, 2, 3) unit object-frame direction of the straight rim side each pad touches first
    (the grasp frame's x or z axis, :attr:`PadContacts.rim_axes`), zero where no rim side
    touches (inside the pad's face, or in a corner of its border).

    Args:
        rotations: (M, 3, 3) the grasps' rotations in the object frame.
        pads: their :func:`pad_contacts`.
    """
    axes = np.where(pads.on_rim, pads.rim_axes, -1)  # (M, 2)
    frame_axes = np.asarray(rotations, dtype=np.float64).transpose(0, 2, 1)  # (M, axis, 3)
    rows = np.arange(len(axes))[:, None]
    return frame_axes[rows, np.maximum(axes, 0)] * (axes >= 0)[..., None]
