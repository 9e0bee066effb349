"""Rotations and orientation sets.

Rotation matrices are (..., 3, 3) float arrays whose *columns* are the rotated frame's axes; for a
grasp the columns are (approach x, closing y, z = x × y), see ``DESIGN.md``.
"""

from __future__ import annotations

import numpy as np

from grasptune.constants import APPROACH_DISTANCE

#: The golden angle, radians: successive Fibonacci-sphere points turn by this about the pole.
GOLDEN_ANGLE = np.pi * (3.0 - np.sqrt(5.0))

#: Rotation by pi about the grasp's approach x: (x, y, z) -> (x, -y, -z). A parallel-jaw grasp and
#: its image under this flip close on the same region of the object.
FLIP_ABOUT_APPROACH = np.diag([1.0, -1.0, -1.0])


def normalize(vectors: np.ndarray) -> np.ndarray:
    """Unit vectors along ``vectors``: (..., 3) -> (..., 3). Zero vectors stay zero."""
    norm = np.linalg.norm(vectors, axis=-1, keepdims=True)
    return np.divide(vectors, norm, out=np.zeros_like(vectors, dtype=float), where=norm > 0)


def fibonacci_sphere(count: int) -> np.ndarray:
    """``count`` unit vectors spread evenly over the sphere (Fibonacci lattice): (count, 3)."""
    if count < 1:
        raise ValueError("count must be >= 1")
    index = np.arange(count) + 0.5
    z = 1.0 - 2.0 * index / count
    radius = np.sqrt(np.clip(1.0 - z * z, 0.0, None))
    phi = GOLDEN_ANGLE * index
    return np.stack([radius * np.cos(phi), radius * np.sin(phi), z], axis=-1)


def perpendicular_basis(axes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors u, v with (axes, u, v) right-handed orthonormal: (N, 3) -> 2 × (N, 3)."""
    axes = normalize(np.asarray(axes, dtype=float))
    helper = np.where(np.abs(axes[:, [2]]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    u = normalize(np.cross(helper, axes))
    v = np.cross(axes, u)
    return u, v


def frames_from_approach_closing(approach: np.ndarray, closing: np.ndarray) -> np.ndarray:
    """Grasp rotations with columns (x, y, z = x × y): (N, 3), (N, 3) -> (N, 3, 3).

    ``closing`` is made orthogonal to ``approach`` (Gram-Schmidt) before use.
    """
    x = normalize(approach)
    y = normalize(closing - np.sum(closing * x, axis=-1, keepdims=True) * x)
    z = np.cross(x, y)
    return np.stack([x, y, z], axis=-1)


def orientation_set(num_directions: int, num_rolls: int, rotation: np.ndarray | None = None):
    """Grasp orientations spread uniformly over SO(3): (num_directions * num_rolls, 3, 3).

    Approach directions x are a Fibonacci lattice on the sphere (uniform on S²) and, about each,
    the closing axis turns through ``num_rolls`` equally spaced angles in [0, 2π). A uniform
    direction times a uniform roll is the Haar (uniform) measure on SO(3) (Hopf fibration).
    ``num_rolls`` must be even so that the set is closed under the 180° flip about the approach.
    ``rotation`` (3, 3), optional, turns the approach directions (a seeded random rotation
    decorrelates the lattice from the object's axes); the rolls are then laid out about each
    turned direction, so the set stays a uniform direction set times uniform rolls.
    """
    if num_rolls < 2 or num_rolls % 2:
        raise ValueError("num_rolls must be an even number >= 2")
    x = fibonacci_sphere(num_directions)
    if rotation is not None:
        x = x @ np.asarray(rotation).T
    u, v = perpendicular_basis(x)
    roll = 2.0 * np.pi * np.arange(num_rolls) / num_rolls
    cos, sin = np.cos(roll)[None, :, None], np.sin(roll)[None, :, None]
    y = cos * u[:, None, :] + sin * v[:, None, :]  # (D, K, 3)
    x = np.broadcast_to(x[:, None, :], y.shape)
    z = np.cross(x, y)
    return np.stack([x, y, z], axis=-1).reshape(-1, 3, 3)


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """One rotation drawn uniformly from SO(3) (uniform unit quaternion): (3, 3)."""
    q = rng.normal(size=4)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def rotate_about_axes(vectors: np.ndarray, axes: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Rodrigues rotation of ``vectors`` (N, 3) about unit ``axes`` (N, 3) by ``angles`` (N,)."""
    cos, sin = np.cos(angles)[:, None], np.sin(angles)[:, None]
    dot = np.sum(axes * vectors, axis=-1, keepdims=True)
    return vectors * cos + np.cross(axes, vectors) * sin + axes * dot * (1.0 - cos)


def rotation_angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle of the rotation taking ``a`` to ``b``, radians: (N, 3, 3), (N, 3, 3) -> (N,)."""
    trace = np.einsum("nij,nij->n", a, b)  # trace(aᵀ b)
    return np.arccos(np.clip((trace - 1.0) / 2.0, -1.0, 1.0))


def grasp_rotation_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle between two grasp orientations modulo the 180° flip about the approach, radians.

    (N, 3, 3), (N, 3, 3) -> (N,). Equals ``min(angle(a, b), angle(a, b @ FLIP_ABOUT_APPROACH))``.
    """
    return np.minimum(rotation_angle(a, b), rotation_angle(a, b @ FLIP_ABOUT_APPROACH))


def poses_from(rotations: np.ndarray, translations: np.ndarray) -> np.ndarray:
    """4×4 homogeneous poses: (N, 3, 3), (N, 3) -> (N, 4, 4)."""
    poses = np.zeros((len(rotations), 4, 4))
    poses[:, :3, :3] = rotations
    poses[:, :3, 3] = translations
    poses[:, 3, 3] = 1.0
    return poses


def points_in_frames(points: np.ndarray, rotations: np.ndarray, origins: np.ndarray) -> np.ndarray:
    """Points expressed in local frames: ``Rᵢᵀ (pᵢ − oᵢ)``.

    Args:
        points: (N, 3) or (3,) points (one shared point), metres, parent frame.
        rotations: (N, 3, 3) frame axes as columns, parent frame.
        origins: (N, 3) frame origins, metres, parent frame.

    Returns:
        (N, 3) the points' coordinates in their frames, metres.
    """
    return np.einsum("nji,nj->ni", rotations, np.asarray(points) - origins)


def pregrasp_pose(
    grasp_pose: np.ndarray, approach_distance: float = APPROACH_DISTANCE
) -> np.ndarray:
    """Pose(s) where the open hand starts: ``grasp_pose`` (4, 4) or (M, 4, 4) moved back along
    its −x by ``approach_distance`` metres."""
    pose = np.array(grasp_pose, dtype=float)
    pose[..., :3, 3] -= approach_distance * pose[..., :3, 0]
    return pose
