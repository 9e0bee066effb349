import json
import os
import shutil
import subprocess
import sys

import h5py
import numpy as np
import pytest
import trimesh
import yaml

from conftest import REPO
from grasptune.cli import main
from grasptune.constants import (
    CONTACT_NORMAL_RADIUS,
    PAD_CONTACT_DEPTH,
    POINTNETGPD_FRICTION_SWEEP,
    SCHEMA_VERSION,
)
from grasptune.geometry.force_closure import sweep_labels
from grasptune.io.dataset import read_grasps


def run_cli(args, capsys):
    code = main([str(a) for a in args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_generate_then_info(box_file, tmp_path, capsys):
    out = tmp_path / "box.h5"
    code, _, err = run_cli(["generate", box_file, "--num-grasps", 300, "--out", out], capsys)
    assert code == 0, err
    assert "300 grasps" in err and "removed: collision" in err
    code, text, _ = run_cli(["info", out, "--json"], capsys)
    assert code == 0
    data = json.loads(text)
    for key in ("object", "gripper", "method", "seed", "num_grasps", "min_friction_quantiles"):
        assert key in data
    assert data["object"] == "box" and data["gripper"] == "franka"
    assert data["method"] == "orientation" and data["num_grasps"] == 300
    assert set(data["timings"]["generate"]) >= {"load", "sample", "closing_regions", "total"}
    code, text, _ = run_cli(["info", out], capsys)
    assert code == 0 and "PointNetGPD labels" in text


def test_robotiq_and_a_user_gripper_yaml(tmp_path, capsys):
    from grasptune.gripper import load_gripper

    example = REPO / "examples" / "006_mustard_bottle.obj"
    out = tmp_path / "r.h5"
    args = ["generate", example, "--gripper", "robotiq_2f85", "--num-grasps", 200, "--out", out]
    assert run_cli(args, capsys)[0] == 0
    assert json.loads(run_cli(["info", out, "--json"], capsys)[1])["gripper"] == "robotiq_2f85"
    spec = {**load_gripper("franka").to_dict(), "name": "wide", "max_opening": 0.12}
    (tmp_path / "wide.yaml").write_text(yaml.safe_dump(spec))
    out = tmp_path / "w.h5"
    args = ["generate", example, "--gripper", tmp_path / "wide.yaml", "--num-grasps", 200]
    assert run_cli([*args, "--out", out], capsys)[0] == 0
    with h5py.File(out) as f:
        assert json.loads(f["gripper"].attrs["spec"])["max_opening"] == 0.12
        assert f["grasps/widths"][()].max() > 0.08  # the wider hand spans the 97 mm side


def test_dataset_layout_and_round_trip(box_file, tmp_path, capsys):
    out = tmp_path / "a.h5"
    assert run_cli(["generate", box_file, "--num-grasps", 200, "--out", out,
                    "--method", "antipodal", "--region-points", 128], capsys)[0] == 0  # fmt: skip
    grasps, regions = read_grasps(out)
    with h5py.File(out) as f:
        assert f.attrs["schema_version"] == SCHEMA_VERSION == 2
        assert f["grasps"].attrs["contact_model"] == "pads"
        assert f["grasps"].attrs["normal_radius"] == CONTACT_NORMAL_RADIUS
        assert f["grasps"].attrs["pad_depth"] == PAD_CONTACT_DEPTH
        for name in ("poses", "widths", "contacts", "normals"):
            assert f[f"grasps/{name}"].shape[0] == 200
        assert f["grasps/closing_region/points"].shape == (200, 128, 3)
        np.testing.assert_array_equal(
            f["scores/force_closure/pointnetgpd"][()],
            sweep_labels(grasps.min_friction, POINTNETGPD_FRICTION_SWEEP),
        )
        assert json.loads(f["grasps"].attrs["config"])["method"] == "antipodal"
        assert f["object"].attrs["sha256"] and "spec" in f["gripper"].attrs
        assert f["object/mesh/faces"].shape == (12, 3)
    # Region points are in the grasp frame: inside the closing box.
    assert np.all(np.abs(regions.points[..., 1]) <= 0.04 + 1e-6)
    np.testing.assert_allclose(grasps.poses[:, 3], [[0, 0, 0, 1]] * 200)
    for group in ("object", "gripper", "grasps", "grasps/closing_region",
                  "scores/force_closure", "scores/asymmetry"):  # fmt: skip
        with h5py.File(out) as f:
            assert f[group].attrs["code_version"] and "config" in f[group].attrs


def test_write_then_read_returns_the_same_arrays(box_file, tmp_path, rng):
    from grasptune.geometry.closing_region import ClosingRegions
    from grasptune.gripper import load_gripper
    from grasptune.io.dataset import GenerationRecord, write_generation
    from grasptune.io.mesh import load_object
    from grasptune.types import Grasps

    n = 17
    from scipy.spatial.transform import Rotation

    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, :3, :3] = Rotation.random(n, random_state=1).as_matrix()  # rigid, as the readers ask
    poses[:, :3, 3] = rng.normal(size=(n, 3))
    grasps = Grasps(
        poses=poses,
        widths=rng.random(n),
        contacts=rng.normal(size=(n, 2, 3)),
        normals=rng.normal(size=(n, 2, 3)),
        min_friction=rng.random(n) * 2,
        visit=rng.integers(0, 10**9, n),
    )  # fmt: skip
    regions = ClosingRegions(
        points=rng.normal(size=(n, 9, 3)).astype(np.float32),
        counts=rng.integers(0, 100, n),
        finger_travel=rng.random((n, 2)),
        asymmetry_weight=rng.random(n),
    )
    record = GenerationRecord("orientation", 3, {"method": "orientation"}, {"kept": n}, {}, 0.0)
    out = tmp_path / "rt.h5"
    write_generation(out, load_object(box_file), load_gripper("franka"), grasps, regions, record)
    got, got_regions = read_grasps(out)
    for name in ("poses", "widths", "contacts", "normals", "min_friction", "visit"):
        np.testing.assert_array_equal(getattr(got, name), getattr(grasps, name))
    for name in ClosingRegions._fields:
        np.testing.assert_array_equal(getattr(got_regions, name), getattr(regions, name))


def test_same_seed_same_file_contents(box_file, tmp_path, capsys):
    paths = [tmp_path / f"{i}.h5" for i in range(3)]
    for path, seed in zip(paths, (4, 4, 5)):
        args = ["generate", box_file, "--num-grasps", 150, "--seed", seed, "--out", path]
        assert run_cli(args, capsys)[0] == 0
    a, ra = read_grasps(paths[0])
    b, rb = read_grasps(paths[1])
    c, _ = read_grasps(paths[2])
    np.testing.assert_array_equal(a.poses, b.poses)
    np.testing.assert_array_equal(ra.points, rb.points)
    assert not np.array_equal(a.poses, c.poses)


def _bad_inputs(tmp_path):
    (tmp_path / "text.obj").write_text("this is not a mesh\n")
    (tmp_path / "nan.obj").write_text(
        "v 0 0 0\nv nan 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 3 4\nf 1 2 4\nf 2 3 4\n"
    )
    (tmp_path / "flat.obj").write_text("v 0 0 0\nv .1 0 0\nv 0 .1 0\nv .1 .1 0\nf 1 2 3\nf 2 4 3\n")
    trimesh.creation.icosphere(subdivisions=3, radius=0.15).export(tmp_path / "ball.obj")
    (tmp_path / "hand.yaml").write_text(yaml.safe_dump({"name": "hand", "max_opening": -1}))
    box = tmp_path / "box.obj"
    trimesh.creation.box(extents=(0.04, 0.06, 0.1)).export(box)
    return {
        "missing": ([tmp_path / "missing.obj"], "not found"),
        "not a mesh": ([tmp_path / "text.obj"], "no triangles"),
        "nan": ([tmp_path / "nan.obj"], "NaN"),
        "flat": ([tmp_path / "flat.obj"], "zero volume"),
        "too big to span": ([tmp_path / "ball.obj"], "no grasp of gripper 'franka'"),
        "bad gripper": ([box, "--gripper", tmp_path / "hand.yaml"], "missing field"),
        "unknown gripper": ([box, "--gripper", "claw"], "unknown gripper 'claw'"),
        "bad method": ([box, "--method", "magic"], "unknown method"),
        "coarse spacing": ([box, "--spacing", 15], "too coarse"),
        "spacing in metres": ([box, "--spacing", 0.003], "between 0.5 and 20 mm"),
        "odd rolls": ([box, "--rolls", 3], "--rolls must be even"),
    }


@pytest.mark.parametrize(
    "case",
    ["missing", "not a mesh", "nan", "flat", "too big to span", "bad gripper", "unknown gripper",
     "bad method", "coarse spacing", "spacing in metres", "odd rolls"],
)  # fmt: skip
def test_bad_input_gives_one_line_and_no_file(tmp_path, capsys, case):
    args, message = _bad_inputs(tmp_path)[case]
    out = tmp_path / "out.h5"
    code, _, err = run_cli(["generate", *args, "--out", out, "--num-grasps", 50], capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("grasptune: error:"), err
    assert message in lines[0]
    assert not out.exists()
    assert not list(tmp_path.glob(".out.h5.*"))


def test_existing_output_is_kept_unless_overwrite(box_file, tmp_path, capsys):
    out = tmp_path / "box.h5"
    args = ["generate", box_file, "--num-grasps", 50, "--out", out]
    assert run_cli(args, capsys)[0] == 0
    before = out.read_bytes()
    code, _, err = run_cli(args, capsys)
    assert code == 2 and "pass --overwrite" in err and out.read_bytes() == before
    assert run_cli([*args, "--overwrite", "--seed", 3], capsys)[0] == 0
    assert out.read_bytes() != before
    code, _, err = run_cli(["generate", box_file, "--out", tmp_path], capsys)
    assert code == 2 and "is a directory" in err


def test_console_script_prints_no_traceback(tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "grasptune", "generate", str(tmp_path / "none.obj"), "--out",
         str(tmp_path / "x.h5")],
        capture_output=True,
        text=True,
    )  # fmt: skip
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [
        f"grasptune: error: object file not found: {tmp_path / 'none.obj'}"
    ]


def test_a_schema_1_dataset_is_still_read_simulated_and_exported(tmp_path, capsys):
    """``tests/data/box_schema1.h5`` was written by grasptune before schema 2 (centre-line
    contacts, triangle normals, no contact attributes): it loads, reports its contact model,
    simulates and exports."""
    from grasptune.api import load_dataset
    from grasptune.io.dataset import SCHEMA1_CONTACTS, contact_model

    old = tmp_path / "old.h5"
    shutil.copyfile(REPO / "tests" / "data" / "box_schema1.h5", old)
    with h5py.File(old) as f:
        assert f.attrs["schema_version"] == 1 and "contact_model" not in f["grasps"].attrs
    data = load_dataset(old)
    assert len(data) == 24 and data.mass == pytest.approx(0.1)
    # The static labels by name, each one value per grasp (poses live in data.grasps).
    assert {"min_friction", "pointnetgpd", "asymmetry_weight", "finger_travel"} <= set(data.scores)
    assert "poses" not in data.scores
    assert all(len(v) == 24 for v in data.scores.values())
    assert contact_model(old) == SCHEMA1_CONTACTS
    info = json.loads(run_cli(["info", old, "--json"], capsys)[1])
    assert info["schema_version"] == 1 and info["contacts"]["contact_model"] == "centre-line"
    assert run_cli(["simulate", old, "--friction", "0.8"], capsys)[0] == 0
    assert len(load_dataset(old).simulations) == 2
    assert (
        run_cli(["export", old, "--format", "acronym", "--out", tmp_path / "x.h5"], capsys)[0] == 0
    )
    with h5py.File(old, "r+") as f:  # a file without the volume the info table shows
        del f["object"].attrs["volume"]
    code, out, _ = run_cli(["info", old], capsys)
    assert code == 0 and "volume not recorded" in out


def test_info_rejects_non_datasets(tmp_path, capsys):
    (tmp_path / "x.h5").write_text("no")
    code, _, err = run_cli(["info", tmp_path / "x.h5"], capsys)
    assert code == 2 and "not an HDF5 file" in err
    with h5py.File(tmp_path / "part.h5", "w") as f:
        f.attrs["schema_version"] = 1
        f.create_group("grasps")
    code, _, err = run_cli(["info", tmp_path / "part.h5"], capsys)
    assert code == 2 and "incomplete grasptune dataset: missing object/mesh/vertices" in err
    code, _, err = run_cli(["info", tmp_path], capsys)
    assert code == 2 and "is a folder" in err


def test_dataset_files_get_the_usual_permissions(box_file, tmp_path, capsys):
    out = tmp_path / "p.h5"
    assert run_cli(["generate", box_file, "--num-grasps", 20, "--out", out], capsys)[0] == 0
    umask = os.umask(0)
    os.umask(umask)
    assert out.stat().st_mode & 0o777 == 0o666 & ~umask


def test_a_rewritten_file_keeps_its_link_and_its_permissions(tmp_path):
    """A dataset reached through a symbolic link is replaced where it lies (the link stays a
    link), and a rewrite (simulate adds its group so) keeps the file's own permissions."""
    from grasptune.io.dataset import atomic_path

    real = tmp_path / "shared" / "data.h5"
    real.parent.mkdir()
    real.write_bytes(b"old")
    real.chmod(0o640)
    link = tmp_path / "data.h5"
    link.symlink_to(real)
    with atomic_path(link) as tmp:
        tmp.write_bytes(b"new")
    assert link.is_symlink() and link.resolve() == real
    assert real.read_bytes() == b"new" and real.stat().st_mode & 0o777 == 0o640
    assert sorted(p.name for p in real.parent.iterdir()) == ["data.h5"]  # no temporary left


def test_interrupt_during_the_write_leaves_no_file(box_file, tmp_path, capsys, monkeypatch):
    import grasptune.io.dataset as dataset

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    # sweep_labels runs half-way through writing the HDF5 file.
    monkeypatch.setattr(dataset, "sweep_labels", interrupted)
    out = tmp_path / "i.h5"
    code, _, err = run_cli(["generate", box_file, "--num-grasps", 50, "--out", out], capsys)
    assert code == 130 and "interrupted" in err
    assert list(tmp_path.iterdir()) == [box_file]  # neither the dataset nor a temporary file


def test_an_interrupt_before_the_command_s_own_handling_is_one_line(box_file, tmp_path, capsys,
                                                                    monkeypatch):  # fmt: skip
    import grasptune.kernels as kernels

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    # the command's first call, before its progress bar: Typer's own exit 130, silent
    monkeypatch.setattr(kernels, "sleep_between_kernels", interrupted)
    code, _, err = run_cli(["generate", box_file, "--out", tmp_path / "i.h5"], capsys)
    assert code == 130 and err.strip().splitlines() == ["grasptune: interrupted"]


def test_an_error_an_interrupt_caused_is_reported_as_the_interrupt(box_file, capsys, monkeypatch):
    import grasptune.interrupts as interrupts
    import grasptune.kernels as kernels

    def broken_import(*args, **kwargs):  # Ctrl-C inside a C extension's initialisation
        raise ImportError("initialization failed")

    monkeypatch.setattr(kernels, "sleep_between_kernels", broken_import)
    monkeypatch.setattr(interrupts, "_received", [2])  # what the SIGINT handler records
    code, _, err = run_cli(["generate", box_file, "--out", "x.h5"], capsys)
    assert code == 130 and err.strip().splitlines() == ["grasptune: interrupted"]


def test_max_friction_option_and_the_reconstruction_sidecar(tmp_path, capsys):
    mesh = tmp_path / "can.obj"
    trimesh.creation.cylinder(radius=0.03, height=0.1, sections=48).export(mesh)
    base = ["generate", str(mesh), "--num-grasps", "300", "--seed", "1"]
    assert main([*base, "--out", str(tmp_path / "a.h5"), "--max-friction", "0.5"]) == 0
    grasps, _ = read_grasps(tmp_path / "a.h5")
    assert grasps.min_friction.max() <= 0.5 + 1e-9
    # A reconstruction's sidecar sets the limit when the option is not given ...
    (tmp_path / "can.reconstruction.json").write_text(
        json.dumps({"grasp_generation": {"max_friction": 1.0}})
    )
    capsys.readouterr()
    assert main([*base, "--out", str(tmp_path / "b.h5")]) == 0
    assert "max friction 1 from the reconstruction's sidecar" in capsys.readouterr().err
    grasps, _ = read_grasps(tmp_path / "b.h5")
    assert grasps.min_friction.max() <= 1.0 + 1e-9 and grasps.min_friction.max() > 0.5
    # ... the option overrides it, and a broken sidecar or a bad value is a clear error.
    assert main([*base, "--out", str(tmp_path / "c.h5"), "--max-friction", "2"]) == 0
    assert read_grasps(tmp_path / "c.h5")[0].min_friction.max() > 1.0
    (tmp_path / "can.reconstruction.json").write_text("{not json")
    capsys.readouterr()
    assert main([*base, "--out", str(tmp_path / "d.h5")]) == 2
    assert "grasp_generation.max_friction" in capsys.readouterr().err
    assert main([*base, "--out", str(tmp_path / "e.h5"), "--max-friction", "3"]) == 2
    assert "--max-friction (max_friction) must be between" in capsys.readouterr().err
    assert not (tmp_path / "d.h5").exists() and not (tmp_path / "e.h5").exists()


@pytest.mark.parametrize(
    "args, words",
    [
        (["generate", "x.obj", "--out", "x.h5", "--num-grasps", "abc"], ("'--num-grasps'",)),
        (["generate", "x.obj", "--bogus"], ("No such option: --bogus",)),
        (["generate"], ("Missing argument",)),
        (["nosuch"], ("No such command 'nosuch'", "grasptune --help")),
        (["export", "x.h5", "--out", "y.h5", "--base-offset", "abc"], ("'--base-offset'",)),
    ],
)
def test_command_line_mistakes_are_one_error_line(args, words, capsys):
    code, out, err = run_cli(args, capsys)
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("grasptune: error: ")
    assert all(word in lines[0] for word in words)
    if args[0] != "nosuch":
        assert f"(see grasptune {args[0]} --help)" in lines[0]
