"""Reconstruction from RGB-D captures: plan geometry, noise model, marching tetrahedra, fusion
of synthetic captures against the true mesh, and the transforms.json layout.

Small images (200 × 150) and few views keep the whole file to a few seconds per capture.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import trimesh

from conftest import shared_meshes
from grasptune.errors import GrasptuneError
from grasptune.io.mesh import load_object
from grasptune.reconstruct.capture import load_depth, read_capture, write_transforms_json
from grasptune.reconstruct.compare import compare_meshes
from grasptune.reconstruct.contour import marching_tetrahedra
from grasptune.reconstruct.fusion import FusionConfig, frame_residuals, fuse
from grasptune.reconstruct.plan import distance_to_fill, load_plan, plan_views, save_plan
from grasptune.reconstruct.synthetic import render_capture
from grasptune.sensing.camera import D435_COLOUR_640, check_rigid, opengl_to_opencv
from grasptune.sensing.sensor import DEPTH_UNIT, corrupt_depth, depth_edges, get_sensor

SMALL = D435_COLOUR_640.resized(200, 150)


def box_mesh() -> trimesh.Trimesh:
    """A 60 x 40 x 80 mm box standing on z = 0."""
    box = trimesh.creation.box(extents=(0.06, 0.04, 0.08))
    box.apply_translation((0.01, -0.02, 0.04))
    return box


def capture_of(mesh, folder, views=16, sensor="d435", noise=1.0, seed=0, intrinsics=SMALL):
    size = 2 * np.linalg.norm(mesh.extents) / 2
    plan = plan_views(views, object_size=size, intrinsics=intrinsics)
    render_capture(
        mesh.vertices, mesh.faces, plan, get_sensor(sensor, noise), folder,
        np.random.default_rng(seed),
    )  # fmt: skip
    return read_capture(folder)


def truth_in_world(mesh, capture) -> trimesh.Trimesh:
    truth = mesh.copy()
    truth.apply_transform(np.array(capture.scene["object_to_world"]))
    return truth


@pytest.fixture(scope="module")
def box_capture(tmp_path_factory):
    folder = tmp_path_factory.mktemp("box") / "capture"
    return capture_of(box_mesh(), folder)


# --- plan ----------------------------------------------------------------------------------


def test_plan_views_on_the_upper_hemisphere_looking_at_the_centre(tmp_path):
    target = np.array([0.1, -0.2, 0.05])
    plan = plan_views(32, object_distance=0.4, target=target)
    poses = plan.camera_to_world
    assert poses.shape == (32, 4, 4)
    check_rigid(poses)
    eyes = poses[:, :3, 3]
    offset = eyes - target
    assert np.allclose(np.linalg.norm(offset, axis=1), 0.4)
    elevation = np.degrees(np.arcsin(offset[:, 2] / 0.4))
    assert elevation.min() >= 15.0 - 1e-9 and elevation.max() <= 80.0 + 1e-9
    # Optical axis (camera z) through the target; image x horizontal, image y pointing down.
    assert np.allclose(poses[:, :3, 2], -offset / 0.4, atol=1e-12)
    assert np.allclose(poses[:, 2, 0], 0.0, atol=1e-12)
    assert np.all(poses[:, 2, 1] < 0)
    # Spread: no two views closer than 15°, and azimuths all round.
    unit = offset / 0.4
    cosines = unit @ unit.T - 2 * np.eye(32)
    assert np.degrees(np.arccos(cosines.max())) > 15.0
    azimuth = np.arctan2(offset[:, 1], offset[:, 0])
    assert np.histogram(azimuth, bins=8, range=(-np.pi, np.pi))[0].min() >= 2
    again = load_plan(save_plan(plan, tmp_path / "plan.json"))
    assert np.allclose(again.camera_to_world, poses) and again.intrinsics == plan.intrinsics


def test_fill_rule_makes_the_object_fill_the_view():
    plan = plan_views(8, object_size=0.2, fill=0.6)
    half_angle = np.arcsin(0.1 / plan.distance)
    assert np.isclose(half_angle, 0.6 * min(plan.intrinsics.fov) / 2)
    assert np.isclose(plan.distance, distance_to_fill(0.2, plan.intrinsics, 0.6))
    # A small object would come nearer than the sensor's minimum range: kept at the range.
    near = plan_views(8, object_size=0.02, min_range=0.2)
    assert np.isclose(near.distance, 0.21) and "minimum range" in near.distance_rule


# --- sensor --------------------------------------------------------------------------------


def quiet(sensor):
    """The sensor without jitter, dropout or edges: only axial noise and quantisation."""
    from dataclasses import replace

    return replace(sensor, lateral_px=0.0, dropout=0.0, edge_jump=0.0)


@pytest.mark.parametrize("z", [0.3, 0.6, 1.0])
def test_axial_noise_follows_a_plus_b_z_squared(z):
    sensor = quiet(get_sensor("d435"))
    depth = np.full((400, 500), z)
    out = corrupt_depth(depth, np.ones_like(depth), np.ones(depth.shape, bool), sensor,
                        np.random.default_rng(0))  # fmt: skip
    assert out.dtype == np.uint16 and np.all(out > 0)
    metres = out * DEPTH_UNIT
    sigma = sensor.noise_floor + sensor.b * z**2
    # Quantisation to 1 mm adds a uniform error of variance unit² / 12.
    expected = np.sqrt(sigma**2 + DEPTH_UNIT**2 / 12)
    assert abs(metres.std() - expected) / expected < 0.05
    assert abs(metres.mean() - z) < 0.1 * DEPTH_UNIT
    assert np.isclose(sensor.b, 0.08 / (446.8 * 0.050))


def test_noise_scale_grazing_angles_shadows_edges_and_range():
    base = quiet(get_sensor("d435"))
    depth = np.full((300, 300), 0.8)
    ones = np.ones_like(depth)
    visible = np.ones(depth.shape, bool)
    a = corrupt_depth(depth, ones, visible, base, np.random.default_rng(1)) * DEPTH_UNIT
    b = corrupt_depth(depth, ones, visible, base.scaled(3.0), np.random.default_rng(1))
    assert np.isclose((b * DEPTH_UNIT).std() / a.std(), 3.0, rtol=0.1)
    grazing = np.where(np.arange(300)[None, :] < 150, np.cos(np.radians(85)), 1.0) * ones
    out = corrupt_depth(depth, grazing, visible, base, np.random.default_rng(2))
    assert not out[:, :150].any() and out[:, 150:].all()
    shadow = visible.copy()
    shadow[:10] = False
    assert not corrupt_depth(depth, ones, shadow, base, np.random.default_rng(3))[:10].any()
    step = np.where(np.arange(300)[None, :] < 100, 0.5, 0.8) * ones
    edges = depth_edges(step, 0.03)
    assert edges[:, 99:101].all() and edges.sum() == 2 * 300
    near = corrupt_depth(np.full((10, 10), 0.1), np.ones((10, 10)), np.ones((10, 10), bool),
                         base, np.random.default_rng(4))  # fmt: skip
    assert not near.any()  # nearer than f·B/126 ≈ 0.18 m
    dropped = corrupt_depth(depth, ones, visible, get_sensor("d435"), np.random.default_rng(5))
    assert 0.001 < np.mean(dropped == 0) < 0.01


# --- marching tetrahedra -------------------------------------------------------------------


def test_marching_tetrahedra_sphere_is_closed_with_the_right_volume():
    spacing = 0.01
    grid = np.mgrid[0:60, 0:60, 0:60] * spacing - 0.3
    field = np.sqrt((grid**2).sum(axis=0)) - 0.2
    vertices, faces = marching_tetrahedra(field, np.full(3, -0.3), spacing)
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert np.isclose(mesh.volume, 4 / 3 * np.pi * 0.2**3, rtol=0.01)
    radius = np.linalg.norm(vertices, axis=1)
    assert np.abs(radius - 0.2).max() < 0.2 * spacing


def test_marching_tetrahedra_noise_field_is_always_closed_and_outward():
    rng = np.random.default_rng(7)
    field = rng.normal(size=(18, 15, 12))
    field[0] = field[-1] = 1.0  # surfaces reach the padding on the other sides
    vertices, faces = marching_tetrahedra(field, np.zeros(3), 0.001)
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    assert mesh.is_watertight and mesh.is_winding_consistent
    for part in mesh.split(only_watertight=False):
        assert part.is_watertight


# --- fusion against the truth --------------------------------------------------------------


def test_box_capture_fuses_into_a_watertight_box(box_capture):
    assert len(box_capture) == 16 and box_capture.layout == "grasptune"
    depth = load_depth(box_capture, 0)
    assert depth.shape == (150, 200) and depth.dtype == np.float32 and (depth > 0).mean() > 0.3
    rec = fuse(box_capture, FusionConfig(voxel_size=0.002))
    mesh = rec.mesh()
    assert mesh.is_watertight and mesh.is_winding_consistent
    result = compare_meshes(mesh, truth_in_world(box_mesh(), box_capture), np.random.default_rng(0))
    assert result.chamfer < 0.0007, result  # measured 0.36 mm
    assert abs(result.volume_error) < 0.04, result  # measured +2.2 %
    edges = mesh.edges_unique_length
    assert edges.max() <= 0.002 + 1e-9
    # The base is flat on the table plane.
    assert abs(mesh.bounds[0, 2] - box_capture.table.point[2]) < 0.001


def test_a_frame_with_a_wrong_pose_is_found_and_left_out(box_capture, tmp_path):
    """One of 16 frames turned by 5° carves the box (the views it sees through are free): every
    frame's depth is compared with the fused surface, the one that disagrees is named and the
    box fused again without it, as close to the truth as from the right poses (fused with it:
    chamfer 0.94 mm against 0.37, p95 6.3 mm against 0.9)."""
    from scipy.spatial.transform import Rotation

    truth = truth_in_world(box_mesh(), box_capture)
    right = fuse(box_capture, FusionConfig(voxel_size=0.002))
    assert not any("frame(s)" in note for note in right.notes)
    folder = tmp_path / "capture"
    shutil.copytree(box_capture.source.parent, folder)
    data = json.loads((folder / "capture.json").read_text())
    pose = np.array(data["frames"][5]["camera_to_world"])
    pose[:3, :3] = Rotation.from_euler("y", 5.0, degrees=True).as_matrix() @ pose[:3, :3]
    data["frames"][5]["camera_to_world"] = pose.tolist()
    (folder / "capture.json").write_text(json.dumps(data))
    wrong = read_capture(folder)
    with_it = fuse(wrong, FusionConfig(voxel_size=0.002))
    said = [note for note in with_it.notes if "frame(s)" in note]
    assert len(said) == 1 and said[0].startswith("frame(s) 5 (") and "without them" in said[0]
    assert with_it.frames == 15 and with_it.frames_left_out == (5,)
    rng = np.random.default_rng(0)
    chamfer = {
        "right": compare_meshes(right.mesh(), truth, rng).chamfer,
        "left out": compare_meshes(with_it.mesh(), truth, rng).chamfer,
    }
    assert chamfer["left out"] < 1.2 * chamfer["right"], chamfer
    # the residuals that found it: the turned frame far from the others
    residuals, distances = frame_residuals(wrong, [load_depth(wrong, i) for i in range(16)],
                                           right.vertices, right.faces)  # fmt: skip
    assert residuals[5] > 4 * np.median(residuals)
    assert np.all((distances > 0.1) & (distances < 1.0))


def test_frames_far_from_the_object_are_judged_by_their_own_noise():
    """Frames at 0.8 m are noisier than those at 0.3 m (σ grows with z²): the same share of
    their noise is not a wrong pose; a frame 4 times its noise off is."""
    from grasptune.reconstruct.fusion import _disagreeing_frames
    from grasptune.sensing.sensor import get_sensor

    distances = np.array([0.3] * 8 + [0.45] * 4 + [0.8] * 4)
    sigma = get_sensor("d435").axial_sigma(distances)
    residuals = 0.674 * sigma  # the median |error| of normal noise
    assert not _disagreeing_frames(residuals, sigma).any()
    residuals[13] *= 4
    assert np.flatnonzero(_disagreeing_frames(residuals, sigma)).tolist() == [13]


def test_the_point_the_cameras_look_at_needs_axes_that_meet():
    """A top-down sweep (nearly parallel axes) has no point the cameras look at; cameras around
    an object do."""
    from dataclasses import replace

    from grasptune.reconstruct.fusion import _looked_at
    from grasptune.sensing.camera import look_at

    rng = np.random.default_rng(3)
    target = np.array([0.1, -0.05, 0.02])
    angles = np.linspace(0, 2 * np.pi, 8, endpoint=False)
    eyes = target + 0.5 * np.column_stack(
        [np.cos(angles) * 0.6, np.sin(angles) * 0.6, np.full(8, 0.8)]
    )
    around = replace(_bare_capture(), camera_to_world=look_at(eyes, target))
    np.testing.assert_allclose(_looked_at(around), target, atol=1e-9)
    sweep = np.column_stack([np.linspace(-0.2, 0.2, 6), np.zeros(6), np.full(6, 0.5)])
    below = sweep + np.column_stack([rng.normal(0, 0.017, (6, 2)), np.full(6, -0.5)])
    poses = [look_at(e[None], b, up=np.array([0.0, 1.0, 0.0]))[0] for e, b in zip(sweep, below)]
    parallel = replace(_bare_capture(), camera_to_world=np.stack(poses))
    assert _looked_at(parallel) is None


def _bare_capture():
    from grasptune.reconstruct.capture import Capture

    return Capture(Path("x"), "grasptune", SMALL, 0.001, (), (), np.zeros((0, 4, 4)))


def face_normal_errors(mesh, truth) -> np.ndarray:
    """Angle (degrees) between each face normal of ``mesh`` and the true surface's normal at the
    nearest true point: (F,)."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(truth.vertices.astype(np.float32)),
                        o3d.core.Tensor(truth.faces.astype(np.uint32)))  # fmt: skip
    query = o3d.core.Tensor(mesh.triangles_center.astype(np.float32))
    nearest = scene.compute_closest_points(query)["primitive_ids"].numpy().astype(np.int64)
    cos = np.sum(mesh.face_normals * truth.face_normals[nearest], axis=1)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def test_laplacian_smoothing_gives_faithful_face_normals(box_capture):
    # Grasp generation uses face normals at the contacts: the default (Laplacian) clean-up must
    # leave them nearer the truth than Taubin's filter does, without losing volume.
    truth = truth_in_world(box_mesh(), box_capture)
    errors, volumes = {}, {}
    for name in ("laplacian", "taubin"):
        mesh = fuse(box_capture, FusionConfig(voxel_size=0.002, smoothing_filter=name)).mesh()
        errors[name] = float(np.median(face_normal_errors(mesh, truth)))
        volumes[name] = compare_meshes(mesh, truth, np.random.default_rng(0)).volume_error
    # Measured: median 4.7° against 11.2°; volume +2.3 % either way.
    assert errors["laplacian"] < 0.75 * errors["taubin"], errors
    assert abs(volumes["laplacian"]) < 0.04, volumes
    with pytest.raises(GrasptuneError, match="--smoothing-filter must be one of"):
        FusionConfig(smoothing_filter="bilateral")


