"""Training examples from grasptune datasets: closing regions, classes, and the replay set.

Each dataset file (one object) gives its grasps' closing regions as a camera would see them
(:mod:`grasptune.learn.views`, the default) or as stored in the file (the whole-mesh regions), and
their classes (:mod:`grasptune.learn.labels`): from simulation outcomes when the file has them and
``labels`` is ``auto`` or ``sim``, from force closure otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from grasptune.errors import GrasptuneError
from grasptune.geometry.rotations import points_in_frames
from grasptune.io.hashing import file_sha256
from grasptune.learn.labels import BAD, CLASS_NAMES, LABEL_SOURCES, friction_classes, sim_classes
from grasptune.learn.model import resample_points, with_context_width
from grasptune.learn.views import view_regions

MIN_REGION_POINTS = 10
"""Regions with fewer visible points are not used: too little for the network to judge, and the
online sampler does not propose them either."""
NEGATIVE_FRACTION = 0.25
"""Colliding hands added per dataset, as a share of its grasps (see :func:`collision_negatives`)."""
NEGATIVE_SHIFT = (0.01, 0.035)
"""Range of the sideways shift along the closing axis that makes a negative, metres."""
NEGATIVE_SAMPLE_SPACING = 0.002
"""Surface sample spacing for the negatives' collision test, metres."""
REPLAY_POINTS = 256
"""Points kept per replay region (resampled back to P when used)."""


@dataclass
class GraspExamples:
    """Closing regions with classes, from one or more objects.

    Attributes:
        points: (N, P, 3) float32, metres, grasp frame.
        centroids: (N, 6) float32, the object's visible centroid in each grasp frame, metres
            (the view's points for single-view regions and simulated table views, the whole
            surface for stored regions), then the direction of gravity in the grasp frame
            (simulated table views; zeros where there is none, as for free-floating dataset
            grasps). (N, 3) arrays are read as centroids without gravity.
        labels: (N,) int64 class per grasp (:data:`CLASS_NAMES`).
        source: (N,) int64 index into ``names``.
        names: object names, one per source.
        sources: per object, what the examples were made from (file, sha256, label source, counts).
        view: (N,) int64, the simulated table view (:mod:`grasptune.learn.scenes`) of its
            object the example is a candidate of, numbered from 0; −1 for a dataset grasp
            (None: no example is a view's).
    """

    points: np.ndarray
    centroids: np.ndarray
    labels: np.ndarray
    source: np.ndarray
    names: list[str]
    sources: list[dict] = field(default_factory=list)
    view: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.labels)

    def take(self, index: np.ndarray) -> GraspExamples:
        return GraspExamples(
            self.points[index],
            self.centroids[index],
            self.labels[index],
            self.source[index],
            self.names,
            self.sources,
            None if self.view is None else self.view[index],
        )

    def is_table_view(self) -> np.ndarray:
        """(N,) bool: the example is a table view's candidate."""
        return self.view_ids() >= 0

    def view_ids(self) -> np.ndarray:
        """(N,) int64: :attr:`view`, all −1 when None."""
        if self.view is None:
            return np.full(len(self.labels), -1, dtype=np.int64)
        return self.view

    def class_counts(self) -> dict[str, int]:
        counts = np.bincount(self.labels, minlength=len(CLASS_NAMES))
        return {name: int(c) for name, c in zip(CLASS_NAMES, counts)}

    @staticmethod
    def concatenate(parts: list[GraspExamples]) -> GraspExamples:
        names: list[str] = []
        sources: list[dict] = []
        shifted = []
        for part in parts:
            shifted.append(part.source + len(names))
            names += part.names
            sources += part.sources
        return GraspExamples(
            np.concatenate([p.points for p in parts]),
            np.concatenate([p.centroids for p in parts]),
            np.concatenate([p.labels for p in parts]),
            np.concatenate(shifted),
            names,
            sources,
            np.concatenate([p.view_ids() for p in parts]),
        )


