"""The simulated grasp trial: its physics settings, its phases and its pass/fail thresholds.

A trial (one grasp) runs in two phases, in the object's frame at the start (world = object frame):

1. **Close**, gravity off (so no support surface hides part of the object, as in the method's
   simulation): the hand is held at the grasp pose, the two coupled fingers close at the
   gripper's finger speed with their force capped at ``force_limit`` (newtons per finger), until
   they stall on the object. With gravity off nothing moves before the first finger touches, so
   the free travel is skipped: both fingers start ``PRECLOSE_GAP`` short of the nearer finger's
   first contact (``finger_travel`` of the dataset), already moving at the closing speed. The
   object's displacement and rotation over this phase are ``close_shift`` and ``close_rotation``.
2. **Move**, gravity on (−z of the object frame): the hand lifts the object ``lift_height`` along
   +z in ``lift_time`` with a minimum-jerk profile (peak acceleration 5.77·h/T², 6.4 m/s² by
   default: the object feels 1.7 g, which is the "shake"), then turns it by ``turn_angle`` about
   the world x axis through the grasp point, also minimum-jerk, so that gravity pulls on the grasp
   from a second direction, then holds still for ``hold_time``. The trial records whether the
   object is still between the fingers and how far it moved relative to the hand (``slip``).

The settings follow MuJoCo's advice for preventing slip (``REFERENCES.md``, "MuJoCo grasping
practice"): elliptic friction cones with ``impratio`` 100, condim 4 (torsional friction, which
resists the object turning about the closing axis), the Newton solver with a small tolerance,
2 ms steps (5 ms made grasps slip that hold at 2 ms), multi-point convex collisions so that a
pad resting on a face gets a contact patch rather than a single point.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

from grasptune import defaults
from grasptune.errors import GrasptuneError

#: The fingers start this far short of the nearer finger's first contact, metres. The stored
#: travel comes from surface samples about 3 mm apart, so the true first contact can be up to
#: about that much nearer than the samples say; 4 mm leaves the fingers clear of the surface.
PRECLOSE_GAP = 0.004

#: Added to the full-closure time for the default close timeout: the servo's lag and the settle
#: chunk, seconds.
CLOSE_TIMEOUT_MARGIN = 0.2

#: Default object density, kg/m^3, when neither a mass nor a density is given
#: (:data:`grasptune.defaults.DENSITY`). The real YCB masses of the 20 shared objects over their
#: scanned volumes range from about 70 kg/m^3 (pitcher, hollow) to 12,600 (wrench, steel), with a
#: median near 700; 500 is the middle of the household range (packaging and food 200-1,100), and
#: documented in the README.
DEFAULT_DENSITY = defaults.DENSITY

#: Default Coulomb friction between pads and object (:data:`grasptune.defaults.FRICTION`): 1.0, as
#: in GraspDataGen's simulation and the MuJoCo probe in ``REFERENCES.md`` (rubber pads on
#: household objects: about 0.6-1.2; Menagerie's Robotiq pads use 0.7, DexGraspBench 0.6). Grasps
#: whose minimal friction from force closure exceeds this are squeezed out of the fingers, so the
#: choice moves the held rate: it is an option.
DEFAULT_FRICTION = defaults.FRICTION


#: The SI unit of each length, angle and time field, for messages.
_UNITS = {
    "timestep": " (seconds)",
    "settle_time": " (seconds)",
    "lift_time": " (seconds)",
    "turn_time": " (seconds)",
    "max_close_shift": " (metres)",
    "max_close_rotation": " (radians)",
    "max_slip": " (metres)",
    "max_slip_rotation": " (radians)",
}


@dataclass(frozen=True)
class SimProtocol:
    """Everything that decides a trial's outcome; stored with the results.

    Lengths in metres, angles in radians, times in seconds, forces in newtons.
    """

    force_limit: float | None = None
    """Per finger, newtons; None takes the gripper spec's ``force_limit`` (25 N for the built-in
    grippers, the method's), as ``finger_speed`` does (:meth:`for_gripper`)."""
    friction: float = DEFAULT_FRICTION
    torsional_friction: float = 0.005
    """MuJoCo's torsional coefficient, metres: the radius of the contact patch's friction torque."""
    timestep: float = 0.002
    solver_iterations: int = 50
    solver_tolerance: float = 1e-8
    impratio: float = 100.0
    """Ratio of the friction to the normal constraint's impedance (elliptic cones). MuJoCo's
    soft friction lets a contact under a sideways load creep well inside its friction cone; at
    10 (Menagerie's and DexGraspBench's value) a wedge whose faces lean 28° or more from the
    pads creeps at 2 mm/s or faster at 25 N and μ = 1 and the fingers never stall, although
    Coulomb's law holds it (μ > tan 28° = 0.53). At 100 the wedges of
    ``tests/test_contact_physics.py`` hold when μ > 1.1 tan α and squeeze out when μ <
    0.9 tan α, and trials on scans end sooner (fewer creeping closes run to the timeout)."""
    noslip_iterations: int = 0
    """MuJoCo's post-solve slip correction; 0 keeps the model MJX/Warp-compatible."""
    finger_speed: float | None = None
    """Per finger, m/s; None takes the gripper spec's ``finger_speed``."""
    close_timeout: float | None = None
    """The close phase ends at the latest after this long (fingers that have not stalled by then
    are pushing the object along or being squeezed out). None: the time the gripper takes to
    close fully from open, W / (2 x finger speed), plus ``CLOSE_TIMEOUT_MARGIN`` (1.0 s for the
    Franka hand)."""
    settle_time: float = 0.06
    """Time the fingers must have been stalled, both touching, before the close phase ends."""
    lift_height: float = 0.10
    lift_time: float = 0.3
    turn_angle: float = math.radians(45.0)
    turn_time: float = 0.3
    hold_time: float = 0.1
    max_close_shift: float = defaults.MAX_CLOSE_SHIFT
    """Remove the grasp when closing moves the object further than this (the method's "pushed")."""
    max_close_rotation: float = defaults.MAX_CLOSE_ROTATION
    """Remove the grasp when closing turns the object further than this."""
    max_slip: float = defaults.MAX_SLIP
    """Past this displacement relative to the hand during the move the object is not held."""
    max_slip_rotation: float = defaults.MAX_SLIP_ROTATION
    """Past this rotation relative to the hand during the move the object is not held."""
    name: str = "lift_turn"

    def __post_init__(self) -> None:
        positive = (
            "friction",
            "timestep",
            "solver_iterations",
            "solver_tolerance",
            "impratio",
            "settle_time",
            "lift_time",
            "turn_time",
            "max_close_shift",
            "max_close_rotation",
            "max_slip",
            "max_slip_rotation",
        )
        for field in positive:
            value = getattr(self, field)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise GrasptuneError(
                    f"simulation: {field} must be a positive number{_UNITS.get(field, '')}, "
                    f"not {value}"
                )
        for field in ("torsional_friction", "noslip_iterations", "lift_height", "hold_time"):
            value = getattr(self, field)
            if not (math.isfinite(value) and value >= 0):
                raise GrasptuneError(f"simulation: {field} must be zero or positive, not {value}")
        if self.close_timeout is not None and not (
            math.isfinite(self.close_timeout) and self.close_timeout > 0
        ):
            raise GrasptuneError(
                f"simulation: close_timeout must be positive: {self.close_timeout}"
            )
        if self.force_limit is not None and not (
            isinstance(self.force_limit, int | float)
            and math.isfinite(self.force_limit)
            and self.force_limit > 0
        ):
            raise GrasptuneError(
                f"simulation: force_limit must be a positive number, not {self.force_limit}"
            )
        if self.finger_speed is not None and not (self.finger_speed > 0):
            raise GrasptuneError(f"simulation: finger_speed must be positive: {self.finger_speed}")
        if self.timestep > 0.005:
            raise GrasptuneError(
                f"simulation: timestep {self.timestep} s is too coarse for grasping; "
                "grasps slip at 5 ms steps that hold at 2 ms (use <= 0.005)"
            )
        if self.force_limit is not None and self.force_limit > 1000:
            raise GrasptuneError(f"simulation: force_limit {self.force_limit} N is not a gripper")
        if not (0 <= self.turn_angle <= math.pi):
            raise GrasptuneError("simulation: turn_angle must be within [0, pi] radians")
        if not self.name.replace("_", "").replace("-", "").isalnum():
            raise GrasptuneError(f"simulation: protocol name {self.name!r} must be alphanumeric")

    def for_gripper(self, gripper) -> SimProtocol:
        """This protocol with the force cap it runs with: its own, else the gripper spec's."""
        if self.force_limit is not None:
            return self
        return replace(self, force_limit=float(gripper.force_limit))

    @property
    def group_name(self) -> str:
        """Name of the result group under ``/scores/sim``: the protocol and the force cap used
        (resolve a protocol without one first, :meth:`for_gripper`)."""
        if self.force_limit is None:
            raise ValueError("the protocol's force cap comes from the gripper: use for_gripper")
        return f"{self.name}_{self.force_limit:g}N".replace(".", "p")

    @property
    def move_time(self) -> float:
        """Duration of the move phase: lift, turn, hold."""
        return self.lift_time + self.turn_time + self.hold_time

    def to_dict(self) -> dict:
        return asdict(self)
