"""The rescored grasp quality: force closure × closing symmetry × how little the object moved.

``score = held · q_fc · w · m`` with

- ``q_fc = 1 − μ_min / μ_max`` (μ_max = 2, the largest labelled friction): 1 for a grasp that
  holds without friction, 0 at the edge of what is labelled force-closed;
- ``w = 1 − |d1 − d2| / W``, the closing-asymmetry weight of ``DESIGN.md``;
- ``m = max(0, 1 − (close_shift + slip) / W)``: the method's reweighting by how far the object
  moved relative to the gripper width, during the close and relative to the hand during the move;
- ``held``: 0 for every failed trial (pushed, turned, dropped, ...); the file keeps them all.
  The fine-tuning labels (:mod:`grasptune.learn.labels`) are stricter about which failures
  count: only trials that lost the object make a grasp bad there.

Each factor is in [0, 1], so the score is too; a failed trial scores exactly 0.
"""

from __future__ import annotations

import numpy as np

from grasptune.constants import MAX_LABELLED_FRICTION
from grasptune.types import TrialOutcomes


def force_closure_quality(min_friction: np.ndarray) -> np.ndarray:
    """(N,) static quality in [0, 1] from the minimal friction coefficient (N,)."""
    return np.clip(1.0 - np.asarray(min_friction, dtype=float) / MAX_LABELLED_FRICTION, 0.0, 1.0)


def motion_weight(outcomes: TrialOutcomes, max_opening: float) -> np.ndarray:
    """(N,) 1 − (close_shift + slip) / W, clipped to [0, 1]."""
    moved = outcomes.close_shift + outcomes.slip
    return np.clip(1.0 - moved / max_opening, 0.0, 1.0)


def rescore(
    min_friction: np.ndarray,
    asymmetry_weight: np.ndarray,
    outcomes: TrialOutcomes,
    max_opening: float,
) -> np.ndarray:
    """(N,) rescored quality in [0, 1]; 0 for every trial that did not hold."""
    score = (
        force_closure_quality(min_friction)
        * np.clip(asymmetry_weight, 0.0, 1.0)
        * motion_weight(outcomes, max_opening)
    )
    return np.where(outcomes.held, score, 0.0)
