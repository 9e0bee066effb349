"""Planned grasps as files: a JSON document for robots and people, NumPy arrays for programs.

JSON layout (``format`` ``grasptune-grasps``, ``version`` 1; metres; quaternions x, y, z, w as
ROS orders them; 4 × 4 poses row-major, grasp-to-frame):

* ``gripper``, ``frames`` (the conventions in words), ``camera_to_base`` (or null), ``table``
  (point and normal in the camera frame, or null), ``num_candidates``, ``seconds``, ``inputs``;
* ``grasps``: best first, each with ``rank``, ``score``, ``width``, ``one_sided`` (a contact on
  a surface that faces away from its pad:
  :attr:`~grasptune.plan.planner.PlannedGrasps.one_sided`), and per frame (``camera``, and
  ``base`` with a camera pose) ``pose``, ``position``, ``quaternion``, ``pregrasp_pose``,
  ``contacts`` (the −y and +y pads').

The ``--npy`` folder holds the same arrays: ``poses_camera.npy`` (K, 4, 4) (a grasp's
``position`` is its pose's translation), ``pregrasp_camera.npy``, ``contacts_camera.npy``
(K, 2, 3), ``quaternions_camera.npy`` (K, 4), ``widths.npy`` (K,), ``one_sided.npy`` (K,),
``scores.npy`` (K,) and, with a camera pose, the ``*_base.npy`` ones. Writing them removes the
files of these names an earlier run left, so that a view without a camera pose leaves no
``*_base.npy`` of another.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from grasptune.errors import GrasptuneError
from grasptune.plan.planner import PlannedGrasps

FORMAT = "grasptune-grasps"
VERSION = 1

FRAMES = {
    "camera": "OpenCV camera frame: x right, y down, z forward (optical axis), metres",
    "base": "the robot base frame given by camera_to_base (camera-to-base pose), metres",
    "grasp": "origin at the centre of the closing region, x the approach (palm to object), "
    "y the closing axis (finger to finger), z = x cross y",
    "pregrasp": "the grasp pose moved back along its -x: the hand starts there, open, and "
    "moves in along x",
}


def quaternions_xyzw(rotations: np.ndarray) -> np.ndarray:
    """(K, 4) unit quaternions (x, y, z, w) of (K, 3, 3) rotations, w ≥ 0."""
    from scipy.spatial.transform import Rotation

    if len(rotations) == 0:
        return np.zeros((0, 4))
    quaternions = Rotation.from_matrix(rotations).as_quat()  # scalar last
    return quaternions * np.where(quaternions[:, 3:] < 0, -1.0, 1.0)


def _frame(poses: np.ndarray, pregrasp: np.ndarray, contacts: np.ndarray, k: int) -> dict:
    return {
        "pose": poses[k].tolist(),
        "position": poses[k, :3, 3].tolist(),
        "quaternion": quaternions_xyzw(poses[k : k + 1, :3, :3])[0].tolist(),
        "pregrasp_pose": pregrasp[k].tolist(),
        "contacts": contacts[k].tolist(),
    }


def planned_to_dict(planned: PlannedGrasps, inputs: dict[str, Any] | None = None) -> dict:
    """The JSON document of :mod:`grasptune.plan.output` for ``planned``."""
    frames = {"camera": (planned.poses, planned.pregrasp_poses, planned.contacts)}
    if planned.camera_to_base is not None:
        frames["base"] = (
            planned.poses_base,
            planned.pregrasp_poses_base,
            planned.contacts_base,
        )
    grasps = []
    for k in range(len(planned)):
        entry: dict[str, Any] = {
            "rank": k + 1,
            "score": float(planned.scores[k]),
            "width": float(planned.widths[k]),
            "one_sided": bool(planned.one_sided[k]),
        }
        for name, arrays in frames.items():
            entry[name] = _frame(*arrays, k)
        grasps.append(entry)
    table = None
    if planned.table is not None:
        table = {
            "point": np.asarray(planned.table.point).tolist(),
            "normal": np.asarray(planned.table.normal).tolist(),
        }
    return {
        "format": FORMAT,
        "version": VERSION,
        "gripper": planned.gripper,
        "units": "metres",
        "frames": {
            name: text for name, text in FRAMES.items() if name != "base" or "base" in frames
        },
        "camera_to_base": (
            None if planned.camera_to_base is None else planned.camera_to_base.tolist()
        ),
        "table": table,
        "num_candidates": int(planned.num_candidates),
        "seconds": {k: round(float(v), 4) for k, v in planned.seconds.items()},
        "inputs": inputs or {},
        "notes": list(planned.notes),
        "grasps": grasps,
    }


def write_planned_json(
    planned: PlannedGrasps, path: str | Path, inputs: dict[str, Any] | None = None
) -> Path:
    """Write the JSON document atomically; returns the path."""
    from grasptune.io.dataset import atomic_path

    path = Path(path)
    text = json.dumps(planned_to_dict(planned, inputs), indent=1)
    try:
        with atomic_path(path) as tmp:
            tmp.write_text(text + "\n")
    except OSError as exc:
        raise GrasptuneError(f"cannot write {path}: {exc.strerror or exc}") from None
    return path


def read_planned_json(path: str | Path) -> dict[str, np.ndarray]:
    """Arrays of a grasps JSON file: ``poses_camera`` (K, 4, 4), ``pregrasp_camera``,
    ``contacts_camera`` (K, 2, 3), ``quaternions_camera`` (K, 4), ``widths``, ``scores`` and
    the ``*_base`` ones when the file has them."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise GrasptuneError(f"cannot read {path} as a grasps JSON file: {exc}") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise GrasptuneError(f"{path} is not a grasptune grasps file (format {FORMAT!r})")
    grasps = data["grasps"]
    out = {
        "widths": np.array([g["width"] for g in grasps], dtype=float),
        "scores": np.array([g["score"] for g in grasps], dtype=float),
    }
    if not grasps or "one_sided" in grasps[0]:  # files written before it have none
        out["one_sided"] = np.array([g["one_sided"] for g in grasps], dtype=bool)
    for frame in ("camera", "base"):
        if grasps and frame not in grasps[0]:
            continue
        entries = [g[frame] for g in grasps]
        out[f"poses_{frame}"] = np.array([e["pose"] for e in entries], dtype=float).reshape(
            -1, 4, 4
        )
        out[f"pregrasp_{frame}"] = np.array(
            [e["pregrasp_pose"] for e in entries], dtype=float
        ).reshape(-1, 4, 4)
        out[f"contacts_{frame}"] = np.array([e["contacts"] for e in entries], dtype=float).reshape(
            -1, 2, 3
        )
        out[f"quaternions_{frame}"] = np.array(
            [e["quaternion"] for e in entries], dtype=float
        ).reshape(-1, 4)
    return out


