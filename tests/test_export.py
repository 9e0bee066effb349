"""grasptune export: GraspNet, ACRONYM and PointNetGPD converters, files and the CLI verb."""

import json
import os
import shutil

import h5py
import numpy as np
import pytest
import trimesh
import typer

from grasptune import cli
from grasptune.errors import GrasptuneError
from grasptune.export import files, formats
from grasptune.export.commands import register
from grasptune.export.exporter import export_dataset, read_exported_grasps
from grasptune.gripper import load_gripper
from grasptune.io.dataset import read_grasps, write_sim_scores
from grasptune.pipeline import GenerateConfig, generate
from grasptune.types import FAILURE_REASONS

N_GRASPS = 100


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """100 grasps of a 40 x 60 x 100 mm box, off-centre, Franka hand, with centre-line contacts:
    they lie on the grasp frame's closing axis, at ± width / 2, which makes them an exact oracle
    of each format's frame (pad contacts lie anywhere on the pads)."""
    folder = tmp_path_factory.mktemp("export")
    box = trimesh.creation.box(extents=(0.04, 0.06, 0.10))
    box.apply_translation((0.3, -0.2, 0.05))
    box.export(folder / "box.obj")
    out = folder / "box.h5"
    config = GenerateConfig(num_grasps=N_GRASPS, region_points=64, contact_model="centre-line")
    generate(folder / "box.obj", out, config)
    return out


@pytest.fixture(scope="module")
def sim_dataset(dataset, tmp_path_factory):
    """The same dataset with a (synthetic) simulation result: 60 held, 30 failed (20 dropped the
    object, 10 did not stall), 10 not run."""
    path = tmp_path_factory.mktemp("sim") / "box_sim.h5"
    shutil.copyfile(dataset, path)
    rng = np.random.default_rng(7)
    n = N_GRASPS
    failure = np.zeros(n, dtype=np.int8)
    failure[60:80] = FAILURE_REASONS.index("dropped")
    failure[80:90] = FAILURE_REASONS.index("no_stall")
    failure[90:] = -1
    held = failure == 0
    motion = rng.uniform(0, 0.01, (4, n))
    motion[:, 90:] = np.nan
    arrays = {
        "held": held,
        "failure": failure,
        "close_shift": motion[0],
        "close_rotation": motion[1],
        "slip": motion[2],
        "slip_rotation": motion[3],
        "sim_time": np.where(failure >= 0, 1.5, 0.0),
        "score": np.where(held, rng.uniform(0.2, 1.0, n), 0.0),
    }
    inertia = np.diag([1e-4, 2e-4, 3e-4])
    attrs = {
        "mass": 0.12,
        "density": 500.0,
        "friction": 1.0,
        "com": [0.3, -0.2, 0.05],
        "inertia": inertia.tolist(),
    }
    write_sim_scores(path, "default", arrays, attrs)
    return path


def random_poses(rng, n):
    """(n, 4, 4) poses with uniformly random rotations, the last two with a vertical closing axis
    (dex-net's special case)."""
    q, r = np.linalg.qr(rng.normal(size=(n, 3, 3)))
    q *= np.sign(np.diagonal(r, axis1=1, axis2=2))[:, None, :]
    q[np.linalg.det(q) < 0, :, 2] *= -1
    q[-1] = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]  # closing axis +z
    q[-2] = [[1, 0, 0], [0, 0, 1], [0, -1, 0]]  # closing axis -z
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, :3, :3] = q
    poses[:, :3, 3] = rng.uniform(-0.5, 0.5, (n, 3))
    return poses


def to_local(poses, points):
    """(N, K, 3) object-frame points in each grasp's frame."""
    return np.einsum("nji,nkj->nki", poses[:, :3, :3], points - poses[:, None, :3, 3])


# --- pure array round trips ----------------------------------------------------------------


