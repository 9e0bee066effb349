"""Compiling the numba kernels ahead of the first real command.

numba compiles each kernel (collision, closing regions, pad contacts, contact normals,
duplicates, the orientation sweep) on
its first call and caches the machine code beside the sources (or in ``NUMBA_CACHE_DIR``), so
a fresh install's first ``generate`` spends about 50 s compiling on 2 cores and every later one
reads the cache. :func:`warm_up` runs the real code paths once on a small box, which compiles and
caches exactly the signatures the commands use; ``grasptune warmup`` calls it and ``make``
runs it after installing.
"""

from __future__ import annotations

import os
import time

KERNELS = (
    "grasptune.geometry.collision:_any_point_in_boxes",
    "grasptune.geometry.collision:_box_holds_a_point",
    "grasptune.geometry.closing_region:_fill_regions",
    "grasptune.geometry.dedup:_greedy_suppress",
    "grasptune.geometry.normals:_neighbourhood_normals",
    "grasptune.geometry.normals:_rim_normals",
    "grasptune.geometry.pads:_sweep_pads",
    "grasptune.samplers.orientation:_visit_and_filter",
)
"""Every top-level numba kernel, ``module:function``."""


def sleep_between_kernels() -> None:
    """Let numba's OpenMP workers sleep between parallel kernels (``OMP_WAIT_POLICY=PASSIVE``)
    unless the user set a policy.

    By default they spin after each kernel; where the cores are busy they take the main
    thread's core and each kernel call waits for a time slice (about 30 ms on 2 busy cores,
    against microseconds when they sleep). It must run before the first parallel kernel starts
    OpenMP. The commands whose work is these kernels call it (``generate``, ``batch``); the
    learning commands do not, so that torch's threads keep their own policy.
    """
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")


def kernel_dispatchers() -> dict[str, object]:
    """``module:function`` → the numba dispatcher."""
    import importlib

    found = {}
    for entry in KERNELS:
        module, name = entry.split(":")
        found[entry] = getattr(importlib.import_module(module), name)
    return found


def warm_up() -> float:
    """Compile (or load from the cache) every kernel through the commands' own code paths:
    the orientation method and the antipodal baseline on a small box, their closing regions
    and duplicates. Returns the seconds it took."""
    import numpy as np
    import trimesh

    from grasptune.constants import CONTACT_NORMAL_RADIUS
    from grasptune.geometry.normals import normal_cloud, rim_normals
    from grasptune.io.mesh import object_from_mesh
    from grasptune.pipeline import GenerateConfig, sample_grasps

    started = time.perf_counter()
    box = object_from_mesh(trimesh.creation.box((0.05, 0.06, 0.08)), name="warm-up box")
    for method in ("orientation", "antipodal"):
        config = GenerateConfig(method=method, num_grasps=20, num_directions=64, num_rolls=8)
        sample_grasps(box, config)
    # A box's few grasps may not press a rim across an edge: call that kernel directly.
    cloud = normal_cloud(box.mesh, CONTACT_NORMAL_RADIUS, np.random.default_rng(0))
    corner = np.array([[0.025, 0.03, 0.0]])
    rim_normals(cloud, corner, np.array([[0.0, 1.0, 0.0]]), np.array([[0.0, 0.0, 1.0]]))
    return time.perf_counter() - started
