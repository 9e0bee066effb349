"""A batch of objects: each object a task (Ray, or a local loop), results written by the driver,
a resumable manifest.

The batch folder holds ``<name>.h5`` per object (and ``<name>_antipodal.h5`` with the
baseline), ``manifest.json`` (per object: status, the mesh's and the datasets' SHA-256, mass,
counts, times, the error of a failed object) and ``batch_summary.json``. An object counts as
done when its manifest entry says so for the same mesh bytes, mass and settings and its files
are there with the recorded hashes; a re-run does only the rest (failed objects included). The
manifest is rewritten atomically after every object, so an interrupted batch loses at most the
objects in flight, and a Ray task retried after its worker died is written once.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from grasptune import defaults
from grasptune.batch.objects import BatchObject
from grasptune.batch.task import ObjectJob, ObjectResult, run_object
from grasptune.errors import GrasptuneError
from grasptune.pipeline import GenerateConfig
from grasptune.sim.runner import SimulateConfig

MANIFEST = "manifest.json"
SUMMARY = "batch_summary.json"
FORMAT = "grasptune-batch"
TASK_RETRIES = 3
"""Times Ray runs an object's task again when its worker dies (node lost, process killed)."""


@dataclass(frozen=True)
class BatchConfig:
    """Settings of a batch: every object gets the same ones (and its own mass).

    Attributes:
        generate: generation settings.
        simulate: simulation settings, or None not to simulate.
        baseline: also generate each object with the antipodal baseline.
        ray: Ray address (``local``, ``auto``, ``HOST:PORT``), or None for the local loop.
        workers: simulation threads of the local loop, and CPUs of a ``local`` Ray.
    """

    generate: GenerateConfig
    simulate: SimulateConfig | None
    baseline: bool = False
    ray: str | None = None
    workers: int = defaults.SIM_WORKERS

    def __post_init__(self) -> None:
        if self.baseline and self.generate.method == "antipodal":
            raise GrasptuneError(
                "--baseline adds the antipodal sampler's datasets, and --method antipodal "
                "already makes them: drop one"
            )

    def gripper_file(self) -> tuple[str, bytes] | None:
        """The YAML gripper spec's file name and bytes, or None for a built-in gripper."""
        path = Path(self.generate.gripper)
        if path.suffix not in (".yaml", ".yml") and not path.exists():
            return None
        try:
            return path.name, path.read_bytes()
        except OSError as exc:
            reason = exc.strerror or exc
            raise GrasptuneError(f"cannot read gripper spec {path}: {reason}") from None

    def key(self) -> str:
        """Hash of every setting that decides the datasets (not where or how they run): a YAML
        gripper spec by its content, so that an edited spec is run again."""
        from grasptune.io.hashing import code_version

        spec = self.gripper_file()
        generate = {k: v for k, v in asdict(self.generate).items() if k != "mass"}
        if spec is not None:  # by its content, not by how its path was spelled
            generate["gripper"] = spec[0]
        settings = {
            "generate": generate,
            "gripper_spec": None if spec is None else _sha256(spec[1]),
            "simulate": None
            if self.simulate is None
            else {k: v for k, v in asdict(self.simulate).items() if k not in ("workers", "ray")},
            "baseline": self.baseline,
            "code": code_version(),
        }
        text = json.dumps(settings, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class BatchResult:
    """What a batch did: per object its manifest entry, and the totals."""

    out: Path
    entries: dict[str, dict[str, Any]]
    ran: list[str]
    skipped: list[str]
    seconds: float

    @property
    def failed(self) -> list[str]:
        return [n for n, e in self.entries.items() if e["status"] == "failed"]


ProgressFn = Callable[[int, int, str, dict | None], None]
"""``progress(done, total, name, entry)``: after each object (``entry`` None when skipped)."""


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def read_manifest(out: Path) -> dict[str, Any]:
    """The batch folder's manifest (an empty one when there is none)."""
    path = out / MANIFEST
    if not path.is_file():
        return {"format": FORMAT, "version": 1, "objects": {}}
    try:
        manifest = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise GrasptuneError(f"cannot read the batch manifest {path}: {exc}") from None
    if manifest.get("format") != FORMAT:
        raise GrasptuneError(f"{path} is not a grasptune batch manifest")
    return manifest


def _write_json(path: Path, data: dict) -> None:
    from grasptune.io.dataset import atomic_path

    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data, indent=1) + "\n")


def _is_done(entry: dict | None, obj: BatchObject, mesh_sha: str, key: str, out: Path) -> bool:
    if not entry or entry.get("status") != "done":
        return False
    if entry.get("mesh_sha256") != mesh_sha or entry.get("given_mass") != obj.mass:
        return False
    if entry.get("config_key") != key:
        return False
    for name, digest in entry.get("files", {}).items():
        path = out / name
        if not path.is_file() or _sha256(path.read_bytes()) != digest:
            return False
    return True