def collision_negatives(
    mesh, poses: np.ndarray, gripper, count: int, rng: np.random.Generator
) -> np.ndarray:
    """Hands that collide with the object, made by shifting dataset grasps sideways.

    A camera sees one side of the object, so the online sampler proposes hands whose far finger
    ends up inside the object's hidden side: their visible closing region (one wall beside one
    pad) looks like that of a good grasp whose other wall is hidden. The datasets hold only
    collision-free grasps, so without these negatives the network never learns that such a
    region is a gamble. Each negative is a dataset grasp moved along its closing axis by
    :data:`NEGATIVE_SHIFT` (either way) and along its approach by ±1 cm, kept when a palm or
    finger box then holds a surface point of the object; its class is bad. (The caller then
    keeps only those whose collision its view does not show, as the online sampler would have
    rejected the others.)

    Args:
        mesh: ``trimesh.Trimesh``, metres, object frame.
        poses: (N, 4, 4) the dataset's grasp poses, object frame.
        gripper: the dataset's :class:`~grasptune.gripper.GripperSpec`.
        count: negatives wanted (fewer when not enough shifts collide).
        rng: draws the grasps and shifts.

    Returns:
        (M, 4, 4) colliding poses, M <= count.
    """
    from grasptune.geometry.collision import collides
    from grasptune.geometry.point_grid import build_grid
    from grasptune.geometry.surface import sample_even

    if count <= 0 or len(poses) == 0:
        return np.zeros((0, 4, 4))
    tries = 2 * count
    chosen = poses[rng.integers(0, len(poses), tries)].copy()
    side = rng.choice([-1.0, 1.0], tries) * rng.uniform(*NEGATIVE_SHIFT, tries)
    forward = rng.uniform(-0.01, 0.01, tries)
    chosen[:, :3, 3] += side[:, None] * chosen[:, :3, 1] + forward[:, None] * chosen[:, :3, 0]
    samples = sample_even(mesh, NEGATIVE_SAMPLE_SPACING, rng)
    grid = build_grid(samples.points, 0.005)
    hit = collides(grid, chosen[:, :3, :3], chosen[:, :3, 3], gripper.boxes().collision)
    return chosen[hit][:count]


#: The spawn key of the training data's random stream (:func:`training_stream`).
TRAINING_STREAM = 1


def training_stream(seed: int) -> np.random.Generator:
    """The random stream of one dataset's training examples (subset, views, table scenes).

    A child of ``seed`` with its own spawn key: an evaluation's streams
    (``default_rng([seed, trial])`` and ``[seed, trial, k]``, :mod:`grasptune.evaluation`) have
    none, so no training scene draws what an evaluation trial of any seed draws, whatever seeds
    a user gives the two (``run`` gives both its one ``--seed``).
    """
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(TRAINING_STREAM,)))


