"""How wide an object resting on a table is, seen from above: whether a hand closing
horizontally can span it at all.

A parallel-jaw hand that approaches from above or from the side closes along a horizontal
axis. Where the object's projection on the table is wider than the hand opens in *every*
horizontal direction (a can lying on its broad face, a bottle lying on its side), no horizontal
closing spans its body: what remains are grasps on rims, edges and corners, whose outcome
depends on friction far more than on which one is picked. The evaluation reports the trials in
such poses apart (``grasptune.evaluation.trials``), so that this gripper limit is not read as
a ranking gap.

The narrowest horizontal span is the minimal width of the projection's convex hull, found by
rotating calipers: the minimum over the hull's edges of the largest distance of a hull vertex
from the edge's line.
"""

from __future__ import annotations

import numpy as np


def narrowest_width(points: np.ndarray) -> float:
    """Minimal width of the convex hull of (N, 2) points, in their units (0 when N < 3 or the
    points are collinear)."""
    from scipy.spatial import ConvexHull, QhullError

    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(points) < 3 or not np.isfinite(points).all():
        return 0.0
    try:
        hull = points[ConvexHull(points).vertices]  # counter-clockwise
    except QhullError:  # collinear or coincident points
        return 0.0
    edges = np.roll(hull, -1, axis=0) - hull  # (H, 2)
    lengths = np.linalg.norm(edges, axis=1)
    normals = np.stack([edges[:, 1], -edges[:, 0]], axis=1) / lengths[:, None]  # outward
    # depth[v, e]: how far vertex v lies behind edge e's line (all of the hull is behind it)
    depth = np.einsum("ek,vek->ve", normals, hull[None, :, :] - hull[:, None, :])
    return float(depth.max(axis=0).min())


def narrowest_horizontal_span(vertices: np.ndarray, pose: np.ndarray) -> float:
    """Narrowest width of an object's projection on the table (the world's x-y plane), metres.

    Args:
        vertices: (N, 3) the object's vertices, metres, object frame.
        pose: (4, 4) the object's pose in the world, whose z axis is the table's normal.
    """
    vertices = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    pose = np.asarray(pose, dtype=np.float64)
    world = vertices @ pose[:3, :3].T + pose[:3, 3]
    return narrowest_width(world[:, :2])
