"""The online path: a rendered depth view of a known scene gives grasps on the true surface, in
the camera and the base frame; ``grasptune plan`` writes what the API returns; bad input is one
line and exit 2; the planner's pick is the evaluation's pick on the same view."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from grasptune.cli import main
from grasptune.errors import GrasptuneError
from grasptune.geometry.plane import Plane
from grasptune.plan.output import planned_arrays, read_planned_json
from grasptune.plan.planner import GraspPlanner, view_candidates
from grasptune.reconstruct.capture import write_image
from grasptune.sensing.camera import D435_COLOUR_640, invert_rigid
from grasptune.sensing.sensor import DEPTH_UNIT, get_sensor

pytest.importorskip("open3d")

SENSOR_NOISE = 0.004
"""Distance (metres) within which a contact must lie of the true surface: the D435's 1–2 mm
noise at 0.5 m plus the 3 mm voxels' averaging at edges."""


@pytest.fixture(scope="module")
def planner():
    return GraspPlanner(None, "franka")


@pytest.fixture(scope="module")
def view():
    """A 5 × 7 × 12 cm box lying on the table z = 0, seen from 0.5 m at 50° elevation."""
    return box_view(D435_COLOUR_640)


def box_view(intrinsics, extents=(0.12, 0.07, 0.05), distance=0.5, azimuth_deg=30.0):
    """A box of ``extents`` (metres) on the table z = 0 (centred over x = 0.02, y = -0.01),
    rendered with the camera ``intrinsics`` from ``distance`` metres at 50° elevation."""
    from grasptune.sensing.camera import look_at
    from grasptune.sensing.render import Renderer
    from grasptune.sensing.views import table_scene

    mesh = trimesh.creation.box(extents)
    pose = np.eye(4)
    pose[:3, 3] = [0.02, -0.01, extents[2] / 2]
    scene = table_scene(mesh.vertices, mesh.faces, pose)
    target = pose[:3, 3].copy()
    elevation, azimuth = np.deg2rad(50.0), np.deg2rad(azimuth_deg)
    eye = target + distance * np.array(
        [
            np.cos(elevation) * np.cos(azimuth),
            np.cos(elevation) * np.sin(azimuth),
            np.sin(elevation),
        ]
    )
    camera = look_at(eye[None], target)[0]
    rendered = Renderer(scene).render(
        intrinsics, camera, get_sensor("d435"), np.random.default_rng(4)
    )
    posed = mesh.copy()
    posed.apply_transform(pose)
    return {
        "mesh": posed,
        "camera_to_base": camera,
        "depth_counts": rendered.depth,
        "depth": rendered.depth.astype(np.float64) * DEPTH_UNIT,
        "color": rendered.color,
    }


def surface_distance(mesh, points: np.ndarray) -> np.ndarray:
    return np.abs(trimesh.proximity.signed_distance(mesh, points.reshape(-1, 3)))


def test_depth_view_gives_grasps_on_the_true_surface_in_both_frames(planner, view):
    planned = planner.plan(
        depth=view["depth"],
        intrinsics=D435_COLOUR_640,
        camera_pose=view["camera_to_base"],
        table=[0.0, 0.0, 1.0, 0.0],
        top=10,
        seed=1,
    )
    assert len(planned) == 10 and planned.num_candidates > 10
    assert np.all(np.diff(planned.scores) <= 0)  # best first
    # Contacts lie on the true box, within the sensor noise.
    assert surface_distance(view["mesh"], planned.contacts_base).max() < SENSOR_NOISE
    # Base-frame poses are the camera-frame poses moved by the camera pose.
    np.testing.assert_allclose(
        planned.poses_base, view["camera_to_base"] @ planned.poses, atol=1e-12
    )
    # Camera-frame contacts are where the camera sees them: in front of it, inside the image.
    assert (planned.contacts[..., 2] > 0.3).all()
    # Every hand stays above the table and opens wider than what it holds.
    assert (planned.poses_base[:, 2, 3] > 0.0).all()
    assert (planned.widths > 0).all() and (planned.widths <= planner.gripper.max_opening).all()
    # The pre-grasp pose is the grasp moved back 10 cm along its approach.
    back = planned.poses[:, :3, 3] - planned.pregrasp_poses[:, :3, 3]
    np.testing.assert_allclose(back, 0.10 * planned.poses[:, :3, 0], atol=1e-12)


