"""Engines that run grasp trials: the interface, MuJoCo's batched CPU rollout, a plain step loop.

An engine takes a compiled :class:`~grasptune.sim.scene.Scene` and a :class:`TrialSetup` and
returns :class:`~grasptune.types.TrialOutcomes`; callers (the runner, the CLI, Ray tasks) only see
:class:`TrialEngine`, so a GPU batch engine (MuJoCo Warp / MJX) can be added beside these without
touching them.

:class:`RolloutEngine` keeps a batch of trial slots full: it steps every occupied slot for one
chunk with ``mujoco.rollout`` (C++ threads, no Python per step), decides which trials finished
(:func:`grasptune.sim.trial.decide`) and refills the freed slots with the next trials. The solver's
warm start is reset at every chunk boundary, so a trial's outcome depends only on its own inputs.
:func:`run_trial_loop` runs one trial with ``mj_step`` in a Python loop under exactly the same
rules; the tests check that both agree.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Protocol

import numpy as np

from grasptune.sim import trial as tr
from grasptune.sim.scene import Scene
from grasptune.types import TrialOutcomes

Progress = Callable[[int], None]
"""Called with the number of trials that finished since the last call."""


class TrialEngine(Protocol):
    """Runs trials of one scene."""

    name: str

    def run(
        self, scene: Scene, setup: tr.TrialSetup, *, progress: Progress | None = None
    ) -> TrialOutcomes: ...


def chunk_steps(scene: Scene) -> int:
    """Steps per decision chunk: the settle time, so a stall is judged over one whole chunk."""
    return max(1, round(scene.protocol.settle_time / scene.protocol.timestep))


#: Spacing of the collision checks along the pre-close, metres.
START_CHECK_STEP = 0.002


def check_start(
    scene: Scene, layout: tr.Layout, setup: tr.TrialSetup
) -> tuple[tr.TrialSetup, np.ndarray]:
    """Check each trial's starting configuration against the simulated object.

    An open gripper that intersects the object's convex parts (which bulge out of the mesh by a
    millimetre or two where it is concave, and grasps the generator found to just fit) cannot
    start: the trial is returned as blocked. Otherwise the pre-closed start is checked every
    ``START_CHECK_STEP`` along the way from open: the stored finger travel comes from surface
    samples between the pads only, so where a part of the object lies nearer than they say, or
    the finger bodies behind the pads would pass through something, the trial starts from the
    open gripper instead.

    A trial whose inputs are not finite cannot start either; it is returned as unstable without
    being stepped (MuJoCo would only warn and diverge).

    Returns:
        The setup with corrected starts, and (N,) int: the failure code of each trial that cannot
        start, -1 for the others.
    """
    import mujoco

    model = scene.model
    data = mujoco.MjData(model)
    start = setup.start_travel.copy()
    blocked = np.full(len(setup), -1, dtype=np.int64)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS

    def touches(state: np.ndarray) -> bool:
        mujoco.mj_setState(model, data, state, spec)
        mujoco.mj_kinematics(model, data)
        mujoco.mj_collision(model, data)
        return bool(data.ncon and (data.contact.dist[: data.ncon] < 0).any())

    states = tr.initial_states(scene, layout, setup)
    finite = np.isfinite(states).all(axis=1)
    blocked[~finite] = tr.CODE["unstable"]
    for i in np.flatnonzero(finite):
        state = states[i].copy()
        state[layout.fingers] = 0.0
        if touches(state):
            blocked[i] = tr.CODE["blocked"]
            start[i] = 0.0
            continue
        # The fingers must be able to reach their start: check the pre-close every 2 mm.
        for travel in np.append(np.arange(START_CHECK_STEP, start[i], START_CHECK_STEP), start[i]):
            if travel <= 0:
                continue
            state[layout.fingers] = travel
            if touches(state):
                start[i] = 0.0
                break
    return tr.TrialSetup(setup.hand_pos, setup.hand_quat, start), blocked


class _Results:
    """Output arrays filled as trials finish."""

    def __init__(self, n: int):
        self.failure = np.full(n, -1, dtype=np.int8)
        self.close_shift = np.zeros(n)
        self.close_rotation = np.zeros(n)
        self.slip = np.zeros(n)
        self.slip_rotation = np.zeros(n)
        self.sim_time = np.zeros(n)

    def record(self, trials: np.ndarray, decision: tr.Decision, now: np.ndarray) -> None:
        c = decision.close_ended
        self.close_shift[trials[c]] = decision.close_shift[c]
        self.close_rotation[trials[c]] = decision.close_rotation[c]
        done = decision.failure >= 0
        self.failure[trials[done]] = decision.failure[done]
        self.slip[trials[done]] = decision.slip[done]
        self.slip_rotation[trials[done]] = decision.slip_rotation[done]
        self.sim_time[trials[done]] = now[done]

    def outcomes(self) -> TrialOutcomes:
        if (self.failure < 0).any():
            raise RuntimeError("some trials did not finish")
        return TrialOutcomes(
            held=self.failure == 0,
            failure=self.failure,
            close_shift=self.close_shift,
            close_rotation=self.close_rotation,
            slip=self.slip,
            slip_rotation=self.slip_rotation,
            sim_time=self.sim_time,
        )


def _max_chunks(scene: Scene) -> int:
    p = scene.protocol
    total = scene.close_timeout + p.move_time
    return int(np.ceil(total / (chunk_steps(scene) * p.timestep))) + 2


class RolloutEngine:
    """Batched trials with ``mujoco.rollout`` on ``threads`` threads.

    Args:
        threads: worker threads (1 runs in the calling thread).
        batch: trial slots stepped together per chunk.
    """

    name = "mujoco-rollout"

    def __init__(self, *, threads: int = 1, batch: int = 256):
        if threads < 1 or batch < 1:
            raise ValueError("threads and batch must be positive")
        self.threads = threads
        self.batch = batch
        self.timings: dict[str, float] = {}
        """Seconds spent in each part of the runs so far: start checks, physics, bookkeeping."""
        self.warnings = 0
        """MuJoCo warnings raised while stepping, over all runs so far (0 is expected)."""

    def run(
        self, scene: Scene, setup: tr.TrialSetup, *, progress: Progress | None = None
    ) -> TrialOutcomes:
        import mujoco
        from mujoco import rollout

        model = scene.model
        layout = tr.Layout.of(model)
        clock = time.perf_counter()
        checks_before = self.timings.get("start_checks", 0.0)
        setup, blocked = check_start(scene, layout, setup)
        self._add("start_checks", clock)
        physics = 0.0
        n = len(setup)
        results = _Results(n)
        cannot = blocked >= 0
        results.failure[cannot] = blocked[cannot]
        queue = np.flatnonzero(~cannot)
        if progress is not None and cannot.any():
            progress(int(cannot.sum()))
        steps = chunk_steps(scene)
        size = min(self.batch, max(n, 1))
        slots = tr.Slots.empty(size, layout.nstate)
        datas = [mujoco.MjData(model) for _ in range(self.threads)]
        next_trial = 0
        state_out = np.zeros((size, steps, layout.nstate))
        sensor_out = np.zeros((size, steps, model.nsensordata))
        limit = _max_chunks(scene)
        chunks = np.zeros(size, dtype=np.int64)
        runner = rollout.Rollout(nthread=self.threads) if self.threads > 1 else None
        try:
            while True:
                free = np.flatnonzero(slots.trial < 0)
                take = min(len(free), len(queue) - next_trial)
                if take:
                    new = free[:take]
                    ids = queue[next_trial : next_trial + take]
                    next_trial += take
                    slots.trial[new] = ids
                    slots.phase[new] = tr.CLOSE
                    slots.phase_start[new] = 0.0
                    slots.state[new] = tr.initial_states(scene, layout, setup.take(ids))
                    chunks[new] = 0
                busy = np.flatnonzero(slots.trial >= 0)
                if not len(busy):
                    break
                trials = slots.trial[busy]
                ctrl = tr.controls(
                    scene,
                    layout,
                    slots.phase[busy],
                    slots.state[busy, layout.time] - slots.phase_start[busy],
                    setup.start_travel[trials],
                    setup.hand_pos[trials],
                    setup.hand_quat[trials],
                    steps,
                )
                m = len(busy)
                tick = time.perf_counter()
                rollout_chunk(
                    model, datas, runner, layout, slots.state[busy], ctrl, state_out, sensor_out
                )
                physics += time.perf_counter() - tick
                states, touch = state_out[:m], sensor_out[:m, :, :2]
                decision = tr.decide(
                    scene,
                    layout,
                    slots.phase[busy],
                    slots.phase_start[busy],
                    slots.rel_pos[busy],
                    slots.rel_quat[busy],
                    states,
                    touch,
                    ctrl[..., layout.ctrl],
                )
                chunks[busy] += 1
                stuck = (decision.failure < 0) & (chunks[busy] >= limit)
                if stuck.any():  # cannot happen with finite timeouts; guards against a bug
                    decision.failure[stuck] = tr.CODE["unstable"]
                now = states[:, -1, layout.time]
                results.record(trials, decision, now)
                slots.state[busy] = states[:, -1]
                slots.phase[busy] = decision.phase
                slots.phase_start[busy] = decision.phase_start
                slots.rel_pos[busy] = decision.rel_pos
                slots.rel_quat[busy] = decision.rel_quat
                done = decision.failure >= 0
                slots.trial[busy[done]] = -1
                if progress is not None and done.any():
                    progress(int(done.sum()))
        finally:
            if runner is not None:
                runner.close()
            total = time.perf_counter() - clock
            self.timings["physics"] = self.timings.get("physics", 0.0) + physics
            checks = self.timings["start_checks"] - checks_before
            self.timings["bookkeeping"] = (
                self.timings.get("bookkeeping", 0.0) + total - physics - checks
            )
            self.warnings += _warnings(datas)
        return results.outcomes()

    def _add(self, key: str, since: float) -> None:
        self.timings[key] = self.timings.get(key, 0.0) + time.perf_counter() - since


def rollout_chunk(
    model, datas, runner, layout: tr.Layout, initial, controls, state_out, sensor_out
):
    """Step B trials one chunk from ``initial`` (B, nstate) under ``controls`` (B, C, ncontrol),
    the solver's warm start reset; fills ``state_out[:B]`` and ``sensor_out[:B]`` (B, C, ...).

    ``runner`` is a ``mujoco.rollout.Rollout`` over ``datas`` (one MjData per thread), or None to
    step in the calling thread with ``datas[0]``.
    """
    from mujoco import rollout

    b = len(initial)
    args = dict(
        control_spec=layout.control_spec,
        initial_warmstart=np.zeros((b, model.nv)),
        state=state_out[:b],
        sensordata=sensor_out[:b],
        skip_checks=False,
    )
    if runner is None:
        rollout.rollout(model, datas[0], initial, controls, **args)
    else:
        runner.rollout(model, datas, initial, controls, **args)


def _warnings(datas) -> int:
    """Total count of MuJoCo warnings recorded in ``datas``."""
    return int(sum(w.number for d in datas for w in d.warning))


def run_trial_loop(scene: Scene, setup: tr.TrialSetup, data=None) -> TrialOutcomes:
    """Run trials one at a time with ``mj_step`` in a Python loop (the reference for tests).

    ``data``: the ``mujoco.MjData`` to step (its timers then hold the run's step costs), or
    None for a new one.
    """
    import mujoco

    model = scene.model
    layout = tr.Layout.of(model)
    setup, blocked = check_start(scene, layout, setup)
    data = mujoco.MjData(model) if data is None else data
    steps = chunk_steps(scene)
    results = _Results(len(setup))
    results.failure[blocked >= 0] = blocked[blocked >= 0]
    full = mujoco.mjtState.mjSTATE_FULLPHYSICS
    for i in np.flatnonzero(blocked < 0):
        one = setup.take(np.array([i]))
        state = tr.initial_states(scene, layout, one)
        phase = np.array([tr.CLOSE])
        start = np.zeros(1)
        rel_pos, rel_quat = np.zeros((1, 3)), np.array([[1.0, 0, 0, 0]])
        mujoco.mj_setState(model, data, state[0], full)
        for _ in range(_max_chunks(scene)):
            ctrl = tr.controls(
                scene,
                layout,
                phase,
                np.array([data.time]) - start,
                one.start_travel,
                one.hand_pos,
                one.hand_quat,
                steps,
            )
            data.qacc_warmstart[:] = 0.0
            states = np.zeros((1, steps, layout.nstate))
            touch = np.zeros((1, steps, 2))
            for k in range(steps):
                mujoco.mj_setState(model, data, ctrl[0, k], layout.control_spec)
                mujoco.mj_step(model, data)
                mujoco.mj_getState(model, data, states[0, k], full)
                touch[0, k] = data.sensordata[:2]
            decision = tr.decide(
                scene,
                layout,
                phase,
                start,
                rel_pos,
                rel_quat,
                states,
                touch,
                ctrl[..., layout.ctrl],
            )
            results.record(np.array([i]), decision, states[:, -1, layout.time])
            if decision.failure[0] >= 0:
                break
            phase, start = decision.phase, decision.phase_start
            rel_pos, rel_quat = decision.rel_pos, decision.rel_quat
        else:
            results.failure[i] = tr.CODE["unstable"]
    return results.outcomes()
