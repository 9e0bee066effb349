"""Simulated views of an object on a table: the scene and a random camera above it, as the
evaluation's trials and the training's table views use them.

World frame: metres, z up, the table top the plane z = 0, the object posed in the world resting
on it. Camera frame: OpenCV (x right, y down, z forward), :mod:`grasptune.sensing.camera`.

:func:`view_camera` gives a look-at pose 0.45–0.7 m from the target, 35–65° above the table, at a
random azimuth: the range of a robot's head camera or a wrist camera held over the table, all
beyond the D435's minimum range (0.18 m) and where its noise is 1–2 mm.
"""

from __future__ import annotations

import numpy as np

from grasptune.errors import GrasptuneError
from grasptune.geometry.plane import Plane
from grasptune.sensing.camera import look_at
from grasptune.sensing.render import TableScene

#: Camera distance to the target, metres: a head camera over a table or a wrist camera above it.
VIEW_DISTANCE = (0.45, 0.7)

#: Camera elevation above the table plane, degrees.
VIEW_ELEVATION_DEG = (35.0, 65.0)

#: A posed object may dip this far below the table (mesh noise), metres; more is refused.
TABLE_PENETRATION_TOLERANCE = 0.002


def table_scene(
    vertices: np.ndarray, faces: np.ndarray, object_to_world: np.ndarray | None = None
) -> TableScene:
    """A :class:`TableScene` for an object posed in the world on the table z = 0.

    Args:
        vertices: (V, 3) float, metres, the object's own frame.
        faces: (F, 3) int triangles.
        object_to_world: (4, 4) the object's pose (e.g. a stable pose resting on z = 0);
            identity when the vertices are already in the world.

    Raises:
        GrasptuneError: when the posed object dips more than 2 mm below the table.
    """
    pose = np.eye(4) if object_to_world is None else np.asarray(object_to_world, dtype=float)
    vertices = np.asarray(vertices, dtype=float) @ pose[:3, :3].T + pose[:3, 3]
    lowest = float(vertices[:, 2].min())
    if lowest < -TABLE_PENETRATION_TOLERANCE:
        raise GrasptuneError(
            f"the posed object reaches {lowest * 1000:.1f} mm below the table (z = 0); "
            "pose it resting on the table (lowest point at z = 0)"
        )
    table = Plane(np.zeros(3), np.array([0.0, 0.0, 1.0]))
    return TableScene(vertices, np.asarray(faces, dtype=np.int64), pose, table)


def view_camera(
    target: np.ndarray,
    rng: np.random.Generator,
    distance: tuple[float, float] = VIEW_DISTANCE,
    elevation_deg: tuple[float, float] = VIEW_ELEVATION_DEG,
) -> np.ndarray:
    """A random camera pose looking at ``target`` from above the table.

    Distance and elevation are uniform in their ranges, the azimuth uniform in [0, 2π); the
    image's "up" is towards +z (:func:`grasptune.sensing.camera.look_at`).

    Args:
        target: (3,) the point on the optical axis, metres, world frame.
        rng: draws distance, elevation and azimuth.
        distance: (min, max) camera-to-target distance, metres.
        elevation_deg: (min, max) elevation above the table plane, degrees, in [0, 90).

    Returns:
        (4, 4) float64 ``camera_to_world``, OpenCV camera frame.
    """
    lo, hi = elevation_deg
    if not (0.0 <= lo <= hi < 90.0):
        raise GrasptuneError(f"camera elevation must be in [0, 90) degrees, got {lo:g}, {hi:g}")
    if not (0.0 < distance[0] <= distance[1]):
        raise GrasptuneError(f"camera distance must be positive, got {distance}")
    d = rng.uniform(*distance)
    elevation = np.deg2rad(rng.uniform(lo, hi))
    azimuth = rng.uniform(0.0, 2.0 * np.pi)
    direction = np.array(
        [
            np.cos(elevation) * np.cos(azimuth),
            np.cos(elevation) * np.sin(azimuth),
            np.sin(elevation),
        ]
    )
    target = np.asarray(target, dtype=float).reshape(3)
    return look_at(target + d * direction, target)[0]
