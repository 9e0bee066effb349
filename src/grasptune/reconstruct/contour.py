"""Closed surfaces from a sampled signed field: marching tetrahedra.

Each grid cube is split into the six tetrahedra of the Freudenthal (Kuhn) decomposition, all
sharing the cube's main diagonal; neighbouring cubes then split their common faces the same way,
so the tetrahedra tile the grid. The zero level set of the field, linear in each tetrahedron, is a
closed 2-manifold once the grid is padded with one layer of "outside": every surface edge lies
in exactly two triangles. That is the reason for tetrahedra over marching cubes, whose ambiguous
cube faces can leave holes. Vertices are shared through the grid edge they lie on, so nothing has
to be merged by position.
"""

from __future__ import annotations

from itertools import permutations

import numpy as np

#: Cube corners, corner c at offset (c & 1, c >> 1 & 1, c >> 2 & 1).
CORNERS = np.array([[c & 1, (c >> 1) & 1, (c >> 2) & 1] for c in range(8)])

#: The six tetrahedra: paths 0 → e_a → e_a + e_b → 7 along the axes (a, b, c).
TETRAHEDRA = np.array([[0, 1 << a, (1 << a) | (1 << b), 7] for a, b, _ in permutations(range(3))])


def _triangle_table() -> dict[int, list[list[tuple[int, int]]]]:
    """Triangles (as three tetrahedron edges) for each inside-mask of the four vertices."""
    table: dict[int, list[list[tuple[int, int]]]] = {}
    for mask in range(1, 15):
        inside = [v for v in range(4) if mask >> v & 1]
        outside = [v for v in range(4) if not mask >> v & 1]
        if len(inside) == 1:
            i = inside[0]
            table[mask] = [[(i, o) for o in outside]]
        elif len(inside) == 3:
            o = outside[0]
            table[mask] = [[(i, o) for i in inside]]
        else:
            (i, j), (k, m) = inside, outside
            table[mask] = [[(i, k), (i, m), (j, m)], [(i, k), (j, m), (j, k)]]
    return table


TRIANGLES = _triangle_table()

#: Interpolation parameters are kept this far from a grid point, so no triangle degenerates.
EDGE_MARGIN = 1e-3


def marching_tetrahedra(field: np.ndarray, origin: np.ndarray, spacing: float):
    """The closed surface ``field == 0`` (inside where the field is negative).

    Args:
        field: (X, Y, Z) float samples at grid points ``origin + spacing * (i, j, k)``; values
            outside the grid count as positive (outside), so the surface is always closed.
        origin: (3,) float, metres, position of sample (0, 0, 0), any frame.
        spacing: grid spacing, metres.

    Returns:
        vertices (V, 3) float64 metres, same frame as ``origin``; faces (F, 3) int64, wound
        counter-clockwise seen from outside (normals point towards positive field).
    """
    values = np.pad(np.asarray(field, dtype=np.float64), 1, constant_values=1.0)
    values[values == 0.0] = 1e-12  # no sample exactly on the surface
    origin = np.asarray(origin, dtype=np.float64) - spacing
    nx, ny, nz = values.shape
    inside = values < 0
    shape = (nx - 1, ny - 1, nz - 1)
    any_in = np.zeros(shape, dtype=bool)
    all_in = np.ones(shape, dtype=bool)
    for dx, dy, dz in CORNERS:
        corner = inside[dx : dx + nx - 1, dy : dy + ny - 1, dz : dz + nz - 1]
        any_in |= corner
        all_in &= corner
    cubes = np.flatnonzero(any_in & ~all_in)  # cubes the surface crosses
    if len(cubes) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    ci, cj, ck = np.unravel_index(cubes, shape)
    base = (ci * ny + cj) * nz + ck  # grid index of corner 0
    offsets = CORNERS @ np.array([ny * nz, nz, 1])  # (8,) grid-index offsets of the corners
    flat = values.ravel()

    edge_a, edge_b = [], []
    for tet in TETRAHEDRA:
        ids = base[:, None] + offsets[tet]  # (M, 4) grid indices
        vals = flat[ids]
        mask = ((vals < 0) * (1 << np.arange(4))).sum(axis=1)
        for code, triangles in TRIANGLES.items():
            sel = np.flatnonzero(mask == code)
            if len(sel) == 0:
                continue
            tet_ids = ids[sel]
            for triangle in triangles:
                a = np.stack([tet_ids[:, e[0]] for e in triangle], axis=1)  # (S, 3) inside
                b = np.stack([tet_ids[:, e[1]] for e in triangle], axis=1)  # (S, 3) outside
                edge_a.append(a)
                edge_b.append(b)
    a = np.concatenate(edge_a)  # (T, 3) inside endpoint of each vertex's edge
    b = np.concatenate(edge_b)  # (T, 3) outside endpoint
    keys = a * flat.size + b  # one key per grid edge (inside, outside are fixed per edge)
    unique, inverse = np.unique(keys.ravel(), return_inverse=True)
    ia, ib = unique // flat.size, unique % flat.size
    fa, fb = flat[ia], flat[ib]
    t = np.clip(fa / (fa - fb), EDGE_MARGIN, 1.0 - EDGE_MARGIN)
    pa = np.stack(np.unravel_index(ia, values.shape), axis=1).astype(np.float64)
    pb = np.stack(np.unravel_index(ib, values.shape), axis=1).astype(np.float64)
    vertices = origin + spacing * (pa + t[:, None] * (pb - pa))
    faces = inverse.reshape(-1, 3).astype(np.int64)

    # Orient every triangle towards the outside: the field grows from each vertex's inside
    # endpoint to its outside endpoint, so the mean of those steps points outward.
    grid_a = np.stack(np.unravel_index(a.ravel(), values.shape), axis=1).reshape(-1, 3, 3)
    grid_b = np.stack(np.unravel_index(b.ravel(), values.shape), axis=1).reshape(-1, 3, 3)
    outward = (grid_b - grid_a).sum(axis=1).astype(np.float64)  # (T, 3)
    tri = vertices[faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    flip = np.einsum("ij,ij->i", normal, outward) < 0
    faces[flip] = faces[flip][:, ::-1]
    return vertices, faces