def load_examples(
    path: str | Path,
    *,
    labels: str = "auto",
    num_points: int = 750,
    max_grasps: int | None = None,
    partial_views: bool = True,
    seed: int = 0,
    negatives: bool = True,
    scene_views: int = 0,
    scene_labels: str = "executed",
    scene_physics: str = "training",
    scene_candidates: int | None = None,
    scene_slip_mid: float = 0.0,
    scene_draws: int = 1,
    scorer=None,
) -> GraspExamples:
    """Examples of one dataset file.

    Args:
        path: a grasptune dataset (``generate``, optionally ``simulate``).
        labels: ``auto`` (simulation when present, else force closure), ``friction`` or ``sim``.
        num_points: P per region.
        max_grasps: keep a random subset of at most this many grasps.
        partial_views: regions as a single camera view sees them (else the stored regions).
        seed: seeds the subset, the views and the resampling.
        negatives: add colliding hands (:func:`collision_negatives`), :data:`NEGATIVE_FRACTION`
            of the grasps, with class bad.
        scene_views: add the online candidates of this many simulated views of the object
            (:func:`grasptune.learn.scenes.scene_examples`), labelled as ``scene_labels``
            (executed in MuJoCo under ``scene_physics``, or by the true mesh), chosen with
            ``scorer`` (the model being trained) when given, ``scene_candidates`` per view
            (None: :data:`grasptune.learn.scenes.SCENE_CANDIDATES`; 0: all).
        scene_slip_mid: metres; held picks that slid more than this are mid (0: off;
            :func:`grasptune.learn.scenes.scene_examples`).
        scene_draws: physics draws per executed view, one example per candidate and draw.
    """
    from grasptune.io.dataset import read_gripper, read_mesh, read_scores, read_sim, sim_groups

    if labels not in LABEL_SOURCES:
        raise GrasptuneError(f"labels must be one of {', '.join(LABEL_SOURCES)}, got {labels!r}")
    if negatives and not partial_views:
        raise GrasptuneError("collision negatives need partial views (their regions are cut)")
    path = Path(path)
    rng = training_stream(seed)
    scores = read_scores(path)
    mesh = read_mesh(path)
    name = str(mesh.metadata.get("name", path.stem))
    gripper = read_gripper(path)
    min_friction = scores["min_friction"]
    source = "friction"
    sims = sim_groups(path) if labels != "friction" else []
    if labels == "sim" and not sims:
        raise GrasptuneError(f"{path} has no simulation results; run grasptune simulate first")
    if sims:
        sim = read_sim(path)
        classes = sim_classes(min_friction, sim["failure"])
        source = f"sim/{sim['name']}"
    else:
        classes = friction_classes(min_friction)
    index = np.arange(len(classes))
    if max_grasps is not None and len(index) > max_grasps:
        index = np.sort(rng.choice(index, size=max_grasps, replace=False))
    poses = scores["poses"][index]
    classes = classes[index]
    num_negatives = 0
    if negatives:
        extra = collision_negatives(
            mesh, poses, gripper, round(4 * NEGATIVE_FRACTION * len(poses)), rng
        )
        num_negatives = len(extra)
        poses = np.concatenate([poses, extra])
        classes = np.concatenate([classes, np.full(num_negatives, BAD, dtype=np.int64)])
    if partial_views:
        boxes = gripper.boxes()
        regions = view_regions(
            mesh, poses, boxes.closing_region, num_points, rng, collision_boxes=boxes.collision
        )
        points, counts, centroids = regions.points, regions.counts, regions.centroids
        # Negatives the view shows colliding would never be proposed online: drop them, and
        # keep at most NEGATIVE_FRACTION of the grasps.
        hidden = np.flatnonzero(~regions.visible_collision[len(index) :]) + len(index)
        hidden = hidden[: round(NEGATIVE_FRACTION * len(index))]
        chosen = np.concatenate([np.arange(len(index)), hidden])
        points, counts, classes = points[chosen], counts[chosen], classes[chosen]
        centroids = centroids[chosen]
        num_negatives = len(hidden)
    else:
        from grasptune.io.dataset import read_grasps

        _, stored = read_grasps(path)
        points = resample_points(stored.points[index], num_points, rng)
        counts = stored.counts[index]
        centroids = points_in_frames(mesh.centroid, poses[:, :3, :3], poses[:, :3, 3]).astype(
            np.float32
        )
    keep = counts >= MIN_REGION_POINTS
    labels_kept = classes[keep]
    points, centroids = points[keep], with_context_width(centroids[keep])
    scene_info: dict = {}
    if scene_views > 0:
        from grasptune.learn.scenes import SCENE_CANDIDATES, scene_examples

        scene_points, scene_centroids, scene_classes, scene_info, scene_view = scene_examples(
            mesh,
            gripper,
            scene_views,
            num_points,
            rng,
            labels=scene_labels,
            physics=scene_physics,
            scorer=scorer,
            per_view=SCENE_CANDIDATES if scene_candidates is None else (scene_candidates or None),
            slip_mid=scene_slip_mid,
            draws=scene_draws,
        )
        points = np.concatenate([points, scene_points])
        centroids = np.concatenate([centroids, scene_centroids])
        labels_kept = np.concatenate([labels_kept, scene_classes])
    view = np.full(len(labels_kept), -1, dtype=np.int64)
    if scene_views > 0:
        view[int(keep.sum()) :] = scene_view
    info = {
        "file": str(path),
        "sha256": file_sha256(path),
        "labels": source,
        "partial_views": partial_views,
        "grasps": int(keep[: len(index)].sum()),
        "collision_negatives": int(keep[len(keep) - num_negatives :].sum()),
        "dropped_sparse": int((~keep).sum()),
        **scene_info,
        "classes": {n: int(c) for n, c in zip(CLASS_NAMES, np.bincount(labels_kept, minlength=3))},
    }
    return GraspExamples(
        points,
        centroids,
        labels_kept,
        np.zeros(len(labels_kept), dtype=np.int64),
        [name],
        [info],
        view,
    )


def weight_table_views(
    examples: GraspExamples, share: float, max_repeat: int, rng: np.random.Generator
) -> GraspExamples:
    """Repeat the table-view examples so that they make up about ``share`` of each object's.

    The executed table views are the only examples labelled by what happens at grasp time, and
    fewer than the dataset's (about 5,300 per object with 96 views, against about 6,000 dataset
    grasps and their hidden-collision negatives), so they are weighted up by repetition, at most
    ``max_repeat`` times each; the order is shuffled.
    """
    view = examples.is_table_view()
    chosen = [np.arange(len(examples))]
    for s in np.unique(examples.source):
        mine = examples.source == s
        views = np.flatnonzero(mine & view)
        others = int((mine & ~view).sum())
        if not len(views) or not others:
            continue
        repeat = min(max_repeat, max(1, round(share / (1 - share) * others / len(views))))
        chosen += [views] * (repeat - 1)
    index = np.concatenate(chosen)
    return examples.take(rng.permutation(index))


