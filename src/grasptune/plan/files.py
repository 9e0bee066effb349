"""The input files of ``grasptune plan``: camera intrinsics, a depth image (with an optional
mask and colour image), or a point cloud, the camera's pose, or one frame of a capture.

Every length is in metres and every camera frame is OpenCV's (x right, y down, z forward,
:mod:`grasptune.sensing.camera`). Every reader checks what it reads and raises
:class:`~grasptune.errors.GrasptuneError` with one line naming the file, what is wrong and how
to fix it.

Formats:

* **Intrinsics** (:func:`read_intrinsics`; ``.json``, ``.yaml``, ``.yml``): an object with
  ``fx``, ``fy``, ``cx``, ``cy`` (pixels), ``width``, ``height`` and an optional ``depth_scale``
  (metres per depth count, default 0.001: millimetre PNGs, as RealSense and ROS ``16UC1``
  deliver them); the same under ``intrinsics`` (as in ``capture.json``, whose ``depth_unit``
  is then the scale); a ROS ``sensor_msgs/CameraInfo`` as ``rostopic echo -n 1`` (ROS 1:
  ``K``, ``D``) or ``ros2 topic echo --once`` (ROS 2: ``k``, ``d``) prints it, or as the
  ``camera_calibration`` package writes it (``image_width``, ``image_height``,
  ``camera_matrix: {rows, cols, data}``, ``distortion_coefficients``); Open3D's
  ``PinholeCameraIntrinsic`` JSON (``intrinsic_matrix``, column-major). Distortion must be
  absent or all zero: the depth image must be rectified (aligned depth is). For a ROS
  ``image_rect`` depth image, ``rectified`` takes the camera from the CameraInfo's projection
  matrix ``P`` instead (``D`` and ``K`` describe the raw image). Numbers may be written as
  strings (PyYAML reads ``1e-3`` as one).
* **Depth** (:func:`read_depth`): a single-channel 16-bit PNG of counts of ``depth_scale``
  metres, 0 = invalid; ``.npy`` of integer counts (likewise) or of floats already in metres;
  ``.tif``/``.tiff`` of either kind when Pillow is installed (Open3D reads no TIFF).
* **Mask** (:func:`read_mask`): PNG (any channels) or ``.npy``; nonzero = a pixel to use.
* **Colour** (:func:`read_color`): 8-bit PNG or JPEG (grey, RGB or RGBA) or ``.npy``.
* **Point cloud** (:func:`read_cloud`): ``.ply``, ``.pcd`` (Open3D), ``.npy`` of shape (N, 3)
  or (N, 6) (xyz, then normals; (H, W, 3) or (H, W, 6) for an organised cloud), ``.xyz`` or
  ``.txt`` (whitespace-separated rows of 3 or 6 numbers, ``#`` comments).
* **Pose** (:func:`read_pose`; ``.json``, ``.yaml``, ``.yml``, ``.npy``, ``.txt``): the
  4×4 camera-to-base matrix as a nested list (or under ``matrix`` or ``camera_to_base``), or
  ``position`` [x, y, z] (metres) with ``quaternion`` [x, y, z, w] (ROS order), where
  ``position`` may be ``{x, y, z}`` and the rotation ``orientation: {x, y, z, w}`` as ROS
  prints a ``geometry_msgs/Pose`` (also under ``pose``, as in a ``PoseStamped``; or
  ``translation`` with ``rotation``, under ``transform``, as in a ``TransformStamped``).
* **Capture frame** (:func:`read_capture_frame`): one frame of a capture folder,
  ``capture.json`` or NeRF ``transforms.json`` (:mod:`grasptune.reconstruct.capture`).
"""

from __future__ import annotations

import json
import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from grasptune.errors import GrasptuneError
from grasptune.extras import require
from grasptune.geometry.plane import Plane
from grasptune.reconstruct.capture import load_depth, read_capture, read_image
from grasptune.sensing.camera import (
    DISTORTION_KEYS,
    MAX_METRES,
    MIN_MEDIAN_DEPTH,
    Intrinsics,
    check_camera_in_metres,
    check_no_distortion,
    check_rigid,
    nearest_rigid,
)

#: metres per depth count when the intrinsics do not say: millimetres (RealSense, ROS 16UC1).
DEFAULT_DEPTH_SCALE = 0.001


#: A quaternion whose norm is this close to 1 is normalised; any other is refused.
QUATERNION_TOLERANCE = 1e-3

#: Normals shorter than this are taken for "no normal".
MIN_NORMAL = 1e-6

