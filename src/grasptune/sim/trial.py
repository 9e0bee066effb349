"""One grasp trial as arrays: initial states, controls per step and the decisions between chunks.

Everything here is vectorised over a batch of B trials that may be in different phases, so that
an engine can step all of them as one batch (``mujoco.rollout``) and decide, after every chunk of
``chunk_steps`` steps, which trials have finished. Each trial's chunk boundaries are relative to
its own start, so its outcome does not depend on which other trials share its batch.

State and control vectors follow MuJoCo's ``mjtState`` layout: the state is
``mjSTATE_FULLPHYSICS`` (time, qpos, qvel, ...), the control is ``CONTROL_SPEC`` (actuator
control, applied body wrenches, mocap pose), each component in bit order.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from grasptune.geometry import quaternions as quat
from grasptune.sim.protocol import PRECLOSE_GAP
from grasptune.sim.scene import Scene
from grasptune.types import FAILURE_REASONS

#: Failure code of each outcome name.
CODE = {name: code for code, name in enumerate(FAILURE_REASONS)}

GRAVITY = 9.81

#: A finger touches when its pad's touch sensor reads more than this, newtons.
TOUCH_MIN = 0.2

#: Fingers count as stalled when the closing travel changes slower than this, m/s.
STALL_SPEED = 0.002

#: The fingers have closed on nothing when the travel is within this of fully closed, metres.
CLOSED_MARGIN = 0.0005

#: A state with a speed above this (m/s or rad/s) has diverged. A light object caught between
#: a finger and the table or squeezed out of the pads does spin fast: a 12 g stacking cup
#: reaches 50-200 rad/s for a few steps and then ends as an ordinary outcome, so the bound is
#: well above that; a diverging state passes it within steps or turns non-finite.
RUNAWAY_SPEED = 500.0

CLOSE, MOVE, DONE = 0, 1, 2


def _control_spec():
    import mujoco

    s = mujoco.mjtState
    return int(s.mjSTATE_CTRL | s.mjSTATE_XFRC_APPLIED | s.mjSTATE_MOCAP_POS | s.mjSTATE_MOCAP_QUAT)


@dataclass(frozen=True)
class Layout:
    """Offsets into MuJoCo state and control vectors for the trial scene."""

    nstate: int
    ncontrol: int
    time: int
    object_pos: slice
    object_quat: slice
    hand_pos: slice
    hand_quat: slice
    fingers: slice
    qvel: slice
    finger_vel: slice
    ctrl: int
    object_wrench: slice
    mocap_pos: slice
    mocap_quat: slice
    control_spec: int

    @staticmethod
    def of(model) -> Layout:
        import mujoco

        s = mujoco.mjtState
        nstate = mujoco.mj_stateSize(model, s.mjSTATE_FULLPHYSICS)
        spec = _control_spec()
        ncontrol = mujoco.mj_stateSize(model, spec)
        qpos0, qvel0 = 1, 1 + model.nq

        def joint(name):
            return model.joint(name).qposadr[0], model.joint(name).dofadr[0]

        obj_q, _ = joint("object")
        hand_q, _ = joint("hand")
        left_q, left_v = joint("left")
        right_q, right_v = joint("right")
        if right_q != left_q + 1 or right_v != left_v + 1:
            raise RuntimeError("finger joints are expected next to each other")
        xfrc0 = model.nu
        body = model.body("object").id
        mocap0 = xfrc0 + 6 * model.nbody
        return Layout(
            nstate=nstate,
            ncontrol=ncontrol,
            time=0,
            object_pos=slice(qpos0 + obj_q, qpos0 + obj_q + 3),
            object_quat=slice(qpos0 + obj_q + 3, qpos0 + obj_q + 7),
            hand_pos=slice(qpos0 + hand_q, qpos0 + hand_q + 3),
            hand_quat=slice(qpos0 + hand_q + 3, qpos0 + hand_q + 7),
            fingers=slice(qpos0 + left_q, qpos0 + left_q + 2),
            qvel=slice(qvel0, qvel0 + model.nv),
            finger_vel=slice(qvel0 + left_v, qvel0 + left_v + 2),
            ctrl=0,
            object_wrench=slice(xfrc0 + 6 * body, xfrc0 + 6 * body + 6),
            mocap_pos=slice(mocap0, mocap0 + 3),
            mocap_quat=slice(mocap0 + 3, mocap0 + 7),
            control_spec=spec,
        )


@dataclass(frozen=True)
class TrialSetup:
    """Per-trial inputs, object frame = world frame at the start.

    Attributes:
        hand_pos: (N, 3) grasp-frame origin, metres.
        hand_quat: (N, 4) grasp-frame orientation (w, x, y, z).
        start_travel: (N,) each finger's starting position along its slide (0 = open), metres.
    """

    hand_pos: np.ndarray
    hand_quat: np.ndarray
    start_travel: np.ndarray

    def __len__(self) -> int:
        return len(self.hand_pos)

    def take(self, index) -> TrialSetup:
        return TrialSetup(self.hand_pos[index], self.hand_quat[index], self.start_travel[index])


def make_setup(poses: np.ndarray, finger_travel: np.ndarray, max_opening: float) -> TrialSetup:
    """Trial inputs from grasp poses and the stored finger travel.

    Args:
        poses: (N, 4, 4) grasp poses, object frame, metres.
        finger_travel: (N, 2) distance each finger travels from open to its first contact, metres.
        max_opening: the gripper's opening W, metres.
    """
    poses = np.asarray(poses, dtype=float)
    travel = np.asarray(finger_travel, dtype=float)
    start = np.clip(travel.min(axis=1) - PRECLOSE_GAP, 0.0, max_opening / 2)
    return TrialSetup(poses[:, :3, 3].copy(), quat.from_matrix(poses[:, :3, :3]), start)


def initial_states(scene: Scene, layout: Layout, setup: TrialSetup) -> np.ndarray:
    """(N, nstate) states at the start of each trial: object at rest, fingers already closing."""
    model = scene.model
    n = len(setup)
    state = np.zeros((n, layout.nstate))
    qpos0 = np.asarray(model.qpos0)
    state[:, 1 : 1 + model.nq] = qpos0
    state[:, layout.object_pos] = 0.0
    state[:, layout.object_quat] = [1.0, 0.0, 0.0, 0.0]
    state[:, layout.hand_pos] = setup.hand_pos
    state[:, layout.hand_quat] = setup.hand_quat
    state[:, layout.fingers] = setup.start_travel[:, None]
    state[:, layout.finger_vel] = scene.finger_speed
    return state


def hand_motion(t: np.ndarray, scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """Lift (metres, +z) and turn (radians about world x) at move-phase time ``t`` (any shape)."""
    p = scene.protocol
    lift = p.lift_height * min_jerk(t / p.lift_time)
    turn = p.turn_angle * min_jerk((t - p.lift_time) / p.turn_time)
    return lift, turn


def min_jerk(s: np.ndarray) -> np.ndarray:
    """Minimum-jerk profile 10s³ − 15s⁴ + 6s⁵ of the phase s (clipped to [0, 1]): 0 → 1."""
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (10.0 + s * (-15.0 + 6.0 * s))


def controls(
    scene: Scene,
    layout: Layout,
    phase: np.ndarray,
    phase_time: np.ndarray,
    start_travel: np.ndarray,
    hand_pos: np.ndarray,
    hand_quat: np.ndarray,
    steps: int,
) -> np.ndarray:
    """(B, steps, ncontrol) controls for the next chunk of each trial.

    Args:
        phase: (B,) CLOSE or MOVE.
        phase_time: (B,) time since the phase began at the start of the chunk, seconds.
        start_travel: (B,) starting finger position of each trial, metres.
        hand_pos, hand_quat: (B, 3), (B, 4) initial hand pose.
    """
    dt = scene.protocol.timestep
    b = len(phase)
    t = phase_time[:, None] + dt * np.arange(1, steps + 1)  # (B, steps), end of each step
    closing = phase[:, None] == CLOSE
    out = np.zeros((b, steps, layout.ncontrol))
    # Servo target: ramps from the start at the closing speed; full closure plus lead when moving.
    ramp = 2 * start_travel[:, None] + scene.ramp_lead + scene.closing_velocity * t
    out[..., layout.ctrl] = np.where(closing, np.minimum(ramp, scene.max_target), scene.max_target)
    # Gravity is cancelled on the object while closing (applied at its centre of mass).
    out[..., layout.object_wrench.start + 2] = np.where(closing, scene.inertia.mass * GRAVITY, 0.0)
    lift, turn = hand_motion(np.where(closing, 0.0, t), scene)
    out[..., layout.mocap_pos] = hand_pos[:, None, :]
    out[..., layout.mocap_pos.start + 2] += lift
    out[..., layout.mocap_quat] = quat.multiply(quat.about_x(turn), hand_quat[:, None, :])
    return out


@dataclass
class Slots:
    """Mutable per-slot bookkeeping of an engine's batch (S slots, trial -1 = free)."""

    trial: np.ndarray  # (S,) int
    phase: np.ndarray  # (S,) int
    phase_start: np.ndarray  # (S,) float, simulated time the phase began
    state: np.ndarray  # (S, nstate)
    rel_pos: np.ndarray  # (S, 3) object centre of mass in the hand frame at the end of closing
    rel_quat: np.ndarray  # (S, 4) object orientation in the hand frame at the end of closing

    @staticmethod
    def empty(size: int, nstate: int) -> Slots:
        return Slots(
            trial=np.full(size, -1),
            phase=np.zeros(size, dtype=np.int64),
            phase_start=np.zeros(size),
            state=np.zeros((size, nstate)),
            rel_pos=np.zeros((size, 3)),
            rel_quat=np.tile([1.0, 0.0, 0.0, 0.0], (size, 1)),
        )


