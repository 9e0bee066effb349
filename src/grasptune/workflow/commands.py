"""CLI verb ``run``: one object from mesh (or captures) to an evaluated fine-tuned model.

:func:`register` adds it to the ``grasptune`` Typer app. One progress display covers every stage
(the run's stage count and the running stage's own progress); finished stages print one line
each, and the run ends with a summary table. Ctrl-C exits 130; a re-run skips every finished
stage and continues the interrupted one from its checkpoint where it has one.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from grasptune import defaults
from grasptune.console import (
    exit_on_interrupt,
    stderr_console,
    success_table,
    summary_notes,
)


class ConsoleHooks:
    """Drives one rich progress display: an overall bar over the stages and the stage's bar."""

    def __init__(self, bar, console):
        self.bar = bar
        self.console = console
        self.overall = bar.add_task("run", total=None)
        self.current = bar.add_task("", total=None, visible=False)

    def plan(self, stages: list[str]) -> None:
        self.bar.update(self.overall, total=len(stages))

    def begin(self, stage: str, description: str) -> None:
        self.bar.update(self.current, description=f"  {description}", completed=0, total=None)
        self.bar.update(self.current, visible=True)
        self.bar.update(self.overall, description=f"run: {stage}")

    def advance(self, done: int, total: int | None = None) -> None:
        self.bar.update(self.current, completed=done, total=total)

    def finish(self, stage: str, status: str, wall_s: float) -> None:
        self.bar.update(self.current, visible=False)
        self.bar.advance(self.overall)
        if status == "skipped":
            self.console.print(f"[dim]- {stage}: up to date ({wall_s:.1f} s when it ran)[/dim]")
        else:
            self.console.print(f"[green]✓[/green] {stage}: {wall_s:.1f} s")

    def note(self, text: str) -> None:
        self.console.print(f"  {text}")


def _summary_tables(summary: dict, console) -> None:
    from rich.table import Table

    table = Table(title=f"{summary['object']}: run summary -> {summary['files']['report']}")
    table.add_column("stage")
    table.add_column("time", justify="right")
    table.add_column("result")
    results = {
        "reconstruct": lambda: (
            f"{summary['reconstruction']['faces']:,} faces, "
            f"{summary['reconstruction']['frames']} frames"
        ),
        "generate": lambda: f"{summary['num_grasps']:,} grasps",
        "baseline": lambda: f"{summary['baseline']['num_grasps']:,} antipodal grasps",
        "simulate": lambda: (
            f"{summary['sim']['held']:,} of {summary['sim']['trials']:,} held "
            f"({summary['held_rate']:.1%})"
        ),
        "finetune": lambda: f"{summary['training']['epochs']} epochs",
        "evaluate": lambda: (
            f"success {summary['success_before']:.0%} -> {summary['success_after']:.0%}"
        ),
        "report": lambda: summary["files"]["report"],
    }
    for name, stage in summary["stages"].items():
        status = "" if stage["status"] == "ran" else f" ({stage['status']})"
        table.add_row(name + status, f"{stage['wall_s']:.1f} s", results[name]())
    console.print(table)

    funnel = summary.get("funnel")
    if funnel:
        kept = Table(title="grasps kept at each filter (orientation sampling)")
        kept.add_column("filter")
        kept.add_column("candidates", justify="right")
        kept.add_row("tried", f"{funnel['tried']:,}")
        left = funnel["tried"]
        for name, count in funnel["removed"].items():
            left -= count
            kept.add_row(f"after {name.replace('_', ' ')}", f"{left:,}")
        kept.add_row("distinct", f"{funnel['distinct']:,}")
        kept.add_row("kept", f"{funnel['kept']:,}")
        if summary.get("sim"):
            kept.add_row("held in simulation", f"{summary['sim']['held']:,}")
        console.print(kept)

    evaluation = summary.get("evaluation")
    if evaluation:
        paired = evaluation.get("paired")
        caption = f"{evaluation.get('physics', 'nominal')} physics"
        if paired:
            caption += (
                f"; paired: fine-tuning won {paired['gains']} and lost {paired['losses']} "
                f"trials (McNemar exact p = {paired['p_value']:.2g})"
            )
        view = success_table(
            f"grasp success in simulation, {evaluation['trials']} paired trials "
            f"on {Path(evaluation['object']).name}",
            "model",
            [("base (before)", evaluation["before"]), ("fine-tuned (after)", evaluation["after"])],
            caption,
            width=console.width,
        )
        console.print(view)
        for label, key in (("base", "before"), ("fine-tuned", "after")):
            for note in summary_notes(evaluation[key]):
                console.print(f"{label}: {note}")
    console.print(f"total time this run: {summary['wall_s']:.1f} s")