def run_batch(
    objects: list[BatchObject],
    out: str | Path,
    config: BatchConfig,
    progress: ProgressFn | None = None,
) -> BatchResult:
    """Run every object not done yet; write its files and manifest entry as it finishes.

    The folder is locked meanwhile (:func:`grasptune.locking.exclusive`): a second batch into
    it fails at once.

    Raises:
        GrasptuneError: on an unusable batch folder or Ray address (before any work), or when
            another batch holds the folder.
    """
    from grasptune.locking import exclusive

    with exclusive(Path(out), "grasptune batch"):
        return _run_batch(objects, out, config, progress)


def _run_batch(
    objects: list[BatchObject],
    out: str | Path,
    config: BatchConfig,
    progress: ProgressFn | None,
) -> BatchResult:
    """:func:`run_batch`'s work, with the folder locked."""
    from grasptune.distributed import check_ray
    from grasptune.gripper import load_gripper
    from grasptune.io.hashing import code_version
    from grasptune.io.paths import folder_writable

    started = time.perf_counter()
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise GrasptuneError(f"--out must be a folder, and {out} is a file")
    load_gripper(config.generate.gripper)  # a typo is one error, not a failure per object
    check_ray(config.ray, "batch --ray")
    out.mkdir(parents=True, exist_ok=True)
    if not folder_writable(out):
        raise GrasptuneError(f"cannot write to the batch folder {out}: permission denied")
    manifest = read_manifest(out)
    key = config.key()
    gripper_file = config.gripper_file()
    version = code_version()
    _check_baseline_names(objects, config.baseline)
    jobs: list[ObjectJob] = []
    skipped: list[str] = []
    unreadable: list[ObjectResult] = []  # failed before any work: recorded, the rest go on
    meshes: dict[str, str] = {}
    for obj in objects:
        try:
            data, beside = _object_files(obj.path)
        except GrasptuneError as exc:  # e.g. a URDF without its mesh or with no mass
            unreadable.append(ObjectResult(obj.name, error=str(exc)))
            meshes[obj.name] = ""
            continue
        meshes[obj.name] = _sha256(data + b"".join(beside[k] for k in sorted(beside)))
        if _is_done(manifest["objects"].get(obj.name), obj, meshes[obj.name], key, out):
            skipped.append(obj.name)
            continue
        # The files' bytes are read again when the job starts (:func:`_with_files`): a batch
        # of thousands of scans holds only those of the jobs in flight.
        jobs.append(
            ObjectJob(
                obj.name,
                obj.path.suffix.lower(),
                b"",
                obj.mass,
                config.generate,
                _local_simulate(config),
                config.baseline,
                version,
                str(obj.path.resolve()),
                {},
                gripper_file,
            )
        )
    sources = {o.name: o for o in objects}
    total = len(objects)
    done = 0
    for name in skipped:
        done += 1
        if progress:
            progress(done, total, name, None)
    ran: list[str] = []

    def finish(result: ObjectResult) -> None:
        nonlocal done
        previous = manifest["objects"].get(result.name) or {}
        entry = _store(out, result, sources[result.name], meshes[result.name], key)
        if entry["status"] == "failed":
            entry["error"] += _remove_stale(out, previous)
        manifest["objects"][result.name] = entry
        manifest["config_key"] = key
        _write_json(out / MANIFEST, manifest)
        ran.append(result.name)
        done += 1
        if progress:
            progress(done, total, result.name, entry)

    for result in unreadable:
        finish(result)
    if config.ray and jobs:
        _run_ray(jobs, config, finish)
    else:
        for job in jobs:
            loaded = _with_files(job)
            finish(loaded if isinstance(loaded, ObjectResult) else run_object(loaded))
    entries = {
        o.name: manifest["objects"][o.name] for o in objects if o.name in manifest["objects"]
    }
    result = BatchResult(out, entries, ran, skipped, time.perf_counter() - started)
    _write_json(out / SUMMARY, summary(result))
    return result


def _check_baseline_names(objects: list[BatchObject], baseline: bool) -> None:
    """Refuse a batch where one object's baseline dataset (``<name>_antipodal.h5``) would be
    another object's dataset."""
    if not baseline:
        return
    by_name = {o.name: o for o in objects}
    for obj in objects:
        other = by_name.get(f"{obj.name}_antipodal")
        if other is not None:
            raise GrasptuneError(
                f"with --baseline, the baseline dataset of {obj.path} would be "
                f"{other.name}.h5, the dataset of {other.path}: rename one"
            )


def _referenced_files(path: Path) -> dict[str, bytes]:
    """The files an object file needs beside it (a URDF's mesh), by path relative to it."""
    if path.suffix.lower() != ".urdf":
        return {}
    import os

    from grasptune.io.urdf import read_urdf

    mesh = read_urdf(path).mesh_path
    relative = os.path.relpath(mesh, path.parent)
    if relative.startswith(".."):
        raise GrasptuneError(
            f"{path} names the mesh {mesh} outside its folder; a batch object's files must lie "
            "in the URDF's folder or below it"
        )
    return {relative: mesh.read_bytes()}


def _local_simulate(config: BatchConfig) -> SimulateConfig | None:
    """The simulation settings a task runs with: the local loop's threads, one for Ray."""
    if config.simulate is None:
        return None
    return replace(config.simulate, workers=1 if config.ray else config.workers, ray=None)


