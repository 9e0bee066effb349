"""Write ``examples/view/``: one D435-like depth view of the bundled mustard bottle lying on a
table, as a robot's camera gives it (16-bit depth PNG in millimetres, colour PNG, intrinsics
JSON, camera-to-base pose JSON with the table at the base's z = 0).

    .venv/bin/python examples/make_view.py
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def main() -> None:
    from grasptune.io.mesh import load_object
    from grasptune.reconstruct.capture import write_image
    from grasptune.sensing.camera import D435_COLOUR_640, look_at
    from grasptune.sensing.render import Renderer
    from grasptune.sensing.sensor import DEPTH_UNIT, get_sensor
    from grasptune.sensing.views import table_scene
    from grasptune.sim.tabletop import sample_resting_pose

    mesh = load_object(HERE / "006_mustard_bottle.obj").mesh
    rng = np.random.default_rng(2)
    pose = sample_resting_pose(mesh, rng)
    posed = mesh.vertices @ pose[:3, :3].T + pose[:3, 3]
    centre = (posed.min(axis=0) + posed.max(axis=0)) / 2
    pose[:2, 3] += np.array([0.40, 0.05]) - centre[:2]  # 40 cm in front of the robot base
    scene = table_scene(mesh.vertices, mesh.faces, pose)
    target = scene.vertices.mean(axis=0)
    eye = np.array([0.05, 0.05, 0.55])  # a camera above and behind, looking down at 60°
    camera_to_base = look_at(eye[None], target)[0]
    view = Renderer(scene).render(D435_COLOUR_640, camera_to_base, get_sensor("d435"), rng)
    out = HERE / "view"
    out.mkdir(exist_ok=True)
    write_image(out / "depth.png", view.depth)
    write_image(out / "color.png", view.color)
    intrinsics = {**D435_COLOUR_640.to_dict(), "depth_scale": DEPTH_UNIT}
    (out / "camera.json").write_text(json.dumps(intrinsics, indent=1) + "\n")
    (out / "camera_pose.json").write_text(
        json.dumps({"camera_to_base": np.round(camera_to_base, 9).tolist()}, indent=1) + "\n"
    )
    (out / "object_pose.json").write_text(
        json.dumps({"object_to_base": np.round(pose, 9).tolist()}, indent=1) + "\n"
    )


if __name__ == "__main__":
    main()
