"""Contact normals from the surface around a contact, not from the one triangle it lies on.

On a scanned mesh (1-3 mm triangles that follow the scan's noise) a single triangle's normal is
often tens of degrees off the surface a finger pad presses on, and force closure computed from it
is wrong in a large share of grasps. Here the normal at a point is the area-weighted mean of the
face normals of the surface within ``radius`` of it (2 mm by default, about a ninth of a pad's
side, :data:`grasptune.constants.CONTACT_NORMAL_RADIUS`), estimated from a dense uniform cloud of
surface samples that carry their face's normal. Each face gets its area's share of the samples
(within one, :func:`grasptune.geometry.surface.sample_stratified`), so a plain mean of the
samples' normals is an area-weighted mean of the faces' (independent draws would make the
counts per face multinomial, a noise of their own in the mean).

Two passes keep the mean to one side of the surface, and a split keeps it to one face of a sharp
edge:

1. the samples whose normal points the same way as a *reference* normal (dot product > 0): the
   triangle's own normal, or the direction a pad comes from. The far side of a thin wall (a mug's
   wall, a box's lid) lies within the radius but faces the other way, so it is never averaged in;
2. the same samples weighted by ``cos(θ)^KEEP_POWER``, θ their angle to the first mean
   (:data:`KEEP_POWER`: a sample 30° off counts a third, 45° off a sixteenth): this leans the mean
   towards the face that holds most of the neighbourhood, so a contact 1 mm from a box's edge
   gets close to its face's normal, not the mean of the two faces, while the result changes
   smoothly with the contact's place (a hard cut would flip between the faces from one sample
   to the next);
3. except where the neighbourhood holds two faces of a sharp edge: where the first pass's
   samples spread (:data:`SPLIT_RESULTANT`), their normals are split in two groups
   (two-means), and if both are tight, at least 45° apart and each a fifth of the samples (and
   at least :data:`SPLIT_MIN_SAMPLES`), the normal is the plain mean of the group whose plane
   passes nearer to the point. Within half a millimetre of a box's edge the second pass still
   leans 10-30° towards the other face; the split gives the face the point lies on, and jumps
   between the faces where the point crosses the edge (within a few hundredths of a
   millimetre of it the nearer plane can change more than once, and a few points there get
   the other face), as the surface's own normal does. It needs faces whose triangles tilt by
   less than about 11° (the groups' tightness): with scan-like noise on 1.5-3 mm triangles
   they do; where the noise is large against the triangles (0.1 mm on 1.5 mm) the groups are
   loose, the split rarely stands and the second pass applies. Curved surfaces do not split
   into two tight groups either.

Where no sample passes, the reference is returned (count 0).

Where a straight rim presses on the surface (a pad's edge, :func:`rim_normals`), the contact
normal must also be perpendicular to the rim: across a face leaning about the rim that is the
face's normal, but where an edge of the object crosses the rim at an angle (a box edge tilted
across the pad's border) the normal is the direction perpendicular to both edges, which lies
between the two faces' normals and is neither of them. It is found as the positive combination
of the neighbourhood's normals that has no component along the rim: the samples leaning one way
along the rim are paired with those leaning the other way, each pair's combination weighted by
their lean. This is done only where the samples leaning each way lean by more than 10° on average: a
smooth surface touched inside the rim's length already has a normal perpendicular to it.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numba import njit, prange

from grasptune.geometry.point_grid import PointGrid, build_grid
from grasptune.geometry.surface import sample_count, sample_stratified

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
    """Sample ``mesh`` by area (one point per ``spacing``² of it, each face its share) for normal
    queries.

    Args:
        mesh: the object, metres.
        radius: the neighbourhood radius, metres (> 0).
        rng: draws the samples.
        spacing: metres; the cloud has about area / spacing² points.
    """
    if not (np.isfinite(radius) and radius > 0):
        raise ValueError(f"the normal radius must be a positive length, got {radius}")
    samples = sample_stratified(mesh, sample_count(mesh.area, spacing, least=64), rng)
    # Cells of one radius, or coarser on a large object so that the dense grid stays small.
    cell = max(radius, float(np.ptp(samples.points, axis=0).max()) / MAX_CELLS_PER_AXIS)
    grid = build_grid(samples.points, cell)
    normals = np.ascontiguousarray(samples.normals[grid.order], dtype=np.float64)
    return NormalCloud(grid, normals, float(radius))


@njit(cache=True, inline="always")
def _facing_near(points, normals, cell_start, grid_origin, cell, dims, q, ref, radius):
    """Indices (grid order) of the samples within ``radius`` of ``q`` whose normal faces like
    ``ref`` (positive dot product), in the grid's cell order."""
    r2 = radius * radius
    lo = np.empty(3, np.int64)
    hi = np.empty(3, np.int64)
    for a in range(3):
        lo[a] = max(int(np.floor((q[a] - radius - grid_origin[a]) / cell)), 0)
        hi[a] = min(int(np.floor((q[a] + radius - grid_origin[a]) / cell)), dims[a] - 1)
    size = 0
    for ix in range(lo[0], hi[0] + 1):
        for iy in range(lo[1], hi[1] + 1):
            for iz in range(lo[2], hi[2] + 1):
                c = (ix * dims[1] + iy) * dims[2] + iz
                size += cell_start[c + 1] - cell_start[c]
    found = np.empty(size, np.int64)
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
                    found[n] = k
                    n += 1
    return found[:n]