@dataclass(frozen=True)
class Decision:
    """What the chunk just simulated decided, per slot (B,)."""

    phase: np.ndarray
    failure: np.ndarray  # -1 while running
    close_ended: np.ndarray  # bool: the close phase ended in this chunk (close_* are set)
    close_shift: np.ndarray
    close_rotation: np.ndarray
    slip: np.ndarray
    slip_rotation: np.ndarray
    rel_pos: np.ndarray
    rel_quat: np.ndarray
    phase_start: np.ndarray


def _com_world(states: np.ndarray, layout: Layout, com: np.ndarray) -> np.ndarray:
    q = states[..., layout.object_quat]
    return states[..., layout.object_pos] + quat.rotate(q, np.broadcast_to(com, (*q.shape[:-1], 3)))


def _relative(states: np.ndarray, layout: Layout, com: np.ndarray):
    """Object centre of mass (..., 3) and orientation (..., 4) in the hand frame."""
    hand_q = states[..., layout.hand_quat]
    hand_q = hand_q / np.linalg.norm(hand_q, axis=-1, keepdims=True)
    obj_q = states[..., layout.object_quat]
    obj_q = obj_q / np.linalg.norm(obj_q, axis=-1, keepdims=True)
    offset = _com_world(states, layout, com) - states[..., layout.hand_pos]
    inv = quat.conjugate(hand_q)
    return quat.rotate(inv, offset), quat.multiply(inv, obj_q)


