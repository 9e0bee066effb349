"""Output paths checked before any work: the folder exists or can be made, and is writable."""

from __future__ import annotations

import os
from pathlib import Path

from grasptune.errors import GrasptuneError


def check_output_path(out: str | Path, overwrite: bool) -> Path:
    """Refuse an output path that cannot or should not be written, before any work is done."""
    out = Path(out)
    if out.is_dir():
        raise GrasptuneError(f"output path {out} is a directory; give a file name such as mug.h5")
    if out.exists() and not out.is_file():
        raise GrasptuneError(
            f"output path {out} is not a regular file (a device, a pipe or a socket); give a "
            "file name"
        )
    if out.exists() and not overwrite:
        raise GrasptuneError(f"{out} exists; pass --overwrite to replace it")
    # The folder is created only when the dataset is written; here the nearest existing
    # ancestor must be a writable folder.
    ancestor = out.absolute().parent
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise GrasptuneError(f"cannot create the folder for {out}: {ancestor} is a file")
    if not folder_writable(ancestor):
        raise GrasptuneError(f"cannot write to the folder {ancestor}: permission denied")
    return out


def folder_writable(folder: str | Path) -> bool:
    """Whether a file can be created in ``folder``, tried rather than inferred: permissions,
    read-only mounts and a superuser's rights all answer as the later write would."""
    import tempfile

    if not os.access(folder, os.W_OK | os.X_OK):
        return False
    try:
        fd, name = tempfile.mkstemp(prefix=".grasptune-probe-", dir=folder)
    except OSError:
        return False
    os.close(fd)
    os.unlink(name)
    return True