def test_table_found_by_ransac_when_not_recorded(box_capture, tmp_path):
    folder = tmp_path / "capture"
    shutil.copytree(box_capture.source.parent, folder)
    data = json.loads((folder / "capture.json").read_text())
    del data["table"], data["target"]
    (folder / "capture.json").write_text(json.dumps(data))
    rec = fuse(read_capture(folder), FusionConfig(voxel_size=0.002))
    assert abs(rec.table.normal @ [0, 0, 1]) > 0.999
    assert abs(rec.table.point[2] - box_capture.table.point[2]) < 0.001
    assert rec.mesh().is_watertight


@pytest.mark.slow
def test_more_views_and_less_noise_fit_better(tmp_path):
    mesh = trimesh.creation.cylinder(radius=0.03, height=0.07, sections=48)
    mesh.apply_translation((0, 0, 0.035))
    errors = {}
    for views, noise in ((16, 1.0), (4, 6.0)):
        capture = capture_of(mesh, tmp_path / f"c{views}", views=views, noise=noise)
        rec = fuse(capture, FusionConfig(voxel_size=0.002))
        errors[views] = compare_meshes(
            rec.mesh(), truth_in_world(mesh, capture), np.random.default_rng(0)
        ).chamfer
    # Measured 0.34 mm against 0.98 mm.
    assert errors[16] < 0.0006 and errors[16] < 0.5 * errors[4], errors


