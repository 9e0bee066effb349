"""The ``grasptune`` command's entry point: Ctrl-C and SIGTERM are handled from its first
instruction (:mod:`grasptune.interrupts`)."""

from __future__ import annotations

import signal
import sys

from grasptune.interrupts import interrupted, on_interrupt


def main() -> None:
    """Console-script entry point (``grasptune``, ``python -m grasptune``)."""
    signal.signal(signal.SIGINT, on_interrupt)
    # A kill or a cluster's job cancellation ends the command as Ctrl-C does: temporary files
    # removed, resumable stages' finished work kept, exit status 130.
    signal.signal(signal.SIGTERM, on_interrupt)
    try:
        from grasptune.cli import entry_point
    except BaseException:  # an interrupted import of the CLI itself (or its error)
        if not interrupted():
            raise
        print("grasptune: interrupted", file=sys.stderr)
        sys.exit(130)
    entry_point()
