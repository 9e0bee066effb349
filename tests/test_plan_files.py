"""The input files of ``grasptune plan`` (grasptune.plan.files): each format read back exactly as
written, and every bad input refused with one GrasptuneError line that names the problem."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from grasptune.errors import GrasptuneError
from grasptune.plan.files import (
    CaptureFrame,
    read_capture_frame,
    read_cloud,
    read_color,
    read_depth,
    read_intrinsics,
    read_mask,
    read_pose,
)
from grasptune.reconstruct.capture import (
    load_depth,
    read_capture,
    write_capture_json,
    write_image,
    write_transforms_json,
)
from grasptune.sensing.camera import Intrinsics

o3d = pytest.importorskip("open3d")

#: A small camera: 8 x 6 pixels.
CAMERA = Intrinsics(8, 6, 7.5, 7.25, 3.5, 2.75)
SHAPE = (CAMERA.height, CAMERA.width)
K = [7.5, 0.0, 3.5, 0.0, 7.25, 2.75, 0.0, 0.0, 1.0]


def counts(seed: int = 0) -> np.ndarray:
    """(6, 8) uint16 depth counts (millimetres, 300 to 1200), a few pixels 0."""
    values = np.random.default_rng(seed).integers(300, 1200, SHAPE).astype(np.uint16)
    values[0, :3] = 0
    return values


def write_json(path, data):
    path.write_text(json.dumps(data))
    return path


def write_yaml(path, data, trailer: str = ""):
    path.write_text(yaml.safe_dump(data) + trailer)
    return path


# --- intrinsics ----------------------------------------------------------------------------

ROS1_CAMERA_INFO = {
    "header": {"seq": 7, "stamp": {"secs": 1, "nsecs": 2}, "frame_id": "camera_color_optical"},
    "height": 6,
    "width": 8,
    "distortion_model": "plumb_bob",
    "D": [0.0, 0.0, 0.0, 0.0, 0.0],
    "K": K,
    "R": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
    "P": [7.5, 0.0, 3.5, 0.0, 0.0, 7.25, 2.75, 0.0, 0.0, 0.0, 1.0, 0.0],
    "binning_x": 0,
    "binning_y": 0,
    "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False},
}
ROS2_CAMERA_INFO = {
    "header": {"stamp": {"sec": 1, "nanosec": 2}, "frame_id": "camera_color_optical"},
    "height": 6,
    "width": 8,
    "distortion_model": "plumb_bob",
    "d": [],
    "k": K,
    "binning_x": 0,
    "binning_y": 0,
    "roi": {"x_offset": 0, "y_offset": 0, "height": 6, "width": 8, "do_rectify": False},
}
CALIBRATION_FILE = {
    "image_width": 8,
    "image_height": 6,
    "camera_name": "d435",
    "camera_matrix": {"rows": 3, "cols": 3, "data": K},
    "distortion_model": "plumb_bob",
    "distortion_coefficients": {"rows": 1, "cols": 5, "data": [0, 0, 0, 0, 0]},
}


@pytest.mark.parametrize(
    "name, text",
    [
        ("plain.json", json.dumps(CAMERA.to_dict())),
        ("plain.yaml", yaml.safe_dump(CAMERA.to_dict())),
        # rostopic echo -n 1 prints '---' after the message.
        ("ros1.yaml", yaml.safe_dump(ROS1_CAMERA_INFO) + "---\n"),
        ("ros2.yml", yaml.safe_dump(ROS2_CAMERA_INFO) + "---\n"),
        ("ost.yaml", yaml.safe_dump(CALIBRATION_FILE)),
        ("camera_info.json", json.dumps(ROS1_CAMERA_INFO)),
        ("capture.json", json.dumps({"intrinsics": CAMERA.to_dict(), "depth_unit": 0.001})),
    ],
)
def test_intrinsics_formats_give_the_same_camera(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    intrinsics, scale = read_intrinsics(path)
    assert intrinsics == CAMERA
    assert scale == 0.001


def test_intrinsics_of_open3d_pinhole_json(tmp_path):
    path = tmp_path / "pinhole.json"
    camera = o3d.camera.PinholeCameraIntrinsic(8, 6, 7.5, 7.25, 3.5, 2.75)
    assert o3d.io.write_pinhole_camera_intrinsic(str(path), camera)
    assert read_intrinsics(path) == (CAMERA, 0.001)


def test_intrinsics_depth_scale(tmp_path):
    path = write_json(tmp_path / "cam.json", {**CAMERA.to_dict(), "depth_scale": 0.00025})
    assert read_intrinsics(path) == (CAMERA, 0.00025)
    # PyYAML reads 1e-4 as a string; numbers in strings are accepted.
    path = tmp_path / "cam.yaml"
    path.write_text(yaml.safe_dump({**ROS1_CAMERA_INFO, "depth_scale": "1e-4"}))
    assert read_intrinsics(path) == (CAMERA, 1e-4)


#: A Kinect-like image_rect camera_info: K and D of the raw image, P of the rectified one.
RECTIFIED_INFO = {
    **ROS1_CAMERA_INFO,
    "D": [0.45, -2.6, 0.0003, -0.0001, 1.5, 0.33, -2.4, 1.4],
    "distortion_model": "rational_polynomial",
    "K": [7.9, 0.0, 3.6, 0.0, 7.8, 2.6, 0.0, 0.0, 1.0],
}


def test_a_rectified_image_takes_its_camera_from_p(tmp_path):
    path = tmp_path / "rect.yaml"
    path.write_text(yaml.safe_dump(RECTIFIED_INFO))
    with pytest.raises(GrasptuneError, match=r"distortion .*pass --rectified .* P"):
        read_intrinsics(path)  # K and D describe the raw image
    assert read_intrinsics(path, rectified=True) == (CAMERA, 0.001)  # P: fx 7.5, cx 3.5, ...
    ost = tmp_path / "ost.yaml"
    p = {"rows": 3, "cols": 4, "data": RECTIFIED_INFO["P"]}
    ost.write_text(yaml.safe_dump({**CALIBRATION_FILE, "projection_matrix": p}))
    assert read_intrinsics(ost, rectified=True) == (CAMERA, 0.001)
    for data, match in (
        (_without(RECTIFIED_INFO, "P"), r"--rectified reads the projection matrix"),
        ({**RECTIFIED_INFO, "P": [0.0] * 12}, r"not a pinhole projection.*not calibrated"),
        ({**RECTIFIED_INFO, "P": RECTIFIED_INFO["P"][:9]}, r"12 numbers of a 3x4"),
        ({**RECTIFIED_INFO, "P": [7.5, 0, 3.5, -0.37, 0, 7.25, 2.75, 0, 0, 0, 1, 0]},
         r"translation \(Tx, Ty = -0\.37, 0\).*second camera"),
        ({**RECTIFIED_INFO, "roi": {"x_offset": 2, "width": 4}}, r"region of interest"),
    ):  # fmt: skip
        bad = write_json(tmp_path / "bad.json", data)
        with pytest.raises(GrasptuneError, match=match):
            read_intrinsics(bad, rectified=True)


def _without(data: dict, key: str) -> dict:
    return {k: v for k, v in data.items() if k != key}


@pytest.mark.parametrize(
    "data, match",
    [
        (_without(CAMERA.to_dict(), "fx"), r"cam\.json: missing 'fx'"),
        (_without(CAMERA.to_dict(), "height"), r"missing 'height'"),
        ({**CAMERA.to_dict(), "fy": "wide"}, r"'fy' must be a number, got 'wide'"),
        ({**CAMERA.to_dict(), "fy": [7.0]}, r"'fy' must be a number"),
        ({**CAMERA.to_dict(), "cx": float("inf")}, r"'cx' must be a finite number"),
        ({**CAMERA.to_dict(), "width": 8.5}, r"'width' must be a whole number"),
        ({**CAMERA.to_dict(), "fx": -7.5}, r"cam\.json: .*positive focal lengths"),
        ({**CAMERA.to_dict(), "depth_scale": 1000}, r"'depth_scale' must be metres per"),
        ({**ROS1_CAMERA_INFO, "D": [0.1, 0, 0, 0, 0]}, r"distortion .*must be rectified"),
        ({**CAMERA.to_dict(), "D": [0.2, -0.5, 0, 0, 0]}, r"'D' = .*must be rectified"),
        ({**CAMERA.to_dict(), "coeffs": [0.1, 0, 0, 0, 0]}, r"'coeffs' = .*must be rectified"),
        ({**CAMERA.to_dict(), "cx": -3.0}, r"principal point \(cx=-3, cy=2\.75\) lies outside"),
        ({**CAMERA.to_dict(), "cy": 6.0}, r"principal point .* outside the 8 x 6 image"),
        (
            {"width": 640, "height": 480, "fx": 0.96, "fy": 1.28, "cx": 0.5, "cy": 0.5},
            r"field of view over 170.*not normalised",
        ),
        ({**CALIBRATION_FILE, "distortion_coefficients": {"data": [0, 0.2]}}, r"rectified"),
        ({**ROS1_CAMERA_INFO, "K": [0.0] * 9}, r"not a pinhole camera matrix.*not calibrated"),
        ({**ROS1_CAMERA_INFO, "K": K[:6]}, r"'K' must hold the 9 numbers"),
        (_without(ROS2_CAMERA_INFO, "width"), r"missing the image width"),
        ({**ROS1_CAMERA_INFO, "binning_x": 2}, r"'binning_x' = 2 is not supported"),
        ({**ROS1_CAMERA_INFO, "roi": {"x_offset": 2, "width": 4}}, r"region of interest"),
        ({"camera": "d435"}, r"missing 'fx'"),
        ([1, 2, 3], r"expected a mapping"),
    ],
)
def test_bad_intrinsics(tmp_path, data, match):
    path = write_json(tmp_path / "cam.json", data)
    with pytest.raises(GrasptuneError, match=match):
        read_intrinsics(path)


@pytest.mark.parametrize(
    "name, text, match",
    [
        ("cam.json", '{"fx": 1,', r"not valid JSON at line 1"),
        ("cam.yaml", "fx: [1, 2\n", r"not valid YAML at line"),
        ("cam.yaml", "", r"cam\.yaml is empty"),
        ("cam.txt", "fx 1", r"unknown camera intrinsics file format '\.txt'"),
    ],
)
def test_unreadable_intrinsics(tmp_path, name, text, match):
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(GrasptuneError, match=match):
        read_intrinsics(path)
    with pytest.raises(GrasptuneError, match=r"camera intrinsics file not found: .*nope\.json"):
        read_intrinsics(tmp_path / "nope.json")


# --- depth ---------------------------------------------------------------------------------


def test_depth_png_is_counts_times_scale(tmp_path):
    raw = counts()
    write_image(tmp_path / "depth.png", raw)
    depth = read_depth(tmp_path / "depth.png", CAMERA, 0.001)
    assert depth.dtype == np.float64 and depth.shape == SHAPE
    assert np.array_equal(depth, raw.astype(np.float64) * 0.001)
    assert np.array_equal(read_depth(tmp_path / "depth.png", CAMERA, 0.00025), raw * 0.00025)
    for scale in (0.0, -0.001, float("nan"), None, "0.001"):
        with pytest.raises(GrasptuneError, match=r"the depth scale must be a positive number"):
            read_depth(tmp_path / "depth.png", CAMERA, scale)


def test_depth_npy_counts_and_metres(tmp_path):
    raw = counts()
    np.save(tmp_path / "counts.npy", raw)
    assert np.array_equal(read_depth(tmp_path / "counts.npy", CAMERA, 0.001), raw * 0.001)
    metres = (raw * 0.001).astype(np.float32)
    np.save(tmp_path / "metres.npy", metres)
    depth = read_depth(tmp_path / "metres.npy", CAMERA, 0.001)  # floats: the scale is unused
    assert depth.dtype == np.float64 and np.array_equal(depth, metres.astype(np.float64))
    np.save(tmp_path / "column.npy", metres[..., None])  # (H, W, 1)
    assert np.array_equal(read_depth(tmp_path / "column.npy", CAMERA, 1.0), depth)


def test_depth_tiff(tmp_path):
    image = pytest.importorskip("PIL.Image")
    raw = counts()
    image.fromarray(raw).save(tmp_path / "counts.tif")
    assert np.array_equal(read_depth(tmp_path / "counts.tif", CAMERA, 0.001), raw * 0.001)
    metres = (raw * 0.001).astype(np.float32)
    image.fromarray(metres).save(tmp_path / "metres.tiff")
    assert np.array_equal(read_depth(tmp_path / "metres.tiff", CAMERA, 0.001), metres)


def _png(array):
    return lambda path: write_image(path, array)


def _npy(array):
    return lambda path: np.save(path, array)


def _with(value, where=(np.s_[1, 1], np.s_[2, 4])):
    metres = counts() * 0.001
    for index in where:
        metres[index] = value
    return metres


@pytest.mark.parametrize(
    "suffix, write, match",
    [
        (".png", _png(np.zeros((6, 8, 3), np.uint8)), r"single-channel .*3 channels"),
        (".png", _png(np.ones((6, 8, 3), np.uint16)), r"single-channel .*3 channels"),
        (".png", _png(np.full((6, 8), 9, np.uint8)), r"8-bit image is too coarse"),
        (".png", _png(np.ones((4, 5), np.uint16)), r"is 5 x 4 pixels but the intrinsics say 8 x 6"),
        (".png", _png(np.zeros((6, 8), np.uint16)), r"no valid pixel"),
        (".png", _png(counts() * np.uint16(50)), r"median depth is .* m: is the depth scale right"),
        (".npy", _npy(_with(np.nan)), r"2 of 48 depth pixels are NaN or infinite.*nan_to_num"),
        (".npy", _npy(_with(np.inf, [np.s_[0, 5]])), r"1 of 48 depth pixels are NaN or infinite"),
        (".npy", _npy(_with(-0.5)), r"2 depth pixels are negative"),
        (".npy", _npy(counts().astype(np.int32) - 400), r"depth pixels are negative"),
        (".npy", _npy(counts() * 1.0), r"median depth is .* look like millimetres"),
        (".npy", _npy(counts() * 5e-5), r"median depth is 0\.03.* nearer than any depth camera"),
        (".png", _png(counts() // np.uint16(20)), r"nearer than any .*\(read as 0\.001 m per"),
        (".npy", _npy(counts() > 500), r"integer counts or float metres, got bool"),
        (".npy", _npy(np.ones((6, 8, 2))), r"single-channel .*2 channels"),
        (".npy", _npy(np.ones((2, 6, 8))), r"single-channel image, got an array of shape"),
        (".npy", _npy(np.ones(48)), r"single-channel image, got an array of shape \(48,\)"),
        (".jpg", _png(np.full((6, 8), 9, np.uint8)), r"unknown depth image format '\.jpg'"),
    ],
)
def test_bad_depth(tmp_path, suffix, write, match):
    path = tmp_path / f"depth{suffix}"
    write(path)
    with pytest.raises(GrasptuneError, match=match):
        read_depth(path, CAMERA, 0.001)


def test_unreadable_depth(tmp_path):
    with pytest.raises(GrasptuneError, match=r"depth image not found: .*missing\.png"):
        read_depth(tmp_path / "missing.png", CAMERA, 0.001)
    (tmp_path / "bad.png").write_bytes(b"not a png")
    with pytest.raises(GrasptuneError, match=r"cannot read .*bad\.png as an image"):
        read_depth(tmp_path / "bad.png", CAMERA, 0.001)
    (tmp_path / "bad.npy").write_bytes(b"not a npy")
    with pytest.raises(GrasptuneError, match=r"bad\.npy is not a NumPy \.npy file"):
        read_depth(tmp_path / "bad.npy", CAMERA, 0.001)
    with open(tmp_path / "archive.npy", "wb") as file:
        np.savez(file, depth=counts())
    with pytest.raises(GrasptuneError, match=r"expected one array \(\.npy\), not an archive"):
        read_depth(tmp_path / "archive.npy", CAMERA, 0.001)
    with pytest.raises(GrasptuneError, match=r"is not a file"):
        read_depth(tmp_path, CAMERA, 0.001)
    np.save(tmp_path / "objects.npy", np.array([{"depth": 1}], dtype=object))
    with pytest.raises(GrasptuneError, match=r"objects\.npy holds Python objects"):
        read_depth(tmp_path / "objects.npy", CAMERA, 0.001)


# --- mask and colour -----------------------------------------------------------------------


def test_mask_formats(tmp_path):
    expected = np.zeros(SHAPE, bool)
    expected[2:5, 3:7] = True
    write_image(tmp_path / "grey.png", expected.astype(np.uint8) * 255)
    rgb = np.zeros((*SHAPE, 3), np.uint8)
    rgb[..., 2] = expected  # nonzero in one channel only
    write_image(tmp_path / "rgb.png", rgb)
    np.save(tmp_path / "bool.npy", expected)
    np.save(tmp_path / "labels.npy", expected.astype(np.int64) * 7)
    for name in ("grey.png", "rgb.png", "bool.npy", "labels.npy"):
        mask = read_mask(tmp_path / name, SHAPE)
        assert mask.dtype == bool and np.array_equal(mask, expected), name


@pytest.mark.parametrize(
    "array, match",
    [
        (np.ones((6, 7), bool), r"the mask is 7 x 6 pixels but the depth image is 8 x 6"),
        (np.zeros((6, 8), np.uint8), r"the mask is empty"),
        (np.full((6, 8), np.nan), r"NaN or infinite"),
        (np.ones(48), r"an \(H, W\) or \(H, W, C\) image"),
    ],
)
def test_bad_mask(tmp_path, array, match):
    np.save(tmp_path / "mask.npy", array)
    with pytest.raises(GrasptuneError, match=match):
        read_mask(tmp_path / "mask.npy", SHAPE)


def test_color_formats(tmp_path):
    rgb = np.random.default_rng(1).integers(0, 256, (*SHAPE, 3)).astype(np.uint8)
    write_image(tmp_path / "rgb.png", rgb)
    write_image(tmp_path / "rgba.png", np.concatenate([rgb, np.full((*SHAPE, 1), 9, np.uint8)], 2))
    np.save(tmp_path / "rgb.npy", rgb)
    for name in ("rgb.png", "rgba.png", "rgb.npy"):
        color = read_color(tmp_path / name, SHAPE)
        assert color.dtype == np.uint8 and np.array_equal(color, rgb), name
    write_image(tmp_path / "grey.png", rgb[..., 0].copy())
    assert np.array_equal(read_color(tmp_path / "grey.png", SHAPE), rgb[..., [0, 0, 0]])


def test_bad_color(tmp_path):
    write_image(tmp_path / "small.png", np.zeros((5, 8, 3), np.uint8))
    with pytest.raises(
        GrasptuneError, match=r"colour image is 8 x 5 pixels but the depth .* 8 x 6"
    ):
        read_color(tmp_path / "small.png", SHAPE)
    write_image(tmp_path / "deep.png", np.zeros((6, 8, 3), np.uint16))
    with pytest.raises(GrasptuneError, match=r"must be 8-bit, got uint16"):
        read_color(tmp_path / "deep.png", SHAPE)
    np.save(tmp_path / "five.npy", np.zeros((6, 8, 5), np.uint8))
    with pytest.raises(GrasptuneError, match=r"grey, RGB or RGBA"):
        read_color(tmp_path / "five.npy", SHAPE)


# --- point clouds --------------------------------------------------------------------------


def cloud(n: int = 50, seed: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """(n, 3) points around 0.6 m in front of the camera and (n, 3) unit normals."""
    rng = np.random.default_rng(seed)
    points = rng.uniform(-0.1, 0.1, (n, 3)) + np.array([0.0, 0.0, 0.6])
    normals = rng.normal(size=(n, 3))
    return points, normals / np.linalg.norm(normals, axis=1, keepdims=True)


@pytest.mark.parametrize("suffix", [".ply", ".pcd"])
def test_open3d_clouds_with_and_without_normals(tmp_path, suffix):
    points, normals = cloud()
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    assert o3d.io.write_point_cloud(str(tmp_path / f"bare{suffix}"), pcd)
    pcd.normals = o3d.utility.Vector3dVector(normals)
    assert o3d.io.write_point_cloud(str(tmp_path / f"normals{suffix}"), pcd)
    read_points, read_normals = read_cloud(tmp_path / f"normals{suffix}")
    assert read_points.dtype == np.float64 and read_points.shape == (50, 3)
    assert np.allclose(read_points, points, atol=1e-6)
    assert np.allclose(read_normals, normals, atol=1e-6)
    assert np.allclose(np.linalg.norm(read_normals, axis=1), 1.0)
    bare_points, bare_normals = read_cloud(tmp_path / f"bare{suffix}")
    assert np.allclose(bare_points, points, atol=1e-6) and bare_normals is None


def test_array_and_text_clouds(tmp_path):
    points, normals = cloud()
    np.save(tmp_path / "xyz.npy", points)
    read_points, read_normals = read_cloud(tmp_path / "xyz.npy")
    assert np.array_equal(read_points, points) and read_normals is None
    # Normals of any length are made unit; points without a return, NaN (PCL) or (0, 0, 0)
    # (RealSense), are dropped with their rows.
    rows = np.concatenate([points, 3.0 * normals], axis=1)
    rows[[4, 9], 0] = np.nan
    rows[17, :3] = 0.0
    keep = np.ones(50, bool)
    keep[[4, 9, 17]] = False
    np.save(tmp_path / "organised.npy", rows.reshape(5, 10, 6))
    read_points, read_normals = read_cloud(tmp_path / "organised.npy")
    assert np.array_equal(read_points, points[keep])
    assert np.allclose(read_normals, normals[keep])
    np.savetxt(tmp_path / "cloud.xyz", points, header="x y z")
    read_points, read_normals = read_cloud(tmp_path / "cloud.xyz")
    assert np.allclose(read_points, points) and read_normals is None
    np.savetxt(tmp_path / "cloud.txt", np.concatenate([points, normals], axis=1))
    assert np.allclose(read_cloud(tmp_path / "cloud.txt")[1], normals)


def test_zero_normals_mean_no_normals(tmp_path):
    points, normals = cloud()
    normals[3] = 0.0
    np.save(tmp_path / "cloud.npy", np.concatenate([points, normals], axis=1))
    read_points, read_normals = read_cloud(tmp_path / "cloud.npy")
    assert np.array_equal(read_points, points) and read_normals is None


@pytest.mark.parametrize(
    "name, write, match",
    [
        ("garbage.ply", lambda p: p.write_text("not a ply"), r"empty cloud: Open3D read no"),
        ("garbage.pcd", lambda p: p.write_text("not a pcd"), r"not a valid PCD file"),
        ("none.npy", _npy(np.zeros((0, 3))), r"empty cloud: the file holds no points"),
        ("none.xyz", lambda p: p.write_text("# x y z\n"), r"empty cloud: the file holds no"),
        ("nan.npy", _npy(np.full((4, 3), np.nan)), r"empty cloud: none of its 4 points"),
        ("zero.npy", _npy(np.zeros((4, 3))), r"none of its 4 points has finite, nonzero"),
        ("mm.npy", _npy(cloud()[0] * 1000), r"m across: the coordinates look like millimetres"),
        ("four.npy", _npy(np.ones((5, 4))), r"shape \(N, 3\) or \(N, 6\)"),
        ("words.txt", lambda p: p.write_text("a b c\n"), r"not a whitespace-separated table"),
        ("cloud.obj", lambda p: p.write_text("v 0 0 0\n"), r"unknown point cloud format '\.obj'"),
    ],
)
def test_bad_cloud(tmp_path, name, write, match):
    path = tmp_path / name
    write(path)
    with pytest.raises(GrasptuneError, match=match):
        read_cloud(path)


def test_missing_cloud(tmp_path):
    with pytest.raises(GrasptuneError, match=r"point cloud not found: .*nope\.ply"):
        read_cloud(tmp_path / "nope.ply")


# --- pose ----------------------------------------------------------------------------------

QUATERNION = Rotation.from_euler("xyz", [150.0, -10.0, 30.0], degrees=True).as_quat()  # x y z w
POSITION = [0.4, -0.1, 0.7]
POSE = np.eye(4)
POSE[:3, :3] = Rotation.from_quat(QUATERNION).as_matrix()
POSE[:3, 3] = POSITION
ROS_POSE = {
    "position": dict(zip("xyz", POSITION)),
    "orientation": dict(zip("xyzw", QUATERNION.tolist())),
}


@pytest.mark.parametrize(
    "name, data",
    [
        ("list.json", POSE.tolist()),
        ("matrix.json", {"matrix": POSE.tolist()}),
        ("base.yaml", {"camera_to_base": POSE.tolist()}),
        ("quaternion.json", {"position": POSITION, "quaternion": QUATERNION.tolist()}),
        ("pose.yaml", ROS_POSE),
        ("stamped.yml", {"header": {"frame_id": "base"}, "pose": ROS_POSE}),
        (
            "transform.yaml",
            {
                "child_frame_id": "camera",
                "transform": {
                    "translation": ROS_POSE["position"],
                    "rotation": ROS_POSE["orientation"],
                },
            },
        ),
    ],
)
def test_pose_documents_give_the_same_matrix(tmp_path, name, data):
    path = tmp_path / name
    write_json(path, data) if name.endswith(".json") else write_yaml(path, data)
    pose = read_pose(path)
    assert pose.dtype == np.float64 and pose.shape == (4, 4)
    assert np.allclose(pose, POSE, atol=1e-12)


def test_pose_arrays_and_a_nearly_unit_quaternion(tmp_path):
    np.save(tmp_path / "pose.npy", POSE)
    assert np.array_equal(read_pose(tmp_path / "pose.npy"), POSE)
    np.savetxt(tmp_path / "pose.txt", POSE, fmt="%.17g")
    assert np.array_equal(read_pose(tmp_path / "pose.txt"), POSE)
    data = {"position": POSITION, "quaternion": (QUATERNION * 1.0005).tolist()}
    assert np.allclose(read_pose(write_json(tmp_path / "q.json", data)), POSE, atol=1e-12)


def test_a_rotation_written_with_three_decimals_is_the_nearest_rotation(tmp_path):
    rounded = np.round(POSE, 3)
    assert np.abs(rounded[:3, :3].T @ rounded[:3, :3] - np.eye(3)).max() > 1e-4
    pose = read_pose(write_json(tmp_path / "pose.json", rounded.tolist()))
    np.testing.assert_allclose(pose[:3, :3].T @ pose[:3, :3], np.eye(3), atol=1e-12)
    assert np.linalg.det(pose[:3, :3]) == pytest.approx(1.0)
    np.testing.assert_allclose(pose, POSE, atol=2e-3)


def _pose(change) -> list:
    pose = POSE.copy()
    change(pose)
    return pose.tolist()


@pytest.mark.parametrize(
    "data, match",
    [
        (_pose(lambda p: p.__setitem__(np.s_[:3, :3], p[:3, :3] * 1.1)), r"scaled or sheared"),
        (_pose(lambda p: p.__setitem__(np.s_[:3, 0], -p[:3, 0])), r"a reflection"),
        (_pose(lambda p: p.__setitem__(np.s_[3, 0], 0.5)), r"the last row must be 0 0 0 1"),
        (_pose(lambda p: p.__setitem__(np.s_[0, 3], np.nan)), r"the pose has NaN or infinite"),
        (_pose(lambda p: p.__setitem__(np.s_[:3, 3], [400.0, -100.0, 700.0])), r"millimetres"),
        (POSE[:3].tolist(), r"'matrix' must be a 4x4 matrix .* got shape \(3, 4\)"),
        ({"matrix": [[1, 2], [3]]}, r"'matrix' must be a 4x4 matrix of numbers"),
        ({"position": POSITION, "quaternion": [0, 0, 0, 0]}, r"'quaternion' is a zero quaternion"),
        ({"position": POSITION, "quaternion": [0, 0, 0, 1.1]}, r"has norm 1\.1; .*unit"),
        ({"position": POSITION, "quaternion": [0, 0, 1]}, r"must hold 4 numbers \[x, y, z, w\]"),
        ({"position": POSITION}, r"'position' is given without 'quaternion'"),
        ({"position": {"x": 0, "y": 0}, "orientation": ROS_POSE["orientation"]}, r"lacks z"),
        ({"position": ["a", 0, 0], "quaternion": [0, 0, 0, 1]}, r"'position' must be a number"),
        ({"camera": "wrist"}, r"no pose found: give the 4x4 camera-to-base matrix"),
        ("eye(4)", r"expected a 4x4 matrix or a mapping"),
    ],
)
def test_bad_pose(tmp_path, data, match):
    path = write_json(tmp_path / "pose.json", data)
    with pytest.raises(GrasptuneError, match=match):
        read_pose(path)


def test_bad_pose_files(tmp_path):
    np.save(tmp_path / "pose.npy", np.eye(3))
    with pytest.raises(GrasptuneError, match=r"pose\.npy: 'matrix' must be a 4x4 matrix"):
        read_pose(tmp_path / "pose.npy")
    with pytest.raises(GrasptuneError, match=r"camera pose not found"):
        read_pose(tmp_path / "none.json")
    (tmp_path / "pose.csv").write_text("1,0,0,0")
    with pytest.raises(GrasptuneError, match=r"unknown camera pose format '\.csv'"):
        read_pose(tmp_path / "pose.csv")


# --- capture frames ------------------------------------------------------------------------


@pytest.fixture
def capture_folder(tmp_path):
    """Three frames: colour on frames 0 and 2 only."""
    folder = tmp_path / "capture"
    rng = np.random.default_rng(3)
    poses = np.tile(POSE, (3, 1, 1))
    poses[:, :3, 3] += np.arange(3)[:, None] * 0.1
    depth_files, color_files = [], []
    for i in range(3):
        depth_files.append(f"depth/{i:06d}.png")
        write_image(folder / depth_files[-1], counts(seed=i))
        color_files.append(f"color/{i:06d}.png" if i != 1 else None)
        if i != 1:
            write_image(folder / color_files[-1], rng.integers(0, 256, (*SHAPE, 3), np.uint8))
    write_capture_json(folder, CAMERA, poses, depth_files, color_files, depth_unit=0.00025)
    return folder


def test_capture_frame_is_what_the_capture_reader_gives(capture_folder):
    capture = read_capture(capture_folder)
    for index, expected in ((0, 0), (1, 1), (-1, 2), (-3, 0)):
        frame = read_capture_frame(capture_folder, index)
        assert isinstance(frame, CaptureFrame)
        assert frame.depth.dtype == np.float64
        assert np.array_equal(frame.depth, load_depth(capture, expected))
        assert frame.intrinsics == capture.intrinsics == CAMERA
        assert np.array_equal(frame.camera_to_world, capture.camera_to_world[expected])
        assert frame.source == capture.depth_paths[expected]
        if expected == 1:
            assert frame.color is None
        else:
            color = read_color(capture.color_paths[expected], SHAPE)
            assert frame.color.shape == (*SHAPE, 3) and np.array_equal(frame.color, color)


def test_capture_frame_of_transforms_json(capture_folder):
    nerf = write_transforms_json(read_capture(capture_folder), capture_folder / "transforms.json")
    frame = read_capture_frame(nerf, 2)
    assert frame.intrinsics == CAMERA
    assert np.allclose(frame.camera_to_world, read_capture(capture_folder).camera_to_world[2])
    assert np.array_equal(frame.depth, counts(seed=2) * np.float32(0.00025))


def test_bad_capture_frames(capture_folder):
    for index in (3, -4):
        with pytest.raises(GrasptuneError, match=rf"no frame {index}: the capture has 3 frames"):
            read_capture_frame(capture_folder, index)
    with pytest.raises(GrasptuneError, match=r"must be a whole number"):
        read_capture_frame(capture_folder, 1.0)
    write_image(capture_folder / "depth/000001.png", np.zeros(SHAPE, np.uint16))
    with pytest.raises(GrasptuneError, match=r"frame 1 of .*capture\.json has no valid depth"):
        read_capture_frame(capture_folder, 1)
    with pytest.raises(GrasptuneError, match=r"capture not found"):
        read_capture_frame(capture_folder / "nope", 0)
