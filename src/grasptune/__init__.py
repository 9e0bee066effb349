"""grasptune: fast grasp annotation and fine-tuning for novel objects.

Heavy dependencies (trimesh, numba, h5py, scipy) are imported lazily by the modules that
need them, so that ``import grasptune`` and the CLI's start-up stay cheap.
"""

import os as _os
import tempfile as _tempfile

__version__ = "0.1.0"

# numba caches compiled kernels beside the sources; where the installed package is read-only
# (a system install, another user), keep the cache in a per-user temporary folder instead.
if "NUMBA_CACHE_DIR" not in _os.environ and not _os.access(_os.path.dirname(__file__), _os.W_OK):
    _os.environ["NUMBA_CACHE_DIR"] = _os.path.join(
        _tempfile.gettempdir(), f"grasptune-numba-{_os.getuid()}"
    )

# open3d-cpu loads an older TBB than numba's TBB threading layer accepts, so numba warned "TBB
# threading layer is disabled" on every command that touches both; try OpenMP, then numba's own
# work queue, before TBB (a user's own setting wins).
_os.environ.setdefault("NUMBA_THREADING_LAYER_PRIORITY", "omp workqueue tbb")

from grasptune.errors import GrasptuneError

_API = {
    "generate_grasps": "grasptune.api",
    "load_dataset": "grasptune.api",
    "load_model": "grasptune.api",
    "Dataset": "grasptune.api",
    "read_view": "grasptune.api",
    "GraspPlanner": "grasptune.plan.planner",
    "PlannedGrasps": "grasptune.plan.planner",
}

__all__ = ["GrasptuneError", "__version__", *_API]


def __getattr__(name: str):
    """The API (:mod:`grasptune.api`), imported on first use."""
    module = _API.get(name)
    if module is None:
        raise AttributeError(f"module 'grasptune' has no attribute {name!r}")
    import importlib

    return getattr(importlib.import_module(module), name)