DOCUMENT_SUFFIXES = (".json", ".yaml", ".yml")
DEPTH_SUFFIXES = (".png", ".npy", ".tif", ".tiff")
MASK_SUFFIXES = (".png", ".npy")
COLOR_SUFFIXES = (".png", ".jpg", ".jpeg", ".npy")
CLOUD_SUFFIXES = (".ply", ".pcd", ".npy", ".xyz", ".txt")
POSE_SUFFIXES = (*DOCUMENT_SUFFIXES, ".npy", ".txt")

#: Keys of a camera matrix: ROS 1 and 2 CameraInfo, camera_calibration's file, Open3D's JSON.
MATRIX_KEYS = ("K", "k", "camera_matrix", "intrinsic_matrix")
#: Keys of a CameraInfo's 3x4 projection matrix (the rectified image's camera): ROS 1, ROS 2,
#: camera_calibration's file.
PROJECTION_KEYS = ("P", "p", "projection_matrix")
ROI_KEYS = ("x_offset", "y_offset", "width", "height")

_INTRINSICS_HELP = "fx, fy, cx, cy (pixels), width, height"
_MATRIX_KEYS = ("matrix", "camera_to_base")
_POSITION_KEYS = ("position", "translation")
_ROTATION_KEYS = ("quaternion", "orientation", "rotation")


# --- shared helpers ------------------------------------------------------------------------


def _existing(path: str | Path, what: str, suffixes: tuple[str, ...]) -> Path:
    """The path of an existing file with one of ``suffixes`` (lower case, with the dot)."""
    path = Path(path)
    if not path.exists():
        raise GrasptuneError(f"{what} not found: {path}")
    if not path.is_file():
        raise GrasptuneError(f"{what} {path} is not a file")
    if path.suffix.lower() not in suffixes:
        raise GrasptuneError(
            f"{path}: unknown {what} format '{path.suffix or '(no suffix)'}'; "
            f"give one of: {', '.join(suffixes)}"
        )
    return path


def _load_npy(path: Path) -> np.ndarray:
    """A ``.npy`` file's array (no pickled objects)."""
    magic = b""
    try:
        with path.open("rb") as file:
            magic = file.read(6)
        array = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError) as exc:
        if magic != b"\x93NUMPY":
            raise GrasptuneError(
                f"{path} is not a NumPy .npy file (write it with numpy.save)"
            ) from None
        if "allow_pickle" in str(exc):
            raise GrasptuneError(
                f"{path} holds Python objects, which grasptune does not load (pickles can run "
                "code); save a numeric array with numpy.save"
            ) from None
        raise GrasptuneError(f"cannot read {path} as a NumPy .npy file: {exc}") from None
    if not isinstance(array, np.ndarray):
        array.close()  # an .npz archive
        raise GrasptuneError(f"{path}: expected one array (.npy), not an archive of several")
    return array


