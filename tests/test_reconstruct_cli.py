"""The reconstruction verbs through ``grasptune.cli.main``: the whole path from a plan to grasps,
and every kind of bad capture ending in one ``grasptune: error:`` line with exit status 2."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import trimesh

from grasptune.cli import main
from grasptune.io.mesh import load_object
from grasptune.reconstruct.capture import write_image

SIZE = ["--width", "200", "--height", "150"]


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """plan.json, a rendered capture of a box and its reconstruction, through the CLI."""
    root = tmp_path_factory.mktemp("cli")
    box = trimesh.creation.box(extents=(0.05, 0.04, 0.07))
    box.export(root / "box.obj")
    assert main(["capture-plan", "--views", "12", "--object-distance", "0.3", *SIZE,
                 "--out", str(root / "plan.json")]) == 0  # fmt: skip
    assert main(["render-capture", str(root / "box.obj"), "--plan", str(root / "plan.json"),
                 "--out", str(root / "captures"), "--seed", "3"]) == 0  # fmt: skip
    assert main(["reconstruct", str(root / "captures"), "--out", str(root / "box_rec.obj"),
                 "--voxel-size", "2"]) == 0  # fmt: skip
    return root


def test_plan_render_reconstruct_generate(made, capsys):
    plan = json.loads((made / "plan.json").read_text())
    assert plan["format"] == "grasptune-capture-plan" and len(plan["views"]) == 12
    capture = json.loads((made / "captures" / "capture.json").read_text())
    assert capture["depth_unit"] == 0.001 and len(capture["frames"]) == 12
    assert capture["scene"]["sensor"]["name"] == "d435"
    obj = load_object(made / "box_rec.obj")
    assert obj.watertight and obj.unit_scale == 1.0
    # 12 small views: a few vertices at the box's edges stand out by up to 4 mm (measured).
    assert np.allclose(np.sort(obj.extents), [0.04, 0.05, 0.07], atol=0.008)
    assert abs(obj.mesh.volume / (0.05 * 0.04 * 0.07) - 1) < 0.05  # measured +2.5 %
    side = json.loads((made / "box_rec.reconstruction.json").read_text())
    assert side["units"] == "m" and side["mesh"]["watertight"]
    assert np.allclose(side["world_from_mesh"], np.eye(4))
    assert side["object_to_world"] == capture["scene"]["object_to_world"]
    assert side["grasp_generation"]["max_friction"] == 1.6
    out = made / "box.h5"
    assert main(["generate", str(made / "box_rec.obj"), "--num-grasps", "200",
                 "--out", str(out)]) == 0  # fmt: skip
    assert out.is_file()
    # An existing mesh is not replaced without --overwrite.
    capsys.readouterr()
    assert main(["reconstruct", str(made / "captures"), "--out", str(made / "box_rec.obj")]) == 2
    assert "--overwrite" in capsys.readouterr().err


def broken_copy(made, tmp_path, edit=None):
    folder = tmp_path / "captures"
    shutil.copytree(made / "captures", folder)
    if edit is not None:
        path = folder / "capture.json"
        data = json.loads(path.read_text())
        edit(data, folder)
        path.write_text(json.dumps(data))
    return folder


def drop_depth_unit(data, folder):
    del data["depth_unit"]


def scale_pose(data, folder):
    pose = np.array(data["frames"][2]["camera_to_world"])
    pose[:3, :3] *= 2.0
    data["frames"][2]["camera_to_world"] = pose.tolist()


def reflect_pose(data, folder):
    pose = np.array(data["frames"][1]["camera_to_world"])
    pose[:3, 0] *= -1.0
    data["frames"][1]["camera_to_world"] = pose.tolist()


def nan_pose(data, folder):
    data["frames"][0]["camera_to_world"][0][3] = float("nan")


def missing_frames(data, folder):
    (folder / data["frames"][4]["depth"]).unlink()
    (folder / data["frames"][5]["depth"]).unlink()


def nothing_in_view(data, folder):
    for frame in data["frames"]:
        write_image(folder / frame["depth"], np.zeros((150, 200), np.uint16))


def opengl_poses_read_as_opencv(data, folder):
    from grasptune.sensing.camera import GL_FROM_CV

    for frame in data["frames"]:
        frame["camera_to_world"] = (np.array(frame["camera_to_world"]) @ GL_FROM_CV).tolist()


def world_to_camera_poses(data, folder):
    from grasptune.sensing.camera import invert_rigid

    for frame in data["frames"]:
        frame["camera_to_world"] = invert_rigid(np.array(frame["camera_to_world"])).tolist()


def millimetre_units(data, folder):
    data["units"] = "mm"


def millimetre_translations(data, folder):
    for frame in data["frames"]:
        pose = np.array(frame["camera_to_world"])
        pose[:3, 3] *= 1000.0
        frame["camera_to_world"] = pose.tolist()


def depth_scale_too_small(data, folder):
    data["depth_unit"] = 1e-4


def depth_scale_ten_times(data, folder):
    data["depth_unit"] = 0.01


def distorted_intrinsics(data, folder):
    data["intrinsics"]["coeffs"] = [0.12, -0.3, 0.0, 0.0, 0.0]


def two_number_target(data, folder):
    data["target"] = [0.5, 0.2]


def table_above_everything(data, folder):
    data["table"]["point"][2] = 1.0


def eight_bit_depth(data, folder):
    write_image(folder / data["frames"][0]["depth"], np.zeros((150, 200, 3), np.uint8))


def wrong_size(data, folder):
    data["intrinsics"]["width"] = 320


def nan_intrinsics(data, folder):
    data["intrinsics"]["fx"] = float("nan")


def no_frames(data, folder):
    data["frames"] = []


def bad_json(data, folder):
    (folder / "capture.json").write_text("{not json")


CASES = [
    (drop_depth_unit, "unknown depth scale"),
    (scale_pose, "frame 2 is not a rigid transform"),
    (reflect_pose, "frame 1 is not a rigid transform (a reflection"),
    (nan_pose, "frame 0 has NaN"),
    (missing_frames, "2 of 12 depth files are missing"),
    (nothing_in_view, "no frame has any valid depth"),
    (table_above_everything, "cameras (first: frame 0) look up from the table plane"),
    (opengl_poses_read_as_opencv, "12 of 12 cameras (first: frame 0) look up from the table"),
    (world_to_camera_poses, "is in view of only 1 of 12 cameras: check the camera poses"),
    (millimetre_units, "units 'mm' are not supported"),
    (millimetre_translations, "the translations look like millimetres"),
    (depth_scale_too_small, "with a depth scale of 0.0001 m per count: is the depth scale"),
    (depth_scale_ten_times, "times as far as the point the camera poses look at"),
    (distorted_intrinsics, "the camera has distortion ('coeffs'"),
    (two_number_target, "'target' must be 3 numbers"),
    (eight_bit_depth, "must be a single-channel 16-bit PNG"),
    (wrong_size, "but the intrinsics say 320 x 150"),
    (nan_intrinsics, "must be a finite number"),
    (no_frames, "no frames"),
]


@pytest.mark.parametrize(("edit", "message"), CASES, ids=[c[0].__name__ for c in CASES])
def test_bad_captures_give_one_clear_line(made, tmp_path, capsys, edit, message):
    folder = broken_copy(made, tmp_path, edit)
    out = tmp_path / "rec.obj"
    capsys.readouterr()
    assert main(["reconstruct", str(folder), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("grasptune: error:") and message in err, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not out.exists()


def test_bad_json_and_missing_folder(made, tmp_path, capsys):
    folder = tmp_path / "captures"
    shutil.copytree(made / "captures", folder)
    (folder / "capture.json").write_text("{not json")
    for target, message in (
        (folder, "cannot read"),
        (tmp_path / "nowhere", "capture not found"),
        (tmp_path, "holds neither capture.json nor transforms.json"),
    ):
        capsys.readouterr()
        assert main(["reconstruct", str(target), "--out", str(tmp_path / "x.obj")]) == 2
        assert message in capsys.readouterr().err


def nerf_copy(made, tmp_path, **top_level):
    """The capture as a transforms.json with instant-ngp's depth keys, plus ``top_level``."""
    folder = tmp_path / "nerf"
    shutil.copytree(made / "captures", folder)
    data = json.loads((folder / "capture.json").read_text())
    from grasptune.sensing.camera import GL_FROM_CV

    frames = [
        {"file_path": f["color"], "depth_path": f["depth"],
         "transform_matrix": (np.array(f["camera_to_world"]) @ GL_FROM_CV).tolist()}
        for f in data["frames"]
    ]  # fmt: skip
    k = data["intrinsics"]
    (folder / "capture.json").unlink()
    document = {"fl_x": k["fx"], "fl_y": k["fy"], "cx": k["cx"] + 0.5, "cy": k["cy"] + 0.5,
                "w": k["width"], "h": k["height"], "integer_depth_scale": 0.001,
                "frames": frames, **top_level}  # fmt: skip
    (folder / "transforms.json").write_text(json.dumps(document))
    return folder


