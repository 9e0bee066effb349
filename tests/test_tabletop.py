"""Picking objects off a table in MuJoCo: physical truths of resting, settling and lifting."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from conftest import shared_objects_dir
from grasptune.gripper import load_gripper
from grasptune.sim.decompose import ConvexParts
from grasptune.sim.scene import object_inertia
from grasptune.sim.tabletop import (
    LIFT_FRACTION,
    LIFT_HEIGHT,
    PICK_REASONS,
    TabletopSim,
    build_tabletop_scene,
    execute_grasp,
    sample_resting_pose,
    settle,
)

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

FRANKA = load_gripper("franka")
HALF_PAD = FRANKA.pad_length / 2


def top_down(origin, closing=(1.0, 0.0, 0.0)) -> np.ndarray:
    """(4, 4) world grasp pose approaching along world −z, closing along ``closing``."""
    x = np.array([0.0, 0.0, -1.0])
    y = np.asarray(closing, float)
    pose = np.eye(4)
    pose[:3, :3] = np.column_stack([x, y, np.cross(x, y)])
    pose[:3, 3] = origin
    return pose


def lowest_hand_point(grasp: np.ndarray) -> float:
    """World height of the lowest corner of the open hand's collision boxes at ``grasp``."""
    boxes = FRANKA.boxes().collision  # (3, 2, 3)
    corners = np.array(
        [[b[i, 0], b[j, 1], b[k, 2]] for b in boxes for i in (0, 1) for j in (0, 1) for k in (0, 1)]
    )
    return float(trimesh.transform_points(corners, grasp)[:, 2].min())


def box_scene(extents, mass):
    box = trimesh.creation.box(extents)
    parts = ConvexParts([np.asarray(box.vertices)], 0.0, False, "box")
    return box, build_tabletop_scene(parts, object_inertia(box, mass=mass), FRANKA)


def placed(rotation=None, height=0.0) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3] = np.eye(3) if rotation is None else rotation
    pose[2, 3] = height
    return pose


#: Box 5 x 7 x 12 cm turned a quarter about x: lying on its 5 x 12 face, 7 cm tall, the 5 cm
#: side along world x, the 12 cm side along world y.
QUARTER_X = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


@pytest.fixture(scope="module")
def box():
    return box_scene((0.05, 0.07, 0.12), 0.2)


def world_vertices(mesh, pose):
    return trimesh.transform_points(mesh.vertices, pose)


def test_resting_pose_lies_flat_on_the_table(box):
    mesh, _ = box
    rng = np.random.default_rng(7)
    heights = set()
    for _ in range(12):
        pose = sample_resting_pose(mesh, rng)
        r = pose[:3, :3]
        assert np.allclose(r.T @ r, np.eye(3), atol=1e-9) and np.linalg.det(r) > 0
        z = np.sort(world_vertices(mesh, pose)[:, 2])
        assert abs(z[0]) < 1e-9
        # A face lies flat: the four lowest corners of the box are all on the table.
        assert np.all(np.abs(z[:4]) < 1e-6), z
        heights.add(round(z[-1], 4))
        com = trimesh.transform_points([mesh.center_mass], pose)[0]
        assert np.hypot(*com[:2]) <= 0.01 + 1e-9
    # Several resting faces show up, each at the box's height along one of its sides.
    assert heights <= {0.05, 0.07, 0.12} and len(heights) >= 2


def test_resting_pose_is_deterministic_per_seed(box):
    mesh, _ = box
    a = sample_resting_pose(mesh, np.random.default_rng(3))
    b = sample_resting_pose(mesh, np.random.default_rng(3))
    assert np.array_equal(a, b)


def test_settled_box_stays_where_it_rests(box):
    mesh, scene = box
    rng = np.random.default_rng(11)
    for _ in range(3):
        pose = sample_resting_pose(mesh, rng)
        settled = settle(scene, pose)
        assert np.linalg.norm(settled[:3, 3] - pose[:3, 3]) < 0.003
        cos = (np.trace(pose[:3, :3].T @ settled[:3, :3]) - 1) / 2
        assert np.degrees(np.arccos(np.clip(cos, -1, 1))) < 1.0


def tipped(mesh, degrees):
    """Standing on a 5 x 7 cm face, tipped about x onto an edge: the box topples past
    atan(3.5 / 6) = 30.3 degrees (centre of mass beyond the edge) and rights itself below."""
    tilt = np.radians(degrees)
    c, s = np.cos(tilt), np.sin(tilt)
    pose = placed(np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]))
    pose[2, 3] = -world_vertices(mesh, pose)[:, 2].min()
    return pose


@pytest.mark.parametrize(("degrees", "height"), [(25.0, 0.12), (40.0, 0.07)])
def test_box_tipped_on_its_edge_rights_itself_or_falls_flat(box, degrees, height):
    mesh, scene = box
    settled = settle(scene, tipped(mesh, degrees))
    z = np.sort(world_vertices(mesh, settled)[:, 2])
    assert np.all(np.abs(z[:4]) < 0.0015), z  # on a face
    assert z[-1] == pytest.approx(height, abs=0.002)


