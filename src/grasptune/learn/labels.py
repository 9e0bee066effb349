"""Grasp classes for training, derived from a dataset's scores.

PointNetGPD's three classes from the smallest friction coefficient μ at which a grasp is
force-closed (REFERENCES.md): μ ≥ 1.2 is **bad**, μ ≤ 0.5 is **good**, between is **mid**. A grasp
that is not force-closed at any μ of the sweep (μ > 2 or not finite) is bad as well.

With simulation outcomes (``/scores/sim/<protocol>``), the grasps that lose the object are
removed from the good ones, as the method removes them:

* **Lost** (:data:`LOST_FAILURES`: escaped, dropped, blocked, unstable): bad whatever the
  friction; the physics showed the object leaves the hand (or the hand cannot get there).
* **Disturbed** (:data:`DISTURBED_FAILURES`: pushed, turned, no_stall) and **held**: their
  friction class. The free-floating trial closes with gravity off, so nothing holds the object
  while the fingers push it; on a table the support and the object's weight resist the push
  (``benchmarks/sim_transfer.py`` compares the free-floating outcomes with tabletop picks:
  ``docs/learning.md``). A held grasp keeps its friction class too: holding once at μ = 1 does
  not make a μ = 1.9 grasp as robust as a μ = 0.4 one, and the network ranks by class.
* Grasps beyond a simulation's ``--limit`` (failure code −1) keep their friction class.

The network's score for ranking candidates is the expected class value
``p_good + 0.5·p_mid`` (0 for certainly bad, 1 for certainly good).
"""

from __future__ import annotations

import numpy as np

from grasptune.types import FAILURE_REASONS

CLASS_NAMES = ("bad", "mid", "good")
BAD, MID, GOOD = 0, 1, 2
GOOD_FRICTION = 0.5
"""μ at or below which a grasp is good (PointNetGPD)."""
BAD_FRICTION = 1.2
"""μ at or above which a grasp is bad (PointNetGPD)."""
CLASS_VALUES = np.array([0.0, 0.5, 1.0])
"""Score of each class for ranking: ``score = Σ p_c · value_c``."""
LABEL_SOURCES = ("auto", "friction", "sim")
LOST_FAILURES = ("escaped", "dropped", "blocked", "unstable")
"""Simulation outcomes that make a grasp bad: the object left the hand, or the hand collides."""
DISTURBED_FAILURES = ("pushed", "turned", "no_stall")
"""Outcomes of a close that moved the free object but did not lose it: friction class kept."""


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
    """Friction classes corrected by the simulation outcomes (the module's rules).

    Args:
        min_friction: (N,) float, as :func:`friction_classes`.
        failure: (N,) int, the simulation's failure code per grasp (index into
            :data:`grasptune.types.FAILURE_REASONS`): 0 held, > 0 failed, −1 not simulated (kept
            at its friction class).
    """
    classes = friction_classes(min_friction)
    classes[lost_object(failure)] = BAD
    return classes


def lost_object(failure: np.ndarray) -> np.ndarray:
    """(N,) bool: the trial's failure code (N,) int is one of :data:`LOST_FAILURES`."""
    return np.isin(np.asarray(failure), [FAILURE_REASONS.index(n) for n in LOST_FAILURES])


def class_scores(probabilities: np.ndarray) -> np.ndarray:
    """Ranking score from class probabilities (M, 3) → (M,) in [0, 1]."""
    return np.asarray(probabilities, dtype=float) @ CLASS_VALUES
