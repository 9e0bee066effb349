"""Shape-checked containers for grasps; numpy only, no other dependency."""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np


def _check(name: str, array: np.ndarray, shape: tuple, n: int) -> None:
    expected = tuple(n if s == "N" else s for s in shape)
    if array.shape != expected:
        raise ValueError(f"{name} has shape {array.shape}, expected {expected}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} holds NaN or infinite values")


@dataclass(frozen=True)
class Grasps:
    """N parallel-jaw grasps of one object (grasp frame per ``DESIGN.md``).

    Attributes:
        poses: (N, 4, 4) pose of each grasp frame in the object frame, metres.
        widths: (N,) where the fingers stop, metres: the extent along the closing axis of the
            surface between the pads (pad contacts; with centre-line contacts the distance
            between the two).
        contacts: (N, 2, 3) contact points (finger on −y, finger on +y), metres, object frame.
        normals: (N, 2, 3) outward unit surface normals at the contacts.
        min_friction: (N,) smallest Coulomb μ at which the grasp is force-closed.
        visit: (N,) int, order in which the sampler visited each grasp's candidate.
    """

    poses: np.ndarray
    widths: np.ndarray
    contacts: np.ndarray
    normals: np.ndarray
    min_friction: np.ndarray
    visit: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.poses)
        _check("poses", self.poses, ("N", 4, 4), n)
        _check("widths", self.widths, ("N",), n)
        _check("contacts", self.contacts, ("N", 2, 3), n)
        _check("normals", self.normals, ("N", 2, 3), n)
        _check("min_friction", self.min_friction, ("N",), n)
        _check("visit", self.visit, ("N",), n)

    def __len__(self) -> int:
        return len(self.poses)

    @property
    def rotations(self) -> np.ndarray:
        """(N, 3, 3) grasp rotations, columns (approach x, closing y, z)."""
        return self.poses[:, :3, :3]

    @property
    def origins(self) -> np.ndarray:
        """(N, 3) grasp points (closing-region centres), metres, object frame."""
        return self.poses[:, :3, 3]

    def take(self, index: np.ndarray) -> Grasps:
        """The grasps at ``index`` (an int or bool array), in that order."""
        return Grasps(**{f.name: getattr(self, f.name)[index] for f in fields(self)})

    @staticmethod
    def concatenate(parts: list[Grasps]) -> Grasps:
        """All grasps of ``parts`` in order."""
        if not parts:
            return Grasps.empty()
        return Grasps(
            **{f.name: np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(Grasps)}
        )

    @staticmethod
    def empty() -> Grasps:
        """No grasps."""
        return Grasps(
            np.zeros((0, 4, 4)),
            np.zeros(0),
            np.zeros((0, 2, 3)),
            np.zeros((0, 2, 3)),
            np.zeros(0),
            np.zeros(0, dtype=np.int64),
        )


#: Why a simulated trial failed; index = the code stored in ``TrialOutcomes.failure``.
FAILURE_REASONS = (
    "held",  # not a failure: the object stayed in the hand through the whole move
    "escaped",  # the fingers closed fully: the object slid out while closing, or was missed
    "no_stall",  # the fingers had not stalled on the object by the close timeout
    "pushed",  # closing moved the object past the shift threshold
    "turned",  # closing turned the object past the rotation threshold
    "dropped",  # the object slipped, turned or fell out of the hand during the move
    "unstable",  # the simulation diverged (non-finite or runaway state)
    "blocked",  # the open gripper already intersects the simulated object (its convex parts)
)


@dataclass(frozen=True)
class TrialOutcomes:
    """Outcomes of N simulated grasp trials (``DESIGN.md``, "Simulated outcome").

    Attributes:
        held: (N,) bool, the object is still held after the move.
        failure: (N,) int8, index into :data:`FAILURE_REASONS` (0 when held).
        close_shift: (N,) metres, displacement of the object's centre of mass while closing.
        close_rotation: (N,) radians, rotation of the object while closing.
        slip: (N,) metres, displacement of the centre of mass relative to the hand over the move
            (up to the moment the trial stopped).
        slip_rotation: (N,) radians, rotation of the object relative to the hand over the move.
        sim_time: (N,) seconds of simulated time the trial took.
    """

    held: np.ndarray
    failure: np.ndarray
    close_shift: np.ndarray
    close_rotation: np.ndarray
    slip: np.ndarray
    slip_rotation: np.ndarray
    sim_time: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.held)
        for f in fields(self):
            value = getattr(self, f.name)
            if value.shape != (n,):
                raise ValueError(f"{f.name} has shape {value.shape}, expected ({n},)")
        if not np.array_equal(self.held, self.failure == 0):
            raise ValueError("held must be exactly the trials whose failure code is 0")

    def __len__(self) -> int:
        return len(self.held)

    def take(self, index: np.ndarray) -> TrialOutcomes:
        return TrialOutcomes(**{f.name: getattr(self, f.name)[index] for f in fields(self)})

    @staticmethod
    def concatenate(parts: list[TrialOutcomes]) -> TrialOutcomes:
        return TrialOutcomes(
            **{
                f.name: np.concatenate([getattr(p, f.name) for p in parts])
                for f in fields(TrialOutcomes)
            }
        )

    def reasons(self) -> dict[str, int]:
        """Count of trials per outcome name."""
        counts = np.bincount(self.failure.astype(np.int64), minlength=len(FAILURE_REASONS))
        return {name: int(c) for name, c in zip(FAILURE_REASONS, counts)}
