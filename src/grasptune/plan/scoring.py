"""Scorers: what ranks a view's grasp candidates (higher is better).

:class:`NetworkScorer` is the grasp network on the candidates' closing regions;
:class:`ForceClosureScorer` is force closure on a known mesh (the reference of the evaluation,
or of a user who has the object's mesh and its pose in the view).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from grasptune.errors import GrasptuneError
from grasptune.learn.truth import min_friction_on_truth, truth_collisions
from grasptune.plan.candidates import Candidates


@dataclass(frozen=True)
class KnownObject:
    """What a scorer may know about the scene besides the candidates: the true object.

    The network scorer uses only the candidates (their regions and the view's centroid);
    reference scorers (force closure on the true mesh) use the object to bound what a perfect
    ranker could do, in simulation or where a real object's mesh and pose are known.

    Attributes:
        mesh: the object's ``trimesh.Trimesh``, metres, object frame.
        object_pose: (4, 4) object-to-world (the candidates' frame) of the posed object.
        max_opening: the gripper's W, metres.
        surface: (S, 3) surface samples of the mesh, object frame, metres
            (:data:`grasptune.learn.truth.TRUTH_SPACING` apart), for collision tests.
        boxes: (B, 2, 3) the gripper's collision boxes, grasp frame, metres.
    """

    mesh: Any
    object_pose: np.ndarray
    max_opening: float
    surface: np.ndarray | None = None
    boxes: np.ndarray | None = None

    def truth_collisions(self, poses: np.ndarray) -> np.ndarray:
        """(M,) bool: the hands at (M, 4, 4) world poses hold a point of the true object."""
        if self.surface is None or self.boxes is None:
            raise GrasptuneError("this known object has no surface samples for collision tests")
        return truth_collisions(self.surface, self.object_pose, poses, self.boxes)


class Scorer(Protocol):
    """Ranks candidates: higher is better; returns (M,) float. ``known`` is None where nothing
    but the view is known (a real camera)."""

    def __call__(self, candidates: Candidates, known: KnownObject | None) -> np.ndarray: ...


def gravity_in_grasp_frames(poses: np.ndarray) -> np.ndarray:
    """(M, 3) float32 unit direction of gravity in each grasp frame, for grasp poses (M, 4, 4)
    in a world frame whose +z is up (the table's; a robot base standing upright)."""
    return (-np.asarray(poses)[:, 2, :3]).astype(np.float32)


def grasp_context(centroids: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """(M, 6) float32: each grasp's visible centroid (M, 3, metres) and the direction of gravity,
    both in the grasp frame, as the network's context input takes them
    (:func:`grasptune.learn.model.centroid_tensor` keeps what a model uses)."""
    return np.concatenate(
        [np.asarray(centroids, np.float32), gravity_in_grasp_frames(poses)], axis=1
    )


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

    def __call__(self, candidates: Candidates, known: KnownObject | None = None) -> np.ndarray:
        from grasptune.learn.labels import class_scores
        from grasptune.learn.model import predict_probabilities, resample_points

        points = candidates.points
        wanted = self.model.config.num_points
        if points.shape[1] != wanted:
            points = resample_points(points, wanted, np.random.default_rng(0))
        counts = np.clip(np.asarray(candidates.counts), 1, wanted)
        context = grasp_context(candidates.centroids, candidates.poses)
        order = np.argsort(counts, kind="stable")
        scores = np.empty(len(points))
        for start in range(0, len(order), self.group):
            index = order[start : start + self.group]
            columns = int(counts[index].max())
            probabilities = predict_probabilities(
                self.model, points[index, :columns], context[index]
            )
            scores[index] = class_scores(probabilities)
        return scores


def true_min_friction(candidates: Candidates, known: KnownObject) -> np.ndarray:
    """Force closure of each candidate on the true posed mesh: (M,) smallest μ (inf: none);
    :func:`grasptune.learn.truth.min_friction_on_truth`."""
    return min_friction_on_truth(candidates.poses, known.mesh, known.object_pose, known.max_opening)


class ForceClosureScorer:
    """Reference ranking by force closure on the true mesh (``worst=True``: the reverse)."""

    def __init__(self, worst: bool = False):
        self.worst = worst
        self.name = "force_closure_worst" if worst else "force_closure"

    def __call__(self, candidates: Candidates, known: KnownObject | None = None) -> np.ndarray:
        if known is None:
            raise GrasptuneError(
                f"the {self.name} scorer needs the object's mesh and pose (a KnownObject)"
            )
        mu = true_min_friction(candidates, known)
        finite = np.where(np.isfinite(mu), mu, 1e6)
        return finite if self.worst else -finite
