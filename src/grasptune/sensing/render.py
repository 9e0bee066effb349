"""A depth camera rendering a mesh on a table, as a posed camera with a noisy sensor sees it.

The object stands on a horizontal table (a 2 m square through a given plane point). Each view
casts one ray per pixel with Open3D's ``RaycastingScene`` (CPU, Embree): the first hit gives the
true depth and the surface normal; a second ray from each hit towards the stereo camera's second
imager finds the occlusion shadow. :func:`grasptune.sensing.sensor.corrupt_depth` turns this
into the camera's depth image. Colour is Lambertian shading under a light at the camera (object
in a flat orange, the table a 5 cm grey checkerboard) with 8-bit noise.

Used by reconstruction (synthetic captures), the evaluation and the training's table views.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from grasptune.extras import require
from grasptune.geometry.plane import Plane
from grasptune.sensing.camera import Intrinsics, pixel_rays
from grasptune.sensing.sensor import SensorModel, corrupt_depth

#: Half the side of the square table, metres.
TABLE_HALF_SIZE = 1.0

#: Shadow rays start this far (metres) from the hit point so as not to hit the same face.
SHADOW_RAY_OFFSET = 2e-4

OBJECT_ALBEDO = np.array([0.85, 0.5, 0.2])
TABLE_ALBEDO = (np.array([0.55, 0.55, 0.55]), np.array([0.35, 0.35, 0.38]))
CHECKER_SIZE = 0.05

_PURPOSE = "depth rendering (render-capture, evaluate, the table views of train and finetune)"
# Checked on import as well as on use: a caller that skips a view on a GrasptuneError (nothing
# in view) must still stop at a missing Open3D rather than train without its table views.
require("open3d", _PURPOSE)


@dataclass(frozen=True)
class TableScene:
    """An object standing on a table, world frame (z up).

    Attributes:
        vertices: (V, 3) float64 object vertices, metres, world frame.
        faces: (F, 3) int64 triangles.
        object_to_world: (4, 4) the placement of the mesh's own frame in the world.
        table: the table plane (through the object's lowest point, normal +z).
    """

    vertices: np.ndarray
    faces: np.ndarray
    object_to_world: np.ndarray
    table: Plane


@dataclass(frozen=True)
class RenderedView:
    """One synthetic frame.

    Attributes:
        depth: (H, W) uint16, millimetres along the optical axis, 0 where invalid.
        color: (H, W, 3) uint8 RGB.
        true_depth: (H, W) float32, noise-free depth, metres, inf where nothing is hit.
    """

    depth: np.ndarray
    color: np.ndarray
    true_depth: np.ndarray


def place_on_table(vertices: np.ndarray, faces: np.ndarray, target: np.ndarray) -> TableScene:
    """Stand a mesh on a table with its bounding-box centre at ``target``.

    Args:
        vertices: (V, 3) float, metres, the mesh's own frame (z is up).
        faces: (F, 3) int triangles.
        target: (3,) float, metres, world frame.
    """
    vertices = np.asarray(vertices, dtype=float)
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    shift = np.asarray(target, dtype=float) - (lo + hi) / 2
    object_to_world = np.eye(4)
    object_to_world[:3, 3] = shift
    table = Plane(
        np.array(
            [shift[0] + (lo[0] + hi[0]) / 2, shift[1] + (lo[1] + hi[1]) / 2, lo[2] + shift[2]]
        ),
        np.array([0.0, 0.0, 1.0]),
    )
    return TableScene(vertices + shift, np.asarray(faces, dtype=np.int64), object_to_world, table)


class Renderer:
    """Ray casting of one :class:`TableScene` (object is geometry 0, table geometry 1)."""

    def __init__(self, scene: TableScene):
        o3d = require("open3d", _PURPOSE)

        self.scene = scene
        self._o3d = o3d
        self._rays = o3d.t.geometry.RaycastingScene()
        self._rays.add_triangles(
            o3d.core.Tensor(scene.vertices.astype(np.float32)),
            o3d.core.Tensor(scene.faces.astype(np.uint32)),
        )
        c, h = scene.table.point, TABLE_HALF_SIZE
        quad = np.array(
            [
                [c[0] - h, c[1] - h, c[2]],
                [c[0] + h, c[1] - h, c[2]],
                [c[0] + h, c[1] + h, c[2]],
                [c[0] - h, c[1] + h, c[2]],
            ],
            dtype=np.float32,
        )
        self._rays.add_triangles(
            o3d.core.Tensor(quad), o3d.core.Tensor(np.array([[0, 1, 2], [0, 2, 3]], np.uint32))
        )

    def render(
        self,
        intrinsics: Intrinsics,
        camera_to_world: np.ndarray,
        sensor: SensorModel,
        rng: np.random.Generator,
    ) -> RenderedView:
        """Render one view.

        Args:
            intrinsics: the camera.
            camera_to_world: (4, 4) pose, OpenCV camera frame, metres, world frame.
            sensor: the depth noise model.
            rng: randomness of the noise.
        """
        o3d = self._o3d
        rotation, eye = camera_to_world[:3, :3], camera_to_world[:3, 3]
        camera_rays = pixel_rays(intrinsics).astype(np.float32)  # (H, W, 3), unit camera z
        directions = camera_rays @ rotation.T.astype(np.float32)  # (H, W, 3) world
        shape = directions.shape[:2]
        rays = np.empty((*shape, 6), dtype=np.float32)
        rays[..., :3], rays[..., 3:] = eye, directions
        hit = self._rays.cast_rays(o3d.core.Tensor(rays.reshape(-1, 6)))
        depth = hit["t_hit"].numpy().reshape(shape)  # z-depth, since the camera z is unit
        geometry = hit["geometry_ids"].numpy().reshape(shape)
        normals = hit["primitive_normals"].numpy().reshape(*shape, 3)
        found = np.isfinite(depth)
        inverse_length = 1.0 / np.sqrt(np.einsum("hwi,hwi->hw", camera_rays, camera_rays))
        cos_incidence = np.abs(np.einsum("hwi,hwi->hw", normals, directions)) * inverse_length
        points = eye.astype(np.float32) + depth[..., None] * directions  # (H, W, 3) world

        visible = found.copy()
        if sensor.baseline > 0 and found.any():
            second = eye + sensor.baseline * rotation[:, 0]  # the second imager's centre
            start = points[found]
            unit_towards = second - start
            unit_towards /= np.linalg.norm(unit_towards, axis=1, keepdims=True)
            start = start + SHADOW_RAY_OFFSET * unit_towards
            # Unnormalised directions: the imager is at t = 1 on every ray.
            shadow = np.concatenate([start, second - start], axis=1).astype(np.float32)
            blocked = self._rays.test_occlusions(
                o3d.core.Tensor(shadow), tnear=0.0, tfar=1.0
            ).numpy()
            visible[found] = ~blocked.astype(bool)

        measured = corrupt_depth(
            np.where(found, depth, np.inf), cos_incidence, visible, sensor, rng
        )
        color = self._shade(points, geometry, cos_incidence, found, rng)
        return RenderedView(measured, color, np.where(found, depth, np.inf).astype(np.float32))

    def _shade(self, points, geometry, cos_incidence, found, rng) -> np.ndarray:
        safe = np.where(found[..., None], points, 0.0)
        checker = np.floor(safe[..., 0] / CHECKER_SIZE) + np.floor(safe[..., 1] / CHECKER_SIZE)
        dark = (checker.astype(np.int64) % 2).astype(bool)
        albedo = np.where(dark[..., None], TABLE_ALBEDO[1], TABLE_ALBEDO[0])
        albedo = np.where((geometry == 0)[..., None], OBJECT_ALBEDO, albedo)
        light = 0.2 + 0.8 * cos_incidence
        rgb = np.where(found[..., None], albedo * light[..., None], 0.0) * 255.0
        rgb += rng.normal(0.0, 2.0, rgb.shape)
        return np.clip(np.rint(rgb), 0, 255).astype(np.uint8)
