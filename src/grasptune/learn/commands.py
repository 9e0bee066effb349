"""CLI verbs of the learning stage: ``train``, ``finetune``.

:func:`register` adds them to the ``grasptune`` Typer app (``grasptune.cli`` calls it). Errors are
:class:`~grasptune.errors.GrasptuneError` (one line, exit status 2, printed by ``cli.main``); an
interrupt exits with 130 and keeps the last finished epoch's checkpoint, which a re-run continues.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Annotated

import typer

from grasptune import defaults
from grasptune.console import (
    exit_on_interrupt,
    progress_bar,
    stderr_console,
)
from grasptune.learn.train import FINETUNE_DEFAULTS, TrainConfig

TRAIN_DEFAULTS = TrainConfig()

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
RoundsOption = Annotated[
    int,
    typer.Option(
        help="Chained fine-tunes sharing the table views: each next round's views label the "
        "picks of the previous round's model."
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


def _note_label_sources(datasets, labels: str) -> None:
    """Say which datasets ``--labels auto`` labelled by force closure (they hold no simulation),
    after the training (a refused input stays one error line)."""
    if labels != "auto":
        return
    from grasptune.io.dataset import sim_groups

    unsimulated = [str(p) for p in datasets if Path(p).is_file() and not sim_groups(p)]
    if unsimulated:
        stderr_console().print(
            f"note: {', '.join(unsimulated)} hold no simulation results: labelled by force "
            "closure (run grasptune simulate first for simulated labels)"
        )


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

        def on_round(round_number: int, rounds: int) -> None:
            console.print(f"round {round_number + 1} of {rounds}")

        with exit_on_interrupt(
            bar,
            "interrupted; the epochs finished so far are kept (none before the first ends; the "
            "table views are executed again) and a re-run continues from them",
        ):
            result = run(
                Callbacks(on_file=on_file, on_batch=on_batch, on_epoch=on_epoch, on_round=on_round)
            )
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
        _note_label_sources(datasets, labels)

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
        rounds: RoundsOption = defaults.FINETUNE_ROUNDS,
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
                rounds=rounds,
                overwrite=overwrite,
                callbacks=cb,
            ),
            "fine-tuning",
        )
        _note_label_sources(datasets, labels)