def test_centred_top_down_grasp_lifts_the_box(box):
    _, scene = box
    rest = settle(scene, placed(QUARTER_X, 0.035))
    for depth in (0.02, 0.035):  # 2 cm below the top, and at the box's centre
        out = execute_grasp(scene, rest, top_down([0.0, 0.0, 0.07 - depth]))
        assert out.success and out.reason == "held", out
        assert out.lift >= LIFT_FRACTION * LIFT_HEIGHT
        assert out.opening == pytest.approx(0.05, abs=0.002)  # squeezing the 5 cm side
        assert out.push < 0.005
        assert out.warnings == 0


def test_fingers_through_the_table_are_blocked():
    # A flat box, 2 cm tall: from above, the open fingers straddle its 5 cm side and the palm
    # clears its top, so only the table can be in the way.
    _, scene = box_scene((0.05, 0.12, 0.02), 0.1)
    rest = settle(scene, placed(height=0.01))
    grasp = top_down([0.0, 0.0, -0.02 + HALF_PAD])
    assert lowest_hand_point(grasp) == pytest.approx(-0.02)
    tips_below = execute_grasp(scene, rest, grasp)
    assert not tips_below.success and tips_below.reason == "blocked", tips_below
    assert tips_below.sim_time == 0.0  # never stepped
    # The same grasp with the tips 4 mm above the table picks the box up.
    clear = execute_grasp(scene, rest, top_down([0.0, 0.0, 0.004 + HALF_PAD]))
    assert clear.success, clear


def test_approach_tilted_into_the_table_is_blocked(box):
    _, scene = box
    rest = settle(scene, placed(QUARTER_X, 0.035))
    # From the side (+y towards the box), tilted 40 degrees down, grasp point 1 cm above the
    # table: the lower finger lies in the table.
    tilt = np.radians(40.0)
    approach = np.array([0.0, -np.cos(tilt), -np.sin(tilt)])
    pose = np.eye(4)
    pose[:3, :3] = np.column_stack([approach, [1.0, 0.0, 0.0], np.cross(approach, [1.0, 0.0, 0.0])])
    pose[:3, 3] = [0.0, 0.06, 0.01]
    assert lowest_hand_point(pose) < -0.002  # the lower finger edge is in the table
    out = execute_grasp(scene, rest, pose)
    assert not out.success and out.reason == "blocked", out


def test_grasp_beside_the_box_closes_on_nothing(box):
    _, scene = box
    rest = settle(scene, placed(QUARTER_X, 0.035))
    out = execute_grasp(scene, rest, top_down([0.10, 0.0, 0.05]))
    assert not out.success and out.reason == "missed", out
    assert out.opening < 0.001
    assert out.push < 1e-4  # nothing touched the box


def test_heavy_bar_held_off_centre_turns_and_drops():
    _, scene = box_scene((0.3, 0.03, 0.03), 1.0)  # lying along world x
    rest = settle(scene, placed(height=0.015))
    centred = execute_grasp(scene, rest, top_down([0.0, 0.0, 0.015], closing=(0.0, 1.0, 0.0)))
    assert centred.success, centred
    # 12 cm off-centre at 25 N: gravity's 1.2 N m about the closing axis beats the pads'
    # friction torque, the bar swings down in the fingers.
    off = execute_grasp(scene, rest, top_down([0.12, 0.0, 0.015], closing=(0.0, 1.0, 0.0)))
    assert not off.success and off.reason == "dropped", off
    assert off.lift < LIFT_FRACTION * LIFT_HEIGHT


def test_reused_model_gives_the_same_outcome(box):
    _, scene = box
    rest = settle(scene, placed(QUARTER_X, 0.035))
    grasp = top_down([0.0, 0.0, 0.05])
    import mujoco

    data = mujoco.MjData(scene.model)
    first = execute_grasp(scene, rest, grasp, data=data)
    execute_grasp(scene, rest, top_down([0.10, 0.0, 0.05]), data=data)  # a different trial
    again = execute_grasp(scene, rest, grasp, data=data)
    assert first == again
    assert first == execute_grasp(scene, rest, grasp)


def test_real_scan_trial_has_no_warnings():
    folder = shared_objects_dir()
    if folder is None or not (folder / "061_foam_brick.obj").is_file():
        pytest.skip("the shared objects are not beside this checkout")
    from grasptune.io.mesh import load_object

    mesh = load_object(folder / "061_foam_brick.obj").mesh
    sim = TabletopSim(mesh, FRANKA, mass=0.03)  # YCB foam brick: 28 g
    rest = sim.sample_pose(np.random.default_rng(0))
    assert sum(w.number for w in sim.data.warning) == 0  # settling raised no MuJoCo warning
    points = world_vertices(mesh, rest)
    com = trimesh.transform_points([mesh.center_mass], rest)[0]
    # Close across the narrower horizontal principal direction, 2 cm below the top.
    _, axes = np.linalg.eigh(np.cov((points[:, :2] - com[:2]).T))
    grasp = top_down([com[0], com[1], points[:, 2].max() - 0.02], closing=(*axes[:, 0], 0.0))
    out = sim.execute(rest, grasp)
    assert out.reason in PICK_REASONS
    assert out.warnings == 0
    assert out.success, out
