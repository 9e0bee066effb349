"""The simulate stage on files: CLI, dataset group, resume after an interruption, Ray."""

from __future__ import annotations

import hashlib
import json

import h5py
import numpy as np
import pytest

from grasptune.cli import main
from grasptune.io.dataset import read_sim
from grasptune.sim.runner import SimulateConfig, simulate

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    import trimesh

    folder = tmp_path_factory.mktemp("sim")
    box = trimesh.creation.box(extents=(0.04, 0.06, 0.10))
    box.export(folder / "box.obj")
    out = folder / "box.h5"
    code = main(
        [
            "generate",
            str(folder / "box.obj"),
            "--out",
            str(out),
            "--num-grasps",
            "120",
            "--seed",
            "1",
        ]
    )
    assert code == 0
    return out


def copy_of(dataset, tmp_path):
    target = tmp_path / "copy.h5"
    target.write_bytes(dataset.read_bytes())
    return target


def group_bytes(path, name):
    """Hash of every array and attribute in a group (to show it is left untouched)."""
    digest = hashlib.sha256()
    with h5py.File(path, "r") as f:

        def visit(key, obj):
            digest.update(key.encode())
            if isinstance(obj, h5py.Dataset):
                digest.update(np.ascontiguousarray(obj[()]).tobytes())
            for k in sorted(obj.attrs):
                digest.update(repr(obj.attrs[k]).encode())

        f[name].visititems(visit)
    return digest.hexdigest()


