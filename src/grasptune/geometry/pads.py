"""Where the pads of a closing parallel-jaw hand first touch the object.

Each pad is the L × H face of a finger (x ∈ [−L/2, L/2], z ∈ [−H/2, H/2] in the grasp frame)
that moves along the closing axis from y = ∓W/2 towards the origin. It meets the object where
the object's surface inside the pad's footprint (the prism over that rectangle, between the open
pads: the closing region's box) reaches its extreme y: the smallest for the −y pad, the largest
for the +y pad. The sweep is exact on the mesh: every triangle near the box is clipped to it
(Sutherland–Hodgman against the box's six planes), and the extremes are taken over the clipped
polygons' vertices, so an edge crossing the pad's rim or a face leaning into it is found where
it is, not where the nearest sample of a point cloud happens to lie. The surface within
``depth`` of a pad's extreme (:data:`grasptune.constants.PAD_CONTACT_DEPTH`, 0.5 mm: a rubber
pad's give) is the pad's *contact patch*, clipped exactly too: a flat face pressed flat gives a
large patch, a curved face a small one, a face tilted against the pad a strip along the pad's
edge.

Which way a contact pushes follows from where the extreme lies. Inside the pad's face it is a
local extreme of the object along y: a smooth surface's tangent point (normal along ∓y) or an
edge, a corner or a bump pressing on the flat pad (whose normal cone holds ∓y), so the contact
normal is the pad's own. Only where the pad's rim meets the object first, its edge pressing on a
face that leans against it (a wedge), is the contact normal the surface's. ``on_rim`` tells the
two apart: the pad's extreme over its face is more than :data:`RIM_LEAD` ahead of its extreme
over the face less a :data:`RIM_WIDTH` border (a face leaning by α leads by RIM_WIDTH · tan α;
an edge across the pad, or a tangent point, leads by nothing). ``rim_axes`` says which side of
the rim it is (where in the border the extreme lies), so that where that side crosses an edge of
the object the normal can be taken perpendicular to both
(:func:`grasptune.geometry.normals.rim_normals`).

The contact of a pad is its patch's area-weighted centroid (the centre of the pad's pressure),
or, where the centroid lies farther than :data:`SNAP_DISTANCE` from the patch (a patch made of
separate pieces, a handle and a body side by side, whose centroid is in the air between them),
the patch's point nearest it, so that the contact is always within that distance of the
surface. The width where the fingers stop is ``y_max − y_min``, which is at least the distance
between the two centre-line hits and larger on a curved or tilted surface.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import trimesh
from numba import njit, prange

from grasptune.geometry.closing_region import visit_box
from grasptune.geometry.point_grid import PointGrid, build_grid

#: A patch's centroid farther than this from the patch is replaced by the patch's point
#: nearest it, metres, so that no contact lies farther than this from the surface.
SNAP_DISTANCE = 0.001

#: Width of the pad's border for :data:`RIM_LEAD`, metres.
RIM_WIDTH = 0.001

#: The pad's rim touches first when its extreme leads the inner face's by more than this,
#: metres: a face leaning more than atan(0.1) ≈ 5.7° against the pad (less presses flat within
#: the pad's give, so the pad's normal is right to within that angle).
RIM_LEAD = 0.0001

#: Clipped vertices within this of a pad's extreme along y are the extreme's (ties, metres):
#: where the rim side of a pad lies along a leaning face, all of that side's vertices are.
EXTREME_TIE = 1e-7

#: An empty buffer: :func:`visit_box` only counts.
_NO_POINTS = np.empty((0, 4), np.float64)

#: Triangles are split until no edge is longer than this, metres.
MAX_EDGE = 0.005

#: Vertices of a clipped triangle: 3 and one more per clipping plane (6 box, 4 inner, 1 patch).
_MAX_VERTICES = 16

#: Vertices of a triangle clipped to the box (3 + 6), plus the patch's plane.
_MAX_KEPT = 10


class SurfaceTriangles(NamedTuple):
    """A mesh's triangles bucketed by their centroids, for the pads' box queries.

    Attributes:
        grid: the triangles' centroids, metres, object frame.
        corners: (T, 3, 3) float64 vertices of each triangle, metres, in the grid's sorted order.
        faces: (T,) int, each sorted triangle's face index in the mesh.
        radii: (T,) metres, the distance from each sorted triangle's centroid to its farthest
            vertex.
        radius: metres, the largest of ``radii`` (a box query widened by it finds every
            triangle that reaches into the box).
    """

    grid: PointGrid
    corners: np.ndarray
    faces: np.ndarray
    radii: np.ndarray
    radius: float


def surface_triangles(mesh: trimesh.Trimesh, cell: float = 0.005) -> SurfaceTriangles:
    """:class:`SurfaceTriangles` of ``mesh`` (metres), its centroids in cells of ``cell``.

    Triangles with an edge longer than :data:`MAX_EDGE` are split (the surface is unchanged),
    so that a few large faces do not widen every query.
    """
    vertices, faces, index = trimesh.remesh.subdivide_to_size(
        mesh.vertices, mesh.faces, MAX_EDGE, max_iter=16, return_index=True
    )
    corners = np.asarray(vertices, dtype=np.float64)[faces]
    centroids = corners.mean(axis=1)
    radii = np.linalg.norm(corners - centroids[:, None], axis=-1).max(axis=1)
    grid = build_grid(centroids, cell)
    order = grid.order
    return SurfaceTriangles(
        grid,
        np.ascontiguousarray(corners[order]),
        index[order],
        np.ascontiguousarray(radii[order]),
        float(radii.max()) if len(radii) else 0.0,
    )


class PadContacts(NamedTuple):
    """The pads' first contacts of M grasps.

    Attributes:
        contacts: (M, 2, 3) contact of the −y pad and of the +y pad, metres, object frame
            (NaN where ``found`` is False).
        local: (M, 2, 3) the same in each grasp's frame.
        patch_areas: (M, 2) m², area of each pad's contact patch.
        faces: (M, 2) int, the mesh face the contact lies on (nearest to it; -1: none).
        widths: (M,) metres, ``y_max − y_min`` of the surface in the box (0 where not found).
        found: (M,) bool, some surface lies in the box the pads sweep.
        on_rim: (M, 2) bool, the pad's rim touches first (the contact normal is the surface's,
            not the pad's).
        rim_axes: (M, 2) int, the grasp-frame axis along which the touching rim runs: 0 (x) when
            the extreme lies in the border along a z side of the pad, 2 (z) along an x side, -1
            in a corner of the border or where the rim does not touch.
    """

    contacts: np.ndarray
    local: np.ndarray
    patch_areas: np.ndarray
    faces: np.ndarray
    widths: np.ndarray
    found: np.ndarray
    on_rim: np.ndarray
    rim_axes: np.ndarray


@njit(cache=True)
def _clip(src, n, axis, bound, above, dst):
    """Clip the convex polygon ``src[:n]`` to coordinate ``axis`` ≥ ``bound`` (``above``) or ≤
    ``bound``, write it into ``dst`` and return its vertex count (Sutherland–Hodgman)."""
    m = 0
    sign = 1.0 if above else -1.0
    for i in range(n):
        j = i + 1 if i + 1 < n else 0
        a = sign * (src[i, axis] - bound)
        b = sign * (src[j, axis] - bound)
        if a >= 0.0:
            dst[m, 0], dst[m, 1], dst[m, 2] = src[i, 0], src[i, 1], src[i, 2]
            m += 1
        if (a >= 0.0) != (b >= 0.0):
            t = a / (a - b)
            for c in range(3):
                dst[m, c] = src[i, c] + t * (src[j, c] - src[i, c])
            dst[m, axis] = bound
            m += 1
    return m


@njit(cache=True)
def _clip_xz(poly, n, x0, x1, z0, z1, tmp):
    """Clip ``poly[:n]`` in place to x ∈ [x0, x1], z ∈ [z0, z1]; return its vertex count."""
    n = _clip(poly, n, 0, x0, True, tmp)
    n = _clip(tmp, n, 0, x1, False, poly)
    n = _clip(poly, n, 2, z0, True, tmp)
    return _clip(tmp, n, 2, z1, False, poly)


@njit(cache=True)
def _closest_on_triangle(px, py, pz, a, b, c):
    """The point of triangle (a, b, c) (rows of 3) nearest (px, py, pz) (Ericson, Real-Time
    Collision Detection, 5.1.5)."""
    abx, aby, abz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    acx, acy, acz = c[0] - a[0], c[1] - a[1], c[2] - a[2]
    apx, apy, apz = px - a[0], py - a[1], pz - a[2]
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:
        return a[0], a[1], a[2]
    bpx, bpy, bpz = px - b[0], py - b[1], pz - b[2]
    d3 = abx * bpx + aby * bpy + abz * bpz
    d4 = acx * bpx + acy * bpy + acz * bpz
    if d3 >= 0.0 and d4 <= d3:
        return b[0], b[1], b[2]
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3)
        return a[0] + v * abx, a[1] + v * aby, a[2] + v * abz
    cpx, cpy, cpz = px - c[0], py - c[1], pz - c[2]
    d5 = abx * cpx + aby * cpy + abz * cpz
    d6 = acx * cpx + acy * cpy + acz * cpz
    if d6 >= 0.0 and d5 <= d6:
        return c[0], c[1], c[2]
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        w = d2 / (d2 - d6)
        return a[0] + w * acx, a[1] + w * acy, a[2] + w * acz
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and d4 - d3 >= 0.0 and d5 - d6 >= 0.0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        return b[0] + w * (c[0] - b[0]), b[1] + w * (c[1] - b[1]), b[2] + w * (c[2] - b[2])
    total = va + vb + vc
    if total <= 0.0:  # a degenerate triangle: its nearest vertex
        return a[0], a[1], a[2]
    v, w = vb / total, vc / total
    return a[0] + abx * v + acx * w, a[1] + aby * v + acy * w, a[2] + abz * v + acz * w


@njit(cache=True)
def _closest_on_polygon(px, py, pz, poly, n):
    """(squared distance, x, y, z) of the point of the convex polygon ``poly[:n]`` nearest
    (px, py, pz)."""
    best, bx, by, bz = np.inf, 0.0, 0.0, 0.0
    # The fan (0, i, i + 1); a point (n = 1) or a segment (n = 2) is the degenerate triangle
    # (0, 0, 0) or (0, 1, 1), which the triangle's test handles.
    for i in range(1, max(n - 1, 2)):
        j = min(i + 1, n - 1)
        qx, qy, qz = _closest_on_triangle(px, py, pz, poly[0], poly[min(i, n - 1)], poly[j])
        d = (qx - px) ** 2 + (qy - py) ** 2 + (qz - pz) ** 2
        if d < best:
            best, bx, by, bz = d, qx, qy, qz
    return best, bx, by, bz


@njit(cache=True)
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


@njit(cache=True)
def _needed_reach(hits, n, lo, hi, x0, x1, z0, z1, depth):
    """(reach_lo, reach_hi): a triangle whose points all lie above reach_lo and below reach_hi
    along y changes neither pad's extreme, inner extreme or patch.

    ``hits[:n]`` are the centroids (grasp frame) near the box (lo, hi); [x0, x1] × [z0, z1] is
    the pad's face less its border. A centroid inside the box is a surface point there, so
    y_min is at most its y, and the patch ends within ``depth`` of y_min; a centroid inside the
    inner face bounds the inner extreme the same way (without one, nothing is bounded)."""
    box_lo, box_hi, inner_lo, inner_hi = np.inf, -np.inf, np.inf, -np.inf
    for h in range(n):
        x, y, z = hits[h, 0], hits[h, 1], hits[h, 2]
        if x < lo[0] or x > hi[0] or z < lo[2] or z > hi[2] or y < lo[1] or y > hi[1]:
            continue
        box_lo = min(box_lo, y)
        box_hi = max(box_hi, y)
        if x0 <= x <= x1 and z0 <= z <= z1:
            inner_lo = min(inner_lo, y)
            inner_hi = max(inner_hi, y)
    return max(box_lo + depth, inner_lo), min(box_hi - depth, inner_hi)


@njit(cache=True)
def _patch_part(poly, n, low, high, bound, side, out):
    """Write into ``out`` the part of the polygon ``poly[:n]`` (whose y runs from ``low`` to
    ``high``) in a pad's patch (side 0: y ≤ ``bound``; 1: y ≥ ``bound``); return its count."""
    if (high <= bound) if side == 0 else (low >= bound):
        for v in range(n):
            out[v, 0], out[v, 1], out[v, 2] = poly[v, 0], poly[v, 1], poly[v, 2]
        return n
    return _clip(poly, n, 1, bound, side == 1, out)


