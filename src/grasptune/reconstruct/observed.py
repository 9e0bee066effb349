"""Which surface of a reconstruction a camera actually saw, and the contact check that uses it.

Fusion closes the object by keeping every voxel no view wrote solid
(:func:`grasptune.reconstruct.fusion.closed_field`), so a reconstruction also has surface that
nothing measured: the base on the table, the space under an overhang (a bowl's outward-curving
wall, a spatula's raised blade, a wrench's raised handle) filled down to the table, the far
side of walls thinner than the TSDF's truncation. A finger placed there rests on a guess. The
reconstruction therefore keeps what it was made from, the **observation cloud**: every valid
depth pixel of every view that falls on the object (inside the fused box, above the table
clearance), averaged per 1 mm cell (:func:`grasptune.reconstruct.fusion.observation_cloud`).

``drill.obj`` gets ``drill.observed.npz`` beside it (format ``grasptune-observation`` 1):

``points``
    (P, 3) float32, metres, the mesh's frame: the observation cloud.
``normals``
    (P, 3) float32: the normal of the plane fitted to the points within 3 mm of each point
    (:func:`observation_normals`), NaN where fewer than 6 lie there.
``vertex_distance``
    (V,) float32, metres: each mesh vertex's distance to the nearest point (the per-vertex
    confidence; observed where at most ``radius``).
``meta``
    a JSON string: format, version, ``radius_m``, ``normal_radius_m``, ``max_normal_angle_deg``,
    ``cell_m``, ``mesh_sha256`` (of the mesh file written beside it).

and the sidecar ``drill.reconstruction.json`` names it under ``observation``.

**The contact check** (:meth:`ObservedSurface.supports`, applied by ``grasptune generate`` on a
reconstruction unless ``--any-surface``): a contact is on observed surface when

1. a depth point lies within ``radius`` (2 mm) of it: the 1 mm cells put a cell's mean up to
   0.87 mm from the surface point it stands for, the D435-like noise is σ = 0.8 mm at 0.4 m and
   smoothing moves vertices by a fraction of a voxel. On the shared YCB scans the share of
   vertices within r of a point is flat from 1 to 3 mm (mustard bottle 90.6 % at 1 mm, 91.2 %
   at 2 mm, 91.8 % at 3 mm; the rest is the base and filled space, centimetres away), so 2 mm
   separates the two populations without depending on the exact value; and
2. the plane fitted to the depth points within ``normal_radius`` (3 mm; at least
   :data:`MIN_NORMAL_POINTS` of them) around that nearest point agrees with the mesh's face
   normal at the contact (the normal force closure is computed with) to within
   ``max_normal_angle``: where they disagree (rims, edges, walls thinner than the fusion
   resolves, where the fused surface is offset from the measured one), the measurements do not
   support the normal the grasp's force closure relies on.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from grasptune.errors import GrasptuneError
from grasptune.io.hashing import file_sha256

FORMAT = "grasptune-observation"
VERSION = 1
OBSERVED_SUFFIX = ".observed.npz"

#: The reconstruction's sidecar JSON beside its mesh (:mod:`grasptune.reconstruct.output`).
SIDECAR_SUFFIX = ".reconstruction.json"

#: A contact is observed when a depth point lies this near it, metres (module docstring, 1).
OBSERVED_RADIUS = 0.002
#: Depth points within this distance of a contact give its measured plane, metres.
NORMAL_RADIUS = 0.003
#: A measured plane needs this many points (a 3 mm disc of the cloud holds about 70).
MIN_NORMAL_POINTS = 6
#: ... and is fitted to at most this many, the nearest.
MAX_NORMAL_POINTS = 64
#: Largest angle between the face normal and the measured plane's normal, degrees.
MAX_NORMAL_ANGLE_DEG = 10.0


def beside_mesh(mesh_path: str | Path, suffix: str) -> Path:
    """``drill.obj`` → ``drill<suffix>`` (same folder): the files a reconstruction writes beside
    its mesh."""
    mesh_path = Path(mesh_path)
    return mesh_path.with_name(mesh_path.stem + suffix)


def observed_path(mesh_path: str | Path) -> Path:
    """``drill.obj`` → ``drill.observed.npz`` (same folder)."""
    return beside_mesh(mesh_path, OBSERVED_SUFFIX)


def sidecar_path(mesh_path: str | Path) -> Path:
    """``drill.obj`` → ``drill.reconstruction.json`` (same folder)."""
    return beside_mesh(mesh_path, SIDECAR_SUFFIX)


@dataclass(frozen=True)
class ObservedSurface:
    """The observation cloud of a reconstruction and the thresholds of the contact check.

    Attributes:
        points: (P, 3) float, metres, the mesh's frame.
        normals: (P, 3) float, unit normals of the plane fitted around each point
            (:func:`observation_normals`; sign arbitrary), NaN where too few points lie near.
        radius: a contact needs a point this near, metres.
        normal_radius: the planes were fitted to the points this near each point, metres.
        max_normal_angle_deg: largest face-normal vs measured-plane angle; None: not checked.
        source: the file it was read from, if any.
    """

    points: np.ndarray
    normals: np.ndarray
    radius: float = OBSERVED_RADIUS
    normal_radius: float = NORMAL_RADIUS
    max_normal_angle_deg: float | None = MAX_NORMAL_ANGLE_DEG
    source: str | None = None

    def __post_init__(self) -> None:
        points = np.asarray(self.points)
        if points.ndim != 2 or points.shape[1] != 3 or not np.all(np.isfinite(points)):
            raise GrasptuneError(
                f"observation points must be a finite (P, 3) array, got shape {points.shape}"
            )
        if np.shape(self.normals) != points.shape:
            raise GrasptuneError(
                f"observation normals must match the points' shape {points.shape}, got "
                f"{np.shape(self.normals)}"
            )
        if not (np.isfinite(self.radius) and self.radius > 0):
            raise GrasptuneError(f"observation radius must be positive, got {self.radius}")

    @property
    def tree(self):
        """A KD-tree of the points (built once)."""
        tree = self.__dict__.get("_tree")
        if tree is None:
            from scipy.spatial import cKDTree

            tree = cKDTree(np.asarray(self.points, dtype=np.float64))
            object.__setattr__(self, "_tree", tree)
        return tree

    def distance(self, points: np.ndarray) -> np.ndarray:
        """(N,) distance of each of ``points`` (N, 3), metres, to the nearest observation."""
        if len(self.points) == 0:
            return np.full(len(points), np.inf)
        return self.tree.query(np.asarray(points, dtype=np.float64))[0]

    def supports(self, points: np.ndarray, normals: np.ndarray) -> np.ndarray:
        """(N,) bool: the contact at each of ``points`` (N, 3), metres, with outward face
        normal ``normals`` (N, 3) rests on observed surface (module docstring): its nearest
        observation is within ``radius`` and, unless ``max_normal_angle_deg`` is None, that
        observation's measured plane is within the angle of the face normal."""
        points = np.asarray(points, dtype=np.float64)
        if len(self.points) == 0 or len(points) == 0:
            return np.zeros(len(points), dtype=bool)
        distance, nearest = self.tree.query(points)
        ok = distance <= self.radius
        if self.max_normal_angle_deg is not None:
            index = np.flatnonzero(ok)
            measured = np.asarray(self.normals)[nearest[index]].astype(np.float64)  # (K, 3)
            unit = normals[index] / np.linalg.norm(normals[index], axis=1, keepdims=True)
            cosine = np.abs(np.einsum("ij,ij->i", measured, unit))  # NaN: no plane there
            limit = np.cos(np.deg2rad(self.max_normal_angle_deg))
            ok[index] = cosine >= limit
        return ok

    def to_dict(self) -> dict:
        """What the check used (recorded with the grasps that it filtered)."""
        return {
            "source": self.source,
            "points": len(self.points),
            "radius_m": self.radius,
            "normal_radius_m": self.normal_radius,
            "min_normal_points": MIN_NORMAL_POINTS,
            "max_normal_angle_deg": self.max_normal_angle_deg,
        }


