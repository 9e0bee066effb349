"""Fault injection: every bad input, damaged file or competing writer ends in one line, early.

Each case asserts what a user sees (exit status 2, one ``grasptune: error:`` line on stderr, no
traceback), that no output was written or replaced, and, where the check can come first, that
no work ran before it (the work is replaced by a function that fails the test when called).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch
import trimesh

from conftest import REPO
from grasptune.cli import main
from grasptune.errors import GrasptuneError

BASE_MODEL = REPO / "src" / "grasptune" / "models" / "base.pt"


def run_cli(args, capsys) -> tuple[int, str, str]:
    code = main([str(a) for a in args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def assert_refused(code: int, err: str, *words: str) -> str:
    """Exit status 2 and one error line (naming ``words``) on stderr, no traceback."""
    lines = [line for line in err.strip().splitlines() if line.strip()]
    assert code == 2, err
    assert len(lines) == 1, err
    assert lines[0].startswith("grasptune: error: "), err
    assert "Traceback" not in err
    for word in words:
        assert word in lines[0], lines[0]
    return lines[0]


def forbid(monkeypatch, target: str, name: str) -> None:
    """Replace ``target.name`` by a function that fails the test: work that must not start."""

    def called(*args, **kwargs):
        raise AssertionError(f"{target}.{name} ran before the check")

    monkeypatch.setattr(f"{target}.{name}", called)


def listing(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` and its bytes (what must not change)."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


@pytest.fixture(scope="module")
def small(tmp_path_factory) -> dict[str, Path]:
    """A box mesh and a 60-grasp dataset of it, written once for the module (read-only use)."""
    from grasptune.pipeline import GenerateConfig, generate

    folder = tmp_path_factory.mktemp("small")
    mesh = folder / "box.obj"
    trimesh.creation.box(extents=(0.04, 0.06, 0.10)).export(mesh)
    dataset = folder / "box.h5"
    generate(mesh, dataset, GenerateConfig(num_grasps=60, region_points=64))
    return {"mesh": mesh, "dataset": dataset, "folder": folder}


@pytest.fixture()
def work(small, tmp_path) -> dict[str, Path]:
    """A private copy of the small mesh and dataset in ``tmp_path`` (free to damage)."""
    mesh = tmp_path / "box.obj"
    dataset = tmp_path / "box.h5"
    mesh.write_bytes(small["mesh"].read_bytes())
    dataset.write_bytes(small["dataset"].read_bytes())
    return {"mesh": mesh, "dataset": dataset}


# --- 1. model files never run code ------------------------------------------------------------


class _Payload:
    """Unpickling this writes ``marker``: what a crafted model file could do."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return (exec, (f"open({str(self.marker)!r}, 'w').write('ran')",))


def _crafted_model(path: Path, marker: Path) -> Path:
    payload = torch.load(BASE_MODEL, map_location="cpu", weights_only=False)
    payload["meta"]["note"] = _Payload(marker)
    torch.save(payload, path)
    return path


def test_a_crafted_model_file_runs_nothing_in_evaluate(small, tmp_path, capsys, monkeypatch):
    marker = tmp_path / "ran.txt"
    model = _crafted_model(tmp_path / "evil.pt", marker)
    forbid(monkeypatch, "grasptune.evaluation.trials", "evaluate_objects")
    code, _, err = run_cli(["evaluate", small["mesh"], "--model", model, "--trials", 1], capsys)
    assert_refused(code, err, "evil.pt", "not a grasptune model file")
    assert not marker.exists()


def test_evaluate_refuses_a_gripper_the_model_was_not_trained_for(small, capsys, monkeypatch):
    forbid(monkeypatch, "grasptune.evaluation.trials", "evaluate_objects")
    args = ["evaluate", small["mesh"], "--gripper", "robotiq_2f85", "--trials", 1]
    code, _, err = run_cli(args, capsys)
    assert_refused(code, err, "trained for gripper 'franka', not 'robotiq_2f85'")


def test_a_crafted_base_model_runs_nothing_in_finetune(small, tmp_path, capsys, monkeypatch):
    marker = tmp_path / "ran.txt"
    model = _crafted_model(tmp_path / "evil.pt", marker)
    forbid(monkeypatch, "grasptune.learn.stages", "_load_all")
    out = tmp_path / "tuned.pt"
    args = ["finetune", small["dataset"], "--out", out, "--base", model, "--scene-views", 0]
    code, _, err = run_cli(args, capsys)
    assert_refused(code, err, "evil.pt")
    assert not marker.exists() and not out.exists()


