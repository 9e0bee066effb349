"""The ``train`` and ``finetune`` stages as plain functions: dataset files in, a model file out.

A model file (:func:`grasptune.learn.model.save_model`) holds the weights, a description
(``meta``: kind, objects and label sources, per-epoch history, settings, versions, timings) and a
replay set of its training data (``extra["replay"]``: :data:`REPLAY_PER_OBJECT` examples per
object, 8-bit points), which ``finetune`` mixes into the new object's data. The base model
shipped with the package is ``grasptune/models/base.pt`` (:func:`default_model_path`; how it is
made: README, "Base model").
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from grasptune import defaults
from grasptune.errors import GrasptuneError
from grasptune.io.hashing import code_version, file_sha256
from grasptune.learn.data import (
    REPLAY_POINTS,
    GraspExamples,
    load_examples,
    make_replay,
    replay_centroids,
    replay_examples,
    split_validation,
    weight_table_views,
)
from grasptune.learn.labels import CLASS_NAMES
from grasptune.learn.model import (
    ModelConfig,
    add_gravity_input,
    build_model,
    count_parameters,
    load_default_or,
    load_model,
    save_model,
)
from grasptune.learn.train import (
    FINETUNE_DEFAULTS,
    EpochFn,
    ProgressFn,
    TrainConfig,
    check_seed,
    config_dict,
    fingerprint,
    fit,
)
from grasptune.locking import exclusive

TABLE_VIEW_SHARE = 0.5
"""Share of the new object's fine-tuning examples that are table-view candidates (repeated up
to :data:`TABLE_VIEW_MAX_REPEAT` times, :func:`grasptune.learn.data.weight_table_views`); the
replay then joins one to one, so an epoch is about 1/4 dataset grasps, 1/4 executed table-view
candidates and 1/2 replay of the base model's objects."""
TABLE_VIEW_MAX_REPEAT = 4
REPLAY_PER_OBJECT = 800
"""Examples per object kept in a model file for replay, half of them table-view candidates
(:func:`grasptune.learn.data.make_replay`)."""
ROUND_SEED_STEP = 7919
"""Round r of a fine-tune in rounds draws its views and examples with seed
``data.seed + r * ROUND_SEED_STEP``, a stream no other round (nor a nearby seed) draws."""
VALIDATION_FRACTION = 0.1
"""Share of each object's grasps held out for the per-epoch validation metrics."""


@dataclass
class Callbacks:
    """Progress hooks for the CLI: loading files, batches within an epoch, finished epochs, the
    start of each round of a fine-tune in rounds (round from 0, rounds)."""

    on_file: Callable[[int, int, str], None] | None = None
    on_batch: ProgressFn | None = None
    on_epoch: EpochFn | None = None
    on_round: Callable[[int, int], None] | None = None