@pytest.mark.slow
def test_real_scan_reconstruction_is_close_to_the_truth(tmp_path):
    paths = [p for p in shared_meshes() if p.stem == "006_mustard_bottle"]
    if not paths:
        pytest.skip("shared objects not available")
    truth = load_object(paths[0]).mesh
    capture = capture_of(truth, tmp_path / "mustard", views=24,
                         intrinsics=D435_COLOUR_640.resized(320, 240))  # fmt: skip
    rec = fuse(capture, FusionConfig(voxel_size=0.002))
    result = compare_meshes(rec.mesh(), truth_in_world(truth, capture), np.random.default_rng(0))
    assert result.chamfer < 0.0008, result  # measured 0.44 mm
    assert abs(result.volume_error) < 0.05, result  # measured +2.8 %


# --- transforms.json -----------------------------------------------------------------------


def test_transforms_json_round_trip(box_capture, tmp_path):
    folder = tmp_path / "nerf"
    shutil.copytree(box_capture.source.parent, folder)
    original = read_capture(folder)
    path = write_transforms_json(original, folder / "transforms.json")
    (folder / "capture.json").unlink()
    data = json.loads(path.read_text())
    assert {"fl_x", "fl_y", "cx", "cy", "w", "h", "frames"} <= set(data)
    frame = data["frames"][0]
    assert frame["file_path"].startswith("color/") and frame["depth_file_path"].startswith("depth/")
    # transform_matrix is the OpenGL camera: its z axis points away from the view direction.
    assert np.allclose(
        np.array(frame["transform_matrix"])[:3, 2], -original.camera_to_world[0, :3, 2]
    )
    nerf = read_capture(folder)
    assert nerf.layout == "nerf" and len(nerf) == len(original)
    assert nerf.intrinsics == original.intrinsics and nerf.depth_unit == original.depth_unit
    assert np.allclose(nerf.camera_to_world, original.camera_to_world)
    assert np.array_equal(load_depth(nerf, 3), load_depth(original, 3))
    assert np.allclose(opengl_to_opencv(opengl_to_opencv(nerf.camera_to_world)),
                       nerf.camera_to_world)  # fmt: skip
    rec = fuse(nerf, FusionConfig(voxel_size=0.002))  # no table recorded: RANSAC
    assert rec.mesh().is_watertight


