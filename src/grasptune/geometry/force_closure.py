"""Two-contact force closure with Coulomb friction (PointNetGPD / Dex-Net / GraspNet test).

A grasp with point contacts c1, c2 and outward surface normals n1, n2 is force-closed at friction
μ when, at both contacts, the angle between the inward normal and the line joining the contacts is
at most arctan μ (Nguyen's two-finger condition). The smallest such μ is therefore
``tan(max(α1, α2))``; the sweep labels of PointNetGPD and GraspNet derive from it.
"""

from __future__ import annotations

import numpy as np


def contact_angles(contacts: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Angle at each contact between the inward normal and the contact line, radians.

    Args:
        contacts: (N, 2, 3) contact points, metres, any common frame.
        normals: (N, 2, 3) outward unit surface normals at the contacts.

    Returns:
        (N, 2) angles in [0, π]; a degenerate grasp (coincident contacts) gets π.
    """
    line = contacts[:, 1] - contacts[:, 0]  # (N, 3), from contact 0 to contact 1
    length = np.linalg.norm(line, axis=-1)
    direction = np.divide(line, length[:, None], out=np.zeros_like(line), where=length[:, None] > 0)
    # At contact 0 the force pushes towards contact 1 (along +direction), at contact 1 along
    # -direction; the inward normals are -n.
    cos0 = np.sum(-normals[:, 0] * direction, axis=-1)
    cos1 = np.sum(normals[:, 1] * direction, axis=-1)
    angles = np.arccos(np.clip(np.stack([cos0, cos1], axis=-1), -1.0, 1.0))
    angles[length <= 0] = np.pi
    return angles


def min_friction(contacts: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Smallest friction coefficient at which each grasp is force-closed: (N,) float.

    ``inf`` when no friction suffices (a contact angle of 90° or more).
    """
    worst = contact_angles(contacts, normals).max(axis=-1)
    with np.errstate(over="ignore"):
        mu = np.tan(worst)
    return np.where(worst < np.pi / 2, mu, np.inf)


def sweep_labels(min_mu: np.ndarray, sweep: np.ndarray) -> np.ndarray:
    """Label each grasp with the smallest sweep value at which it is force-closed.

    Args:
        min_mu: (N,) minimal friction coefficients (``inf`` allowed).
        sweep: (S,) friction values, any order.

    Returns:
        (N,) float labels; -1 where the grasp is not force-closed at the largest value.
    """
    levels = np.sort(np.asarray(sweep, dtype=float))
    # A tiny tolerance so that a grasp exactly at a level (up to rounding) gets that level.
    index = np.searchsorted(levels, np.asarray(min_mu) - 1e-9, side="left")
    labels = np.full(len(min_mu), -1.0)
    ok = index < len(levels)
    labels[ok] = levels[index[ok]]
    return labels


#: :func:`graspnet_score` of a grasp that is not force-closed at the sweep's largest μ: below
#: every labelled grasp's (0.9 at μ = 0.2 down to −0.1 at μ = 1.2).
UNLABELLED_GRASPNET_SCORE = -1.0


def graspnet_score(labels: np.ndarray) -> np.ndarray:
    """GraspNet's training score 1.1 − μ for labelled grasps, :data:`UNLABELLED_GRASPNET_SCORE`
    where the label is -1, so that the score orders every force-closed grasp above every other
    (a fill of 0 would rank them above the grasps labelled μ = 1.2): (N,)."""
    return np.where(labels > 0, 1.1 - labels, UNLABELLED_GRASPNET_SCORE)