@dataclass(frozen=True)
class DataOptions:
    """How examples are made from dataset files.

    Attributes:
        labels: ``auto``, ``friction`` or ``sim`` (:mod:`grasptune.learn.labels`).
        max_grasps: per object, a random subset of at most this many grasps (None: all).
        partial_views: regions as one depth view sees them (:mod:`grasptune.learn.views`).
        negatives: add colliding hands as bad examples
            (:func:`grasptune.learn.data.collision_negatives`).
        scene_views: simulated tabletop views per object whose online candidates join the
            examples (:mod:`grasptune.learn.scenes`).
        scene_labels: how they are labelled: ``executed`` in MuJoCo with the table, or
            ``force-closure`` on the true mesh.
        scene_physics: the executed views' physics, ``training`` (drawn per view) or
            ``nominal``.
        scene_candidates: candidates labelled per view (None:
            :data:`grasptune.learn.scenes.SCENE_CANDIDATES`; 0: every candidate).
        scene_slip_mid: metres; an executed ``held`` pick whose object slid more than this in
            the fingers during the lift is mid, not good (0: off).
        scene_draws: physics draws under which each executed view's candidates are picked,
            one example per draw (:func:`grasptune.learn.scenes.scene_examples`).
        seed: seeds subsets, views and resampling.
    """

    labels: str = defaults.FINETUNE_LABELS
    max_grasps: int | None = None
    partial_views: bool = True
    negatives: bool = True
    scene_views: int = defaults.SCENE_VIEWS
    scene_labels: str = defaults.FINETUNE_SCENE_LABELS
    scene_physics: str = defaults.SCENE_PHYSICS_SETTING
    scene_candidates: int | None = None
    scene_slip_mid: float = 0.0
    scene_draws: int = 1
    seed: int = defaults.SEED

    def __post_init__(self) -> None:
        from grasptune.learn.scenes import SCENE_LABELS, SCENE_PHYSICS, SCENE_TOP

        check_seed(self.seed)
        if self.scene_candidates is not None and not (
            self.scene_candidates == 0 or self.scene_candidates >= SCENE_TOP
        ):
            raise GrasptuneError(
                f"--scene-candidates must be 0 (all) or at least {SCENE_TOP}, got "
                f"{self.scene_candidates}"
            )
        if self.scene_labels not in SCENE_LABELS:
            raise GrasptuneError(
                f"--scene-labels must be one of {', '.join(SCENE_LABELS)}, got "
                f"{self.scene_labels!r}"
            )
        if self.scene_physics not in SCENE_PHYSICS:
            raise GrasptuneError(
                f"--scene-physics must be one of {', '.join(SCENE_PHYSICS)}, got "
                f"{self.scene_physics!r}"
            )
        if self.max_grasps is not None and self.max_grasps < 1:
            raise GrasptuneError(
                f"--max-grasps (max_grasps) must be at least 1, got {self.max_grasps}"
            )
        if self.scene_views < 0:
            raise GrasptuneError(
                f"--scene-views (scene_views) must be 0 or more, got {self.scene_views}"
            )
        if self.scene_draws < 1:
            raise GrasptuneError(f"scene_draws must be at least 1, got {self.scene_draws}")
        if not 0 <= self.scene_slip_mid < 0.1:
            raise GrasptuneError(
                f"scene_slip_mid must be between 0 and 0.1 m, got {self.scene_slip_mid}"
            )


@dataclass(frozen=True)
class StageResult:
    """What a stage wrote: the model file and its description (``meta``, as stored in it)."""

    out: Path
    meta: dict[str, Any]

    @property
    def history(self) -> list[dict]:
        return self.meta["history"]

    @property
    def wall_s(self) -> float:
        return self.meta["wall_s"]


def _load_all(
    paths: Sequence[str | Path],
    options: DataOptions,
    num_points: int,
    callbacks: Callbacks,
    scorer=None,
) -> GraspExamples:
    if not paths:
        raise GrasptuneError("no dataset files given")
    parts = []
    for i, path in enumerate(paths):
        if callbacks.on_file is not None:
            callbacks.on_file(i, len(paths), str(path))
        parts.append(
            load_examples(
                path,
                labels=options.labels,
                num_points=num_points,
                max_grasps=options.max_grasps,
                partial_views=options.partial_views,
                negatives=options.negatives and options.partial_views,
                scene_views=options.scene_views,
                scene_labels=options.scene_labels,
                scene_physics=options.scene_physics,
                scene_candidates=options.scene_candidates,
                scene_slip_mid=options.scene_slip_mid,
                scene_draws=options.scene_draws,
                scorer=scorer,
                seed=options.seed + i,
            )
        )
    if callbacks.on_file is not None:
        callbacks.on_file(len(paths), len(paths), "")
    return GraspExamples.concatenate(parts)


def _view_scorer(model):
    """``candidates -> scores`` of ``model`` for choosing the table-view candidates to label."""
    from grasptune.plan.scoring import NetworkScorer

    scorer = NetworkScorer(model)
    return lambda candidates: scorer(candidates, None)


def _check_out(out: Path, overwrite: bool) -> None:
    """Refuse a model path that cannot or should not be written, before any work; its folder is
    created only when the first checkpoint is written."""
    from grasptune.io.paths import check_output_path

    if out.suffix != ".pt":
        raise GrasptuneError(f"the model file must end in .pt, got {out}")
    check_output_path(out, overwrite)