def test_a_crafted_training_checkpoint_is_ignored_unread(tmp_path):
    from grasptune.learn.train import _read_checkpoint

    marker = tmp_path / "ran.txt"
    checkpoint = tmp_path / ".m.pt.partial.pt"
    torch.save({"key": "k", "model": _Payload(marker)}, checkpoint)
    assert _read_checkpoint(checkpoint) is None
    assert not marker.exists()


def test_model_files_of_older_code_load_or_are_refused_in_one_line(tmp_path, capsys):
    from grasptune.learn.model import load_model

    payload = torch.load(BASE_MODEL, map_location="cpu", weights_only=False)
    # As older grasptune wrote it: torch's version as a TorchVersion object, not a str.
    payload["meta"]["versions"]["torch"] = torch.__version__
    old = tmp_path / "old.pt"
    torch.save(payload, old)
    loaded = load_model(old)
    expected = load_model(BASE_MODEL)
    for name, tensor in expected.model.state_dict().items():
        assert torch.equal(loaded.model.state_dict()[name], tensor)
    # A layout this grasptune does not know, and bytes that are no model at all.
    torch.save({**payload, "format": 0}, tmp_path / "format0.pt")
    (tmp_path / "junk.pt").write_bytes(os.urandom(4096))
    small_mesh = tmp_path / "cube.obj"
    trimesh.creation.box(extents=(0.05, 0.05, 0.05)).export(small_mesh)
    for name in ("format0.pt", "junk.pt"):
        args = ["evaluate", small_mesh, "--model", tmp_path / name, "--trials", 1]
        code, _, err = run_cli(args, capsys)
        assert_refused(code, err, name, "not a grasptune model file")


def test_the_shipped_model_holds_only_plain_metadata():
    from grasptune.learn.model import safe_load

    payload = safe_load(BASE_MODEL)  # weights_only: refuses anything but weights and values
    assert type(payload["meta"]["versions"]["torch"]) is str


def test_no_model_with_non_finite_weights_is_written(tmp_path):
    from grasptune.learn.model import ModelConfig, build_model, save_model

    model = build_model(ModelConfig())
    with torch.no_grad():
        model.head[0].weight[0, 0] = float("nan")
    out = tmp_path / "nan.pt"
    with pytest.raises(GrasptuneError, match="non-finite"):
        save_model(out, model, {})
    assert list(tmp_path.iterdir()) == []


def test_a_nan_loss_stops_training_with_one_line(tmp_path):
    from grasptune.learn.data import GraspExamples
    from grasptune.learn.model import ModelConfig, build_model
    from grasptune.learn.train import TrainConfig, fit

    rng = np.random.default_rng(0)
    n = 64
    points = rng.normal(0, 0.01, (n, 32, 3)).astype(np.float32)
    points[5] = np.nan
    examples = GraspExamples(
        points,
        np.zeros((n, 3), np.float32),
        rng.integers(0, 3, n),
        np.zeros(n, np.int64),
        ["x"],
    )
    model = build_model(ModelConfig(num_points=32))
    config = TrainConfig(epochs=1, batch_size=n, train_points=16)
    out = tmp_path / "m.pt"
    with pytest.raises(GrasptuneError, match="diverged"):
        fit(model, examples, {}, config, out=out, key="k")
    assert list(tmp_path.iterdir()) == []


# --- 6. the gripper's force limit is the simulation's ------------------------------------------


def test_the_protocol_takes_the_gripper_force_limit_and_names_it(franka):
    from dataclasses import replace

    from grasptune.sim.decompose import decompose
    from grasptune.sim.protocol import SimProtocol
    from grasptune.sim.runner import result_name
    from grasptune.sim.scene import build_scene, object_inertia

    strong = replace(franka, name="strong", force_limit=40.0)
    box = trimesh.creation.box(extents=(0.04, 0.04, 0.04))
    parts, inertia = decompose(box), object_inertia(box, mass=0.1)
    for gripper, force in ((franka, 25.0), (strong, 40.0)):
        scene = build_scene(parts, inertia, gripper, SimProtocol())
        assert scene.protocol.force_limit == force
        assert float(scene.model.actuator_forcerange[0, 1]) == pytest.approx(force)
        resolved = SimProtocol().for_gripper(gripper)
        assert result_name(resolved, None, 500.0) == f"lift_turn_{force:g}N"
    # An explicit cap wins over the gripper's, and names the group.
    assert SimProtocol(force_limit=30.0).for_gripper(strong).group_name == "lift_turn_30N"


