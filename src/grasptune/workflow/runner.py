"""``grasptune run``: every stage for one object in one run folder, skipping finished work.

:func:`run_object` runs the stages of :data:`~grasptune.workflow.stages.STAGE_LIST` in order.
A stage whose key and outputs are unchanged (:meth:`RunState.up_to_date`) is skipped; any other
runs, and records itself in ``run.json`` when it finishes. After every stage ``summary.json`` is
rewritten from the stages' recorded results (layout in :mod:`grasptune.workflow.layout`), so
it always describes the finished part of the run.
"""

from __future__ import annotations

import json
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from grasptune.errors import GrasptuneError
from grasptune.io.hashing import code_version, file_sha256
from grasptune.io.mesh import SUPPORTED_SUFFIXES as MESH_SUFFIXES
from grasptune.locking import exclusive
from grasptune.workflow.layout import SUMMARY_VERSION, RunLayout
from grasptune.workflow.stages import (
    STAGE_LIST,
    RunConfig,
    RunContext,
    RunHooks,
    SilentHooks,
    base_model_path,
    check_run,
    timed,
)
from grasptune.workflow.state import RunState, write_json_atomic

CAPTURE_FILES = ("capture.json", "transforms.json")


def input_kind(source: Path) -> str:
    """``mesh`` or ``captures`` (a folder, or its ``capture.json`` / ``transforms.json``)."""
    if not source.exists():
        raise GrasptuneError(f"input not found: {source}")
    if source.is_dir() or source.name in CAPTURE_FILES:
        return "captures"
    if source.suffix.lower() in MESH_SUFFIXES:
        return "mesh"
    raise GrasptuneError(
        f"{source} is neither a mesh ({', '.join(MESH_SUFFIXES)}) nor a capture folder"
    )


def object_name(source: Path) -> str:
    """The run's object name: a mesh's stem, or the capture folder's name."""
    if source.is_dir():
        return source.resolve().name
    if source.name in CAPTURE_FILES:
        return source.resolve().parent.name
    return source.stem


def _prepare(source: Path, run_dir: Path) -> RunLayout:
    if run_dir.exists() and not run_dir.is_dir():
        raise GrasptuneError(f"--out {run_dir} is a file, not a run folder")
    layout = RunLayout(run_dir.resolve(), object_name(source))
    try:
        layout.root.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise GrasptuneError(f"cannot create {run_dir}: {exc.strerror or exc}") from None
    summary = layout.summary
    if summary.exists():
        try:
            previous = json.loads(summary.read_text()).get("object")
        except (OSError, ValueError, AttributeError):
            previous = None
        if previous not in (None, layout.name):
            raise GrasptuneError(
                f"{run_dir} is the run folder of '{previous}', not of '{layout.name}'; "
                "choose another --out"
            )
    return layout


def run_object(
    source: str | Path,
    run_dir: str | Path,
    config: RunConfig | None = None,
    hooks: RunHooks | None = None,
    *,
    force: bool = False,
) -> dict[str, Any]:
    """Run (or resume) every stage for one object; returns the summary written to the folder.

    Args:
        source: a mesh file, or a capture folder (or its ``capture.json`` / ``transforms.json``).
        run_dir: the run folder (created if missing).
        config: settings (defaults: :class:`RunConfig`).
        hooks: progress display (default: none).
        force: redo every stage even when it is up to date.
    """
    started = time.perf_counter()
    source = Path(source)
    kind = input_kind(source)
    config = config or RunConfig()
    hooks = hooks or SilentHooks()
    check_run(config)  # every option, the base model and a Ray address, before any stage
    layout = _prepare(source, Path(run_dir))
    with exclusive(layout.root, "grasptune run"):
        return _run_stages(source, layout, config, hooks, force, kind == "captures", started)