@njit(cache=True)
def _inside(poly, x0, x1, y0, y1, z0, z1):
    """True when the triangle ``poly[:3]`` lies wholly inside the box [x0, x1] × [y0, y1] ×
    [z0, z1]."""
    for v in range(3):
        x, y, z = poly[v, 0], poly[v, 1], poly[v, 2]
        if x < x0 or x > x1 or y < y0 or y > y1 or z < z0 or z > z1:
            return False
    return True


@njit(cache=True)
def _outside_a_plane(poly, lo, hi):
    """True when the triangle ``poly[:3]`` lies wholly beyond one face of the box (lo, hi)."""
    for axis in range(3):
        if poly[0, axis] < lo[axis] and poly[1, axis] < lo[axis] and poly[2, axis] < lo[axis]:
            return True
        if poly[0, axis] > hi[axis] and poly[1, axis] > hi[axis] and poly[2, axis] > hi[axis]:
            return True
    return False


@njit(cache=True)
def _clipped_surface(centroids, cell_start, grid_origin, cell, dims, corners, radii, rot, origin,
                     lo, hi, query, depth, x0, x1, z0, z1):  # fmt: skip
    """The triangles that reach into one grasp's closing-region box (``lo``, ``hi``, grasp
    frame), clipped to it, and the extremes along y over them.

    Returns ``(live, polys, sizes, triangle_of, low, high, span, y_min, y_max, in_min,
    in_max)``: the first ``live`` rows of ``polys`` (P, _MAX_KEPT, 3) are the clipped polygons
    (``sizes`` vertices each, grasp frame) of the sorted triangles ``triangle_of``, each with its
    extent along y (``low``, ``high``) and along x and z (``span``: lo, hi, lo, hi); ``y_min`` and
    ``y_max`` are the extremes over the whole pad face, ``in_min`` and ``in_max`` over the face
    less its border (``x0..x1``, ``z0..z1``). ``live`` is 0 where nothing reaches into the box.
    """
    held = visit_box(
        centroids, cell_start, grid_origin, cell, dims, rot, origin, query[0], query[1],
        _NO_POINTS, 0, True,
    )  # fmt: skip
    n = max(held, 0)
    polys = np.empty((n, _MAX_KEPT, 3), np.float64)
    sizes = np.empty(n, np.int64)
    triangle_of = np.empty(n, np.int64)
    low = np.empty(n, np.float64)
    high = np.empty(n, np.float64)
    span = np.empty((n, 4), np.float64)
    y_min, y_max, in_min, in_max = np.inf, -np.inf, np.inf, -np.inf
    if n == 0:
        return 0, polys, sizes, triangle_of, low, high, span, y_min, y_max, in_min, in_max
    hits = np.empty((n, 4), np.float64)
    n = visit_box(
        centroids, cell_start, grid_origin, cell, dims, rot, origin, query[0], query[1], hits, 0
    )
    tmp = np.empty((_MAX_VERTICES, 3), np.float64)
    inner = np.empty((_MAX_VERTICES, 3), np.float64)
    live = 0
    # A centroid in the box is a point of the surface there, so the extremes lie at least that
    # far out: triangles wholly short of both bounds cannot change them or a patch.
    reach_lo, reach_hi = _needed_reach(hits, n, lo, hi, x0, x1, z0, z1, depth)
    for h in range(n):
        t = int(hits[h, 3])
        r = radii[t]  # the triangle reaches at most r from its centroid
        if hits[h, 0] < lo[0] - r or hits[h, 0] > hi[0] + r:
            continue
        if hits[h, 2] < lo[2] - r or hits[h, 2] > hi[2] + r:
            continue
        if hits[h, 1] - r > reach_lo and hits[h, 1] + r < reach_hi:
            continue
        poly = polys[live]
        for v in range(3):
            px = corners[t, v, 0] - origin[0]
            py = corners[t, v, 1] - origin[1]
            pz = corners[t, v, 2] - origin[2]
            poly[v, 0] = rot[0, 0] * px + rot[1, 0] * py + rot[2, 0] * pz
            poly[v, 1] = rot[0, 1] * px + rot[1, 1] * py + rot[2, 1] * pz
            poly[v, 2] = rot[0, 2] * px + rot[1, 2] * py + rot[2, 2] * pz
        if _outside_a_plane(poly, lo, hi):
            continue
        m = 3
        if not _inside(poly, lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]):
            for v in range(3):
                tmp[v, 0], tmp[v, 1], tmp[v, 2] = poly[v, 0], poly[v, 1], poly[v, 2]
            m = _clip_xz(tmp, 3, lo[0], hi[0], lo[2], hi[2], inner)
            m = _clip(tmp, m, 1, lo[1], True, inner)
            m = _clip(inner, m, 1, hi[1], False, tmp)
            if m == 0:
                continue
            for v in range(m):
                poly[v, 0], poly[v, 1], poly[v, 2] = tmp[v, 0], tmp[v, 1], tmp[v, 2]
        k = live
        live += 1
        sizes[k] = m
        triangle_of[k] = t
        low[k], high[k] = np.inf, -np.inf
        span[k, 0], span[k, 1], span[k, 2], span[k, 3] = np.inf, -np.inf, np.inf, -np.inf
        for v in range(m):
            low[k] = min(low[k], poly[v, 1])
            high[k] = max(high[k], poly[v, 1])
            span[k, 0] = min(span[k, 0], poly[v, 0])
            span[k, 1] = max(span[k, 1], poly[v, 0])
            span[k, 2] = min(span[k, 2], poly[v, 2])
            span[k, 3] = max(span[k, 3], poly[v, 2])
        y_min = min(y_min, low[k])
        y_max = max(y_max, high[k])
        if span[k, 0] >= x0 and span[k, 1] <= x1 and span[k, 2] >= z0 and span[k, 3] <= z1:
            in_min = min(in_min, low[k])  # wholly inside the face less its border
            in_max = max(in_max, high[k])
            continue
        if span[k, 1] < x0 or span[k, 0] > x1 or span[k, 3] < z0 or span[k, 2] > z1:
            continue  # wholly in the border
        for v in range(m):
            inner[v, 0], inner[v, 1], inner[v, 2] = poly[v, 0], poly[v, 1], poly[v, 2]
        mi = _clip_xz(inner, m, x0, x1, z0, z1, tmp)
        for v in range(mi):
            in_min = min(in_min, inner[v, 1])
            in_max = max(in_max, inner[v, 1])
    return live, polys, sizes, triangle_of, low, high, span, y_min, y_max, in_min, in_max


