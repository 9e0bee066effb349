"""The ``grasptune`` command's entry point: Ctrl-C is handled from its first instruction.

Python's default handler raises ``KeyboardInterrupt`` wherever the interrupt lands. During the
start-up imports that was a traceback (before the CLI's own handling existed), an
``ImportError: initialization failed`` (a C extension interrupted while it initialised), or
nothing at all where a library's import swallows every exception (trimesh's optional imports
catch ``BaseException``). :func:`main` installs a handler that records each interrupt before it
raises, so :func:`grasptune.cli.main` can tell an error an interrupt caused, and an interrupt a
library swallowed, from any other outcome (:func:`interrupted`).
"""

from __future__ import annotations

import signal
import sys

_received: list[int] = []


def interrupted() -> bool:
    """Whether Ctrl-C reached this process through :func:`main`'s handler."""
    return bool(_received)


def _on_interrupt(number, frame) -> None:
    _received.append(number)
    raise KeyboardInterrupt


def main() -> None:
    """Console-script entry point (``grasptune``, ``python -m grasptune``)."""
    signal.signal(signal.SIGINT, _on_interrupt)
    try:
        from grasptune.cli import entry_point
    except BaseException:  # an interrupted import of the CLI itself (or its error)
        if not interrupted():
            raise
        print("grasptune: interrupted", file=sys.stderr)
        sys.exit(130)
    entry_point()