def test_simulate_uses_a_yaml_gripper_force_limit(small, tmp_path, capsys, franka):
    import yaml

    from grasptune.io.dataset import read_sim

    spec = {**franka.to_dict(), "name": "strong", "force_limit": 40.0}
    (tmp_path / "strong.yaml").write_text(yaml.safe_dump(spec))
    out = tmp_path / "strong.h5"
    args = ["generate", small["mesh"], "--gripper", tmp_path / "strong.yaml", "--out", out]
    assert run_cli([*args, "--num-grasps", 20, "--region-points", 64], capsys)[0] == 0
    code, _, err = run_cli(["simulate", out, "--limit", 2, "--workers", 1], capsys)
    assert code == 0, err
    sim = read_sim(out)
    assert sim["name"] == "lift_turn_40N"
    assert sim["attrs"]["protocol"]["force_limit"] == 40.0


# --- 5. resume keys follow the code ----------------------------------------------------------


def test_resume_and_checkpoint_keys_change_with_the_package_sources(small, tmp_path, monkeypatch):
    import grasptune.io.hashing as hashing
    from grasptune.learn.stages import _versions
    from grasptune.workflow.layout import RunLayout
    from grasptune.workflow.stages import (
        RunConfig,
        RunContext,
        SilentHooks,
        _generation_key,
    )
    from grasptune.workflow.state import RunState

    layout = RunLayout(tmp_path, "box")
    ctx = RunContext(
        layout, RunConfig(), RunState(layout.state), SilentHooks(), small["mesh"], False
    )
    assert hashing.source_sha256() is hashing.source_sha256()  # computed once per process
    keys = [_generation_key(ctx, "orientation"), _versions()["grasptune"]]
    monkeypatch.setattr(hashing, "source_sha256", lambda: "0" * 64)  # other sources
    changed = [_generation_key(ctx, "orientation"), _versions()["grasptune"]]
    assert all(a != b for a, b in zip(keys, changed))
    assert changed[1].endswith("+000000000000")


# --- 3. damaged datasets -----------------------------------------------------------------------


def _flip(dataset: Path, member: str) -> bytes:
    """Flip bytes in the middle of ``member``'s first chunk; returns the damaged file's bytes."""
    with h5py.File(dataset, "r") as f:
        info = f[member].id.get_chunk_info(0)
    data = bytearray(dataset.read_bytes())
    middle = info.byte_offset + info.size // 2
    for i in range(middle, middle + 8):
        data[i] ^= 0x5A
    dataset.write_bytes(bytes(data))
    return bytes(data)


def test_every_array_is_written_with_a_checksum(small):
    with h5py.File(small["dataset"], "r") as f:
        arrays = []
        f.visititems(lambda n, d: arrays.append(d) if isinstance(d, h5py.Dataset) else None)
        assert arrays and all(d.fletcher32 for d in arrays), [d.name for d in arrays]


@pytest.mark.parametrize("member", ["grasps/closing_region/points", "grasps/poses"])
def test_a_damaged_dataset_is_refused_by_every_reader(work, tmp_path, capsys, monkeypatch, member):
    dataset = work["dataset"]
    damaged = _flip(dataset, member)
    forbid(monkeypatch, "grasptune.sim.decompose", "decompose")
    forbid(monkeypatch, "grasptune.learn.stages", "_load_all")
    out = tmp_path / "out"
    for args in (
        ["info", dataset],
        ["info", dataset, "--json"],
        ["simulate", dataset, "--limit", 2],
        ["export", dataset, "--format", "graspnet", "--out", out / "g.npy"],
        ["train", dataset, "--out", out / "m.pt", "--scene-views", 0, "--epochs", 1],
    ):
        code, text, err = run_cli(args, capsys)
        assert_refused(code, err, str(dataset), "damaged")
        assert text == ""
        assert dataset.read_bytes() == damaged  # not replaced
    assert not out.exists()


