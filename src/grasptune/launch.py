"""The ``grasptune`` command's entry point: Ctrl-C is handled from its first instruction
(:mod:`grasptune.interrupts`)."""

from __future__ import annotations

import signal
import sys

from grasptune.interrupts import interrupted, on_interrupt


def main() -> None:
    """Console-script entry point (``grasptune``, ``python -m grasptune``)."""
    signal.signal(signal.SIGINT, on_interrupt)
    try:
        from grasptune.cli import entry_point
    except BaseException:  # an interrupted import of the CLI itself (or its error)
        if not interrupted():
            raise
        print("grasptune: interrupted", file=sys.stderr)
        sys.exit(130)
    entry_point()