@njit(cache=True, inline="always")
def _mean_normal(points, normals, cell_start, grid_origin, cell, dims, q, ref, radius, power):
    """Sum of the unit normals within ``radius`` of ``q`` that face like ``ref`` (positive dot
    product), each weighted by that dot product to ``power``: (sx, sy, sz, count)."""
    sx, sy, sz = 0.0, 0.0, 0.0
    near = _facing_near(points, normals, cell_start, grid_origin, cell, dims, q, ref, radius)
    for k in near:
        dot = normals[k, 0] * ref[0] + normals[k, 1] * ref[1] + normals[k, 2] * ref[2]
        w = dot**power
        sx += w * normals[k, 0]
        sy += w * normals[k, 1]
        sz += w * normals[k, 2]
    return sx, sy, sz, len(near)


#: A neighbourhood whose facing samples have a mean resultant length below this (the length of
#: the mean of their unit normals: 1 when all are parallel, about 0.998 on a face with 3° of scan
#: noise, 0.71-0.9 across a box's edge) may hold two faces of an edge and is tried for a split.
SPLIT_RESULTANT = 0.98

#: A split stands where its two groups' mean normals are at least 45° apart (this cosine) ...
SPLIT_COS = math.cos(math.radians(45.0))

#: ... the smaller group holds at least this share of the samples (a few samples of an
#: outlying triangle are not a face) ...
SPLIT_SHARE = 0.2

#: ... and at least this many samples (a group of one or two triangles' samples is always
#: tight: it would give back the single triangle's normal that the neighbourhood replaces) ...
SPLIT_MIN_SAMPLES = 8

#: ... and each group is a face: its mean resultant length is at least this (about 0.998 on a
#: face with scan-like noise; noise scattered widely over a curved surface splits into two loose
#: halves instead).
SPLIT_GROUP_RESULTANT = 0.98