def _remove_stale(out: Path, previous: dict) -> str:
    """Remove the datasets an earlier run of a now failed object wrote (they belong to another
    input or other settings, and a folder's ``*.h5`` should hold only current objects); returns
    what to add to the failure's message."""
    removed = []
    for name in previous.get("files") or {}:
        path = out / name
        if path.is_file():
            path.unlink()
            removed.append(name)
    return f" (removed {', '.join(removed)} of an earlier run)" if removed else ""


def _store(out: Path, result: ObjectResult, obj: BatchObject, mesh_sha: str, key: str) -> dict:
    """Write a result's files (atomically) and return its manifest entry: ``given_mass`` is
    the batch's (``--masses``), ``mass`` the one the datasets record (the batch's, else the
    object file's, e.g. a URDF's; None: the default density)."""
    from grasptune.io.dataset import atomic_path

    entry: dict[str, Any] = {
        "source": str(obj.path),
        "mesh_sha256": mesh_sha,
        "given_mass": obj.mass,
        "mass": obj.mass,
        "config_key": key,
        "finished": time.strftime("%Y-%m-%dT%H:%M:%S"),
    }
    if result.error is not None:
        return {**entry, "status": "failed", "error": result.error}
    files = {}
    try:
        for name, data in result.files.items():
            with atomic_path(out / name) as tmp:
                tmp.write_bytes(data)
            files[name] = _sha256(data)
    except OSError as exc:
        return {**entry, "status": "failed", "error": f"cannot write {name}: {exc}"}
    held_rate = (
        None if result.held is None or not result.simulated else result.held / result.simulated
    )
    return {
        **entry,
        "mass": result.mass,
        "status": "done",
        "files": files,
        "grasps": result.grasps,
        "held": result.held,
        "simulated": result.simulated,
        "held_rate": held_rate,
        "seconds": {k: round(v, 3) for k, v in result.seconds.items()},
        "notes": list(result.notes),
    }


def _object_files(path: Path) -> tuple[bytes, dict[str, bytes]]:
    """An object file's bytes and those of the files beside it that it names
    (:func:`_referenced_files`); raises :class:`GrasptuneError` when one cannot be read."""
    try:
        return path.read_bytes(), _referenced_files(path)
    except OSError as exc:
        raise GrasptuneError(f"cannot read {path}: {exc.strerror or exc}") from None


def _with_files(job: ObjectJob) -> ObjectJob | ObjectResult:
    """``job`` with its files' bytes, read now, or the failure to read them (a file went away
    since the batch started)."""
    try:
        mesh, beside = _object_files(Path(job.source))
    except GrasptuneError as exc:
        return ObjectResult(job.name, error=str(exc))
    return replace(job, mesh=mesh, beside=beside)


#: Ray tasks in flight per CPU of the cluster: enough to keep every CPU busy while the driver
#: writes results, few enough that the driver and the object store hold only their files.
TASKS_PER_CPU = 2


def _run_ray(jobs: list[ObjectJob], config: BatchConfig, finish: Callable) -> None:
    """Each job a Ray task (1 CPU, retried when its worker dies); results in finishing order,
    at most :data:`TASKS_PER_CPU` per CPU of the cluster in flight."""
    from grasptune.distributed import finished, ray_session

    with ray_session(config.ray, config.workers, "batch --ray") as ray:
        task = ray.remote(num_cpus=1, max_retries=TASK_RETRIES)(run_object)
        window = max(2, TASKS_PER_CPU * int(ray.cluster_resources().get("CPU", 1)))
        queue = iter(jobs)

        def refill(pending: dict) -> None:
            while len(pending) < window:
                job = next(queue, None)
                if job is None:
                    return
                loaded = _with_files(job)
                if isinstance(loaded, ObjectResult):
                    finish(loaded)
                else:
                    pending[task.remote(loaded)] = job.name

        for name, ref in finished(ray, {}, refill):
            try:
                result = ray.get(ref)
            except Exception as exc:
                reason = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
                result = ObjectResult(
                    name, error=f"the Ray task failed: {type(exc).__name__} {reason}"
                )
            finish(result)


def summary(result: BatchResult) -> dict:
    """The batch's summary: totals and one row per object."""
    rows = []
    for name, e in result.entries.items():
        rows.append(
            {
                "object": name,
                "status": e["status"],
                "grasps": e.get("grasps"),
                "held_rate": e.get("held_rate"),
                "seconds": (e.get("seconds") or {}).get("total"),
                "error": e.get("error"),
            }
        )
    done = [r for r in rows if r["status"] == "done"]
    return {
        "format": "grasptune-batch-summary",
        "objects": len(rows),
        "done": len(done),
        "failed": len(rows) - len(done),
        "ran": len(result.ran),
        "skipped": len(result.skipped),
        "seconds": round(result.seconds, 3),
        "objects_per_hour": round(3600 * len(result.ran) / result.seconds, 1)
        if result.ran and result.seconds > 0
        else None,
        "rows": rows,
    }