def test_array_round_trips_reproduce_poses_and_widths(rng):
    poses = random_poses(rng, 500)
    assert np.allclose(poses[-2:, :3, 1], [[0, 0, -1], [0, 0, 1]])
    widths = rng.uniform(0.0, 0.08, 500)
    scores = rng.uniform(0, 1, 500)
    depths = rng.uniform(0.0, 0.04, 500)

    rows = formats.to_graspnet(poses, widths, scores, depth=depths, object_id=3)
    back = formats.from_graspnet(rows)
    np.testing.assert_allclose(back.poses, poses, atol=1e-9)
    np.testing.assert_allclose(back.widths, widths, atol=1e-12)
    np.testing.assert_allclose(back.scores, scores)
    np.testing.assert_allclose(back.depths, depths)
    assert np.all(back.object_ids == 3)

    for offset in (0.0, 0.1034, 0.14225):
        transforms = formats.to_acronym(poses, offset)
        np.testing.assert_allclose(formats.from_acronym(transforms, offset), poses, atol=1e-12)

    rows = formats.to_pointnetgpd(poses, 0.08, np.full(500, 0.4))
    np.testing.assert_allclose(formats.from_pointnetgpd(rows), poses, atol=1e-9)
    points = rng.normal(size=(500, 7, 3))
    round_trip = formats.from_pointnetgpd_points(formats.to_pointnetgpd_points(points))
    np.testing.assert_array_equal(round_trip, points)

    # No grasps: empty arrays of the right shapes.
    empty = np.zeros((0, 4, 4))
    assert formats.to_graspnet(empty, [], [], depth=0.01).shape == (0, 17)
    assert formats.from_graspnet(np.zeros((0, 17))).poses.shape == (0, 4, 4)
    assert formats.to_pointnetgpd(empty, 0.08, []).shape == (0, 12)
    assert formats.to_acronym(empty, 0.1).shape == (0, 4, 4)


def test_converted_frames_are_right_handed_rotations(rng):
    poses = random_poses(rng, 50)
    for rotations in (
        formats.to_acronym(poses, 0.1)[:, :3, :3],
        formats.from_pointnetgpd(formats.to_pointnetgpd(poses, 0.08, np.ones(50)))[:, :3, :3],
    ):
        np.testing.assert_allclose(np.linalg.det(rotations), 1.0, atol=1e-12)
        eye = np.einsum("nji,njk->nik", rotations, rotations)
        np.testing.assert_allclose(eye, np.broadcast_to(np.eye(3), eye.shape), atol=1e-12)


def test_nearest_rotation_repairs_float32_rotations(rng):
    poses = random_poses(rng, 100)
    noisy = poses[:, :3, :3].astype(np.float32).astype(float)
    fixed = formats.nearest_rotations(noisy)
    np.testing.assert_allclose(np.linalg.det(fixed), 1.0, atol=1e-12)
    np.testing.assert_allclose(fixed, poses[:, :3, :3], atol=1e-6)


def test_gripper_derived_offsets():
    franka, robotiq = load_gripper("franka"), load_gripper("robotiq_2f85")

    def offset(g):
        return formats.hand_base_offset(g.name, g.finger_length, g.pad_length, g.palm_depth)

    # Franka: franka_description's TCP, 0.066 (ACRONYM's finger base) + 0.0463 - 0.0089.
    assert offset(franka) == pytest.approx(0.1034, abs=1e-9)
    assert offset(robotiq) == pytest.approx(0.116 + 0.045 - 0.0375 / 2)
    wide = {**franka.to_dict(), "name": "wide"}  # another name: the back of the palm box
    assert formats.hand_base_offset(
        wide["name"], wide["finger_length"], wide["pad_length"], wide["palm_depth"]
    ) == pytest.approx(0.092 + 0.0463 - 0.0089)
    assert formats.graspnet_depth(franka.finger_length, franka.pad_length) == pytest.approx(0.0174)
    assert formats.graspnet_depth(robotiq.finger_length, robotiq.pad_length) == pytest.approx(
        0.00625
    )
    assert formats.graspnet_depth(0.02, 0.01) == 0.0


# --- frames checked against each format's physical model ------------------------------------


def test_acronym_contacts_lie_on_the_hand_x_axis_at_the_pad_centre(dataset, tmp_path):
    grasps, _ = read_grasps(dataset)
    out = tmp_path / "box.h5"
    export_dataset(dataset, out, "acronym")
    data = files.read_acronym(out)
    local = to_local(data["transforms"], grasps.contacts)  # (N, 2, 3) in ACRONYM's frame
    # Fingers close along x (ACRONYM's marker: finger lines at x = +-0.041), contacts at the
    # Franka pad centre 0.1034 m from the hand base, between the marker's finger base (0.066)
    # and fingertip (0.11217).
    np.testing.assert_allclose(local[:, 0, 0], -grasps.widths / 2, atol=1e-9)
    np.testing.assert_allclose(local[:, 1, 0], grasps.widths / 2, atol=1e-9)
    np.testing.assert_allclose(local[..., 1], 0.0, atol=1e-9)
    np.testing.assert_allclose(local[..., 2], 0.1034, atol=1e-9)
    assert np.all(np.abs(local[..., 0]) <= 0.041)
    # The approach (+z of the hand) is grasptune's x; the object lies ahead of the hand base.
    np.testing.assert_allclose(data["transforms"][:, :3, 2], grasps.poses[:, :3, 0], atol=1e-12)
    box_centre = np.array([0.3, -0.2, 0.05])
    assert np.all(to_local(data["transforms"], box_centre[None, None])[:, 0, 2] > 0)


