"""Picking an object off a table in MuJoCo: the stand-in for the paper's real-robot grasps.

The object rests on a table (the plane z = 0 of the world; the table is a static box below it) in
a random stable pose (:func:`sample_resting_pose`), is let to come to rest (:func:`settle`), and a
grasp pose in the world, chosen elsewhere, is executed (:func:`execute_grasps` runs many picks of
one resting object as one batched ``mujoco.rollout``; :func:`execute_grasp` is a batch of one):

1. **Check**: the open hand at the pre-grasp pose (the grasp pose moved back ``APPROACH_DISTANCE``
   along the grasp frame's −x) and at the grasp pose must not intersect the table or the object
   deeper than ``BLOCK_DEPTH``; else the trial ends as ``blocked`` without being stepped.
2. **Approach**: the mocap target moves the open hand along the grasp frame's x to the grasp pose,
   minimum-jerk over ``APPROACH_DISTANCE / APPROACH_SPEED``. Contacts on the way may push the
   object (as a real arm would). The path is straight at a fixed rotation, so a hand clear of
   the table at both ends is clear of it all the way.
3. **Close**: the coupled fingers close at the gripper's finger speed, their force capped at the
   protocol's ``force_limit`` (per finger), until they stall on the object (both pads touching,
   force saturated, fingers still, for one chunk of the protocol's ``settle_time``), close fully
   on nothing (``missed``) or the close timeout passes (then the lift decides).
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
from contextlib import contextmanager
from dataclasses import dataclass, replace

import numpy as np
import trimesh

from grasptune.constants import APPROACH_DISTANCE
from grasptune.errors import GrasptuneError
from grasptune.geometry.rotations import frames_from_approach_closing, pregrasp_pose
from grasptune.gripper import GripperSpec, load_gripper
from grasptune.sim.decompose import ConvexParts, DecompositionOptions, decompose
from grasptune.sim.protocol import DEFAULT_DENSITY, SimProtocol
from grasptune.sim.scene import ObjectInertia, Scene, build_scene, object_inertia
from grasptune.sim.trial import RUNAWAY_SPEED, min_jerk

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
        warnings: MuJoCo warnings raised (0 is expected; a batch's are counted on its first
            executed pick).
        blocked_by: for ``blocked``, what the open hand hit and where (:func:`check_picks`).
    """

    success: bool
    reason: str
    lift: float
    opening: float
    sim_time: float
    push: float = 0.0
    warnings: int = 0
    blocked_by: str = ""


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

    def diverged(self) -> bool:
        qvel = self.data.qvel
        return not (np.isfinite(self.data.qpos).all() and np.isfinite(qvel).all()) or bool(
            np.abs(qvel).max(initial=0.0) > RUNAWAY_SPEED
        )

    def deepest_hand_contact(self) -> tuple[float, bool]:
        """Deepest penetration of a hand geom into the table or the object (metres, >= 0), and
        whether that deepest contact is with the table."""
        data = self.data
        n = data.ncon
        if not n:
            return 0.0, False
        geoms = np.stack([data.contact.geom1[:n], data.contact.geom2[:n]], axis=1)
        dist = np.asarray(data.contact.dist[:n])
        hand = np.isin(geoms, self.t.hand_geoms)
        other = np.isin(geoms, [self.t.table_geom, *self.t.object_geoms])
        pair = (hand[:, 0] & other[:, 1]) | (hand[:, 1] & other[:, 0])
        if not pair.any():
            return 0.0, False
        index = np.flatnonzero(pair)
        deepest = index[np.argmin(dist[index])]
        table = bool((geoms[deepest] == self.t.table_geom).any())
        return float(max(0.0, -dist[deepest])), table

    def collide(self) -> None:
        import mujoco

        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_collision(self.model, self.data)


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

    One pick of :func:`execute_grasps` (the same engine, a batch of one).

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
    grasp_pose = _check_pose(grasp_pose, "grasp_pose")
    return execute_grasps(
        tabletop,
        object_pose,
        grasp_pose[None],
        approach_distance=approach_distance,
        lift_height=lift_height,
        data=data,
    )[0]


APPROACH, CLOSE, LIFT = 0, 1, 2
"""Phases of a batched pick (the check runs before any stepping)."""


def _check_poses(poses: np.ndarray) -> np.ndarray:
    poses = np.asarray(poses, dtype=float)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4) or not np.isfinite(poses).all():
        raise GrasptuneError("grasp poses must be a finite (M, 4, 4) array")
    r = poses[:, :3, :3]
    gram = np.einsum("mji,mjk->mik", r, r)
    if not np.allclose(gram, np.eye(3), atol=1e-5) or (np.linalg.det(r) < 0).any():
        raise GrasptuneError("a grasp pose's rotation is not a proper rotation")
    return poses


