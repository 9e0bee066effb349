"""The MuJoCo scene of a grasp trial: the object as convex parts and the gripper from its spec.

Layout (MJCF, built as text so that ``Scene.xml`` can be saved and opened in MuJoCo's viewer):

- ``object``: a free body at the object frame, one mesh geom per convex part, with the mass,
  centre of mass and inertia of the watertight mesh at the chosen density (not of the parts,
  which overlap and bulge slightly).
- ``hand``: a free body whose frame is the grasp frame (x approach, y closing, z finger width),
  held by a stiff weld to the mocap body ``target``: moving the target moves the hand as a
  position-controlled arm would. The palm is a box behind the fingers.
- ``left`` / ``right`` fingers: children of the hand, each one box (``GripperSpec.boxes``) on a
  slide joint along ±y, 0 = open. An equality constraint couples them, as the Franka hand's and
  the Robotiq's mechanisms do, and one velocity actuator on the tendon ``left + right`` drives
  them: it closes at the finger speed and its force is capped at ``force_limit`` — the tendon's
  unit coefficients put the whole actuator force on each finger, so the cap is per finger. The
  fingers carry gravity compensation (the drive holds them, not gravity).
- touch sensors on each pad give the normal force per finger.

Collision filtering: gripper geoms (contype 2, conaffinity 1) collide with the object (contype 1,
conaffinity 2) and not with each other.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass

import numpy as np
import trimesh

from grasptune.constants import DENSITY_RANGE, MASS_RANGE, MIN_SIMULATED_MASS
from grasptune.errors import GrasptuneError
from grasptune.gripper import GripperSpec
from grasptune.sim.decompose import ConvexParts
from grasptune.sim.protocol import CLOSE_TIMEOUT_MARGIN, SimProtocol

#: Mass of each finger, kg (a Franka finger is about 15 g; the Robotiq's links weigh more).
FINGER_MASS = 0.03

#: Mass of the hand body, kg (Franka Hand: 0.73 kg with fingers, datasheet). It is moved through
#: a stiff weld to a mocap target rather than being the mocap body itself: MuJoCo gives mocap
#: bodies zero velocity, so friction against fingers on a mocap hand would drag the object
#: backwards every step of a motion; a welded free body has the real velocity.
HAND_MASS = 0.7

#: Lead of the servo's target over the closing travel (tendon length, metres) at which the
#: force reaches the cap; the stiffness is ``force_limit / SERVO_LAG``. 5 mm keeps the servo's
#: natural period (about 25 ms with these fingers) well above the timestep.
SERVO_LAG = 0.005

#: The servo's damping caps the fingers' speed at this multiple of the finger speed, whatever the
#: target's lead: after the object has held the fingers back, a stiff servo would otherwise
#: surge to catch up with its target and throw the free-floating object out of the hand.
SURGE_FACTOR = 2.0

#: Finger-joint armature, kg: regularises the light coupled fingers (MuJoCo Menagerie grippers
#: use similar values).
FINGER_ARMATURE = 0.005

#: Contact stiffness: time constant 2 timesteps (MuJoCo's stability bound), damping ratio 1.
#: Menagerie's Robotiq pads use 0.004 s.
SOLREF_STEPS = 2.0


@dataclass(frozen=True)
class ObjectInertia:
    """Mass properties of the object, object frame.

    Attributes:
        mass: kg.
        com: (3,) centre of mass, metres.
        inertia: (3, 3) inertia tensor about the centre of mass, kg m^2.
        density: kg/m^3.
    """

    mass: float
    com: np.ndarray
    inertia: np.ndarray
    density: float


def object_inertia(
    mesh: trimesh.Trimesh, *, mass: float | None = None, density: float | None = None
) -> ObjectInertia:
    """Mass properties of a (watertight) mesh from a mass or a density, uniform solid."""
    volume = float(abs(mesh.volume))
    if not np.isfinite(volume) or volume <= 0:
        raise GrasptuneError("the object mesh has no volume; it cannot be given a mass")
    if mass is not None and density is not None:
        raise GrasptuneError("give the object's mass or its density, not both")
    if mass is not None:
        check_mass(mass, volume)
        density = mass / volume
    elif density is not None:
        low, high = DENSITY_RANGE
        if not (np.isfinite(density) and low <= density <= high):
            raise GrasptuneError(
                f"object density must be in [{low:g}, {high:g}] kg/m^3, not {density}"
            )
        mass = density * volume
    else:
        raise GrasptuneError("object_inertia needs a mass or a density")
    if mass < MIN_SIMULATED_MASS:
        raise GrasptuneError(
            f"the object weighs {mass * 1000:.2g} g, less than the {MIN_SIMULATED_MASS * 1000:g} g "
            "the trial's physics resolves (lighter objects' trials turn unstable or never "
            f"stall); give --mass {MIN_SIMULATED_MASS:g} to simulate it as a "
            f"{MIN_SIMULATED_MASS * 1000:g} g object"
        )
    work = mesh.copy()
    if work.volume < 0:
        work.invert()
    work.density = 1.0
    # trimesh's moment_inertia is about the centre of mass, for density 1.
    inertia = np.asarray(work.moment_inertia, dtype=float) * density
    com = np.asarray(work.center_mass, dtype=float)
    return ObjectInertia(float(mass), com, inertia, float(density))


def check_mass(mass: float, volume: float | None = None) -> None:
    """Refuse a mass (kg) outside :data:`~grasptune.constants.MASS_RANGE`, or one that over the
    object's ``volume`` (m^3) implies a density outside
    :data:`~grasptune.constants.DENSITY_RANGE` (a mass in grams, a mesh of another size)."""
    low, high = MASS_RANGE
    if not (isinstance(mass, numbers.Real) and np.isfinite(mass) and low <= mass <= high):
        raise GrasptuneError(f"object mass must be in [{low:g}, {high:g}] kg, not {mass}")
    if volume is None or not volume > 0:
        return
    density = mass / volume
    least, most = DENSITY_RANGE
    if not least <= density <= most:
        what = "denser than any metal" if density > most else "lighter than air"
        raise GrasptuneError(
            f"a mass of {mass:g} kg over the object's {volume * 1e6:.3g} cm^3 is a density of "
            f"{density:,.0f} kg/m^3, {what}: is the mass in kilograms (grams / 1000) and the "
            "mesh of the object's size?"
        )


@dataclass(frozen=True)
class Scene:
    """A compiled trial scene and the indices the trial runner needs."""

    xml: str
    model: object
    """``mujoco.MjModel``."""
    inertia: ObjectInertia
    gripper: GripperSpec
    protocol: SimProtocol
    finger_speed: float
    num_parts: int
    servo_stiffness: float
    """N per metre of tendon error."""
    servo_damping: float
    """N per m/s of tendon velocity."""

    @property
    def max_target(self) -> float:
        """Largest servo target (tendon length): fully closed plus twice the saturating lead."""
        return self.gripper.max_opening + 2 * SERVO_LAG

    @property
    def close_timeout(self) -> float:
        """Longest close phase, seconds (the protocol's, or full closure from open plus margin)."""
        if self.protocol.close_timeout is not None:
            return self.protocol.close_timeout
        return self.gripper.max_opening / (2 * self.finger_speed) + CLOSE_TIMEOUT_MARGIN

    @property
    def ramp_lead(self) -> float:
        """Lead of the servo target over the travel while closing freely (steady-state tracking
        error of the ramp, kv * v / kp), metres of tendon; the ramp starts with it, so fingers
        that start moving at the finger speed keep that speed."""
        return self.servo_damping * self.closing_velocity / self.servo_stiffness

    @property
    def closing_velocity(self) -> float:
        """Tendon velocity while closing (both fingers), m/s."""
        return 2.0 * self.finger_speed


def _box_inertia(mass: float, size: np.ndarray) -> np.ndarray:
    """Principal moments of a solid box of full ``size`` (3,) metres, kg m^2."""
    x, y, z = np.square(size)
    return mass / 12.0 * np.array([y + z, x + z, x + y])


def _floats(values) -> str:
    return " ".join(f"{v:.9g}" for v in np.ravel(values))


def _box(name: str, lo: np.ndarray, hi: np.ndarray, extra: str = "", tag: str = "geom") -> str:
    """An MJCF box ``geom`` (or ``site``) spanning corners ``lo``..``hi`` (3,), metres."""
    centre, half = (lo + hi) / 2, (hi - lo) / 2
    return (
        f'<{tag} name="{name}" type="box" pos="{_floats(centre)}" size="{_floats(half)}" {extra}/>'
    )


def build_scene(
    parts: ConvexParts,
    inertia: ObjectInertia,
    gripper: GripperSpec,
    protocol: SimProtocol,
) -> Scene:
    """Compile the trial scene; raises :class:`GrasptuneError` when MuJoCo rejects it."""
    import mujoco

    protocol = protocol.for_gripper(gripper)  # the scene records the force cap it runs with
    speed = protocol.finger_speed or gripper.finger_speed
    force = protocol.force_limit
    kp = force / SERVO_LAG
    max_target = gripper.max_opening + 2 * SERVO_LAG
    kv = force / (SURGE_FACTOR * 2 * speed)
    boxes = gripper.boxes().collision  # (3, 2, 3): palm, left, right, grasp frame
    solref = f"{SOLREF_STEPS * protocol.timestep:.6g} 1"
    friction = f"{protocol.friction:.6g} {protocol.torsional_friction:.6g} 0.0001"
    meshes = "\n    ".join(
        f'<mesh name="part{i}" vertex="{_floats(v)}"/>' for i, v in enumerate(parts.vertices)
    )
    part_geoms = "\n      ".join(
        f'<geom name="part{i}" type="mesh" mesh="part{i}" class="object"/>'
        for i in range(len(parts))
    )
    half_open = gripper.max_opening / 2
    # Touch sites: the whole inner face of each finger box (palm face to tip, not only the pad,
    # because the box's inner face is flat), 2 mm deeper and wider on every side, so that contact
    # points on the face's edges count.
    face_lo = np.array([gripper.finger_base_x - 0.002, 0.0, -gripper.pad_width / 2 - 0.002])
    face_hi = np.array([gripper.pad_length / 2 + 0.002, 0.0, gripper.pad_width / 2 + 0.002])
    left_site_lo = face_lo + np.array([0, -half_open - 0.002, 0])
    left_site_hi = face_hi + np.array([0, -half_open + 0.002, 0])
    right_site_lo = face_lo + np.array([0, half_open - 0.002, 0])
    right_site_hi = face_hi + np.array([0, half_open + 0.002, 0])

    def finger(name, axis, box, site_lo, site_hi):
        """A finger body: slide joint (0 = open) along ``axis``, its box and its touch site."""
        return f"""<body name="{name}" gravcomp="1">
        <joint name="{name}" type="slide" axis="{axis}" range="0 {half_open:.9g}"
               armature="{FINGER_ARMATURE}"/>
        <inertial pos="{_floats((box[0] + box[1]) / 2)}" mass="{FINGER_MASS}"
                  diaginertia="1e-5 1e-5 1e-5"/>
        {_box(name, box[0], box[1], 'class="gripper"')}
        {_box(f"{name}_pad", site_lo, site_hi, tag="site")}
      </body>"""

    com = inertia.com
    i = inertia.inertia
    full = [i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]]
    noslip = (
        f' noslip_iterations="{protocol.noslip_iterations}"' if protocol.noslip_iterations else ""
    )
    xml = f"""<mujoco model="grasptune_trial">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{protocol.timestep:.6g}" integrator="implicitfast" cone="elliptic"
          impratio="{protocol.impratio:.6g}" solver="Newton"
          iterations="{protocol.solver_iterations}" tolerance="{protocol.solver_tolerance:.3g}"
          {noslip} gravity="0 0 -9.81">
    <flag autoreset="disable"/>
  </option>
  <size memory="16M"/>
  <default>
    <geom condim="4" friction="{friction}" solref="{solref}" solimp="0.95 0.99 0.001"/>
    <default class="object"><geom contype="1" conaffinity="2" rgba="0.8 0.6 0.3 1"/></default>
    <default class="gripper"><geom contype="2" conaffinity="1" rgba="0.3 0.3 0.35 1"/></default>
  </default>
  <asset>
    {meshes}
  </asset>
  <worldbody>
    <body name="object">
      <freejoint name="object"/>
      <inertial pos="{_floats(com)}" mass="{inertia.mass:.9g}" fullinertia="{_floats(full)}"/>
      {part_geoms}
    </body>
    <body name="target" mocap="true"/>
    <body name="hand" gravcomp="1">
      <freejoint name="hand"/>
      <inertial pos="{_floats((boxes[0, 0] + boxes[0, 1]) / 2)}" mass="{HAND_MASS}"
                diaginertia="{_floats(_box_inertia(HAND_MASS, boxes[0, 1] - boxes[0, 0]))}"/>
      {_box("palm", boxes[0, 0], boxes[0, 1], 'class="gripper"')}
      {finger("left", "0 1 0", boxes[1], left_site_lo, left_site_hi)}
      {finger("right", "0 -1 0", boxes[2], right_site_lo, right_site_hi)}
    </body>
  </worldbody>
  <equality>
    <weld body1="target" body2="hand" relpose="0 0 0 1 0 0 0" solref="{solref}"/>
    <joint joint1="left" joint2="right" solref="{solref}"/>
  </equality>
  <tendon>
    <fixed name="grip"><joint joint="left" coef="1"/><joint joint="right" coef="1"/></fixed>
  </tendon>
  <actuator>
    <position name="grip" tendon="grip" kp="{kp:.9g}" kv="{kv:.9g}"
              forcerange="{-force:.9g} {force:.9g}" ctrlrange="0 {max_target:.9g}"/>
  </actuator>
  <sensor>
    <touch name="left_touch" site="left_pad"/>
    <touch name="right_touch" site="right_pad"/>
  </sensor>
</mujoco>
"""
    try:
        model = mujoco.MjModel.from_xml_string(xml)
    except ValueError as exc:
        raise GrasptuneError(f"MuJoCo rejected the trial scene: {exc}") from exc
    return Scene(xml, model, inertia, gripper, protocol, speed, len(parts), kp, kv)