def graspnet_kept(dataset, grasps):
    """The grasps a force-closure GraspNet export keeps: force-closed within its sweep."""
    from grasptune.constants import GRASPNET_FRICTION_SWEEP
    from grasptune.geometry.force_closure import sweep_labels

    return grasps.take(
        np.flatnonzero(sweep_labels(grasps.min_friction, GRASPNET_FRICTION_SWEEP) > 0)
    )


def test_graspnet_contacts_sit_on_its_finger_pads(dataset, tmp_path):
    all_grasps, _ = read_grasps(dataset)
    grasps = graspnet_kept(dataset, all_grasps)
    assert len(grasps) > 20
    franka = load_gripper("franka")
    out = tmp_path / "box.npy"
    export_dataset(dataset, out, "graspnet")
    rows = np.load(out).astype(float)
    rotation = rows[:, 4:13].reshape(-1, 3, 3)
    translation, depth, width = rows[:, 13:16], rows[:, 3], rows[:, 1]
    # graspnetAPI's gripper frame: q_g = (q - translation) @ R.
    local = np.einsum("nki,nij->nkj", grasps.contacts - translation[:, None], rotation)
    # Its fingers span x in (-depth_base, depth) with inner faces at y = +-width/2, and it
    # closes its jaw line at x = depth: that is where grasptune's (centre-line) contacts are,
    # 5 mm inside each finger's inner face (the width is the hand's opening, not the contact
    # distance: GraspNet's evaluator counts a surface on the finger's face as a collision).
    np.testing.assert_allclose(local[..., 0], np.repeat(depth[:, None], 2, 1), atol=1e-6)
    np.testing.assert_allclose(local[:, 0, 1], -grasps.widths / 2, atol=1e-6)
    np.testing.assert_allclose(local[:, 1, 1], grasps.widths / 2, atol=1e-6)
    clear = np.minimum(formats.GRASPNET_WIDTH_CLEARANCE / 2, (0.08 - grasps.widths) / 2)
    np.testing.assert_allclose(width / 2 - np.abs(local[..., 1]).max(axis=1), clear, atol=1e-6)
    assert np.all(width <= 0.08 + 1e-7)
    assert np.all(np.abs(local[..., 2]) < rows[:, 2, None] / 2)
    # Its palm plate (x = -depth_base) lies on grasptune's palm face.
    palm = translation - formats.GRASPNET_DEPTH_BASE * rotation[:, :, 0]
    ours = grasps.origins + franka.finger_base_x * grasps.poses[:, :3, 0]
    np.testing.assert_allclose(palm, ours, atol=1e-6)


def pointnetgpd_local_points(row, world_points):
    """PointNetGPD ``collect_pc``'s frame, rebuilt step by step for one grasp row (the oracle)."""
    center, axis, angle = row[0:3], row[3:6] / np.linalg.norm(row[3:6]), row[7]
    c, s = np.cos(angle), np.sin(angle)
    r1 = np.array([[c, 0, -s], [0, 1, 0], [s, 0, c]])  # np.c_ of its three columns
    axis_x = np.array([axis[1], -axis[0], 0.0])
    if np.linalg.norm(axis_x) == 0:
        axis_x = np.array([1.0, 0.0, 0.0])
    axis_x /= np.linalg.norm(axis_x)
    r2 = np.column_stack([axis_x, axis, np.cross(axis_x, axis)])
    approach = (r2 @ r1)[:, 0]
    minor_normal = np.cross(axis, approach)
    matrix = np.vstack([approach, axis, minor_normal])
    return (matrix @ (world_points - center).T).T