def check_picks(
    tabletop: TabletopScene,
    object_pose: np.ndarray,
    grasp_poses: np.ndarray,
    *,
    approach_distance: float = APPROACH_DISTANCE,
    data=None,
) -> list[str]:
    """Which open hands intersect the table or the object's convex parts before closing.

    Each hand is placed open at its grasp pose, then at its pre-grasp pose (``approach_distance``
    back along −x). The approach is a straight line at a fixed rotation, so the hand's lowest
    point is lowest at one of the two ends: a hand clear of the table at both is clear all the
    way in.

    Args:
        grasp_poses: (M, 4, 4) grasp frames in the world.

    Returns:
        (M,) the block cause per hand, "" when clear: ``table_grasp``, ``table_pregrasp``,
        ``object_grasp`` or ``object_pregrasp`` (where the open hand penetrates deeper than
        :data:`BLOCK_DEPTH`, and into what).
    """
    sim = _Sim(tabletop, data)
    sim.place_object(_check_pose(object_pose, "object_pose"))
    causes = []
    for pose in grasp_poses:
        quat = _quat(pose[:3, :3])
        cause = ""
        for position, where in (
            (pose[:3, 3], "grasp"),
            (pregrasp_pose(pose, approach_distance)[:3, 3], "pregrasp"),
        ):
            sim.place_hand(position, quat)
            sim.collide()
            depth, table = sim.deepest_hand_contact()
            if depth > BLOCK_DEPTH:
                cause = f"{'table' if table else 'object'}_{where}"
                break
        causes.append(cause)
    return causes


