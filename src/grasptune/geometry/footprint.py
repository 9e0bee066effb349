"""How wide a resting object is where a hand would hold it: whether a hand closing
horizontally at its centre of mass can span it at all.

A parallel-jaw hand that approaches from above or from the side closes along a horizontal
axis. Held at the centre of mass, it closes on the part of the object between its pads: the
points within half a pad's width of the vertical plane through the centre of mass that
contains the closing axis. Where that part is wider than the hand opens for *every*
horizontal closing axis (a can lying on its broad face, a bottle lying on its side), no grasp
spans the object's body where its weight is: what remains are grasps on rims, edges and
corners, or far from the centre of mass, whose outcome depends on friction and torque far more
than on which one is picked. The evaluation reports the trials in such poses apart
(``grasptune.evaluation.trials``), so that this gripper limit is not read as a ranking gap.

Measured at the centre of mass rather than over the whole outline, a hammer lying flat is
narrow (its handle or head between the pads) although its outline is 13 cm across.
"""

from __future__ import annotations

import numpy as np

#: Closing axes tried, evenly over half a turn (1° apart).
DIRECTIONS = 180

#: :func:`resting_span` uses every k-th surface sample, at most this many (the extent of a
#: band of pad width changes by less than the samples' spacing).
MAX_POINTS = 4000


def span_at_centre(points: np.ndarray, centre: np.ndarray, band: float) -> float:
    """Narrowest extent of the part of a planar point set between a pair of pads at ``centre``.

    For each of :data:`DIRECTIONS` closing axes d through ``centre``, the points within
    ``band / 2`` of the line through ``centre`` along d (the pads' faces are ``band`` wide
    across d) span some extent along d; the smallest over the axes is returned.

    Args:
        points: (N, 2) points, metres (the object's surface samples projected on the table).
        centre: (2,) where the hand closes, metres.
        band: the pads' width across the closing axis, metres.

    Returns:
        Metres; 0 where no point is finite, inf where no axis's band holds a point (``centre``
        off the points).
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    points = points[np.isfinite(points).all(axis=1)] - np.asarray(centre, dtype=np.float64)
    if not len(points):
        return 0.0
    angles = np.linspace(0.0, np.pi, DIRECTIONS, endpoint=False)
    axes = np.stack([np.cos(angles), np.sin(angles)], axis=1)  # (D, 2) closing axes
    across = np.stack([-axes[:, 1], axes[:, 0]], axis=1)  # (D, 2) along the pads' faces
    along = points @ axes.T  # (N, D)
    between = np.abs(points @ across.T) <= band / 2
    high = np.where(between, along, -np.inf).max(axis=0)
    low = np.where(between, along, np.inf).min(axis=0)
    extent = np.where(between.any(axis=0), high - low, np.inf)
    return float(extent.min())


def resting_span(
    surface: np.ndarray, centre_of_mass: np.ndarray, pose: np.ndarray, band: float
) -> float:
    """:func:`span_at_centre` of a resting object seen from above, metres.

    Args:
        surface: (N, 3) surface samples of the object, metres, object frame (every k-th is
            used, at most :data:`MAX_POINTS`).
        centre_of_mass: (3,) metres, object frame.
        pose: (4, 4) the object's pose in the world, whose z axis is the table's normal.
        band: the pads' width, metres.
    """
    surface = np.asarray(surface, dtype=np.float64).reshape(-1, 3)
    surface = surface[:: max(1, -(-len(surface) // MAX_POINTS))]
    rotation, translation = np.asarray(pose)[:3, :3], np.asarray(pose)[:3, 3]
    world = surface @ rotation.T + translation
    centre = rotation @ np.asarray(centre_of_mass, dtype=np.float64) + translation
    return span_at_centre(world[:, :2], centre[:2], band)
