"""The stages of ``grasptune run``: each one is a key (what its result depends on) and a body.

A stage body calls the same library function as the stage's own CLI verb, writes into the run
folder, and returns the files it wrote and its part of the summary. Bodies report progress
through :class:`RunHooks` and never print.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, Protocol

from grasptune import defaults
from grasptune.constants import MAX_TRIALS, PHYSICS_SETTINGS
from grasptune.errors import GrasptuneError
from grasptune.io.hashing import code_version, file_sha256
from grasptune.workflow.layout import RunLayout
from grasptune.workflow.state import RunState, stage_key, write_json_atomic

SIM_STAGE_OUTCOMES = "outcomes"
EVALUATED = ("before", "after")
"""The two models every evaluation trial runs: the base model and the fine-tuned one."""


class RunHooks(Protocol):
    """What a run tells its display."""

    def plan(self, stages: list[str]) -> None:
        """The stages this run goes through, in order (before the first one)."""

    def begin(self, stage: str, description: str) -> None:
        """A stage starts."""

    def advance(self, done: int, total: int | None = None) -> None:
        """Progress within the running stage: ``done`` of ``total`` units."""

    def finish(self, stage: str, status: str, wall_s: float) -> None:
        """A stage ran (``status`` "ran") or was up to date ("skipped"; ``wall_s`` of its run)."""

    def note(self, text: str) -> None:
        """Something the user should read (kept after the progress display)."""


class SilentHooks:
    """Hooks that show nothing (library use, tests)."""

    def plan(self, stages: list[str]) -> None:
        pass

    def begin(self, stage: str, description: str) -> None:
        pass

    def advance(self, done: int, total: int | None = None) -> None:
        pass

    def finish(self, stage: str, status: str, wall_s: float) -> None:
        pass

    def note(self, text: str) -> None:
        pass


@dataclass(frozen=True)
class RunConfig:
    """Settings of ``grasptune run`` (each is the default of the stage's own verb).

    Attributes:
        gripper: built-in gripper name or YAML spec path.
        num_grasps: distinct grasps to generate (and for the baseline).
        seed: seeds generation, fine-tuning and evaluation (trial t uses ``(seed, t)``).
        max_friction: generate's friction limit (None: 2.0, or a reconstruction's advice).
        spacing: generate's surface sample spacing, metres.
        units: units of the mesh files read (the input mesh and ``eval_object``): ``auto``,
            ``m`` or ``mm``, as ``generate --units``.
        baseline: also generate with the antipodal sampler, for the timing comparison.
        force_limit: finger force cap of the simulation, N (None: the gripper spec's).
        mass: object mass, kg (None: ``density`` × volume).
        density: object density, kg/m³ (None: the simulation default, 500).
        workers: simulation threads.
        ray: Ray address for the simulation ("auto", "local"), or None.
        base_model: model to fine-tune and to compare against (None: the shipped base model).
        epochs: fine-tuning epochs (None: ``finetune``'s default).
        scene_views: simulated table views of the object added to the fine-tuning data.
        rounds: chained fine-tunes sharing those views
            (:func:`grasptune.learn.stages.finetune_model`).
        trials: evaluation trials per model.
        ceiling: candidates executed per evaluation trial after each model's pick, for the
            ceiling and the ranking gap (:func:`grasptune.evaluation.trials.ceiling_order`).
        physics: the evaluation's physics, ``perturbed`` or ``nominal``
            (:mod:`grasptune.learn.variation`).
        eval_object: mesh to evaluate on (None: the input mesh; for captures, the true mesh a
            synthetic capture records, else the reconstruction).
        report_max_grasps: grasps drawn in the report's 3D view.
    """

    gripper: str = defaults.GRIPPER
    num_grasps: int = defaults.NUM_GRASPS
    seed: int = defaults.SEED
    max_friction: float | None = None
    spacing: float = defaults.SPACING
    units: str = defaults.MESH_UNITS
    baseline: bool = defaults.BASELINE
    force_limit: float | None = None
    mass: float | None = None
    density: float | None = None
    workers: int = defaults.SIM_WORKERS
    ray: str | None = None
    base_model: Path | None = None
    epochs: int | None = None
    scene_views: int = defaults.SCENE_VIEWS
    rounds: int = defaults.FINETUNE_ROUNDS
    trials: int = defaults.TRIALS
    ceiling: int = defaults.RUN_CEILING
    physics: str = defaults.PHYSICS
    eval_object: Path | None = None
    report_max_grasps: int = defaults.REPORT_MAX_GRASPS

    def __post_init__(self) -> None:
        if self.num_grasps < 1:
            raise GrasptuneError(f"--num-grasps must be at least 1, got {self.num_grasps}")
        if not 1 <= self.trials <= MAX_TRIALS:
            raise GrasptuneError(
                f"--trials must be between 1 and {MAX_TRIALS:,}, got {self.trials:,}"
            )
        if self.ceiling < 0:
            raise GrasptuneError(f"--ceiling must be 0 or more, got {self.ceiling}")
        if self.physics not in PHYSICS_SETTINGS:
            raise GrasptuneError(
                f"--physics must be one of {', '.join(PHYSICS_SETTINGS)}, got {self.physics!r}"
            )
        from grasptune.learn.stages import check_rounds

        check_rounds(self.rounds, self.scene_views)
        if self.epochs is not None and self.epochs < 1:
            raise GrasptuneError(f"--epochs must be at least 1, got {self.epochs}")
        if self.report_max_grasps < 1:
            raise GrasptuneError(f"--report-max-grasps must be positive: {self.report_max_grasps}")


def check_run(config: RunConfig) -> None:
    """Every option, input and model a run uses, checked before its first stage.

    Each stage checks its own settings when it starts, which for ``finetune`` or ``evaluate``
    is minutes into a run; here they are all made up front, in the order of the stages: the
    gripper and generate's options, the simulation's (and a Ray address,
    :func:`grasptune.distributed.check_ray`), the fine-tuning's and its base model (loaded: a
    file that is no model is refused now), and the evaluation's object and settings.
    """
    from types import SimpleNamespace

    from grasptune.distributed import check_ray
    from grasptune.evaluation.trials import EvaluateConfig
    from grasptune.gripper import load_gripper
    from grasptune.learn.model import load_default_or
    from grasptune.pipeline import GenerateConfig

    load_gripper(config.gripper)
    friction = defaults.MAX_FRICTION if config.max_friction is None else config.max_friction
    GenerateConfig(
        gripper=config.gripper,
        num_grasps=config.num_grasps,
        seed=config.seed,
        max_friction=friction,
        mass=config.mass,
        spacing=config.spacing,
        units=config.units,
    )
    if config.mass is not None and config.density is not None:
        raise GrasptuneError("give the object's --mass or its --density, not both")
    settings = SimpleNamespace(config=config)  # what the stages' config builders read
    _simulate_config(settings)
    check_ray(config.ray)
    _train_config(settings)
    _data_options(settings)
    load_default_or(config.base_model)
    if config.eval_object is not None:
        _check_eval_object(Path(config.eval_object))
    EvaluateConfig(
        trials=config.trials,
        seed=config.seed,
        gripper=config.gripper,
        mass=config.mass,
        density=config.density,
        ceiling=config.ceiling,
        physics=config.physics,
    )


def _check_eval_object(path: Path) -> None:
    """Refuse an ``--eval-object`` that is missing or neither a mesh nor a dataset."""
    from grasptune.io.mesh import SUPPORTED_SUFFIXES

    if not path.is_file():
        raise GrasptuneError(f"--eval-object {path} not found")
    if path.suffix.lower() not in (*SUPPORTED_SUFFIXES, ".h5", ".hdf5"):
        raise GrasptuneError(
            f"--eval-object {path} is neither a mesh ({', '.join(SUPPORTED_SUFFIXES)}) nor a "
            "grasptune dataset (.h5)"
        )


@dataclass
class RunContext:
    """What every stage reads: where things are, the settings, what has finished.

    Attributes:
        layout: the run folder's file names.
        config: the run's settings.
        state: finished stages (``run.json``).
        hooks: the display.
        source: the input as given: a mesh file or a capture folder/file.
        captures: whether ``source`` is a capture.
        force: every stage is redone from scratch (``--force``): no checkpoint or finished
            trial is reused.
    """

    layout: RunLayout
    config: RunConfig
    state: RunState
    hooks: RunHooks
    source: Path
    captures: bool
    force: bool = False

    @property
    def mesh(self) -> Path:
        """The mesh the grasps are generated on: the input, or its reconstruction."""
        return self.layout.mesh if self.captures else self.source

    def rel(self, path: Path) -> str:
        return self.layout.relative(path)


@dataclass(frozen=True)
class StageOutput:
    """A stage body's result: the files it wrote and its part of the summary."""

    outputs: list[Path]
    result: dict[str, Any]


@dataclass(frozen=True)
class Stage:
    """A named stage: ``key(ctx)`` says what its result depends on, ``body(ctx)`` makes it."""

    name: str
    description: str
    key: Callable[[RunContext], str]
    body: Callable[[RunContext], StageOutput]
    enabled: Callable[[RunContext], bool] = lambda ctx: True


def _capture_sha(source: Path) -> str:
    """Hash of every file of a capture folder (names and bytes, in sorted order)."""
    folder = source if source.is_dir() else source.parent
    digest = hashlib.sha256()
    for path in sorted(p for p in folder.rglob("*") if p.is_file()):
        digest.update(str(path.relative_to(folder)).encode())
        digest.update(file_sha256(path).encode())
    return digest.hexdigest()


def _progress(ctx: RunContext) -> Callable[[int, int], None]:
    return lambda done, total: ctx.hooks.advance(done, total)


# --- reconstruct -----------------------------------------------------------------------------


def _reconstruct_key(ctx: RunContext) -> str:
    return stage_key(
        {"stage": "reconstruct", "capture": _capture_sha(ctx.source), "v": code_version()}
    )


def _reconstruct(ctx: RunContext) -> StageOutput:
    from grasptune.reconstruct.fusion import FusionConfig
    from grasptune.reconstruct.observed import observed_path
    from grasptune.reconstruct.output import reconstruct_file

    result = reconstruct_file(
        ctx.source, ctx.layout.mesh, FusionConfig(), _progress(ctx), overwrite=True
    )
    for note in result.notes:
        ctx.hooks.note(f"reconstruct: {note}")
    written = [result.out, result.sidecar, observed_path(result.out)]
    return StageOutput(
        [path for path in written if path.is_file()],
        {
            "frames": result.frames,
            "faces": result.faces,
            "watertight": result.watertight,
            "volume_m3": result.volume,
            "extents_m": [float(e) for e in result.extents],
            "timings": result.timings,
        },
    )


# --- generate and the baseline ---------------------------------------------------------------


def _generate_config(ctx: RunContext, method: str):
    from grasptune.pipeline import GenerateConfig, default_max_friction

    max_friction = ctx.config.max_friction
    if max_friction is None:
        max_friction, _ = default_max_friction(ctx.mesh)
    return GenerateConfig(
        gripper=ctx.config.gripper,
        method=method,
        num_grasps=ctx.config.num_grasps,
        seed=ctx.config.seed,
        max_friction=max_friction,
        mass=ctx.config.mass,
        spacing=ctx.config.spacing,
        units=ctx.config.units,
    )


def _mesh_sha(ctx: RunContext) -> str:
    if ctx.captures:
        return ctx.state.output_sha("reconstruct", ctx.rel(ctx.layout.mesh))
    return file_sha256(ctx.source)


def _generation_key(ctx: RunContext, method: str) -> str:
    config = _generate_config(ctx, method)
    return stage_key(
        {"stage": method, "mesh": _mesh_sha(ctx), "config": asdict(config), "v": code_version()}
    )


WARM_UP_GRASPS = 50
"""Grasps of each untimed warm-up generation (see :func:`_warm_up`)."""

_warmed_up = False


def _warm_up(ctx: RunContext) -> None:
    """Once per process, an untimed 50-grasp generation with each method.

    A process's first generations pay one-time costs (loading the numba kernels and Embree,
    first allocations of the dense region samples). Without a warm-up of both methods they fall
    on whichever runs first: ``benchmarks/run.py`` printed 1.0 s for the method against 0.5 s for
    the baseline with a warm-up of the first method only (commit ``b67073f``), 0.57 s against
    0.55 s with both (``640392c``). Stage wall times include the warm-up;
    the compared generation timings do not.
    """
    global _warmed_up
    if _warmed_up:
        return
    from grasptune.pipeline import generate

    for method in ("orientation", "antipodal"):
        warm = ctx.layout.root / f".warm-up-{method}.h5"
        config = replace(_generate_config(ctx, method), num_grasps=WARM_UP_GRASPS)
        try:
            generate(ctx.mesh, warm, config, overwrite=True)
        finally:
            warm.unlink(missing_ok=True)
    _warmed_up = True


def _generation(ctx: RunContext, method: str, out: Path) -> StageOutput:
    """Generate with ``method`` into ``out`` (after :func:`_warm_up` when the baseline is on)."""
    from grasptune.pipeline import generate

    config = _generate_config(ctx, method)
    if ctx.config.baseline:
        _warm_up(ctx)
    result = generate(ctx.mesh, out, config, _progress(ctx), overwrite=True)
    for note in result.notes:
        ctx.hooks.note(f"{method}: {note}")
    if result.exhausted:
        ctx.hooks.note(
            f"{method}: only {result.funnel['kept']} distinct grasps exist for this object "
            f"and gripper (asked for {config.num_grasps})"
        )
    return StageOutput(
        [out],
        {
            "method": method,
            "num_grasps": int(result.funnel["kept"]),
            "funnel": result.funnel,
            "timings": result.timings,
            "sample_s": float(result.timings.get("sample", 0.0)),
            "wall_s": float(result.timings["total"]),
            "max_friction": config.max_friction,
        },
    )


# --- simulate --------------------------------------------------------------------------------


def _simulate_config(ctx: RunContext):
    from grasptune.sim.protocol import SimProtocol
    from grasptune.sim.runner import SimulateConfig

    return SimulateConfig(
        protocol=SimProtocol(force_limit=ctx.config.force_limit),
        mass=ctx.config.mass,
        density=ctx.config.density,
        workers=ctx.config.workers,
        ray=ctx.config.ray,
    )


def _simulate_key(ctx: RunContext) -> str:
    config = _simulate_config(ctx)
    return stage_key(
        {
            "stage": "simulate",
            "dataset": ctx.state.output_sha("generate", ctx.rel(ctx.layout.dataset)),
            "protocol": config.protocol.to_dict(),
            "mass": config.mass,
            "density": config.density,
            "v": code_version(),
        }
    )


def _simulate(ctx: RunContext) -> StageOutput:
    from grasptune.sim.runner import simulate

    result = simulate(
        ctx.layout.dataset, _simulate_config(ctx), _progress(ctx), overwrite=True, status=None
    )
    outcomes = result.outcomes
    if result.resumed:
        ctx.hooks.note(f"simulate: {result.resumed} trials read from the checkpoint")
    return StageOutput(
        [ctx.layout.dataset],
        {
            "group": result.group,
            "trials": len(outcomes),
            "held": int(outcomes.held.sum()),
            "held_rate": result.held_rate,
            SIM_STAGE_OUTCOMES: {k: int(v) for k, v in outcomes.reasons().items()},
            "trials_per_second": result.trials_per_second,
            "num_parts": result.num_parts,
            "timings": result.timings,
        },
    )


# --- finetune --------------------------------------------------------------------------------


def base_model_path(ctx: RunContext) -> Path:
    from grasptune.learn.model import default_model_path

    return Path(ctx.config.base_model) if ctx.config.base_model else default_model_path()


def _train_config(ctx: RunContext):
    from grasptune.learn.train import FINETUNE_DEFAULTS

    epochs = ctx.config.epochs or FINETUNE_DEFAULTS.epochs
    return replace(FINETUNE_DEFAULTS, epochs=epochs, seed=ctx.config.seed)


def _data_options(ctx: RunContext):
    from grasptune.learn.stages import DataOptions

    return DataOptions(labels="auto", scene_views=ctx.config.scene_views, seed=ctx.config.seed)


def _finetune_key(ctx: RunContext) -> str:
    from grasptune.learn.train import config_dict

    base = base_model_path(ctx)
    if not base.is_file():
        raise GrasptuneError(f"base model {base} not found")
    return stage_key(
        {
            "stage": "finetune",
            "dataset": ctx.state.output_sha("simulate", ctx.rel(ctx.layout.dataset)),
            "base": file_sha256(base),
            "train": config_dict(_train_config(ctx)),
            "seed": ctx.config.seed,
            "data": asdict(_data_options(ctx)),
            "rounds": ctx.config.rounds,
            "v": code_version(),
        }
    )


def _finetune(ctx: RunContext) -> StageOutput:
    from grasptune.learn.stages import Callbacks, finetune_model

    config = _train_config(ctx)
    epochs = config.epochs

    def on_batch(done: int, total: int) -> None:
        ctx.hooks.advance(done, total)

    def on_epoch(record: dict) -> None:
        val = record.get("val") or {}
        ctx.hooks.note(
            f"finetune: epoch {record['epoch']}/{epochs} loss {record['train_loss']:.3f}"
            + (f", val bal.acc {val['balanced_accuracy']:.3f}" if val else "")
        )

    result = finetune_model(
        [ctx.layout.dataset],
        ctx.layout.model,
        base=base_model_path(ctx),
        train_config=config,
        data=_data_options(ctx),
        rounds=ctx.config.rounds,
        overwrite=True,
        callbacks=Callbacks(on_batch=on_batch, on_epoch=on_epoch),
    )
    return StageOutput(
        [ctx.layout.model],
        {
            "base_model": str(base_model_path(ctx)),
            "epochs": epochs,
            "scene_views": ctx.config.scene_views,
            "rounds": ctx.config.rounds,
            "wall_s": result.wall_s,
            "class_counts": result.meta["class_counts"],
            "history": result.history,
        },
    )


# --- evaluate --------------------------------------------------------------------------------


def evaluation_object(ctx: RunContext) -> tuple[Path, str]:
    """The mesh the evaluation grasps, and why that one."""
    if ctx.config.eval_object is not None:
        return Path(ctx.config.eval_object), "given with --eval-object"
    if not ctx.captures:
        return ctx.source, "the input mesh"
    from grasptune.reconstruct.capture import read_capture

    source = (read_capture(ctx.source).scene or {}).get("source")
    if source and Path(source).is_file():
        return Path(source), "the true mesh the synthetic capture was rendered from"
    return ctx.layout.mesh, "the reconstruction (no true mesh known; pass --eval-object)"


def _evaluation_units(ctx: RunContext) -> str:
    """The units the evaluation reads its mesh in: ``--units`` for the files the user gave (the
    input mesh, ``--eval-object``); a capture's true mesh or its reconstruction is read as
    ``generate`` would read it by default."""
    if ctx.captures and ctx.config.eval_object is None:
        return defaults.MESH_UNITS
    return ctx.config.units


def _evaluate_key(ctx: RunContext) -> str:
    return stage_key({**_trial_settings(ctx), "trials": ctx.config.trials})


def _trial_settings(ctx: RunContext) -> dict:
    """What the evaluation's trials depend on: everything but their number (trial t is seeded by
    ``(seed, t)`` alone, so the first trials of a run with more or fewer are the same)."""
    obj, _ = evaluation_object(ctx)
    return {
        "stage": "evaluate",
        "object": file_sha256(obj),
        "base": file_sha256(base_model_path(ctx)),
        "model": ctx.state.output_sha("finetune", ctx.rel(ctx.layout.model)),
        "seed": ctx.config.seed,
        "gripper": ctx.config.gripper,
        "mass": ctx.config.mass,
        "density": ctx.config.density,
        "ceiling": ctx.config.ceiling,
        "physics": ctx.config.physics,
        # only when given, so that the runs made before the option keep their evaluation
        **({"units": ctx.config.units} if ctx.config.units != defaults.MESH_UNITS else {}),
        "v": code_version(),
    }


def _finished_evaluation(ctx: RunContext, key: str) -> dict[str, list[dict]]:
    """The first ``trials`` trials of the run's finished evaluation (``evaluation.json``) if its
    trials were run with the settings ``key`` (:func:`_trial_settings`) and are as the run wrote
    them (:func:`_records_digest`), so that a run asked for more trials runs only the new ones
    (empty if none, other settings or records changed since)."""
    try:
        finished = json.loads(ctx.layout.evaluation.read_text())
        if finished.get("trial_settings") != key:
            return {}
        records = {name: finished["results"][name]["records"] for name in EVALUATED}
        if finished.get("records_sha256") != _records_digest(records):
            return {}
    except (OSError, json.JSONDecodeError, AttributeError, KeyError, TypeError):
        return {}
    return {name: trials[: ctx.config.trials] for name, trials in records.items()}


def _records_digest(records: dict[str, list[dict]]) -> str:
    """sha256 of an evaluation's records (model name → trial records), as JSON."""
    return hashlib.sha256(json.dumps(records, sort_keys=True).encode()).hexdigest()


def _partial_evaluation(path: Path, key: str) -> dict[str, list[dict]]:
    """Trials of an interrupted evaluation with the same key (empty if none or another key).

    The file holds a header line ``{"key": ...}`` and one line per finished trial,
    ``{"before": record, "after": record}``; a torn last line (killed mid-write) is ignored.
    """
    if not path.is_file():
        return {}
    rows: list[dict] = []
    try:
        lines = path.read_text().splitlines()
        if not lines or json.loads(lines[0]).get("key") != key:
            return {}
        for line in lines[1:]:
            row = json.loads(line)
            if not all(isinstance(row.get(name), dict) for name in EVALUATED):
                break
            rows.append(row)
    except (OSError, json.JSONDecodeError, AttributeError):
        pass
    if not rows:
        return {}
    return {name: [row[name] for row in rows] for name in EVALUATED}


def _evaluate(ctx: RunContext) -> StageOutput:
    from grasptune.evaluation.statistics import paired_comparison
    from grasptune.evaluation.trials import EvaluateConfig, evaluate_object, load_evaluation_object
    from grasptune.learn.model import load_model
    from grasptune.plan.scoring import NetworkScorer

    obj, why = evaluation_object(ctx)
    key = stage_key(_trial_settings(ctx))
    partial = ctx.layout.root / ".evaluation.partial.jsonl"
    completed = {} if ctx.force else _partial_evaluation(partial, key)
    if completed:
        completed = {name: records[: ctx.config.trials] for name, records in completed.items()}
        ctx.hooks.note(f"evaluate: {len(completed['before'])} trial(s) read from the checkpoint")
    elif not ctx.force:
        completed = _finished_evaluation(ctx, key)
        if completed:
            ctx.hooks.note(
                f"evaluate: {len(completed['before'])} trial(s) read from the last evaluation"
            )
    rows = [dict(zip(EVALUATED, pair)) for pair in zip(*(completed.get(n, []) for n in EVALUATED))]
    from grasptune.io.dataset import atomic_path

    with atomic_path(partial) as tmp:  # an interrupt here keeps the finished trials
        tmp.write_text("".join(json.dumps(r) + "\n" for r in [{"key": key}, *rows]))
    base = load_model(base_model_path(ctx))
    tuned = load_model(ctx.layout.model)
    scorers = {"before": NetworkScorer(base.model), "after": NetworkScorer(tuned.model)}
    config = EvaluateConfig(
        trials=ctx.config.trials,
        seed=ctx.config.seed,
        gripper=ctx.config.gripper,
        mass=ctx.config.mass,
        density=ctx.config.density,
        ceiling=ctx.config.ceiling,
        physics=ctx.config.physics,
    )
    pending: dict[str, dict] = {}
    done = len(completed.get("before", []))
    ctx.hooks.advance(done, config.trials)

    def on_trial(name: str, trial: int, record: dict) -> None:
        scorer = record.pop("scorer")
        pending[scorer] = record
        if len(pending) == len(scorers):
            with open(partial, "a") as handle:
                handle.write(json.dumps(pending) + "\n")
            pending.clear()
            ctx.hooks.advance(trial + 1, config.trials)

    mesh = load_evaluation_object(obj, _evaluation_units(ctx))
    results = evaluate_object(
        mesh, scorers, config, name=obj.stem, on_trial=on_trial, completed=completed or None
    )
    write_json_atomic(
        ctx.layout.evaluation,
        {
            "object": obj.stem,
            "object_path": str(obj),
            "object_why": why,
            "trials": config.trials,
            "seed": config.seed,
            "ceiling_k": config.ceiling,
            "physics": config.physics,
            "trial_settings": key,
            "records_sha256": _records_digest(
                {name: results[name]["records"] for name in EVALUATED}
            ),
            "paired": paired_comparison(results["before"]["records"], results["after"]["records"]),
            "models": {"before": str(base_model_path(ctx)), "after": str(ctx.layout.model)},
            "results": results,
        },
        indent=1,
    )
    partial.unlink(missing_ok=True)
    summaries = {
        name: {k: v for k, v in summary.items() if k != "records"}
        for name, summary in results.items()
    }
    return StageOutput(
        [ctx.layout.evaluation],
        {
            "object": str(obj),
            "object_why": why,
            "trials": config.trials,
            "seed": config.seed,
            "ceiling_k": config.ceiling,
            "physics": config.physics,
            "paired": paired_comparison(results["before"]["records"], results["after"]["records"]),
            "base_model": str(base_model_path(ctx)),
            **summaries,
        },
    )


# --- report ----------------------------------------------------------------------------------


def _report_key(ctx: RunContext) -> str:
    upstream = {name: rec.key for name, rec in ctx.state.stages.items() if name != "report"}
    return stage_key({"stage": "report", "upstream": upstream, "max": ctx.config.report_max_grasps})


def _report(ctx: RunContext) -> StageOutput:
    from grasptune.report import write_report

    path = write_report(ctx.layout.root, max_grasps=ctx.config.report_max_grasps)
    return StageOutput([path], {"bytes": path.stat().st_size})


STAGE_LIST: tuple[Stage, ...] = (
    Stage(
        "reconstruct",
        "fusing the RGB-D frames",
        _reconstruct_key,
        _reconstruct,
        enabled=lambda ctx: ctx.captures,
    ),
    Stage(
        "generate",
        "generating grasps (orientation sampling)",
        lambda ctx: _generation_key(ctx, "orientation"),
        lambda ctx: _generation(ctx, "orientation", ctx.layout.dataset),
    ),
    Stage(
        "baseline",
        "antipodal baseline",
        lambda ctx: _generation_key(ctx, "antipodal"),
        lambda ctx: _generation(ctx, "antipodal", ctx.layout.baseline),
        enabled=lambda ctx: ctx.config.baseline,
    ),
    Stage("simulate", "simulating grasp trials", _simulate_key, _simulate),
    Stage("finetune", "fine-tuning", _finetune_key, _finetune),
    Stage("evaluate", "evaluating before/after", _evaluate_key, _evaluate),
    Stage("report", "writing the report", _report_key, _report),
)


def timed(body: Callable[[RunContext], StageOutput], ctx: RunContext) -> tuple[StageOutput, float]:
    """Run a stage body; returns its output and wall time, s."""
    started = time.perf_counter()
    output = body(ctx)
    return output, time.perf_counter() - started