def test_non_finite_arrays_are_refused_even_without_checksums(work, tmp_path, capsys):
    dataset = work["dataset"]
    with h5py.File(dataset, "a") as f:  # h5py recomputes the checksum: only the value is wrong
        poses = f["grasps/poses"][()]
        poses[3, 0, 3] = np.nan
        f["grasps/poses"][...] = poses
    before = dataset.read_bytes()
    out = tmp_path / "m.pt"
    for args in (
        ["info", dataset],
        ["simulate", dataset, "--limit", 2],
        ["train", dataset, "--out", out, "--scene-views", 0, "--epochs", 1],
        ["export", dataset, "--format", "acronym", "--out", tmp_path / "a.h5"],
    ):
        code, _, err = run_cli(args, capsys)
        assert_refused(code, err, "grasps/poses", "NaN")
    assert dataset.read_bytes() == before and not out.exists()
    assert not (tmp_path / "a.h5").exists()


def test_left_handed_pose_frames_are_refused_by_every_reader(work, capsys):
    dataset = work["dataset"]
    with h5py.File(dataset, "a") as f:  # the closing axis negated: a mirrored frame
        poses = f["grasps/poses"][()]
        poses[:, :3, 1] *= -1
        f["grasps/poses"][...] = poses
    for args in (["info", dataset], ["simulate", dataset, "--limit", 2]):
        code, _, err = run_cli(args, capsys)
        assert_refused(code, err, "not rigid right-handed frames")


# --- 4. one writer per output ------------------------------------------------------------------

_HOLDER = """
import sys, time
from grasptune.locking import exclusive
with exclusive(sys.argv[1], "grasptune test-holder"):
    print("held", flush=True)
    time.sleep(120)
"""


@pytest.fixture()
def held(tmp_path, monkeypatch):
    """``held(path)``: another process takes the write lock of ``path`` and keeps it."""
    monkeypatch.setenv("GRASPTUNE_CACHE", str(tmp_path / "cache"))
    holders: list[subprocess.Popen] = []

    def hold(path: Path) -> subprocess.Popen:
        process = subprocess.Popen(
            [sys.executable, "-c", _HOLDER, str(path)], stdout=subprocess.PIPE, text=True
        )
        holders.append(process)
        assert process.stdout.readline().strip() == "held"
        return process

    yield hold
    for process in holders:
        process.kill()
        process.wait()


def test_a_second_generate_to_one_path_stops_naming_the_first(small, tmp_path, capsys, held):
    out = tmp_path / "box.h5"
    holder = held(out)
    code, _, err = run_cli(["generate", small["mesh"], "--out", out, "--num-grasps", 20], capsys)
    assert_refused(code, err, str(out), "being written by", "test-holder", str(holder.pid))
    assert not out.exists()


def test_a_second_run_into_one_folder_stops_before_any_stage(small, tmp_path, capsys, held):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "run.json").write_text('{"state_version": 1, "stages": {}, "files": {}}\n')
    before = listing(run_dir)
    holder = held(run_dir)
    code, _, err = run_cli(["run", small["mesh"], "--out", run_dir, "--num-grasps", 20], capsys)
    assert_refused(code, err, "being written by", str(holder.pid))
    assert listing(run_dir) == before


def test_simulate_of_a_dataset_being_written_stops(work, capsys, held, monkeypatch):
    dataset = work["dataset"]
    before = dataset.read_bytes()
    holder = held(dataset)
    forbid(monkeypatch, "grasptune.sim.decompose", "decompose")
    code, _, err = run_cli(["simulate", dataset, "--limit", 2], capsys)
    assert_refused(code, err, "being written by", str(holder.pid))
    assert dataset.read_bytes() == before


