"""The capture folder: posed colour and depth images, read, checked and written.

**grasptune layout** (``capture.json`` in the folder; every length in metres)::

    captures/
      capture.json
      color/000000.png     8-bit RGB (optional per frame)
      depth/000000.png     16-bit single-channel PNG, depth along the optical axis, 0 = invalid

    capture.json = {
      "format": "grasptune-capture", "version": 1,
      "units": "m",                                        # only metres
      "camera_convention": "opencv",   # x right, y down, z forward; or "opengl" (y up, z back)
      "depth_unit": 0.001,                                 # metres per PNG count (required)
      "intrinsics": {"width", "height", "fx", "fy", "cx", "cy"},   # pixels, depth aligned
      "frames": [{"depth": "depth/000000.png", "color": "color/000000.png",
                  "camera_to_world": 4x4 rows}],
      "table": {"point": [x, y, z], "normal": [nx, ny, nz]},       # optional; else RANSAC
      "target": [x, y, z],                                         # optional look-at point
      "scene": {...}                      # optional: how a synthetic capture was made
    }

**NeRF layout** (``transforms.json``, as instant-ngp and nerfstudio write it): ``fl_x``, ``fl_y``
(or ``camera_angle_x``), ``cx``, ``cy``, ``w``, ``h``; ``frames[].file_path`` (colour; a path
without a suffix gets ``.png``), ``frames[].transform_matrix`` (camera-to-world in the OpenGL
camera convention: x right, y up, z backward; converted here). Depth is found per frame under
``depth_file_path`` (nerfstudio's key) or ``depth_path`` (instant-ngp's), and its unit under
the top-level ``depth_unit_scale_factor`` or ``integer_depth_scale`` (instant-ngp), metres per
count: nerfstudio does not write the first (its dataparser option of that name defaults to
0.001), so a nerfstudio file needs it added. ``camera_model`` must be a pinhole one with zero
distortion (``k1`` … ``p2``); ``table`` and ``target`` may be given as in the grasptune layout.
Poses must be in metres, not rescaled to a unit cube.

Paths are relative to the JSON file's folder. Every problem is a :class:`GrasptuneError` naming the
file and what is wrong.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from grasptune.errors import GrasptuneError
from grasptune.extras import require
from grasptune.geometry.plane import Plane
from grasptune.sensing.camera import (
    DISTORTION_KEYS,
    MAX_METRES,
    Intrinsics,
    check_no_distortion,
    check_rigid,
    nearest_rigid,
    opengl_to_opencv,
)

CAPTURE_FORMAT = "grasptune-capture"
CAPTURE_VERSION = 1
CAPTURE_FILE = "capture.json"
NERF_FILE = "transforms.json"
NERF_DEPTH_SCALE_KEYS = ("depth_unit_scale_factor", "integer_depth_scale")
#: Per-frame depth image keys of the NeRF layout: nerfstudio's, instant-ngp's.
NERF_DEPTH_KEYS = ("depth_file_path", "depth_path")
#: NeRF camera models that are a pinhole once their distortion coefficients are zero.
NERF_PINHOLE_MODELS = ("OPENCV", "PINHOLE", "SIMPLE_PINHOLE")
#: Distortion coefficients of the NeRF layout (nerfstudio / instant-ngp / COLMAP's OPENCV).
NERF_DISTORTION_KEYS = ("k1", "k2", "k3", "k4", "p1", "p2")


@dataclass(frozen=True)
class Capture:
    """A checked capture: where the images are and how the camera was posed.

    Attributes:
        source: the JSON file read.
        layout: ``"grasptune"`` or ``"nerf"``.
        intrinsics: the (depth-aligned) camera.
        depth_unit: metres per count of the depth PNGs.
        depth_paths: one depth PNG per frame.
        color_paths: one colour image per frame, or None.
        camera_to_world: (N, 4, 4) float64 poses, OpenCV camera frame, metres, world frame.
        table: the table plane when the capture records it.
        target: (3,) the look-at point when recorded.
        scene: how a synthetic capture was made (object transform, sensor), else empty.
    """

    source: Path
    layout: str
    intrinsics: Intrinsics
    depth_unit: float
    depth_paths: tuple[Path, ...]
    color_paths: tuple[Path | None, ...]
    camera_to_world: np.ndarray
    table: Plane | None = None
    target: np.ndarray | None = None
    scene: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.depth_paths)


def _image_io():
    o3d = require("open3d", "reading and writing capture images")

    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    return o3d


def read_image(path: Path) -> np.ndarray:
    """An image file as an array: (H, W) or (H, W, C), its stored dtype."""
    o3d = _image_io()
    image = o3d.t.io.read_image(str(path))
    array = image.as_tensor().numpy()
    if array.size == 0:
        raise GrasptuneError(f"cannot read {path} as an image")
    return array[..., 0] if array.ndim == 3 and array.shape[2] == 1 else array


def write_image(path: Path, array: np.ndarray) -> None:
    """Write (H, W) uint16 or (H, W, 3) uint8 as PNG."""
    o3d = _image_io()
    path.parent.mkdir(parents=True, exist_ok=True)
    tensor = o3d.core.Tensor(np.ascontiguousarray(array))
    if not o3d.t.io.write_image(str(path), o3d.t.geometry.Image(tensor)):
        raise GrasptuneError(f"cannot write the image {path}")


def load_depth(capture: Capture, index: int) -> np.ndarray:
    """Depth of one frame: (H, W) float32, metres along the optical axis, 0 where invalid."""
    path = capture.depth_paths[index]
    array = read_image(path)
    if array.ndim != 2 or array.dtype != np.uint16:
        raise GrasptuneError(
            f"{path}: depth must be a single-channel 16-bit PNG (counts of "
            f"{capture.depth_unit:g} m), got {array.dtype} with shape {array.shape}"
        )
    size = (capture.intrinsics.height, capture.intrinsics.width)
    if array.shape != size:
        raise GrasptuneError(
            f"{path}: depth image is {array.shape[1]} x {array.shape[0]} pixels but the "
            f"intrinsics say {size[1]} x {size[0]}"
        )
    return array.astype(np.float32) * np.float32(capture.depth_unit)


def _read_json(path: Path) -> dict:
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise GrasptuneError(f"cannot read {path}: {exc}") from None
    if not isinstance(data, dict):
        raise GrasptuneError(f"{path}: expected a JSON object at the top level")
    return data


def _number(data: dict, key: str, where: Path) -> float:
    value = data.get(key)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise GrasptuneError(f"{where}: '{key}' must be a finite number, got {value!r}")
    return float(value)


def _depth_unit(value, where: Path, keys: str) -> float:
    if value is None:
        raise GrasptuneError(
            f"{where}: unknown depth scale; give {keys} (metres per depth-PNG count, "
            "0.001 for millimetres)"
        )
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        or not (math.isfinite(value) and 1e-6 <= value <= 1.0)
    ):
        raise GrasptuneError(
            f"{where}: depth scale must be metres per count between 1e-6 and 1 "
            f"(0.001 for millimetres), got {value!r}"
        )
    return float(value)


def _poses(frames: list, key: str, where: Path) -> np.ndarray:
    """The frames' (N, 4, 4) rigid poses under ``key``, metres (3-decimal rotations snapped)."""
    try:
        poses = np.array([frame[key] for frame in frames], dtype=float)
    except (KeyError, TypeError, ValueError):
        bad = next(
            (i for i, f in enumerate(frames) if not isinstance(f, dict) or key not in f), None
        )
        detail = f"frame {bad} has no '{key}'" if bad is not None else "not all 4x4 numbers"
        raise GrasptuneError(f"{where}: every frame needs a 4x4 '{key}' ({detail})") from None
    if poses.ndim != 3 or poses.shape[1:] != (4, 4):
        raise GrasptuneError(f"{where}: every '{key}' must be a 4x4 matrix")
    poses = nearest_rigid(poses)
    try:
        check_rigid(poses, "frame")
    except GrasptuneError as exc:
        raise GrasptuneError(f"{where}: {exc}") from None
    far = np.linalg.norm(poses[:, :3, 3], axis=1)
    if far.max() > MAX_METRES:
        raise GrasptuneError(
            f"{where}: a camera is {far.max():.4g} m from the world origin: the translations "
            "look like millimetres; poses must be in metres (divide them by 1000)"
        )
    return poses


