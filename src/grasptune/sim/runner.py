"""Simulating every grasp of a dataset: chunks of trials, run locally or as Ray tasks, resumable.

The trials of a dataset are cut into chunks of ``chunk_trials``. Locally the chunks run one after
another in this process, each batched over ``workers`` threads by the engine; with a Ray address
each chunk is a Ray task (one per CPU of the cluster) that rebuilds the scene from its recipe.
After every finished chunk the results so far are saved to a checkpoint beside the dataset
(``.<file>.<protocol>.partial.npz``), so an interrupted run continues where it stopped; the
checkpoint is keyed by everything that decides the outcomes, and a stale one is ignored.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from grasptune import defaults
from grasptune.distributed import check_ray, finished, ray_session
from grasptune.errors import GrasptuneError
from grasptune.gripper import GripperSpec
from grasptune.io.hashing import file_sha256
from grasptune.sim.decompose import ConvexParts, DecompositionOptions
from grasptune.sim.protocol import SimProtocol
from grasptune.sim.scene import ObjectInertia
from grasptune.types import FAILURE_REASONS, TrialOutcomes

OUTCOME_FIELDS = ("failure", "close_shift", "close_rotation", "slip", "slip_rotation", "sim_time")


@dataclass(frozen=True)
class SimulateConfig:
    """Options of ``grasptune simulate``."""

    protocol: SimProtocol = field(default_factory=SimProtocol)
    mass: float | None = None
    """Object mass, kg; None uses ``density``."""
    density: float | None = None
    """Object density, kg/m^3; None (and no mass) uses :data:`grasptune.defaults.DENSITY`."""
    workers: int = defaults.SIM_WORKERS
    ray: str | None = None
    """Ray address ("auto" for a running cluster, "local" to start one here), or None."""
    chunk_trials: int = 512
    batch: int = 256
    decomposition: DecompositionOptions = field(default_factory=DecompositionOptions)
    limit: int | None = None
    """Simulate only the first ``limit`` grasps (for quick looks); None simulates all."""

    def __post_init__(self) -> None:
        if not (1 <= self.workers <= 256):
            raise GrasptuneError(f"--workers must be in [1, 256], not {self.workers}")
        if self.chunk_trials < 1 or self.batch < 1:
            raise GrasptuneError("chunk and batch sizes must be positive")
        if self.limit is not None and self.limit < 1:
            raise GrasptuneError(f"--limit must be positive, not {self.limit}")


@dataclass(frozen=True)
class SceneRecipe:
    """What a worker needs to rebuild the trial scene (picklable, small)."""

    parts: list[np.ndarray]
    inertia: ObjectInertia
    gripper: GripperSpec
    protocol: SimProtocol

    @property
    def key(self) -> str:
        """Hash of everything the scene is built from (its identity across processes)."""
        digest = hashlib.sha256()
        for part in self.parts:
            digest.update(np.ascontiguousarray(part).tobytes())
        payload = {
            "mass": self.inertia.mass,
            "com": self.inertia.com.tolist(),
            "inertia": self.inertia.inertia.tolist(),
            "protocol": self.protocol.to_dict(),
            "gripper": self.gripper.to_dict(),
        }
        digest.update(json.dumps(payload, sort_keys=True).encode())
        return digest.hexdigest()

    def build(self):
        from grasptune.sim.scene import build_scene

        return build_scene(
            ConvexParts(self.parts, 0.0, True, ""), self.inertia, self.gripper, self.protocol
        )


@dataclass(frozen=True)
class SimulateResult:
    path: Path
    group: str
    outcomes: TrialOutcomes
    score: np.ndarray
    timings: dict
    num_parts: int
    decomposition_seconds: float
    decomposition_cached: bool
    resumed: int
    """Trials read from a checkpoint instead of being simulated in this run."""
    trials_per_second: float
    steps_per_second: float
    mass: float = float("nan")
    """The object's simulated mass, kg."""
    density: float = float("nan")
    """kg/m^3."""
    mass_from: str = ""
    """Where the mass came from: ``--mass``, the dataset, or the default density."""
    notes: tuple[str, ...] = ()
    """What the user should know about the simulated object (an open mesh's mass)."""

    @property
    def held_rate(self) -> float:
        return float(self.outcomes.held.mean()) if len(self.outcomes) else 0.0