def test_table_found_by_ransac_matches_the_true_table(planner, view):
    planned = planner.plan(depth=view["depth"], intrinsics=D435_COLOUR_640, top=3, seed=2)
    base_to_camera = invert_rigid(view["camera_to_base"])
    true_normal = base_to_camera[:3, 2]  # the base's +z in the camera frame
    angle = np.degrees(np.arccos(np.clip(planned.table.normal @ true_normal, -1, 1)))
    assert angle < 1.0
    height = (planned.table.point - base_to_camera[:3, 3]) @ true_normal
    assert abs(height) < 0.003
    # Without a camera pose the grasps are still on the box (moved to the base to compare).
    contacts = planned.contacts @ view["camera_to_base"][:3, :3].T + view["camera_to_base"][:3, 3]
    assert surface_distance(view["mesh"], contacts).max() < SENSOR_NOISE
    assert planned.camera_to_base is None and planned.poses_base is None


def test_a_cloud_input_gives_grasps_on_the_true_surface(planner, view):
    from grasptune.sensing.camera import pixel_rays

    depth = view["depth"]
    valid = depth > 0
    points = depth[valid][:, None] * pixel_rays(D435_COLOUR_640)[valid]
    planned = planner.plan(cloud=points, camera_pose=view["camera_to_base"], top=5, seed=3)
    assert len(planned) == 5
    assert surface_distance(view["mesh"], planned.contacts_base).max() < SENSOR_NOISE


def test_a_crop_box_keeps_grasps_inside_it(planner, view):
    box = np.array([[0.02, -0.06, 0.0], [0.09, 0.04, 0.1]])  # the box's +x half
    planned = planner.plan(
        depth=view["depth"],
        intrinsics=D435_COLOUR_640,
        camera_pose=view["camera_to_base"],
        table=[0, 0, 1, 0],
        crop_box=box,
        top=None,
        seed=1,
    )
    assert len(planned) > 0
    inside = (planned.cloud.points >= box[0] - 1e-9) & (planned.cloud.points <= box[1] + 1e-9)
    assert inside.all()


def test_the_plan_pick_is_the_evaluation_pick_on_the_same_view(planner, view):
    """Same cloud, same candidate draws: the same code ranks and picks."""
    from grasptune.plan.cloud import cloud_from_depth

    cloud = cloud_from_depth(view["depth"], D435_COLOUR_640, view["camera_to_base"], crop_half=None)
    candidates = view_candidates(cloud, planner.gripper, np.random.default_rng(5))
    pick = int(np.argmax(planner.scorer(candidates, None)))
    planned = planner.plan(
        depth=view["depth"],
        intrinsics=D435_COLOUR_640,
        camera_pose=view["camera_to_base"],
        table=Plane(np.zeros(3), np.array([0.0, 0.0, 1.0])),
        top=1,
        seed=5,
    )
    assert planned.candidate_index[0] == pick
    np.testing.assert_allclose(planned.poses_base[0], candidates.poses[pick], atol=1e-12)


HAND_TOLERANCE = 0.006
"""How far a planned hand may reach into the true object, metres: the sensor noise plus half a
3 mm voxel's diagonal, which a box corner can pass between the cloud's points."""


def hand_depth_in(mesh, poses: np.ndarray, gripper) -> float:
    """How deep the deepest of the (K, 4, 4) hands' collision boxes reach into ``mesh``,
    metres (0 when none enters it)."""
    deepest = 0.0
    for low, high in gripper.boxes().collision:
        axes = [np.linspace(low[i], high[i], 7) for i in range(3)]
        local = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        world = np.einsum("kij,sj->ksi", poses[:, :3, :3], local) + poses[:, None, :3, 3]
        inside = trimesh.proximity.signed_distance(mesh, world.reshape(-1, 3))
        deepest = max(deepest, float(inside.max()))
    return deepest