def _frames_are_mappings(frames: list, where: Path) -> None:
    bad = next((i for i, f in enumerate(frames) if not isinstance(f, dict)), None)
    if bad is not None:
        raise GrasptuneError(f"{where}: frame {bad} is not a JSON object ({frames[bad]!r})")


def _target(value, where: Path) -> np.ndarray | None:
    if value is None:
        return None
    try:
        target = np.array(value, dtype=float).reshape(3)
    except (TypeError, ValueError):
        raise GrasptuneError(
            f"{where}: 'target' must be 3 numbers [x, y, z], got {value!r}"
        ) from None
    if not np.isfinite(target).all():
        raise GrasptuneError(f"{where}: 'target' must be finite, got {target.tolist()}")
    return target


def _resolve(root: Path, name, where: Path, what: str, index: int, default_suffix: str = ""):
    if not isinstance(name, str) or not name:
        raise GrasptuneError(f"{where}: frame {index} has no {what} file name")
    path = (root / name).resolve()
    if not path.exists() and default_suffix and not path.suffix:
        path = path.with_suffix(default_suffix)
    return path


def _check_files(paths, where: Path, what: str) -> None:
    missing = [p for p in paths if p is not None and not p.is_file()]
    if missing:
        shown = ", ".join(str(p) for p in missing[:3])
        more = f" and {len(missing) - 3} more" if len(missing) > 3 else ""
        raise GrasptuneError(
            f"{where}: {len(missing)} of {len(paths)} {what} files are missing: {shown}{more}"
        )


