"""Convex decomposition of an object mesh for contact simulation (CoACD), cached by mesh hash.

MuJoCo collides every mesh geom as its convex hull, so a concave object (a mug, a bowl, a clamp)
must be split into convex parts, or the fingers would close on the hull and "hold" air. CoACD is
the standard tool; on a 16k-face YCB scan it takes minutes, so the mesh is first decimated to a
few thousand faces (quadric decimation keeps the shape to well under a millimetre at that size)
and CoACD runs with a light tree search. Results are cached under the hash of the mesh and the
options, so a second simulation of the same object does not decompose again.

The fidelity of the parts is measured as the outward deviation of their surfaces from the mesh
(:func:`outward_deviation`): parts never lie inside the mesh surface by construction, so the
error that matters for grasping is how far they bulge out.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import trimesh

from grasptune.errors import GrasptuneError


@dataclass(frozen=True)
class DecompositionOptions:
    """CoACD settings (names as in ``coacd.run_coacd``) and the decimation before it.

    Chosen on the slowest shared YCB scans (this 2-core machine): 2,000 faces, concavity 0.03
    and 60 tree-search iterations took 83 s on the stacking cup, 44 s on the soup can and 22 s on
    the foam brick; 1,500 faces, concavity 0.04 and 30 iterations take 18, 19 and 14 s, with the
    parts bulging out of the mesh no more (p95 1.8, 1.5 and 0.9 mm). CoACD's own defaults
    (concavity 0.05, 150 iterations, no decimation) take minutes on a 16k-face scan.
    """

    target_faces: int = 1500
    """Decimate the mesh to about this many faces first (0: do not decimate)."""
    threshold: float = 0.04
    """CoACD's concavity threshold, a fraction of the bounding-box diagonal."""
    max_convex_hull: int = 48
    """Merge down to at most this many parts (-1: no limit)."""
    convex_ratio: float = 1.02
    """A mesh whose convex hull exceeds its volume by at most this factor is used as one hull
    (an apple or a ball: CoACD would split scan noise into dozens of parts)."""
    resolution: int = 1000
    mcts_iterations: int = 30
    mcts_depth: int = 2
    mcts_nodes: int = 10
    seed: int = 0


@dataclass(frozen=True)
class ConvexParts:
    """An object as convex parts.

    Attributes:
        vertices: list of (V_i, 3) float arrays, metres, object frame, one per part.
        seconds: time the decomposition took when it was computed (not when read from the cache).
        cached: whether this came from the cache.
        key: the cache key (hash of mesh and options).
    """

    vertices: list[np.ndarray]
    seconds: float
    cached: bool
    key: str

    def __len__(self) -> int:
        return len(self.vertices)


def cache_dir() -> Path:
    """``$GRASPTUNE_CACHE`` or ``~/.cache/grasptune``, with a ``coacd`` subfolder."""
    root = os.environ.get("GRASPTUNE_CACHE") or Path.home() / ".cache" / "grasptune"
    return Path(root) / "coacd"


def mesh_key(mesh: trimesh.Trimesh, options: DecompositionOptions) -> str:
    """Hash of the mesh's vertices and faces and the options."""
    digest = hashlib.sha256()
    digest.update(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes())
    digest.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
    digest.update(json.dumps(asdict(options), sort_keys=True).encode())
    return digest.hexdigest()


def decompose(
    mesh: trimesh.Trimesh,
    options: DecompositionOptions | None = None,
    *,
    cache: Path | None = None,
) -> ConvexParts:
    """Convex parts of ``mesh`` (metres), from the cache when this mesh was decomposed before.

    Args:
        mesh: the object, watertight or nearly so, metres.
        options: decomposition settings.
        cache: cache folder; defaults to :func:`cache_dir`. Unwritable caches are skipped.
    """
    options = options or DecompositionOptions()
    key = mesh_key(mesh, options)
    folder = cache if cache is not None else cache_dir()
    path = folder / f"{key}.npz"
    if path.is_file():
        try:
            with np.load(path) as data:
                offsets = data["offsets"]
                points = data["vertices"]
                seconds = float(data["seconds"])
            parts = [points[a:b] for a, b in itertools.pairwise(offsets)]
            if parts:
                return ConvexParts(parts, seconds, True, key)
        except (OSError, KeyError, ValueError):
            pass  # a damaged cache entry is recomputed and overwritten
    start = time.perf_counter()
    parts = _run_coacd(mesh, options)
    seconds = time.perf_counter() - start
    _store(path, parts, seconds)
    return ConvexParts(parts, seconds, False, key)


def _run_coacd(mesh: trimesh.Trimesh, options: DecompositionOptions) -> list[np.ndarray]:
    import coacd

    coacd.set_log_level("error")
    if mesh.is_watertight and mesh.convex_hull.volume <= options.convex_ratio * abs(mesh.volume):
        return [np.asarray(mesh.convex_hull.vertices, dtype=np.float64)]
    work = mesh
    if options.target_faces and len(mesh.faces) > options.target_faces:
        work = mesh.simplify_quadric_decimation(face_count=options.target_faces)
    preprocess = "off" if work.is_watertight else "auto"
    try:
        result = coacd.run_coacd(
            coacd.Mesh(np.asarray(work.vertices, dtype=np.float64), np.asarray(work.faces)),
            threshold=options.threshold,
            max_convex_hull=options.max_convex_hull,
            preprocess_mode=preprocess,
            resolution=options.resolution,
            mcts_iterations=options.mcts_iterations,
            mcts_max_depth=options.mcts_depth,
            mcts_nodes=options.mcts_nodes,
            seed=options.seed,
        )
    except Exception as exc:  # CoACD raises plain RuntimeErrors from C++
        raise GrasptuneError(f"convex decomposition failed: {exc}") from exc
    parts = []
    for vertices, faces in result:
        vertices = np.asarray(vertices, dtype=np.float64)
        if len(vertices) < 4 or np.linalg.matrix_rank(vertices - vertices.mean(0), tol=1e-7) < 3:
            continue  # a flat sliver has no volume; MuJoCo would reject it
        hull = trimesh.Trimesh(vertices, faces).convex_hull
        parts.append(np.asarray(hull.vertices, dtype=np.float64))
    if not parts:
        raise GrasptuneError("convex decomposition produced no solid part")
    return parts


def _store(path: Path, parts: list[np.ndarray], seconds: float) -> None:
    offsets = np.cumsum([0] + [len(p) for p in parts])
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp.npz")
        np.savez(tmp, vertices=np.concatenate(parts), offsets=offsets, seconds=seconds)
        tmp.replace(path)
    except OSError:
        pass  # a read-only home: decompose again next time


def outward_deviation(
    mesh: trimesh.Trimesh, parts: ConvexParts, samples: int = 20_000, seed: int = 0
) -> np.ndarray:
    """Distances from points on the parts' surfaces that lie outside ``mesh`` to it, metres.

    Returns:
        (M,) float, one per sampled part-surface point outside the mesh (M <= ``samples``).
    """
    hulls = [trimesh.convex.convex_hull(v) for v in parts.vertices]
    union = trimesh.util.concatenate(hulls)
    points, _ = trimesh.sample.sample_surface(union, samples, seed=seed)
    outside = ~mesh.contains(points)
    if not outside.any():
        return np.zeros(0)
    _, distance, _ = trimesh.proximity.closest_point(mesh, points[outside])
    return distance
