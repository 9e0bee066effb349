"""Grasp classes for training, derived from a dataset's scores.

PointNetGPD's three classes from the smallest friction coefficient μ at which a grasp is
force-closed (REFERENCES.md): μ ≥ 1.2 is **bad**, μ ≤ 0.5 is **good**, between is **mid**. A grasp
that is not force-closed at any μ of the sweep (μ > 2 or not finite) is bad as well.

With simulation outcomes (``/scores/sim/<protocol>``), a grasp whose trial failed (dropped,
pushed, turned, blocked, ...) is bad whatever its friction: the physics showed it does not hold
at the force limit. A grasp that held keeps its friction class: holding once at μ = 1 does not
make a μ = 1.9 grasp as robust as a μ = 0.4 one, and the network ranks by class. Grasps beyond a
simulation's ``--limit`` (failure code −1) keep their friction class.

The network's score for ranking candidates is the expected class value
``p_good + 0.5·p_mid`` (0 for certainly bad, 1 for certainly good).
"""

from __future__ import annotations

import numpy as np

CLASS_NAMES = ("bad", "mid", "good")
BAD, MID, GOOD = 0, 1, 2
GOOD_FRICTION = 0.5
"""μ at or below which a grasp is good (PointNetGPD)."""
BAD_FRICTION = 1.2
"""μ at or above which a grasp is bad (PointNetGPD)."""
CLASS_VALUES = np.array([0.0, 0.5, 1.0])
"""Score of each class for ranking: ``score = Σ p_c · value_c``."""
LABEL_SOURCES = ("auto", "friction", "sim")


def friction_classes(min_friction: np.ndarray) -> np.ndarray:
    """PointNetGPD's classes.

    Args:
        min_friction: (N,) float, smallest μ at which each grasp is force-closed (inf/NaN: never).

    Returns:
        (N,) int64 in {BAD, MID, GOOD}.
    """
    mu = np.asarray(min_friction, dtype=float)
    classes = np.full(mu.shape, MID, dtype=np.int64)
    classes[~np.isfinite(mu) | (mu >= BAD_FRICTION)] = BAD
    classes[np.isfinite(mu) & (mu <= GOOD_FRICTION)] = GOOD
    return classes


def sim_classes(min_friction: np.ndarray, failure: np.ndarray) -> np.ndarray:
    """Friction classes with failed simulation trials made bad.

    Args:
        min_friction: (N,) float, as :func:`friction_classes`.
        failure: (N,) int, the simulation's failure code per grasp: 0 held, > 0 failed,
            −1 not simulated (kept at its friction class).
    """
    classes = friction_classes(min_friction)
    classes[np.asarray(failure) > 0] = BAD
    return classes


def class_scores(probabilities: np.ndarray) -> np.ndarray:
    """Ranking score from class probabilities (M, 3) → (M,) in [0, 1]."""
    return np.asarray(probabilities, dtype=float) @ CLASS_VALUES
