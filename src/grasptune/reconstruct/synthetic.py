"""Synthetic RGB-D captures of a mesh on a table: every view of a capture plan rendered
(:class:`grasptune.sensing.render.Renderer`) and written as a capture folder.

The object is placed in the capture plan's world frame: its bounding-box centre on the plan's
target, resting on a horizontal table at the object's lowest point.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from grasptune import defaults
from grasptune.errors import GrasptuneError
from grasptune.reconstruct.capture import write_capture_json, write_image
from grasptune.reconstruct.plan import CapturePlan
from grasptune.sensing.render import Renderer, place_on_table
from grasptune.sensing.sensor import DEPTH_UNIT, SensorModel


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