def register(app: typer.Typer) -> None:
    """Add ``run`` to ``app``."""

    @app.command("run")
    def run(
        source: Annotated[
            Path, typer.Argument(help="Object mesh, or a capture folder (posed RGB-D frames).")
        ],
        out: Annotated[Path, typer.Option("--out", "-o", help="Run folder (created).")],
        base: Annotated[
            Path | None, typer.Option(help="Base model (default: the shipped base).")
        ] = None,
        gripper: Annotated[str, typer.Option(help="Built-in gripper or YAML spec.")] = (
            defaults.GRIPPER
        ),
        num_grasps: Annotated[int, typer.Option(help="Distinct grasps to generate.")] = (
            defaults.NUM_GRASPS
        ),
        seed: Annotated[int, typer.Option(help="Seed of every stage.")] = defaults.SEED,
        max_friction: Annotated[
            float | None, typer.Option(help="generate's friction limit (default as generate).")
        ] = None,
        spacing: Annotated[float, typer.Option(help="Surface sample spacing, millimetres.")] = (
            defaults.SPACING * 1000.0
        ),
        units: Annotated[
            str, typer.Option(help="Units of the mesh files (object, eval object): auto, m, cm, mm")
        ] = defaults.MESH_UNITS,
        baseline: Annotated[
            bool, typer.Option(help="Also time the antipodal baseline (a few seconds).")
        ] = defaults.BASELINE,
        force_limit: Annotated[
            float | None, typer.Option(help="Finger force cap, N (default: the gripper's).")
        ] = None,
        mass: Annotated[float | None, typer.Option(help="Object mass, kg.")] = None,
        density: Annotated[float | None, typer.Option(help="Object density, kg/m^3.")] = None,
        workers: Annotated[int, typer.Option(help="Simulation threads.")] = defaults.SIM_WORKERS,
        ray: Annotated[str | None, typer.Option(help="Ray address for the simulation.")] = None,
        epochs: Annotated[
            int | None,
            typer.Option(help=f"Fine-tuning epochs (default {defaults.FINETUNE_EPOCHS})."),
        ] = None,
        scene_views: Annotated[
            int, typer.Option(help="Simulated table views added to the fine-tuning data.")
        ] = defaults.SCENE_VIEWS,
        rounds: Annotated[
            int, typer.Option(help="Chained fine-tunes sharing the table views (see finetune).")
        ] = defaults.FINETUNE_ROUNDS,
        trials: Annotated[int, typer.Option(help="Evaluation trials per model.")] = defaults.TRIALS,
        ceiling: Annotated[
            int, typer.Option(help="Further candidates executed per trial (ceiling, ranking gap).")
        ] = defaults.RUN_CEILING,
        physics: Annotated[
            str, typer.Option(help="Evaluation physics: perturbed (drawn per trial) or nominal.")
        ] = defaults.PHYSICS,
        eval_object: Annotated[
            Path | None, typer.Option(help="Mesh to evaluate on (default: the object).")
        ] = None,
        report_max_grasps: Annotated[
            int, typer.Option(help="Grasps drawn in the report's 3D view.")
        ] = defaults.REPORT_MAX_GRASPS,
        force: Annotated[bool, typer.Option(help="Redo every stage.")] = False,
    ) -> None:
        """Every stage for one object: generate, simulate, fine-tune, evaluate, report."""
        from grasptune.console import progress_bar
        from grasptune.workflow.runner import run_object
        from grasptune.workflow.stages import RunConfig

        config = RunConfig(
            gripper=gripper,
            num_grasps=num_grasps,
            seed=seed,
            max_friction=max_friction,
            spacing=spacing / 1000.0,
            units=units,
            baseline=baseline,
            force_limit=force_limit,
            mass=mass,
            density=density,
            workers=workers,
            ray=ray,
            base_model=base,
            epochs=epochs,
            scene_views=scene_views,
            rounds=rounds,
            trials=trials,
            ceiling=ceiling,
            physics=physics,
            eval_object=eval_object,
            report_max_grasps=report_max_grasps,
        )
        console = stderr_console()
        with progress_bar(console) as bar:
            hooks = ConsoleHooks(bar, console)
            with exit_on_interrupt(
                bar, "interrupted; finished stages are kept and a re-run continues"
            ):
                summary = run_object(source, out, config, hooks, force=force)
        _summary_tables(summary, console)
