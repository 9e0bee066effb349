"""The MuJoCo pad model against Coulomb force closure (issue 15: physics that agrees with labels).

Two contacts squeezed towards each other hold an object, with friction μ and no other load,
exactly when the line between them lies inside both friction cones: when each contact normal
makes an angle α ≤ atan μ with that line (the two-contact force-closure rule the grasp labels'
``min_friction`` = tan α comes from). Each test here builds the case the rule speaks of and checks
that the simulated trial (``grasptune.sim``) agrees:

- a light wedge between the pads, its two squeezed faces tilted by a half-angle α, is held when
  tan α is well below μ and is squeezed out towards its wide end when tan α is above μ;
- on real scans, grasps labelled with a small ``min_friction`` are held far more often than
  grasps labelled with one above the simulated pad friction.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from conftest import shared_objects_dir
from grasptune.sim import trial as tr
from grasptune.sim.decompose import ConvexParts
from grasptune.sim.engine import RolloutEngine
from grasptune.sim.protocol import SimProtocol
from grasptune.sim.scene import Scene, build_scene, object_inertia
from grasptune.types import FAILURE_REASONS

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

# --- the wedge -----------------------------------------------------------------------------------
#
# Grasp frame = object frame: x the approach (palm at -x, fingertips at +x), y the closing axis,
# z the finger width. The wedge is a prism along z whose cross-section in the x-y plane is a
# trapezoid, symmetric about y = 0, widening towards +x: its faces y = ±(HALF_WIDTH + (x - tip)
# tan α), tip = the pads' fingertip edge (x = pad_length / 2). It reaches FRONT beyond the
# fingertips, so the pads meet the tilted faces with their fingertip edges (the wedge is narrower
# everywhere else between the pads): the contact normal is the face's, at α to the closing axis.
# The inward normal of each face points to +x: a squeeze pushes the wedge towards its wide end,
# resisted only by friction, which can hold it as long as tan α ≤ μ.

WEDGE_MASS = 0.03
"""kg: its weight (0.3 N) is negligible next to the 25 N per finger squeeze."""
HALF_WIDTH = 0.02
"""Half the wedge's width at the fingertip edge, metres (40 mm, inside the Franka's 80 mm)."""
BACK = 0.03
"""The wedge's largest extent from the fingertip edge towards the palm, metres (the palm face is
46 mm behind the tip); less where the wedge narrows to NARROWEST first."""
NARROWEST = 0.004
"""Half-width of the wedge's narrow end at the steepest angles, metres."""
FRONT = 0.01
"""Extent beyond the fingertip edge, metres (74.6 mm wide there at α = 60°)."""
LENGTH = 0.03
"""Along z, metres: longer than the 18 mm pad, so the whole fingertip edge rests on the face."""


def wedge(gripper, alpha: float) -> trimesh.Trimesh:
    """The wedge of half-angle ``alpha`` (radians) for ``gripper``, object = grasp frame."""
    t = math.tan(alpha)
    tip = gripper.pad_length / 2
    back = min(BACK, (HALF_WIDTH - NARROWEST) / t)
    xs = (tip - back, tip + FRONT)
    half = (HALF_WIDTH - back * t, HALF_WIDTH + FRONT * t)
    corners = [
        (x, side * h, z)
        for x, h in zip(xs, half)
        for side in (-1, 1)
        for z in (-LENGTH / 2, LENGTH / 2)
    ]
    return trimesh.Trimesh(vertices=np.array(corners)).convex_hull


def wedge_scene(gripper, friction: float, alpha: float) -> Scene:
    """The trial scene of the wedge, pad friction ``friction``, the protocol's default force."""
    mesh = wedge(gripper, alpha)
    parts = ConvexParts([np.asarray(mesh.vertices)], 0.0, False, "wedge")
    inertia = object_inertia(mesh, mass=WEDGE_MASS)
    return build_scene(parts, inertia, gripper, SimProtocol(friction=friction))


def wedge_setup(gripper) -> tr.TrialSetup:
    """The grasp at the object frame's origin; each finger travels to the wedge's width."""
    travel = gripper.max_opening / 2 - HALF_WIDTH
    return tr.make_setup(np.eye(4)[None], np.array([[travel, travel]]), gripper.max_opening)


def trial(scene: Scene):
    """The full trial (close, lift, turn, hold) of the wedge grasp."""
    return RolloutEngine(threads=1).run(scene, wedge_setup(scene.gripper))


