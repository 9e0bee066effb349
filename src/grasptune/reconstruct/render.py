"""Synthetic RGB-D captures of a mesh on a table, as a posed camera with a noisy sensor sees them.

The object is placed in the capture plan's world frame: its bounding-box centre on the plan's
target, resting on a horizontal table (a 2 m square at the object's lowest point). Each view
casts one ray per pixel with Open3D's ``RaycastingScene`` (CPU, Embree): the first hit gives the
true depth and the surface normal; a second ray from each hit towards the stereo camera's second
imager finds the occlusion shadow. :func:`grasptune.reconstruct.sensor.corrupt_depth` turns this
into the camera's depth image. Colour is Lambertian shading under a light at the camera (object
in a flat orange, the table a 5 cm grey checkerboard) with 8-bit noise.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from grasptune import defaults
from grasptune.errors import GrasptuneError
from grasptune.extras import require
from grasptune.reconstruct.camera import Intrinsics, pixel_rays
from grasptune.reconstruct.capture import Plane, write_capture_json, write_image
from grasptune.reconstruct.plan import CapturePlan
from grasptune.reconstruct.sensor import DEPTH_UNIT, SensorModel, corrupt_depth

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


def render_capture(
    vertices: np.ndarray,
    faces: np.ndarray,
    plan: CapturePlan,
    sensor: SensorModel,
    out: str | Path,
    rng: np.random.Generator,
    *,
    scene_info: dict | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Path:
    """Render every planned view of a mesh and write a capture folder (``capture.json``).

    Args:
        vertices: (V, 3) float, metres, the mesh's own frame (z up, as it stands on a table).
        faces: (F, 3) int triangles.
        plan: the camera poses.
        sensor: the depth noise model.
        out: capture folder to create (must be empty or absent).
        rng: randomness of the sensor noise.
        scene_info: extra facts recorded under ``scene`` (source mesh, seed).
        progress: called with (views done, views).

    Returns:
        The path of ``capture.json``.
    """
    out = Path(out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise GrasptuneError(
            f"{out} exists and is not an empty folder; choose a new capture folder"
        )
    scene = place_on_table(vertices, faces, plan.target)
    renderer = Renderer(scene)
    depth_files, color_files = [], []
    empty = 0
    try:
        out.mkdir(parents=True, exist_ok=True)
        for i, pose in enumerate(plan.camera_to_world):
            view = renderer.render(plan.intrinsics, pose, sensor, rng)
            empty += int(not view.depth.any())
            depth_files.append(f"depth/{i:06d}.png")
            color_files.append(f"color/{i:06d}.png")
            write_image(out / depth_files[-1], view.depth)
            write_image(out / color_files[-1], view.color)
            if progress is not None:
                progress(i + 1, len(plan))
    except OSError as exc:
        raise GrasptuneError(f"cannot write the capture to {out}: {exc.strerror or exc}") from None
    info = {
        **(scene_info or {}),
        "synthetic": True,
        "object_to_world": scene.object_to_world.tolist(),
        "sensor": sensor.to_dict(),
        "distance": plan.distance,
        "distance_rule": plan.distance_rule,
        "views_without_depth": empty,
    }
    return write_capture_json(
        out,
        plan.intrinsics,
        plan.camera_to_world,
        depth_files,
        color_files,
        depth_unit=DEPTH_UNIT,
        table=scene.table,
        target=plan.target,
        scene=info,
    )


def render_capture_file(
    object_path: str | Path,
    plan_path: str | Path,
    out: str | Path,
    sensor: SensorModel,
    seed: int = defaults.SEED,
    units: str = defaults.MESH_UNITS,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[Path, tuple[str, ...]]:
    """Load a mesh (checked as for ``generate``) and a plan, render the capture folder.

    Returns the path of ``capture.json`` and the mesh loader's notes.
    """
    from grasptune.io.mesh import load_object
    from grasptune.reconstruct.plan import load_plan

    plan = load_plan(plan_path)
    obj = load_object(object_path, units=units)
    info = {"source": obj.source, "sha256": obj.sha256, "unit_scale": obj.unit_scale, "seed": seed}
    path = render_capture(
        obj.mesh.vertices,
        obj.mesh.faces,
        plan,
        sensor,
        out,
        np.random.default_rng(seed),
        scene_info=info,
        progress=progress,
    )
    return path, obj.notes