def test_an_instant_ngp_capture_reads_its_depth_and_its_table(made, tmp_path, capsys):
    from grasptune.reconstruct.capture import read_capture

    table = {"point": [0.0, 0.0, 0.0], "normal": [0.0, 0.0, 1.0]}
    capture = read_capture(nerf_copy(made, tmp_path, table=table, target=[0.0, 0.0, 0.03]))
    original = read_capture(made / "captures")
    assert capture.layout == "nerf"
    assert [p.name for p in capture.depth_paths] == [p.name for p in original.depth_paths]
    np.testing.assert_allclose(capture.camera_to_world, original.camera_to_world, atol=1e-12)
    np.testing.assert_allclose(capture.table.normal, [0.0, 0.0, 1.0])
    np.testing.assert_allclose(capture.target, [0.0, 0.0, 0.03])


@pytest.mark.parametrize(
    ("top_level", "message"),
    [
        ({"k1": -0.12}, "the camera has distortion ('k1' = [-0.12])"),
        ({"camera_model": "OPENCV_FISHEYE"}, "'OPENCV_FISHEYE' is not a pinhole camera"),
        ({"frames": [{"transform_matrix": np.eye(4).tolist()}, 5]}, "frame 1 is not a JSON"),
    ],
)
def test_bad_nerf_captures(made, tmp_path, capsys, top_level, message):
    folder = nerf_copy(made, tmp_path, **top_level)
    capsys.readouterr()
    assert main(["reconstruct", str(folder), "--out", str(tmp_path / "x.obj")]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1, err


def test_a_single_view_is_reported_as_mostly_guessed(made, tmp_path, capsys):
    def one_frame(data, folder):
        data["frames"] = data["frames"][:1]

    folder = broken_copy(made, tmp_path, one_frame)
    capsys.readouterr()
    assert main(["reconstruct", str(folder), "--out", str(tmp_path / "one.obj"),
                 "--voxel-size", "2"]) == 0  # fmt: skip
    err = " ".join(capsys.readouterr().err.split())
    assert "only 1 distinct camera position(s)" in err
    assert "of the surface lies where a camera saw it" in err


def test_an_interrupted_write_leaves_no_temporary_file(made, tmp_path, monkeypatch):
    from grasptune.reconstruct import output
    from grasptune.reconstruct.capture import read_capture
    from grasptune.reconstruct.fusion import FusionConfig, fuse

    capture = read_capture(made / "captures")
    config = FusionConfig(voxel_size=0.004)
    rec = fuse(capture, config)

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(output, "write_observation", interrupted)
    with pytest.raises(KeyboardInterrupt):
        output.write_reconstruction(rec, capture, config, tmp_path / "m.obj")
    assert list(tmp_path.iterdir()) == []


def test_nerf_capture_without_depth_scale(made, tmp_path, capsys):
    folder = tmp_path / "nerf"
    shutil.copytree(made / "captures", folder)
    data = json.loads((folder / "capture.json").read_text())
    frames = [
        {"file_path": f["color"], "depth_file_path": f["depth"],
         "transform_matrix": f["camera_to_world"]} for f in data["frames"]
    ]  # fmt: skip
    (folder / "capture.json").unlink()
    (folder / "transforms.json").write_text(json.dumps({"fl_x": 190, "w": 200, "h": 150,
                                                        "frames": frames}))  # fmt: skip
    capsys.readouterr()
    assert main(["reconstruct", str(folder), "--out", str(tmp_path / "x.obj")]) == 2
    err = capsys.readouterr().err
    assert "unknown depth scale" in err and "depth_unit_scale_factor" in err


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["capture-plan", "--out", "p.json"], "give exactly one of --object-distance"),
        (["capture-plan", "--out", "p.json", "--object-distance", "0.05"], "minimum range"),
        (["capture-plan", "--out", "p.json", "--object-size", "0.1", "--object-distance", "0.4"],
         "exactly one"),
        (["capture-plan", "--out", "p.json", "--object-distance", "0.4", "--views", "0"],
         "--views must be between 1 and 1000"),
        (["capture-plan", "--out", "p.json", "--object-distance", "0.4", "--target", "1,2"],
         "--target must be three numbers"),
    ],
)  # fmt: skip
def test_plan_option_errors(tmp_path, capsys, monkeypatch, args, message):
    monkeypatch.chdir(tmp_path)
    assert main(args) == 2
    assert message in capsys.readouterr().err


