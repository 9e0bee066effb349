"""Ending the ``grasptune`` process once a command is done, without the interpreter's teardown.

After a command has returned, Python's own finalisation frees every module and object and
unloads the libraries: with numba's compiled kernels, trimesh, scipy and h5py loaded that takes
0.3–0.46 s, more than a tenth of a warm ``generate`` (``benchmarks/RESULTS.md``, "A fresh
install's first generate"). Nothing a command writes depends on it: every file grasptune
writes is closed before the command returns (datasets are written to a temporary file, closed
and renamed). :func:`exit_process` therefore runs the ``atexit`` handlers (logging, Ray,
multiprocessing and coverage register theirs there), flushes the standard streams and ends the
process with ``os._exit``.

It falls back to the ordinary ``sys.exit`` (full teardown) whenever skipping it could lose
something: another Python thread is still alive (the interpreter would wait for it), or an HDF5
file is still open (the HDF5 library would flush and close it at its own exit).
"""

from __future__ import annotations

import atexit
import os
import sys
import threading


def _open_hdf5_files() -> int:
    """HDF5 files still open, 0 when h5py was never imported."""
    h5py = sys.modules.get("h5py")
    if h5py is None:
        return 0
    return int(h5py.h5f.get_obj_count(types=h5py.h5f.OBJ_FILE))


def teardown_needed() -> bool:
    """True when the ordinary interpreter exit must run (see the module docstring)."""
    return threading.active_count() > 1 or _open_hdf5_files() > 0


def exit_process(status: int) -> None:
    """End the process with ``status``: fast when :func:`teardown_needed` is False."""
    if teardown_needed():
        sys.exit(status)
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed or broken pipe: nothing left to write
            pass
    os._exit(status)