@pytest.mark.parametrize("width", [320, 214])
def test_a_coarser_depth_image_keeps_the_box_faces(width):
    """At 320 x 240 (a RealSense's decimated depth) and 214 x 160 the isolated-point filter keeps
    the pixels on a standing box's faces seen from 0.7 m: about 90 % (a fixed 5 mm radius kept
    15 % and none)."""
    from grasptune.plan.cloud import cloud_from_depth
    from grasptune.sensing.camera import pixel_rays

    intrinsics = D435_COLOUR_640.resized(width, width * 3 // 4)
    coarse = box_view(intrinsics, extents=(0.05, 0.06, 0.08), distance=0.7)
    cloud = cloud_from_depth(coarse["depth"], intrinsics, coarse["camera_to_base"], crop_half=None)
    seen = coarse["depth"] > 0
    world = (coarse["depth"][seen][:, None] * pixel_rays(intrinsics)[seen]) @ coarse[
        "camera_to_base"
    ][:3, :3].T + coarse["camera_to_base"][:3, 3]
    # Pixels on the box clear of the table margin (found from the truth) are kept.
    on_box = (world[:, 2] > 0.008) & (surface_distance(coarse["mesh"], world) < SENSOR_NOISE)
    assert on_box.sum() > 200
    assert len(cloud) >= 0.85 * on_box.sum()


def test_no_hand_enters_a_standing_box_at_320_x_240(planner):
    """With the faces kept the hand search sees them: no candidate's hand reaches further than
    the noise and the voxels allow into a 5 x 6 x 8 cm box seen from 0.7 m (with a fixed 5 mm
    radius the best hands had a finger 25 mm inside it)."""
    intrinsics = D435_COLOUR_640.resized(320, 240)
    coarse = box_view(intrinsics, extents=(0.05, 0.06, 0.08), distance=0.7)
    planned = plan_every_grasp(planner, coarse, intrinsics)
    assert len(planned) > 50
    assert hand_depth_in(coarse["mesh"], planned.poses_base, planner.gripper) < HAND_TOLERANCE


def plan_every_grasp(planner, view, intrinsics):
    """Every grasp of a :func:`box_view`, on the table z = 0 given, seed 1."""
    return planner.plan(
        depth=view["depth"],
        intrinsics=intrinsics,
        camera_pose=view["camera_to_base"],
        table=[0.0, 0.0, 1.0, 0.0],
        top=None,
        seed=1,
    )


FINGER_BODY = 0.01
"""Deeper than this into the object, a finger's body is in it (the fingers are 20 mm thick)."""


AZIMUTHS = (0.0, 20.0, 80.0, 100.0, 170.0)


@pytest.fixture(scope="module")
def box_plans(planner):
    """Every grasp of a 5 x 7 x 6 cm box seen from each of :data:`AZIMUTHS`: (view, planned)."""
    plans = {}
    for azimuth in AZIMUTHS:
        view = box_view(D435_COLOUR_640, extents=(0.05, 0.07, 0.06), azimuth_deg=azimuth)
        plans[azimuth] = view, plan_every_grasp(planner, view, D435_COLOUR_640)
    return plans


@pytest.mark.parametrize("azimuth_deg", AZIMUTHS)
def test_no_finger_ends_just_behind_a_face_the_camera_saw(planner, box_plans, azimuth_deg):
    """A hand closing along a seen face's normal, with that face just inside one finger's inner
    face, has that finger's body in the box's unseen inside. The hidden-finger test samples the
    fingers' outer faces too, so no planned hand has a finger in the 5 x 7 x 6 cm box; with the
    inner faces alone, at four of these five views a hand among the best four had a finger
    21-25 mm inside it."""
    view, planned = box_plans[azimuth_deg]
    assert len(planned) > 20
    assert hand_depth_in(view["mesh"], planned.poses_base, planner.gripper) < FINGER_BODY


def test_a_grasp_across_one_seen_face_is_marked_one_sided(box_plans):
    """A hand closing across one seen side face (both contacts on it, the closing axis within
    45° of its normal) is marked one-sided, and one closing between two opposite faces is not
    (over the five views of the box)."""
    one_face, opposite, flags = [], [], []
    for view, planned in box_plans.values():
        faces, normals = box_faces_of(view["mesh"], planned.contacts_base)
        closing = planned.poses_base[:, :3, 1]
        along = np.abs(np.einsum("ki,ki->k", normals[:, 0], closing))
        side = np.abs(normals[:, 0, 2]) < 0.5
        one_face.append((faces[:, 0] == faces[:, 1]) & side & (along > np.cos(np.pi / 4)))
        opposite.append(np.einsum("ki,ki->k", normals[:, 0], normals[:, 1]) < -0.9)
        flags.append(planned.one_sided)
    one_face, opposite, flags = (np.concatenate(a) for a in (one_face, opposite, flags))
    assert one_face.sum() >= 20 and opposite.sum() >= 5
    assert flags[one_face].mean() > 0.9
    assert not flags[opposite].any()


def box_faces_of(mesh, points: np.ndarray):
    """The face (one of the box's 6 directions) nearest each of the (K, 2, 3) points, and its
    outward normal: (K, 2) int and (K, 2, 3)."""
    _, _, triangle = trimesh.proximity.closest_point(mesh, points.reshape(-1, 3))
    normals = mesh.face_normals[triangle].reshape(*points.shape)
    directions = np.round(normals).astype(int)
    faces = (np.abs(directions) * np.array([1, 2, 3])).sum(axis=-1) * np.sign(directions.sum(-1))
    return faces, normals


def test_the_isolated_point_radius_stays_5_mm_at_the_simulated_views():
    """The simulated views (640 x 480, 0.4-0.8 m) keep the fixed radius; a bare cloud's is
    measured from its own spacing."""
    from grasptune.plan.cloud import OUTLIER_RADIUS, OUTLIER_SPACINGS, point_spacing

    # The perturbed evaluation's cameras go out to 0.8 m.
    spacing = point_spacing(np.zeros((1, 3)), np.array([0.8]), D435_COLOUR_640)
    assert OUTLIER_SPACINGS * spacing < OUTLIER_RADIUS
    grid = np.stack(np.meshgrid(np.arange(50), np.arange(40), indexing="ij"), -1).reshape(-1, 2)
    plane = np.column_stack([grid * 0.003, np.full(len(grid), 0.6)])  # 3 mm apart
    assert point_spacing(plane, plane[:, 2]) == pytest.approx(0.003)


def test_an_object_mask_leaves_the_table_to_be_found(planner, view, tmp_path, capsys):
    """The table is fitted on every valid pixel, the grasps only on the masked object."""
    from grasptune.sensing.camera import pixel_rays

    depth = view["depth"]
    rays = pixel_rays(D435_COLOUR_640)
    world = (depth[..., None] * rays) @ view["camera_to_base"][:3, :3].T
    world += view["camera_to_base"][:3, 3]
    mask = (depth > 0) & (world[..., 2] > 0.004)  # the box's pixels
    planned = planner.plan(
        depth=depth,
        intrinsics=D435_COLOUR_640,
        camera_pose=view["camera_to_base"],
        mask=mask,
        top=5,
        seed=1,
    )
    assert len(planned) == 5
    assert surface_distance(view["mesh"], planned.contacts_base).max() < SENSOR_NOISE
    assert abs(planned.table.normal @ invert_rigid(view["camera_to_base"])[:3, 2] - 1) < 1e-3
    with pytest.raises(GrasptuneError, match="mask covers no valid"):
        planner.plan(depth=depth, intrinsics=D435_COLOUR_640, mask=np.zeros_like(mask))
    with pytest.raises(GrasptuneError, match="the mask is 640 pixels"):
        planner.plan(depth=depth, intrinsics=D435_COLOUR_640, mask=mask[0])


@pytest.fixture(scope="module")
def view_files(view, tmp_path_factory):
    folder = tmp_path_factory.mktemp("view")
    write_image(folder / "depth.png", view["depth_counts"])
    write_image(folder / "color.png", view["color"])
    (folder / "cam.json").write_text(
        json.dumps({**D435_COLOUR_640.to_dict(), "depth_scale": DEPTH_UNIT})
    )
    (folder / "pose.json").write_text(json.dumps(view["camera_to_base"].tolist()))
    return folder


def run(args, capsys):
    code = main([str(a) for a in args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_plan_cli_writes_json_npy_and_pictures(view, view_files, tmp_path, capsys):
    out = tmp_path / "grasps.json"
    code, stdout, err = run(
        ["plan", "--depth", view_files / "depth.png", "--intrinsics", view_files / "cam.json",
         "--camera-pose", view_files / "pose.json", "--table", "0,0,1,0", "--top", "5",
         "--out", out, "--npy", tmp_path / "arrays", "--show", "--color",
         view_files / "color.png"],
        capsys,
    )  # fmt: skip
    assert code == 0, err
    assert "5 of" in stdout
    document = json.loads(out.read_text())
    assert document["format"] == "grasptune-grasps" and document["gripper"] == "franka"
    assert len(document["grasps"]) == 5 and document["grasps"][0]["rank"] == 1
    arrays = read_planned_json(out)
    for stem in ("poses_camera", "poses_base", "pregrasp_base", "contacts_base", "widths"):
        np.testing.assert_allclose(
            np.load(tmp_path / "arrays" / f"{stem}.npy"), arrays[stem], atol=1e-12
        )
    pose = np.array(view["camera_to_base"])
    np.testing.assert_allclose(arrays["poses_base"], pose @ arrays["poses_camera"], atol=1e-12)
    assert surface_distance(view["mesh"], arrays["contacts_base"]).max() < SENSOR_NOISE
    # The quaternion (x, y, z, w) is the pose's rotation.
    from scipy.spatial.transform import Rotation

    rotation = Rotation.from_quat(arrays["quaternions_base"]).as_matrix()
    np.testing.assert_allclose(rotation, arrays["poses_base"][:, :3, :3], atol=1e-9)
    assert (tmp_path / "grasps.png").stat().st_size > 10_000
    assert (tmp_path / "grasps.html").is_file()


def test_npy_arrays_of_an_earlier_run_are_replaced_only_with_overwrite(
    view_files, tmp_path, capsys
):
    common = ["plan", "--depth", view_files / "depth.png", "--intrinsics",
              view_files / "cam.json", "--top", "3", "--npy", tmp_path / "a"]  # fmt: skip
    code, _, err = run([*common, "--camera-pose", view_files / "pose.json", "--out",
                        tmp_path / "g1.json"], capsys)  # fmt: skip
    assert code == 0, err
    assert (tmp_path / "a" / "poses_base.npy").is_file()
    code, _, err = run([*common, "--out", tmp_path / "g2.json"], capsys)
    refused(code, err, "already holds grasp arrays", "--overwrite")
    assert not (tmp_path / "g2.json").exists()
    # A view without a camera pose leaves no base-frame arrays of the earlier one.
    code, _, err = run([*common, "--out", tmp_path / "g2.json", "--overwrite"], capsys)
    assert code == 0, err
    assert not (tmp_path / "a" / "poses_base.npy").exists()
    assert np.load(tmp_path / "a" / "quaternions_camera.npy").shape == (3, 4)


def test_nothing_is_written_when_an_output_cannot_be(view_files, tmp_path, capsys):
    (tmp_path / "afile").write_text("")
    out = tmp_path / "g.json"
    code, _, err = run(["plan", "--depth", view_files / "depth.png", "--intrinsics",
                        view_files / "cam.json", "--out", out, "--npy",
                        tmp_path / "afile" / "sub"], capsys)  # fmt: skip
    refused(code, err, "afile is a file")
    assert not out.exists()


def test_a_view_without_a_grasp_writes_an_empty_list_and_exits_3(
    view_files, tmp_path, capsys, monkeypatch
):
    import grasptune.plan.planner as planner_module

    monkeypatch.setattr(planner_module, "view_candidates", lambda *args, **kwargs: None)
    out = tmp_path / "g.json"
    code, _, err = run(["plan", "--depth", view_files / "depth.png", "--intrinsics",
                        view_files / "cam.json", "--out", out], capsys)  # fmt: skip
    assert code == 3
    assert "no grasp: 0 hand candidates" in err
    assert json.loads(out.read_text())["grasps"] == []


def test_the_json_round_trip_keeps_every_array(planner, view, tmp_path):
    from grasptune.plan.output import write_planned_json

    planned = planner.plan(
        depth=view["depth"], intrinsics=D435_COLOUR_640, camera_pose=view["camera_to_base"],
        table=[0, 0, 1, 0], top=4, seed=1,
    )  # fmt: skip
    back = read_planned_json(write_planned_json(planned, tmp_path / "g.json"))
    for stem, array in planned_arrays(planned).items():
        np.testing.assert_allclose(back[stem], array, atol=1e-12)


def refused(code, err, *words):
    lines = [line for line in err.strip().splitlines() if line.strip()]
    assert code == 2, err
    assert len(lines) == 1 and lines[0].startswith("grasptune: error: "), err
    for word in words:
        assert word in lines[0], lines[0]


@pytest.mark.parametrize(
    "case, words",
    [
        ("wrong_size", ("320 x 240", "640 x 480")),
        ("nan_depth", ("NaN",)),
        ("no_valid_pixel", ("no valid",)),
        ("empty_cloud", ("empty",)),
        ("missing_field", ("fy",)),
        ("non_rigid_pose", ("pose",)),
        ("rectified_cloud", ("--rectified", "CameraInfo")),
    ],
)
def test_bad_input_is_one_line_and_exit_2(case, words, view, view_files, tmp_path, capsys):
    cam, depth, pose = view_files / "cam.json", view_files / "depth.png", None
    args = []
    if case == "wrong_size":
        write_image(tmp_path / "small.png", view["depth_counts"][::2, ::2].copy())
        depth = tmp_path / "small.png"
    elif case == "nan_depth":
        array = view["depth"].copy()
        array[10, 10] = np.nan
        np.save(tmp_path / "nan.npy", array)
        depth = tmp_path / "nan.npy"
    elif case == "no_valid_pixel":
        write_image(tmp_path / "zero.png", np.zeros((480, 640), np.uint16))
        depth = tmp_path / "zero.png"
    elif case == "missing_field":
        intrinsics = D435_COLOUR_640.to_dict()
        del intrinsics["fy"]
        (tmp_path / "cam.json").write_text(json.dumps(intrinsics))
        cam = tmp_path / "cam.json"
    elif case == "non_rigid_pose":
        matrix = np.array(view["camera_to_base"])
        matrix[:3, :3] *= 2.0
        (tmp_path / "pose.json").write_text(json.dumps(matrix.tolist()))
        pose = tmp_path / "pose.json"
    if case == "empty_cloud":
        np.save(tmp_path / "empty.npy", np.zeros((0, 3)))
        args = ["--cloud", tmp_path / "empty.npy"]
    elif case == "rectified_cloud":
        np.save(tmp_path / "cloud.npy", np.full((10, 3), 0.5))
        args = ["--cloud", tmp_path / "cloud.npy", "--rectified"]
    else:
        args = ["--depth", depth, "--intrinsics", cam]
    if pose is not None:
        args += ["--camera-pose", pose]
    out = tmp_path / "g.json"
    code, _, err = run(["plan", *args, "--out", out], capsys)
    refused(code, err, *words)
    assert not out.exists()


def test_the_planner_refuses_inconsistent_input(planner, view):
    with pytest.raises(GrasptuneError, match=r"depth image .* or a point cloud"):
        planner.plan()
    with pytest.raises(GrasptuneError, match="intrinsics"):
        planner.plan(depth=view["depth"])
    with pytest.raises(GrasptuneError, match="behind the camera"):
        planner.plan(cloud=np.array([[0.0, 0.0, -1.0]] * 200))
    with pytest.raises(GrasptuneError, match="table"):
        planner.plan(depth=view["depth"], intrinsics=D435_COLOUR_640, table="floor")
    # pyrealsense2 hands out uint16 counts: not metres.
    with pytest.raises(GrasptuneError, match="uint16 counts; give float metres"):
        planner.plan(depth=view["depth_counts"], intrinsics=D435_COLOUR_640)
    with pytest.raises(GrasptuneError, match=r"median depth is 0\.0005\d* m; depth must be"):
        planner.plan(depth=view["depth"] / 1000, intrinsics=D435_COLOUR_640)


def test_a_camera_pose_of_the_wrong_way_round_or_frame_is_named(planner, view):
    """The usual mix-ups of a camera pose are named, with the table found or given."""
    from scipy.spatial.transform import Rotation

    from grasptune.plan.planner import GL_FROM_CV, LINK_FROM_OPTICAL

    pose = view["camera_to_base"]
    x, y, z, w = Rotation.from_matrix(pose[:3, :3]).as_quat()
    scalar_first = pose.copy()  # the quaternion written w, x, y, z and read x, y, z, w
    scalar_first[:3, :3] = Rotation.from_quat([w, x, y, z]).as_matrix()
    mix_ups = {
        "its inverse": invert_rigid(pose),
        "camera_link": pose @ invert_rigid(LINK_FROM_OPTICAL),
        "OpenGL": pose @ GL_FROM_CV,
        r"quaternion read in w, x, y, z order": scalar_first,
    }
    for words, wrong in mix_ups.items():
        with pytest.raises(GrasptuneError, match=f"tilted .* and with .*{words}.* it is level"):
            planner.plan(depth=view["depth"], intrinsics=D435_COLOUR_640, camera_pose=wrong)
        with pytest.raises(GrasptuneError, match=r"table plane given \(base frame\) cannot be"):
            planner.plan(
                depth=view["depth"],
                intrinsics=D435_COLOUR_640,
                camera_pose=wrong,
                table=[0.0, 0.0, 1.0, 0.0],
            )
    upside_down = np.eye(4)
    upside_down[:3, 3] = pose[:3, 3]  # the camera looking up along the base's +z
    with pytest.raises(GrasptuneError, match=r"largest plane faces down .* check the camera"):
        planner.plan(depth=view["depth"], intrinsics=D435_COLOUR_640, camera_pose=upside_down)
    # A view cropped to the object by the user (no table pixels) stands on the given table.
    rays = pixel_rays_of_view(view)
    world = rays @ pose[:3, :3].T + pose[:3, 3]
    cropped = np.where(world[..., 2] > 0.004, view["depth"], 0.0)
    planned = planner.plan(
        depth=cropped, intrinsics=D435_COLOUR_640, camera_pose=pose, table=[0, 0, 1, 0], top=2
    )
    assert len(planned) == 2


def test_a_table_tilted_in_the_base_frame_gets_a_note(planner, view):
    """Intrinsics with twice the focal length tilt the table the view finds by about 20° in
    the base frame: the grasps are planned, with a note that names the likely causes."""
    from dataclasses import replace

    wrong = replace(D435_COLOUR_640, fx=2 * D435_COLOUR_640.fx, fy=2 * D435_COLOUR_640.fy)
    planned = planner.plan(
        depth=view["depth"], intrinsics=wrong, camera_pose=view["camera_to_base"], top=3
    )
    assert len(planned.notes) == 1 and "check the intrinsics" in planned.notes[0]
    tilt = float(planned.notes[0].split("tilted ")[1].split("°")[0])
    assert 10 <= tilt <= 30
    right = planner.plan(
        depth=view["depth"], intrinsics=D435_COLOUR_640, camera_pose=view["camera_to_base"], top=3
    )
    assert right.notes == ()


def test_an_empty_table_is_no_grasp_not_bad_input(planner, view, tmp_path, capsys):
    """Nothing left on the table is the end of a picking loop: exit 3 and an empty list."""
    rays = pixel_rays_of_view(view)
    pose = view["camera_to_base"]
    world = rays @ pose[:3, :3].T + pose[:3, 3]
    table_only = np.where(world[..., 2] < 0.004, view["depth"], 0.0)
    planned = planner.plan(depth=table_only, intrinsics=D435_COLOUR_640, camera_pose=pose)
    assert len(planned) == 0 and "sees no object point above the table" in planned.notes[0]
    depth = tmp_path / "depth.npy"
    np.save(depth, table_only)
    camera = tmp_path / "camera.json"
    camera.write_text(json.dumps(D435_COLOUR_640.to_dict()))
    pose_file = tmp_path / "pose.json"
    pose_file.write_text(json.dumps(pose.tolist()))
    out = tmp_path / "grasps.json"
    args = ["plan", "--depth", str(depth), "--intrinsics", str(camera)]
    code = main([*args, "--camera-pose", str(pose_file), "--out", str(out)])
    assert code == 3
    written = json.loads(out.read_text())
    assert written["grasps"] == [] and "sees no object point" in written["notes"][0]
    # without a camera pose, the grasps file describes no base frame
    code = main([*args, "--out", str(tmp_path / "camera_only.json")])
    assert code == 3
    assert "base" not in json.loads((tmp_path / "camera_only.json").read_text())["frames"]
    # a crop box over the table, starting above it to leave the table out: an empty table too
    seen = world[table_only > 0]
    above = np.array([[*seen[:, :2].min(axis=0), 0.01], [*seen[:, :2].max(axis=0), 0.3]])
    planned = planner.plan(
        depth=table_only, intrinsics=D435_COLOUR_640, camera_pose=pose, crop_box=above
    )
    assert len(planned) == 0 and "lie below or above it" in planned.notes[-1]
    # a crop box with no measured point even below or above it is a mistake (millimetres,
    # another frame)
    with pytest.raises(GrasptuneError, match="no measured point lies inside the crop box"):
        planner.plan(
            depth=view["depth"],
            intrinsics=D435_COLOUR_640,
            camera_pose=pose,
            crop_box=np.array([[5.0, 5.0, 5.0], [6.0, 6.0, 6.0]]),
        )


def test_a_camera_pose_in_millimetres_is_refused(planner, view):
    """The Python API checks the pose's units as the pose files' reader does."""
    pose = view["camera_to_base"].copy()
    pose[:3, 3] *= 1000.0
    with pytest.raises(GrasptuneError, match="looks like millimetres"):
        planner.plan(depth=view["depth"], intrinsics=D435_COLOUR_640, camera_pose=pose)


def pixel_rays_of_view(view) -> np.ndarray:
    """(H, W, 3) camera-frame points of the view's depth image, metres (0 where invalid)."""
    from grasptune.sensing.camera import pixel_rays

    return view["depth"][..., None] * pixel_rays(D435_COLOUR_640)


def test_an_organised_clouds_missing_points_are_dropped(planner, view):
    """RealSense's point cloud marks pixels without a return (0, 0, 0); they are not points."""
    from grasptune.sensing.camera import pixel_rays

    organised = (view["depth"][..., None] * pixel_rays(D435_COLOUR_640)).reshape(-1, 3)
    assert (organised == 0).all(axis=1).any()
    planned = planner.plan(cloud=organised, camera_pose=view["camera_to_base"], top=3, seed=3)
    assert len(planned) == 3
    assert surface_distance(view["mesh"], planned.contacts_base).max() < SENSOR_NOISE


def test_plan_on_a_capture_frame_uses_its_pose_and_table(tmp_path, capsys):
    from grasptune.reconstruct.capture import read_capture
    from grasptune.reconstruct.plan import plan_views
    from grasptune.reconstruct.synthetic import render_capture

    mesh = trimesh.creation.box((0.06, 0.07, 0.09))
    plan = plan_views(3, object_distance=0.5)
    render_capture(mesh.vertices, mesh.faces, plan, get_sensor("d435"), tmp_path / "cap",
                   np.random.default_rng(0))  # fmt: skip
    capture = read_capture(tmp_path / "cap")
    truth = mesh.copy()
    truth.apply_transform(capture.scene["object_to_world"])
    out = tmp_path / "g.json"
    code, _, err = run(["plan", "--capture", tmp_path / "cap", "--frame", "-1", "--top", "3",
                        "--out", out], capsys)  # fmt: skip
    assert code == 0, err
    document = json.loads(out.read_text())
    np.testing.assert_allclose(document["camera_to_base"], capture.camera_to_world[-1])
    arrays = read_planned_json(out)
    assert len(arrays["scores"]) == 3
    assert surface_distance(truth, arrays["contacts_base"]).max() < SENSOR_NOISE
    # The capture's recorded table plane was used: its normal, in the camera frame.
    base_to_camera = invert_rigid(capture.camera_to_world[-1])
    np.testing.assert_allclose(document["table"]["normal"], base_to_camera[:3, 2], atol=1e-9)
    refused(*run(["plan", "--capture", tmp_path / "cap", "--frame", "7", "--out", out,
                  "--overwrite"], capsys)[::2], "3")  # fmt: skip
    # A capture records its camera: other intrinsics are refused, not silently ignored.
    camera = tmp_path / "camera.json"
    camera.write_text(json.dumps(D435_COLOUR_640.to_dict()))
    refused(*run(["plan", "--capture", tmp_path / "cap", "--intrinsics", camera, "--out", out,
                  "--overwrite"], capsys)[::2], "drop --intrinsics")  # fmt: skip


def test_a_model_of_another_gripper_is_refused(tmp_path):
    from grasptune.learn.model import ModelConfig, build_model, save_model
    from grasptune.plan.planner import GraspPlanner

    path = tmp_path / "robotiq.pt"
    save_model(path, build_model(ModelConfig()), {"gripper": "robotiq_2f85"})
    with pytest.raises(GrasptuneError, match="trained for gripper 'robotiq_2f85', not 'franka'"):
        GraspPlanner(path, "franka")
    assert GraspPlanner(path, "robotiq_2f85").gripper.name == "robotiq_2f85"