def decide(
    scene: Scene,
    layout: Layout,
    phase: np.ndarray,
    phase_start: np.ndarray,
    rel_pos: np.ndarray,
    rel_quat: np.ndarray,
    states: np.ndarray,
    touch: np.ndarray,
    targets: np.ndarray,
) -> Decision:
    """Advance each trial's phase after a chunk.

    Args:
        phase, phase_start, rel_pos, rel_quat: (B,), (B,), (B, 3), (B, 4) slot bookkeeping.
        states: (B, C, nstate) the state after each step of the chunk.
        touch: (B, C, 2) pad normal forces after each step, newtons.
        targets: (B, C) servo targets applied during the chunk (tendon length), metres.
    """
    p = scene.protocol
    com = scene.inertia.com
    b = len(phase)
    end = states[:, -1]
    now = end[:, layout.time]
    failure = np.full(b, -1, dtype=np.int64)
    new_phase = phase.copy()
    new_start = phase_start.copy()
    new_rel_pos, new_rel_quat = rel_pos.copy(), rel_quat.copy()
    close_shift = np.zeros(b)
    close_rotation = np.zeros(b)
    slip = np.zeros(b)
    slip_rotation = np.zeros(b)

    speeds = np.abs(states[..., layout.qvel])
    diverged = ~np.isfinite(states).all(axis=(1, 2)) | (
        speeds.max(axis=(1, 2), initial=0) > RUNAWAY_SPEED
    )
    diverged |= ~np.isfinite(touch).all(axis=(1, 2))
    safe = np.where(np.isfinite(states), states, 0.0)

    # --- close phase -------------------------------------------------------------------------
    closing = (phase == CLOSE) & ~diverged
    travel = safe[..., layout.fingers].sum(axis=-1)  # (B, C) tendon length
    travel_rate = safe[..., layout.finger_vel].sum(axis=-1)
    force = scene.servo_stiffness * (targets - travel) - scene.servo_damping * travel_rate
    saturated = force >= 0.98 * p.force_limit
    both = (touch > TOUCH_MIN).all(axis=-1)
    stalled = (both & saturated & (np.abs(travel_rate) < STALL_SPEED)).all(axis=1)
    empty = travel[:, -1] >= scene.gripper.max_opening - CLOSED_MARGIN
    timeout = (now - phase_start) >= scene.close_timeout - 1e-9
    q_obj = safe[:, -1, layout.object_quat]
    q_obj = q_obj / np.maximum(np.linalg.norm(q_obj, axis=-1, keepdims=True), 1e-12)
    shift = np.linalg.norm(_com_world(safe[:, -1], layout, com) - com, axis=-1)
    turned = quat.angle(q_obj)
    ends = closing & (stalled | empty | timeout)
    close_shift[ends] = shift[ends]
    close_rotation[ends] = turned[ends]
    failure[closing & empty] = CODE["escaped"]
    failure[closing & ~empty & ~stalled & timeout] = CODE["no_stall"]
    good = closing & stalled & ~empty
    failure[good & (shift > p.max_close_shift)] = CODE["pushed"]
    failure[good & (shift <= p.max_close_shift) & (turned > p.max_close_rotation)] = CODE["turned"]
    starts_move = good & (shift <= p.max_close_shift) & (turned <= p.max_close_rotation)
    new_phase[starts_move] = MOVE
    new_start[starts_move] = now[starts_move]
    if starts_move.any():
        pos, q = _relative(safe[starts_move, -1], layout, com)
        new_rel_pos[starts_move], new_rel_quat[starts_move] = pos, q

    # --- move phase --------------------------------------------------------------------------
    moving = (phase == MOVE) & ~diverged
    if moving.any():
        pos, q = _relative(safe[moving], layout, com)  # (M, C, 3), (M, C, 4)
        d = np.linalg.norm(pos - rel_pos[moving, None, :], axis=-1)  # (M, C)
        r = quat.angle(quat.multiply(quat.conjugate(rel_quat[moving, None, :]), q))
        # A finger that touched nothing for a whole chunk has lost the object.
        lost = (touch[moving] <= TOUCH_MIN).all(axis=1).any(axis=-1)
        out = (d > p.max_slip) | (r > p.max_slip_rotation)
        dropped = out.any(axis=1) | lost
        first = np.where(out.any(axis=1), out.argmax(axis=1), d.shape[1] - 1)
        rows = np.arange(len(first))
        slip[moving] = d[rows, first]
        slip_rotation[moving] = r[rows, first]
        finished = (now[moving] - phase_start[moving]) >= p.move_time - 1e-9
        result = np.where(dropped, CODE["dropped"], np.where(finished, CODE["held"], -1))
        failure[moving] = result

    failure[diverged] = CODE["unstable"]
    new_phase[failure >= 0] = DONE
    return Decision(
        new_phase,
        failure,
        ends | ((phase == CLOSE) & diverged),
        close_shift,
        close_rotation,
        slip,
        slip_rotation,
        new_rel_pos,
        new_rel_quat,
        new_start,
    )
