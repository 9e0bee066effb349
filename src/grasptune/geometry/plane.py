"""Planes: a table top, a floor. Pure array functions."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Plane:
    """A plane through ``point`` with unit ``normal`` (3,) each, metres, world frame."""

    point: np.ndarray
    normal: np.ndarray

    def height(self, points: np.ndarray) -> np.ndarray:
        """Signed distance of (N, 3) points above the plane along its normal, metres."""
        return (np.asarray(points) - self.point) @ self.normal
