"""Tests against the true, posed object mesh: collisions of a hand, force closure of a grasp, and
which simulated blocks come from the convex decomposition rather than from the object.

Pure array functions shared by the evaluation (its reference scorer and ceiling order) and the
training's table views.
"""

from __future__ import annotations

import numpy as np

TRUTH_SPACING = 0.002
"""Surface sample spacing of the true mesh for the collision tests, metres."""
DECOMPOSITION_BLOCK = "decomposition"
"""Block cause of a hand that hit the object's convex parts where the true mesh is clear."""


def truth_collisions(
    surface: np.ndarray, object_pose: np.ndarray, poses: np.ndarray, boxes: np.ndarray
) -> np.ndarray:
    """Which hands hold a point of the true, posed object in a palm or finger box.

    Args:
        surface: (S, 3) surface samples of the object, metres, object frame
            (:data:`TRUTH_SPACING` apart).
        object_pose: (4, 4) object-to-world.
        poses: (M, 4, 4) grasp poses in the world.
        boxes: (B, 2, 3) the gripper's collision boxes, grasp frame.

    Returns:
        (M,) bool.
    """
    from grasptune.geometry.collision import collides
    from grasptune.geometry.point_grid import build_grid

    if len(poses) == 0:
        return np.zeros(0, dtype=bool)
    truth = build_grid(surface @ object_pose[:3, :3].T + object_pose[:3, 3], 0.005)
    return collides(truth, poses[:, :3, :3], poses[:, :3, 3], boxes)


def min_friction_on_truth(
    poses: np.ndarray, mesh, object_pose: np.ndarray, max_opening: float
) -> np.ndarray:
    """Force closure of each grasp on the true posed mesh: (M,) smallest μ (inf: none).

    The contacts are where each pad's centre line, closing from the open fingers along the
    closing axis, first meets the object (mesh ray casts from both sides).

    Args:
        poses: (M, 4, 4) grasp poses in the world, metres.
        mesh: the object's ``trimesh.Trimesh``, object frame.
        object_pose: (4, 4) object-to-world.
        max_opening: the gripper's W, metres.
    """
    from grasptune.geometry.force_closure import min_friction

    m = len(poses)
    if m == 0:
        return np.zeros(0)
    inverse = np.linalg.inv(object_pose)
    local_rot = inverse[:3, :3] @ poses[:, :3, :3]  # (M, 3, 3) grasp frames in the object frame
    local_origin = poses[:, :3, 3] @ inverse[:3, :3].T + inverse[:3, 3]
    closing = local_rot[:, :, 1]  # (M, 3)
    half = max_opening / 2
    starts = np.concatenate([local_origin - half * closing, local_origin + half * closing])
    directions = np.concatenate([closing, -closing])
    locations, ray_index, triangles = mesh.ray.intersects_location(
        starts, directions, multiple_hits=False
    )
    distance = np.full(2 * m, np.inf)
    contact = np.zeros((2 * m, 3))
    normal = np.zeros((2 * m, 3))
    travel = np.einsum("ij,ij->i", locations - starts[ray_index], directions[ray_index])
    inside = (travel >= 0) & (travel <= max_opening)
    distance[ray_index[inside]] = travel[inside]
    contact[ray_index[inside]] = locations[inside]
    normal[ray_index[inside]] = mesh.face_normals[triangles[inside]]
    mu = min_friction(
        np.stack([contact[:m], contact[m:]], axis=1), np.stack([normal[:m], normal[m:]], axis=1)
    )
    hit = np.isfinite(distance[:m]) & np.isfinite(distance[m:])
    return np.where(hit, mu, np.inf)


def decomposition_blocks(
    blocked_by: list[str],
    poses: np.ndarray,
    surface: np.ndarray,
    object_pose: np.ndarray,
    boxes: np.ndarray,
) -> np.ndarray:
    """Which picks blocked by the object's convex parts are clear of the true mesh there.

    Args:
        blocked_by: (M,) each pick's block cause (:func:`grasptune.sim.tabletop.check_picks`;
            "" when not blocked).
        poses: (M, 4, 4) the grasp poses in the world.
        surface, object_pose, boxes: as :func:`truth_collisions`.

    Returns:
        (M,) bool: blocked at ``object_grasp`` / ``object_pregrasp`` while the open hand at that
        pose holds no point of the true mesh.
    """
    from grasptune.geometry.rotations import pregrasp_pose

    causes = np.asarray(blocked_by, dtype=object)
    at_grasp = causes == "object_grasp"
    at_pre = causes == "object_pregrasp"
    out = np.zeros(len(causes), dtype=bool)
    index = np.flatnonzero(at_grasp | at_pre)
    if not len(index):
        return out
    checked = np.array(poses[index], dtype=float)
    back = at_pre[index]
    checked[back] = pregrasp_pose(checked[back])
    out[index] = ~truth_collisions(surface, object_pose, checked, boxes)
    return out