def result_name(protocol: SimProtocol, mass: float | None, density: float | None) -> str:
    """Name of the result group: ``<protocol>_<force>N``, plus a short hash of every other
    setting that differs from the defaults (friction, thresholds, mass, ...), so that runs with
    different settings never share a group or a checkpoint. ``protocol`` carries the force cap
    used (:meth:`SimProtocol.for_gripper`)."""
    default = SimProtocol(force_limit=protocol.force_limit, name=protocol.name)
    changed = {k: v for k, v in protocol.to_dict().items() if getattr(default, k) != v}
    if mass is not None:
        changed["mass"] = mass
    elif density != defaults.DENSITY:
        changed["density"] = density
    if not changed:
        return protocol.group_name
    digest = hashlib.sha256(json.dumps(changed, sort_keys=True).encode()).hexdigest()[:8]
    return f"{protocol.group_name}_{digest}"


def _checkpoint_path(dataset: Path, group: str, n: int, n_all: int) -> Path:
    """The checkpoint beside ``dataset``: one for the whole set, one per ``--limit`` (so that a
    quick look with ``--limit`` does not replace the whole run's finished chunks)."""
    first = f".first{n}" if n < n_all else ""
    return dataset.with_name(f".{dataset.name}.{group}{first}.partial.npz")


def _run_key(dataset_sha: str, recipe: SceneRecipe, n: int, chunk: int) -> str:
    """Identity of a run for its checkpoint: inputs, trial count, chunking, the code that runs it
    (:func:`~grasptune.io.hashing.code_version`) and MuJoCo's version."""
    import mujoco

    from grasptune.io.hashing import code_version

    payload = [dataset_sha, recipe.key, n, chunk, code_version(), mujoco.__version__]
    return hashlib.sha256(json.dumps(payload).encode()).hexdigest()


class _Checkpoint:
    """Finished chunks of one run, saved atomically after each chunk."""

    def __init__(self, path: Path, key: str, n: int, num_chunks: int):
        self.path, self.key = path, key
        self.done = np.zeros(num_chunks, dtype=bool)
        self.arrays = {
            f: np.zeros(n, dtype=np.int8 if f == "failure" else float) for f in OUTCOME_FIELDS
        }
        if path.is_file():
            with contextlib.suppress(OSError, KeyError, ValueError), np.load(path) as data:
                if str(data["key"]) == key and len(data["done"]) == num_chunks:
                    self.done = data["done"].copy()
                    self.arrays = {f: data[f].copy() for f in OUTCOME_FIELDS}

    def store(self, chunk: int, rows: slice, outcomes: TrialOutcomes) -> None:
        for f in OUTCOME_FIELDS:
            self.arrays[f][rows] = getattr(outcomes, f)
        self.done[chunk] = True
        tmp = self.path.with_name(f"{self.path.name}.{os.getpid()}.tmp.npz")
        try:
            np.savez(tmp, key=self.key, done=self.done, **self.arrays)
            os.replace(tmp, self.path)
        except BaseException as exc:  # an interrupt too: no temporary file is left behind
            with contextlib.suppress(OSError):
                tmp.unlink()
            if not isinstance(exc, OSError):
                raise

    def outcomes(self) -> TrialOutcomes:
        failure = self.arrays["failure"]
        return TrialOutcomes(held=failure == 0, **self.arrays)

    def remove(self) -> None:
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()


def _chunk_task(recipe: SceneRecipe, setup, threads: int, batch: int):
    """Run one chunk; the Ray task body (module-level so that it pickles by reference)."""
    from grasptune.sim.engine import RolloutEngine

    return RolloutEngine(threads=threads, batch=batch).run(_scene_cached(recipe), setup)


_SCENES: dict[str, object] = {}


def _scene_cached(recipe: SceneRecipe):
    """The compiled scene of ``recipe``, built once per worker process and content hash."""
    key = recipe.key
    if key not in _SCENES:
        _SCENES.clear()
        _SCENES[key] = recipe.build()
    return _SCENES[key]


def simulate(
    dataset: str | Path,
    config: SimulateConfig,
    progress: Callable[[int, int], None] | None = None,
    *,
    overwrite: bool = False,
    status: Callable[[str], None] | None = None,
) -> SimulateResult:
    """Simulate the grasps of ``dataset`` and add ``/scores/sim/<protocol>`` to it.

    Everything is checked before any work: the file (read whole: :func:`verify`), that its
    folder can take the updated copy, the options and a Ray address (:func:`check_ray`). The
    dataset is locked while it is simulated (:func:`grasptune.locking.exclusive`).
    """
    from grasptune.locking import exclusive

    dataset = Path(dataset)
    _check_writable(dataset)
    check_ray(config.ray)
    with exclusive(dataset, "grasptune simulate"):
        return _simulate(dataset, config, progress, overwrite=overwrite, status=status)