@njit(cache=True)
def _side_contact(polys, sizes, triangle_of, low, high, span, live, side, extreme, depth,
                  face_ids, inner_lo, inner_hi):  # fmt: skip
    """One pad's contact over a grasp's :func:`_clipped_surface` (side 0: the −y pad, whose
    extreme is the smallest y; 1: the +y pad).

    Returns ``(x, y, z, area, face, rim_axis)``: the contact in the grasp frame (the patch's
    area-weighted centroid, or its point nearest the centroid where that lies farther than
    :data:`SNAP_DISTANCE` from it), the patch's area (m²), the mesh face nearest the contact
    and the rim side the extreme lies at (:func:`_rim_axis`; meaningful only where the rim
    touches first).
    """
    sign = -1.0 if side == 0 else 1.0  # the patch: sign · (y − extreme) ≥ −depth
    bound = extreme - sign * depth
    near = np.empty(live, np.int64)
    inner = np.empty((_MAX_VERTICES, 3), np.float64)
    count = 0  # the polygons reaching into the patch
    for k in range(live):
        if (low[k] <= bound) if side == 0 else (high[k] >= bound):
            near[count] = k
            count += 1
    # Where the extreme lies: the mean of the vertices tied at it.
    sx, sz, ties = 0.0, 0.0, 0
    for j in range(count):
        k = near[j]
        for v in range(sizes[k]):
            if sign * (polys[k, v, 1] - extreme) >= -EXTREME_TIE:
                sx += polys[k, v, 0]
                sz += polys[k, v, 2]
                ties += 1
    sx /= ties
    sz /= ties
    rim_axis = _rim_axis(sx, sz, inner_lo, inner_hi)
    area, cx, cy, cz = 0.0, 0.0, 0.0, 0.0
    for j in range(count):
        k = near[j]
        m = _patch_part(polys[k], sizes[k], low[k], high[k], bound, side, inner)
        for i in range(1, m - 1):
            ux = inner[i, 0] - inner[0, 0]
            uy = inner[i, 1] - inner[0, 1]
            uz = inner[i, 2] - inner[0, 2]
            wx = inner[i + 1, 0] - inner[0, 0]
            wy = inner[i + 1, 1] - inner[0, 1]
            wz = inner[i + 1, 2] - inner[0, 2]
            a = 0.5 * math.sqrt(
                (uy * wz - uz * wy) ** 2 + (uz * wx - ux * wz) ** 2 + (ux * wy - uy * wx) ** 2
            )
            area += a
            cx += a * (inner[0, 0] + inner[i, 0] + inner[i + 1, 0]) / 3.0
            cy += a * (inner[0, 1] + inner[i, 1] + inner[i + 1, 1]) / 3.0
            cz += a * (inner[0, 2] + inner[i, 2] + inner[i + 1, 2]) / 3.0
    if area > 0.0:
        cx, cy, cz = cx / area, cy / area, cz / area
    else:  # the patch is an edge or a point seen edge-on
        cx, cy, cz = sx, extreme, sz
    best, bx, by, bz, face = np.inf, cx, cy, cz, -1
    for j in range(count):
        k = near[j]
        # No point of a polygon is nearer than its bounding box.
        dx = max(span[k, 0] - cx, 0.0, cx - span[k, 1])
        dy = max(low[k] - cy, 0.0, cy - high[k])
        dz = max(span[k, 2] - cz, 0.0, cz - span[k, 3])
        if dx * dx + dy * dy + dz * dz >= best:
            continue
        m = _patch_part(polys[k], sizes[k], low[k], high[k], bound, side, inner)
        if m == 0:
            continue
        d, qx, qy, qz = _closest_on_polygon(cx, cy, cz, inner, m)
        if d < best:
            best, bx, by, bz, face = d, qx, qy, qz, face_ids[triangle_of[k]]
            if best == 0.0:
                break
    if best > SNAP_DISTANCE * SNAP_DISTANCE:
        cx, cy, cz = bx, by, bz
    return cx, cy, cz, area, face, rim_axis


