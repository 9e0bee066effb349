"""Which objects a batch holds: mesh files from folders, globs and list files, with masses.

Every object has a unique name, the stem of its dataset: its file stem, or, where several files
share a stem (YCB's ``<object>/google_16k/textured.obj``, ShapeNet's ``.../models/
model_normalized.obj``), the folders that tell them apart before it
(``002_master_chef_can-textured``). It has an optional mass (kg) from a CSV of
``name,mass_kg`` rows.
"""

from __future__ import annotations

import csv
import glob
import os
import re
from dataclasses import dataclass
from pathlib import Path

from grasptune.constants import MASS_RANGE
from grasptune.errors import GrasptuneError
from grasptune.io.mesh import SUPPORTED_SUFFIXES

LIST_SUFFIXES = (".txt", ".lst", ".list")

#: A list file's comment: "#" at the start of a line or after a space (a path may hold "#").
COMMENT = re.compile(r"(?:^|\s)#")
"""A file with one of these suffixes lists objects, one path per line (``#`` comments)."""


@dataclass(frozen=True)
class BatchObject:
    """One object of a batch.

    Attributes:
        name: unique name (:func:`object_names`), the dataset's stem.
        path: the mesh file.
        mass: its mass, kg, or None (the simulation's default density).
    """

    name: str
    path: Path
    mass: float | None = None


def _objects_here(folder: Path) -> list[Path]:
    """The object files directly in a folder: its URDFs when it holds any (their meshes lie
    beside them), else its mesh files."""
    files = sorted(
        p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in SUPPORTED_SUFFIXES
    )
    urdfs = [p for p in files if p.suffix.lower() == ".urdf"]
    return urdfs or files


def _meshes_in(folder: Path) -> list[Path]:
    """The object files of a folder (:func:`_objects_here`), or, when it holds none, those of
    each of its subfolders in name order: one folder per object, as pybullet's
    ``random_urdfs/NNN/NNN.urdf``."""
    found = _objects_here(folder)
    if found:
        return found
    for sub in sorted(p for p in folder.iterdir() if p.is_dir()):
        found += _objects_here(sub)
    return found


def expand_sources(sources: list[str | Path]) -> list[Path]:
    """Mesh files of folders, glob patterns, list files and single files, in order given.

    Raises:
        GrasptuneError: on a source that names nothing, or a file that is not a mesh.
    """
    found: list[Path] = []
    for source in sources:
        text = str(source)
        path = Path(text)
        if any(c in text for c in "*?[") and not path.exists():  # a file may hold "[" too
            matches = [Path(m) for m in sorted(glob.glob(text, recursive=True))]
            meshes = [m for m in matches if m.is_file() and m.suffix.lower() in SUPPORTED_SUFFIXES]
            if not meshes:
                raise GrasptuneError(f"the pattern {text!r} matches no mesh file")
            found += meshes
        elif path.is_dir():
            meshes = _meshes_in(path)
            if not meshes:
                raise GrasptuneError(
                    f"the folder {path} holds no mesh file ({', '.join(SUPPORTED_SUFFIXES)}), "
                    "nor do its subfolders"
                )
            found += meshes
        elif path.suffix.lower() in LIST_SUFFIXES and path.is_file():
            found += _listed(path)
        elif path.is_file():
            if path.suffix.lower() not in SUPPORTED_SUFFIXES:
                raise GrasptuneError(
                    f"{path} is not a mesh file ({', '.join(SUPPORTED_SUFFIXES)}) or an object "
                    f"list ({', '.join(LIST_SUFFIXES)})"
                )
            found.append(path)
        else:
            raise GrasptuneError(f"object source not found: {path}")
    if not found:
        raise GrasptuneError("no objects given")
    return found


def _listed(path: Path) -> list[Path]:
    """The mesh files a list file names (a folder's as on the command line), relative paths
    taken from the list's folder."""
    try:
        lines = path.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise GrasptuneError(f"cannot read the object list {path}: {exc}") from None
    files = []
    for number, line in enumerate(lines, start=1):
        entry = COMMENT.split(line, maxsplit=1)[0].strip()
        if not entry:
            continue
        listed = Path(entry) if Path(entry).is_absolute() else path.parent / entry
        if listed.is_dir():  # a folder, as on the command line
            meshes = _meshes_in(listed)
            if not meshes:
                raise GrasptuneError(f"{path}, line {number}: the folder {listed} holds no mesh")
            files += meshes
            continue
        if not listed.is_file():
            raise GrasptuneError(f"{path}, line {number}: {listed} does not exist")
        if listed.suffix.lower() not in SUPPORTED_SUFFIXES:
            raise GrasptuneError(f"{path}, line {number}: {listed} is not a mesh file")
        files.append(listed)
    if not files:
        raise GrasptuneError(f"the object list {path} names no file")
    return files


