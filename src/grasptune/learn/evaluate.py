"""Grasp success in simulation: the stand-in for the paper's real-robot trials.

One trial (seeded by ``(seed, trial)``, so every model meets the same poses and the same views):

1. the object is dropped in a random stable pose on a table and settles
   (:class:`grasptune.sim.tabletop.TabletopSim`);
2. a D435-like camera 0.45–0.7 m away, 35–65° above the table, takes one depth view
   (:func:`grasptune.learn.online.capture_cloud`), downsampled at 3 mm with normals;
3. GPG samples hand candidates on that cloud (:func:`grasptune.learn.online.sample_candidates`:
   no collision with the cloud or the table);
4. a scorer ranks the candidates (the network on their closing regions, or a reference);
5. the best one is executed in MuJoCo with the table present: approach 10 cm along the approach
   axis, close with the force cap (25 N), lift 15 cm, hold. Success = the object is still held.

An object's success rate comes with a 95 % Wilson score interval (exact enough at 30 trials,
unlike the normal approximation, and never outside [0, 1]).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from grasptune.errors import GrasptuneError
from grasptune.learn.online import Candidates

NO_CANDIDATE = "no_candidate"
"""Trial outcome when the sampler finds no collision-free hand in the view."""
WILSON_Z = 1.959963984540054
"""Normal quantile of a two-sided 95 % interval."""


@dataclass(frozen=True)
class TrialContext:
    """What a scorer may know about a trial besides the candidates.

    The network scorer uses only the candidates (their regions and the view's centroid);
    reference scorers (force closure on the true mesh) use the truth to bound what a perfect
    ranker could do.

    Attributes:
        mesh: the object's ``trimesh.Trimesh``, metres, object frame.
        object_pose: (4, 4) object-to-world of the settled object.
        max_opening: the gripper's W, metres.
    """

    mesh: Any
    object_pose: np.ndarray
    max_opening: float


class Scorer(Protocol):
    """Ranks candidates: higher is better; returns (M,) float."""

    def __call__(self, candidates: Candidates, context: TrialContext) -> np.ndarray: ...


class NetworkScorer:
    """The grasp network's expected class value ``p_good + 0.5·p_mid`` per candidate.

    Exactly the network's output on the P = 750 resampled regions, computed faster: a region
    with n < P distinct points holds them in its first n columns and repeats after
    (:func:`grasptune.geometry.closing_region.closing_regions`), and repeats change neither the
    max-pool nor the per-point layers, so regions are scored in groups of similar n on their
    first ``max(n)`` columns only (a single-view region holds 18–139 distinct points, 5th to
    95th percentile in ``benchmarks/learning.py``, so most of the 750 are repeats).
    """

    def __init__(self, model, name: str = "model", group: int = 128):
        self.model = model
        self.name = name
        self.group = group

    def __call__(self, candidates: Candidates, context: TrialContext) -> np.ndarray:
        from grasptune.learn.labels import class_scores
        from grasptune.learn.model import resample_points
        from grasptune.learn.train import predict_probabilities

        points = candidates.points
        wanted = self.model.config.num_points
        if points.shape[1] != wanted:
            points = resample_points(points, wanted, np.random.default_rng(0))
        counts = np.clip(np.asarray(candidates.counts), 1, wanted)
        order = np.argsort(counts, kind="stable")
        scores = np.empty(len(points))
        for start in range(0, len(order), self.group):
            index = order[start : start + self.group]
            columns = int(counts[index].max())
            probabilities = predict_probabilities(
                self.model, points[index, :columns], candidates.centroids[index]
            )
            scores[index] = class_scores(probabilities)
        return scores


def true_min_friction(candidates: Candidates, context: TrialContext) -> np.ndarray:
    """Force closure of each candidate on the true posed mesh: (M,) smallest μ (inf: none).

    The contacts are where each pad's centre line, closing from the open fingers along the
    closing axis, first meets the object (mesh ray casts from both sides).
    """
    from grasptune.geometry.force_closure import min_friction

    m = len(candidates)
    if m == 0:
        return np.zeros(0)
    rotation, origin = candidates.poses[:, :3, :3], candidates.poses[:, :3, 3]
    inverse = np.linalg.inv(context.object_pose)
    local_rot = inverse[:3, :3] @ rotation  # (M, 3, 3) grasp frames in the object frame
    local_origin = origin @ inverse[:3, :3].T + inverse[:3, 3]
    closing = local_rot[:, :, 1]  # (M, 3)
    half = context.max_opening / 2
    starts = np.concatenate([local_origin - half * closing, local_origin + half * closing])
    directions = np.concatenate([closing, -closing])
    locations, ray_index, triangles = context.mesh.ray.intersects_location(
        starts, directions, multiple_hits=False
    )
    distance = np.full(2 * m, np.inf)
    contact = np.zeros((2 * m, 3))
    normal = np.zeros((2 * m, 3))
    travel = np.einsum("ij,ij->i", locations - starts[ray_index], directions[ray_index])
    inside = (travel >= 0) & (travel <= context.max_opening)
    distance[ray_index[inside]] = travel[inside]
    contact[ray_index[inside]] = locations[inside]
    normal[ray_index[inside]] = context.mesh.face_normals[triangles[inside]]
    mu = min_friction(
        np.stack([contact[:m], contact[m:]], axis=1), np.stack([normal[:m], normal[m:]], axis=1)
    )
    hit = np.isfinite(distance[:m]) & np.isfinite(distance[m:])
    return np.where(hit, mu, np.inf)


class ForceClosureScorer:
    """Reference ranking by force closure on the true mesh (``worst=True``: the reverse)."""

    def __init__(self, worst: bool = False):
        self.worst = worst
        self.name = "force_closure_worst" if worst else "force_closure"

    def __call__(self, candidates: Candidates, context: TrialContext) -> np.ndarray:
        mu = true_min_friction(candidates, context)
        finite = np.where(np.isfinite(mu), mu, 1e6)
        return finite if self.worst else -finite


@dataclass(frozen=True)
class EvaluateConfig:
    """Evaluation settings.

    Attributes:
        trials: trials per object.
        seed: seeds the poses, views, noise and sampling (trial t uses ``(seed, t)``).
        num_samples: cloud points GPG grows hands from per view.
        density: object density, kg/m³ (None: the simulation default).
        gripper: built-in gripper name or YAML path.
    """

    trials: int = 30
    seed: int = 0
    num_samples: int = 100
    density: float | None = None
    gripper: str = "franka"

    def __post_init__(self) -> None:
        if self.trials < 1:
            raise GrasptuneError(f"trials must be at least 1, got {self.trials}")
        if self.num_samples < 1:
            raise GrasptuneError(f"num_samples must be at least 1, got {self.num_samples}")


def wilson_interval(successes: int, trials: int, z: float = WILSON_Z) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion."""
    if trials == 0:
        return (0.0, 1.0)
    p = successes / trials
    denominator = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denominator
    half = z * np.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denominator
    return (max(0.0, float(centre - half)), min(1.0, float(centre + half)))


def load_evaluation_object(path: str | Path):
    """A mesh file (or a grasptune dataset, whose stored mesh is used) → ``trimesh.Trimesh``."""
    path = Path(path)
    if path.suffix.lower() in (".h5", ".hdf5"):
        from grasptune.io.dataset import read_mesh

        return read_mesh(path)
    from grasptune.io.mesh import load_object

    return load_object(path).mesh


TrialFn = Callable[[str, int, dict], None]
"""``on_trial(object_name, trial, record)`` after each trial."""


def evaluate_object(
    mesh,
    scorers: dict[str, Scorer],
    config: EvaluateConfig,
    *,
    name: str = "object",
    on_trial: TrialFn | None = None,
    completed: dict[str, list[dict]] | None = None,
) -> dict[str, dict]:
    """Run ``config.trials`` trials of every scorer on one object, paired (same poses, views).

    Args:
        completed: per scorer, the records of trials 0 … k−1 from an interrupted run (the same
            k for every scorer); those trials are not run again. Trial t is seeded by
            ``(seed, t)`` alone, so resuming gives the records an uninterrupted run would.

    Returns:
        scorer name → {trials, successes, success_rate, ci95, reasons, records, seconds}.
    """
    from grasptune.gripper import load_gripper
    from grasptune.learn.online import (
        capture_cloud,
        preprocess_cloud,
        sample_candidates,
        table_scene,
        view_camera,
    )
    from grasptune.reconstruct.render import Renderer
    from grasptune.sim.tabletop import TabletopSim

    gripper = load_gripper(config.gripper)
    sim = TabletopSim(mesh, gripper, density=config.density)
    completed = completed or {}
    records: dict[str, list[dict]] = {s: list(completed.get(s, [])) for s in scorers}
    done = {len(r) for r in records.values()}
    if len(done) != 1 or done.pop() > config.trials:
        raise GrasptuneError("the completed trials must be the same first trials for every scorer")
    first = len(next(iter(records.values())))
    seconds = {s: float(sum(r["seconds"] for r in records[s])) for s in scorers}
    for trial in range(first, config.trials):
        started = time.perf_counter()
        rng = np.random.default_rng([config.seed, trial])
        pose = sim.sample_pose(rng)
        scene = table_scene(mesh.vertices, mesh.faces, pose)
        target = scene.vertices.mean(axis=0)
        camera = view_camera(target, rng)
        cloud = preprocess_cloud(capture_cloud(scene, camera, rng, renderer=Renderer(scene)))
        try:
            candidates = sample_candidates(cloud, gripper, rng, num_samples=config.num_samples)
        except GrasptuneError:
            candidates = None
        shared = time.perf_counter() - started
        context = TrialContext(mesh, pose, gripper.max_opening)
        for scorer_name, scorer in scorers.items():
            started = time.perf_counter()
            record: dict[str, Any] = {"trial": trial, "candidates": 0}
            if candidates is None or len(candidates) == 0:
                record.update(success=False, reason=NO_CANDIDATE)
            else:
                scores = np.asarray(scorer(candidates, context), dtype=float)
                best = int(np.argmax(scores))
                outcome = sim.execute(pose, candidates.poses[best])
                record.update(
                    success=bool(outcome.success),
                    reason=outcome.reason,
                    candidates=len(candidates),
                    score=float(scores[best]),
                    lift=float(outcome.lift),
                    push=float(outcome.push),
                )
            record["seconds"] = shared + time.perf_counter() - started
            seconds[scorer_name] += record["seconds"]
            records[scorer_name].append(record)
            if on_trial is not None:
                on_trial(name, trial, {"scorer": scorer_name, **record})
    return {s: _summarise(records[s], seconds[s]) for s in scorers}


def _summarise(records: list[dict], seconds: float) -> dict:
    successes = sum(r["success"] for r in records)
    reasons: dict[str, int] = {}
    for r in records:
        reasons[r["reason"]] = reasons.get(r["reason"], 0) + 1
    lo, hi = wilson_interval(successes, len(records))
    return {
        "trials": len(records),
        "successes": int(successes),
        "success_rate": successes / len(records) if records else 0.0,
        "ci95": [lo, hi],
        "reasons": reasons,
        "seconds": seconds,
        "records": records,
    }


def evaluate_objects(
    paths: Sequence[str | Path],
    scorers: dict[str, Scorer],
    config: EvaluateConfig,
    *,
    on_trial: TrialFn | None = None,
) -> dict[str, dict[str, dict]]:
    """Every object file against every scorer: object name (file stem) → scorer → summary."""
    if not paths:
        raise GrasptuneError("no object files given")
    names = [Path(p).stem for p in paths]
    if len(set(names)) != len(names):
        raise GrasptuneError("two object files share a name (file stem); rename one")
    meshes = [load_evaluation_object(p) for p in paths]  # fail on a bad file before any trial
    return {
        name: evaluate_object(mesh, scorers, config, name=name, on_trial=on_trial)
        for name, mesh in zip(names, meshes)
    }
