"""Physics of the simulated grasp trial: truths a grasp simulator must reproduce."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from grasptune.sim import trial as tr
from grasptune.sim.decompose import ConvexParts, DecompositionOptions, decompose
from grasptune.sim.engine import RolloutEngine, run_trial_loop
from grasptune.sim.protocol import SimProtocol
from grasptune.sim.scene import build_scene, object_inertia
from grasptune.sim.scoring import rescore
from grasptune.types import FAILURE_REASONS

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


def side_grasp(origin, closing=(0.0, 1.0, 0.0), approach=(0.0, 0.0, -1.0)) -> np.ndarray:
    """(4, 4) grasp pose approaching along ``approach``, closing along ``closing``."""
    x = np.asarray(approach, float)
    y = np.asarray(closing, float)
    pose = np.eye(4)
    pose[:3, :3] = np.column_stack([x, y, np.cross(x, y)])
    pose[:3, 3] = origin
    return pose


def box_scene(franka, extents, mass, **protocol):
    box = trimesh.creation.box(extents)
    parts = ConvexParts([np.asarray(box.vertices)], 0.0, False, "box")
    return build_scene(parts, object_inertia(box, mass=mass), franka, SimProtocol(**protocol))


def run(scene, poses, travel):
    setup = tr.make_setup(np.asarray(poses), np.asarray(travel), scene.gripper.max_opening)
    return RolloutEngine(threads=1).run(scene, setup)


def symmetric_travel(scene, width):
    d = (scene.gripper.max_opening - width) / 2
    return [d, d]


def name(outcomes, i=0):
    return FAILURE_REASONS[outcomes.failure[i]]


def test_centred_grasp_on_light_box_holds(franka):
    scene = box_scene(franka, (0.05, 0.05, 0.05), 0.2)
    out = run(scene, [side_grasp([0, 0, 0])], [symmetric_travel(scene, 0.05)])
    assert out.held[0], name(out)
    assert out.close_shift[0] < 0.5e-3
    assert out.slip[0] < 2e-3
    assert out.close_rotation[0] < math.radians(1)


def test_heavy_box_slips_at_25n_and_holds_with_a_higher_cap(franka):
    # mu = 0.5, 25 N per finger: friction can carry 2 * 0.5 * 25 = 25 N; 3 kg weigh 29 N
    # (24,000 kg/m^3: a tungsten box).
    heavy = box_scene(franka, (0.05, 0.05, 0.05), 3.0, friction=0.5)
    pose, travel = [side_grasp([0, 0, 0])], [symmetric_travel(heavy, 0.05)]
    out = run(heavy, pose, travel)
    assert not out.held[0]
    assert name(out) == "dropped"
    # 150 N per finger carries 150 N, over twice the weight under the lift's acceleration.
    strong = box_scene(franka, (0.05, 0.05, 0.05), 3.0, friction=0.5, force_limit=150.0)
    out = run(strong, pose, travel)
    assert out.held[0], name(out)


def test_grasp_far_from_the_centre_of_a_long_heavy_bar_turns_and_fails(franka):
    scene = box_scene(franka, (0.30, 0.03, 0.03), 1.0)
    travel = symmetric_travel(scene, 0.03)
    out = run(scene, [side_grasp([0.12, 0, 0]), side_grasp([0.0, 0, 0])], [travel, travel])
    assert not out.held[0], "an off-centre grasp of a 1 kg bar must not hold at 25 N"
    assert name(out, 0) == "dropped"
    # It turns about the grasp: at the moment the trial is stopped (the centre of mass, 12 cm
    # out, has moved 20 mm in the hand) the bar has rotated by several degrees.
    assert out.slip_rotation[0] > math.radians(3)
    assert out.slip[0] > scene.protocol.max_slip
    assert out.held[1], name(out, 1)


def test_asymmetric_closing_shifts_the_object_and_symmetric_does_not(franka):
    scene = box_scene(franka, (0.04, 0.04, 0.04), 0.2)
    # Grasp point 12 mm off the box centre along the closing axis: the -y finger is 8 mm from the
    # box, the +y finger 32 mm; the near finger pushes the box until the far one arrives.
    out = run(
        scene,
        [side_grasp([0, 0.012, 0]), side_grasp([0, 0, 0])],
        [[0.008, 0.032], [0.02, 0.02]],
    )
    assert out.close_shift[0] == pytest.approx(0.012, abs=1.5e-3)
    assert out.close_shift[1] < 0.5e-3
    assert out.held[1]


def test_same_inputs_same_outcomes_whatever_the_batching(franka):
    scene = box_scene(franka, (0.05, 0.04, 0.06), 0.3)
    rng = np.random.default_rng(0)
    poses = [side_grasp([0, 0, z]) for z in rng.uniform(-0.02, 0.02, 7)]
    travel = [symmetric_travel(scene, 0.04)] * 7
    setup = tr.make_setup(np.array(poses), np.array(travel), franka.max_opening)
    a = RolloutEngine(threads=1, batch=7).run(scene, setup)
    b = RolloutEngine(threads=2, batch=3).run(scene, setup)
    c = RolloutEngine(threads=1, batch=7).run(scene, setup)
    for field in ("failure", "close_shift", "slip", "slip_rotation", "sim_time"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
        np.testing.assert_array_equal(getattr(a, field), getattr(c, field))


def test_batched_rollout_matches_a_plain_step_loop(franka):
    scene = box_scene(franka, (0.05, 0.05, 0.05), 0.5)
    poses = [side_grasp([0, 0.01, 0]), side_grasp([0, 0, 0.015]), side_grasp([0.0, 0, 0])]
    travel = [[0.005, 0.025], [0.015, 0.015], [0.015, 0.015]]
    setup = tr.make_setup(np.array(poses), np.array(travel), franka.max_opening)
    batched = RolloutEngine(threads=2, batch=2).run(scene, setup)
    loop = run_trial_loop(scene, setup)
    np.testing.assert_array_equal(batched.failure, loop.failure)
    np.testing.assert_allclose(batched.close_shift, loop.close_shift, atol=1e-9)
    np.testing.assert_allclose(batched.slip, loop.slip, atol=1e-9)


def test_non_finite_trial_input_fails_as_unstable_beside_a_trial_that_holds(franka):
    scene = box_scene(franka, (0.05, 0.05, 0.05), 0.2)
    setup = tr.make_setup(
        np.array([side_grasp([0, 0, 0]), side_grasp([0, 0, 0])]),
        np.array([[0.015, 0.015]] * 2),
        franka.max_opening,
    )
    broken = tr.TrialSetup(
        setup.hand_pos, setup.hand_quat * np.array([[1.0], [np.nan]]), setup.start_travel
    )
    out = RolloutEngine(threads=1).run(scene, broken)
    assert out.held[0]
    assert name(out, 1) == "unstable"


def test_open_gripper_inside_the_object_is_blocked(franka):
    scene = box_scene(franka, (0.12, 0.12, 0.12), 0.2)  # wider than the 80 mm opening
    out = run(scene, [side_grasp([0, 0, 0])], [[0.0, 0.0]])
    assert name(out) == "blocked"


def test_scene_steps_a_second_without_warnings(franka):
    import mujoco

    scene = box_scene(franka, (0.05, 0.05, 0.05), 0.2)
    data = mujoco.MjData(scene.model)
    data.ctrl[:] = scene.max_target
    mujoco.mj_step(scene.model, data, nstep=int(1.0 / scene.protocol.timestep))
    assert all(w.number == 0 for w in data.warning)
    assert np.isfinite(data.qpos).all()


def test_trials_on_a_decomposed_concave_object_raise_no_mujoco_warning(franka, tmp_path):
    cup = trimesh.creation.annulus(r_min=0.045, r_max=0.052, height=0.06, sections=24)
    parts = decompose(cup, DecompositionOptions(target_faces=0, max_convex_hull=12), cache=tmp_path)
    scene = build_scene(parts, object_inertia(cup, mass=0.2), franka, SimProtocol())
    # Grasp the wall from above, one finger inside the ring and one outside, on either side: with
    # the ring as one convex hull the inner finger would start inside the object.
    poses = [
        side_grasp([0.0485, 0.0, 0.02], closing=(1, 0, 0)),
        side_grasp([-0.0485, 0.0, 0.02], closing=(-1, 0, 0)),
    ]
    setup = tr.make_setup(np.array(poses), np.array([[0.0365, 0.0365]] * 2), franka.max_opening)
    engine = RolloutEngine(threads=2)
    out = engine.run(scene, setup)
    assert engine.warnings == 0
    assert out.held.all(), [name(out, i) for i in range(2)]


def test_decomposition_splits_a_concave_object_and_is_cached(tmp_path):
    ring = trimesh.creation.annulus(r_min=0.03, r_max=0.04, height=0.05, sections=32)
    options = DecompositionOptions(target_faces=0, max_convex_hull=16)
    first = decompose(ring, options, cache=tmp_path)
    assert not first.cached and len(first) >= 4
    second = decompose(ring, options, cache=tmp_path)
    assert second.cached and len(second) == len(first)
    np.testing.assert_array_equal(second.vertices[0], first.vertices[0])
    # A convex object is one part, without running CoACD.
    ball = trimesh.creation.icosphere(subdivisions=3, radius=0.03)
    assert len(decompose(ball, cache=tmp_path)) == 1


def test_mass_from_density_or_mass(franka):
    box = trimesh.creation.box((0.1, 0.1, 0.1))
    assert object_inertia(box, density=500).mass == pytest.approx(0.5)
    inertia = object_inertia(box, mass=1.2)
    assert inertia.density == pytest.approx(1200)
    assert inertia.inertia[0, 0] == pytest.approx(1.2 * (0.01 + 0.01) / 12)
    from grasptune.errors import GrasptuneError

    with pytest.raises(GrasptuneError):
        object_inertia(box, mass=-1)
    with pytest.raises(GrasptuneError):
        object_inertia(box, mass=1, density=2)
    # a mass in grams (68 "kg" for a 1-litre box) or far too light for its volume is refused
    with pytest.raises(GrasptuneError, match="68,000 kg/m\\^3, denser than any metal"):
        object_inertia(box, mass=68.0)
    with pytest.raises(GrasptuneError, match="lighter than air"):
        object_inertia(box, mass=0.0005)
    # under 5 g the trials are numerical artefacts (constants.MIN_SIMULATED_MASS)
    small = trimesh.creation.box((0.02, 0.02, 0.02))
    with pytest.raises(GrasptuneError, match=r"weighs 4 g, less than the 5 g.*--mass 0\.005"):
        object_inertia(small, density=500)
    assert object_inertia(small, mass=0.005).mass == 0.005


def test_generate_refuses_a_mass_its_mesh_cannot_have(tmp_path, capsys):
    from grasptune.cli import main

    mesh = tmp_path / "box.obj"
    trimesh.creation.box((0.05, 0.05, 0.05)).export(mesh)
    code = main(["generate", str(mesh), "--out", str(tmp_path / "b.h5"), "--mass", "37"])
    assert code == 2 and "denser than any metal" in capsys.readouterr().err
    assert not (tmp_path / "b.h5").exists()


def test_rescored_quality_is_zero_for_failures_and_within_unit_range(franka):
    scene = box_scene(franka, (0.05, 0.05, 0.05), 3.0, friction=0.5)
    out = run(scene, [side_grasp([0, 0, 0])], [symmetric_travel(scene, 0.05)])
    assert rescore(np.array([0.2]), np.array([1.0]), out, 0.08)[0] == 0.0
    light = box_scene(franka, (0.05, 0.05, 0.05), 0.2)
    out = run(light, [side_grasp([0, 0, 0])], [symmetric_travel(light, 0.05)])
    score = rescore(np.array([0.2]), np.array([1.0]), out, 0.08)[0]
    assert 0.85 < score <= 0.9  # 1 - 0.2 / 2 = 0.9, less the small motion


def test_protocol_rejects_impossible_settings():
    from grasptune.errors import GrasptuneError

    with pytest.raises(GrasptuneError, match="force_limit"):
        SimProtocol(force_limit=0)
    with pytest.raises(GrasptuneError, match="timestep"):
        SimProtocol(timestep=0.01)
    with pytest.raises(GrasptuneError, match="friction"):
        SimProtocol(friction=float("nan"))


def test_a_state_that_diverges_mid_trial_is_marked_unstable(franka):
    scene = box_scene(franka, (0.05, 0.05, 0.05), 0.2)
    layout = tr.Layout.of(scene.model)
    setup = tr.make_setup(
        np.array([side_grasp([0, 0, 0])] * 2), np.array([[0.015, 0.015]] * 2), 0.08
    )
    states = np.repeat(tr.initial_states(scene, layout, setup)[:, None, :], 5, axis=1)
    states[1, 3, layout.qvel.start] = np.nan  # one trial blows up in the middle of a chunk
    states[0, :, layout.qvel.start] = 1e3  # the other runs away
    decision = tr.decide(
        scene,
        layout,
        np.array([tr.MOVE, tr.CLOSE]),
        np.zeros(2),
        np.zeros((2, 3)),
        np.tile([1.0, 0, 0, 0], (2, 1)),
        states,
        np.zeros((2, 5, 2)),
        np.zeros((2, 5)),
    )
    assert [FAILURE_REASONS[c] for c in decision.failure] == ["unstable", "unstable"]


def test_a_light_object_spinning_fast_is_not_called_diverged(franka):
    # A 12 g cup flicked by a finger spins at up to ~200 rad/s in MuJoCo and then ends as an
    # ordinary outcome: a finite state that moves fast, not a diverged one.
    scene = box_scene(franka, (0.03, 0.03, 0.03), 0.012)
    layout = tr.Layout.of(scene.model)
    setup = tr.make_setup(np.array([side_grasp([0, 0, 0])]), np.array([[0.025, 0.025]]), 0.08)
    states = np.repeat(tr.initial_states(scene, layout, setup)[:, None, :], 5, axis=1)
    states[0, :, layout.qvel.start + 5] = 200.0  # the object's spin about z, rad/s
    decision = tr.decide(
        scene, layout, np.array([tr.CLOSE]), np.zeros(1), np.zeros((1, 3)),
        np.tile([1.0, 0, 0, 0], (1, 1)), states, np.zeros((1, 5, 2)), np.zeros((1, 5)),
    )  # fmt: skip
    assert decision.failure[0] == -1 and decision.phase[0] == tr.CLOSE
