"""Training and fine-tuning of the grasp network, with per-epoch checkpoints that a re-run resumes.

``train`` learns a base model from several objects' datasets (PointNetGPD's "open dataset" model:
antipodal grasps with force-closure labels). ``finetune`` starts from a model and trains on a new
object's data mixed one to one with a replay of the base model's data (kept in the model file), so
that the other objects do not regress.

Optimiser: Adam with a step decay, as PointNetGPD (lr 0.005 halved every 30 of 200 epochs); on
this CPU the runs are a few epochs, so the defaults are lr 1e-3 halved every 3 epochs for training
and 5e-4 halved every 2 for fine-tuning. The loss is class-weighted cross-entropy
(:func:`grasptune.learn.data.class_weights`).

Interruption: after every epoch the whole state (weights, optimiser, scheduler, history) is written
to ``.<out>.partial.pt`` beside the output, keyed by a fingerprint of the data and settings; a
re-run with the same inputs continues from the next epoch, and every epoch's randomness is seeded
from (seed, epoch), so a resumed run ends where an uninterrupted one would.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from grasptune import defaults
from grasptune.errors import GrasptuneError

if TYPE_CHECKING:
    from grasptune.learn.data import GraspExamples
from grasptune.learn.labels import BAD, CLASS_NAMES, GOOD, MID, class_scores
from grasptune.learn.model import centroid_tensor, predict_probabilities


@dataclass(frozen=True)
class TrainConfig:
    """Optimisation settings.

    Attributes:
        epochs: passes over the training examples.
        batch_size: examples per step.
        learning_rate: Adam's initial step size.
        decay_every: epochs between halvings of the learning rate.
        weight_decay: Adam's L2 penalty.
        seed: seeds shuffling, dropout and initialisation.
        train_points: closing-region points per example while training. A region seen from one
            view holds 72 distinct points on the median (95th percentile 139, mustard bottle), so
            the P = 750 the network scores are mostly repeats, which a max-pool ignores;
            training on 256 draws of the same points gives the same features 3.6× faster on this
            CPU (241 → 857 examples/s, batch 64, 2 threads; ``benchmarks/learning.py``).
        threads: torch threads (None: torch's default, the core count).
        rank_weight: weight of the within-view ranking loss (0: none). After each epoch's
            classification batches, every simulated table view's candidates are scored
            together and each pair of a better- and a worse-labelled candidate of the same view
            adds RankNet's ``log(1 + exp(z_worse − z_better))``, z the log-odds of the
            network's expected class value: the evaluation picks the best candidate of a
            view, so the order within a view is what decides a pick.
    """

    epochs: int = defaults.TRAIN_EPOCHS
    batch_size: int = defaults.BATCH_SIZE
    learning_rate: float = defaults.TRAIN_LEARNING_RATE
    decay_every: int = 3
    weight_decay: float = 0.0
    seed: int = defaults.SEED
    train_points: int = 256
    threads: int | None = None
    rank_weight: float = 0.0
    replay_distill: float = 0.0

    def __post_init__(self) -> None:
        check_seed(self.seed)
        if self.epochs < 1:
            raise GrasptuneError(f"epochs must be at least 1, got {self.epochs}")
        if self.batch_size < 2:
            raise GrasptuneError(f"batch size must be at least 2, got {self.batch_size}")
        if not (self.learning_rate > 0 and np.isfinite(self.learning_rate)):
            raise GrasptuneError(f"learning rate must be positive, got {self.learning_rate}")
        if self.train_points < 16:
            raise GrasptuneError(f"train_points must be at least 16, got {self.train_points}")
        if self.decay_every < 1:
            raise GrasptuneError(f"decay_every must be at least 1, got {self.decay_every}")
        if not (self.rank_weight >= 0 and np.isfinite(self.rank_weight)):
            raise GrasptuneError(f"rank_weight must be 0 or more, got {self.rank_weight}")
        if not 0.0 <= self.replay_distill <= 1.0:
            raise GrasptuneError(
                f"replay_distill must be between 0 and 1, got {self.replay_distill}"
            )


MAX_SEED = 2**32 - 1
"""Largest ``--seed`` of training: every epoch seeds torch with ``seed * 1000 + epoch``, which
must fit torch's 64-bit seed."""


def check_seed(seed: int) -> None:
    """Refuse a training seed outside [0, :data:`MAX_SEED`], naming the option."""
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_SEED:
        raise GrasptuneError(f"--seed must be between 0 and {MAX_SEED:,}, got {seed}")


FINETUNE_DEFAULTS = TrainConfig(
    epochs=defaults.FINETUNE_EPOCHS, learning_rate=defaults.FINETUNE_LEARNING_RATE, decay_every=2
)
"""Fine-tuning starts from trained weights: fewer epochs, half the step size."""

ProgressFn = Callable[[int, int], None]
"""``progress(done_batches, total_batches)`` within the current epoch."""
EpochFn = Callable[[dict], None]
"""Called with each epoch's metrics."""


def evaluate_examples(model, examples: GraspExamples, weights: np.ndarray | None = None) -> dict:
    """Validation metrics: loss, accuracy, balanced accuracy, and how the ranking separates good
    from bad (share of truly bad among the top-scored tenth, and mean score per class)."""
    if len(examples) == 0:
        return {}
    prob = predict_probabilities(model, examples.points, examples.centroids)
    labels = examples.labels
    picked = prob[np.arange(len(labels)), labels]
    w = np.ones(len(labels)) if weights is None else weights[labels]
    loss = float(np.sum(-np.log(np.maximum(picked, 1e-12)) * w) / np.sum(w))
    predicted = prob.argmax(axis=1)
    recalls = [
        float(np.mean(predicted[labels == c] == c))
        for c in range(prob.shape[1])
        if (labels == c).any()
    ]
    score = class_scores(prob)
    top = np.argsort(-score)[: max(1, len(score) // 10)]
    return {
        "loss": loss,
        "accuracy": float(np.mean(predicted == labels)),
        "balanced_accuracy": float(np.mean(recalls)),
        "top10_bad_rate": float(np.mean(labels[top] == BAD)),
        "score_good": float(score[labels == GOOD].mean()) if (labels == GOOD).any() else None,
        "score_bad": float(score[labels == BAD].mean()) if (labels == BAD).any() else None,
    }


RECALIBRATION_BATCHES = 32
"""Training batches whose statistics batch norm keeps after each epoch."""


def recalibrate_batch_norm(
    model, points: np.ndarray, centroids: np.ndarray, batch_size: int, rng
) -> None:
    """Replace batch norm's running statistics by their exact average over training batches.

    The running averages trail the weights they normalise (momentum 0.1): after the few hundred
    steps of a short run they still mix in statistics of earlier weights, and the model in eval
    mode then scores differently from the model that was trained ("precise BN", Wu & Johnson
    2021). Recomputing them with the final weights over :data:`RECALIBRATION_BATCHES` batches
    removes that lag.

    Args:
        model: the network; left in eval mode.
        points: (N, P, 3) float32 training regions.
        centroids: (N, 3) float32 their object centroids, grasp frame.
        batch_size: regions per forward pass.
        rng: draws the batches.
    """
    import torch

    norms = [m for m in model.modules() if isinstance(m, torch.nn.modules.batchnorm._BatchNorm)]
    saved = [m.momentum for m in norms]
    for m in norms:
        m.reset_running_stats()
        m.momentum = None  # cumulative average
    model.train()
    count = min(RECALIBRATION_BATCHES, max(1, len(points) // batch_size))
    order = rng.permutation(len(points))
    with torch.no_grad():
        for b in range(count):
            index = order[b * batch_size : (b + 1) * batch_size]
            if len(index) < 2:
                break
            x = torch.from_numpy(np.ascontiguousarray(points[index], np.float32))
            model(x, centroid_tensor(model, centroids, index))
    for m, momentum in zip(norms, saved):
        m.momentum = momentum
    model.eval()


def fingerprint(parts: dict[str, Any]) -> str:
    """A short hash of everything a run's result depends on (sources, settings, versions)."""
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()[:16]


def partial_path(out: Path) -> Path:
    return out.with_name(f".{out.name}.partial.pt")


def fit(
    model,
    train: GraspExamples,
    val: dict[str, GraspExamples],
    config: TrainConfig,
    *,
    out: Path,
    key: str,
    replay: GraspExamples | None = None,
    views: GraspExamples | None = None,
    on_batch: ProgressFn | None = None,
    on_epoch: EpochFn | None = None,
) -> list[dict]:
    """Train ``model`` in place; returns the per-epoch history.

    Args:
        model: the network (fresh or pre-trained).
        train: the training examples.
        val: named validation sets, each reported every epoch.
        config: optimisation settings.
        out: the model file the run will produce (its partial checkpoint sits beside it).
        key: fingerprint of the run; a checkpoint with another key is ignored and replaced.
        replay: examples mixed one to one into every epoch (drawn anew each epoch).
        views: the simulated table views' candidates (each once) for the ranking loss of
            ``config.rank_weight``.
        on_batch, on_epoch: progress callbacks.
    """
    import torch

    from grasptune.learn.data import class_weights

    if len(train) == 0:
        raise GrasptuneError("no training examples (all regions were empty or too sparse)")
    if config.threads:
        torch.set_num_threads(config.threads)
    num_classes = model.config.num_classes
    weights = class_weights(
        train.labels if replay is None else np.concatenate([train.labels, replay.labels]),
        num_classes,
    )
    loss_fn = torch.nn.CrossEntropyLoss(weight=torch.tensor(weights, dtype=torch.float32))
    replay_targets = None
    if replay is not None and len(replay) and config.replay_distill > 0:
        # the starting model's view of the replay, before any update (and before a checkpoint)
        teacher = predict_probabilities(model, replay.points, replay.centroids)
        replay_targets = (
            config.replay_distill * teacher
            + (1.0 - config.replay_distill) * np.eye(num_classes)[replay.labels]
        ).astype(np.float32)
    optimiser = torch.optim.Adam(
        model.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay
    )
    scheduler = torch.optim.lr_scheduler.StepLR(optimiser, step_size=config.decay_every, gamma=0.5)
    history: list[dict] = []
    start_epoch = 0
    checkpoint = partial_path(out)
    state = _read_checkpoint(checkpoint)
    if state is not None:
        if state.get("key") == key:
            model.load_state_dict(state["model"])
            optimiser.load_state_dict(state["optimiser"])
            scheduler.load_state_dict(state["scheduler"])
            history = [{**h, "resumed": True} for h in state["history"]]
            start_epoch = len(history)

    for epoch in range(start_epoch, config.epochs):
        started = time.perf_counter()
        rng = np.random.default_rng([config.seed, epoch])
        torch.manual_seed(config.seed * 1000 + epoch)
        points, centroids, labels = train.points, train.centroids, train.labels
        targets = None
        if replay is not None and len(replay):
            take = rng.choice(len(replay), size=len(train), replace=len(replay) < len(train))
            points = np.concatenate([points, replay.points[take]])
            centroids = np.concatenate([centroids, replay.centroids[take]])
            labels = np.concatenate([labels, replay.labels[take]])
            if replay_targets is not None:
                targets = np.concatenate(
                    [np.eye(num_classes, dtype=np.float32)[train.labels], replay_targets[take]]
                )
        order = rng.permutation(len(labels))
        num_batches = len(order) // config.batch_size  # drop the ragged last batch (batch norm)
        num_batches = max(num_batches, 1)
        model.train()
        total = 0.0
        for b in range(num_batches):
            index = order[b * config.batch_size : (b + 1) * config.batch_size]
            x = torch.from_numpy(np.ascontiguousarray(points[index], np.float32))
            y = torch.from_numpy(labels[index] if targets is None else targets[index])
            loss = loss_fn(model(x, centroid_tensor(model, centroids, index)), y)
            if not torch.isfinite(loss):
                raise GrasptuneError(
                    f"training diverged: the loss is {float(loss.detach())} at epoch "
                    f"{epoch + 1}, batch {b + 1}; no model was written (lower --learning-rate, "
                    "or check the datasets for damaged values)"
                )
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            total += float(loss.detach())
            if on_batch is not None:
                on_batch(b + 1, num_batches)
        ranking = None
        if config.rank_weight > 0 and views is not None and len(views):
            ranking = _ranking_pass(model, views, config.rank_weight, optimiser, rng)
        rate = optimiser.param_groups[0]["lr"]  # the epoch's, before the scheduler's step
        scheduler.step()
        recalibrate_batch_norm(model, points, centroids, config.batch_size, rng)
        record: dict[str, Any] = {
            "epoch": epoch + 1,
            "train_loss": total / num_batches,
            "learning_rate": rate,
            "examples": len(labels),
        }
        if ranking is not None:
            record["rank_loss"] = ranking
        for name, examples in val.items():
            record[name] = evaluate_examples(model, examples, weights)
        record["seconds"] = time.perf_counter() - started
        history.append(record)
        state = {
            "key": key,
            "model": model.state_dict(),
            "optimiser": optimiser.state_dict(),
            "scheduler": scheduler.state_dict(),
            "history": history,
        }
        tmp = checkpoint.with_name(checkpoint.name + ".tmp")
        checkpoint.parent.mkdir(parents=True, exist_ok=True)
        torch.save(state, tmp)
        tmp.replace(checkpoint)
        if on_epoch is not None:
            on_epoch(record)
    return history


def view_groups(examples: GraspExamples) -> list[np.ndarray]:
    """Indices of each (object, table view) whose candidates have at least two labels."""
    view = examples.view_ids()
    groups = []
    keys = examples.source.astype(np.int64) * (int(view.max(initial=0)) + 1) + view
    for key in np.unique(keys[view >= 0]):
        index = np.flatnonzero(keys == key)
        if len(np.unique(examples.labels[index])) > 1:
            groups.append(index)
    return groups


def _ranking_pass(model, views: GraspExamples, weight: float, optimiser, rng) -> float | None:
    """One step per table view of the within-view RankNet loss (:class:`TrainConfig`); batch
    norm uses its running statistics (a view's candidates are no sample of the data). Returns
    the mean loss, or None without a view that has two labels."""
    import torch

    groups = view_groups(views)
    if not groups:
        return None
    model.eval()  # batch norm's running statistics; gradients still flow
    total = 0.0
    for g in rng.permutation(len(groups)):
        index = groups[g]
        x = torch.from_numpy(np.ascontiguousarray(views.points[index], np.float32))
        probabilities = torch.softmax(model(x, centroid_tensor(model, views.centroids, index)), 1)
        value = probabilities[:, GOOD] + 0.5 * probabilities[:, MID]
        z = torch.logit(value.clamp(1e-4, 1 - 1e-4))
        labels = torch.from_numpy(views.labels[index])
        better = labels[:, None] > labels[None, :]  # (n, n): i better than j
        loss = weight * torch.nn.functional.softplus(z[None, :] - z[:, None])[better].mean()
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        total += float(loss.detach())
    model.train()
    return total / len(groups)


def _read_checkpoint(path: Path) -> dict | None:
    """The partial checkpoint beside a model file, or None when there is none or it cannot be
    read as one (a torn write, another version's layout, a file holding anything but weights and
    plain values: :func:`~grasptune.learn.model.safe_load` builds no other object). An
    unreadable checkpoint is not an error: the run starts afresh and replaces it."""
    from grasptune.learn.model import safe_load

    if not path.is_file():
        return None
    try:
        state = safe_load(path)
    except Exception:
        return None
    return state if isinstance(state, dict) else None


def config_dict(config: TrainConfig) -> dict:
    """The settings that decide a trained model, stored with it and in its fingerprints: the
    thread count is the one the training runs with (``threads``, else torch's current count),
    since the order of float sums, and so the weights, follow it."""
    import torch

    return {**asdict(config), "threads": int(config.threads or torch.get_num_threads())}


__all__ = [
    "CLASS_NAMES",
    "TrainConfig",
    "evaluate_examples",
    "fingerprint",
    "fit",
    "partial_path",
    "predict_probabilities",
]
