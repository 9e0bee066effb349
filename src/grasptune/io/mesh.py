"""Loading an object mesh, checking it and making it fit for grasp generation.

Real scans arrive with stray components, small holes, seams, off-centre frames, materials that
are not there and sometimes millimetre units. :func:`load_object` reads the file with trimesh,
repairs what can be repaired without changing the shape, and refuses what cannot be used, always
with a :class:`~grasptune.errors.GrasptuneError` that says why. What it changed is listed in
``ObjectModel.notes`` so that the CLI can say so.

The object frame is the file's frame times the recorded unit scale; nothing is re-centred.
"""

from __future__ import annotations

import hashlib
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from grasptune.constants import MESH_UNITS, MILLIMETRE_DIAGONAL_THRESHOLD, UNIT_SCALES
from grasptune.errors import GrasptuneError

if TYPE_CHECKING:
    import trimesh

SUPPORTED_SUFFIXES = (".obj", ".ply", ".stl", ".off", ".glb", ".gltf", ".urdf")
"""Object files ``load_object`` reads: meshes, and one-object URDFs (:mod:`grasptune.io.urdf`)."""

#: A mesh thinner than this in its thinnest direction has no volume to grasp, metres.
MIN_THICKNESS = 1e-4

#: Objects larger than this across are not hand-held (and would need millions of samples), metres.
MAX_DIAGONAL = 1.0

#: Objects smaller than this across are below what a parallel-jaw grasp resolves, metres.
MIN_DIAGONAL = 0.005


@dataclass(frozen=True)
class ObjectModel:
    """A checked object mesh in metres.

    Attributes:
        mesh: the main body, outward-facing, metres, object frame.
        name: the file's stem.
        source: absolute path of the file read.
        sha256: hash of the file's bytes.
        unit_scale: factor applied to the file's coordinates (1.0, or 0.001 for millimetres).
        watertight: whether the main body is closed.
        notes: what was changed or found while loading, one sentence each.
        mass: the object's mass, kg, when the file gives one (a URDF), else None.
    """

    mesh: trimesh.Trimesh
    name: str
    source: str
    sha256: str
    unit_scale: float
    watertight: bool
    notes: tuple[str, ...]
    mass: float | None = None

    @property
    def extents(self) -> np.ndarray:
        """(3,) axis-aligned extents, metres."""
        return self.mesh.extents


def _read(path: Path) -> trimesh.Trimesh:
    import trimesh

    # trimesh logs a warning for every missing material or texture; the geometry is what we use.
    logging.getLogger("trimesh").setLevel(logging.ERROR)
    try:
        loaded = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:  # trimesh raises many types for unreadable files
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise GrasptuneError(f"cannot read {path} as a mesh: {reason}") from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        if path.stat().st_size == 0:
            raise GrasptuneError(f"{path} is empty")
        raise GrasptuneError(
            f"{path} contains no triangles (is it a {path.suffix.lstrip('.').upper()} mesh file?)"
        )
    faces = np.asarray(loaded.faces)
    if faces.min() < 0 or faces.max() >= len(loaded.vertices):
        raise GrasptuneError(
            f"{path} is broken: its faces refer to vertices that do not exist "
            f"(index {int(faces.max())} of {len(loaded.vertices)} vertices)"
        )
    return loaded


def check_units(units: str) -> None:
    """Refuse units a mesh file cannot be read in (:data:`~grasptune.constants.MESH_UNITS`)."""
    if units not in MESH_UNITS:
        raise GrasptuneError(f"unknown --units '{units}'; use one of: {', '.join(MESH_UNITS)}")


#: A file whose surface lies more than this share in bodies apart from its largest one
#: (:func:`_attached`) holds several objects and is refused; stray specks of a scan (the
#: shared YCB scans: under 0.01 %) are dropped with a note.
SEPARATE_BODIES_SHARE = 0.05

#: Bodies whose bounds come within this share of the mesh's diagonal of each other may touch
#: (a model assembled of parts, as pybullet's ``random_urdfs``: their parts lie within 0.11 %
#: of each other); bodies farther from the main one, directly and through others, lie apart
#: (objects side by side in one file).
TOUCHING_GAP = 0.005