def test_render_capture_errors(made, tmp_path, capsys):
    capsys.readouterr()
    assert main(["render-capture", str(made / "box.obj"), "--plan", str(made / "plan.json"),
                 "--out", str(made / "captures")]) == 2  # fmt: skip
    assert "not an empty folder" in capsys.readouterr().err
    assert main(["render-capture", str(made / "box.obj"), "--plan", str(made / "plan.json"),
                 "--out", str(tmp_path / "c"), "--sensor", "kinect"]) == 2  # fmt: skip
    assert "unknown sensor 'kinect'; use one of: d435, d415, ideal" in capsys.readouterr().err
    assert main(["render-capture", str(made / "box.obj"), "--plan", str(made / "box.obj"),
                 "--out", str(tmp_path / "c")]) == 2  # fmt: skip
    assert "capture plan" in capsys.readouterr().err


def test_reconstruct_smoothing_filter(made, tmp_path, capsys):
    out = tmp_path / "taubin.obj"
    assert main(["reconstruct", str(made / "captures"), "--out", str(out), "--voxel-size", "2",
                 "--smoothing-filter", "taubin"]) == 0  # fmt: skip
    side = json.loads((tmp_path / "taubin.reconstruction.json").read_text())
    assert side["config"]["smoothing_filter"] == "taubin" and side["mesh"]["watertight"]
    default = json.loads((made / "box_rec.reconstruction.json").read_text())
    assert default["config"]["smoothing_filter"] == "laplacian"
    capsys.readouterr()
    assert main(["reconstruct", str(made / "captures"), "--out", str(tmp_path / "x.obj"),
                 "--smoothing-filter", "bilateral"]) == 2  # fmt: skip
    assert "--smoothing-filter must be one of laplacian, taubin" in capsys.readouterr().err
