"""The Python API: grasps for a mesh, datasets and models from files, and a planner for views.

Everything here is also reachable from the package itself (``grasptune.generate_grasps`` and
so on), imported on first use so that ``import grasptune`` stays cheap. Units are metres and
radians; grasp frames follow ``DESIGN.md`` (origin at the closing region's centre, x the
approach, y the closing axis).

Example::

    import grasptune
    import trimesh

    made = grasptune.generate_grasps(trimesh.creation.box((0.05, 0.06, 0.08)), num_grasps=200)
    made.grasps.poses          # (N, 4, 4) grasp-to-object poses
    made.regions.points        # (N, P, 3) closing-region points in each grasp frame
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from grasptune import defaults
from grasptune.errors import GrasptuneError


def generate_grasps(
    mesh: Any,
    gripper: str = defaults.GRIPPER,
    num_grasps: int = defaults.NUM_GRASPS,
    seed: int = defaults.SEED,
    *,
    units: str = defaults.MESH_UNITS,
    progress=None,
    **options: Any,
):
    """Grasps of one object with their closing regions, in memory (``grasptune generate``
    without the file).

    Args:
        mesh: a ``trimesh.Trimesh`` or a mesh file path (OBJ, PLY, STL, OFF, GLB).
        gripper: a built-in gripper name or a YAML spec path.
        num_grasps: distinct grasps to keep.
        seed: random seed (the same seed gives the same grasps).
        units: ``"m"``, ``"mm"`` or ``"auto"`` (millimetres detected by size).
        progress: called with (grasps found, grasps wanted).
        **options: any other field of :class:`grasptune.pipeline.GenerateConfig` (``method``,
            ``spacing``, ``region_points``, ``max_friction``, ...).

    Returns:
        :class:`grasptune.pipeline.GeneratedGrasps`: ``grasps`` (poses, widths, contacts,
        normals, min_friction; object frame), ``regions`` (points (N, P, 3) in each grasp
        frame, counts), ``object``, ``gripper``, ``funnel``.
    """
    from grasptune.io.mesh import load_object, object_from_mesh
    from grasptune.pipeline import GenerateConfig, sample_grasps

    unknown = set(options) - set(GenerateConfig.__dataclass_fields__)
    if unknown:
        raise GrasptuneError(f"generate_grasps got unknown options: {', '.join(sorted(unknown))}")
    config = GenerateConfig(
        gripper=str(gripper), num_grasps=num_grasps, seed=seed, units=units, **options
    )
    if progress is not None and not callable(progress):
        raise GrasptuneError(f"progress must be a function or None, got {progress!r}")
    if isinstance(mesh, str | Path):
        obj = load_object(mesh, units=units)
    else:
        name = (getattr(mesh, "metadata", None) or {}).get("name") or "object"
        obj = object_from_mesh(mesh, units=units, name=str(name))
    return sample_grasps(obj, config, progress)


@dataclass(frozen=True)
class Dataset:
    """A grasptune dataset file's content.

    Attributes:
        path: the file.
        mesh: the object's ``trimesh.Trimesh`` (metres, object frame; ``metadata["mass"]``
            when recorded).
        gripper: the :class:`~grasptune.gripper.GripperSpec` it was made for.
        grasps: poses (N, 4, 4), widths (N,), contacts (N, 2, 3), normals, min_friction.
        regions: closing regions: points (N, P, 3) in each grasp frame, counts (N,), ...
        scores: the static label arrays (N,) by name: every array under
            ``/scores/force_closure`` (``min_friction``, ``pointnetgpd``, ``graspnet_score``)
            and ``/scores/asymmetry`` (``asymmetry_weight``, ``finger_travel``); simulation
            results are read by :meth:`simulation`.
        mass: the object's mass, kg, or None.
        simulations: names of the simulation results it holds (newest last).
    """

    path: Path
    mesh: Any
    gripper: Any
    grasps: Any
    regions: Any
    scores: dict[str, np.ndarray]
    mass: float | None
    simulations: list[str]

    def __len__(self) -> int:
        return len(self.grasps.poses)

    def simulation(self, name: str | None = None) -> dict[str, Any]:
        """One simulation result's arrays and attributes (the newest by default)."""
        from grasptune.io.dataset import read_sim

        return read_sim(self.path, name)


def load_dataset(path: str | Path) -> Dataset:
    """Read a dataset written by ``grasptune generate`` (checked: layout, checksums, finite)."""
    from grasptune.io.dataset import (
        object_mass,
        read_grasps,
        read_gripper,
        read_mesh,
        sim_groups,
        verify,
    )

    if not isinstance(path, str | os.PathLike):
        raise GrasptuneError(f"load_dataset takes a file path, got {path!r}")
    path = Path(path)
    verify(path)
    grasps, regions = read_grasps(path)
    return Dataset(
        path=path,
        mesh=read_mesh(path),
        gripper=read_gripper(path),
        grasps=grasps,
        regions=regions,
        scores=_static_scores(path),
        mass=object_mass(path),
        simulations=sim_groups(path),
    )


def _static_scores(path: Path) -> dict[str, np.ndarray]:
    """The arrays under ``/scores/force_closure`` and ``/scores/asymmetry`` (see
    :class:`Dataset`), the asymmetry weight as ``asymmetry_weight``."""
    from grasptune.geometry.force_closure import graspnet_score
    from grasptune.io.dataset import open_dataset

    scores: dict[str, np.ndarray] = {}
    with open_dataset(path) as f:
        for group, rename in (("force_closure", {}), ("asymmetry", {"weight": "asymmetry_weight"})):
            for key, item in f[f"scores/{group}"].items():
                if hasattr(item, "shape"):
                    scores[rename.get(key, key)] = item[()]
    if "graspnet" in scores:  # files written before the unlabelled score was -1 hold 0 there
        scores["graspnet_score"] = graspnet_score(scores["graspnet"])
    return scores


def load_model(path: str | Path | None = None):
    """A model file written by ``train`` or ``finetune`` (None: the shipped base model).

    Returns:
        :class:`grasptune.learn.model.LoadedModel`: ``model`` (the network, eval mode),
        ``meta`` (its configuration, training record), ``path``.
    """
    from grasptune.learn.model import load_default_or

    return load_default_or(path)


def read_view(
    depth: str | Path,
    intrinsics: str | Path,
    camera_pose: str | Path | None = None,
    *,
    rectified: bool = False,
) -> dict[str, Any]:
    """One camera view from files, as keyword arguments of :meth:`GraspPlanner.plan`.

    Args:
        depth: a 16-bit depth PNG (counts of the intrinsics' ``depth_scale``) or a ``.npy``.
        intrinsics: a JSON (fx, fy, cx, cy, width, height, depth_scale) or a ROS CameraInfo
            YAML.
        camera_pose: a camera-to-base pose JSON (4 × 4, or position + quaternion x, y, z, w).
        rectified: the depth image is a ROS ``image_rect`` one: the camera is the CameraInfo's
            projection matrix ``P`` (:func:`grasptune.plan.files.read_intrinsics`).

    Returns:
        ``{"depth": (H, W) metres, "intrinsics": Intrinsics, "camera_pose": (4, 4) or None}``.
    """
    from grasptune.plan.files import read_depth, read_intrinsics, read_pose

    camera, scale = read_intrinsics(intrinsics, rectified)
    return {
        "depth": read_depth(depth, camera, scale),
        "intrinsics": camera,
        "camera_pose": None if camera_pose is None else read_pose(camera_pose),
    }
