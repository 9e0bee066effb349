"""``grasptune warmup`` compiles every numba kernel in the signatures the commands use: after
it, a fresh process's ``generate`` and online candidates read every kernel from the cache."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from grasptune.kernels import KERNELS, kernel_dispatchers

REPORT = """
import json, sys, numpy as np, trimesh
from grasptune.kernels import kernel_dispatchers
from grasptune.pipeline import GenerateConfig, generate
mesh = trimesh.creation.cylinder(radius=0.03, height=0.09, sections=24)
mesh.export(sys.argv[1] + "/can.obj")
for method in ("orientation", "antipodal"):
    generate(sys.argv[1] + "/can.obj", sys.argv[1] + f"/{method}.h5",
             GenerateConfig(method=method, num_grasps=50, num_directions=128, num_rolls=8))
misses = {k: sum(d.stats.cache_misses.values()) for k, d in kernel_dispatchers().items()}
hits = {k: sum(d.stats.cache_hits.values()) for k, d in kernel_dispatchers().items()}
print(json.dumps({"misses": misses, "hits": hits}))
"""


def test_every_kernel_is_listed():
    import numba

    dispatchers = kernel_dispatchers()
    assert set(dispatchers) == set(KERNELS)
    assert all(isinstance(d, numba.core.registry.CPUDispatcher) for d in dispatchers.values())


@pytest.mark.slow
def test_after_warmup_a_fresh_process_compiles_nothing(tmp_path):
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    warm = subprocess.run(
        [sys.executable, "-m", "grasptune", "warmup"], env=env, capture_output=True, text=True
    )
    assert warm.returncode == 0, warm.stderr
    run = subprocess.run(
        [sys.executable, "-c", REPORT, str(tmp_path)], env=env, capture_output=True, text=True
    )
    assert run.returncode == 0, run.stderr
    report = json.loads(run.stdout.strip().splitlines()[-1])
    assert report["misses"] == dict.fromkeys(KERNELS, 0), report
    assert sum(report["hits"].values()) >= 1


def test_kernels_sleep_between_calls_unless_the_user_chose_a_policy(monkeypatch):
    from grasptune.kernels import sleep_between_kernels

    monkeypatch.delenv("OMP_WAIT_POLICY", raising=False)
    sleep_between_kernels()
    assert os.environ["OMP_WAIT_POLICY"] == "PASSIVE"
    monkeypatch.setenv("OMP_WAIT_POLICY", "ACTIVE")
    sleep_between_kernels()
    assert os.environ["OMP_WAIT_POLICY"] == "ACTIVE"