def test_the_lock_is_free_again_after_a_writer(small, tmp_path, capsys, monkeypatch):
    from grasptune.locking import exclusive, lock_path

    monkeypatch.setenv("GRASPTUNE_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "a.h5"
    args = ["generate", small["mesh"], "--out", out, "--num-grasps", 20, "--region-points", 64]
    assert run_cli(args, capsys)[0] == 0
    assert lock_path(out).parent == tmp_path / "cache" / "locks"
    with exclusive(out, "again"):  # released by the finished generate
        pass
    assert list(tmp_path.iterdir()) != [] and not any(
        p.suffix == ".lock" for p in tmp_path.iterdir()
    )


# --- 2. every input, output and option checked before any work ---------------------------------


def _unwritable(folder: Path, monkeypatch) -> None:
    """Make ``folder`` unwritable: by its permissions, and for a superuser (whom permissions do
    not stop) by the probe that stands for them."""
    import grasptune.io.paths as paths

    folder.chmod(0o555)
    if os.geteuid() == 0:
        real = paths.folder_writable
        denied = os.path.realpath(folder)
        monkeypatch.setattr(
            paths,
            "folder_writable",
            lambda f: os.path.realpath(f) != denied and real(f),
        )


def test_the_write_probe_tries_rather_than_infers(tmp_path):
    from grasptune.io.paths import folder_writable

    assert folder_writable(tmp_path) and list(tmp_path.iterdir()) == []  # probe file removed
    locked = tmp_path / "locked"
    locked.mkdir(mode=0o555)
    if os.geteuid() != 0:
        assert not folder_writable(locked)


def test_simulate_beside_a_read_only_dataset_fails_before_any_trial(
    small, tmp_path, capsys, monkeypatch
):
    folder = tmp_path / "ro"
    folder.mkdir()
    dataset = folder / "box.h5"
    dataset.write_bytes(small["dataset"].read_bytes())
    before = listing(folder)
    _unwritable(folder, monkeypatch)
    forbid(monkeypatch, "grasptune.io.dataset", "verify")
    forbid(monkeypatch, "grasptune.sim.decompose", "decompose")
    try:
        code, _, err = run_cli(["simulate", dataset, "--limit", 2], capsys)
    finally:
        folder.chmod(0o755)
    assert_refused(code, err, "not writable", str(folder))
    assert listing(folder) == before


@pytest.mark.parametrize("verb", ["evaluate", "train", "finetune"])
def test_an_unwritable_output_fails_before_any_work(verb, small, tmp_path, capsys, monkeypatch):
    folder = tmp_path / "ro"
    folder.mkdir()
    _unwritable(folder, monkeypatch)
    forbid(monkeypatch, "grasptune.evaluation.trials", "evaluate_objects")
    forbid(monkeypatch, "grasptune.learn.stages", "_load_all")
    if verb == "evaluate":
        args = ["evaluate", small["mesh"], "--trials", 1, "--out", folder / "e.json"]
    else:
        args = [verb, small["dataset"], "--out", folder / "sub" / "m.pt", "--scene-views", 0]
    try:
        code, _, err = run_cli(args, capsys)
    finally:
        folder.chmod(0o755)
    assert_refused(code, err, "cannot write", str(folder))
    assert list(folder.iterdir()) == []
    # An output under a file is refused the same way.
    (tmp_path / "file").write_text("x")
    at = args.index("--out") + 1
    args[at] = tmp_path / "file" / Path(args[at]).name
    assert_refused(*run_cli(args, capsys)[::2], "is a file")


@pytest.mark.parametrize(
    ("option", "words"),
    [
        (["--eval-object", "missing.obj"], ["--eval-object", "not found"]),
        (["--eval-object", "__file__"], ["--eval-object", "neither a mesh"]),
        (["--workers", "0"], ["--workers"]),
        (["--scene-views", "-1"], ["scene_views"]),
        (["--seed", "-1"], ["--seed"]),
        (["--base", "__bad_model__"], ["not a grasptune model file"]),
        (["--trials", str(10**9)], ["--trials"]),
        (["--mass", "0.2", "--density", "300"], ["not both"]),
        (["--ray", "127.0.0.1:__port__"], ["Ray", "127.0.0.1"]),
    ],
)
def test_run_checks_every_option_before_the_first_stage(
    option, words, small, tmp_path, capsys, monkeypatch
):
    import socket

    bad_model = tmp_path / "bad.pt"
    bad_model.write_bytes(b"not a model")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    option = [
        str(bad_model) if o == "__bad_model__" else o.replace("__port__", str(port)) for o in option
    ]
    option = [str(tmp_path / "bad.pt") if o == "__file__" else o for o in option]
    forbid(monkeypatch, "grasptune.pipeline", "generate")
    run_dir = tmp_path / "run"
    code, _, err = run_cli(["run", small["mesh"], "--out", run_dir, *option], capsys)
    assert_refused(code, err, *words)
    assert not run_dir.exists()


# --- 7. smaller ones -------------------------------------------------------------------------


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_dead_ray_address_fails_fast_with_one_line(work, capsys, monkeypatch):
    from grasptune.distributed import RAY_CONNECT_TIMEOUT

    dataset = work["dataset"]
    before = dataset.read_bytes()
    forbid(monkeypatch, "grasptune.sim.decompose", "decompose")
    started = time.perf_counter()
    code, _, err = run_cli(["simulate", dataset, "--ray", f"127.0.0.1:{_free_port()}"], capsys)
    assert time.perf_counter() - started < RAY_CONNECT_TIMEOUT + 10
    assert_refused(code, err, "cannot connect to a Ray cluster", "--ray local")
    assert dataset.read_bytes() == before


def test_ray_auto_with_a_stale_session_file_names_the_dead_address(
    work, tmp_path, capsys, monkeypatch
):
    port = _free_port()
    (tmp_path / "raytmp" / "ray").mkdir(parents=True)
    (tmp_path / "raytmp" / "ray" / "ray_current_cluster").write_text(f"127.0.0.1:{port}\n")
    monkeypatch.setenv("RAY_TMPDIR", str(tmp_path / "raytmp"))
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    # No Ray runs on this machine (a live one, which `auto` would join first, is another case).
    services = pytest.importorskip("ray._private.services")
    monkeypatch.setattr(services, "find_gcs_addresses", lambda: [])
    forbid(monkeypatch, "grasptune.sim.decompose", "decompose")
    code, _, err = run_cli(["simulate", work["dataset"], "--ray", "auto"], capsys)
    assert_refused(code, err, f":{port}", "Ray recorded", "--ray local")


def test_ray_local_starts_a_new_ray_whatever_a_stale_session_file_says(work, capsys, monkeypatch):
    import types

    import grasptune.distributed as runner

    calls: list[dict] = []

    def init(**kwargs):
        calls.append(kwargs)
        raise RuntimeError("stopped by the test")

    fake = types.SimpleNamespace(is_initialized=lambda: False, init=init)
    monkeypatch.setattr(runner, "require", lambda module, purpose: fake)
    code, _, err = run_cli(["simulate", work["dataset"], "--ray", "local", "--limit", 2], capsys)
    assert code == 2 and "stopped by the test" in err.strip().splitlines()[-1]
    assert calls and calls[0]["address"] == "local"  # not the address a session file records


@pytest.mark.parametrize("verb", ["evaluate", "train", "finetune"])
def test_a_negative_seed_is_one_line(verb, small, capsys, monkeypatch, tmp_path):
    forbid(monkeypatch, "grasptune.evaluation.trials", "evaluate_objects")
    forbid(monkeypatch, "grasptune.learn.stages", "_load_all")
    source = small["mesh"] if verb == "evaluate" else small["dataset"]
    args = [verb, source, "--seed", -1]
    if verb != "evaluate":
        args += ["--out", tmp_path / "m.pt"]
    assert_refused(*run_cli(args, capsys)[::2], "seed")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "options, match",
    [
        ({"num_grasps": 10.5}, r"--num-grasps \(num_grasps\) must be a whole number, got 10\.5"),
        ({"num_grasps": "abc"}, r"--num-grasps .* must be a whole number, got 'abc'"),
        ({"num_grasps": True}, r"must be a whole number, got True"),
        ({"seed": "x"}, r"--seed \(seed\) must be a whole number"),
        ({"max_friction": "a"}, r"--max-friction \(max_friction\) must be a number"),
        ({"spacing": 0.1}, r"--spacing \(spacing\) must be between 0\.5 and 20 mm, got 100 mm"),
        ({"num_rolls": 3}, r"--rolls must be even"),
        ({"progress": 5}, r"progress must be a function"),
    ],
)
def test_bad_python_arguments_are_one_clear_error(options, match):
    import grasptune

    box = trimesh.creation.box((0.05, 0.05, 0.05))
    with pytest.raises(GrasptuneError, match=match):
        grasptune.generate_grasps(box, **{"num_grasps": 5, **options})


