"""The pinhole camera: intrinsics, camera poses and the checks every pose must pass.

Camera frame (OpenCV, the convention of RealSense and Open3D): x right, y down, z forward along
the optical axis, metres. A pose is the 4×4 rigid transform ``camera_to_world`` that maps camera
coordinates to world coordinates. NeRF's ``transforms.json`` stores OpenGL camera frames (x
right, y up, z backward); :func:`opengl_to_opencv` converts between the two (its own inverse).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from grasptune.errors import GrasptuneError

#: Largest deviation of RᵀR from I (and of det R from 1) accepted for a rigid pose.
RIGID_TOLERANCE = 1e-4

#: Widest field of view accepted, radians: a focal length under width / (2 tan 85°) pixels is
#: not a pinhole camera in pixels (most often intrinsics normalised by the image size).
MAX_FIELD_OF_VIEW = float(np.deg2rad(170.0))

#: Lengths above this, metres, are millimetres given for metres (a camera pose's translation, a
#: cloud's size, a median depth), for the camera inputs of ``plan`` and ``reconstruct``.
MAX_METRES = 20.0
#: A median depth below this, metres, is nearer than any depth camera measures (the D405, made
#: for close range, starts at 7 cm): the depth scale is wrong.
MIN_MEDIAN_DEPTH = 0.05
#: Keys under which camera descriptions (ROS CameraInfo, RealSense, OpenCV, our JSON) give
#: distortion coefficients.
DISTORTION_KEYS = ("D", "d", "distortion_coefficients", "coeffs", "dist_coeffs", "distortion")

#: Flips the y and z axes: OpenGL camera frame <-> OpenCV camera frame.
GL_FROM_CV = np.diag([1.0, -1.0, -1.0, 1.0])


@dataclass(frozen=True)
class Intrinsics:
    """A pinhole camera without distortion (depth aligned to colour, as RealSense delivers it).

    Attributes:
        width, height: image size, pixels.
        fx, fy: focal lengths, pixels.
        cx, cy: principal point, pixels (pixel centres at integer coordinates).
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def __post_init__(self) -> None:
        values = (self.width, self.height, self.fx, self.fy, self.cx, self.cy)
        if not all(np.isfinite(v) for v in values):
            raise GrasptuneError(f"camera intrinsics must be finite numbers, got {values}")
        if self.width < 2 or self.height < 2 or self.fx <= 0 or self.fy <= 0:
            raise GrasptuneError(
                f"camera intrinsics need width, height >= 2 pixels and positive focal lengths, "
                f"got width={self.width}, height={self.height}, fx={self.fx}, fy={self.fy}"
            )
        if max(self.fov) > MAX_FIELD_OF_VIEW:
            raise GrasptuneError(
                f"camera intrinsics fx={self.fx:g}, fy={self.fy:g} give a field of view over "
                f"{np.rad2deg(MAX_FIELD_OF_VIEW):.0f}° for {self.width} x {self.height} pixels: "
                "the focal lengths must be in pixels (not normalised by the image size)"
            )
        # The image spans -0.5 .. width - 0.5 with pixel centres at integers.
        if not (-0.5 <= self.cx <= self.width - 0.5 and -0.5 <= self.cy <= self.height - 0.5):
            raise GrasptuneError(
                f"the principal point (cx={self.cx:g}, cy={self.cy:g}) lies outside the "
                f"{self.width} x {self.height} image: cx, cy must be pixels from the top-left "
                "corner"
            )

    @property
    def matrix(self) -> np.ndarray:
        """(3, 3) float64 camera matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def fov(self) -> tuple[float, float]:
        """Horizontal and vertical field of view, radians."""
        return (
            2.0 * float(np.arctan(self.width / (2.0 * self.fx))),
            2.0 * float(np.arctan(self.height / (2.0 * self.fy))),
        )

    def resized(self, width: int, height: int) -> Intrinsics:
        """The same field of view at another resolution."""
        sx, sy = width / self.width, height / self.height
        return Intrinsics(
            int(width),
            int(height),
            self.fx * sx,
            self.fy * sy,
            (self.cx + 0.5) * sx - 0.5,
            (self.cy + 0.5) * sy - 0.5,
        )

    def to_dict(self) -> dict:
        return {
            "width": int(self.width),
            "height": int(self.height),
            "fx": float(self.fx),
            "fy": float(self.fy),
            "cx": float(self.cx),
            "cy": float(self.cy),
        }


#: An Intel RealSense D435's colour stream at 640 × 480 (depth aligned to it): about 69° × 42°
#: field of view per the D400 datasheet (Intel doc. 337029); the focal length is the usual
#: factory calibration at that resolution (about 615 px).
D435_COLOUR_640 = Intrinsics(640, 480, 615.0, 615.0, 319.5, 239.5)


def pixel_rays(intrinsics: Intrinsics) -> np.ndarray:
    """Direction through every pixel centre with unit z: (H, W, 3) float64, camera frame.

    A point at depth z along the ray of pixel (v, u) is ``z * rays[v, u]``.
    """
    u = (np.arange(intrinsics.width) - intrinsics.cx) / intrinsics.fx
    v = (np.arange(intrinsics.height) - intrinsics.cy) / intrinsics.fy
    uu, vv = np.meshgrid(u, v)
    return np.stack([uu, vv, np.ones_like(uu)], axis=-1)


def project(points: np.ndarray, intrinsics: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Pixel coordinates of camera-frame points (the inverse of :func:`pixel_rays`).

    Args:
        points: (..., 3) float, metres, camera frame (OpenCV: z forward).
        intrinsics: the camera.

    Returns:
        u, v: (...) float64 column and row, pixels (pixel centres at integers); non-finite for
        points at z = 0, meaningless behind the camera (z < 0): callers test z first.
    """
    z = points[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = intrinsics.fx * points[..., 0] / z + intrinsics.cx
        v = intrinsics.fy * points[..., 1] / z + intrinsics.cy
    return u, v


def back_project(depth: np.ndarray, intrinsics: Intrinsics, camera_to_world: np.ndarray):
    """Points of the valid pixels of one depth image.

    Args:
        depth: (H, W) float, metres along the optical axis, 0 where invalid.
        intrinsics: the camera of the image.
        camera_to_world: (4, 4) float, the camera's pose.

    Returns:
        (M, 3) float64 points, metres, world frame, for the M pixels with depth > 0.
    """
    valid = depth > 0
    points = pixel_rays(intrinsics)[valid] * depth[valid][:, None]  # (M, 3) camera frame
    return points @ camera_to_world[:3, :3].T + camera_to_world[:3, 3]


#: A rotation this close to orthonormal (largest entry of |RᵀR − I|) is taken to be one written
#: with few decimals (3 decimals give up to about 1e-3) and replaced by the nearest rotation
#: (:func:`nearest_rigid`); further off it is refused as scaled or sheared.
ROUNDED_ROTATION_TOLERANCE = 5e-3


def nearest_rigid(poses: np.ndarray) -> np.ndarray:
    """(N, 4, 4) or (4, 4) poses with each rotation that is not rigid (past
    :data:`RIGID_TOLERANCE`) but within :data:`ROUNDED_ROTATION_TOLERANCE` of a rotation (det > 0)
    replaced by the nearest rotation (SVD); every other pose unchanged, bit for bit."""
    poses = np.array(poses, dtype=float)
    if poses.shape[-2:] != (4, 4) or not np.isfinite(poses).all():
        return poses
    flat = poses.reshape(-1, 4, 4)
    rotations = flat[:, :3, :3]
    error = np.abs(np.swapaxes(rotations, 1, 2) @ rotations - np.eye(3)).max(axis=(1, 2))
    rounded = (error > RIGID_TOLERANCE) & (error <= ROUNDED_ROTATION_TOLERANCE)
    rounded &= np.linalg.det(rotations) > 0
    if rounded.any():
        left, _, right = np.linalg.svd(rotations[rounded])
        flat[rounded, :3, :3] = left @ right
    return flat.reshape(poses.shape)


def check_no_distortion(values: dict, keys, where) -> None:
    """Refuse nonzero distortion coefficients under any of ``keys`` of ``values`` (a list of
    numbers, or a ``{data: [...]}`` matrix): grasptune's cameras are pinholes, so the depth must
    come rectified."""
    for key in keys:
        coefficients = values.get(key)
        if coefficients is None:
            continue
        data = coefficients.get("data", []) if isinstance(coefficients, dict) else coefficients
        try:
            numbers = np.asarray(data, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise GrasptuneError(
                f"{where}: '{key}' must be numbers, got {coefficients!r}"
            ) from None
        if np.any(numbers != 0.0):
            raise GrasptuneError(
                f"{where}: the camera has distortion ('{key}' = {numbers.tolist()}); the depth "
                "images must be rectified (depth aligned to an undistorted stream): give the "
                f"camera of the rectified or aligned stream, whose '{key}' is all zeros"
            )


def check_camera_in_metres(camera_to_base: np.ndarray) -> None:
    """Refuse a (4, 4) camera pose whose camera lies farther than :data:`MAX_METRES` from the
    base: its translation is in millimetres."""
    distance = float(np.linalg.norm(np.asarray(camera_to_base, dtype=float)[:3, 3]))
    if distance > MAX_METRES:
        raise GrasptuneError(
            f"the camera is {distance:.4g} m from the base: the translation looks like "
            "millimetres; a pose must be in metres (divide the translation by 1000)"
        )


def check_rigid(poses: np.ndarray, what: str = "pose") -> None:
    """Refuse anything that is not a finite 4×4 rigid transform (rotation with det +1).

    Args:
        poses: (N, 4, 4) float.
        what: how the message names one pose, e.g. ``"frame"``.
    """
    poses = np.asarray(poses, dtype=float)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4):
        raise GrasptuneError(f"each {what} must be a 4x4 matrix, got shape {poses.shape[1:]}")
    for i, pose in enumerate(poses):
        if not np.isfinite(pose).all():
            raise GrasptuneError(f"{what} {i} has NaN or infinite entries")
        if not np.allclose(pose[3], [0.0, 0.0, 0.0, 1.0], atol=RIGID_TOLERANCE):
            raise GrasptuneError(f"{what} {i}: the last row must be 0 0 0 1, got {pose[3]}")
        rotation = pose[:3, :3]
        error = float(np.abs(rotation.T @ rotation - np.eye(3)).max())
        det = float(np.linalg.det(rotation))
        if error > RIGID_TOLERANCE or abs(det - 1.0) > RIGID_TOLERANCE:
            kind = "a reflection" if det < 0 else "scaled or sheared"
            raise GrasptuneError(
                f"{what} {i} is not a rigid transform ({kind}: |RᵀR - I| = {error:.2g}, "
                f"det R = {det:.4g}); poses must be rotations and translations in metres"
            )


def opengl_to_opencv(camera_to_world: np.ndarray) -> np.ndarray:
    """Convert (N, 4, 4) or (4, 4) camera poses between the OpenGL and OpenCV camera frames."""
    return np.asarray(camera_to_world, dtype=float) @ GL_FROM_CV


def invert_rigid(poses: np.ndarray) -> np.ndarray:
    """Inverse of (..., 4, 4) rigid transforms."""
    rotation = np.swapaxes(poses[..., :3, :3], -1, -2)
    out = np.zeros_like(poses, dtype=float)
    out[..., :3, :3] = rotation
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", rotation, poses[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def look_at(eyes: np.ndarray, target: np.ndarray, up: np.ndarray | None = None) -> np.ndarray:
    """Camera poses at ``eyes`` looking at ``target``, image "up" towards ``up``.

    Args:
        eyes: (N, 3) camera centres, metres, world frame.
        target: (3,) the point on every optical axis, metres, world frame.
        up: (3,) world direction that appears upwards in the images; default +z.

    Returns:
        (N, 4, 4) float64 ``camera_to_world`` in the OpenCV camera frame (z forward, y down).
    """
    eyes = np.asarray(eyes, dtype=float).reshape(-1, 3)
    up = np.array([0.0, 0.0, 1.0]) if up is None else np.asarray(up, dtype=float)
    forward = np.asarray(target, dtype=float) - eyes  # (N, 3) camera z
    norm = np.linalg.norm(forward, axis=1, keepdims=True)
    if np.any(norm < 1e-9):
        raise GrasptuneError("a camera cannot be placed at the point it looks at")
    forward /= norm
    right = np.cross(forward, up)  # camera x
    right_norm = np.linalg.norm(right, axis=1, keepdims=True)
    if np.any(right_norm < 1e-6):
        raise GrasptuneError("a camera looking straight along 'up' has no defined image up")
    right /= right_norm
    down = np.cross(forward, right)  # camera y
    poses = np.tile(np.eye(4), (len(eyes), 1, 1))
    poses[:, :3, 0], poses[:, :3, 1], poses[:, :3, 2] = right, down, forward
    poses[:, :3, 3] = eyes
    return poses