def _run_stages(
    source: Path,
    layout: RunLayout,
    config: RunConfig,
    hooks: RunHooks,
    force: bool,
    captures: bool,
    started: float,
) -> dict[str, Any]:
    """:func:`run_object`'s stages, with the run folder locked."""
    state = RunState.load(layout.state)
    ctx = RunContext(layout, config, state, hooks, source.resolve(), captures, force)
    statuses: dict[str, str] = {}
    stages = [stage for stage in STAGE_LIST if stage.enabled(ctx)]
    hooks.plan([stage.name for stage in stages])
    for stage in stages:
        key = stage.key(ctx)
        if not force and state.up_to_date(stage.name, key):
            statuses[stage.name] = "skipped"
            hooks.finish(stage.name, "skipped", state.stages[stage.name].wall_s)
            continue
        if not force and (reason := state.redo_reason(stage.name, key)):
            hooks.note(f"{stage.name}: redone: {reason}")
        state.forget(stage.name)
        hooks.begin(stage.name, stage.description)
        if stage.name == "report":
            _write_summary(ctx, statuses, time.perf_counter() - started)
        output, wall_s = timed(stage.body, ctx)
        state.finish(stage.name, key, [ctx.rel(p) for p in output.outputs], wall_s, output.result)
        statuses[stage.name] = "ran"
        hooks.finish(stage.name, "ran", wall_s)
        _write_summary(ctx, statuses, time.perf_counter() - started)
    return _write_summary(ctx, statuses, time.perf_counter() - started)


def _write_summary(ctx: RunContext, statuses: dict[str, str], wall_s: float) -> dict[str, Any]:
    summary = build_summary(ctx, statuses, wall_s)
    write_json_atomic(ctx.layout.summary, summary)
    return summary


def build_summary(ctx: RunContext, statuses: dict[str, str], wall_s: float) -> dict[str, Any]:
    """The summary (schema in :mod:`grasptune.workflow.layout`) from the recorded stages."""
    layout, records = ctx.layout, ctx.state.stages

    def result(name: str) -> dict[str, Any] | None:
        record = records.get(name)
        return record.result if record is not None else None

    generated, baseline, sim = result("generate"), result("baseline"), result("simulate")
    training, evaluation = result("finetune"), result("evaluate")
    stages = {
        name: {"wall_s": records[name].wall_s, "status": statuses.get(name, "recorded")}
        for name in (s.name for s in STAGE_LIST)
        if name in records
    }
    files = {
        "dataset": layout.relative(layout.dataset),
        "baseline": layout.relative(layout.baseline) if baseline else None,
        "model": layout.relative(layout.model),
        "base_model": str(base_model_path(ctx)),
        "evaluation": layout.relative(layout.evaluation),
        "mesh": layout.relative(layout.mesh) if ctx.captures else None,
        "report": layout.relative(layout.report),
    }
    source = ctx.source
    return {
        "summary_version": SUMMARY_VERSION,
        "object": layout.name,
        "input": {
            "path": str(source),
            "kind": "captures" if ctx.captures else "mesh",
            "sha256": None if ctx.captures else file_sha256(source),
        },
        "gripper": ctx.config.gripper,
        "code_version": code_version(),
        "updated": datetime.now(UTC).isoformat(timespec="seconds"),
        "settings": _config_dict(ctx.config),
        "files": files,
        "stages": stages,
        "num_grasps": generated["num_grasps"] if generated else None,
        "funnel": generated["funnel"] if generated else None,
        "generate": (
            {"wall_s": generated["wall_s"], "sample_s": generated["sample_s"]}
            if generated
            else None
        ),
        "baseline": (
            {
                "num_grasps": baseline["num_grasps"],
                "wall_s": baseline["wall_s"],
                "sample_s": baseline["sample_s"],
                "funnel": baseline["funnel"],
            }
            if baseline
            else None
        ),
        "reconstruction": result("reconstruct"),
        "sim": (
            {k: sim[k] for k in ("group", "trials", "held", "outcomes", "trials_per_second")}
            if sim
            else None
        ),
        "held_rate": sim["held_rate"] if sim else None,
        "training": training,
        "evaluation": evaluation,
        "success_before": evaluation["before"]["success_rate"] if evaluation else None,
        "success_after": evaluation["after"]["success_rate"] if evaluation else None,
        "wall_s": wall_s,
    }


def _config_dict(config: RunConfig) -> dict[str, Any]:
    from dataclasses import asdict

    return {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(config).items()}
