"""A single-object URDF as an object input: its mesh (scaled and placed), and its mass.

Object sets made for grasping research (pybullet's ``random_urdfs``, many simulation asset
libraries) ship each object as a URDF naming a mesh file, its scale and the object's mass. The
object's mesh is the link's collision geometry (else its visual geometry): the mesh file, relative
to the URDF, scaled by the ``scale`` attribute and moved by the geometry's ``<origin xyz rpy>``
into the link frame, which becomes the object frame. The mass is the link's
``<inertial><mass value>``, kg.
"""

from __future__ import annotations

import xml.etree.ElementTree as ElementTree
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from grasptune.errors import GrasptuneError


@dataclass(frozen=True)
class UrdfObject:
    """What a URDF says of its object.

    Attributes:
        mesh_path: the mesh file it names.
        scale: (3,) scale factors of the mesh's axes.
        origin: (4, 4) pose of the mesh in the link (object) frame, metres.
        mass: kg, or None when the URDF gives none.
    """

    mesh_path: Path
    scale: np.ndarray
    origin: np.ndarray
    mass: float | None


def _numbers(text: str | None, count: int, default: list[float], where: str) -> np.ndarray:
    if text is None:
        return np.array(default, dtype=float)
    try:
        values = np.array([float(v) for v in text.split()], dtype=float)
    except ValueError:
        values = np.zeros(0)
    if values.shape != (count,) or not np.isfinite(values).all():
        raise GrasptuneError(f"{where} must be {count} numbers, got {text!r}")
    return values


def _origin(element, where: str) -> np.ndarray:
    """The (4, 4) pose of an ``<origin xyz rpy>`` (identity without one); rpy is fixed-axis
    roll-pitch-yaw as URDF defines it (R = Rz(yaw) Ry(pitch) Rx(roll))."""
    from scipy.spatial.transform import Rotation

    pose = np.eye(4)
    if element is None:
        return pose
    pose[:3, 3] = _numbers(element.get("xyz"), 3, [0, 0, 0], f"{where}: origin xyz")
    rpy = _numbers(element.get("rpy"), 3, [0, 0, 0], f"{where}: origin rpy")
    pose[:3, :3] = Rotation.from_euler("xyz", rpy).as_matrix()
    return pose


def read_urdf(path: str | Path) -> UrdfObject:
    """The object of a one-link URDF.

    Raises:
        GrasptuneError: on a file that is not URDF XML, a robot with several links holding
            meshes, no mesh geometry, a mesh among several geometries of the link's collision
            (or, without one, visual) shape, a ``package://`` or missing mesh file, or a bad
            mass or scale.
    """
    path = Path(path)
    try:
        root = ElementTree.parse(path).getroot()
    except (OSError, ElementTree.ParseError) as exc:
        raise GrasptuneError(f"cannot read {path} as a URDF: {exc}") from None
    if root.tag != "robot":
        raise GrasptuneError(f"{path} is not a URDF (its root element is <{root.tag}>)")
    links = [link for link in root.findall("link") if link.find(".//geometry/mesh") is not None]
    if not links:
        raise GrasptuneError(f"{path} has no link with a mesh geometry")
    if len(links) > 1:
        names = ", ".join(link.get("name", "?") for link in links)
        raise GrasptuneError(
            f"{path} has {len(links)} links with meshes ({names}); an object is one rigid body"
        )
    link = links[0]
    shape = None
    for kind in ("collision", "visual"):
        elements = link.findall(kind)
        meshes = [
            (e, e.find("geometry/mesh")) for e in elements if e.find("geometry/mesh") is not None
        ]
        if meshes and len(elements) > 1:  # a part left out would be silent garbage
            raise GrasptuneError(
                f"{path}: the link's <{kind}> has {len(elements)} geometries; grasptune reads an "
                "object as one mesh: join them into one mesh file"
            )
        if meshes:
            shape = meshes[0]
            break
    element, mesh = shape
    filename = mesh.get("filename")
    where = f"{path}: <{element.tag}> mesh"
    if not filename:
        raise GrasptuneError(f"{where} has no filename")
    if "://" in filename:
        if not filename.startswith("file://"):
            raise GrasptuneError(
                f"{where} {filename!r} is a package URI; give a path relative to the URDF"
            )
        filename = filename.removeprefix("file://")
    mesh_path = Path(filename) if Path(filename).is_absolute() else path.parent / filename
    if not mesh_path.is_file():
        raise GrasptuneError(f"{where} {mesh_path} does not exist")
    scale = _numbers(mesh.get("scale"), 3, [1, 1, 1], f"{where} scale")
    if not (scale > 0).all():
        raise GrasptuneError(f"{where} scale must be positive, got {scale.tolist()}")
    mass = None
    mass_element = link.find("inertial/mass")
    if mass_element is not None:
        try:
            mass = float(mass_element.get("value", ""))
        except ValueError:
            mass = float("nan")
        if not (np.isfinite(mass) and mass > 0):
            raise GrasptuneError(
                f"{path}: the link's mass must be a positive number of kg, "
                f"got {mass_element.get('value')!r}"
            )
    return UrdfObject(mesh_path, scale, _origin(element.find("origin"), where), mass)