def _load_text_table(path: Path) -> np.ndarray:
    """A whitespace-separated table of numbers (``#`` comments): (rows, columns) float64;
    (0, 0) when the file holds no row."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "input contained no data"
            table = np.loadtxt(path, dtype=np.float64, comments="#", ndmin=2)
        return table if table.size else np.zeros((0, 0))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise GrasptuneError(
            f"{path}: not a whitespace-separated table of numbers ({exc})"
        ) from None


def _load_document(path: Path) -> Any:
    """A JSON or YAML file's content (the first document of a YAML stream, so that the
    ``---`` that ``rostopic echo`` prints after a message does no harm)."""
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise GrasptuneError(f"cannot read {path}: {exc}") from None
    if path.suffix.lower() == ".json":
        try:
            return json.loads(text)
        except json.JSONDecodeError as exc:
            raise GrasptuneError(
                f"{path} is not valid JSON at line {exc.lineno}, column {exc.colno}: {exc.msg}"
            ) from None
    import yaml

    try:
        documents = [d for d in yaml.safe_load_all(text) if d is not None]
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or "syntax error"
        raise GrasptuneError(f"{path} is not valid YAML{where}: {problem}") from None
    if not documents:
        raise GrasptuneError(f"{path} is empty")
    return documents[0]


def _finite(value: Any, key: str, where: Path) -> float:
    """``value`` as a finite float (a number, or a string holding one)."""
    number = None
    if isinstance(value, str):
        try:
            number = float(value)
        except ValueError:
            pass
    elif isinstance(value, (int, float)) and not isinstance(value, bool):
        number = float(value)
    if number is None:
        raise GrasptuneError(f"{where}: '{key}' must be a number, got {value!r}")
    if not math.isfinite(number):
        raise GrasptuneError(f"{where}: '{key}' must be a finite number, got {value!r}")
    return number


def _numbers(value: Any, key: str, where: Path) -> np.ndarray:
    """A list of numbers (or a ``{rows, cols, data}`` matrix) as a flat float64 array."""
    if isinstance(value, dict):
        if "data" not in value:
            raise GrasptuneError(f"{where}: '{key}' needs a 'data' list of numbers")
        value = value["data"]
    if not isinstance(value, (list, tuple)):
        raise GrasptuneError(f"{where}: '{key}' must be a list of numbers, got {value!r}")
    try:
        flat = np.array(value, dtype=object).ravel() if value else np.zeros(0, dtype=object)
    except ValueError:  # ragged below the first level
        flat = np.array([value], dtype=object)
    if any(isinstance(v, (list, tuple, dict)) for v in flat):
        raise GrasptuneError(f"{where}: '{key}' must be a list of numbers, got {value!r}")
    return np.array([_finite(v, key, where) for v in flat], dtype=np.float64)


def _pixels(value: Any, key: str, where: Path) -> int:
    """An image size in pixels: a whole number."""
    number = _finite(value, key, where)
    if number != int(number):
        raise GrasptuneError(f"{where}: '{key}' must be a whole number of pixels, got {value!r}")
    return int(number)


def _size(shape: tuple[int, ...]) -> str:
    """``"W x H"`` of an (H, W, ...) shape."""
    return f"{shape[1]} x {shape[0]}"


# --- intrinsics ----------------------------------------------------------------------------


def _depth_scale(mappings: tuple[dict, ...], path: Path) -> float:
    """``depth_scale`` (or ``depth_unit``) of the first mapping holding one, metres per count;
    0.001 when none does."""
    for data in mappings:
        key = next((k for k in ("depth_scale", "depth_unit") if k in data), None)
        if key is None:
            continue
        scale = _finite(data[key], key, path)
        if not 1e-6 <= scale <= 1.0:
            raise GrasptuneError(
                f"{path}: '{key}' must be metres per depth count between 1e-6 and 1 (0.001 "
                f"for millimetre depth images), got {data[key]!r}"
            )
        return scale
    return DEFAULT_DEPTH_SCALE


def _camera_matrix(data: dict, path: Path) -> tuple[np.ndarray, str]:
    """The (3, 3) camera matrix K of a CameraInfo-like mapping, and the key it came from."""
    key = next(k for k in MATRIX_KEYS if k in data)
    flat = _numbers(data[key], key, path)
    if flat.size != 9:
        raise GrasptuneError(
            f"{path}: '{key}' must hold the 9 numbers of a 3x3 camera matrix, got {flat.size}"
        )
    # Open3D writes its intrinsic_matrix column by column; ROS and OpenCV row by row.
    matrix = flat.reshape(3, 3).T if key == "intrinsic_matrix" else flat.reshape(3, 3)
    off_diagonal = matrix[[0, 1, 2, 2], [1, 0, 0, 1]]
    if matrix[2, 2] != 1.0 or np.any(off_diagonal != 0.0):
        raise GrasptuneError(
            f"{path}: '{key}' is not a pinhole camera matrix [fx, 0, cx, 0, fy, cy, 0, 0, 1] "
            f"(got {flat.tolist()}); an all-zero matrix means the camera is not calibrated"
        )
    return matrix, key


def _projection_camera(data: dict, path: Path) -> np.ndarray:
    """fx, fy, cx, cy of a CameraInfo's projection matrix P: the camera of its rectified image
    (a ROS ``image_rect`` topic), whose pixels the distortion ``D`` no longer describes."""
    key = next((k for k in PROJECTION_KEYS if k in data), None)
    if key is None:
        raise GrasptuneError(
            f"{path}: --rectified reads the projection matrix of a ROS CameraInfo "
            f"({' or '.join(PROJECTION_KEYS)}), and there is none"
        )
    flat = _numbers(data[key], key, path)
    if flat.size != 12:
        raise GrasptuneError(
            f"{path}: '{key}' must hold the 12 numbers of a 3x4 projection matrix, got {flat.size}"
        )
    p = flat.reshape(3, 4)
    if p[2].tolist() != [0.0, 0.0, 1.0, 0.0] or p[0, 1] != 0.0 or p[1, 0] != 0.0:
        raise GrasptuneError(
            f"{path}: '{key}' is not a pinhole projection [fx, 0, cx, Tx, 0, fy, cy, Ty, 0, 0, "
            f"1, 0] (got {flat.tolist()}); an all-zero matrix means the camera is not calibrated"
        )
    if p[0, 3] != 0.0 or p[1, 3] != 0.0:
        raise GrasptuneError(
            f"{path}: '{key}' has a translation (Tx, Ty = {p[0, 3]:g}, {p[1, 3]:g}): it is a "
            "stereo pair's second camera; give the camera_info of the camera the depth image "
            "is registered to"
        )
    return np.array([p[0, 0], p[1, 1], p[0, 2], p[1, 2]])


def _check_no_distortion(data: dict, path: Path) -> None:
    """Refuse nonzero distortion coefficients and binning (K would not fit the image)."""
    try:
        check_no_distortion(data, DISTORTION_KEYS, path)
    except GrasptuneError as exc:
        if any(k in data for k in PROJECTION_KEYS):
            raise GrasptuneError(
                f"{exc}; or, if the depth image is the rectified one (a ROS image_rect topic), "
                "pass --rectified (rectified=True in Python) to use the camera_info's P"
            ) from None
        raise
    for key in ("binning_x", "binning_y"):
        if key in data and _finite(data[key], key, path) not in (0.0, 1.0):
            raise GrasptuneError(
                f"{path}: '{key}' = {data[key]} is not supported; give the camera_info of the "
                "full-resolution stream (binning 0 or 1)"
            )


def _check_full_image(data: dict, width: int, height: int, path: Path) -> None:
    """Refuse a CameraInfo region of interest smaller than the image (K is the full image's)."""
    roi = data.get("roi")
    if not isinstance(roi, dict):
        return
    window = [_finite(roi.get(k, 0), f"roi.{k}", path) for k in ROI_KEYS]
    if window[:2] != [0.0, 0.0] or window[2] not in (0.0, width) or window[3] not in (0.0, height):
        raise GrasptuneError(
            f"{path}: a region of interest ('roi' {dict(zip(ROI_KEYS, window))}) is not "
            "supported; give the camera_info of the full image (roi all 0)"
        )


def _image_size(data: dict, path: Path, beside: str) -> list[int]:
    """[width, height] of a CameraInfo-like mapping (``width`` or ``image_width``, ...),
    checked to be the full image's (no region of interest); ``beside``: the matrix's key."""
    size = []
    for name in ("width", "height"):
        size_key = next((k for k in (name, f"image_{name}") if k in data), None)
        if size_key is None:
            raise GrasptuneError(
                f"{path}: missing the image {name} ('{name}' or 'image_{name}') beside '{beside}'"
            )
        size.append(_pixels(data[size_key], size_key, path))
    _check_full_image(data, *size, path)
    return size


def _intrinsics_from(data: dict, path: Path, rectified: bool = False) -> Intrinsics:
    """The camera of an intrinsics mapping: plain fx, fy, cx, cy, a camera matrix, or with
    ``rectified`` a CameraInfo's projection matrix."""
    if rectified:
        values = tuple(_projection_camera(data, path))
        size = _image_size(data, path, "P")
    elif any(k in data for k in MATRIX_KEYS):
        matrix, key = _camera_matrix(data, path)
        _check_no_distortion(data, path)
        size = _image_size(data, path, key)
        values = (matrix[0, 0], matrix[1, 1], matrix[0, 2], matrix[1, 2])
    else:
        for key in ("fx", "fy", "cx", "cy", "width", "height"):
            if key not in data:
                raise GrasptuneError(
                    f"{path}: missing '{key}'; the intrinsics need {_INTRINSICS_HELP}, or a "
                    "ROS CameraInfo (K or k, width, height)"
                )
        values = tuple(_finite(data[k], k, path) for k in ("fx", "fy", "cx", "cy"))
        size = [_pixels(data[k], k, path) for k in ("width", "height")]
        _check_no_distortion(data, path)
    try:
        return Intrinsics(size[0], size[1], *(float(v) for v in values))
    except GrasptuneError as exc:
        raise GrasptuneError(f"{path}: {exc}") from None


def read_intrinsics(path: str | Path, rectified: bool = False) -> tuple[Intrinsics, float]:
    """Read a depth-aligned camera's intrinsics (see the module's formats).

    Args:
        path: a ``.json``, ``.yaml`` or ``.yml`` file.
        rectified: the depth image is a ROS ``image_rect`` one: take the camera from the
            CameraInfo's projection matrix ``P`` (its fx, fy, cx, cy) and ignore ``K`` and the
            distortion ``D``, which describe the raw image.

    Returns:
        The intrinsics (pixels) and the depth scale: metres per count of the depth images
        (``depth_scale``; 0.001 when the file does not say).
    """
    path = _existing(path, "camera intrinsics file", DOCUMENT_SUFFIXES)
    data = _load_document(path)
    if not isinstance(data, dict):
        raise GrasptuneError(
            f"{path}: expected a mapping of {_INTRINSICS_HELP} (or a ROS CameraInfo), "
            f"got {type(data).__name__}"
        )
    block = data
    if "fx" not in data and isinstance(data.get("intrinsics"), dict):
        block = data["intrinsics"]  # capture.json's layout
    return _intrinsics_from(block, path, rectified), _depth_scale((block, data), path)


# --- depth, mask, colour -------------------------------------------------------------------


def _read_tiff(path: Path) -> np.ndarray:
    """A TIFF image as an array by Pillow: (H, W) or (H, W, C), its stored dtype."""
    try:
        from PIL import Image
    except ImportError:
        raise GrasptuneError(
            f"{path}: reading TIFF needs Pillow, which is not installed (pip install pillow); "
            "or save the depth as a 16-bit PNG or a .npy file"
        ) from None
    try:
        with Image.open(path) as image:
            return np.array(image)
    except (OSError, ValueError, Image.DecompressionBombError) as exc:
        raise GrasptuneError(f"cannot read {path} as a TIFF image: {exc}") from None


def _read_pixels(path: Path) -> np.ndarray:
    """An image or ``.npy`` file as an array: (H, W) or (H, W, C), its stored dtype."""
    suffix = path.suffix.lower()
    if suffix == ".npy":
        array = _load_npy(path)
    elif suffix in (".tif", ".tiff"):
        array = _read_tiff(path)
    else:
        array = read_image(path)
    if array.ndim == 3 and array.shape[2] == 1:
        array = array[..., 0]
    return array


def read_depth(path: str | Path, intrinsics: Intrinsics, depth_scale: float) -> np.ndarray:
    """Read and check one depth image aligned to ``intrinsics``.

    Args:
        path: a single-channel 16-bit PNG or integer ``.npy`` / TIFF of counts, or a float
            ``.npy`` / TIFF in metres.
        intrinsics: the camera; the image must have its size.
        depth_scale: metres per count of integer images (ignored for float images).

    Returns:
        (H, W) float64 depth along the optical axis, metres, 0 where invalid; at least one
        pixel is valid.
    """
    path = _existing(path, "depth image", DEPTH_SUFFIXES)
    try:
        scale = float(depth_scale)
    except (TypeError, ValueError):
        scale = math.nan
    if isinstance(depth_scale, (bool, str)) or not 0 < scale < math.inf:
        raise GrasptuneError(f"the depth scale must be a positive number, got {depth_scale!r}")
    array = _read_pixels(path)
    if array.ndim != 2:
        if array.ndim == 3 and array.shape[2] in (2, 3, 4):
            detail = f"it has {array.shape[2]} channels (a colour image?)"
        else:
            detail = f"got an array of shape {array.shape}"
        raise GrasptuneError(
            f"{path}: depth must be a single-channel image, {detail}; give the depth image "
            "(a 16-bit PNG of counts, or a .npy in metres)"
        )
    kind = array.dtype.kind
    if kind in "iu" and array.dtype.itemsize == 1:
        raise GrasptuneError(
            f"{path}: an 8-bit image is too coarse to be depth (256 levels); save the depth as "
            "a 16-bit PNG of counts (millimetres with depth_scale 0.001) or a float .npy in metres"
        )
    if kind not in "iuf":
        raise GrasptuneError(
            f"{path}: depth must hold integer counts or float metres, got {array.dtype}"
        )
    expected = (intrinsics.height, intrinsics.width)
    if array.shape != expected:
        raise GrasptuneError(
            f"{path}: the depth image is {_size(array.shape)} pixels but the intrinsics say "
            f"{_size(expected)} (width x height); give the intrinsics of the stream the depth "
            "is aligned to"
        )
    if kind == "f":
        bad = int(np.count_nonzero(~np.isfinite(array)))
        if bad:
            raise GrasptuneError(
                f"{path}: {bad} of {array.size} depth pixels are NaN or infinite; invalid pixels "
                "must be 0 (e.g. np.nan_to_num(depth, nan=0.0, posinf=0.0, neginf=0.0))"
            )
    negative = int(np.count_nonzero(array < 0))
    if negative:
        raise GrasptuneError(
            f"{path}: {negative} depth pixels are negative (lowest {array.min():g}); depth must "
            "be >= 0, with 0 for invalid pixels"
        )
    depth = array.astype(np.float64)
    if kind in "iu":
        depth *= scale
    valid = depth[depth > 0]
    if valid.size == 0:
        raise GrasptuneError(f"{path}: the depth image has no valid pixel (every pixel is 0)")
    median = float(np.median(valid))
    if median > MAX_METRES:
        if kind == "f":
            hint = (
                "the values look like millimetres; a float depth image must be in metres "
                "(divide it by 1000)"
            )
        else:
            hint = (
                f"is the depth scale right? (it is {scale:g} m per count; 0.001 for "
                "millimetre depth images)"
            )
        raise GrasptuneError(f"{path}: the median depth is {median:.4g} m: {hint}")
    if median < MIN_MEDIAN_DEPTH:
        unit = "metres" if kind == "f" else f"{scale:g} m per count"
        raise GrasptuneError(
            f"{path}: the median depth is {median:.4g} m, nearer than any depth camera "
            f"measures: is the depth scale right? (read as {unit})"
        )
    return depth


def _check_shape(array: np.ndarray, shape: tuple[int, ...], path: Path, what: str) -> None:
    expected = tuple(int(s) for s in shape[:2])
    if array.shape[:2] != expected:
        raise GrasptuneError(
            f"{path}: the {what} is {_size(array.shape)} pixels but the depth image is "
            f"{_size(expected)} (width x height); they must be aligned, pixel for pixel"
        )


def read_mask(path: str | Path, shape: tuple[int, int]) -> np.ndarray:
    """Read the mask of the pixels to use.

    Args:
        path: a PNG (any channels; a pixel nonzero in any channel is used) or a ``.npy`` of
            shape (H, W) or (H, W, C).
        shape: (H, W) the depth image's size, pixels.

    Returns:
        (H, W) bool, True where the pixel is used; at least one is.
    """
    path = _existing(path, "mask", MASK_SUFFIXES)
    array = _read_pixels(path)
    if array.ndim not in (2, 3) or array.dtype.kind not in "biuf":
        raise GrasptuneError(
            f"{path}: a mask must be an (H, W) or (H, W, C) image of numbers, got "
            f"{array.dtype} with shape {array.shape}"
        )
    if array.dtype.kind == "f" and not np.isfinite(array).all():
        raise GrasptuneError(f"{path}: the mask has NaN or infinite values; use 0 and 1")
    _check_shape(array, shape, path, "mask")
    mask = array != 0
    if mask.ndim == 3:
        mask = mask.any(axis=2)
    if not mask.any():
        raise GrasptuneError(
            f"{path}: the mask is empty (every pixel is 0); nonzero pixels mark what to grasp"
        )
    return mask


def read_color(path: str | Path, shape: tuple[int, int]) -> np.ndarray:
    """Read the colour image aligned to the depth image.

    Args:
        path: an 8-bit PNG or JPEG (grey, grey + alpha, RGB or RGBA), or a ``.npy`` of uint8.
        shape: (H, W) the depth image's size, pixels.

    Returns:
        (H, W, 3) uint8 RGB (grey repeated in the three channels, alpha dropped).
    """
    path = _existing(path, "colour image", COLOR_SUFFIXES)
    array = _read_pixels(path)
    if array.ndim == 2:
        array = array[..., None]
    if array.ndim != 3 or array.shape[2] not in (1, 2, 3, 4):
        raise GrasptuneError(
            f"{path}: a colour image must be grey, RGB or RGBA, got shape {array.shape}"
        )
    if array.dtype != np.uint8:
        raise GrasptuneError(
            f"{path}: a colour image must be 8-bit, got {array.dtype}; save it as an 8-bit RGB PNG"
        )
    _check_shape(array, shape, path, "colour image")
    if array.shape[2] <= 2:
        return np.repeat(array[..., :1], 3, axis=2)
    return np.ascontiguousarray(array[..., :3])


# --- point cloud ---------------------------------------------------------------------------


def _columns(array: np.ndarray, path: Path) -> tuple[np.ndarray, np.ndarray | None]:
    """Points and normals of an (N, 3) / (N, 6) array (or an organised (H, W, 3|6) one)."""
    if array.size == 0:
        raise GrasptuneError(f"{path}: empty cloud: the file holds no points")
    if array.ndim == 3:
        array = array.reshape(-1, array.shape[-1])
    if array.ndim != 2 or array.shape[1] not in (3, 6) or array.dtype.kind not in "iuf":
        raise GrasptuneError(
            f"{path}: a point cloud array must have shape (N, 3) or (N, 6) (x y z, then the "
            f"normal), got {array.dtype} with shape {array.shape}"
        )
    array = array.astype(np.float64)
    return array[:, :3], (array[:, 3:] if array.shape[1] == 6 else None)


def read_cloud(path: str | Path) -> tuple[np.ndarray, np.ndarray | None]:
    """Read a point cloud (see the module's formats).

    Points with a non-finite coordinate are dropped (organised clouds mark "no return" with
    NaN). Normals are kept only when every kept point has a finite, non-zero one.

    Args:
        path: a ``.ply``, ``.pcd``, ``.npy``, ``.xyz`` or ``.txt`` file, metres.

    Returns:
        points: (N, 3) float64, metres, in the file's frame (the camera frame for ``plan``);
            N >= 1.
        normals: (N, 3) float64 unit normals, or None.
    """
    path = _existing(path, "point cloud", CLOUD_SUFFIXES)
    suffix = path.suffix.lower()
    if suffix in (".ply", ".pcd"):
        o3d = require("open3d", "reading .ply and .pcd point clouds")
        o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
        cloud = o3d.io.read_point_cloud(str(path))
        points = np.asarray(cloud.points, dtype=np.float64).reshape(-1, 3).copy()
        normals = None
        if cloud.has_normals():
            normals = np.asarray(cloud.normals, dtype=np.float64).reshape(-1, 3).copy()
        if len(points) == 0:
            raise GrasptuneError(
                f"{path}: empty cloud: Open3D read no points (the file holds none, or it is "
                f"not a valid {suffix[1:].upper()} file)"
            )
    elif suffix == ".npy":
        points, normals = _columns(_load_npy(path), path)
    else:
        points, normals = _columns(_load_text_table(path), path)
    total = len(points)
    # Organised clouds mark pixels without a return NaN (PCL, ROS) or (0, 0, 0) (RealSense).
    finite = np.isfinite(points).all(axis=1) & np.any(points != 0.0, axis=1)
    points = points[finite]
    if len(points) == 0:
        raise GrasptuneError(
            f"{path}: empty cloud: none of its {total} points has finite, nonzero coordinates"
        )
    if normals is not None:
        normals = normals[finite]
        length = np.linalg.norm(normals, axis=1)
        if np.all(np.isfinite(length) & (length > MIN_NORMAL)):
            normals = normals / length[:, None]
        else:
            normals = None
    diagonal = float(np.linalg.norm(points.max(axis=0) - points.min(axis=0)))
    if diagonal > MAX_METRES:
        raise GrasptuneError(
            f"{path}: the cloud is {diagonal:.4g} m across: the coordinates look like "
            "millimetres; a point cloud must be in metres (divide it by 1000)"
        )
    return points, normals


# --- pose ----------------------------------------------------------------------------------


def _vector(value: Any, key: str, names: str, path: Path) -> np.ndarray:
    """A list of len(names) numbers, or a mapping with those keys (``"xyzw"``): float64."""
    if isinstance(value, dict):
        missing = [n for n in names if n not in value]
        if missing:
            raise GrasptuneError(f"{path}: '{key}' lacks {', '.join(missing)}")
        return np.array([_finite(value[n], f"{key}.{n}", path) for n in names])
    vector = _numbers(value, key, path)
    if vector.size != len(names):
        raise GrasptuneError(
            f"{path}: '{key}' must hold {len(names)} numbers [{', '.join(names)}], "
            f"got {vector.size}"
        )
    return vector


def _matrix(value: Any, key: str, path: Path) -> np.ndarray:
    """A nested list as a (4, 4) float64 matrix."""
    try:
        matrix = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise GrasptuneError(f"{path}: '{key}' must be a 4x4 matrix of numbers") from None
    if matrix.shape != (4, 4):
        raise GrasptuneError(
            f"{path}: '{key}' must be a 4x4 matrix (4 rows of 4 numbers), got shape {matrix.shape}"
        )
    return matrix


def _pose_from(data: Any, path: Path, depth: int = 0) -> np.ndarray:
    """The (4, 4) pose of a parsed JSON/YAML document (see the module's formats)."""
    if isinstance(data, list):
        return _matrix(data, "matrix", path)
    if not isinstance(data, dict):
        raise GrasptuneError(f"{path}: expected a 4x4 matrix or a mapping, got {data!r}")
    for key in _MATRIX_KEYS:
        if key in data:
            return _matrix(data[key], key, path)
    position = next((k for k in _POSITION_KEYS if k in data), None)
    rotation = next((k for k in _ROTATION_KEYS if k in data), None)
    if position is None and rotation is None and depth == 0:
        for key in ("pose", "transform"):  # PoseStamped, TransformStamped
            if isinstance(data.get(key), (dict, list)):
                return _pose_from(data[key], path, depth + 1)
    if position is None or rotation is None:
        if position is None and rotation is None:
            raise GrasptuneError(
                f"{path}: no pose found: give the 4x4 camera-to-base matrix (a nested list, or "
                "under 'matrix' or 'camera_to_base'), or 'position' [x, y, z] (metres) with "
                "'quaternion' [x, y, z, w]"
            )
        missing = "'quaternion' [x, y, z, w]" if rotation is None else "'position' [x, y, z]"
        raise GrasptuneError(
            f"{path}: '{position or rotation}' is given without {missing}; a pose needs both"
        )
    translation = _vector(data[position], position, "xyz", path)
    quaternion = _vector(data[rotation], rotation, "xyzw", path)
    norm = float(np.linalg.norm(quaternion))
    if norm < 1e-12:
        raise GrasptuneError(
            f"{path}: '{rotation}' is a zero quaternion; give a unit quaternion [x, y, z, w]"
        )
    if abs(norm - 1.0) > QUATERNION_TOLERANCE:
        raise GrasptuneError(
            f"{path}: the quaternion '{rotation}' {quaternion.tolist()} has norm {norm:.6g}; "
            "a rotation needs a unit quaternion [x, y, z, w] (ROS order)"
        )
    from scipy.spatial.transform import Rotation

    matrix = np.eye(4)
    matrix[:3, :3] = Rotation.from_quat(quaternion / norm).as_matrix()  # scalar last: x y z w
    matrix[:3, 3] = translation
    return matrix


def read_pose(path: str | Path) -> np.ndarray:
    """Read the camera's pose: the rigid transform from the camera frame to the robot base.

    Args:
        path: a ``.json``, ``.yaml`` or ``.yml`` file (see the module's formats), or a 4x4
            ``.npy`` or ``.txt`` (whitespace-separated rows) matrix.

    Returns:
        (4, 4) float64 ``camera_to_base``: rotation and translation in metres, mapping OpenCV
        camera coordinates to base coordinates. A rotation written with few decimals is
        replaced by the nearest rotation (:func:`~grasptune.sensing.camera.nearest_rigid`).
    """
    path = _existing(path, "camera pose", POSE_SUFFIXES)
    suffix = path.suffix.lower()
    if suffix == ".npy":
        matrix = _matrix(_load_npy(path), "matrix", path)
    elif suffix == ".txt":
        matrix = _matrix(_load_text_table(path), "matrix", path)
    else:
        matrix = _pose_from(_load_document(path), path)
    matrix = nearest_rigid(matrix)
    try:
        check_rigid(matrix[None], "pose")
    except GrasptuneError as exc:
        raise GrasptuneError(f"{path}: {str(exc).replace('pose 0', 'the pose', 1)}") from None
    try:
        check_camera_in_metres(matrix)
    except GrasptuneError as exc:
        raise GrasptuneError(f"{path}: {exc}") from None
    return matrix


# --- capture frame -------------------------------------------------------------------------


@dataclass(frozen=True)
class CaptureFrame:
    """One frame of a capture, checked.

    Attributes:
        depth: (H, W) float64 depth along the optical axis, metres, 0 where invalid.
        intrinsics: the capture's (depth-aligned) camera.
        camera_to_world: (4, 4) float64 pose, OpenCV camera frame, metres, the capture's world.
        color: (H, W, 3) uint8 RGB, or None when the frame has no colour image.
        source: the depth image's path.
        table: the table plane in the capture's world when the capture records it, else None.
    """

    depth: np.ndarray
    intrinsics: Intrinsics
    camera_to_world: np.ndarray
    color: np.ndarray | None
    source: Path
    table: Plane | None = None


def read_capture_frame(path: str | Path, index: int) -> CaptureFrame:
    """Read frame ``index`` of a capture (a folder, ``capture.json`` or ``transforms.json``).

    Args:
        path: the capture (:func:`grasptune.reconstruct.capture.read_capture`).
        index: the frame, from 0; negative counts from the end (-1 is the last).
    """
    capture = read_capture(path)
    count = len(capture)
    if isinstance(index, bool) or not isinstance(index, (int, np.integer)):
        raise GrasptuneError(f"a capture frame index must be a whole number, got {index!r}")
    if not -count <= index < count:
        raise GrasptuneError(
            f"{capture.source}: there is no frame {index}: the capture has {count} frames "
            f"(0 to {count - 1}, or -1 to -{count} from the end)"
        )
    index = int(index) % count
    depth = load_depth(capture, index).astype(np.float64)
    source = capture.depth_paths[index]
    if not (depth > 0).any():
        raise GrasptuneError(
            f"{source}: frame {index} of {capture.source} has no valid depth pixel"
        )
    color_path = capture.color_paths[index]
    color = read_color(color_path, depth.shape) if color_path is not None else None
    return CaptureFrame(
        depth,
        capture.intrinsics,
        capture.camera_to_world[index].copy(),
        color,
        source,
        capture.table,
    )
