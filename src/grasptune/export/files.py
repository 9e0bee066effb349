"""Writers and readers of the exported files; every write is atomic (temporary file, then rename).

* GraspNet: one ``.npy`` holding the (N, 17) float32 ``GraspGroup`` array, as
  ``GraspGroup.save_npy`` writes it (``np.save``; graspnetAPI ``grasp.py``), so
  ``GraspGroup().from_npy(path)`` loads it. float32 is the dtype of the rows graspnetAPI's
  ``loadGrasp`` builds (``GraspGroup`` and ``Grasp`` themselves start as float64 and keep what
  they load), so positions survive to about 1e-7 relative.
* ACRONYM: one ``.h5`` with the keys of :data:`ACRONYM_KEYS` that ``acronym_tools``' ``load_grasps``
  and ``load_mesh`` read (``load_grasps`` dispatches on the ``.h5`` suffix), plus grasptune's
  extras under ``/grasptune`` (ACRONYM readers ignore them).
* PointNetGPD: one ``.npz`` of named arrays (:data:`POINTNETGPD_ARRAYS`); ``grasps`` is the (N, 12)
  array PointNetGPD's loader reads as ``ycb_grasp/<tag>/<object>.npy``
  (``np.save(f"{object}.npy", np.load(path)["grasps"])`` makes that file).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from grasptune.errors import GrasptuneError
from grasptune.export.formats import GRASPNET_ARRAY_LEN, POINTNETGPD_ROW_LEN
from grasptune.io.dataset import atomic_path

#: ACRONYM's per-grasp quality names under ``grasps/qualities/flex`` (acronym_tools
#: ``load_grasps`` reads the first; the motion names are the published dataset's keys).
ACRONYM_MOTION_KEYS = (
    "object_motion_during_closing_linear",
    "object_motion_during_closing_angular",
    "object_motion_during_shaking_linear",
    "object_motion_during_shaking_angular",
)
ACRONYM_KEYS = (
    "grasps/transforms",
    "grasps/qualities/flex/object_in_gripper",
    "object/file",
    "object/scale",
    "gripper/type",
    "gripper/configuration",
)

#: Arrays of a PointNetGPD export, name → what it holds.
POINTNETGPD_ARRAYS = {
    "grasps": "(M, 12) float64 PointNetGPD grasp rows (dex-net configuration, level, refine)",
    "points": "(M, P, 3) float32 closing-region points, PointNetGPD's local frame, metres",
    "counts": "(M,) int points each region held before resampling to P",
    "widths": "(M,) float64 width where the pads stop, metres",
    "min_friction": "(M,) float64 smallest mu at which each grasp is force-closed",
    "index": "(M,) int64 row of each grasp in the source dataset",
}


def _write_npy(tmp: Path, array: np.ndarray) -> None:
    # A file object, so that np.save does not append ".npy" to the temporary name.
    with open(tmp, "wb") as fh:
        np.save(fh, array, allow_pickle=False)


def write_graspnet(path: str | Path, rows: np.ndarray) -> None:
    """Write GraspNet rows (N, 17) as graspnetAPI's float32 ``.npy``, atomically."""
    rows = np.asarray(rows)
    if rows.ndim != 2 or rows.shape[1] != GRASPNET_ARRAY_LEN:
        raise ValueError(f"GraspNet rows must have shape (N, 17), got {rows.shape}")
    with atomic_path(path) as tmp:
        _write_npy(tmp, rows.astype(np.float32))


def read_graspnet(path: str | Path) -> np.ndarray:
    """The (N, 17) float32 array of a GraspNet ``.npy`` (as ``GraspGroup.from_npy`` loads it)."""
    try:
        rows = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise GrasptuneError(f"cannot read {path} as a GraspNet .npy: {exc}") from None
    if rows.ndim != 2 or rows.shape[1] != GRASPNET_ARRAY_LEN:
        raise GrasptuneError(f"{path} holds shape {rows.shape}, not GraspNet's (N, 17)")
    return rows