#: Every file stem the ``--npy`` folder can hold.
NPY_STEMS = (
    *(
        f"{kind}_{frame}"
        for frame in ("camera", "base")
        for kind in ("poses", "pregrasp", "contacts", "quaternions")
    ),
    "widths",
    "one_sided",
    "scores",
)


def planned_arrays(planned: PlannedGrasps) -> dict[str, np.ndarray]:
    """The arrays the ``--npy`` folder holds, by file stem."""
    arrays = {
        "poses_camera": planned.poses,
        "pregrasp_camera": planned.pregrasp_poses,
        "contacts_camera": planned.contacts,
        "quaternions_camera": quaternions_xyzw(planned.poses[:, :3, :3]),
        "widths": planned.widths,
        "one_sided": planned.one_sided,
        "scores": planned.scores,
    }
    if planned.camera_to_base is not None:
        arrays.update(
            poses_base=planned.poses_base,
            pregrasp_base=planned.pregrasp_poses_base,
            contacts_base=planned.contacts_base,
            quaternions_base=quaternions_xyzw(planned.poses_base[:, :3, :3]),
        )
    return arrays


def earlier_npy(folder: str | Path) -> list[Path]:
    """The grasp arrays an earlier run left in ``folder`` (none when it does not exist)."""
    folder = Path(folder)
    return [p for p in (folder / f"{stem}.npy" for stem in NPY_STEMS) if p.exists()]


def write_planned_npy(planned: PlannedGrasps, folder: str | Path) -> list[Path]:
    """Write one ``.npy`` per array into ``folder`` (created), removing the arrays of an earlier
    run first (:data:`NPY_STEMS`); returns the files."""
    folder = Path(folder)
    written = []
    try:
        folder.mkdir(parents=True, exist_ok=True)
        for stale in earlier_npy(folder):
            stale.unlink()
        for stem, array in planned_arrays(planned).items():
            target = folder / f"{stem}.npy"
            partial = folder / f".{stem}.npy.partial"
            with open(partial, "wb") as handle:
                np.save(handle, np.asarray(array, dtype=np.float64))
            partial.replace(target)
            written.append(target)
    except OSError as exc:
        raise GrasptuneError(
            f"cannot write the arrays to {folder}: {exc.strerror or exc}"
        ) from None
    return written