def split_validation(
    examples: GraspExamples, fraction: float, rng: np.random.Generator
) -> tuple[GraspExamples, GraspExamples]:
    """A random validation split taken within every object (so each object is in both)."""
    if not 0.0 <= fraction < 1.0:
        raise GrasptuneError(f"validation fraction must be in [0, 1), got {fraction}")
    val = np.zeros(len(examples), dtype=bool)
    for s in np.unique(examples.source):
        mine = np.flatnonzero(examples.source == s)
        count = round(fraction * len(mine))
        val[rng.choice(mine, size=count, replace=False)] = True
    return examples.take(np.flatnonzero(~val)), examples.take(np.flatnonzero(val))


def make_replay(
    examples: GraspExamples,
    per_object: int,
    region_box: np.ndarray,
    rng: np.random.Generator,
    view_share: float = 0.5,
) -> dict:
    """A compact sample of ``examples`` to replay while fine-tuning (kept in the model file).

    Per object, ``per_object`` examples: up to ``view_share`` of them simulated table views'
    candidates (the regions the network meets at grasp time), the rest its other examples (all
    of one kind when the other is missing). Points are quantised to 8 bits per coordinate over
    the closing-region box (0.33 mm steps over an 85 mm opening, well under the 1 mm sensor
    noise) and cut to :data:`REPLAY_POINTS` points.
    """
    view = examples.is_table_view()
    chosen = []
    for s in np.unique(examples.source):
        views = np.flatnonzero((examples.source == s) & view)
        others = np.flatnonzero((examples.source == s) & ~view)
        count = min(per_object, len(views) + len(others))
        from_views = min(len(views), max(round(view_share * count), count - len(others)))
        chosen.append(rng.choice(views, size=from_views, replace=False))
        chosen.append(rng.choice(others, size=count - from_views, replace=False))
    index = np.sort(np.concatenate(chosen)).astype(np.int64)
    points = resample_points(examples.points[index], REPLAY_POINTS, rng)
    lo, hi = region_box[0].astype(np.float32), region_box[1].astype(np.float32)
    quantised = np.clip(np.round((points - lo) / (hi - lo) * 255.0), 0, 255).astype(np.uint8)
    return {
        "points_u8": quantised,
        "centroids": examples.centroids[index].astype(np.float32),
        "box": np.asarray(region_box, dtype=np.float32),
        "labels": examples.labels[index].astype(np.int64),
        "source": examples.source[index].astype(np.int64),
        "names": list(examples.names),
    }


def replay_examples(replay: dict, num_points: int, rng: np.random.Generator) -> GraspExamples:
    """The replay set of a model file as examples with ``num_points`` points.

    Replay sets written before the centroid input existed have no centroids: theirs are NaN, which
    :func:`grasptune.learn.train.fit` refuses for a model that takes centroids.
    """
    box = np.asarray(replay["box"], dtype=np.float32)
    points = box[0] + np.asarray(replay["points_u8"], dtype=np.float32) / 255.0 * (box[1] - box[0])
    return GraspExamples(
        resample_points(points, num_points, rng),
        replay_centroids(replay),
        np.asarray(replay["labels"], dtype=np.int64),
        np.asarray(replay["source"], dtype=np.int64),
        list(replay["names"]),
        [{"replay": True}] * len(replay["names"]),
    )


def replay_centroids(replay: dict) -> np.ndarray:
    """(N, 6) float32 centroids and gravity directions of a replay set (gravity zero in sets
    written before it was kept); centroids NaN in sets written before they were kept."""
    if "centroids" in replay:
        return with_context_width(np.asarray(replay["centroids"], dtype=np.float32))
    return with_context_width(np.full((len(replay["labels"]), 3), np.nan, dtype=np.float32))


def class_weights(labels: np.ndarray, num_classes: int) -> np.ndarray:
    """Inverse-frequency class weights, normalised to mean 1 over the examples (good grasps are
    the rarest class: the shipped base model's examples are 13 % good, 62 % bad)."""
    counts = np.bincount(labels, minlength=num_classes).astype(float)
    weights = np.where(counts > 0, len(labels) / np.maximum(counts, 1) / num_classes, 0.0)
    return weights


__all__ = [
    "GraspExamples",
    "class_weights",
    "load_examples",
    "make_replay",
    "replay_centroids",
    "replay_examples",
    "split_validation",
]
