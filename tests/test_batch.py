"""``grasptune batch``: objects from folders, globs and lists with masses; each object's datasets
written once by the driver with a resumable manifest; a failed object recorded while the rest go
on; the same datasets locally and as Ray tasks, on a two-node cluster whose worker dies mid-task
included."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh

from grasptune.batch.objects import batch_objects, expand_sources, read_masses, unmatched_masses
from grasptune.batch.runner import MANIFEST, SUMMARY, BatchConfig, run_batch
from grasptune.cli import main
from grasptune.errors import GrasptuneError
from grasptune.pipeline import GenerateConfig
from grasptune.sim.runner import SimulateConfig


@pytest.fixture()
def objects_dir(tmp_path) -> Path:
    folder = tmp_path / "objects"
    folder.mkdir()
    trimesh.creation.box((0.05, 0.06, 0.08)).export(folder / "box.obj")
    trimesh.creation.cylinder(radius=0.03, height=0.1, sections=32).export(folder / "can.stl")
    (folder / "notes.md").write_text("not a mesh")
    return folder


def small_config(**changes) -> BatchConfig:
    settings = {
        "generate": GenerateConfig(num_grasps=60, num_directions=512, num_rolls=16),
        "simulate": SimulateConfig(workers=1),
        "workers": 1,
    }
    return BatchConfig(**{**settings, **changes})


def test_sources_expand_folders_globs_and_lists(objects_dir, tmp_path):
    assert [p.name for p in expand_sources([objects_dir])] == ["box.obj", "can.stl"]
    assert [p.name for p in expand_sources([str(objects_dir / "*.stl")])] == ["can.stl"]
    listing = tmp_path / "objects.txt"
    listing.write_text("# two objects\nobjects/can.stl\n\nobjects/box.obj  # the box\n")
    assert [p.name for p in expand_sources([listing])] == ["can.stl", "box.obj"]
    with pytest.raises(GrasptuneError, match="matches no mesh"):
        expand_sources([str(tmp_path / "*.ply")])
    with pytest.raises(GrasptuneError, match="not a mesh file"):
        expand_sources([objects_dir / "notes.md"])
    with pytest.raises(GrasptuneError, match="not found"):
        expand_sources([tmp_path / "missing"])
    listing.write_text("objects/gone.obj\n")
    with pytest.raises(GrasptuneError, match="line 1"):
        expand_sources([listing])
    listing.write_text("objects\n")  # a folder, as on the command line
    assert [p.name for p in expand_sources([listing])] == ["box.obj", "can.stl"]


def test_files_sharing_a_stem_are_named_by_the_folders_that_differ(objects_dir, tmp_path):
    other = tmp_path / "other"
    other.mkdir()
    trimesh.creation.box((0.04, 0.04, 0.04)).export(other / "box.ply")
    names = [o.name for o in batch_objects([objects_dir, other])]
    assert names == ["objects-box", "can", "other-box"]
    # YCB's layout: one textured.obj per object, two folders deep
    for name in ("002_master_chef_can", "003_cracker_box"):
        folder = tmp_path / "ycb" / name / "google_16k"
        folder.mkdir(parents=True)
        trimesh.creation.box((0.05, 0.05, 0.05)).export(folder / "textured.obj")
    ycb = batch_objects([str(tmp_path / "ycb" / "*" / "google_16k" / "textured.obj")])
    assert [o.name for o in ycb] == ["002_master_chef_can-textured", "003_cracker_box-textured"]
    # one nested below the other: the outer keeps its stem
    nested = tmp_path / "other" / "deeper"
    nested.mkdir()
    trimesh.creation.box((0.04, 0.04, 0.04)).export(nested / "box.ply")
    names = [o.name for o in batch_objects([other / "box.ply", nested / "box.ply"])]
    assert names == ["box", "deeper-box"]
    # the same file twice is one object
    assert len(batch_objects([other / "box.ply", other / "box.ply"])) == 1


def test_two_files_in_one_folder_with_one_stem_are_refused(objects_dir):
    trimesh.creation.box((0.04, 0.04, 0.04)).export(objects_dir / "box.ply")
    with pytest.raises(GrasptuneError, match="same name 'box'"):
        batch_objects([objects_dir / "box.obj", objects_dir / "box.ply"])


def test_masses_come_from_a_csv(objects_dir, tmp_path):
    csv = tmp_path / "masses.csv"
    csv.write_text("name,mass_kg\nbox,0.25\nunused,1.0\n")
    found = {o.name: o.mass for o in batch_objects([objects_dir], read_masses(csv))}
    assert found == {"box": 0.25, "can": None}
    csv.write_text("box,0.2\ncan,heavy\n")
    with pytest.raises(GrasptuneError, match="not a number"):
        read_masses(csv)
    csv.write_text("box,0.2\nbox,0.3\n")
    with pytest.raises(GrasptuneError, match="twice"):
        read_masses(csv)
    csv.write_text("box,-1\n")
    with pytest.raises(GrasptuneError, match="must be in"):
        read_masses(csv)
    # a first row with a bad mass is an error, not a header (the box would run at 500 kg/m^3)
    csv.write_text("box,abc\ncan,0.2\n")
    with pytest.raises(GrasptuneError, match="line 1: the mass 'abc' is not a number"):
        read_masses(csv)
    csv.write_text("object,weight (kg)\nbox,0.25\nbx,0.2\n")
    found = batch_objects([objects_dir], read_masses(csv))
    assert unmatched_masses(found, read_masses(csv)) == ["bx"]  # the CLI's note


def test_the_cli_names_masses_of_no_object(objects_dir, tmp_path, capsys):
    csv = tmp_path / "masses.csv"
    csv.write_text("name,mass_kg\nbox,0.25\nbx,0.2\n")
    args = ["batch", str(objects_dir / "box.obj"), "--out", str(tmp_path / "out"),
            "--masses", str(csv), "--no-simulate", "--num-grasps", "20"]  # fmt: skip
    assert main(args) == 0
    assert "names objects not in the batch: bx" in capsys.readouterr().err


def test_a_batch_writes_each_object_once_and_resumes(objects_dir, tmp_path):
    import grasptune

    (objects_dir / "broken.obj").write_text("v 0 0 0\nf 1 2 3\n")
    out = tmp_path / "out"
    found = batch_objects([objects_dir], {"box": 0.25})
    result = run_batch(found, out, small_config())
    assert sorted(result.ran) == ["box", "broken", "can"] and result.failed == ["broken"]
    manifest = json.loads((out / MANIFEST).read_text())
    assert "broken.obj" in manifest["objects"]["broken"]["error"]  # named by its source
    assert "grasptune-batch-" not in manifest["objects"]["broken"]["error"]
    box = grasptune.load_dataset(out / "box.h5")
    assert len(box) == 60 and box.mass == 0.25 and len(box.simulations) == 1
    entry = manifest["objects"]["box"]
    assert entry["status"] == "done" and entry["simulated"] == 60
    assert 0 <= entry["held_rate"] <= 1
    summary = json.loads((out / SUMMARY).read_text())
    assert (summary["objects"], summary["done"], summary["failed"]) == (3, 2, 1)

    # A re-run does only what is not done: the failed object.
    again = run_batch(found, out, small_config())
    assert again.ran == ["broken"] and sorted(again.skipped) == ["box", "can"]
    # A changed mass, and a damaged dataset file, make that object run again.
    (out / "can.h5").write_bytes(b"damaged")
    third = run_batch(batch_objects([objects_dir], {"box": 0.3}), out, small_config())
    assert sorted(third.ran) == ["box", "broken", "can"]
    assert grasptune.load_dataset(out / "can.h5").mass is None


def test_a_second_batch_into_a_folder_in_use_is_refused(objects_dir, tmp_path):
    from grasptune.errors import GrasptuneError
    from grasptune.locking import exclusive

    out = tmp_path / "out"
    with exclusive(out, "grasptune batch"), pytest.raises(GrasptuneError, match="grasptune"):
        run_batch(batch_objects([objects_dir], {}), out, small_config())
    assert not (out / MANIFEST).exists()


def test_the_cli_reports_a_failed_object_and_goes_on(objects_dir, tmp_path, capsys):
    (objects_dir / "broken.obj").write_text("v 0 0 0\nf 1 2 3\n")
    out = tmp_path / "out"
    code = main(["batch", str(objects_dir), "--out", str(out), "--num-grasps", "40",
                 "--no-simulate", "--workers", "1"])  # fmt: skip
    captured = capsys.readouterr()
    assert code == 1
    assert "2 of 3 objects done" in captured.out
    assert (out / "box.h5").is_file() and (out / "can.h5").is_file()
    code = main(["batch", str(tmp_path / "nothing"), "--out", str(out)])
    assert code == 2


def dataset_arrays(path: Path) -> dict[str, np.ndarray]:
    import grasptune

    data = grasptune.load_dataset(path)
    sim = data.simulation()
    return {"poses": data.grasps.poses, "points": data.regions.points, "failure": sim["failure"]}


@pytest.mark.slow
def test_ray_tasks_give_the_local_datasets(objects_dir, tmp_path):
    found = batch_objects([objects_dir])
    run_batch(found, tmp_path / "local", small_config())
    result = run_batch(found, tmp_path / "ray", small_config(ray="local", workers=2))
    assert sorted(result.ran) == ["box", "can"] and not result.failed
    for name in ("box", "can"):
        a = dataset_arrays(tmp_path / "local" / f"{name}.h5")
        b = dataset_arrays(tmp_path / "ray" / f"{name}.h5")
        for key in a:
            np.testing.assert_array_equal(a[key], b[key], err_msg=f"{name} {key}")


@pytest.mark.slow
def test_a_two_node_cluster_survives_a_worker_dying_mid_task(objects_dir, tmp_path):
    """Two Ray nodes (ray.cluster_utils.Cluster); the worker of the first running task is
    killed: Ray runs the task again, and every object is written once."""
    import os
    import signal

    import ray
    from ray._private import ray_constants
    from ray.cluster_utils import Cluster

    for k in range(4):  # more objects than CPUs, so tasks run on both nodes
        trimesh.creation.box((0.04 + 0.005 * k, 0.06, 0.07)).export(objects_dir / f"b{k}.obj")
    cluster = Cluster(
        initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False}
    )
    cluster.add_node(num_cpus=1)
    killed: list[int] = []
    # This cluster's raylets: only their workers may be killed, not those of another Ray (a
    # user's batch) that runs on the machine.
    raylets = {
        info.process.pid
        for node in cluster.list_all_nodes()
        for info in node.all_processes.get(ray_constants.PROCESS_TYPE_RAYLET, [])
    }
    assert len(raylets) == 2

    def parent(proc: Path) -> int:
        return int((proc / "stat").read_text().rpartition(")")[2].split()[1])

    def kill_one_worker() -> None:
        """SIGKILL the first worker process of this cluster that runs an object's task (Ray
        titles a busy worker ``ray::run_object``), half a second into the task."""
        deadline = time.time() + 120
        while time.time() < deadline and not killed:
            for proc in Path("/proc").iterdir():
                if not proc.name.isdigit():
                    continue
                try:
                    title = (proc / "cmdline").read_bytes().replace(b"\0", b" ")
                    ours = parent(proc) in raylets
                except (OSError, ValueError, IndexError):
                    continue
                if ours and title.startswith(b"ray::run_object"):
                    time.sleep(0.5)  # mid-task: generating or simulating
                    try:
                        if not (proc / "cmdline").read_bytes().startswith(b"ray::run_object"):
                            continue  # it finished meanwhile: not mid-task
                        os.kill(int(proc.name), signal.SIGKILL)
                    except OSError:
                        continue
                    killed.append(int(proc.name))
                    return
            time.sleep(0.1)

    try:
        ray.init(address=cluster.address, include_dashboard=False, log_to_driver=False)
        assert len(ray.nodes()) == 2
        killer = threading.Thread(target=kill_one_worker, daemon=True)
        killer.start()
        found = batch_objects([objects_dir])
        result = run_batch(found, tmp_path / "out", small_config(ray=cluster.address))
        killer.join(timeout=5)
    finally:
        ray.shutdown()
        cluster.shutdown()
    assert killed, "no running task was found to kill"
    assert not result.failed, result.entries
    assert sorted(result.ran) == sorted(o.name for o in found)  # each object once
    manifest = json.loads((tmp_path / "out" / MANIFEST).read_text())
    assert all(e["status"] == "done" for e in manifest["objects"].values())
    local = run_batch(found[:1], tmp_path / "local", small_config())
    name = local.ran[0]
    a = dataset_arrays(tmp_path / "local" / f"{name}.h5")
    b = dataset_arrays(tmp_path / "out" / f"{name}.h5")
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])


def test_the_cli_passes_spacing_and_units_to_every_object(objects_dir, tmp_path, capsys):
    import h5py

    out = tmp_path / "out"
    code = main(["batch", str(objects_dir), "--out", str(out), "--num-grasps", "40",
                 "--no-simulate", "--workers", "1", "--spacing", "2.5"])  # fmt: skip
    assert code == 0
    with h5py.File(out / "box.h5") as f:
        assert json.loads(f["grasps"].attrs["config"])["spacing"] == pytest.approx(0.0025)
    # the box read as millimetres is 0.1 mm across: refused for each object, and the rest goes on
    capsys.readouterr()
    code = main(["batch", str(objects_dir / "box.obj"), "--out", str(tmp_path / "mm"),
                 "--num-grasps", "40", "--no-simulate", "--units", "mm"])  # fmt: skip
    assert code == 1
    assert "mm across" in capsys.readouterr().out
    assert main(["batch", str(objects_dir), "--out", str(out), "--units", "in"]) == 2
    # a mesh in millimetres is rescaled, and the batch says so as generate does
    capsys.readouterr()
    trimesh.creation.box((50.0, 60.0, 80.0)).export(tmp_path / "box_mm.obj")
    code = main(["batch", str(tmp_path / "box_mm.obj"), "--out", str(tmp_path / "auto"),
                 "--num-grasps", "40", "--no-simulate"])  # fmt: skip
    assert code == 0
    assert "note: box_mm: the mesh is 111.8 units across" in capsys.readouterr().out


def test_a_yaml_gripper_travels_by_content_and_an_edit_runs_again(objects_dir, tmp_path):
    import h5py
    import yaml

    from grasptune.gripper import load_gripper

    spec = load_gripper("franka").to_dict()
    hand = tmp_path / "hands" / "narrow.yaml"
    hand.parent.mkdir()
    hand.write_text(yaml.safe_dump({**spec, "name": "narrow", "max_opening": 0.07}))
    out = tmp_path / "out"
    objects = batch_objects([objects_dir / "box.obj"], {})
    config = small_config(
        generate=GenerateConfig(gripper=str(hand), num_grasps=30, num_directions=256, num_rolls=8)
    )
    assert run_batch(objects, out, config).ran == ["box"]
    with h5py.File(out / "box.h5") as f:  # the driver's paths, not the worker's copies
        assert f["object"].attrs["source"] == str((objects_dir / "box.obj").resolve())
        assert json.loads(f["gripper"].attrs["config"])["source"] == str(hand)
        assert json.loads(f["gripper"].attrs["spec"])["max_opening"] == 0.07
    assert run_batch(objects, out, config).skipped == ["box"]
    hand.write_text(yaml.safe_dump({**spec, "name": "narrow", "max_opening": 0.06}))
    assert run_batch(objects, out, config).ran == ["box"]
    with h5py.File(out / "box.h5") as f:
        assert json.loads(f["gripper"].attrs["spec"])["max_opening"] == 0.06


def test_a_done_object_that_now_fails_leaves_no_old_dataset(objects_dir, tmp_path):
    out = tmp_path / "out"
    objects = batch_objects([objects_dir / "box.obj"], {})
    config = small_config(simulate=None)
    run_batch(objects, out, config)
    assert (out / "box.h5").is_file()
    (objects_dir / "box.obj").write_text("")  # the input is broken now
    again = run_batch(objects, out, config)
    assert again.failed == ["box"] and not (out / "box.h5").exists()
    assert "removed box.h5 of an earlier run" in again.entries["box"]["error"]


def test_settings_that_cannot_work_are_refused_before_the_folder(objects_dir, tmp_path, capsys):
    out = tmp_path / "out"
    args = ["batch", str(objects_dir), "--out", str(out), "--no-simulate"]
    assert main([*args, "--gripper", "nope"]) == 2
    assert "unknown gripper 'nope'" in capsys.readouterr().err
    assert main([*args, "--method", "antipodal", "--baseline"]) == 2
    assert "--method antipodal already makes them" in capsys.readouterr().err
    assert not out.exists()


def test_a_killed_task_s_temporary_folder_is_removed_by_the_next(objects_dir, tmp_path):
    import subprocess
    import tempfile

    from grasptune.batch.task import TEMP_PREFIX

    dead = subprocess.Popen(["true"])
    dead.wait()  # its pid is free now
    orphan = Path(tempfile.gettempdir()) / f"{TEMP_PREFIX}{dead.pid}-test"
    orphan.mkdir()
    (orphan / "x.h5").write_bytes(b"partial")
    run_batch(batch_objects([objects_dir / "box.obj"], {}), tmp_path / "out", small_config())
    assert not orphan.exists()


def test_a_bad_urdf_is_a_failed_object_and_the_rest_go_on(objects_dir, tmp_path):
    """A URDF is read before any work (its mesh travels with the task): one without a mass or
    without its mesh fails alone, and a broken mesh beside a URDF is named where it lies."""
    from test_urdf import URDF

    folders = {}
    for name, mass, mesh in (("zero", "0", "body.obj"), ("gone", "0.2", "nowhere.obj"),
                             ("bad", "0.2", "bad.obj")):  # fmt: skip
        folder = tmp_path / "urdfs" / name
        folder.mkdir(parents=True)
        trimesh.creation.box((50.0, 60.0, 80.0)).export(folder / "body.obj")
        (folder / "bad.obj").write_text("v 0 0 0\nf 1 2 3\n")
        (folder / f"{name}.urdf").write_text(
            URDF.format(mass=mass, xyz="0 0 0", rpy="0 0 0", mesh=mesh, scale="0.001 0.001 0.001")
        )
        folders[name] = folder
    sources = [objects_dir / "box.obj", *(folders[n] / f"{n}.urdf" for n in folders)]
    result = run_batch(batch_objects(sources, {}), tmp_path / "out", small_config(simulate=None))
    assert result.entries["box"]["status"] == "done" and (tmp_path / "out" / "box.h5").is_file()
    assert sorted(result.failed) == ["bad", "gone", "zero"]
    errors = {name: result.entries[name]["error"] for name in result.failed}
    assert "mass" in errors["zero"] and "nowhere.obj" in errors["gone"]
    assert str(folders["bad"] / "bad.obj") in errors["bad"], errors["bad"]
    assert "grasptune-batch-" not in errors["bad"]


def test_object_sources_with_brackets_and_hashes_in_their_names(objects_dir, tmp_path):
    """A file whose name holds "[" is that file, not a pattern; a "#" inside a list's path is
    part of it, a "#" after a space starts a comment."""
    (objects_dir / "part [1].obj").write_bytes((objects_dir / "box.obj").read_bytes())
    (objects_dir / "cup#2.obj").write_bytes((objects_dir / "box.obj").read_bytes())
    assert [p.name for p in expand_sources([str(objects_dir / "part [1].obj")])] == ["part [1].obj"]
    listing = tmp_path / "objects.txt"
    listing.write_text("objects/cup#2.obj  # the second cup\n#objects/box.obj\n")
    assert [p.name for p in expand_sources([listing])] == ["cup#2.obj"]


def test_a_baseline_dataset_may_not_be_another_object_s(objects_dir, tmp_path):
    (objects_dir / "box_antipodal.obj").write_bytes((objects_dir / "box.obj").read_bytes())
    objects = batch_objects([objects_dir / "box.obj", objects_dir / "box_antipodal.obj"], {})
    with pytest.raises(GrasptuneError, match="rename one"):
        run_batch(objects, tmp_path / "out", small_config(simulate=None, baseline=True))
    assert run_batch(objects, tmp_path / "out2", small_config(simulate=None)).failed == []


def test_the_settings_key_reads_a_gripper_spec_by_content_not_by_its_path(tmp_path, monkeypatch):
    import yaml

    from grasptune.gripper import load_gripper

    hand = tmp_path / "hands" / "narrow.yaml"
    hand.parent.mkdir()
    hand.write_text(yaml.safe_dump({**load_gripper("franka").to_dict(), "name": "narrow"}))
    monkeypatch.chdir(tmp_path)
    spelled = [str(hand), "hands/narrow.yaml", "./hands/../hands/narrow.yaml"]
    keys = {small_config(generate=GenerateConfig(gripper=g)).key() for g in spelled}
    assert len(keys) == 1


def test_ray_jobs_go_out_a_few_per_cpu_with_their_files_read_then(
    objects_dir, tmp_path, monkeypatch
):
    """The driver holds the files of the tasks in flight only (a batch of thousands of scans
    would otherwise hold them all): at most TASKS_PER_CPU per CPU are submitted at a time, each
    with its file read as it goes out, and every object finishes once. Ray is a stand-in here;
    the tests above run the same code on a real one."""
    import contextlib
    import itertools

    import grasptune.batch.runner as runner
    import grasptune.distributed as distributed
    from grasptune.batch.task import ObjectResult

    for i in range(7):
        (objects_dir / f"box{i}.obj").write_bytes((objects_dir / "box.obj").read_bytes())
    refs = itertools.count()
    in_flight: dict[int, object] = {}
    sizes: list[int] = []

    class Task:
        @staticmethod
        def remote(job):
            assert job.mesh, "a job goes out with its file's bytes"
            ref = next(refs)
            in_flight[ref] = job
            sizes.append(len(in_flight))
            return ref

    class FakeRay:
        @staticmethod
        def remote(**_):
            return lambda function: Task

        @staticmethod
        def cluster_resources():
            return {"CPU": 2.0}

        @staticmethod
        def wait(pending, num_returns):
            return pending[:1], pending[1:]

        @staticmethod
        def get(ref):
            return ObjectResult(in_flight.pop(ref).name, error="stand-in")

    monkeypatch.setattr(distributed, "ray_session", lambda *_: contextlib.nullcontext(FakeRay))
    objects = batch_objects([objects_dir], {})
    result = run_batch(objects, tmp_path / "out", small_config(simulate=None, ray="local"))
    assert sorted(result.failed) == sorted(o.name for o in objects)
    assert len(sizes) == len(objects) and max(sizes) == runner.TASKS_PER_CPU * 2