#: The second column's title in a masses CSV's header row (``name,mass_kg``).
HEADER_WORDS = re.compile(r"mass|kg|weight", re.IGNORECASE)


def read_masses(path: str | Path) -> dict[str, float]:
    """``name → mass`` (kg) from a CSV of ``name,mass_kg`` rows (a first row whose second
    field names the column, such as ``mass_kg``, is a header and skipped).

    Raises:
        GrasptuneError: on an unreadable file, a row without two fields, a mass that is not a
            positive number, or a name given twice.
    """
    path = Path(path)
    try:
        rows = list(csv.reader(path.read_text().splitlines()))
    except (OSError, UnicodeDecodeError) as exc:
        raise GrasptuneError(f"cannot read the masses file {path}: {exc}") from None
    masses: dict[str, float] = {}
    for number, row in enumerate(rows, start=1):
        cells = [c.strip() for c in row]
        if not cells or not any(cells) or cells[0].startswith("#"):
            continue
        if len(cells) < 2:
            raise GrasptuneError(f"{path}, line {number}: expected name,mass_kg, got {row}")
        try:
            mass = float(cells[1])
        except ValueError:
            if number == 1 and HEADER_WORDS.search(cells[1]):
                continue  # a header: name,mass_kg
            raise GrasptuneError(
                f"{path}, line {number}: the mass {cells[1]!r} is not a number"
            ) from None
        low, high = MASS_RANGE
        if not (low <= mass <= high):
            raise GrasptuneError(
                f"{path}, line {number}: the mass must be in [{low:g}, {high:g}] kg, got {mass:g}"
            )
        if cells[0] in masses:
            raise GrasptuneError(f"{path}, line {number}: {cells[0]} is given twice")
        masses[cells[0]] = mass
    return masses


def unmatched_masses(objects: list[BatchObject], masses: dict[str, float]) -> list[str]:
    """The names of ``masses`` that no object of the batch has (a typo leaves that object at
    the default density)."""
    names = {o.name for o in objects}
    return sorted(name for name in masses if name not in names)


def object_names(files: list[Path]) -> list[str]:
    """A unique name for each of ``files`` (distinct files): its stem, or, for files sharing a
    stem, the folders of its path that the others of that stem do not share (those at the start
    and at the end of the paths that all of them share left out), then the stem, joined by
    ``-``: ``ycb/002_master_chef_can/google_16k/textured.obj`` and
    ``ycb/003_cracker_box/google_16k/textured.obj`` are ``002_master_chef_can-textured`` and
    ``003_cracker_box-textured``.

    Raises:
        GrasptuneError: when two files still get one name.
    """
    by_stem: dict[str, list[int]] = {}
    for i, path in enumerate(files):
        by_stem.setdefault(path.stem, []).append(i)
    names = [path.stem for path in files]
    for stem, group in by_stem.items():
        if len(group) < 2:
            continue
        folders = [Path(os.path.abspath(files[i])).parent.parts for i in group]
        start = _shared_length(folders)
        end = _shared_length([f[start:][::-1] for f in folders])
        for i, parts in zip(group, folders):
            names[i] = "-".join([*parts[start : len(parts) - end], stem])
    seen: dict[str, Path] = {}
    for name, path in zip(names, files):
        if name in seen:
            raise GrasptuneError(
                f"{seen[name]} and {path} have the same name {name!r}; their datasets would "
                "collide: rename one"
            )
        seen[name] = path
    return names


def _shared_length(sequences: list[tuple[str, ...]]) -> int:
    """How many leading items all of ``sequences`` share."""
    shortest = min(len(s) for s in sequences)
    for k in range(shortest):
        if len({s[k] for s in sequences}) > 1:
            return k
    return shortest


def batch_objects(
    sources: list[str | Path], masses: dict[str, float] | None = None
) -> list[BatchObject]:
    """The batch's objects: :func:`expand_sources`, each file once, named by
    :func:`object_names`, with their masses.

    Raises:
        GrasptuneError: when two files get one name.
    """
    files: list[Path] = []
    seen: set[Path] = set()
    for path in expand_sources(sources):
        if path.resolve() not in seen:  # the same file named twice counts once
            seen.add(path.resolve())
            files.append(path)
    masses = masses or {}
    return [
        BatchObject(name, path, masses.get(name)) for name, path in zip(object_names(files), files)
    ]