def _attached(mesh, labels: np.ndarray, main: int, areas: np.ndarray) -> np.ndarray:
    """(C,) bool, the bodies whose bounding boxes, widened by :data:`TOUCHING_GAP`, chain to
    the main body's."""
    corners = mesh.vertices[mesh.faces]  # (F, 3, 3)
    lo = np.full((len(areas), 3), np.inf)
    hi = np.full((len(areas), 3), -np.inf)
    np.minimum.at(lo, labels, corners.min(axis=1))
    np.maximum.at(hi, labels, corners.max(axis=1))
    gap = TOUCHING_GAP * float(np.linalg.norm(mesh.extents))
    near = np.all((lo[:, None] <= hi[None] + gap) & (lo[None] <= hi[:, None] + gap), axis=2)
    attached = np.zeros(len(areas), dtype=bool)
    attached[main] = True
    while True:  # grow the main body's cluster through bounds that meet
        grown = near[attached].any(axis=0) | attached
        if (grown == attached).all():
            break
        attached = grown
    return attached


#: Each part of an assembly grows by this share of the mesh's diagonal along its vertex
#: normals before the parts are joined, so that seams up to twice as wide close (the parts of
#: pybullet's ``random_urdfs`` lie closer than that); the body comes out about a percent
#: larger in volume.
JOIN_OFFSET = 0.0006

#: Parts holding less than this share of the surface are specks, not parts of an assembly.
PART_SHARE = 0.01


def _join_parts(mesh, labels: np.ndarray, parts: np.ndarray, offset: float):
    """The union of the closed bodies ``parts`` (indices into ``labels``) of ``mesh``, each
    grown by ``offset`` (mesh units) first (manifold3d through trimesh), or None when a part is
    not closed or the union fails."""
    import trimesh

    grown = []
    for part in parts:
        body = mesh.submesh([np.flatnonzero(labels == part)], append=True, repair=False)
        if not body.is_watertight:
            return None
        if body.volume < 0:
            body.invert()
        body.vertices = body.vertices + body.vertex_normals * offset
        grown.append(body)
    try:
        joined = trimesh.boolean.union(grown, engine="manifold")
    except Exception:  # manifold3d missing or refusing the input: keep the main body
        return None
    return joined if len(joined.faces) and joined.is_watertight else None


def _one_body(mesh, labels: np.ndarray, path) -> tuple:
    """The object of a mesh of several bodies, and a note on what was done: the parts of an
    assembly (bodies touching the largest, directly or through others, each over
    :data:`PART_SHARE` of the surface) joined into one body, specks dropped; refused when much
    of the surface lies in bodies apart (:data:`SEPARATE_BODIES_SHARE`)."""
    areas = np.bincount(labels, weights=mesh.area_faces)
    main = int(np.argmax(areas))
    attached = _attached(mesh, labels, main, areas)
    apart = float(areas[~attached].sum() / areas.sum())
    if apart > SEPARATE_BODIES_SHARE:
        raise GrasptuneError(
            f"{path} holds {len(areas)} separate bodies: {100 * apart:.0f}% of its surface lies "
            "in bodies apart from the largest one; give one object per file"
        )
    parts = np.flatnonzero(attached & (areas >= PART_SHARE * areas.sum()))
    offset = JOIN_OFFSET * float(np.linalg.norm(mesh.extents))
    if len(parts) > 1:
        joined = _join_parts(mesh, labels, parts, offset)
        if joined is not None:
            bodies = joined.split(only_watertight=False)
            body = max(bodies, key=lambda b: b.area)
            rest = 100.0 * (1.0 - body.area / sum(b.area for b in bodies))
            left = f"; {len(bodies) - 1} body(ies) holding {rest:.2f}% stayed apart" if rest else ""
            specks = len(areas) - len(parts)
            dropped = f"; dropped {specks} speck(s)" if specks else ""
            return body, (
                f"joined {len(parts)} touching parts into one body (each grown by {offset:.3g} "
                f"units to close the seams){left}{dropped}"
            )
    share = 100.0 * (1.0 - areas[main] / areas.sum())
    body = mesh.submesh([np.flatnonzero(labels == main)], append=True, repair=False)
    touching = " (parts touching it could not be joined)" if len(parts) > 1 else ""
    return body, (
        f"kept the main body: dropped {len(areas) - 1} other component(s) holding {share:.2f}% "
        f"of the surface area{touching}"
    )