def write_acronym(
    path: str | Path,
    transforms: np.ndarray,
    *,
    qualities: dict[str, dict[str, np.ndarray]],
    quality_attrs: dict[str, dict[str, Any]],
    obj: dict[str, Any],
    gripper_type: str,
    gripper_configuration: np.ndarray,
    extras: dict[str, np.ndarray],
    extra_attrs: dict[str, Any],
) -> None:
    """Write an ACRONYM grasp file, atomically.

    Args:
        transforms: (N, 4, 4) float64 ACRONYM gripper poses, metres, object frame.
        qualities: method → name → (N,) array, written as ``grasps/qualities/<method>/<name>``.
        quality_attrs: method → attributes of that group (what produced the numbers).
        obj: ``object/<key>`` datasets: ``file`` (str), ``scale`` and the known mass properties.
        gripper_type: ``gripper/type`` (a string).
        gripper_configuration: ``gripper/configuration`` (float array).
        extras: ``grasptune/<name>`` arrays (per-grasp widths and the like).
        extra_attrs: attributes of ``/grasptune`` (JSON for dicts and lists).
    """
    import h5py

    transforms = np.asarray(transforms, dtype=np.float64)
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        f.create_dataset("grasps/transforms", data=transforms)
        for method, arrays in qualities.items():
            group = f.require_group(f"grasps/qualities/{method}")
            for name, values in arrays.items():
                group.create_dataset(name, data=values)
            for key, value in quality_attrs.get(method, {}).items():
                group.attrs[key] = value
        for key, value in obj.items():
            f.create_dataset(f"object/{key}", data=value)
        f.create_dataset("gripper/type", data=gripper_type)
        f.create_dataset("gripper/configuration", data=np.asarray(gripper_configuration, float))
        g = f.create_group("grasptune")
        for name, values in extras.items():
            g.create_dataset(name, data=values)
        for key, value in extra_attrs.items():
            g.attrs[key] = json.dumps(value) if isinstance(value, dict | list) else value


def _decode(value):
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, np.ndarray) and value.shape == ():
        return value.item()
    return value


def read_acronym(path: str | Path) -> dict[str, Any]:
    """An ACRONYM grasp file as a dict: ``transforms``, ``qualities`` (method → name → array),
    ``object`` (key → value), ``gripper`` (``type``, ``configuration``), ``grasptune`` (name →
    array) and ``grasptune_attrs``. Strings come back as ``str``."""
    import h5py

    try:
        f = h5py.File(path, "r")
    except OSError:
        raise GrasptuneError(f"cannot read {path} as an ACRONYM .h5 file") from None
    with f:
        missing = [k for k in ACRONYM_KEYS if k not in f]
        if missing:
            raise GrasptuneError(f"{path} is not an ACRONYM grasp file: missing {missing}")
        qualities = {
            method: {name: group[name][()] for name in group}
            for method, group in f["grasps/qualities"].items()
        }
        return {
            "transforms": f["grasps/transforms"][()],
            "qualities": qualities,
            "object": {k: _decode(v[()]) for k, v in f["object"].items()},
            "gripper": {k: _decode(v[()]) for k, v in f["gripper"].items()},
            "grasptune": {k: v[()] for k, v in f["grasptune"].items()} if "grasptune" in f else {},
            "grasptune_attrs": dict(f["grasptune"].attrs) if "grasptune" in f else {},
        }


def write_pointnetgpd(path: str | Path, arrays: dict[str, np.ndarray]) -> None:
    """Write a PointNetGPD export (named arrays, at least :data:`POINTNETGPD_ARRAYS`) atomically."""
    missing = [k for k in POINTNETGPD_ARRAYS if k not in arrays]
    if missing:
        raise ValueError(f"PointNetGPD export lacks {missing}")
    rows = np.asarray(arrays["grasps"])
    if rows.ndim != 2 or rows.shape[1] != POINTNETGPD_ROW_LEN:
        raise ValueError(f"PointNetGPD rows must have shape (M, 12), got {rows.shape}")
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez_compressed(fh, **arrays)


def read_pointnetgpd(path: str | Path) -> dict[str, np.ndarray]:
    """The named arrays of a PointNetGPD ``.npz`` export (no pickled objects are loaded)."""
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError) as exc:
        raise GrasptuneError(f"cannot read {path} as a PointNetGPD .npz: {exc}") from None
    missing = [k for k in POINTNETGPD_ARRAYS if k not in arrays]
    if missing:
        raise GrasptuneError(f"{path} is not a grasptune PointNetGPD export: missing {missing}")
    return arrays