def test_pointnetgpd_points_match_its_loaders_frame(dataset, tmp_path):
    grasps, regions = read_grasps(dataset)
    out = tmp_path / "box.npz"
    export_dataset(dataset, out, "pointnetgpd")
    arrays = files.read_pointnetgpd(out)
    index = arrays["index"]
    world = np.einsum("nij,nkj->nki", grasps.poses[index, :3, :3], regions.points[index])
    world += grasps.poses[index, None, :3, 3]
    for i in range(0, len(index), 7):
        expected = pointnetgpd_local_points(arrays["grasps"][i], world[i])
        np.testing.assert_allclose(arrays["points"][i], expected, atol=1e-6)
    # The centre and closing axis are the grasp point and y; the width is the hand's opening.
    np.testing.assert_allclose(arrays["grasps"][:, 0:3], grasps.origins[index])
    np.testing.assert_allclose(arrays["grasps"][:, 3:6], grasps.poses[index, :3, 1])
    np.testing.assert_allclose(arrays["grasps"][:, 6], 0.08)
    # Every exported point lies inside the box PointNetGPD crops with that width:
    # |x| < w/4, |y| < w/2, |z| < w/4 (grasptune's pad box is within it).
    w = arrays["grasps"][:, 6, None]
    points = arrays["points"]
    assert np.all(np.abs(points[..., 0]) < w / 4) and np.all(np.abs(points[..., 2]) < w / 4)
    assert np.all(np.abs(points[..., 1]) <= w / 2 + 1e-7)


# --- files: published keys, shapes, dtypes; round trips through the files --------------------


def test_graspnet_file_layout_and_round_trip(dataset, tmp_path):
    all_grasps, _ = read_grasps(dataset)
    grasps = graspnet_kept(dataset, all_grasps)
    with h5py.File(dataset) as f:
        stored = f["scores/force_closure/graspnet_score"][()]
    out = tmp_path / "box.npy"
    result = export_dataset(dataset, out, "graspnet", object_id=7)
    assert result.num_grasps == len(grasps) and result.score_source == "force-closure"
    rows = np.load(out)  # what GraspGroup.from_npy does
    assert rows.shape == (len(grasps), 17) and rows.dtype == np.float32
    np.testing.assert_allclose(rows[:, 0], stored[stored != -1], atol=1e-6)  # 1.1 - mu as stored
    assert np.all(rows[:, 0] >= -0.1 - 1e-6)
    assert np.all(stored[all_grasps.min_friction > 1.2] == -1)  # below every exported grasp
    opening = np.minimum(grasps.widths + 0.01, 0.08)
    np.testing.assert_allclose(rows[:, 1], opening, atol=1e-7)
    np.testing.assert_allclose(rows[:, 2], load_gripper("franka").pad_width)
    np.testing.assert_allclose(rows[:, 3], 0.0174, atol=1e-7)
    assert np.all(rows[:, 16] == 7)
    poses, widths = read_exported_grasps(out, "graspnet")
    np.testing.assert_allclose(poses, grasps.poses, atol=1e-6)  # float32, as graspnetAPI
    np.testing.assert_allclose(widths, opening, atol=1e-7)


def test_graspnet_force_closure_export_leaves_out_grasps_outside_its_sweep(dataset, tmp_path):
    """GraspNet's labels hold no grasp that is force-closed at none of 0.2 ... 1.2, and a score
    of 0 would rank such a grasp above those labelled at 1.2 (score -0.1)."""
    grasps, _ = read_grasps(dataset)
    outside = grasps.min_friction > 1.2
    assert outside.sum() > 10
    out = tmp_path / "box.npy"
    result = export_dataset(dataset, out, "graspnet", scores="force-closure")
    assert result.num_grasps == N_GRASPS - outside.sum()
    assert any(
        f"{outside.sum()} grasp(s) not force-closed at mu = 1.2 left out" in note
        for note in result.notes
    )
    poses, _ = read_exported_grasps(out, "graspnet")
    np.testing.assert_allclose(poses, grasps.poses[~outside], atol=1e-6)


