"""One writer at a time: an OS lock held on an output file (or a run folder) while it is written.

Two commands writing one path would both succeed and leave whichever finished last, or a resume
record that matches neither. :func:`exclusive` takes a non-blocking OS lock (``flock`` through
the ``filelock`` package) on a lock file named after the target's real path; a second writer of
the same path fails at once with one line naming the process that holds it. The OS drops the
lock when its holder exits, killed or not, so no stale lock outlives a crash.

The lock files live in ``$GRASPTUNE_CACHE/locks`` (default ``~/.cache/grasptune/locks``), not
beside the data: a folder of outputs holds only outputs. Where that folder cannot be created the
per-user temporary folder is used. Locks are per machine: two hosts writing one path on a shared
file system are not serialised unless the file system passes ``flock`` on.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import socket
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

from grasptune.errors import GrasptuneError


def lock_dir() -> Path:
    """Where the lock files live: ``$GRASPTUNE_CACHE/locks`` or ``~/.cache/grasptune/locks``."""
    root = os.environ.get("GRASPTUNE_CACHE") or Path.home() / ".cache" / "grasptune"
    return Path(root) / "locks"


def lock_path(target: str | Path) -> Path:
    """The lock file of ``target``: its name and a hash of its real (absolute) path."""
    real = os.path.realpath(target)
    digest = hashlib.sha256(real.encode()).hexdigest()[:24]
    name = "".join(c if c.isalnum() or c in "._-" else "_" for c in Path(real).name)[:40]
    folder = lock_dir()
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        folder = Path(tempfile.gettempdir()) / f"grasptune-locks-{os.getuid()}"
        folder.mkdir(parents=True, exist_ok=True)
    return folder / f"{name}-{digest}.lock"


def _holder(path: Path) -> str:
    """What the lock file says about its holder (written by :func:`exclusive`)."""
    with contextlib.suppress(OSError, UnicodeDecodeError):
        text = path.read_text().strip()
        if text:
            return text
    return "another grasptune process"


@contextlib.contextmanager
def exclusive(target: str | Path, what: str) -> Iterator[None]:
    """Hold the write lock of ``target`` for the block; raise at once if another process holds it.

    Args:
        target: the output file or run folder about to be written.
        what: the writer, for the message another writer gets (e.g. "grasptune generate").
    """
    from filelock import FileLock, Timeout

    path = lock_path(target)
    lock = FileLock(str(path), timeout=0)
    try:
        lock.acquire()
    except Timeout:
        raise GrasptuneError(
            f"{target} is being written by {_holder(path)}; wait for it to finish or write "
            "elsewhere"
        ) from None
    try:
        since = time.strftime("%H:%M:%S")
        command = " ".join(Path(sys.argv[0]).name.split()[:1] + sys.argv[1:2])
        with contextlib.suppress(OSError):
            path.write_text(
                f"{what} (pid {os.getpid()} on {socket.gethostname()}, since {since}, "
                f"{command or 'python'})"
            )
        yield
    finally:
        lock.release()