def observation_normals(points: np.ndarray) -> np.ndarray:
    """(P, 3) float32 unit normal of the least-squares plane through the observations within
    ``NORMAL_RADIUS`` of each of ``points`` (P, 3), metres (at most the
    :data:`MAX_NORMAL_POINTS` nearest); NaN where fewer than :data:`MIN_NORMAL_POINTS` lie
    there. The sign is arbitrary.

    The whole disc matters: the cloud is a few cells thick (noise), so a plane through only the
    16 or 32 nearest points (a disc of 1.5–2 mm) is poorly conditioned; on the pitcher's cloud
    Open3D's ``estimate_normals`` with the 32 nearest was a median 13° off the plane of the full
    3 mm disc (about 70 points).
    """
    from scipy.spatial import cKDTree

    points = np.asarray(points, dtype=np.float64)
    normals = np.full(points.shape, np.nan, dtype=np.float32)
    if len(points) < MIN_NORMAL_POINTS:
        return normals
    k = min(MAX_NORMAL_POINTS, len(points))
    tree = cKDTree(points)
    step = 20_000  # chunks bound the (n, k) temporaries
    for start in range(0, len(points), step):
        query = points[start : start + step]
        distance, index = tree.query(query, k=k, distance_upper_bound=NORMAL_RADIUS)
        near = np.isfinite(distance)  # (n, k); a missing neighbour has index P
        counts = near.sum(axis=1)
        index = np.where(near, index, 0)
        # Coordinates relative to the query point (well conditioned), 0 for missing neighbours.
        offsets = [np.where(near, points[index, a] - query[:, a, None], 0.0) for a in range(3)]
        means = [o.sum(axis=1) / counts for o in offsets]
        scatter = np.empty((len(query), 3, 3))
        for a in range(3):
            for b in range(a, 3):
                value = np.einsum("nk,nk->n", offsets[a], offsets[b]) - counts * means[a] * means[b]
                scatter[:, a, b] = scatter[:, b, a] = value
        _, vectors = np.linalg.eigh(scatter)  # ascending eigenvalues
        enough = counts >= MIN_NORMAL_POINTS
        normals[start : start + step][enough] = vectors[enough, :, 0]
    return normals


