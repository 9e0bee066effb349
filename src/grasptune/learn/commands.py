"""CLI verbs of the learning stage: ``train``, ``finetune``, ``evaluate``.

:func:`register` adds them to the ``grasptune`` Typer app (``grasptune.cli`` calls it). Errors are
:class:`~grasptune.errors.GrasptuneError` (one line, exit status 2, printed by ``cli.main``); an
interrupt exits with 130 and keeps the last finished epoch's checkpoint, which a re-run continues.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Annotated

import typer

from grasptune import defaults
from grasptune.console import (
    SUCCESS_COLUMNS,
    exit_on_interrupt,
    progress_bar,
    stderr_console,
    success_cells,
)
from grasptune.errors import GrasptuneError
from grasptune.learn.train import FINETUNE_DEFAULTS, TrainConfig

TRAIN_DEFAULTS = TrainConfig()

SCORERS = ("model", "force-closure", "force-closure-worst")

# Options both training verbs take (their defaults differ, so they are given at each verb).
OutOption = Annotated[Path, typer.Option("--out", "-o", help="Model file to write (.pt).")]
LabelsOption = Annotated[str, typer.Option(help="auto (simulation when present), friction or sim.")]
EpochsOption = Annotated[int, typer.Option(help="Passes over the data.")]
RateOption = Annotated[float, typer.Option(help="Adam's initial step size.")]
MaxGraspsOption = Annotated[int | None, typer.Option(help="Per object, at most this many grasps.")]
SceneViewsOption = Annotated[
    int, typer.Option(help="Simulated table views per object (their candidates join the examples).")
]
SceneLabelsOption = Annotated[
    str,
    typer.Option(
        help="Table-view labels: executed (MuJoCo, with the table) or force-closure (true mesh)."
    ),
]
ScenePhysicsOption = Annotated[
    str, typer.Option(help="Executed views' physics: training (drawn per view) or nominal.")
]
SceneCandidatesOption = Annotated[
    int | None,
    typer.Option(
        help=f"Candidates labelled per table view (default {defaults.SCENE_CANDIDATES}; 0: all)."
    ),
]
SeedOption = Annotated[int, typer.Option(help="Random seed.")]
OverwriteOption = Annotated[bool, typer.Option(help="Replace an existing model file.")]


def _epoch_line(record: dict) -> str:
    parts = [f"epoch {record['epoch']}", f"train loss {record['train_loss']:.3f}"]
    for name in ("val", "replay_val"):
        metrics = record.get(name) or {}
        if metrics:
            parts.append(
                f"{name} loss {metrics['loss']:.3f} acc {metrics['accuracy']:.3f} "
                f"bal.acc {metrics['balanced_accuracy']:.3f} "
                f"bad-in-top-10% {metrics['top10_bad_rate']:.3f}"
            )
    parts.append(f"{record['seconds']:.0f} s")
    return " · ".join(parts)


def _run_training(run, description: str):
    """Run a training stage with a progress bar and one summary line per epoch."""
    from grasptune.learn.stages import Callbacks

    console = stderr_console()
    with progress_bar(console) as bar:
        task = bar.add_task("loading datasets", total=None)

        def on_file(done: int, total: int, path: str) -> None:
            bar.update(task, completed=done, total=total)

        def on_batch(done: int, total: int) -> None:
            bar.update(task, description=description, completed=done, total=total)

        def on_epoch(record: dict) -> None:
            console.print(_epoch_line(record))

        with exit_on_interrupt(bar, "interrupted; finished epochs are kept and a re-run continues"):
            result = run(Callbacks(on_file=on_file, on_batch=on_batch, on_epoch=on_epoch))
    console.print(
        f"wrote {result.out}: {len(result.meta['objects'])} object(s), "
        f"{sum(result.meta['class_counts'].values())} grasps "
        f"({', '.join(f'{k} {v}' for k, v in result.meta['class_counts'].items())}), "
        f"{result.wall_s:.0f} s"
    )
    return result


def register(app: typer.Typer) -> None:
    """Add the learning verbs to ``app``."""

    @app.command()
    def train(
        datasets: Annotated[list[Path], typer.Argument(help="Dataset files, one per object.")],
        out: OutOption,
        labels: LabelsOption = defaults.TRAIN_LABELS,
        epochs: EpochsOption = TRAIN_DEFAULTS.epochs,
        learning_rate: RateOption = TRAIN_DEFAULTS.learning_rate,
        batch_size: Annotated[int, typer.Option(help="Examples per step.")] = (
            TRAIN_DEFAULTS.batch_size
        ),
        max_grasps: MaxGraspsOption = None,
        full_regions: Annotated[
            bool, typer.Option(help="Train on the stored whole-mesh regions, not single views.")
        ] = False,
        scene_views: SceneViewsOption = defaults.SCENE_VIEWS,
        scene_labels: SceneLabelsOption = defaults.TRAIN_SCENE_LABELS,
        scene_physics: ScenePhysicsOption = defaults.SCENE_PHYSICS_SETTING,
        scene_candidates: SceneCandidatesOption = None,
        centroid: Annotated[
            bool,
            typer.Option(
                help="Also feed the network the object's visible centroid in the grasp frame "
                "(--no-centroid: PointNetGPD's input, the closing region only)."
            ),
        ] = defaults.CENTROID_INPUT,
        seed: SeedOption = defaults.SEED,
        overwrite: OverwriteOption = False,
    ) -> None:
        """Train a base model on several objects' datasets (PointNetGPD's open-dataset model)."""
        from grasptune.learn.model import ModelConfig
        from grasptune.learn.stages import DataOptions, train_model

        config = replace(
            TRAIN_DEFAULTS,
            epochs=epochs,
            learning_rate=learning_rate,
            batch_size=batch_size,
            seed=seed,
        )
        data = DataOptions(
            labels=labels,
            max_grasps=max_grasps,
            partial_views=not full_regions,
            scene_views=0 if full_regions else scene_views,
            scene_labels=scene_labels,
            scene_physics=scene_physics,
            scene_candidates=scene_candidates,
            seed=seed,
        )
        _run_training(
            lambda cb: train_model(
                datasets,
                out,
                model_config=ModelConfig(centroid_input=centroid),
                train_config=config,
                data=data,
                overwrite=overwrite,
                callbacks=cb,
            ),
            "training",
        )

    @app.command()
    def finetune(
        datasets: Annotated[list[Path], typer.Argument(help="The new object's dataset(s).")],
        out: OutOption,
        base: Annotated[
            Path | None, typer.Option(help="Model to start from (default: the shipped base).")
        ] = None,
        labels: LabelsOption = defaults.FINETUNE_LABELS,
        epochs: EpochsOption = FINETUNE_DEFAULTS.epochs,
        learning_rate: RateOption = FINETUNE_DEFAULTS.learning_rate,
        replay: Annotated[
            list[Path] | None,
            typer.Option(help="Replay these datasets instead of the model's own replay set."),
        ] = None,
        max_grasps: MaxGraspsOption = None,
        scene_views: SceneViewsOption = defaults.SCENE_VIEWS,
        scene_labels: SceneLabelsOption = defaults.FINETUNE_SCENE_LABELS,
        scene_physics: ScenePhysicsOption = defaults.SCENE_PHYSICS_SETTING,
        scene_candidates: SceneCandidatesOption = None,
        seed: SeedOption = defaults.SEED,
        overwrite: OverwriteOption = False,
    ) -> None:
        """Fine-tune a model on a new object, replaying the base data against forgetting."""
        from grasptune.learn.stages import DataOptions, finetune_model

        config = replace(FINETUNE_DEFAULTS, epochs=epochs, learning_rate=learning_rate, seed=seed)
        data = DataOptions(
            labels=labels,
            max_grasps=max_grasps,
            scene_views=scene_views,
            scene_labels=scene_labels,
            scene_physics=scene_physics,
            scene_candidates=scene_candidates,
            seed=seed,
        )
        _run_training(
            lambda cb: finetune_model(
                datasets,
                out,
                base=base,
                train_config=config,
                data=data,
                replay_paths=replay or (),
                overwrite=overwrite,
                callbacks=cb,
            ),
            "fine-tuning",
        )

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
        out: Annotated[Path | None, typer.Option(help="Also write the JSON table here.")] = None,
        as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
        details: Annotated[bool, typer.Option(help="Keep every trial in the JSON.")] = False,
    ) -> None:
        """Grasp success in simulation: table, random stable pose, one depth view, best grasp."""
        from grasptune.constants import MAX_TRIALS
        from grasptune.io.paths import check_output_path
        from grasptune.learn.evaluate import (
            EvaluateConfig,
            ForceClosureScorer,
            NetworkScorer,
            evaluate_objects,
        )
        from grasptune.learn.stages import load_default_or

        if scorer not in SCORERS:
            raise GrasptuneError(f"--scorer must be one of {', '.join(SCORERS)}, got {scorer!r}")
        if trials > MAX_TRIALS:
            raise GrasptuneError(f"--trials must be at most {MAX_TRIALS:,}, got {trials:,}")
        if out is not None:
            check_output_path(out, overwrite=True)  # before any trial, not after the last
        config = EvaluateConfig(
            trials=trials,
            seed=seed,
            ceiling=ceiling,
            physics=physics,
            mass=mass,
            density=density,
        )
        if scorer == "model":
            loaded = load_default_or(model)
            chosen = NetworkScorer(loaded.model)
            model_name = str(loaded.path)
        else:
            chosen = ForceClosureScorer(worst=scorer == "force-closure-worst")
            model_name = scorer
        console = stderr_console()
        with progress_bar(console) as bar:
            task = bar.add_task("grasping", total=len(objects) * trials)

            def on_trial(name: str, trial: int, record: dict) -> None:
                bar.update(task, advance=1, description=f"grasping {name}")

            with exit_on_interrupt(bar):
                results = evaluate_objects(objects, {"s": chosen}, config, on_trial=on_trial)
        table = {
            "model": model_name,
            "trials": trials,
            "seed": seed,
            "ceiling_k": ceiling,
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
        from rich.table import Table

        view = Table(title=f"grasp success in simulation · {model_name} · {physics} physics")
        for column in ("object", *SUCCESS_COLUMNS):
            view.add_column(column)
        for name, s in table["objects"].items():
            view.add_row(name, *success_cells(s))
        from rich.console import Console

        Console().print(view)