def test_acronym_file_layout_and_round_trip(dataset, tmp_path):
    grasps, _ = read_grasps(dataset)
    out = tmp_path / "box.h5"
    export_dataset(dataset, out, "acronym")
    with h5py.File(out) as f:
        # What acronym_tools.load_grasps and load_mesh read.
        transforms = np.array(f["grasps/transforms"])
        success = np.array(f["grasps/qualities/flex/object_in_gripper"])
        assert transforms.shape == (N_GRASPS, 4, 4) and transforms.dtype == np.float64
        assert success.shape == (N_GRASPS,) and set(np.unique(success)) <= {0, 1}
        mesh_file = f["object/file"][()].decode()
        scale = f["object/scale"][()]
        with h5py.File(dataset) as d:
            assert mesh_file == d["object"].attrs["source"]
            assert scale == d["object"].attrs["unit_scale"]
            np.testing.assert_allclose(f["object/com"][()], d["object"].attrs["com"])
            assert f["object/volume"][()] == pytest.approx(0.04 * 0.06 * 0.10)
        assert f["gripper/type"][()].decode() == "panda"  # ACRONYM's name of the Franka hand
        np.testing.assert_allclose(f["gripper/configuration"][()], [0.04])
        assert "mass" not in f["object"]  # unknown without a simulation
        assert "grasps/qualities/flex/object_motion_during_closing_linear" not in f
        assert "force closure" in f["grasps/qualities/flex"].attrs["source"]
    mesh = trimesh.load(mesh_file).apply_scale(scale)  # load_mesh's steps
    np.testing.assert_allclose(mesh.bounds, read_grasps_bounds(dataset))
    np.testing.assert_array_equal(success, (grasps.min_friction < 1.2).astype(int))
    poses, widths = read_exported_grasps(out, "acronym")
    np.testing.assert_allclose(poses, grasps.poses, atol=1e-9)
    np.testing.assert_array_equal(widths, grasps.widths)


def read_grasps_bounds(dataset):
    with h5py.File(dataset) as f:
        vertices = f["object/mesh/vertices"][()]
    return np.array([vertices.min(axis=0), vertices.max(axis=0)])


def test_acronym_with_simulation(sim_dataset, tmp_path):
    out = tmp_path / "sim.h5"
    result = export_dataset(sim_dataset, out, "acronym")
    assert result.score_source == "sim:default"
    # the 10 grasps past simulate --limit have no outcome: left out, not written as failures
    assert any("10 grasp(s) were not simulated" in note for note in result.notes)
    assert result.num_grasps == 90
    data = files.read_acronym(out)
    flex = data["qualities"]["flex"]
    assert set(flex) == {"object_in_gripper", *files.ACRONYM_MOTION_KEYS}
    np.testing.assert_array_equal(flex["object_in_gripper"][:60], 1)
    np.testing.assert_array_equal(flex["object_in_gripper"][60:], 0)
    assert len(flex["object_in_gripper"]) == len(data["transforms"]) == 90
    assert np.isfinite(flex["object_motion_during_shaking_linear"]).all()
    np.testing.assert_array_equal(data["qualities"]["grasptune"]["index"], np.arange(90))
    assert data["object"]["mass"] == 0.12 and data["object"]["friction"] == 1.0
    assert data["object"]["density"] == 500.0
    assert data["object"]["inertia"].shape == (3, 3)
    ours = data["qualities"]["grasptune"]
    assert {"min_friction", "graspnet_score", "asymmetry_weight", "sim_score"} <= set(ours)


def test_pointnetgpd_file_layout_and_round_trip(dataset, sim_dataset, tmp_path):
    grasps, regions = read_grasps(dataset)
    out = tmp_path / "box.npz"
    export_dataset(dataset, out, "pointnetgpd")
    with np.load(out, allow_pickle=False) as z:
        assert set(files.POINTNETGPD_ARRAYS) <= set(z.files)
        rows, points = z["grasps"], z["points"]
        meta = json.loads(str(z["meta"]))
    assert rows.shape == (N_GRASPS, 12) and rows.dtype == np.float64
    assert points.shape == (N_GRASPS, 64, 3) and points.dtype == np.float32
    assert meta["format"] == "pointnetgpd" and meta["gripper"] == "franka"
    with h5py.File(dataset) as f:
        np.testing.assert_array_equal(rows[:, 10], f["scores/force_closure/pointnetgpd"][()])
    assert set(np.unique(rows[:, 10])) <= {0.4, 0.45, 0.5, 0.8, 1.2, 1.6, 2.0}
    np.testing.assert_array_equal(rows[:, [8, 9, 11]], 0.0)
    poses, widths = read_exported_grasps(out, "pointnetgpd")
    np.testing.assert_allclose(poses, grasps.poses, atol=1e-9)
    np.testing.assert_array_equal(widths, grasps.widths)
    back = formats.from_pointnetgpd_points(files.read_pointnetgpd(out)["points"])
    np.testing.assert_array_equal(back, regions.points)

    # With a simulation, trials that lost the object take the sweep's worst level (bad in either
    # split); the others keep theirs, as in grasptune's own labels.
    out = tmp_path / "sim.npz"
    export_dataset(sim_dataset, out, "pointnetgpd")
    arrays = files.read_pointnetgpd(out)
    assert np.all(arrays["grasps"][60:80, 10] == 2.0)
    np.testing.assert_array_equal(arrays["grasps"][:60, 10], rows[:60, 10])
    np.testing.assert_array_equal(arrays["grasps"][80:, 10], rows[80:90, 10])
    np.testing.assert_array_equal(arrays["index"], np.arange(90))  # the unsimulated left out
    np.testing.assert_array_equal(arrays["sim_failure"][60:80], FAILURE_REASONS.index("dropped"))