@njit(cache=True, parallel=True)
def _sweep_pads(centroids, cell_start, grid_origin, cell, dims, corners, face_ids, radii,
                rotations, origins, box, query, depth, inner_lo, inner_hi, out_local, out_areas,
                out_faces, out_width, out_found, out_rim, out_axes):  # fmt: skip
    lo, hi = box[0], box[1]
    x0, x1, z0, z1 = inner_lo[0], inner_hi[0], inner_lo[1], inner_hi[1]
    for g in prange(rotations.shape[0]):
        live, polys, sizes, triangle_of, low, high, span, y_min, y_max, in_min, in_max = (
            _clipped_surface(
                centroids, cell_start, grid_origin, cell, dims, corners, radii, rotations[g],
                origins[g], lo, hi, query, depth, x0, x1, z0, z1,
            )
        )  # fmt: skip
        if live == 0:
            continue
        out_found[g] = True
        out_width[g] = y_max - y_min
        out_rim[g, 0] = in_min - y_min > RIM_LEAD
        out_rim[g, 1] = y_max - in_max > RIM_LEAD
        for side in range(2):
            extreme = y_min if side == 0 else y_max
            cx, cy, cz, area, face, rim_axis = _side_contact(
                polys, sizes, triangle_of, low, high, span, live, side, extreme, depth,
                face_ids, inner_lo, inner_hi,
            )  # fmt: skip
            if out_rim[g, side]:
                out_axes[g, side] = rim_axis
            out_local[g, side, 0], out_local[g, side, 1], out_local[g, side, 2] = cx, cy, cz
            out_areas[g, side] = area
            out_faces[g, side] = face