def test_simulate_adds_a_group_and_info_reports_it(dataset, tmp_path, capsys):
    path = copy_of(dataset, tmp_path)
    before = {g: group_bytes(path, g) for g in ("object", "grasps", "scores/force_closure")}
    assert main(["simulate", str(path), "--workers", "2"]) == 0
    after = {g: group_bytes(path, g) for g in before}
    assert before == after, "simulate must not rewrite earlier groups"
    capsys.readouterr()
    assert main(["info", str(path), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    sim = info["sim"]
    assert sim["protocol"] == "lift_turn_25N"
    assert sim["trials"] == 120
    assert 0.0 <= sim["held_rate"] <= 1.0
    assert sim["wall_s"] > 0
    result = read_sim(path)
    # Coulomb at the simulated mu = 1: grasps that need little friction hold, grasps that need
    # more than the pads have are squeezed out.
    with h5py.File(path, "r") as f:
        mu = f["scores/force_closure/min_friction"][()]
    assert result["held"][mu <= 0.5].mean() >= 0.6
    assert result["held"][mu >= 1.2].mean() <= 0.2
    assert set(result) >= {"held", "failure", "close_shift", "slip", "score"}
    assert np.all(result["score"][~result["held"]] == 0)
    assert result["attrs"]["mass"] == pytest.approx(500 * 0.04 * 0.06 * 0.10)


def test_second_run_is_refused_without_overwrite(dataset, tmp_path, capsys):
    path = copy_of(dataset, tmp_path)
    assert main(["simulate", str(path), "--limit", "8"]) == 0
    capsys.readouterr()
    assert main(["simulate", str(path), "--limit", "8"]) == 2
    assert "already holds simulation results" in capsys.readouterr().err
    assert main(["simulate", str(path), "--limit", "8", "--overwrite"]) == 0


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--force-limit", "0"], "force_limit"),
        (["--mass", "-2"], "mass"),
        (["--workers", "0"], "--workers"),
        (["--max-slip", "-1"], "--max-slip must be a positive number of mm, got -1"),
    ],
)
def test_bad_options_give_clear_errors(dataset, tmp_path, capsys, args, message):
    path = copy_of(dataset, tmp_path)
    assert main(["simulate", str(path), *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("grasptune: error:") and message in err


def test_not_a_dataset_is_a_clear_error(tmp_path, capsys):
    bad = tmp_path / "x.h5"
    bad.write_text("nope")
    assert main(["simulate", str(bad)]) == 2
    assert "not an HDF5" in capsys.readouterr().err


def test_interrupted_run_resumes_where_it_stopped(dataset, tmp_path):
    config = SimulateConfig(chunk_trials=40, workers=1)
    reference = copy_of(dataset, tmp_path)
    simulate(reference, config)
    expected = read_sim(reference)

    path = tmp_path / "resumed.h5"
    path.write_bytes(dataset.read_bytes())

    def interrupt(done, total):
        if done > 40:  # during the second chunk, after the first was saved
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        simulate(path, config, interrupt)
    with h5py.File(path, "r") as f:
        assert "scores/sim" not in f, "an interrupted run must not write a partial group"
    result = simulate(path, config)
    assert result.resumed == 40
    got = read_sim(path)
    for key in ("failure", "close_shift", "slip", "score"):
        np.testing.assert_array_equal(got[key], expected[key])
    assert not list(tmp_path.glob(".resumed.h5.*partial*")), "the checkpoint is removed at the end"


def test_an_interrupted_quick_look_keeps_the_whole_runs_checkpoint(dataset, tmp_path):
    """A --limit run has a checkpoint of its own: the whole run's finished chunks survive it."""
    path = tmp_path / "looked.h5"
    path.write_bytes(dataset.read_bytes())

    def interrupt(done, total):
        if done > 40:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        simulate(path, SimulateConfig(chunk_trials=40, workers=1), interrupt)
    with pytest.raises(KeyboardInterrupt):
        simulate(path, SimulateConfig(chunk_trials=40, workers=1, limit=81), interrupt)
    assert len(list(tmp_path.glob(".looked.h5.*partial.npz"))) == 2
    result = simulate(path, SimulateConfig(chunk_trials=40, workers=1))
    assert result.resumed == 40


@pytest.mark.slow
def test_ray_local_cluster_gives_the_same_outcomes(dataset, tmp_path):
    pytest.importorskip("ray")
    local = copy_of(dataset, tmp_path)
    simulate(local, SimulateConfig(chunk_trials=30, workers=1, limit=60))
    on_ray = tmp_path / "ray.h5"
    on_ray.write_bytes(dataset.read_bytes())
    result = simulate(on_ray, SimulateConfig(chunk_trials=30, workers=2, limit=60, ray="local"))
    assert len(result.outcomes) == 60
    a, b = read_sim(local), read_sim(on_ray)
    np.testing.assert_array_equal(a["failure"], b["failure"])
    np.testing.assert_array_equal(a["slip"], b["slip"])
    assert b["attrs"]["engine"]["name"] == "ray"


def test_limit_mass_and_friction_runs_are_kept_apart(dataset, tmp_path, capsys):
    path = copy_of(dataset, tmp_path)
    assert main(["simulate", str(path), "--limit", "10"]) == 0
    assert "(500 kg/m^3, the default density)" in capsys.readouterr().err
    assert main(["simulate", str(path), "--limit", "10", "--mass", "0.05"]) == 0
    assert "object: 50 g (" in capsys.readouterr().err  # the summary says what was simulated
    assert main(["simulate", str(path), "--limit", "10", "--friction", "0.5"]) == 0
    assert main(["info", str(path)]) == 0
    assert " at 50 g: " in capsys.readouterr().out
    assert main(["info", str(path), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert len(info["sims"]) == 3, "different settings must land in different groups"
    for sim in info["sims"].values():
        assert sim["trials"] == 10 and sim["grasps"] == 120
        assert sim["held_rate"] == sim["held"] / 10
    assert main(["simulate", str(path), "--mass", "1", "--density", "500"]) == 2
    assert "not both" in capsys.readouterr().err


def test_simulating_an_open_mesh_says_its_mass_is_not_a_solid_s(tmp_path, capsys):
    """A can scanned without its lid (a hole the loader cannot close): an open surface's
    volume, centre of mass and inertia depend on where the origin lies, so the simulation says
    so rather than trusting them in silence."""
    import trimesh

    can = trimesh.creation.cylinder(radius=0.03, height=0.1, sections=32)
    lid = np.flatnonzero(can.triangles_center[:, 2] > 0.049)
    trimesh.Trimesh(can.vertices, np.delete(can.faces, lid, axis=0), process=False).export(
        tmp_path / "open.obj"
    )
    out = tmp_path / "open.h5"
    assert (
        main(["generate", str(tmp_path / "open.obj"), "--num-grasps", "20", "--out", str(out)]) == 0
    )
    capsys.readouterr()
    assert main(["simulate", str(out), "--limit", "4", "--workers", "1"]) == 0
    assert "note: the mesh is not closed" in capsys.readouterr().err