def close_motion(scene: Scene, duration: float = 0.3):
    """Step the close phase alone for ``duration`` seconds, under the trial's own controls.

    Returns:
        The wedge's centre-of-mass displacement (3,), metres, and the object-finger contacts at
        the first step where both pads press with over 1 N: their normals (K, 3) and points
        (K, 3), world = object frame at the start.
    """
    import mujoco

    model = scene.model
    layout = tr.Layout.of(model)
    setup = wedge_setup(scene.gripper)
    data = mujoco.MjData(model)
    full = mujoco.mjtState.mjSTATE_FULLPHYSICS
    mujoco.mj_setState(model, data, tr.initial_states(scene, layout, setup)[0], full)
    mujoco.mj_forward(model, data)
    body = model.body("object").id
    fingers = {model.body("left").id, model.body("right").id}
    start = data.xipos[body].copy()
    steps = round(duration / scene.protocol.timestep)
    phase, t0 = np.array([tr.CLOSE]), np.zeros(1)
    ctrl = tr.controls(
        scene, layout, phase, t0, setup.start_travel, setup.hand_pos, setup.hand_quat, steps
    )[0]
    normals = points = None
    for k in range(steps):
        mujoco.mj_setState(model, data, ctrl[k], layout.control_spec)
        mujoco.mj_step(model, data)
        if normals is None and (data.sensordata[:2] > 1.0).all():
            bodies = model.geom_bodyid
            on_finger = [
                i
                for i, c in enumerate(data.contact[: data.ncon])
                if {bodies[c.geom1], bodies[c.geom2]} & fingers
            ]
            normals = np.array([data.contact.frame[i][:3] for i in on_finger])
            points = np.array([data.contact.pos[i] for i in on_finger])
    assert normals is not None, "the pads never pressed on the wedge"
    return data.xipos[body] - start, normals, points


def name(outcomes) -> str:
    return FAILURE_REASONS[outcomes.failure[0]]


@pytest.mark.parametrize("degrees", [16.7, 36.9, 60.0])
def test_the_pads_meet_the_wedge_with_their_edges_and_the_face_normal(franka, degrees):
    """The premise of the wedge tests: the contacts lie on the pads' fingertip edges, on both
    sides of the wedge, and their normals are the tilted faces' (at α to the closing axis, in the
    x-y plane), not the pads' (along y)."""
    alpha = math.radians(degrees)
    _, normals, points = close_motion(wedge_scene(franka, 1.0, alpha), duration=0.15)
    assert len(normals) >= 2
    assert (points[:, 1] > 0).any() and (points[:, 1] < 0).any(), "one pad carries no contact"
    np.testing.assert_allclose(points[:, 0], franka.pad_length / 2, atol=0.5e-3)
    tilt = np.degrees(np.arccos(np.clip(np.abs(normals[:, 1]), 0.0, 1.0)))
    np.testing.assert_allclose(tilt, degrees, atol=0.5)
    np.testing.assert_allclose(normals[:, 2], 0.0, atol=1e-6)


#: Held within 10 % of Coulomb's boundary at μ = 0.5 and μ = 1.0. This needs the protocol's
#: impratio of 100: at MuJoCo's usual 10, soft friction lets the wedge creep under the tangential
#: load (2.1 mm/s at α = 30°, whatever μ), the fingers creep together faster than the stall test
#: allows past α ≈ 27°, and the trial fails "no_stall" however large μ is.
HOLDS = [
    (0.5, 0.6),  # α = 16.7°
    (0.5, 0.9),  # α = 24.2°: the Coulomb boundary is reproduced within 10 % at μ = 0.5
    (1.0, math.tan(math.radians(20.0))),  # α = 20°, tan α = 0.36 μ
    (1.0, math.tan(math.radians(30.0))),  # α = 30°
    (1.0, 0.9),  # α = 42°
]
SLIPS = [
    (0.5, 1.5),  # α = 36.9°
    (0.5, 1.1),  # α = 28.8°
    (1.0, 1.1),  # α = 47.7°
    (1.0, math.tan(math.radians(60.0))),  # α = 60°, tan α = 1.73 μ
]


