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
        source: the mesh file's path on the driver (how errors name it).
        beside: files the object file refers to (a URDF's mesh), by path relative to it, and
            their bytes.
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
    """

    name: str
    files: dict[str, bytes] = field(default_factory=dict)
    error: str | None = None
    grasps: int = 0
    held: int | None = None
    simulated: int = 0
    seconds: dict[str, float] = field(default_factory=dict)
    notes: tuple[str, ...] = ()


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
    """``message`` with the worker's temporary copy of the mesh named by its source path."""
    import re

    pattern = r"\S*grasptune-batch-[^/\s]+/" + re.escape(f"{job.name}{job.suffix}")
    return re.sub(pattern, job.source or f"{job.name}{job.suffix}", message)


def _run(job: ObjectJob, started: float) -> ObjectResult:
    from grasptune.pipeline import generate
    from grasptune.sim.runner import simulate

    seconds: dict[str, float] = {}
    with tempfile.TemporaryDirectory(prefix="grasptune-batch-") as tmp:
        folder = Path(tmp)
        mesh = folder / f"{job.name}{job.suffix}"
        mesh.write_bytes(job.mesh)
        for relative, data in job.beside.items():
            (folder / relative).parent.mkdir(parents=True, exist_ok=True)
            (folder / relative).write_bytes(data)
        dataset = folder / f"{job.name}.h5"
        tick = time.perf_counter()
        made = generate(mesh, dataset, replace(job.generate, mass=job.mass))
        seconds["generate"] = time.perf_counter() - tick
        held, simulated = None, 0
        if job.simulate is not None:
            tick = time.perf_counter()
            config = replace(job.simulate, ray=None)
            result = simulate(dataset, config)
            seconds["simulate"] = time.perf_counter() - tick
            held, simulated = int(result.outcomes.held.sum()), len(result.outcomes)
        files = {dataset.name: dataset.read_bytes()}
        if job.baseline:
            tick = time.perf_counter()
            baseline = folder / f"{job.name}_antipodal.h5"
            generate(mesh, baseline, replace(job.generate, mass=job.mass, method="antipodal"))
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
    )