def write_observation(
    path: Path,
    points: np.ndarray,
    normals: np.ndarray,
    vertex_distance: np.ndarray,
    mesh_sha256: str,
    cell: float,
) -> dict:
    """Write ``path`` (an ``.observed.npz``); returns its metadata (also stored in the file)."""
    meta = {
        "format": FORMAT,
        "version": VERSION,
        "units": "m",
        "frame": "the mesh's frame",
        "cell_m": cell,
        "radius_m": OBSERVED_RADIUS,
        "normal_radius_m": NORMAL_RADIUS,
        "max_normal_angle_deg": MAX_NORMAL_ANGLE_DEG,
        "mesh_sha256": mesh_sha256,
    }
    with open(path, "wb") as handle:
        np.savez_compressed(
            handle,
            points=np.asarray(points, dtype=np.float32),
            normals=np.asarray(normals, dtype=np.float32),
            vertex_distance=np.asarray(vertex_distance, dtype=np.float32),
            meta=np.array(json.dumps(meta)),
        )
    return meta


def read_observation(path: str | Path, mesh_path: str | Path | None = None) -> ObservedSurface:
    """Read an ``.observed.npz``; with ``mesh_path``, refuse it unless it was made for that
    mesh file (same sha256). Every problem is a :class:`GrasptuneError` naming the file."""
    path = Path(path)
    hint = "run grasptune reconstruct again, or pass --any-surface to generate without the check"
    if not path.is_file():
        raise GrasptuneError(f"observation file {path} is missing; {hint}")
    try:
        with np.load(path, allow_pickle=False) as data:
            points = np.asarray(data["points"], dtype=np.float64)
            normals = np.asarray(data["normals"], dtype=np.float64)
            meta = json.loads(str(data["meta"]))
    except (OSError, ValueError, KeyError) as error:
        raise GrasptuneError(f"cannot read observation file {path} ({error}); {hint}") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise GrasptuneError(f"{path} is not a grasptune observation file; {hint}")
    if meta.get("version") != VERSION:
        raise GrasptuneError(
            f"{path}: observation format version {meta.get('version')!r} is not supported "
            f"(this grasptune reads version {VERSION}); {hint}"
        )
    if mesh_path is not None and meta.get("mesh_sha256") != file_sha256(mesh_path):
        raise GrasptuneError(
            f"{path} was made for another version of {mesh_path} (its sha256 differs): the mesh "
            f"was changed after reconstruction; {hint}"
        )
    try:
        return ObservedSurface(
            points,
            normals,
            radius=float(meta["radius_m"]),
            normal_radius=float(meta["normal_radius_m"]),
            max_normal_angle_deg=None
            if meta["max_normal_angle_deg"] is None
            else float(meta["max_normal_angle_deg"]),
            source=str(path),
        )
    except (KeyError, TypeError, ValueError) as error:
        raise GrasptuneError(f"{path}: bad observation metadata ({error}); {hint}") from None