def _check_writable(dataset: Path) -> None:
    """Refuse a dataset whose folder cannot take the updated copy (written beside it)."""
    from grasptune.io.paths import folder_writable

    folder = dataset.absolute().parent
    if dataset.is_file() and not folder_writable(folder):
        raise GrasptuneError(
            f"cannot add simulation results to {dataset}: its folder {folder} is not writable "
            "(the results are written to a copy beside it); copy the dataset somewhere writable"
        )


def _simulate(
    dataset: Path,
    config: SimulateConfig,
    progress: Callable[[int, int], None] | None,
    *,
    overwrite: bool,
    status: Callable[[str], None] | None,
) -> SimulateResult:
    """:func:`simulate`'s work, with the dataset locked."""
    from grasptune.io.dataset import (
        read_gripper,
        read_mesh,
        read_scores,
        sim_groups,
        verify,
        write_sim_scores,
    )
    from grasptune.pipeline import StepTimer
    from grasptune.sim.decompose import decompose
    from grasptune.sim.scene import object_inertia
    from grasptune.sim.scoring import rescore
    from grasptune.sim.trial import make_setup

    started = time.perf_counter()
    timer = StepTimer()
    say = status or (lambda _msg: None)
    with timer("load"):
        verify(dataset)  # the results are added to a copy of the whole file: no damage copied
        mesh = read_mesh(dataset)
        gripper = read_gripper(dataset)
        scores = read_scores(dataset)
    protocol = config.protocol.for_gripper(gripper)
    if config.density is not None and config.mass is not None:
        raise GrasptuneError("give the object's --mass or its --density, not both")
    mass = config.mass
    mass_from = "--mass" if mass is not None else "--density"
    if mass is None and config.density is None:
        mass = mesh.metadata.get("mass")  # the dataset's, when generate recorded one
        mass_from = "the dataset's mass" if mass is not None else "the default density"
    density = (
        None
        if mass is not None
        else (defaults.DENSITY if config.density is None else config.density)
    )
    group = result_name(protocol, mass, density)
    if group in sim_groups(dataset) and not overwrite:
        raise GrasptuneError(
            f"{dataset} already holds simulation results '{group}'; use --overwrite to replace them"
        )
    n_all = len(scores["poses"])
    if n_all == 0:
        raise GrasptuneError(f"{dataset} holds no grasps to simulate")
    n = min(n_all, config.limit or n_all)
    try:
        inertia = object_inertia(mesh, mass=mass, density=density)
    except GrasptuneError as exc:
        raise GrasptuneError(f"{exc} (the mass: {mass_from})") from None
    say(f"decomposing {mesh.metadata.get('name', 'object')} into convex parts")
    with timer("decompose"):
        parts = decompose(mesh, config.decomposition)
    recipe = SceneRecipe(parts.vertices, inertia, gripper, protocol)
    with timer("scene"):
        scene = recipe.build()
        setup = make_setup(scores["poses"][:n], scores["finger_travel"][:n], gripper.max_opening)
    chunk = config.chunk_trials
    bounds = [(a, min(a + chunk, n)) for a in range(0, n, chunk)]
    key = _run_key(file_sha256(dataset), recipe, n, chunk)
    checkpoint = _Checkpoint(_checkpoint_path(dataset, group, n, n_all), key, n, len(bounds))
    resumed = int(sum(b - a for (a, b), d in zip(bounds, checkpoint.done) if d))
    if progress:
        progress(resumed, n)
    todo = [i for i, d in enumerate(checkpoint.done) if not d]
    engine_timings: dict[str, float] = {}
    mujoco_warnings = None  # counted by the local engine; Ray workers do not report them
    say(f"simulating {n - resumed} trials ({resumed} from a checkpoint)")
    sim_start = time.perf_counter()
    with timer("simulate"):
        if config.ray:
            _run_ray(config, recipe, setup, bounds, todo, checkpoint, progress, resumed)
        else:
            from grasptune.sim.engine import RolloutEngine

            engine = RolloutEngine(threads=config.workers, batch=config.batch)
            done = resumed
            for i in todo:
                a, b = bounds[i]

                def tick(k: int) -> None:
                    nonlocal done
                    done += k
                    if progress:
                        progress(done, n)

                outcomes = engine.run(scene, setup.take(slice(a, b)), progress=tick)
                checkpoint.store(i, slice(a, b), outcomes)
            engine_timings = {f"simulate.{k}": v for k, v in engine.timings.items()}
            mujoco_warnings = engine.warnings
    sim_seconds = time.perf_counter() - sim_start
    outcomes = checkpoint.outcomes()
    score = rescore(
        scores["min_friction"][:n], scores["asymmetry_weight"][:n], outcomes, gripper.max_opening
    )
    if n < n_all:  # grasps past --limit were not simulated: not held, score 0, marked as such
        outcomes, score = _pad(outcomes, score, n_all)
    ran = np.zeros(n, dtype=bool)
    for i in todo:
        ran[slice(*bounds[i])] = True
    steps = float(outcomes.sim_time[:n][ran].sum()) / protocol.timestep
    trials_per_second = ran.sum() / sim_seconds if sim_seconds > 0 else 0.0
    steps_per_second = steps / sim_seconds if sim_seconds > 0 else 0.0
    with timer("write"):
        timings = {**timer.steps, **engine_timings, "total": time.perf_counter() - started}
        attrs = {
            "protocol": protocol.to_dict(),
            "failure_reasons": list(FAILURE_REASONS),
            "outcomes": outcomes.take(slice(0, n)).reasons(),
            "simulated": n,
            "mass": inertia.mass,
            "density": inertia.density,
            "friction": protocol.friction,
            "com": inertia.com,
            "inertia": inertia.inertia,
            "decomposition": {
                "parts": len(parts),
                "seconds": parts.seconds,
                "cached": parts.cached,
                "key": parts.key,
                "options": asdict(config.decomposition),
            },
            "engine": {
                "name": "ray" if config.ray else "mujoco-rollout",
                "workers": config.workers,
            },
            "timings": timings,
            "trials_per_second": trials_per_second,
            "steps_per_second": steps_per_second,
            "mujoco_warnings": -1 if mujoco_warnings is None else mujoco_warnings,
            "held_rate": float(outcomes.held[:n].mean()),
            "score_formula": "held * (1 - mu_min / 2) * asymmetry_weight * "
            "max(0, 1 - (close_shift + slip) / W)",
        }
        arrays = {
            "held": outcomes.held,
            **{f: getattr(outcomes, f) for f in OUTCOME_FIELDS},
            "score": score,
        }
        write_sim_scores(dataset, group, arrays, attrs, overwrite=overwrite)
        checkpoint.remove()
    timings = {**timer.steps, **engine_timings, "total": time.perf_counter() - started}
    return SimulateResult(
        path=dataset,
        group=group,
        outcomes=outcomes.take(slice(0, n)),
        score=score[:n],
        timings=timings,
        num_parts=len(parts),
        decomposition_seconds=parts.seconds,
        decomposition_cached=parts.cached,
        resumed=resumed,
        trials_per_second=trials_per_second,
        steps_per_second=steps_per_second,
        mass=inertia.mass,
        density=inertia.density,
        mass_from=mass_from,
        notes=() if mesh.is_watertight else (OPEN_MESH_NOTE,),
    )


