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

    def tilt(self, up: np.ndarray | None = None) -> float:
        """Angle between the normal and ``up`` (3,) (default +z), radians."""
        up = np.array([0.0, 0.0, 1.0]) if up is None else np.asarray(up, dtype=float)
        cosine = float(np.dot(self.normal, up) / np.linalg.norm(up))
        return float(np.arccos(np.clip(cosine, -1.0, 1.0)))
