"""Surface samples of a mesh: points with outward normals.

Two clouds are used: an *even* cloud at the sampling spacing (the points every orientation sweeps,
and the points the collision test checks) and a *dense* cloud for the closing regions that the
network sees. Both are drawn uniformly by area with an explicit generator, so a seed fixes them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from grasptune.geometry.point_grid import cell_keys

if TYPE_CHECKING:
    import trimesh


class SurfaceSamples(NamedTuple):
    """Points on the surface with the outward unit normal of the face each lies on.

    Attributes:
        points: (N, 3) float, metres, object frame.
        normals: (N, 3) float, unit, outward.
        faces: (N,) int, index of the mesh face each point lies on.
    """

    points: np.ndarray
    normals: np.ndarray
    faces: np.ndarray


def sample_uniform(mesh: trimesh.Trimesh, count: int, rng: np.random.Generator) -> SurfaceSamples:
    """``count`` points drawn uniformly by area (barycentric sampling of area-weighted faces)."""
    areas = mesh.area_faces
    cdf = np.cumsum(areas)
    faces = np.searchsorted(cdf, rng.random(count) * cdf[-1], side="right")
    faces = np.minimum(faces, len(areas) - 1)
    return _on_faces(mesh, faces, rng)


def _on_faces(mesh: trimesh.Trimesh, faces: np.ndarray, rng: np.random.Generator) -> SurfaceSamples:
    """One point drawn uniformly in each of ``faces`` (N,) (barycentric sampling), with its face's
    normal."""
    u, v = rng.random(len(faces)), rng.random(len(faces))
    flip = u + v > 1.0
    u[flip], v[flip] = 1.0 - u[flip], 1.0 - v[flip]
    tri = mesh.triangles[faces]  # (N, 3, 3)
    points = tri[:, 0] + u[:, None] * (tri[:, 1] - tri[:, 0]) + v[:, None] * (tri[:, 2] - tri[:, 0])
    return SurfaceSamples(points, mesh.face_normals[faces], faces)


def sample_stratified(
    mesh: trimesh.Trimesh, count: int, rng: np.random.Generator
) -> SurfaceSamples:
    """About ``count`` points, each face getting its share of them by area, placed uniformly in it.

    A face whose share is ``k + f`` (``k`` whole, ``0 <= f < 1``) gets ``k`` points, and one more
    with probability ``f``; the points are in face order. Unlike :func:`sample_uniform`, whose
    per-face counts are multinomial, the number of points on each face is within one of its
    area's share, so a mean over the points of a small neighbourhood weighs its faces by their
    areas up to that rounding (what the normal cloud needs, :mod:`grasptune.geometry.normals`).
    The expected total is ``count``; the drawn one differs by the rounding's sum.
    """
    areas = mesh.area_faces
    total = float(areas.sum())
    if not (np.isfinite(total) and total > 0):
        raise ValueError("the mesh has no surface area to sample")
    share = count * areas / total
    per_face = np.floor(share).astype(np.int64)
    per_face += rng.random(len(share)) < share - per_face
    return _on_faces(mesh, np.repeat(np.arange(len(per_face)), per_face), rng)


def sample_even(mesh: trimesh.Trimesh, spacing: float, rng: np.random.Generator) -> SurfaceSamples:
    """Points about ``spacing`` metres apart over the whole surface.

    Draws four points per ``spacing``² of area uniformly, then keeps the first point that falls in
    each cubic cell of side ``spacing`` (a grid thinning: no two kept points share a cell, and every
    cell the surface crosses keeps one, so no patch larger than a cell is left without a sample).
    """
    dense = sample_uniform(mesh, sample_count(mesh.area, spacing, 4.0), rng)
    keys, _, _ = cell_keys(dense.points, spacing)
    _, first = np.unique(keys, return_index=True)
    first.sort()
    return SurfaceSamples(dense.points[first], dense.normals[first], dense.faces[first])


def sample_dense(mesh: trimesh.Trimesh, spacing: float, rng: np.random.Generator) -> SurfaceSamples:
    """A uniform random cloud with one point per ``spacing``² of area on average."""
    return sample_uniform(mesh, sample_count(mesh.area, spacing), rng)


def sample_count(area: float, spacing: float, per_cell: float = 1.0, least: int = 16) -> int:
    """``per_cell`` samples per ``spacing``² of ``area`` (m², m), at least ``least``.

    Rounded to 6 decimals before the ceiling, so that the same mesh moved elsewhere (whose area
    differs in the last bits) gets the same count, and so the same samples.
    """
    return max(int(np.ceil(round(per_cell * area / spacing**2, 6))), least)
