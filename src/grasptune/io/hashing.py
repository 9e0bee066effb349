"""Content hashes of files and of the package's own code: what keys checkpoints, resume records
and data provenance."""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path


def file_sha256(path: str | Path) -> str:
    """sha256 of a file's bytes (hex), read in 1 MiB blocks."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


@functools.cache
def source_sha256() -> str:
    """sha256 of the package's source: every ``.py`` file under ``grasptune/`` (relative path and
    bytes, in sorted order), computed once per process.

    What resume keys and checkpoints are keyed on, so that results of other code are never
    reused: ``__version__`` stays the same across commits, the sources do not. Any edit of a
    source file (even a comment) redoes the work a key covers; that costs time, never a result.
    """
    root = Path(__file__).resolve().parents[1]
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        digest.update(path.relative_to(root).as_posix().encode())
        digest.update(b"\0")
        digest.update(path.read_bytes())
        digest.update(b"\0")
    return digest.hexdigest()


def code_version() -> str:
    """``<__version__>+<first 12 hex digits of source_sha256()>``: the code that made a result."""
    from grasptune import __version__

    return f"{__version__}+{source_sha256()[:12]}"
