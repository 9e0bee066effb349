"""Ending the process after a command: what the fast exit must keep, and when it must not run."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import h5py
import numpy as np
import trimesh


def run_python(code: str, tmp_path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=120,
    )


def test_the_fast_exit_keeps_the_status_the_output_and_the_atexit_handlers(tmp_path):
    result = run_python(
        """
        import atexit, sys
        from pathlib import Path
        from grasptune.shutdown import exit_process, teardown_needed
        atexit.register(lambda: Path("handler_ran").write_text("yes"))
        sys.stdout.write("unflushed output")  # no newline: still in the buffer
        sys.stderr.write(f"teardown needed: {teardown_needed()}")
        exit_process(3)
        """,
        tmp_path,
    )
    assert result.returncode == 3
    assert result.stdout == "unflushed output"
    assert result.stderr == "teardown needed: False"
    assert (tmp_path / "handler_ran").read_text() == "yes"


def test_a_live_thread_gets_the_ordinary_exit_and_finishes_its_work(tmp_path):
    result = run_python(
        """
        import threading, time
        from pathlib import Path
        from grasptune.shutdown import exit_process, teardown_needed
        def work():
            time.sleep(0.5)
            Path("thread_done").write_text("yes")
        threading.Thread(target=work).start()
        assert teardown_needed()
        exit_process(0)
        """,
        tmp_path,
    )
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "thread_done").read_text() == "yes"


def test_an_open_hdf5_file_gets_the_ordinary_exit_and_is_complete(tmp_path):
    result = run_python(
        """
        import h5py, numpy as np
        from grasptune.shutdown import exit_process, teardown_needed
        f = h5py.File("open.h5", "w")
        f["values"] = np.arange(100_000, dtype=np.float64)
        assert teardown_needed()
        exit_process(0)  # never closed: the HDF5 library's own exit must flush it
        """,
        tmp_path,
    )
    assert result.returncode == 0, result.stderr
    with h5py.File(tmp_path / "open.h5", "r") as f:
        assert np.array_equal(f["values"][:], np.arange(100_000, dtype=np.float64))


def test_the_command_writes_a_whole_dataset_and_reports_its_status(tmp_path):
    mesh_file = tmp_path / "box.obj"
    trimesh.creation.box((0.05, 0.04, 0.03)).export(mesh_file)
    out = tmp_path / "box.h5"
    args = [sys.executable, "-m", "grasptune", "generate", str(mesh_file), "--num-grasps", "50"]
    result = subprocess.run([*args, "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert "50 grasps" in result.stderr
    with h5py.File(out, "r") as f:
        assert f["grasps/poses"].shape == (50, 4, 4)
    again = subprocess.run([*args, "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert again.returncode == 2 and "pass --overwrite" in again.stderr


def test_sigterm_ends_a_command_as_ctrl_c_does(tmp_path):
    """A kill (a cluster cancelling the job) mid-generation: exit status 130, the interrupt
    reported, no dataset and no temporary file left behind."""
    import signal
    import time

    mesh_file = tmp_path / "sphere.obj"
    trimesh.creation.icosphere(subdivisions=4, radius=0.03).export(mesh_file)
    out = tmp_path / "out" / "sphere.h5"
    args = [sys.executable, "-m", "grasptune", "generate", str(mesh_file), "--num-grasps", "300000"]
    process = subprocess.Popen([*args, "--out", str(out)], stderr=subprocess.PIPE, text=True)
    time.sleep(3.0)  # past the imports, into the sampling (300,000 grasps take far longer)
    assert process.poll() is None, "the command ended before the signal: give it more work"
    process.send_signal(signal.SIGTERM)
    err = process.communicate(timeout=120)[1]
    assert process.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    assert not out.parent.exists() or list(out.parent.iterdir()) == []