def _distinct(paths: Sequence[str | Path]) -> None:
    """Refuse one dataset given twice (by path or by content): each file is one object, and
    the validation split is per file, so a copy's held-out grasps would be trained on."""
    seen: dict[str, Path] = {}
    for path in map(Path, paths):
        digest = file_sha256(path) if path.is_file() else str(path.resolve())
        if digest in seen:
            raise GrasptuneError(
                f"{path} and {seen[digest]} are the same dataset; give each object once"
            )
        seen[digest] = path


def _gripper_of(paths: Sequence[str | Path]):
    """The one :class:`~grasptune.gripper.GripperSpec` all datasets were made for, after every
    dataset was read whole (:func:`~grasptune.io.dataset.verify`): a damaged file fails here,
    before any work."""
    from grasptune.io.dataset import read_gripper, verify

    _distinct(paths)
    for path in paths:
        verify(path)

    grippers = {spec.name: spec for spec in (read_gripper(p) for p in paths)}
    if len(grippers) > 1:
        raise GrasptuneError(
            f"the datasets were made for different grippers ({', '.join(sorted(grippers))}); "
            "a model learns one gripper's closing regions"
        )
    return next(iter(grippers.values()))


def _versions() -> dict[str, str]:
    import torch

    return {"grasptune": code_version(), "torch": str(torch.__version__)}


def train_model(
    paths: Sequence[str | Path],
    out: str | Path,
    *,
    model_config: ModelConfig | None = None,
    train_config: TrainConfig | None = None,
    data: DataOptions | None = None,
    overwrite: bool = False,
    callbacks: Callbacks | None = None,
) -> StageResult:
    """Train a model from scratch on the datasets ``paths`` (one per object)."""
    import torch

    model_config = model_config or ModelConfig()
    train_config = train_config or TrainConfig()
    data = data or DataOptions()
    callbacks = callbacks or Callbacks()

    out = Path(out)
    _check_out(out, overwrite)
    with exclusive(out, "grasptune train"):
        _check_out(out, overwrite)  # again under the lock
        started = time.perf_counter()
        gripper = _gripper_of(paths)
        examples = _load_all(paths, data, train_config.train_points, callbacks)
        rng = np.random.default_rng(data.seed)
        train, val = split_validation(examples, VALIDATION_FRACTION, rng)
        key = fingerprint(
            {
                "stage": "train",
                "sources": [s["sha256"] for s in examples.sources],
                "data": asdict(data),
                "model": asdict(model_config),
                "train": config_dict(train_config),
                "versions": _versions(),
            }
        )
        torch.manual_seed(train_config.seed)
        model = build_model(model_config)
        history = fit(
            model,
            train,
            {"val": val},
            train_config,
            out=out,
            key=key,
            on_batch=callbacks.on_batch,
            on_epoch=callbacks.on_epoch,
        )
        replay = make_replay(train, REPLAY_PER_OBJECT, gripper.boxes().closing_region, rng)
        lineage = {"kind": "base"}
        return _write_stage(
            out,
            model,
            lineage,
            gripper,
            examples,
            data,
            train_config,
            history,
            key,
            replay,
            started,
        )


