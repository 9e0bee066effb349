"""CLI verb of the evaluation: ``evaluate``.

:func:`register` adds it to the ``grasptune`` Typer app (``grasptune.cli`` calls it). Errors are
:class:`~grasptune.errors.GrasptuneError` (one line, exit status 2, printed by ``cli.main``).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from grasptune import defaults
from grasptune.console import (
    exit_on_interrupt,
    progress_bar,
    stderr_console,
    success_table,
    summary_notes,
)
from grasptune.errors import GrasptuneError

SCORERS = ("model", "force-closure", "force-closure-worst")


def register(app: typer.Typer) -> None:
    """Add ``evaluate`` to ``app``."""

    @app.command()
    def evaluate(
        objects: Annotated[list[Path], typer.Argument(help="Object meshes (or datasets).")],
        model: Annotated[
            Path | None, typer.Option(help="Model file (default: the shipped base model).")
        ] = None,
        trials: Annotated[int, typer.Option(help="Trials per object.")] = defaults.TRIALS,
        seed: Annotated[int, typer.Option(help="Random seed (poses, views, noise).")] = (
            defaults.SEED
        ),
        scorer: Annotated[
            str,
            typer.Option(
                help="model, or a reference: force-closure (on the true mesh) or "
                "force-closure-worst."
            ),
        ] = defaults.SCORER,
        ceiling: Annotated[
            int,
            typer.Option(
                help="Also execute this many further candidates per trial (reference order) for "
                "the ceiling and the ranking gap."
            ),
        ] = defaults.EVALUATE_CEILING,
        ceiling_draws: Annotated[
            int,
            typer.Option(
                help="Run the pick and the ceiling's candidates again under this many further "
                "physics draws: expected success and the best expected one (perturbed physics)."
            ),
        ] = 0,
        physics: Annotated[
            str, typer.Option(help="perturbed (drawn per trial around nominal) or nominal.")
        ] = defaults.PHYSICS,
        mass: Annotated[
            float | None, typer.Option(help="Object mass, kg (default: a dataset's, or density).")
        ] = None,
        density: Annotated[
            float | None,
            typer.Option(
                help=f"Object density, kg/m^3 (default {defaults.DENSITY:g} without mass)."
            ),
        ] = None,
        gripper: Annotated[
            str | None,
            typer.Option(
                help="Built-in gripper (franka, robotiq_2f85) or a YAML spec path (default: the "
                f"model's, else {defaults.GRIPPER})."
            ),
        ] = None,
        units: Annotated[
            str, typer.Option(help="Units of the mesh files: auto, m, cm or mm (as generate).")
        ] = defaults.MESH_UNITS,
        out: Annotated[Path | None, typer.Option(help="Also write the JSON table here.")] = None,
        as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
        details: Annotated[bool, typer.Option(help="Keep every trial in the JSON.")] = False,
    ) -> None:
        """Grasp success in simulation: table, random stable pose, one depth view, best grasp."""
        from grasptune.constants import MAX_TRIALS
        from grasptune.evaluation.trials import EvaluateConfig, evaluate_objects
        from grasptune.io.paths import check_output_path
        from grasptune.learn.model import load_default_or
        from grasptune.plan.scoring import ForceClosureScorer, NetworkScorer

        if scorer not in SCORERS:
            raise GrasptuneError(f"--scorer must be one of {', '.join(SCORERS)}, got {scorer!r}")
        if model is not None and scorer != "model":
            raise GrasptuneError(f"--model applies to --scorer model, not to --scorer {scorer}")
        if trials > MAX_TRIALS:
            raise GrasptuneError(f"--trials must be at most {MAX_TRIALS:,}, got {trials:,}")
        if out is not None:
            check_output_path(out, overwrite=True)  # before any trial, not after the last
        trained_for = None
        if scorer == "model":
            loaded = load_default_or(model)
            chosen = NetworkScorer(loaded.model)
            model_name = str(loaded.path)
            trained_for = loaded.meta.get("gripper")
        else:
            chosen = ForceClosureScorer(worst=scorer == "force-closure-worst")
            model_name = scorer
        hand = gripper if gripper is not None else (trained_for or defaults.GRIPPER)
        if trained_for is not None:
            from grasptune.gripper import load_gripper

            if load_gripper(hand).name != trained_for:
                raise GrasptuneError(
                    f"{model_name} was trained for gripper '{trained_for}', not "
                    f"'{load_gripper(hand).name}'; give a model of that gripper or drop --gripper"
                )
        config = EvaluateConfig(
            trials=trials,
            seed=seed,
            ceiling=ceiling,
            physics=physics,
            mass=mass,
            density=density,
            ceiling_draws=ceiling_draws,
            gripper=hand,
        )
        console = stderr_console()
        with progress_bar(console) as bar:
            task = bar.add_task("grasping", total=len(objects) * trials)

            def on_trial(name: str, trial: int, record: dict) -> None:
                bar.update(task, advance=1, description=f"grasping {name}")

            with exit_on_interrupt(bar):
                results = evaluate_objects(
                    objects, {"s": chosen}, config, on_trial=on_trial, units=units
                )
        table = {
            "model": model_name,
            "trials": trials,
            "seed": seed,
            "ceiling_k": ceiling,
            "ceiling_draws": ceiling_draws,
            "physics": physics,
            "objects": {},
        }
        for name, by_scorer in results.items():
            summary = dict(by_scorer["s"])
            records = summary.pop("records")
            if details:
                summary["records"] = records
            table["objects"][name] = summary
        text = json.dumps(table, indent=2)
        if out is not None:
            from grasptune.io.dataset import atomic_path

            try:
                with atomic_path(out) as tmp:
                    tmp.write_text(text + "\n")
            except OSError as exc:
                raise GrasptuneError(f"cannot write {out}: {exc.strerror or exc}") from None
        if as_json:
            print(text)
            return
        from rich.console import Console

        stdout = Console()
        view = success_table(
            f"grasp success in simulation · {model_name} · {physics} physics",
            "object",
            list(table["objects"].items()),
            width=stdout.width,
        )
        stdout.print(view)
        for name, s in table["objects"].items():
            for note in summary_notes(s):
                print(f"{name}: {note}")
            if "expected_success" in s:
                print(
                    f"{name}: expected success {s['expected_success']:.1f} of {s['trials']}, "
                    f"best expected {s['best_expected']:.1f}, expected gap "
                    f"{s['expected_gap']:.1f} ({ceiling_draws} further physics draws)"
                )