@njit(cache=True, inline="always")
def _face_of_point(points, normals, near, q):
    """Two-means split of the normals of the samples ``near`` (grid indices) of ``q``: the plain
    mean normal of the group whose plane (through its samples' centroid, along their mean
    normal) passes nearer to ``q``, as (x, y, z, count), or count 0 where the groups are not two
    faces (:data:`SPLIT_COS`, :data:`SPLIT_SHARE`, :data:`SPLIT_MIN_SAMPLES`,
    :data:`SPLIT_GROUP_RESULTANT`). The groups
    start from the normal of the sample nearest to ``q`` and the one most unlike it. Scalars
    only: it runs inside a parallel loop."""
    m = len(near)
    nearest, nearest_d2 = 0, np.inf
    for j in range(m):
        k = near[j]
        d2 = (points[k, 0] - q[0]) ** 2 + (points[k, 1] - q[1]) ** 2 + (points[k, 2] - q[2]) ** 2
        if d2 < nearest_d2:
            nearest, nearest_d2 = j, d2
    k = near[nearest]
    ax, ay, az = normals[k, 0], normals[k, 1], normals[k, 2]
    far, far_dot = 0, np.inf
    for j in range(m):
        k = near[j]
        dot = normals[k, 0] * ax + normals[k, 1] * ay + normals[k, 2] * az
        if dot < far_dot:
            far, far_dot = j, dot
    k = near[far]
    bx, by, bz = normals[k, 0], normals[k, 1], normals[k, 2]
    count_a, length_a, length_b = 0, 0.0, 0.0
    pax, pay, paz, pbx, pby, pbz = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    for _ in range(4):
        sax, say, saz, sbx, sby, sbz = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        pax, pay, paz, pbx, pby, pbz = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        count_a = 0
        for j in range(m):
            k = near[j]
            nx, ny, nz = normals[k, 0], normals[k, 1], normals[k, 2]
            if nx * ax + ny * ay + nz * az >= nx * bx + ny * by + nz * bz:
                sax, say, saz = sax + nx, say + ny, saz + nz
                pax, pay, paz = pax + points[k, 0], pay + points[k, 1], paz + points[k, 2]
                count_a += 1
            else:
                sbx, sby, sbz = sbx + nx, sby + ny, sbz + nz
                pbx, pby, pbz = pbx + points[k, 0], pby + points[k, 1], pbz + points[k, 2]
        length_a = math.sqrt(sax * sax + say * say + saz * saz)
        length_b = math.sqrt(sbx * sbx + sby * sby + sbz * sbz)
        if count_a == 0 or count_a == m or length_a == 0.0 or length_b == 0.0:
            return 0.0, 0.0, 0.0, 0
        ax, ay, az = sax / length_a, say / length_a, saz / length_a
        bx, by, bz = sbx / length_b, sby / length_b, sbz / length_b
    count_b = m - count_a
    if min(count_a, count_b) < max(SPLIT_SHARE * m, SPLIT_MIN_SAMPLES):
        return 0.0, 0.0, 0.0, 0
    if length_a < SPLIT_GROUP_RESULTANT * count_a or length_b < SPLIT_GROUP_RESULTANT * count_b:
        return 0.0, 0.0, 0.0, 0
    if ax * bx + ay * by + az * bz > SPLIT_COS:
        return 0.0, 0.0, 0.0, 0
    off_a = abs(
        (q[0] - pax / count_a) * ax + (q[1] - pay / count_a) * ay + (q[2] - paz / count_a) * az
    )
    off_b = abs(
        (q[0] - pbx / count_b) * bx + (q[1] - pby / count_b) * by + (q[2] - pbz / count_b) * bz
    )
    if off_a <= off_b:
        return ax, ay, az, count_a
    return bx, by, bz, count_b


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
        # First pass: the plain mean of the samples facing like the reference.
        near = _facing_near(points, normals, cell_start, grid_origin, cell, dims, q, ref, radius)
        n = len(near)
        sx, sy, sz = 0.0, 0.0, 0.0
        for k in near:
            sx += normals[k, 0]
            sy += normals[k, 1]
            sz += normals[k, 2]
        length = math.sqrt(sx * sx + sy * sy + sz * sz)
        if n == 0 or length == 0.0:
            continue
        first = np.array([sx / length, sy / length, sz / length])
        if length < SPLIT_RESULTANT * n:
            fx, fy, fz, fn = _face_of_point(points, normals, near, q)
            if fn > 0:
                out[i, 0], out[i, 1], out[i, 2] = fx, fy, fz
                counts[i] = fn
                continue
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


#: Samples leaning less than this along a rim count as perpendicular to it (cosine).
RIM_PERPENDICULAR = 1e-9

#: The rim crosses an edge of the object only where the samples leaning each way along it lean
#: by more than this on average (the sine of 10°); a smooth surface's neighbourhood leans a few
#: degrees either way, and its normal is already perpendicular to a rim that touches it inside
#: the rim's length.
RIM_EDGE_LEAN = math.sin(math.radians(10.0))


