"""Unit quaternions in MuJoCo's order (w, x, y, z), vectorised over leading axes."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def from_matrix(rotations: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices -> (..., 4) quaternions (w, x, y, z), w >= 0."""
    shape = rotations.shape[:-2]
    xyzw = Rotation.from_matrix(rotations.reshape(-1, 3, 3)).as_quat()
    wxyz = np.concatenate([xyzw[:, 3:], xyzw[:, :3]], axis=1)
    wxyz *= np.where(wxyz[:, :1] < 0, -1.0, 1.0)
    return wxyz.reshape(*shape, 4)


def multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b of (..., 4) quaternions (rotation b, then a)."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def conjugate(q: np.ndarray) -> np.ndarray:
    """Inverse of (..., 4) unit quaternions."""
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate (..., 3) vectors by (..., 4) unit quaternions."""
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def angle(q: np.ndarray) -> np.ndarray:
    """Rotation angle in [0, pi] radians of (..., 4) unit quaternions."""
    w = np.abs(q[..., 0]) / np.maximum(np.linalg.norm(q, axis=-1), 1e-300)
    return 2.0 * np.arccos(np.clip(w, 0.0, 1.0))


def about_x(angles: np.ndarray) -> np.ndarray:
    """(...,) angles about the x axis, radians -> (..., 4) quaternions."""
    half = 0.5 * np.asarray(angles, dtype=float)
    zero = np.zeros_like(half)
    return np.stack([np.cos(half), np.sin(half), zero, zero], axis=-1)