def execute_grasps(
    tabletop: TabletopScene,
    object_pose: np.ndarray,
    grasp_poses: np.ndarray,
    *,
    approach_distance: float = APPROACH_DISTANCE,
    lift_height: float = LIFT_HEIGHT,
    data=None,
    threads: int = 1,
) -> list[PickOutcome]:
    """Pick the object resting at ``object_pose`` with each of ``grasp_poses``, as one batch.

    Every pick starts from the same resting object and runs alone in its own simulation (the
    batch shares nothing but the model): the checks of :func:`check_picks`, then the approach,
    close and lift of the module's protocol, stepped together for every pick in chunks of
    :func:`grasptune.sim.engine.chunk_steps` steps with ``mujoco.rollout`` (no Python per step).
    Between chunks each pick's phase advances: the close ends when the fingers stalled on the
    object for a whole chunk (both pads touching, force saturated, fingers still; one chunk is
    the protocol's ``settle_time``) or at the close timeout, and the lift is judged at the step
    its hold ends. The solver's warm start is reset at each chunk, so a pick's outcome does not
    depend on the other picks of its batch.

    The force cap, servo gains and friction are read from the model, so a model whose physics
    was changed (:func:`varied_physics`) is simulated and judged as it is.

    Args:
        tabletop: from :func:`build_tabletop_scene`.
        object_pose: (4, 4) object-to-world transform, at rest (from :func:`settle`).
        grasp_poses: (M, 4, 4) grasp frames in the world.
        approach_distance: pre-grasp stand-off along −x, metres.
        lift_height: metres, world +z.
        data: an ``mujoco.MjData`` of the model to reuse for the checks (it is reset).
        threads: rollout threads.

    Returns:
        M outcomes, in the order of ``grasp_poses``.
    """
    import mujoco
    from mujoco import rollout

    from grasptune.geometry import quaternions as quaternion
    from grasptune.sim.engine import chunk_steps, rollout_chunk
    from grasptune.sim.trial import Layout

    object_pose = _check_pose(object_pose, "object_pose")
    poses = _check_poses(grasp_poses)
    if not (approach_distance >= 0 and lift_height > 0):
        raise GrasptuneError("approach_distance must be >= 0 and lift_height > 0")
    if threads < 1:
        raise GrasptuneError(f"threads must be at least 1, got {threads}")
    causes = check_picks(
        tabletop, object_pose, poses, approach_distance=approach_distance, data=data
    )
    outcomes: list[PickOutcome | None] = [
        PickOutcome(False, "blocked", 0.0, tabletop.scene.gripper.max_opening, 0.0, blocked_by=c)
        if c
        else None
        for c in causes
    ]
    run = np.flatnonzero([not c for c in causes])
    if not len(run):
        return outcomes  # type: ignore[return-value]

    scene = tabletop.scene
    model = scene.model
    gripper = scene.gripper
    layout = Layout.of(model)
    dt = float(model.opt.timestep)
    cap = float(model.actuator_forcerange[0, 1])
    kp = float(model.actuator_gainprm[0, 0])
    kv = float(-model.actuator_biasprm[0, 2])
    lead = kv * scene.closing_velocity / kp
    approach_steps = round(approach_distance / APPROACH_SPEED / dt)
    close_steps = round(scene.close_timeout / dt)
    lift_steps = max(1, round(LIFT_TIME / dt))
    end_steps = lift_steps + round(HOLD_TIME / dt)
    chunk = chunk_steps(scene)
    com_local = np.asarray(scene.inertia.com, dtype=float)

    # Initial states: the resting object, the open hand at its pre-grasp pose.
    sim = _Sim(tabletop, data)
    sim.place_object(object_pose)
    sim.place_hand(np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]))
    mujoco.mj_forward(model, sim.data)
    template = np.zeros(layout.nstate)
    mujoco.mj_getState(model, sim.data, template, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    template[layout.time] = 0.0
    b = len(run)
    grasp = poses[run, :3, 3]
    pre = pregrasp_pose(poses[run], approach_distance)[:, :3, 3]
    quats = quaternion.from_matrix(poses[run, :3, :3])
    state = np.tile(template, (b, 1))
    state[:, layout.hand_pos] = pre
    state[:, layout.hand_quat] = quats
    state[:, layout.fingers] = 0.0
    com0 = object_pose[:3, :3] @ com_local + object_pose[:3, 3]

    step = np.zeros(b, dtype=np.int64)  # steps taken by each pick
    lift_start = np.full(b, np.iinfo(np.int64).max // 2)  # step the lift began (or not yet)
    z_start = np.zeros(b)
    push = np.zeros(b)
    alive = np.ones(b, dtype=bool)
    datas = [mujoco.MjData(model) for _ in range(threads)]
    runner = rollout.Rollout(nthread=threads) if threads > 1 else None
    state_out = np.zeros((b, chunk, layout.nstate))
    sensor_out = np.zeros((b, chunk, model.nsensordata))
    limit = approach_steps + close_steps + end_steps + 3 * chunk
    up = np.array([0.0, 0.0, lift_height])

    def com_z(states: np.ndarray) -> np.ndarray:
        q = states[..., layout.object_quat]
        q = q / np.maximum(np.linalg.norm(q, axis=-1, keepdims=True), 1e-12)
        return states[..., layout.object_pos] + quaternion.rotate(
            q, np.broadcast_to(com_local, (*q.shape[:-1], 3))
        )

    def finish(i: int, reason: str, lift: float, travel: float, steps: int) -> None:
        opening = gripper.max_opening - travel if np.isfinite(travel) else np.nan
        outcomes[run[i]] = PickOutcome(
            reason == "held", reason, float(lift), float(opening), steps * dt, float(push[i])
        )
        alive[i] = False

    try:
        while alive.any():
            busy = np.flatnonzero(alive)
            k = step[busy, None] + np.arange(chunk)  # (B, C) index of each step
            in_approach = k < approach_steps
            in_lift = k >= lift_start[busy, None]
            ramp = lead + scene.closing_velocity * (k - approach_steps + 1) * dt
            target = np.where(
                in_approach,
                0.0,
                np.where(in_lift, scene.max_target, np.minimum(ramp, scene.max_target)),
            )
            s_in = min_jerk((k + 1) / max(approach_steps, 1))[..., None]
            s_up = min_jerk((k - lift_start[busy, None] + 1) / lift_steps)[..., None]
            mocap = np.where(
                in_approach[..., None],
                pre[busy, None] + s_in * (grasp[busy, None] - pre[busy, None]),
                grasp[busy, None] + np.where(in_lift[..., None], s_up * up, 0.0),
            )
            ctrl = np.zeros((len(busy), chunk, layout.ncontrol))
            ctrl[..., layout.ctrl] = target
            ctrl[..., layout.mocap_pos] = mocap
            ctrl[..., layout.mocap_quat] = quats[busy, None]
            n = len(busy)
            rollout_chunk(model, datas, runner, layout, state[busy], ctrl, state_out, sensor_out)
            states, touch = state_out[:n], sensor_out[:n, :, :2]
            state[busy] = states[:, -1]
            finite = np.isfinite(states).all(axis=(1, 2)) & np.isfinite(touch).all(axis=(1, 2))
            safe = np.where(np.isfinite(states), states, 0.0)
            speed = np.abs(safe[..., layout.qvel]).max(axis=(1, 2), initial=0.0)
            travel = safe[..., layout.fingers].sum(axis=-1)  # (B, C)
            rate = safe[..., layout.finger_vel].sum(axis=-1)
            closed = travel >= gripper.max_opening - CLOSED_MARGIN
            both = (touch > TOUCH_MIN).all(axis=-1)
            force = kp * (target - travel) - kv * rate
            centre = com_z(safe)  # (B, C, 3)
            for j, i in enumerate(busy):
                k0 = int(step[i])
                step[i] += chunk
                if not finite[j] or speed[j] > RUNAWAY_SPEED:
                    finish(i, "unstable", 0.0, np.nan, k0 + chunk)
                    continue
                closing = ~in_approach[j] & ~in_lift[j]
                shut = np.flatnonzero(closed[j] & closing)
                if len(shut):
                    c = int(shut[0])
                    push[i] = np.linalg.norm(centre[j, c] - com0)
                    finish(i, "missed", 0.0, travel[j, c], k0 + c + 1)
                    continue
                if closing.all():
                    stalled = (
                        both[j] & (force[j] >= SATURATED * cap) & (np.abs(rate[j]) < STALL_SPEED)
                    ).all()
                    timed_out = k0 + chunk - approach_steps >= close_steps
                    if stalled or timed_out:
                        lift_start[i] = k0 + chunk
                        z_start[i] = centre[j, -1, 2]
                        push[i] = np.linalg.norm(centre[j, -1] - com0)
                        continue
                lifting = np.flatnonzero(in_lift[j])
                if not len(lifting):
                    if k0 + chunk > limit:  # guards against a bug: every phase has a timeout
                        finish(i, "unstable", 0.0, travel[j, -1], k0 + chunk)
                    continue
                fell = np.flatnonzero(closed[j] & in_lift[j])
                last = int(lift_start[i] + end_steps - 1 - k0)
                if len(fell) and (last >= chunk or fell[0] <= last):
                    c = int(fell[0])
                    finish(i, "dropped", centre[j, c, 2] - z_start[i], travel[j, c], k0 + c + 1)
                elif last < chunk:
                    rise = centre[j, last, 2] - z_start[i]
                    held = rise >= LIFT_FRACTION * lift_height and bool(both[j, last])
                    reason = "held" if held else "dropped"
                    finish(i, reason, rise, travel[j, last], k0 + last + 1)
    finally:
        if runner is not None:
            runner.close()
    warnings = int(sum(w.number for d in datas for w in d.warning))
    if warnings:
        first = run[0]
        outcomes[first] = replace(outcomes[first], warnings=warnings)
    return outcomes  # type: ignore[return-value]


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

    def execute_many(
        self, object_pose: np.ndarray, grasp_poses: np.ndarray, **kwargs
    ) -> list[PickOutcome]:
        """Every (M, 4, 4) grasp of ``grasp_poses`` on the object at ``object_pose``, batched."""
        return execute_grasps(self.scene, object_pose, grasp_poses, data=self.data, **kwargs)

    def physics(self, variation: PhysicsDraw | None):
        """Context in which the model simulates ``variation`` (None: nominal physics)."""
        return varied_physics(self.scene, variation)


@dataclass(frozen=True)
class PhysicsDraw:
    """Physics of one tabletop scene, relative to the compiled (nominal) model.

    Attributes:
        friction: Coulomb friction between the pads (and palm) and the object.
        mass_scale: factor on the object's mass and inertia.
        force_scale: factor on the finger force cap (and the servo gains, so the fingers close
            at the same speed and saturate at the new cap).
    """

    friction: float
    mass_scale: float = 1.0
    force_scale: float = 1.0

    def __post_init__(self) -> None:
        for name in ("friction", "mass_scale", "force_scale"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise GrasptuneError(f"{name} must be positive and finite, got {value}")


@contextmanager
def varied_physics(tabletop: TabletopScene, variation: PhysicsDraw | None):
    """Change the compiled model's friction, object mass and force cap; restore them on exit.

    Friction: the hand's and the object's geoms get ``variation.friction`` (MuJoCo combines two
    geoms' friction by their maximum; the table keeps its own by contact priority).
    """
    if variation is None:
        yield tabletop
        return
    model = tabletop.model
    body = tabletop.object_body
    geoms = np.concatenate([tabletop.hand_geoms, tabletop.object_geoms])
    saved = (
        model.geom_friction[geoms, 0].copy(),
        float(model.body_mass[body]),
        model.body_inertia[body].copy(),
        model.actuator_forcerange[0].copy(),
        model.actuator_gainprm[0, 0],
        model.actuator_biasprm[0, 1:3].copy(),
    )
    try:
        model.geom_friction[geoms, 0] = variation.friction
        model.body_mass[body] = saved[1] * variation.mass_scale
        model.body_inertia[body] = saved[2] * variation.mass_scale
        model.actuator_forcerange[0] = saved[3] * variation.force_scale
        model.actuator_gainprm[0, 0] = saved[4] * variation.force_scale
        model.actuator_biasprm[0, 1:3] = saved[5] * variation.force_scale
        yield tabletop
    finally:
        model.geom_friction[geoms, 0] = saved[0]
        model.body_mass[body] = saved[1]
        model.body_inertia[body] = saved[2]
        model.actuator_forcerange[0] = saved[3]
        model.actuator_gainprm[0, 0] = saved[4]
        model.actuator_biasprm[0, 1:3] = saved[5]