@njit(cache=True, parallel=True)
def _rim_normals(
    points, normals, cell_start, grid_origin, cell, dims, queries, references, rims, radius,
    out, counts,
):  # fmt: skip
    """``out[i]``: the positive combination of the samples within ``radius`` of query i that face
    like its reference and has no component along ``rims[i]`` (zero where there is none)."""
    for i in prange(queries.shape[0]):
        q, ref, rim = queries[i], references[i], rims[i]
        out[i, 0], out[i, 1], out[i, 2] = 0.0, 0.0, 0.0
        counts[i] = 0
        if not (np.isfinite(q[0]) and np.isfinite(q[1]) and np.isfinite(q[2])):
            continue
        # Sums of the normals leaning +, - and not at all along the rim, and of their leans.
        plus = np.zeros(3)
        minus = np.zeros(3)
        zero = np.zeros(3)
        lean_plus, lean_minus = 0.0, 0.0
        count_plus, count_minus = 0, 0
        near = _facing_near(points, normals, cell_start, grid_origin, cell, dims, q, ref, radius)
        for k in near:
            nk = normals[k]
            lean = nk[0] * rim[0] + nk[1] * rim[1] + nk[2] * rim[2]
            if lean > RIM_PERPENDICULAR:
                plus += nk
                lean_plus += lean
                count_plus += 1
            elif lean < -RIM_PERPENDICULAR:
                minus += nk
                lean_minus -= lean
                count_minus += 1
            else:
                zero += nk
        n = len(near)
        if count_plus == 0 or count_minus == 0:
            continue
        if lean_plus <= RIM_EDGE_LEAN * count_plus or lean_minus <= RIM_EDGE_LEAN * count_minus:
            continue  # no edge crosses the rim here
        # Each (+, -) pair (a, b) contributes |lean b| a + |lean a| b, which is perpendicular
        # to the rim; a sample already perpendicular counts as paired with every leaning one.
        total = lean_minus * plus + lean_plus * minus + (lean_plus + lean_minus) * zero
        length = math.sqrt(total[0] ** 2 + total[1] ** 2 + total[2] ** 2)
        if length == 0.0:
            continue
        out[i, 0], out[i, 1], out[i, 2] = total[0] / length, total[1] / length, total[2] / length
        counts[i] = n


def rim_normals(
    cloud: NormalCloud, points: np.ndarray, references: np.ndarray, rims: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The contact normal where a straight rim presses on the surface at each point (see the
    module docstring): perpendicular to the rim and between the neighbourhood's normals.

    Args:
        cloud: the object's :class:`NormalCloud`.
        points: (M, 3) contact points, metres, object frame.
        references: (M, 3) unit vectors on the side the normal must face (minus the direction
            the rim moves in).
        rims: (M, 3) unit directions of the rims, object frame; a zero row (no straight rim:
            a corner) gets :func:`neighbourhood_normals`' answer.

    Returns:
        normals (M, 3) unit, outward; counts (M,) int, samples used. Where no edge crosses the
        rim (the samples leaning each way along it do not lean by more than
        :data:`RIM_EDGE_LEAN` on average: a face, a smooth surface, or a face touched by the
        rim's end), the neighbourhood normal is returned.
    """
    points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    references = np.ascontiguousarray(np.nan_to_num(references), dtype=np.float64).reshape(-1, 3)
    rims = np.ascontiguousarray(rims, dtype=np.float64).reshape(-1, 3)
    if not (points.shape == references.shape == rims.shape):
        raise ValueError(f"points {points.shape}, references and rims must have one shape")
    out, counts = neighbourhood_normals(cloud, points, references)
    with_rim = np.flatnonzero(np.linalg.norm(rims, axis=1) > 0.5)
    if len(with_rim):
        grid = cloud.grid
        found = np.zeros((len(with_rim), 3))
        found_counts = np.zeros(len(with_rim), dtype=np.int64)
        _rim_normals(
            grid.points, cloud.normals, grid.cell_start, grid.origin, grid.cell_size, grid.dims,
            points[with_rim], references[with_rim], rims[with_rim], cloud.radius, found,
            found_counts,
        )  # fmt: skip
        ok = found_counts > 0
        out[with_rim[ok]] = found[ok]
        counts[with_rim[ok]] = found_counts[ok]
    return out, counts