#: An open mesh's volume, centre of mass and inertia are not those of a solid.
OPEN_MESH_NOTE = (
    "the mesh is not closed: its volume, centre of mass and inertia, and so the simulated "
    "object's mass (from a density) and how it hangs in the hand, are those of an open surface "
    "and may be far off; close the mesh (and give --mass) for a simulation to trust"
)


def _pad(outcomes: TrialOutcomes, score: np.ndarray, n_all: int):
    n = len(outcomes)
    extra = n_all - n
    unsimulated = TrialOutcomes(
        held=np.zeros(extra, dtype=bool),
        failure=np.full(extra, -1, dtype=np.int8),
        close_shift=np.full(extra, np.nan),
        close_rotation=np.full(extra, np.nan),
        slip=np.full(extra, np.nan),
        slip_rotation=np.full(extra, np.nan),
        sim_time=np.zeros(extra),
    )
    return TrialOutcomes.concatenate([outcomes, unsimulated]), np.concatenate(
        [score, np.zeros(extra)]
    )


def _run_ray(config, recipe, setup, bounds, todo, checkpoint, progress, resumed: int) -> None:
    with ray_session(config.ray, config.workers, "simulate --ray") as ray:
        task = ray.remote(num_cpus=1)(_chunk_task)
        recipe_ref = ray.put(recipe)
        pending = {
            task.remote(recipe_ref, setup.take(slice(*bounds[i])), 1, config.batch): i for i in todo
        }
        done, n = resumed, bounds[-1][1]
        for i, ref in finished(ray, pending):
            checkpoint.store(i, slice(*bounds[i]), ray.get(ref))
            done += bounds[i][1] - bounds[i][0]
            if progress:
                progress(done, n)