def test_transforms_json_with_camera_angle_and_suffixless_paths(box_capture, tmp_path):
    folder = tmp_path / "blender"
    shutil.copytree(box_capture.source.parent, folder)
    k = box_capture.intrinsics
    frames = [
        {"file_path": f"color/{i:06d}", "depth_file_path": f"depth/{i:06d}",
         "transform_matrix": opengl_to_opencv(p).tolist()}
        for i, p in enumerate(box_capture.camera_to_world)
    ]  # fmt: skip
    angle = 2 * np.arctan(k.width / (2 * k.fx))
    (folder / "transforms.json").write_text(json.dumps({
        "camera_angle_x": angle, "w": k.width, "h": k.height,
        "integer_depth_scale": 0.001, "frames": frames,
    }))  # fmt: skip
    nerf = read_capture(folder / "transforms.json")
    assert np.isclose(nerf.intrinsics.fx, k.fx) and nerf.depth_paths[0].suffix == ".png"


def box_points(centre, extents, spacing=0.004):
    """(N, 3) points filling a box of ``extents`` at ``centre``, table frame, metres."""
    axes = [np.arange(-e / 2, e / 2 + 1e-9, spacing) + c for c, e in zip(centre, extents)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


def test_the_crop_names_other_objects_and_an_object_it_may_cut():
    from grasptune.reconstruct.fusion import _crop_notes, crop_object

    config = FusionConfig()
    near = box_points([0.0, 0.0, 0.04], [0.05, 0.05, 0.06])
    other = box_points([0.09, 0.0, 0.03], [0.04, 0.04, 0.04])
    points = np.concatenate([near, other])
    box, others = crop_object(points, np.full(len(points), 0.3), 0.15, config)
    assert box[1, 0] < 0.03 and len(others) == 1  # the object nearest the target, and one more
    notes = _crop_notes(box, others, 0.15)
    assert len(notes) == 1 and "left out another group above the table, 40 x 40 x 40" in notes[0]
    bar = box_points([0.0, 0.0, 0.02], [0.5, 0.03, 0.03])
    bar = bar[np.hypot(bar[:, 0], bar[:, 1]) < 0.15]  # what the crop radius lets through
    box, others = crop_object(bar, np.full(len(bar), 0.3), 0.15, config)
    notes = _crop_notes(box, others, 0.15)
    assert others == [] and len(notes) == 1 and "may be cut" in notes[0]
    assert _crop_notes(*crop_object(near, np.full(len(near), 0.3), 0.15, config), 0.15) == []
