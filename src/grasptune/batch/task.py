"""One object's work in a batch: generate, simulate, optionally the antipodal baseline.

:func:`run_object` is the body of a Ray task (module-level, so it pickles by reference) and of
the local loop alike. It works in a temporary folder of its own machine and returns the dataset
files' bytes, so that only the driver writes into the batch folder (a worker on another node
needs no shared file system) and a task that is retried after its worker died leaves nothing
behind.
"""

from __future__ import annotations

import tempfile
import time
import traceback
from dataclasses import dataclass, field, replace
from pathlib import Path

from grasptune.errors import GrasptuneError
from grasptune.pipeline import GenerateConfig
from grasptune.sim.runner import SimulateConfig


@dataclass(frozen=True)
class ObjectJob:
    """What a worker needs for one object (picklable).

    Attributes:
        name: the object's name; its datasets are ``<name>.h5`` (and ``<name>_antipodal.h5``).
        suffix: the mesh file's suffix (``.obj``, ...).
        mesh: the mesh file's bytes.
        mass: kg, or None.
        generate: the generation settings (its ``mass`` is replaced by ``mass``).
        simulate: the simulation settings, or None not to simulate.
        baseline: also generate with the antipodal baseline (not simulated).
        code_version: the driver's :func:`grasptune.io.hashing.code_version`.
        source: the mesh file's absolute path on the driver (how errors and the datasets
            name it).
        beside: files the object file refers to (a URDF's mesh), by path relative to it, and
            their bytes.
        gripper_file: a YAML gripper spec's file name and bytes (``generate.gripper`` is then
            its path on the driver), so that no worker node needs the file; None for a built-in
            gripper.
    """

    name: str
    suffix: str
    mesh: bytes
    mass: float | None
    generate: GenerateConfig
    simulate: SimulateConfig | None
    baseline: bool
    code_version: str
    source: str = ""
    beside: dict[str, bytes] = field(default_factory=dict)
    gripper_file: tuple[str, bytes] | None = None


@dataclass(frozen=True)
class ObjectResult:
    """A worker's answer for one object.

    Attributes:
        name: the object's name.
        files: dataset file name → its bytes (empty on failure).
        error: one line on failure, else None.
        grasps: grasps generated.
        held: grasps held in simulation (None without simulation).
        simulated: grasps simulated.
        seconds: time per step (generate, simulate, baseline, total).
        notes: the mesh loader's notes.
        mass: the mass the datasets record, kg (the batch's, else the object file's, e.g. a
            URDF's); None: none, so simulated at the default density.
    """

    name: str
    files: dict[str, bytes] = field(default_factory=dict)
    error: str | None = None
    grasps: int = 0
    held: int | None = None
    simulated: int = 0
    seconds: dict[str, float] = field(default_factory=dict)
    notes: tuple[str, ...] = ()
    mass: float | None = None


#: Prefix of a task's temporary folder; the process id follows it, so that the folders of
#: workers that were killed can be told from those of live ones (:func:`_remove_orphans`).
TEMP_PREFIX = "grasptune-batch-"


def run_object(job: ObjectJob) -> ObjectResult:
    """Generate (and simulate) one object; any failure is returned as ``error``, never raised,
    so one bad object does not stop the batch."""
    from grasptune.io.hashing import code_version

    started = time.perf_counter()
    here = code_version()
    if here != job.code_version:
        return ObjectResult(
            job.name,
            error=f"the worker runs grasptune {here}, the driver {job.code_version}: install the "
            "same version on every node",
        )
    try:
        return _run(job, started)
    except GrasptuneError as exc:
        return ObjectResult(job.name, error=_named(str(exc), job))
    except Exception as exc:
        where = traceback.extract_tb(exc.__traceback__)[-1]
        return ObjectResult(
            job.name,
            error=_named(
                f"{type(exc).__name__}: {exc} ({Path(where.filename).name}:{where.lineno})", job
            ),
        )


def _named(message: str, job: ObjectJob) -> str:
    """``message`` with the worker's temporary copies named by their source paths: the object
    file, and the files beside it (a URDF's mesh) by the source's folder."""
    import re

    folder = r"\S*grasptune-batch-[^/\s]+/"
    source = job.source or f"{job.name}{job.suffix}"
    message = re.sub(folder + re.escape(f"{job.name}{job.suffix}"), source, message)
    beside = f"{Path(source).parent}/" if job.source else ""
    return re.sub(folder, lambda _: beside, message)


def _remove_orphans() -> None:
    """Remove the temporary folders that tasks of processes no longer running left behind (a
    worker killed mid-task cannot remove its own)."""
    import os
    import shutil

    for folder in Path(tempfile.gettempdir()).glob(f"{TEMP_PREFIX}*-*"):
        pid = folder.name[len(TEMP_PREFIX) :].split("-", 1)[0]
        if not pid.isdigit() or int(pid) == os.getpid():
            continue
        try:
            os.kill(int(pid), 0)
        except ProcessLookupError:
            shutil.rmtree(folder, ignore_errors=True)
        except OSError:
            pass  # alive, another user's process


def _run(job: ObjectJob, started: float) -> ObjectResult:
    import os

    from grasptune.io.dataset import object_mass
    from grasptune.pipeline import generate
    from grasptune.sim.runner import simulate

    seconds: dict[str, float] = {}
    _remove_orphans()
    with tempfile.TemporaryDirectory(prefix=f"{TEMP_PREFIX}{os.getpid()}-") as tmp:
        folder = Path(tmp)
        mesh = folder / f"{job.name}{job.suffix}"
        mesh.write_bytes(job.mesh)
        for relative, data in job.beside.items():
            (folder / relative).parent.mkdir(parents=True, exist_ok=True)
            (folder / relative).write_bytes(data)
        settings = replace(job.generate, mass=job.mass)
        if job.gripper_file is not None:  # the driver's spec, whatever this node holds
            spec = folder / "gripper" / job.gripper_file[0]
            spec.parent.mkdir()
            spec.write_bytes(job.gripper_file[1])
            settings = replace(settings, gripper=str(spec))
        recorded = (job.source or str(mesh), job.generate.gripper)
        dataset = folder / f"{job.name}.h5"
        tick = time.perf_counter()
        made = generate(mesh, dataset, settings, recorded_as=recorded)
        seconds["generate"] = time.perf_counter() - tick
        held, simulated = None, 0
        if job.simulate is not None:
            tick = time.perf_counter()
            config = replace(job.simulate, ray=None)
            result = simulate(dataset, config)
            seconds["simulate"] = time.perf_counter() - tick
            held, simulated = int(result.outcomes.held.sum()), len(result.outcomes)
        files = {dataset.name: dataset.read_bytes()}
        mass = object_mass(dataset)
        if job.baseline:
            tick = time.perf_counter()
            baseline = folder / f"{job.name}_antipodal.h5"
            generate(mesh, baseline, replace(settings, method="antipodal"), recorded_as=recorded)
            seconds["baseline"] = time.perf_counter() - tick
            files[baseline.name] = baseline.read_bytes()
    seconds["total"] = time.perf_counter() - started
    return ObjectResult(
        job.name,
        files=files,
        grasps=len(made.min_friction),
        held=held,
        simulated=simulated,
        seconds=seconds,
        notes=tuple(made.notes),
        mass=mass,
    )
