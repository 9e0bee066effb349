"""The optional parts of grasptune and the one-line error that names the extra to install.

An optional dependency is imported where it is used, through :func:`require`, so that the core
(generate, simulate, export) installs and runs without it, and a command that needs it ends with
one ``grasptune: error:`` line instead of a traceback.
"""

from __future__ import annotations

import importlib
import importlib.util
from types import ModuleType

from grasptune.errors import GrasptuneError

#: Top-level module -> (package to install, extra of grasptune that installs it).
OPTIONAL = {
    "open3d": ("Open3D (open3d-cpu)", "reconstruct"),
    "plotly": ("plotly", "report"),
    "matplotlib": ("matplotlib", "report"),
    "ray": ("Ray", "ray"),
}

#: Why an installed package may fail to load, and the remedy, by top-level module.
LOAD_HINTS = {"open3d": "on Debian, apt-get install libusb-1.0-0"}


class MissingExtra(GrasptuneError, ImportError):
    """An optional dependency is not installed (or does not load).

    An :class:`ImportError` too, so that code which degrades gracefully without the package
    (``except ImportError``) keeps doing so.
    """


def require(module: str, purpose: str) -> ModuleType:
    """Import ``module`` (of a package in :data:`OPTIONAL`), or raise :class:`MissingExtra`.

    Args:
        module: dotted module name, e.g. ``"open3d"`` or ``"plotly.graph_objects"``.
        purpose: what needs it, as the start of the message (e.g. ``"reconstruct"``).
    """
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        top = module.split(".")[0]
        package, extra = OPTIONAL[top]
        try:
            installed = importlib.util.find_spec(top) is not None
        except (ImportError, ValueError):
            installed = False
        if installed:
            hint = f": {LOAD_HINTS[top]}" if top in LOAD_HINTS else ""
            message = (
                f"{purpose} needs {package}, which is installed but does not load ({exc}){hint}"
            )
        else:
            message = (
                f"{purpose} needs {package}, which is not installed: "
                f"pip install 'grasptune[{extra}]'"
            )
        raise MissingExtra(message) from exc
