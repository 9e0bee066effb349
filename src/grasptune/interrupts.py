"""What Ctrl-C did in this process: the SIGINT handler of the ``grasptune`` command.

Python's default handler raises ``KeyboardInterrupt`` wherever the interrupt lands. During the
start-up imports that was a traceback (before the CLI's own handling existed), an
``ImportError: initialization failed`` (a C extension interrupted while it initialised), or
nothing at all where a library's import swallows every exception (trimesh's optional imports
catch ``BaseException``). :func:`on_interrupt`, installed first by :mod:`grasptune.launch`,
records each interrupt before it raises, so that :func:`grasptune.cli.main` can tell an error
an interrupt caused, and an interrupt a library swallowed, from any other outcome
(:func:`interrupted`).
"""

from __future__ import annotations

_received: list[int] = []
_reported: list[str] = []


def interrupted() -> bool:
    """Whether Ctrl-C (or SIGTERM) reached this process through :func:`on_interrupt`."""
    return bool(_received)


def on_interrupt(number, frame) -> None:
    """SIGINT (and SIGTERM) handler: record the interrupt, then raise it as Python's own SIGINT
    handler does."""
    _received.append(number)
    raise KeyboardInterrupt


def report(message: str) -> None:
    """Record that a command printed its own interrupt ``message`` (Typer turns an interrupt
    outside such a command's handling into exit status 130 silently, and
    :func:`grasptune.cli.main` says it then)."""
    _reported.append(message)


def reported() -> bool:
    """Whether a command printed its interrupt message since :func:`forget_reports`."""
    return bool(_reported)


def forget_reports() -> None:
    """Start a new command: no interrupt message printed yet."""
    _reported.clear()
