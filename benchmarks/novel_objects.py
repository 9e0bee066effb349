"""Objects for the fine-tuning benchmarks: the shared YCB scans with their published masses, and
procedurally generated objects from pybullet's ``random_urdfs`` (never in any training set).

Nothing here is redistributed: the pybullet objects are read from the pybullet wheel that pip
downloads into ``benchmarks/results/`` (``pip download pybullet==3.2.7 --no-deps``), each an OBJ
with a URDF giving its scale and mass.
"""

from __future__ import annotations

import re
import subprocess
import sys
import zipfile
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
SHARED_OBJECTS = REPO_ROOT.parent / "shared" / "objects"
PYBULLET_VERSION = "3.2.7"
#: pybullet random objects used as novel objects (about 9-15 cm across, 3 cm thick; 100 g each).
PYBULLET_OBJECTS = ("pybullet_000", "pybullet_003", "pybullet_009")


def shared_masses(folder: Path = SHARED_OBJECTS) -> dict[str, float]:
    """Published YCB masses from ``MASSES.md`` beside the scans, kg (objects without one left
    out: they use the simulation's default density)."""
    masses = {}
    for line in (folder / "MASSES.md").read_text().splitlines():
        match = re.match(r"\|\s*([\w-]+)\s*\|\s*([\d.]+)\s*\|", line)
        if match:
            masses[match.group(1)] = float(match.group(2)) / 1000.0
    return masses


def pybullet_object(name: str, work: Path) -> tuple[Path, float]:
    """An OBJ (scaled to metres by its URDF) and its URDF mass (kg) for ``pybullet_NNN``."""
    import trimesh

    number = name.removeprefix("pybullet_")
    out = work / f"{name}.obj"
    urdf = work / f"{name}.urdf"
    if not out.exists():
        wheel = _wheel(work)
        with zipfile.ZipFile(wheel) as archive:
            root = f"pybullet_data/random_urdfs/{number}/{number}"
            urdf.write_bytes(archive.read(root + ".urdf"))
            raw = work / f"{name}.raw.obj"
            raw.write_bytes(archive.read(root + ".obj"))
        text = urdf.read_text()
        scale = float(re.search(r'scale="([\d.eE+-]+)', text).group(1))
        mesh = trimesh.load(raw, force="mesh")
        mesh.apply_scale(scale)
        mesh.export(out)
        raw.unlink()
    mass = float(re.search(r'<mass value="([\d.eE+-]+)"', urdf.read_text()).group(1))
    return out, mass


def _wheel(work: Path) -> Path:
    found = sorted(work.glob(f"pybullet-{PYBULLET_VERSION}-*.whl"))
    if found:
        return found[0]
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "download",
            f"pybullet=={PYBULLET_VERSION}",
            "--no-deps",
            "-d",
            str(work),
            "-q",
        ],
        check=True,
    )
    return sorted(work.glob(f"pybullet-{PYBULLET_VERSION}-*.whl"))[0]


def object_file(name: str, work: Path) -> tuple[Path, float | None]:
    """A benchmark object's mesh file and mass (kg; None: use a density)."""
    if name.startswith("pybullet_"):
        return pybullet_object(name, work)
    return SHARED_OBJECTS / f"{name}.obj", shared_masses().get(name)


def fleet(work: Path, count: int) -> list[Path]:
    """The URDFs of ``count`` pybullet ``random_urdfs`` objects, the lowest numbers first and the
    novel objects of :data:`PYBULLET_OBJECTS` left out, extracted with their OBJs into
    ``work/fleet/NNN/``."""
    held_out = {name.removeprefix("pybullet_") for name in PYBULLET_OBJECTS}
    folder = work / "fleet"
    urdfs = []
    with zipfile.ZipFile(_wheel(work)) as archive:
        numbers = sorted(
            {
                Path(name).parent.name
                for name in archive.namelist()
                if name.startswith("pybullet_data/random_urdfs/") and name.endswith(".urdf")
            }
            - held_out
        )[:count]
        for number in numbers:
            for suffix in (".urdf", ".obj"):
                target = folder / number / f"{number}{suffix}"
                if not target.exists():
                    target.parent.mkdir(parents=True, exist_ok=True)
                    root = f"pybullet_data/random_urdfs/{number}/{number}"
                    target.write_bytes(archive.read(root + suffix))
            urdfs.append(folder / number / f"{number}.urdf")
    return urdfs