def pad_contacts(
    triangles: SurfaceTriangles,
    rotations: np.ndarray,
    origins: np.ndarray,
    region_box: np.ndarray,
    depth: float,
) -> PadContacts:
    """The first contacts of both pads of M grasps (see the module docstring).

    Args:
        triangles: the object's :func:`surface_triangles`, metres, object frame.
        rotations: (M, 3, 3) grasp rotations in the object frame.
        origins: (M, 3) grasp origins, metres, object frame.
        region_box: (2, 3) the closing region's (lo, hi) corners in the grasp frame, metres.
        depth: metres; the surface this close to a pad's first contact is in its patch.
    """
    m = len(rotations)
    rotations = np.ascontiguousarray(rotations, dtype=np.float64).reshape(m, 3, 3)
    origins = np.ascontiguousarray(origins, dtype=np.float64).reshape(m, 3)
    box = np.ascontiguousarray(region_box, dtype=np.float64)
    local = np.full((m, 2, 3), np.nan)
    areas = np.zeros((m, 2))
    faces = np.full((m, 2), -1, dtype=np.int64)
    widths = np.zeros(m)
    found = np.zeros(m, dtype=np.bool_)
    on_rim = np.zeros((m, 2), dtype=np.bool_)
    rim_axes = np.full((m, 2), -1, dtype=np.int64)
    if m and len(triangles.faces):
        grid = triangles.grid
        args = (grid.points, grid.cell_start, grid.origin, grid.cell_size, grid.dims)
        query = box + np.array([[-1.0], [1.0]]) * triangles.radius
        inner_lo = box[0, [0, 2]] + RIM_WIDTH
        inner_hi = box[1, [0, 2]] - RIM_WIDTH
        _sweep_pads(*args, triangles.corners, triangles.faces, triangles.radii, rotations,
                    origins, box, query, float(depth), inner_lo, inner_hi, local, areas, faces,
                    widths, found, on_rim, rim_axes)  # fmt: skip
    contacts = np.einsum("mij,mkj->mki", rotations, local) + origins[:, None, :]
    return PadContacts(contacts, local, areas, faces, widths, found, on_rim, rim_axes)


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