def _frames_list(data: dict, where: Path) -> list:
    frames = data.get("frames")
    if not isinstance(frames, list) or not frames:
        raise GrasptuneError(f"{where}: no frames (expected a non-empty 'frames' list)")
    return frames


def _plane(data, where: Path) -> Plane | None:
    if data is None:
        return None
    try:
        point = np.array(data["point"], dtype=float).reshape(3)
        normal = np.array(data["normal"], dtype=float).reshape(3)
    except (KeyError, TypeError, ValueError):
        raise GrasptuneError(f"{where}: 'table' needs a 3-vector 'point' and 'normal'") from None
    length = np.linalg.norm(normal)
    if not (np.isfinite(point).all() and np.isfinite(normal).all() and length > 0):
        raise GrasptuneError(f"{where}: the table plane must be finite with a non-zero normal")
    return Plane(point, normal / length)


def _read_grasptune(path: Path) -> Capture:
    data = _read_json(path)
    if data.get("format") != CAPTURE_FORMAT:
        raise GrasptuneError(f"{path}: not a grasptune capture ('format' must be {CAPTURE_FORMAT})")
    if data.get("version") != CAPTURE_VERSION:
        raise GrasptuneError(
            f"{path}: capture version {data.get('version')!r} is not supported (this grasptune "
            f"reads version {CAPTURE_VERSION}, a number)"
        )
    if data.get("units", "m") not in ("m", "metre", "metres", "meter", "meters"):
        raise GrasptuneError(
            f"{path}: units {data.get('units')!r} are not supported; a capture's poses, table "
            'and target are in metres ("units": "m")'
        )
    convention = data.get("camera_convention", "opencv")
    if convention not in ("opencv", "opengl"):
        raise GrasptuneError(
            f"{path}: unknown camera_convention '{convention}'; use one of: opencv, opengl"
        )
    intr = data.get("intrinsics")
    if not isinstance(intr, dict):
        raise GrasptuneError(f"{path}: missing 'intrinsics' (width, height, fx, fy, cx, cy)")
    size = [_number(intr, k, path) for k in ("width", "height")]
    if any(v != int(v) for v in size):
        raise GrasptuneError(f"{path}: the image width and height must be whole pixels: {size}")
    check_no_distortion(intr, DISTORTION_KEYS, path)
    intrinsics = Intrinsics(
        int(size[0]), int(size[1]), *(_number(intr, k, path) for k in ("fx", "fy", "cx", "cy"))
    )
    depth_unit = _depth_unit(data.get("depth_unit"), path, "'depth_unit'")
    frames = _frames_list(data, path)
    _frames_are_mappings(frames, path)
    poses = _poses(frames, "camera_to_world", path)
    if convention == "opengl":
        poses = opengl_to_opencv(poses)
    root = path.parent
    depth = tuple(_resolve(root, f.get("depth"), path, "depth", i) for i, f in enumerate(frames))
    color = tuple(
        _resolve(root, f["color"], path, "colour", i) if f.get("color") else None
        for i, f in enumerate(frames)
    )
    return _checked_capture(path, "grasptune", intrinsics, depth_unit, depth, color, poses, data)