def test_numpy_numbers_are_python_arguments_like_any_other():
    import grasptune

    box = trimesh.creation.box((0.05, 0.05, 0.05))
    plain = grasptune.generate_grasps(box, num_grasps=5, seed=3, num_directions=256, num_rolls=8)
    numpy = grasptune.generate_grasps(
        box, num_grasps=np.int64(5), seed=np.int32(3), num_directions=np.int64(256),
        num_rolls=np.int16(8), max_friction=np.float32(2.0),
    )  # fmt: skip
    np.testing.assert_array_equal(plain.grasps.poses, numpy.grasps.poses)
    with pytest.raises(GrasptuneError, match="load_dataset takes a file path, got None"):
        grasptune.load_dataset(None)


def test_a_binary_gripper_file_is_one_line(small, tmp_path, capsys):
    spec = tmp_path / "hand.yaml"
    spec.write_bytes(bytes(range(128, 256)) * 8)
    out = tmp_path / "x.h5"
    code, _, err = run_cli(["generate", small["mesh"], "--gripper", spec, "--out", out], capsys)
    assert_refused(code, err, str(spec), "not a text file")
    assert not out.exists()


def test_evaluate_refuses_an_absurd_trial_count_at_once(small, capsys, monkeypatch):
    forbid(monkeypatch, "grasptune.evaluation.trials", "evaluate_objects")
    forbid(monkeypatch, "grasptune.learn.model", "load_default_or")
    code, _, err = run_cli(["evaluate", small["mesh"], "--trials", 10**9], capsys)
    assert_refused(code, err, "--trials", "10,000")