def load_object(path: str | Path, units: str = "auto") -> ObjectModel:
    """Read, check and repair an object mesh file (:func:`object_from_mesh`).

    Args:
        path: OBJ, PLY, STL, OFF, GLB or glTF file.
        units: ``"m"``, ``"mm"`` or ``"auto"`` (millimetres detected by size, then rescaled).
    """
    path = Path(path)
    check_units(units)
    if not path.exists():
        raise GrasptuneError(f"object file not found: {path}")
    if not path.is_file():
        raise GrasptuneError(f"object path is not a file: {path}")
    if path.suffix.lower() not in SUPPORTED_SUFFIXES:
        raise GrasptuneError(
            f"unsupported mesh format '{path.suffix}' for {path}; "
            f"supported: {', '.join(SUPPORTED_SUFFIXES)}"
        )
    if path.suffix.lower() == ".urdf":
        return _load_urdf(path, units)
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    return object_from_mesh(
        _read(path),
        units=units,
        name=path.stem,
        source=str(path.resolve()),
        sha256=digest,
        label=str(path),
    )


def _load_urdf(path: Path, units: str) -> ObjectModel:
    """A URDF's object: its mesh scaled and placed in the link frame, with the URDF's mass."""
    from dataclasses import replace

    from grasptune.io.urdf import read_urdf

    urdf = read_urdf(path)
    if urdf.mesh_path.suffix.lower() not in SUPPORTED_SUFFIXES[:-1]:
        raise GrasptuneError(
            f"{path} names the mesh {urdf.mesh_path.name}, which is not a supported mesh format"
        )
    mesh = _read(urdf.mesh_path)
    mesh.apply_transform(np.diag([*urdf.scale, 1.0]))
    mesh.apply_transform(urdf.origin)
    digest = hashlib.sha256(path.read_bytes() + urdf.mesh_path.read_bytes()).hexdigest()
    obj = object_from_mesh(
        mesh, units=units, name=path.stem, source=str(path.resolve()), sha256=digest,
        label=f"{path} (mesh {urdf.mesh_path.name})",
    )  # fmt: skip
    return replace(obj, mass=urdf.mass)