def _read_nerf(path: Path) -> Capture:
    data = _read_json(path)
    frames = _frames_list(data, path)
    _frames_are_mappings(frames, path)
    per_frame = {"fl_x", "fl_y", "cx", "cy", "w", "h"} & {k for f in frames for k in f}
    if per_frame:
        raise GrasptuneError(
            f"{path}: per-frame intrinsics ({', '.join(sorted(per_frame))}) are not supported; "
            "all frames must share the top-level camera"
        )
    model = data.get("camera_model", "OPENCV")
    if model not in NERF_PINHOLE_MODELS:
        raise GrasptuneError(
            f"{path}: camera_model {model!r} is not a pinhole camera; the depth images must be "
            f"rectified ({', '.join(NERF_PINHOLE_MODELS)} with zero distortion)"
        )
    check_no_distortion(data, NERF_DISTORTION_KEYS, path)
    for key in ("w", "h"):
        if key not in data:
            raise GrasptuneError(f"{path}: missing the image size '{key}'")
    width, height = int(_number(data, "w", path)), int(_number(data, "h", path))
    if "fl_x" in data:
        fx = _number(data, "fl_x", path)
        fy = _number(data, "fl_y", path) if "fl_y" in data else fx
    elif "camera_angle_x" in data:
        fx = 0.5 * width / math.tan(0.5 * _number(data, "camera_angle_x", path))
        fy = fx
    else:
        raise GrasptuneError(f"{path}: missing the focal length ('fl_x' or 'camera_angle_x')")
    cx = _number(data, "cx", path) if "cx" in data else width / 2.0
    cy = _number(data, "cy", path) if "cy" in data else height / 2.0
    # NeRF tools put pixel centres at half-integers; grasptune at integers.
    intrinsics = Intrinsics(width, height, fx, fy, cx - 0.5, cy - 0.5)
    key = next((k for k in NERF_DEPTH_SCALE_KEYS if k in data), None)
    depth_unit = _depth_unit(
        data.get(key) if key else None, path, " or ".join(f"'{k}'" for k in NERF_DEPTH_SCALE_KEYS)
    )
    poses = opengl_to_opencv(_poses(frames, "transform_matrix", path))
    root = path.parent
    names = [next((f[k] for k in NERF_DEPTH_KEYS if f.get(k)), None) for f in frames]
    no_depth = [i for i, name in enumerate(names) if name is None]
    if no_depth:
        raise GrasptuneError(
            f"{path}: {len(no_depth)} frames have no depth image ("
            f"{' or '.join(repr(k) for k in NERF_DEPTH_KEYS)}; first: frame {no_depth[0]}); "
            "reconstruction needs a depth image per frame"
        )
    depth = tuple(_resolve(root, name, path, "depth", i, ".png") for i, name in enumerate(names))
    color = tuple(
        _resolve(root, f["file_path"], path, "colour", i, ".png") if f.get("file_path") else None
        for i, f in enumerate(frames)
    )
    return _checked_capture(path, "nerf", intrinsics, depth_unit, depth, color, poses, data)