def round_views(views: int, rounds: int) -> list[int]:
    """Table views of each round of a fine-tune in ``rounds``: ``views`` split as evenly as
    possible, the earlier rounds taking one more where it does not divide."""
    return [views // rounds + (r < views % rounds) for r in range(rounds)]


def round_data(data: DataOptions, rounds: int, round_number: int) -> DataOptions:
    """The data options of round ``round_number`` (from 0) of ``rounds``: its share of the table
    views, drawn with the seed ``data.seed + round_number *`` :data:`ROUND_SEED_STEP`."""
    if rounds == 1:
        return data
    return replace(
        data,
        scene_views=round_views(data.scene_views, rounds)[round_number],
        seed=data.seed + ROUND_SEED_STEP * round_number,
    )


def round_path(out: Path, round_number: int) -> Path:
    """Where a finished round (not the last) of a fine-tune in rounds waits for the next, beside
    ``out`` (a re-run after an interrupt continues from it; removed when the model is written)."""
    return out.with_name(f".{out.name}.round{round_number}.pt")


def check_rounds(rounds: int, scene_views: int) -> None:
    """Refuse a number of rounds that ``scene_views`` table views cannot give one view each."""
    if rounds < 1:
        raise GrasptuneError(f"--rounds must be at least 1, got {rounds}")
    if rounds > 1 and scene_views < rounds:
        raise GrasptuneError(
            f"--rounds {rounds} needs at least {rounds} table views (--scene-views), one per "
            f"round; got {scene_views}"
        )


def finetune_model(
    paths: Sequence[str | Path],
    out: str | Path,
    *,
    base: str | Path | None = None,
    train_config: TrainConfig = FINETUNE_DEFAULTS,
    data: DataOptions | None = None,
    replay_paths: Sequence[str | Path] = (),
    rounds: int = defaults.FINETUNE_ROUNDS,
    gravity_input: bool = False,
    overwrite: bool = False,
    callbacks: Callbacks | None = None,
) -> StageResult:
    """Fine-tune ``base`` (the shipped model when None) on a new object's datasets ``paths``.

    The base model's replay set (or, with ``replay_paths``, examples from those datasets, 1,000
    grasps each) is mixed one to one into every epoch; both the new data's and the replay's
    validation metrics are reported per epoch.

    With ``rounds`` > 1 the table views are split between chained fine-tunes
    (:func:`round_views`): round r starts from round r - 1's network, whose picks choose the top
    candidates its own new views label (what the fine-tuned model would choose, not the base
    model), and replays round r - 1's examples of the object with the base set. Each round
    trains ``train_config.epochs`` epochs. ``meta["rounds"]`` describes each round; ``sources``
    and ``class_counts`` are the last round's.

    With ``gravity_input`` the network gains the direction of gravity as an input
    (:func:`grasptune.learn.model.add_gravity_input`, starting at zero weight), which the new
    object's table views teach it.
    """
    data = data or DataOptions()
    callbacks = callbacks or Callbacks()
    out = Path(out)
    check_rounds(rounds, data.scene_views)
    _check_out(out, overwrite)
    with exclusive(out, "grasptune finetune"):
        _check_out(out, overwrite)  # again under the lock
        started = time.perf_counter()
        parent = load_default_or(base)
        gripper = _gripper_of(paths)
        if replay_paths:  # the replay datasets too are read whole before any work
            replayed = _gripper_of(replay_paths)
            if replayed.name != gripper.name:
                raise GrasptuneError(
                    f"the --replay datasets were made for gripper '{replayed.name}', the "
                    f"datasets to fine-tune on for '{gripper.name}'; replay one gripper's data"
                )
        if parent.meta.get("gripper") not in (None, gripper.name):
            raise GrasptuneError(
                f"{parent.path} was trained for gripper '{parent.meta['gripper']}', the "
                f"datasets are for '{gripper.name}'"
            )
        if not replay_paths and "replay" not in parent.extra:
            raise GrasptuneError(f"{parent.path} holds no replay set; pass --replay datasets")
        parent_sha = file_sha256(parent.path)
        dataset_shas = [file_sha256(p) for p in paths]

        def key_of(round_number: int) -> str:
            parts = {
                "stage": "finetune",
                "parent": parent_sha,
                "sources": dataset_shas,
                "replay": [file_sha256(p) for p in replay_paths],
                "data": asdict(data),
                "train": config_dict(train_config),
                "versions": _versions(),
            }
            if rounds > 1:
                parts |= {"rounds": rounds, "round": round_number}
            if gravity_input:
                parts["gravity_input"] = True
            return fingerprint(parts)

        model = add_gravity_input(parent.model) if gravity_input else parent.model
        base_replay = None if replay_paths else parent.extra["replay"]
        object_replay: dict | None = None  # the new object's examples kept by the last round
        history: list[dict] = []
        described: list[dict] = []
        first = 0
        for round_number in reversed(range(rounds - 1)):  # continue after the last finished
            waiting = round_path(out, round_number)
            if waiting.is_file():
                done = load_model(waiting)
                if done.meta.get("round_key") == key_of(round_number):
                    model, history, described = (
                        done.model,
                        done.meta["history"],
                        done.meta["rounds"],
                    )
                    object_replay = done.extra["object_replay"]
                    first = round_number + 1
                    break
        for round_number in range(first, rounds):
            if rounds > 1 and callbacks.on_round is not None:
                callbacks.on_round(round_number, rounds)
            round_started = time.perf_counter()
            options = round_data(data, rounds, round_number)
            examples, round_history, object_replay = _finetune_round(
                model,
                paths,
                options,
                train_config,
                base_replay,
                replay_paths,
                object_replay,
                gripper,
                out,
                key_of(round_number),
                callbacks,
            )
            history += [
                {**h, "round": round_number + 1} if rounds > 1 else h for h in round_history
            ]
            described.append(
                {
                    "round": round_number + 1,
                    "scene_views": options.scene_views,
                    "seed": options.seed,
                    "sources": examples.sources,
                    "class_counts": examples.class_counts(),
                    "wall_s": time.perf_counter() - round_started,
                }
            )
            if round_number < rounds - 1:
                model.eval()
                save_model(
                    round_path(out, round_number),
                    model,
                    {"round_key": key_of(round_number), "history": history, "rounds": described},
                    {"object_replay": object_replay},
                )
        lineage = {
            "kind": "finetuned",
            "parent": {"path": str(parent.path), "sha256": parent_sha},
            "parent_objects": parent.meta.get("objects", []),
            "replay": (
                [{"path": str(p), "sha256": file_sha256(p)} for p in replay_paths]
                if replay_paths
                else "the parent's replay set"
            ),
        }
        if rounds > 1:
            lineage["rounds"] = described
        result = _write_stage(
            out,
            model,
            lineage,
            gripper,
            examples,
            data,
            train_config,
            history,
            key_of(rounds - 1),
            _merge_replay(parent.extra.get("replay"), object_replay),
            started,
        )
        for round_number in range(rounds - 1):
            round_path(out, round_number).unlink(missing_ok=True)
        return result


def _finetune_round(
    model,
    paths: Sequence[str | Path],
    data: DataOptions,
    train_config: TrainConfig,
    base_replay: dict | None,
    replay_paths: Sequence[str | Path],
    object_replay: dict | None,
    gripper,
    out: Path,
    key: str,
    callbacks: Callbacks,
) -> tuple[GraspExamples, list[dict], dict]:
    """One fine-tune of ``model`` in place on new examples of ``paths`` (table views chosen by
    ``model``), replaying ``base_replay`` (a model file's replay set) or, when it is None,
    examples of ``replay_paths``, and with either the previous round's ``object_replay``.

    Returns the examples, the epochs' history and the replay set kept of the new object.
    """
    num_points = train_config.train_points
    examples = _load_all(paths, data, num_points, callbacks, scorer=_view_scorer(model))
    rng = np.random.default_rng(data.seed)
    train, val = split_validation(examples, VALIDATION_FRACTION, rng)
    views = train.take(np.flatnonzero(train.is_table_view()))  # each once, for ranking
    train = weight_table_views(train, TABLE_VIEW_SHARE, TABLE_VIEW_MAX_REPEAT, rng)
    if base_replay is not None:
        replay_all = replay_examples(_merge_replay(base_replay, object_replay), num_points, rng)
    else:
        replay_options = DataOptions(
            labels="friction",
            max_grasps=1000,
            partial_views=data.partial_views,
            scene_views=0,
            seed=data.seed,
        )
        replay_all = _load_all(replay_paths, replay_options, num_points, Callbacks())
        if object_replay is not None:
            replay_all = GraspExamples.concatenate(
                [replay_all, replay_examples(object_replay, num_points, rng)]
            )
    if model.config.centroid_input and np.isnan(replay_all.centroids).any():
        raise GrasptuneError(
            "the replay set predates the centroid input the network takes; pass --replay datasets"
        )
    replay_train, replay_val = split_validation(replay_all, 0.2, rng)
    history = fit(
        model,
        train,
        {"val": val, "replay_val": replay_val},
        train_config,
        out=out,
        key=key,
        replay=replay_train,
        views=views,
        on_batch=callbacks.on_batch,
        on_epoch=callbacks.on_epoch,
    )
    return (
        examples,
        history,
        make_replay(train, REPLAY_PER_OBJECT, gripper.boxes().closing_region, rng),
    )


def remake_replay(
    model: str | Path,
    paths: Sequence[str | Path],
    out: str | Path,
    data: DataOptions,
    *,
    per_object: int = REPLAY_PER_OBJECT,
    overwrite: bool = False,
) -> StageResult:
    """Write ``model`` again with a replay set drawn anew from its objects' datasets ``paths``.

    The weights are unchanged; the examples are made with ``data`` (the options the model was
    trained with) and ``per_object`` of them are kept per object
    (:func:`grasptune.learn.data.make_replay`). ``meta["replay"]`` records how.
    """
    out = Path(out)
    _check_out(out, overwrite)
    parent = load_default_or(model)
    names = set(parent.meta.get("objects", []))
    gripper = _gripper_of(paths)
    examples = _load_all(paths, data, REPLAY_POINTS, Callbacks())
    unknown = sorted(set(examples.names) - names)
    if unknown:
        raise GrasptuneError(
            f"{parent.path} was not trained on {', '.join(unknown)}: a replay set holds the "
            "model's own objects"
        )
    rng = np.random.default_rng(data.seed)
    replay = make_replay(examples, per_object, gripper.boxes().closing_region, rng)
    meta = {
        **parent.meta,
        "replay": {
            "per_object": per_object,
            "data": asdict(data),
            "sources": examples.sources,
            "code": code_version(),
        },
    }
    with exclusive(out, "grasptune remake-replay"):
        save_model(out, parent.model, meta, {**parent.extra, "replay": replay})
    return StageResult(out, meta)


def _write_stage(
    out: Path,
    model,
    lineage: dict,
    gripper,
    examples: GraspExamples,
    data: DataOptions,
    train_config: TrainConfig,
    history: list[dict],
    key: str,
    replay: dict,
    started: float,
) -> StageResult:
    """Describe the run, write the model file with its replay set, drop the checkpoint."""
    meta = {
        **lineage,
        "gripper": gripper.name,
        "objects": examples.names,
        "sources": examples.sources,
        "classes": list(CLASS_NAMES),
        "class_counts": examples.class_counts(),
        "data": asdict(data),
        "train": config_dict(train_config),
        "history": history,
        "parameters": count_parameters(model),
        "versions": _versions(),
        "fingerprint": key,
        "wall_s": time.perf_counter() - started,
    }
    model.eval()
    save_model(out, model, meta, {"replay": replay})
    _drop_partial(out)
    return StageResult(out, meta)


def _merge_replay(old: dict | None, new: dict | None) -> dict | None:
    """The replay set ``old`` followed by ``new`` (either may be None); an object of ``new``
    that ``old`` holds too is kept once, with ``new``'s examples (a fine-tuned model fine-tuned
    again on its object)."""
    if old is None or new is None:
        return new if old is None else old
    names = list(old["names"])
    again = np.array([name in set(new["names"]) for name in names], dtype=bool)
    keep = ~again[old["source"]] if len(names) else np.zeros(len(old["labels"]), bool)
    kept_names = [name for name, drop in zip(names, again) if not drop]
    renumber = np.cumsum(~again) - 1  # old object index -> index among the kept ones
    return {
        "points_u8": np.concatenate([old["points_u8"][keep], new["points_u8"]]),
        "centroids": np.concatenate([replay_centroids(old)[keep], new["centroids"]]),
        "box": old["box"],
        "labels": np.concatenate([old["labels"][keep], new["labels"]]),
        "source": np.concatenate([renumber[old["source"][keep]], new["source"] + len(kept_names)]),
        "names": kept_names + list(new["names"]),
    }


def _drop_partial(out: Path) -> None:
    from grasptune.learn.train import partial_path

    partial_path(out).unlink(missing_ok=True)
