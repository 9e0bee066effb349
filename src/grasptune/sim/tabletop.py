"""Picking an object off a table in MuJoCo: the stand-in for the paper's real-robot grasps.

The object rests on a table (the plane z = 0 of the world; the table is a static box below it) in
a random stable pose (:func:`sample_resting_pose`), is let to come to rest (:func:`settle`), and a
grasp pose in the world, chosen elsewhere, is executed (:func:`execute_grasp`):

1. **Check**: the open hand at the pre-grasp pose (the grasp pose moved back ``APPROACH_DISTANCE``
   along the grasp frame's −x) and at the grasp pose must not intersect the table or the object
   deeper than ``BLOCK_DEPTH``; else the trial ends as ``blocked`` without being stepped.
2. **Approach**: the mocap target moves the open hand along the grasp frame's x to the grasp pose,
   minimum-jerk over ``APPROACH_DISTANCE / APPROACH_SPEED``. Contacts on the way may push the
   object (as a real arm would); a hand that meets the table on the way is ``blocked`` too.
3. **Close**: the coupled fingers close at the gripper's finger speed, their force capped at the
   protocol's ``force_limit`` (per finger), until they stall on the object (both pads touching,
   force saturated, fingers still, for the protocol's ``settle_time``), close fully on nothing
   (``missed``) or the close timeout passes (then the lift decides).
4. **Lift**: the hand rises ``LIFT_HEIGHT`` straight up (world +z), minimum-jerk over
   ``LIFT_TIME``, then holds still for ``HOLD_TIME``. The fingers keep squeezing at the cap.

Success (``held``): the object's centre of mass rose at least ``LIFT_FRACTION`` of the lift and
both pads still touch it at the end. Otherwise ``dropped``. Gravity acts on the object throughout
(unlike the dataset's trial in :mod:`grasptune.sim.trial`, there is a real support surface).

Outcome reasons (:data:`PICK_REASONS`): ``held`` (success), ``blocked`` (the open hand collides
with the table or the object before closing), ``missed`` (the fingers closed fully: nothing
between them), ``dropped`` (closed on the object but it did not come up with the hand),
``unstable`` (the simulation diverged).

The scene is :func:`grasptune.sim.scene.build_scene`'s (object as convex parts, hand welded to the
mocap body ``target``, force-capped servo, touch sensors, the protocol's contact settings) plus the
table; collision groups: object (contype 1, conaffinity 2) and gripper (2, 1) as there, the table
(4, 3) collides with both and has contact priority, so its own friction ``TABLE_FRICTION`` acts on
table contacts.
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from dataclasses import dataclass, replace

import numpy as np
import trimesh

from grasptune.errors import GrasptuneError
from grasptune.geometry.rotations import frames_from_approach_closing
from grasptune.gripper import GripperSpec, load_gripper
from grasptune.sim.decompose import ConvexParts, DecompositionOptions, decompose
from grasptune.sim.protocol import DEFAULT_DENSITY, SimProtocol
from grasptune.sim.scene import ObjectInertia, Scene, build_scene, object_inertia
from grasptune.sim.trial import min_jerk

# --- table -------------------------------------------------------------------------------------

#: Half extents of the table box, metres: 1 m x 1 m, 5 cm thick, top at z = 0. Far larger than any
#: hand-held object plus the hand, so nothing falls off its edge.
TABLE_HALF_SIZE = (0.5, 0.5, 0.025)

#: Coulomb friction of the table (it has contact priority, so this is the friction of every
#: table contact): laminate or wood against cardboard, plastic or metal is about 0.3-0.6.
#: Lower than the pads' friction, so a pushed object slides on the table rather than sticking.
TABLE_FRICTION = 0.5

# --- resting pose and settling -----------------------------------------------------------------

#: The largest random xy offset of the object's centre of mass from the origin, metres.
XY_JITTER = 0.01

#: Settling starts with the lowest point of the convex parts this far above the table, metres:
#: the parts bulge out of the mesh by a millimetre or so, so placing the mesh's lowest vertex on
#: z = 0 would start them inside the table and pop the object up.
SETTLE_CLEARANCE = 0.0005

#: The object is at rest when its speed stays below these (m/s, rad/s) for ``SETTLE_QUIET``
#: seconds: 5 mm/s and 0.05 rad/s move it less than a millimetre in the time a trial's check takes.
SETTLE_SPEED = 0.005
SETTLE_SPIN = 0.05
SETTLE_QUIET = 0.1

#: Settling runs at least this long, seconds: an object placed at rest in a pose that is not
#: stable starts to tip slowly and would otherwise look at rest for the first ``SETTLE_QUIET``.
SETTLE_MIN_TIME = 0.2

#: Settling stops after this long even if the object still moves (a lying can may keep rolling
#: slowly); the caller renders the camera from whatever pose it reached, seconds.
SETTLE_TIME = 2.0

#: Where the hand waits while the object settles: this far above the origin, metres.
HAND_PARK_HEIGHT = 1.0
#: ... and its rotation: approaching along world −z, closing along world y.
PARK_ROTATION = frames_from_approach_closing(
    np.array([[0.0, 0.0, -1.0]]), np.array([[0.0, 1.0, 0.0]])
)[0]

# --- the pick -------------------------------------------------------------------------------------

#: Pre-grasp stand-off along the grasp frame's −x, metres: as GPD / PointNetGPD's executions do,
#: the open hand starts 10 cm back and moves in along the approach axis.
APPROACH_DISTANCE = 0.10

#: Mean approach speed, m/s (minimum-jerk, peak 1.875 x this): a cautious arm's approach.
APPROACH_SPEED = 0.15

#: Penetration (metres) of the open hand into the table or the object's convex parts that blocks
#: the grasp. The parts bulge out of the mesh by 1-2 mm where it is concave, and candidates are
#: checked against the mesh or its point cloud: a finger that grazes the bulge is not blocked.
BLOCK_DEPTH = 0.001

#: Lift height (metres, world +z) and its duration (minimum-jerk, peak acceleration
#: 5.77 h / T^2 = 3.5 m/s^2), then a still hold, seconds: enough for a slipping object to show.
LIFT_HEIGHT = 0.15
LIFT_TIME = 0.5
HOLD_TIME = 0.5

#: Success needs the object's centre of mass to rise at least this fraction of the lift: an object
#: that slid up to 3 cm in the fingers but came up is held; one that turned about the pads and
#: hangs, or stayed on the table, is not.
LIFT_FRACTION = 0.8

#: A pad touches when its touch sensor reads more than this, newtons (as the dataset's trial).
TOUCH_MIN = 0.2

#: Fingers count as stalled when the closing travel changes slower than this, m/s.
STALL_SPEED = 0.002

#: The force counts as saturated at this fraction of the cap.
SATURATED = 0.98

#: The fingers have closed on nothing when the travel is within this of fully closed, metres.
CLOSED_MARGIN = 0.0005

#: A state with a speed above this (m/s or rad/s) has diverged.
RUNAWAY_SPEED = 50.0

#: The outcome reasons, ``held`` first (the only success).
PICK_REASONS = ("held", "blocked", "missed", "dropped", "unstable")


@dataclass(frozen=True)
class PickOutcome:
    """The result of one pick.

    Attributes:
        success: the object was held after the lift (``reason == "held"``).
        reason: one of :data:`PICK_REASONS`.
        lift: rise of the object's centre of mass from the start of the lift to the end of the
            hold, metres (0 when the lift did not run).
        opening: gap between the pads at the end, metres.
        sim_time: simulated seconds.
        push: displacement of the object's centre of mass over approach and close, metres.
        warnings: MuJoCo warnings raised (0 is expected).
    """

    success: bool
    reason: str
    lift: float
    opening: float
    sim_time: float
    push: float = 0.0
    warnings: int = 0


@dataclass(frozen=True)
class TabletopScene:
    """A compiled tabletop scene: the trial scene with a table, and the ids the pick needs."""

    scene: Scene
    """The trial scene (``scene.model`` includes the table)."""
    part_points: np.ndarray
    """(P, 3) vertices of all convex parts, object frame (for the lowest point)."""
    object_body: int
    hand_geoms: np.ndarray
    object_geoms: np.ndarray
    table_geom: int

    @property
    def model(self):
        """``mujoco.MjModel``."""
        return self.scene.model


def _table_xml(protocol: SimProtocol) -> str:
    hx, hy, hz = TABLE_HALF_SIZE
    friction = f"{TABLE_FRICTION:.6g} {protocol.torsional_friction:.6g} 0.0001"
    return (
        f'<geom name="table" type="box" pos="0 0 {-hz:.9g}" size="{hx:.9g} {hy:.9g} {hz:.9g}" '
        f'contype="4" conaffinity="3" priority="1" friction="{friction}" '
        'rgba="0.55 0.5 0.45 1"/>'
    )


def build_tabletop_scene(
    parts: ConvexParts,
    inertia: ObjectInertia,
    gripper: GripperSpec,
    protocol: SimProtocol | None = None,
) -> TabletopScene:
    """Compile the trial scene of :func:`~grasptune.sim.scene.build_scene` with a table added."""
    import mujoco

    protocol = protocol or SimProtocol()
    base = build_scene(parts, inertia, gripper, protocol)
    if base.xml.count("<worldbody>") != 1:
        raise GrasptuneError("the trial scene has no single <worldbody> to add the table to")
    xml = base.xml.replace("<worldbody>", "<worldbody>\n    " + _table_xml(protocol), 1)
    xml = xml.replace('model="grasptune_trial"', 'model="grasptune_tabletop"', 1)
    try:
        model = mujoco.MjModel.from_xml_string(xml)
    except ValueError as exc:
        raise GrasptuneError(f"MuJoCo rejected the tabletop scene: {exc}") from exc
    scene = replace(base, xml=xml, model=model)
    hand_bodies = {model.body(name).id for name in ("hand", "left", "right")}
    body_of = np.asarray(model.geom_bodyid)
    object_body = model.body("object").id
    return TabletopScene(
        scene=scene,
        part_points=np.concatenate([np.asarray(v, dtype=float) for v in parts.vertices]),
        object_body=object_body,
        hand_geoms=np.flatnonzero(np.isin(body_of, list(hand_bodies))),
        object_geoms=np.flatnonzero(body_of == object_body),
        table_geom=model.geom("table").id,
    )


# --- resting poses -----------------------------------------------------------------------------

_STABLE_CACHE: OrderedDict[str, tuple[np.ndarray, np.ndarray]] = OrderedDict()
_STABLE_CACHE_SIZE = 64


def _mesh_hash(mesh: trimesh.Trimesh) -> str:
    digest = hashlib.sha256()
    digest.update(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes())
    digest.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
    return digest.hexdigest()


def stable_poses(mesh: trimesh.Trimesh) -> tuple[np.ndarray, np.ndarray]:
    """``trimesh.poses.compute_stable_poses`` of ``mesh``, cached by the mesh's hash.

    It takes 0.05-0.3 s on most 16k-face YCB scans and up to 3 s on round ones (the baseball has
    over 2,000 hull faces), so the result is kept for the 64 most recent meshes.

    Returns:
        (K, 4, 4) transforms and (K,) probabilities that sum to 1.
    """
    key = _mesh_hash(mesh)
    if key in _STABLE_CACHE:
        _STABLE_CACHE.move_to_end(key)
        return _STABLE_CACHE[key]
    transforms, probs = trimesh.poses.compute_stable_poses(mesh)
    transforms = np.asarray(transforms, dtype=float)
    probs = np.asarray(probs, dtype=float)
    if len(transforms) == 0 or not np.isfinite(probs).all() or probs.sum() <= 0:
        raise GrasptuneError("the object has no stable resting pose (is the mesh degenerate?)")
    probs = probs / probs.sum()
    _STABLE_CACHE[key] = (transforms, probs)
    while len(_STABLE_CACHE) > _STABLE_CACHE_SIZE:
        _STABLE_CACHE.popitem(last=False)
    return transforms, probs


def sample_resting_pose(
    mesh: trimesh.Trimesh, rng: np.random.Generator, *, xy_jitter: float = XY_JITTER
) -> np.ndarray:
    """(4, 4) object-to-world transform of a random stable pose on the table (top at z = 0).

    The stable pose is drawn with trimesh's probabilities; the object turns by a uniform random
    yaw about the vertical, its lowest vertex touches z = 0 and its centre of mass lies within
    ``xy_jitter`` (uniform over the disc) of the origin.
    """
    transforms, probs = stable_poses(mesh)
    k = int(rng.choice(len(probs), p=probs))
    yaw = rng.uniform(0.0, 2.0 * np.pi)
    c, s = np.cos(yaw), np.sin(yaw)
    yaw_rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    rotation = yaw_rot @ transforms[k][:3, :3]
    radius = xy_jitter * np.sqrt(rng.uniform())
    phi = rng.uniform(0.0, 2.0 * np.pi)
    com = rotation @ np.asarray(mesh.center_mass, dtype=float)
    lowest = (np.asarray(mesh.vertices, dtype=float) @ rotation.T)[:, 2].min()
    pose = np.eye(4)
    pose[:3, :3] = rotation
    pose[:3, 3] = [
        radius * np.cos(phi) - com[0],
        radius * np.sin(phi) - com[1],
        -lowest,
    ]
    return pose


# --- stepping helpers ----------------------------------------------------------------------------


def _quat(rotation: np.ndarray) -> np.ndarray:
    import mujoco

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(rotation, dtype=float).ravel())
    return q / np.linalg.norm(q)


def _check_pose(pose: np.ndarray, what: str) -> np.ndarray:
    pose = np.asarray(pose, dtype=float)
    if pose.shape != (4, 4) or not np.isfinite(pose).all():
        raise GrasptuneError(f"{what} must be a finite (4, 4) transform")
    r = pose[:3, :3]
    if not np.allclose(r.T @ r, np.eye(3), atol=1e-5) or np.linalg.det(r) < 0:
        raise GrasptuneError(f"{what} rotation is not a proper rotation")
    return pose


class _Sim:
    """One MjData with the addresses of the joints the pick drives."""

    def __init__(self, tabletop: TabletopScene, data=None):
        import mujoco

        self.t = tabletop
        model = tabletop.model
        self.model = model
        self.data = data if data is not None else mujoco.MjData(model)
        mujoco.mj_resetData(model, self.data)
        self.obj_q = model.joint("object").qposadr[0]
        self.obj_v = model.joint("object").dofadr[0]
        self.hand_q = model.joint("hand").qposadr[0]
        self.hand_v = model.joint("hand").dofadr[0]
        self.left_q = model.joint("left").qposadr[0]
        self.right_q = model.joint("right").qposadr[0]
        self.left_v = model.joint("left").dofadr[0]
        self.right_v = model.joint("right").dofadr[0]
        self.mocap = model.body("target").mocapid[0]
        self.touch = [model.sensor(n).adr[0] for n in ("left_touch", "right_touch")]

    def place_object(self, pose: np.ndarray) -> None:
        self.data.qpos[self.obj_q : self.obj_q + 3] = pose[:3, 3]
        self.data.qpos[self.obj_q + 3 : self.obj_q + 7] = _quat(pose[:3, :3])
        self.data.qvel[self.obj_v : self.obj_v + 6] = 0.0

    def place_hand(self, position: np.ndarray, quat: np.ndarray) -> None:
        self.data.qpos[self.hand_q : self.hand_q + 3] = position
        self.data.qpos[self.hand_q + 3 : self.hand_q + 7] = quat
        self.data.qvel[self.hand_v : self.hand_v + 6] = 0.0
        self.data.mocap_pos[self.mocap] = position
        self.data.mocap_quat[self.mocap] = quat

    def object_pose(self) -> np.ndarray:
        pose = np.eye(4)
        body = self.t.object_body
        pose[:3, :3] = self.data.xmat[body].reshape(3, 3)
        pose[:3, 3] = self.data.xpos[body]
        return pose

    def object_com(self) -> np.ndarray:
        return self.data.xipos[self.t.object_body].copy()

    def travel(self) -> float:
        return float(self.data.qpos[self.left_q] + self.data.qpos[self.right_q])

    def travel_rate(self) -> float:
        return float(self.data.qvel[self.left_v] + self.data.qvel[self.right_v])

    def touches(self) -> np.ndarray:
        return np.array([self.data.sensordata[a] for a in self.touch])

    def diverged(self) -> bool:
        qvel = self.data.qvel
        return not (np.isfinite(self.data.qpos).all() and np.isfinite(qvel).all()) or bool(
            np.abs(qvel).max(initial=0.0) > RUNAWAY_SPEED
        )

    def hand_penetration(self, table_only: bool = False) -> float:
        """Deepest penetration of a hand geom into the table (and the object), metres (>= 0)."""
        data = self.data
        n = data.ncon
        if not n:
            return 0.0
        geoms = np.stack([data.contact.geom1[:n], data.contact.geom2[:n]], axis=1)
        dist = np.asarray(data.contact.dist[:n])
        hand = np.isin(geoms, self.t.hand_geoms)
        others = [self.t.table_geom] if table_only else [self.t.table_geom, *self.t.object_geoms]
        other = np.isin(geoms, others)
        pair = (hand[:, 0] & other[:, 1]) | (hand[:, 1] & other[:, 0])
        if not pair.any():
            return 0.0
        return float(max(0.0, -dist[pair].min()))

    def collide(self) -> None:
        import mujoco

        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_collision(self.model, self.data)

    def warnings(self) -> int:
        return int(sum(w.number for w in self.data.warning))


def _lowest_point(tabletop: TabletopScene, pose: np.ndarray) -> float:
    return float((tabletop.part_points @ pose[:3, :3].T)[:, 2].min() + pose[2, 3])


# --- settle and pick ------------------------------------------------------------------------------


def settle(
    tabletop: TabletopScene,
    object_pose: np.ndarray,
    *,
    max_time: float = SETTLE_TIME,
    data=None,
) -> np.ndarray:
    """Let the object come to rest on the table from ``object_pose``; its settled (4, 4) pose.

    The object starts ``SETTLE_CLEARANCE`` above the table (its convex parts' lowest point), at
    rest, with the hand parked ``HAND_PARK_HEIGHT`` up, and is stepped until its speed stays
    below ``SETTLE_SPEED`` / ``SETTLE_SPIN`` for ``SETTLE_QUIET`` seconds (and at least
    ``SETTLE_MIN_TIME`` has passed) or ``max_time`` passes.

    Args:
        tabletop: from :func:`build_tabletop_scene`.
        object_pose: (4, 4) object-to-world transform, e.g. from :func:`sample_resting_pose`.
        data: an ``mujoco.MjData`` of the model to reuse (it is reset).
    """
    import mujoco

    pose = _check_pose(object_pose, "object_pose").copy()
    sim = _Sim(tabletop, data)
    pose[2, 3] += SETTLE_CLEARANCE - _lowest_point(tabletop, pose)
    sim.place_object(pose)
    sim.place_hand(np.array([0.0, 0.0, HAND_PARK_HEIGHT]), _quat(PARK_ROTATION))
    dt = tabletop.model.opt.timestep
    quiet_steps = max(1, round(SETTLE_QUIET / dt))
    min_steps = round(SETTLE_MIN_TIME / dt)
    quiet = 0
    v = sim.obj_v
    for i in range(max(1, round(max_time / dt))):
        mujoco.mj_step(sim.model, sim.data)
        if sim.diverged():
            raise GrasptuneError("the object's simulation diverged while settling on the table")
        qvel = sim.data.qvel
        slow = (
            np.linalg.norm(qvel[v : v + 3]) < SETTLE_SPEED
            and np.linalg.norm(qvel[v + 3 : v + 6]) < SETTLE_SPIN
        )
        quiet = quiet + 1 if slow else 0
        if quiet >= quiet_steps and i + 1 >= min_steps:
            break
    mujoco.mj_kinematics(sim.model, sim.data)
    return sim.object_pose()


def pregrasp_pose(
    grasp_pose: np.ndarray, approach_distance: float = APPROACH_DISTANCE
) -> np.ndarray:
    """(4, 4) pose where the open hand starts: ``grasp_pose`` moved back along its −x."""
    pose = np.array(grasp_pose, dtype=float)
    pose[:3, 3] -= approach_distance * pose[:3, 0]
    return pose


def execute_grasp(
    tabletop: TabletopScene,
    object_pose: np.ndarray,
    grasp_pose: np.ndarray,
    *,
    approach_distance: float = APPROACH_DISTANCE,
    lift_height: float = LIFT_HEIGHT,
    data=None,
) -> PickOutcome:
    """Pick the object resting at ``object_pose`` with the grasp ``grasp_pose`` (world frame).

    Args:
        tabletop: from :func:`build_tabletop_scene`.
        object_pose: (4, 4) object-to-world transform, at rest on the table (from :func:`settle`).
        grasp_pose: (4, 4) grasp frame in the world (x approach, y closing, origin the centre of
            the closing region; DESIGN.md). A grasp ``G`` stored in the object frame is
            ``object_pose @ G``.
        approach_distance: pre-grasp stand-off along −x, metres.
        lift_height: metres, world +z.
        data: an ``mujoco.MjData`` of the model to reuse (it is reset).
    """
    import mujoco

    object_pose = _check_pose(object_pose, "object_pose")
    grasp_pose = _check_pose(grasp_pose, "grasp_pose")
    if not (approach_distance >= 0 and lift_height > 0):
        raise GrasptuneError("approach_distance must be >= 0 and lift_height > 0")
    scene = tabletop.scene
    protocol = scene.protocol
    gripper = scene.gripper
    sim = _Sim(tabletop, data)
    model, d = sim.model, sim.data
    dt = model.opt.timestep
    quat = _quat(grasp_pose[:3, :3])
    grasp = grasp_pose[:3, 3].copy()
    pre = pregrasp_pose(grasp_pose, approach_distance)[:3, 3]

    def outcome(reason: str, lift: float = 0.0, push: float = 0.0) -> PickOutcome:
        opening = gripper.max_opening - sim.travel() if np.isfinite(sim.travel()) else np.nan
        return PickOutcome(
            reason == "held", reason, lift, float(opening), float(d.time), push, sim.warnings()
        )

    # 1. Check: the open hand at the grasp pose, then at the pre-grasp pose (where it starts).
    sim.place_object(object_pose)
    for position in (grasp, pre):
        sim.place_hand(position, quat)
        sim.collide()
        if sim.hand_penetration() > BLOCK_DEPTH:
            return outcome("blocked")
    mujoco.mj_forward(model, d)
    com0 = sim.object_com()

    def step() -> bool:
        mujoco.mj_step(model, d)
        return sim.diverged()

    # 2. Approach along x, minimum-jerk.
    approach_time = approach_distance / APPROACH_SPEED
    for i in range(round(approach_time / dt)):
        s = min_jerk((i + 1) * dt / approach_time)
        d.mocap_pos[sim.mocap] = pre + s * (grasp - pre)
        if step():
            return outcome("unstable")
        if sim.hand_penetration(table_only=True) > BLOCK_DEPTH:
            return outcome("blocked")
    d.mocap_pos[sim.mocap] = grasp

    # 3. Close with the force cap until stalled, fully closed or timed out.
    cap = protocol.force_limit
    stall_steps = max(1, round(protocol.settle_time / dt))
    stalled = 0
    t = 0.0
    while t < scene.close_timeout - 1e-9:
        t += dt
        d.ctrl[0] = min(scene.ramp_lead + scene.closing_velocity * t, scene.max_target)
        if step():
            return outcome("unstable")
        if sim.travel() >= gripper.max_opening - CLOSED_MARGIN:
            return outcome("missed", push=float(np.linalg.norm(sim.object_com() - com0)))
        holding = (
            (sim.touches() > TOUCH_MIN).all()
            and d.actuator_force[0] >= SATURATED * cap
            and abs(sim.travel_rate()) < STALL_SPEED
        )
        stalled = stalled + 1 if holding else 0
        if stalled >= stall_steps:
            break
    push = float(np.linalg.norm(sim.object_com() - com0))

    # 4. Lift straight up, minimum-jerk, then hold; the fingers keep squeezing at the cap.
    d.ctrl[0] = scene.max_target
    z_start = sim.object_com()[2]
    lift_steps = round(LIFT_TIME / dt)
    up = np.array([0.0, 0.0, lift_height])
    for i in range(lift_steps + round(HOLD_TIME / dt)):
        d.mocap_pos[sim.mocap] = grasp + up * min_jerk((i + 1) / lift_steps)
        if step():
            return outcome("unstable", push=push)
        if sim.travel() >= gripper.max_opening - CLOSED_MARGIN:
            break  # the object fell out and the fingers met
    mujoco.mj_forward(model, d)
    rise = float(sim.object_com()[2] - z_start)
    held = rise >= LIFT_FRACTION * lift_height and (sim.touches() > TOUCH_MIN).all()
    return outcome("held" if held else "dropped", rise, push)


# --- one object, many trials -------------------------------------------------------------------


class TabletopSim:
    """The tabletop scene of one object, compiled once and reused across trials.

    Args:
        mesh: the object, metres, watertight.
        gripper: the gripper spec (default: the Franka hand).
        protocol: contact, solver and force settings (default :class:`SimProtocol`).
        mass, density: the object's mass (kg) or density (kg/m^3); default density
            :data:`~grasptune.sim.protocol.DEFAULT_DENSITY`.
        parts: convex parts, if already computed; else :func:`decompose` (cached) with
            ``options``.
    """

    def __init__(
        self,
        mesh: trimesh.Trimesh,
        gripper: GripperSpec | None = None,
        protocol: SimProtocol | None = None,
        *,
        mass: float | None = None,
        density: float | None = None,
        parts: ConvexParts | None = None,
        options: DecompositionOptions | None = None,
    ):
        import mujoco

        self.mesh = mesh
        if mass is None and density is None:
            density = DEFAULT_DENSITY
        inertia = object_inertia(mesh, mass=mass, density=density)
        parts = parts if parts is not None else decompose(mesh, options)
        self.scene = build_tabletop_scene(
            parts, inertia, gripper or load_gripper("franka"), protocol or SimProtocol()
        )
        self.data = mujoco.MjData(self.scene.model)

    def sample_pose(self, rng: np.random.Generator) -> np.ndarray:
        """A random stable pose on the table, settled: (4, 4) object-to-world."""
        return self.settle(sample_resting_pose(self.mesh, rng))

    def settle(self, object_pose: np.ndarray, **kwargs) -> np.ndarray:
        return settle(self.scene, object_pose, data=self.data, **kwargs)

    def execute(self, object_pose: np.ndarray, grasp_pose: np.ndarray, **kwargs) -> PickOutcome:
        return execute_grasp(self.scene, object_pose, grasp_pose, data=self.data, **kwargs)