def _checked_capture(path, layout, intrinsics, depth_unit, depth, color, poses, data) -> Capture:
    """The :class:`Capture` of a read layout, its files checked, with the optional ``table``,
    ``target`` and ``scene`` of its JSON ``data``."""
    _check_files(depth, path, "depth")
    _check_files(color, path, "colour")
    return Capture(
        path,
        layout,
        intrinsics,
        depth_unit,
        depth,
        color,
        poses,
        _plane(data.get("table"), path),
        _target(data.get("target"), path),
        dict(data.get("scene") or {}),
    )


def read_capture(path: str | Path) -> Capture:
    """Read and check a capture: a folder holding ``capture.json`` or ``transforms.json``, or
    either JSON file itself."""
    path = Path(path)
    if not path.exists():
        raise GrasptuneError(f"capture not found: {path}")
    if path.is_dir():
        for name in (CAPTURE_FILE, NERF_FILE):
            if (path / name).is_file():
                path = path / name
                break
        else:
            raise GrasptuneError(
                f"{path} holds neither {CAPTURE_FILE} nor {NERF_FILE}; a capture folder needs one"
            )
    elif path.name not in (CAPTURE_FILE, NERF_FILE) and path.suffix.lower() != ".json":
        raise GrasptuneError(
            f"{path} is not a capture folder: give a folder holding {CAPTURE_FILE} or "
            f"{NERF_FILE} (or one of those files)"
        )
    path = path.resolve()
    data_format = None
    if path.name != NERF_FILE:
        data_format = _read_json(path).get("format")
    if data_format == CAPTURE_FORMAT:
        return _read_grasptune(path)
    return _read_nerf(path)


def _relative(path: Path, root: Path) -> str:
    return Path(path).resolve().relative_to(root.resolve()).as_posix()


def write_capture_json(
    folder: Path,
    intrinsics: Intrinsics,
    camera_to_world: np.ndarray,
    depth_files: list[str],
    color_files: list[str | None],
    *,
    depth_unit: float = 0.001,
    table: Plane | None = None,
    target: np.ndarray | None = None,
    scene: dict | None = None,
) -> Path:
    """Write ``capture.json`` for images already in ``folder``.

    Args:
        folder: the capture folder.
        intrinsics: the depth-aligned camera.
        camera_to_world: (N, 4, 4) poses, OpenCV camera frame, metres, world frame.
        depth_files, color_files: paths relative to ``folder``, one per frame.
    """
    data = {
        "format": CAPTURE_FORMAT,
        "version": CAPTURE_VERSION,
        "units": "m",
        "camera_convention": "opencv",
        "depth_unit": float(depth_unit),
        "intrinsics": intrinsics.to_dict(),
        "frames": [
            {"depth": d, "color": c, "camera_to_world": np.asarray(p).tolist()}
            for d, c, p in zip(depth_files, color_files, camera_to_world)
        ],
    }
    if table is not None:
        data["table"] = {"point": table.point.tolist(), "normal": table.normal.tolist()}
    if target is not None:
        data["target"] = np.asarray(target, dtype=float).tolist()
    if scene:
        data["scene"] = scene
    path = Path(folder) / CAPTURE_FILE
    path.write_text(json.dumps(data, indent=1))
    return path


def write_transforms_json(capture: Capture, path: str | Path) -> Path:
    """Write the capture in the NeRF ``transforms.json`` layout (same image files, OpenGL
    poses, ``depth_file_path`` and ``depth_unit_scale_factor``)."""
    path = Path(path)
    root = path.parent
    k = capture.intrinsics
    frames = []
    for depth, color, pose in zip(
        capture.depth_paths, capture.color_paths, capture.camera_to_world
    ):
        frame = {
            "depth_file_path": _relative(depth, root),
            "transform_matrix": opengl_to_opencv(pose).tolist(),
        }
        if color is not None:
            frame["file_path"] = _relative(color, root)
        frames.append(frame)
    data = {
        "camera_model": "OPENCV",
        "fl_x": k.fx,
        "fl_y": k.fy,
        "cx": k.cx + 0.5,
        "cy": k.cy + 0.5,
        "w": k.width,
        "h": k.height,
        "depth_unit_scale_factor": capture.depth_unit,
        "frames": frames,
    }
    path.write_text(json.dumps(data, indent=1))
    return path