def test_reconstruct_of_a_mesh_says_it_is_not_a_capture(small, tmp_path, capsys):
    out = tmp_path / "r.obj"
    code, _, err = run_cli(["reconstruct", small["mesh"], "--out", out], capsys)
    assert_refused(code, err, "not a capture folder", "capture.json")
    assert not out.exists()


def test_report_of_a_run_whose_dataset_was_deleted_is_one_line(tmp_path, capsys):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    summary = {
        "summary_version": 1,
        "object": "box",
        "stages": {"generate": {"wall_s": 1.0, "status": "ran"}},
        "files": {"dataset": "box.h5", "baseline": None, "report": "report.html"},
    }
    (run_dir / "summary.json").write_text(json.dumps(summary))
    code, _, err = run_cli(["report", run_dir], capsys)
    assert_refused(code, err, "box.h5", "missing", "generate")
    assert sorted(p.name for p in run_dir.iterdir()) == ["summary.json"]


def test_dependency_floors_are_installed_versions():
    import re
    import tomllib
    from importlib.metadata import PackageNotFoundError, version

    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    requirements = project["dependencies"] + [
        r for extra in project["optional-dependencies"].values() for r in extra
    ]

    def numbers(text: str) -> tuple[int, ...]:
        return tuple(int(n) for n in re.findall(r"\d+", text)[:3])

    for requirement in requirements:
        match = re.match(r"([A-Za-z0-9_.-]+)>=([\d.]+)", requirement)
        if match is None:
            continue
        name, floor = match.groups()
        try:
            installed = version(name)
        except PackageNotFoundError:
            continue
        assert numbers(installed) >= numbers(floor), (name, floor, installed)
    floors = dict(re.match(r"([A-Za-z0-9_.-]+)>=([\d.]+)", r).groups() for r in requirements
                  if re.match(r"([A-Za-z0-9_.-]+)>=", r))  # fmt: skip
    assert numbers(floors["mujoco"]) >= (4, 1)  # the trial scenes rely on MuJoCo 4's defaults


def test_report_to_an_unwritable_file_fails_before_rendering(tmp_path, capsys, monkeypatch):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "summary.json").write_text('{"summary_version": 1, "object": "box"}')
    folder = tmp_path / "ro"
    folder.mkdir()
    _unwritable(folder, monkeypatch)
    forbid(monkeypatch, "grasptune.report.html", "render_report")
    try:
        code, _, err = run_cli(["report", run_dir, "--out", folder / "r.html"], capsys)
    finally:
        folder.chmod(0o755)
    assert_refused(code, err, "cannot write", str(folder))
    assert list(folder.iterdir()) == []


def test_an_export_to_a_file_being_written_stops(small, tmp_path, capsys, held):
    out = tmp_path / "g.npy"
    holder = held(out)
    code, _, err = run_cli(
        ["export", small["dataset"], "--format", "graspnet", "--out", out], capsys
    )
    assert_refused(code, err, "being written by", str(holder.pid))
    assert not out.exists()


def test_overwrite_never_replaces_a_pipe_or_a_device(small, tmp_path, capsys):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    for out in (fifo, Path(os.devnull)):
        code, _, err = run_cli(["generate", small["mesh"], "--out", out, "--overwrite"], capsys)
        assert_refused(code, err, "not a regular file")
    assert fifo.is_fifo() and Path(os.devnull).is_char_device()