def object_from_mesh(
    mesh,
    units: str = "auto",
    *,
    name: str = "object",
    source: str | None = None,
    sha256: str | None = None,
    label: str | None = None,
) -> ObjectModel:
    """Check and repair an in-memory mesh as :func:`load_object` does a file.

    Args:
        mesh: a ``trimesh.Trimesh`` (vertices in metres, or millimetres with ``units``); it is
            not modified.
        units: ``"m"``, ``"mm"`` or ``"auto"``.
        name: the object's name.
        source: where it came from (default ``name``).
        sha256: the content hash recorded with it (default: of its vertices and faces).
        label: how errors name it (default ``name``).
    """
    import trimesh

    check_units(units)
    if not isinstance(mesh, trimesh.Trimesh):
        raise GrasptuneError(f"{name}: expected a trimesh.Trimesh, got {type(mesh).__name__}")
    path = label or name
    if len(mesh.faces) == 0:
        raise GrasptuneError(f"{path} contains no triangles")
    faces = np.asarray(mesh.faces)
    if faces.min() < 0 or faces.max() >= len(mesh.vertices):
        raise GrasptuneError(
            f"{path} is broken: its faces refer to vertices that do not exist "
            f"(index {int(faces.max())} of {len(mesh.vertices)} vertices)"
        )
    if sha256 is None:
        sha256 = hashlib.sha256(
            np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes()
            + np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes()
        ).hexdigest()
    digest = sha256
    notes: list[str] = []

    vertices = np.asarray(mesh.vertices, dtype=float)
    bad = ~np.isfinite(vertices).all(axis=1)
    if bad.any():
        raise GrasptuneError(
            f"{path} has {int(bad.sum())} vertices with NaN or infinite coordinates"
        )

    mesh = trimesh.Trimesh(vertices=vertices, faces=mesh.faces, process=False)
    mesh.merge_vertices(merge_tex=True, merge_norm=True)
    mesh.update_faces(mesh.nondegenerate_faces(height=1e-12))
    mesh.remove_unreferenced_vertices()
    if len(mesh.faces) == 0:
        raise GrasptuneError(f"{path} has only degenerate (zero-area) triangles")

    labels = trimesh.graph.connected_component_labels(mesh.face_adjacency, len(mesh.faces))
    if labels.max() > 0:
        mesh, note = _one_body(mesh, labels, path)
        notes.append(note)

    diagonal = float(np.linalg.norm(mesh.extents))
    scale = UNIT_SCALES.get(units, 1.0)
    if units == "auto" and diagonal > MILLIMETRE_DIAGONAL_THRESHOLD:
        scale = 0.001
        notes.append(
            f"the mesh is {diagonal:.1f} units across, too large for metres: read it as "
            f"millimetres, {diagonal:.0f} mm across, and scaled by 0.001 (if it is in "
            "centimetres, give --units cm; --units m refuses it; units= in Python)"
        )
    if scale != 1.0:
        mesh.apply_scale(scale)
    if diagonal * scale > MAX_DIAGONAL:
        raise GrasptuneError(
            f"{path} has a bounding-box diagonal of {diagonal * scale:.2f} m, too large for a "
            f"hand-held object (at most {MAX_DIAGONAL:g} m); if it is in millimetres, read it "
            "with --units mm (units='mm' in Python), or scale the file to metres"
        )
    if diagonal * scale < MIN_DIAGONAL and units == "auto" and scale != 1.0:
        raise GrasptuneError(
            f"{path} is {diagonal:.2f} units across, read as millimetres (a mesh over "
            f"{MILLIMETRE_DIAGONAL_THRESHOLD:g} units across is taken to be in millimetres), "
            f"which makes it only {diagonal * scale * 1000:.2f} mm across; if it is in metres "
            f"it is too large for a hand-held object (at most {MAX_DIAGONAL:g} m)"
        )
    if diagonal * scale < MIN_DIAGONAL:
        raise GrasptuneError(
            f"{path} is only {diagonal * scale * 1000:.2f} mm across; if it is in other units "
            "than metres or millimetres, rescale it first"
        )

    if not mesh.is_winding_consistent:
        trimesh.repair.fix_winding(mesh)
        notes.append("made the triangle winding consistent")
    if not mesh.is_watertight:
        trimesh.repair.fill_holes(mesh)
        if mesh.is_watertight:
            notes.append("closed small holes in the surface")
        else:
            open_edges = len(trimesh.grouping.group_rows(mesh.edges_sorted, require_count=1))
            notes.append(
                f"the surface is not closed ({open_edges} open edges): rays that leave through "
                "a hole find no opposite contact and those grasps are dropped"
            )
    with np.errstate(invalid="ignore", divide="ignore"):  # a flat mesh has no centre of mass
        volume = float(mesh.volume)
    if volume < 0:
        mesh.invert()
        volume = -volume
        notes.append("turned the faces outward (the file's normals pointed inward)")

    centred = mesh.vertices - mesh.vertices.mean(axis=0)
    axes = np.linalg.eigh(centred.T @ centred)[1]  # principal axes of the vertices
    thickness = float(np.min(np.ptp(centred @ axes, axis=0)))
    if thickness < MIN_THICKNESS or volume < MIN_THICKNESS**3:
        raise GrasptuneError(
            f"{path} has zero volume (it is {thickness * 1000:.3f} mm thick): a grasp needs a "
            "solid object"
        )
    return ObjectModel(
        mesh=mesh,
        name=name,
        source=source or name,
        sha256=digest,
        unit_scale=scale,
        watertight=bool(mesh.is_watertight),
        notes=tuple(notes),
    )