@pytest.mark.parametrize(("friction", "ratio"), HOLDS, ids=lambda v: f"{v:.3g}")
def test_a_wedge_inside_the_friction_cone_is_held(franka, friction, ratio):
    """tan α = ratio x μ < μ: the line between the contacts lies inside both friction cones, the
    squeeze cannot push the wedge out, and it stays put through closing, lift and turn."""
    alpha = math.atan(ratio * friction)
    out = trial(wedge_scene(franka, friction, alpha))
    print(
        f"mu={friction} alpha={math.degrees(alpha):.1f} deg: {name(out)}, "
        f"close_shift {out.close_shift[0] * 1e3:.2f} mm, slip {out.slip[0] * 1e3:.2f} mm"
    )
    assert out.held[0], name(out)
    assert out.close_shift[0] < 1e-3
    assert out.slip[0] < 3e-3


@pytest.mark.parametrize(("friction", "ratio"), SLIPS, ids=lambda v: f"{v:.3g}")
def test_a_wedge_outside_the_friction_cone_is_squeezed_out_towards_its_wide_end(
    franka, friction, ratio
):
    """tan α = ratio x μ > μ: friction cannot balance the normal forces' component along the
    approach axis, so the squeeze shoots the wedge out of the closing fingers along +x (its wide
    end): the fingers close on nothing ("escaped") before the lift even starts."""
    alpha = math.atan(ratio * friction)
    scene = wedge_scene(franka, friction, alpha)
    out = trial(scene)
    moved, _, _ = close_motion(scene)
    print(
        f"mu={friction} alpha={math.degrees(alpha):.1f} deg: {name(out)}, "
        f"close_shift {out.close_shift[0] * 1e3:.1f} mm, after 0.3 s of closing the wedge moved "
        f"{np.round(moved * 1e3, 2)} mm"
    )
    assert not out.held[0]
    assert name(out) == "escaped"
    assert out.close_shift[0] > scene.protocol.max_close_shift
    assert moved[0] > 0.01, "the wedge must leave towards its wide end, +x"
    assert np.abs(moved[1:]).max() < 0.05 * moved[0], "and only along the approach axis"


# --- real scans ----------------------------------------------------------------------------------

#: A box-like and a round shared scan, with their published YCB masses (MASSES.md), kg.
REAL_OBJECTS = [("061_foam_brick", 0.028), ("013_apple", 0.068)]


@pytest.mark.slow
@pytest.mark.parametrize(("obj", "mass"), REAL_OBJECTS)
def test_held_rate_falls_with_the_labelled_min_friction(obj, mass, tmp_path, monkeypatch):
    """Grasps labelled force-closed at μ ≤ 0.4 need far less friction than the pads' μ = 1 and
    must be held far more often than grasps that need μ > 1.0, which Coulomb friction at μ = 1
    cannot hold by force closure alone.

    About 1,500 grasps are generated, simulated at the default protocol (25 N, μ = 1) and
    bucketed by their stored ``min_friction``; each object takes about 25-40 s on 2 cores (a cold
    convex decomposition of the brick into 40 parts is half of it).
    """
    folder = shared_objects_dir()
    if folder is None or not (folder / f"{obj}.obj").is_file():
        pytest.skip(f"the shared scan {obj}.obj is not present (../shared/objects)")
    from grasptune.api import load_dataset
    from grasptune.pipeline import GenerateConfig, generate
    from grasptune.sim.runner import SimulateConfig, simulate

    monkeypatch.setenv("GRASPTUNE_CACHE", str(tmp_path / "cache"))  # a cold decomposition
    path = tmp_path / f"{obj}.h5"
    generate(folder / f"{obj}.obj", path, GenerateConfig(num_grasps=1500, seed=0, mass=mass))
    simulate(path, SimulateConfig(workers=2))
    dataset = load_dataset(path)
    sim = dataset.simulation()
    assert sim["attrs"]["mass"] == pytest.approx(mass)
    assert sim["attrs"]["friction"] == pytest.approx(1.0)
    mu = dataset.grasps.min_friction
    held = np.asarray(sim["held"], dtype=bool)
    low, high = mu <= 0.4, mu > 1.0
    rates = {}
    for label, bucket in (
        ("mu <= 0.4", low),
        ("0.4 < mu <= 1.0", ~low & ~high),
        ("mu > 1.0", high),
    ):
        rates[label] = float(held[bucket].mean()) if bucket.any() else float("nan")
        print(f"{obj}: {label}: {bucket.sum()} grasps, held {rates[label]:.2f}")
    assert low.sum() >= 30 and high.sum() >= 30, "too few grasps in a bucket to compare"
    assert rates["mu <= 0.4"] > rates["mu > 1.0"] + 0.3