def test_pointnetgpd_leaves_out_grasps_not_force_closed_at_two(dataset, tmp_path):
    path = tmp_path / "high.h5"
    shutil.copyfile(dataset, path)
    with h5py.File(path, "a") as f:
        labels = f["scores/force_closure/pointnetgpd"]
        labels[:5] = -1.0
    out = tmp_path / "high.npz"
    result = export_dataset(path, out, "pointnetgpd")
    assert result.num_grasps == N_GRASPS - 5
    assert any("left out" in note for note in result.notes)
    arrays = files.read_pointnetgpd(out)
    np.testing.assert_array_equal(arrays["index"], np.arange(5, N_GRASPS))
    assert np.all(arrays["grasps"][:, 10] > 0)


def test_graspnet_scores_follow_the_simulation(sim_dataset, tmp_path):
    from grasptune.io.dataset import read_sim

    sim = read_sim(sim_dataset)
    auto = tmp_path / "auto.npy"
    export_dataset(sim_dataset, auto, "graspnet")
    np.testing.assert_allclose(np.load(auto)[:, 0], sim["score"][:90], atol=1e-7)
    static = tmp_path / "fc.npy"
    export_dataset(sim_dataset, static, "graspnet", scores="force-closure")
    with h5py.File(sim_dataset) as f:
        stored = f["scores/force_closure/graspnet_score"][()]
    np.testing.assert_allclose(np.load(static)[:, 0], stored[stored != -1], atol=1e-6)
    with pytest.raises(GrasptuneError, match="no simulation results 'nope'"):
        export_dataset(sim_dataset, tmp_path / "x.npy", "graspnet", sim="nope")


def test_an_older_file_s_zero_fill_is_read_as_the_unlabelled_score(dataset, tmp_path):
    import shutil

    import grasptune

    old = tmp_path / "old.h5"
    shutil.copy(dataset, old)
    with h5py.File(old, "r+") as f:  # as files written before the fill was -1
        score = f["scores/force_closure/graspnet_score"]
        bad = score[()] == -1
        assert bad.any()
        score[bad] = 0.0
    scores = grasptune.load_dataset(old).scores
    assert np.all(scores["graspnet_score"][bad] == -1)
    np.testing.assert_array_equal(
        scores["graspnet_score"], grasptune.load_dataset(dataset).scores["graspnet_score"]
    )
    for name, source in (("old", old), ("new", dataset)):
        export_dataset(source, tmp_path / f"{name}_acronym.h5", "acronym")
    key = "grasps/qualities/grasptune/graspnet_score"
    with h5py.File(tmp_path / "old_acronym.h5") as a, h5py.File(tmp_path / "new_acronym.h5") as b:
        assert np.all(a[key][()][bad] == -1)
        np.testing.assert_array_equal(a[key][()], b[key][()])


def test_a_failed_write_leaves_nothing(dataset, tmp_path, monkeypatch):
    def broken(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(np, "savez_compressed", broken)
    with pytest.raises(RuntimeError, match="disk full"):
        export_dataset(dataset, tmp_path / "box.npz", "pointnetgpd")
    assert list(tmp_path.iterdir()) == []


def test_a_dataset_replaced_while_it_is_read_is_not_exported(sim_dataset, tmp_path, monkeypatch):
    """A simulate or generate --overwrite renaming a new file over the dataset mid-export: its
    poses and its scores would come from two files, so nothing is written."""
    import grasptune.io.dataset as io_dataset

    source = tmp_path / "box.h5"
    shutil.copyfile(sim_dataset, source)
    read_sim = io_dataset.read_sim

    def read_then_replace(path, name=None):
        result = read_sim(path, name)
        shutil.copyfile(path, tmp_path / "new.h5")
        os.replace(tmp_path / "new.h5", path)  # as every grasptune writer does
        return result

    monkeypatch.setattr(io_dataset, "read_sim", read_then_replace)
    out = tmp_path / "box_acronym.h5"
    with pytest.raises(GrasptuneError, match="was replaced while it was read"):
        export_dataset(source, out, "acronym")
    assert not out.exists()


# --- the CLI verb ---------------------------------------------------------------------------


@pytest.fixture()
def run(monkeypatch, capsys):
    """``grasptune ...`` through cli.main, on an app that has the export verb registered."""
    app = typer.Typer(add_completion=False, pretty_exceptions_enable=False)
    register(app)

    @app.command()
    def version() -> None:  # a second verb, so that "export" is a sub-command as in grasptune
        """Unused."""

    monkeypatch.setattr(cli, "app", app)

    def call(*args):
        code = cli.main([str(a) for a in args])
        captured = capsys.readouterr()
        return code, captured.out, captured.err

    return call


@pytest.mark.parametrize(("fmt", "suffix"), [("graspnet", ".npy"), ("acronym", ".h5"),
                                             ("pointnetgpd", ".npz")])  # fmt: skip
def test_cli_exports_each_format(run, dataset, tmp_path, fmt, suffix):
    out = tmp_path / f"drill{suffix}"
    code, _, err = run("export", dataset, "--format", fmt, "--out", out)
    assert code == 0, err
    said = " ".join(err.split())  # rich wraps long lines
    grasps, _ = read_grasps(dataset)
    widths_written = grasps.widths
    if fmt == "graspnet":  # force-closed within GraspNet's sweep, the hand's opening
        grasps = graspnet_kept(dataset, grasps)
        widths_written = np.minimum(grasps.widths + 0.01, 0.08)
    assert f"wrote {out}: {len(grasps)} grasps, {fmt}, scores from force-closure" in said
    poses, widths = read_exported_grasps(out, fmt)
    np.testing.assert_allclose(poses, grasps.poses, atol=1e-6)
    np.testing.assert_allclose(widths, widths_written, atol=1e-7)
    # Existing output: refused without --overwrite, replaced with it.
    before = out.read_bytes()
    code, _, err = run("export", dataset, "--format", fmt, "--out", out)
    assert code == 2 and "exists; pass --overwrite" in err and out.read_bytes() == before
    assert run("export", dataset, "--format", fmt, "--out", out, "--overwrite")[0] == 0


def test_cli_options(run, sim_dataset, tmp_path):
    out = tmp_path / "a.h5"
    code, _, err = run("export", sim_dataset, "-f", "acronym", "-o", out, "--base-offset", 120)
    assert code == 0, err
    assert "scores from sim:default" in " ".join(err.split())
    data = files.read_acronym(out)
    grasps, _ = read_grasps(sim_dataset)
    local = to_local(data["transforms"], grasps.contacts[:90])  # the simulated ones
    np.testing.assert_allclose(local[..., 2], 0.120, atol=1e-9)
    out = tmp_path / "g.npy"
    code, _, err = run("export", sim_dataset, "-f", "graspnet", "-o", out, "--object-id", 12,
                       "--scores", "force-closure")  # fmt: skip
    assert code == 0, err
    assert np.all(np.load(out)[:, 16] == 12)


def one_line_error(code, out, err):
    lines = err.strip().splitlines()
    return code == 2 and out == "" and len(lines) == 1 and lines[0].startswith("grasptune: error:")


def test_cli_bad_input(run, dataset, tmp_path):
    work = tmp_path / "work"
    work.mkdir()
    text = work / "notes.h5"
    text.write_text("not a dataset")
    other = work / "other.h5"
    with h5py.File(other, "w") as f:
        f["x"] = 1
    npy, h5 = work / "a.npy", work / "a.h5"
    cases = {
        "dataset not found": (work / "missing.h5", "-f", "graspnet", "-o", npy),
        "not an HDF5 file": (text, "-f", "graspnet", "-o", npy),
        "not a grasptune dataset": (other, "-f", "acronym", "-o", h5),
        "unknown format 'gpd'": (dataset, "-f", "gpd", "-o", npy),
        "ending in .h5": (dataset, "-f", "acronym", "-o", npy),
        "--scores must be one of": (dataset, "-f", "graspnet", "-o", npy, "--scores", "best"),
        "holds no simulation results": (dataset, "-f", "graspnet", "-o", npy, "--scores", "sim"),
        "--object-id must be": (dataset, "-f", "graspnet", "-o", npy, "--object-id", -1),
        "--base-offset applies to --format acronym": (
            dataset, "-f", "graspnet", "-o", npy, "--base-offset", 100
        ),
        "--object-id applies to --format graspnet": (
            dataset, "-f", "acronym", "-o", h5, "--object-id", 3
        ),
    }  # fmt: skip
    before = sorted(p.name for p in work.iterdir())
    for message, args in cases.items():
        code, out, err = run("export", *args)
        assert one_line_error(code, out, err), (message, code, err)
        assert message in err, (message, err)
    assert sorted(p.name for p in work.iterdir()) == before  # no output, no temporary files
    # The dataset itself is never the output.
    copy = work / "copy.h5"
    shutil.copyfile(dataset, copy)
    code, out, err = run("export", copy, "-f", "acronym", "-o", copy, "--overwrite")
    assert one_line_error(code, out, err) and "is the dataset itself" in err
    assert read_grasps(copy)[0].poses.shape == (N_GRASPS, 4, 4)


def test_cli_interrupt_exits_130_and_writes_nothing(run, dataset, tmp_path, monkeypatch):
    import grasptune.export.exporter as exporter

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(exporter, "export_dataset", interrupted)
    code, _, err = run("export", dataset, "-f", "graspnet", "-o", tmp_path / "a.npy")
    assert code == 130 and "interrupted; nothing was written" in err
    assert list(tmp_path.iterdir()) == []


def test_an_acronym_export_of_a_urdf_object_names_its_mesh_and_scale(tmp_path):
    """ACRONYM's load_mesh reads object/file and applies object/scale; the grasps, the centre of
    mass and the contacts are in that mesh's frame, so the URDF's origin is taken out of them."""
    from test_urdf import write_urdf

    urdf = write_urdf(tmp_path, xyz="0.1 0 0.02", rpy="0 0 1.5707963267948966")
    dataset = tmp_path / "blob.h5"
    generate(urdf, dataset, GenerateConfig(num_grasps=20, num_directions=256, num_rolls=8))
    out = tmp_path / "blob_acronym.h5"
    export_dataset(dataset, out, "acronym")
    with h5py.File(out) as f:
        mesh_file, scale = f["object/file"][()].decode(), f["object/scale"][()]
        transforms = np.array(f["grasps/transforms"])
        com, exported_contacts = np.array(f["object/com"]), np.array(f["grasptune/contacts"])
    assert mesh_file == str(tmp_path / "body.obj") and scale == pytest.approx(0.001)
    mesh = trimesh.load(mesh_file).apply_scale(scale)  # load_mesh's steps
    # The centre of mass and the contacts are in the frame of the mesh load_mesh reads too.
    np.testing.assert_allclose(com, mesh.center_mass, atol=1e-6)
    distances = trimesh.proximity.signed_distance(mesh, exported_contacts.reshape(-1, 3))
    assert np.abs(distances).max() < 1e-3
    grasps, _ = read_grasps(dataset)
    # Each grasp's contacts, in the exported transform's frame, are where they are in the
    # object frame's grasp frame: the mesh and the transforms agree.
    object_to_mesh = np.linalg.inv(np.array(
        [[0.0, -1.0, 0.0, 0.1], [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.02], [0, 0, 0, 1.0]]
    ))  # fmt: skip
    contacts_mesh = grasps.contacts @ object_to_mesh[:3, :3].T + object_to_mesh[:3, 3]
    assert np.abs(trimesh.proximity.signed_distance(mesh, contacts_mesh.reshape(-1, 3))).max() < (
        1e-3
    )
    offset = formats.hand_base_offset("franka", 0.0463, 0.0178, load_gripper("franka").palm_depth)
    np.testing.assert_allclose(
        formats.from_acronym(transforms, offset), object_to_mesh @ grasps.poses, atol=1e-9
    )
    poses, _ = read_exported_grasps(out, "acronym")
    np.testing.assert_allclose(poses, grasps.poses, atol=1e-9)
