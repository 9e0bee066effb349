"""Training examples from simulated tabletop views: the online candidates, labelled.

The dataset's grasps are made on the whole mesh, so every one of them is collision-free, and
their single-view regions (:mod:`grasptune.learn.views`) only approximate what the online
sampler proposes at grasp time: hands seen from one side, whose far finger may end inside the
hidden side, whose grasp may hold the force but not the weight's torque, on an object resting on
a table. So the object's own mesh (which the user has: it is what the grasps were generated
from) is put on the virtual table in random stable poses, seen by the evaluation's camera, and
the online sampler runs on each view exactly as in :mod:`grasptune.evaluation.trials`. Of each
view's candidates, :data:`SCENE_CANDIDATES` are labelled: the :data:`SCENE_TOP` that the model
being fine-tuned ranks best (the picks it would make) and a random draw of the others. The
examples come with the regions the network will see.

Labels (:data:`SCENE_LABELS`):

* ``executed``: each chosen candidate is picked in MuJoCo with the table
  (:func:`grasptune.sim.tabletop.execute_grasps`, a view's candidates as one batch), under
  physics drawn per view from :data:`grasptune.learn.variation.TRAINING` (or the nominal
  physics): held is good, anything else bad, and a hand blocked only by the convex
  decomposition (clear of the true mesh) is left out.
* ``force-closure``: the truth rules: a palm or finger box that holds a point of the true mesh
  (2 mm surface samples) makes a candidate bad, and so does a weight torque about the closing
  axis of :data:`MAX_GRAVITY_TORQUE` or more (:func:`gravity_torque`); otherwise its class is
  that of force closure on the true mesh (:func:`grasptune.learn.truth.min_friction_on_truth`).

The object's mass is ``mesh.metadata["mass"]`` (a dataset's recorded mass) or, without one,
:data:`grasptune.sim.protocol.DEFAULT_DENSITY`. ``--scene-views 0`` turns the views off. Why
these labels and what they buy: ``docs/learning.md``.
"""

from __future__ import annotations

import numpy as np

from grasptune.defaults import SCENE_CANDIDATES
from grasptune.learn.labels import BAD, GOOD, MID, friction_classes
from grasptune.learn.truth import (
    DECOMPOSITION_BLOCK,
    TRUTH_SPACING,
    decomposition_blocks,
    min_friction_on_truth,
    truth_collisions,
)

MAX_GRAVITY_TORQUE = 0.2
"""Gravity torque about the closing axis, N m, from which a force-closure label is bad (the pads
at the 25 N force cap; measured by ``benchmarks/sim_transfer.py``)."""


def gravity_torque(poses: np.ndarray, centre_of_mass: np.ndarray, mass: float) -> np.ndarray:
    """Torque of the object's weight about each grasp's closing axis, N m.

    Args:
        poses: (M, 4, 4) grasp poses in the world (z up), metres.
        centre_of_mass: (3,) the object's centre of mass in the world, metres, or (M, 3) one
            per grasp.
        mass: kg.

    Returns:
        (M,) ``|((c − o) × m g) · y|`` with o the grasp origin and y its closing axis.
    """
    from grasptune.sim.trial import GRAVITY

    weight = np.array([0.0, 0.0, -mass * GRAVITY])
    arm = np.asarray(centre_of_mass) - poses[:, :3, 3]
    return np.abs(np.einsum("mi,mi->m", np.cross(arm, weight), poses[:, :3, 1]))


SCENE_LABELS = ("executed", "force-closure")
"""How table-view candidates are labelled: by their outcome when executed in MuJoCo with the
table, or by the true mesh (collision, force closure, weight torque)."""
SCENE_PHYSICS = ("training", "nominal")
"""Physics of the executed views: drawn per view from
:data:`grasptune.learn.variation.TRAINING`, or the nominal values."""
EXECUTION_THREADS = 2
"""Rollout threads of the executed views (56 picks of a view: 33 picks/s on one thread, 57 on
two, 2-core machine, ``benchmarks/tabletop.py``)."""
SCENE_TOP = 16
"""Of a view's labelled candidates, how many are the scorer's best (the picks it would make)."""


def _chosen(candidates, scorer, count: int | None, rng: np.random.Generator) -> np.ndarray:
    """Indices of the candidates a view labels: every one when ``count`` is None or there are
    no more; else the top :data:`SCENE_TOP` by ``scorer`` (random ones without a scorer) and
    random others, ``count`` in all."""
    m = len(candidates)
    if count is None or m <= count:
        return np.arange(m)
    scores = (
        np.asarray(scorer(candidates), dtype=float) if scorer is not None else rng.uniform(size=m)
    )
    top = np.argsort(-scores, kind="stable")[:SCENE_TOP]
    rest = np.setdiff1d(np.arange(len(scores)), top)
    extra = rng.choice(rest, size=count - len(top), replace=False)
    return np.sort(np.concatenate([top, extra]))


def _executed_classes(sim, draw, pose, poses, threads, slip_mid, surface, boxes, counts):
    """Classes of one view's chosen candidates picked under one physics draw.

    Args:
        sim: the :class:`~grasptune.sim.tabletop.TabletopSim` of the object.
        draw: the physics draw (:mod:`grasptune.learn.variation`).
        pose: (4, 4) the object's resting pose on the table, metres.
        poses: (M, 4, 4) the candidates' grasp poses in the world, metres.
        threads: rollout threads.
        slip_mid: metres, as in :func:`scene_examples`.
        surface: (S, 3) samples of the true mesh in the object frame, metres.
        boxes: the hand's collision boxes (:meth:`GripperSpec.boxes`).
        counts: outcome counts by kind, updated in place.

    Returns:
        (M,) int64 classes and (M,) bool: the candidates kept (not a decomposition artefact).
    """
    from grasptune.sim.tabletop import LIFT_HEIGHT

    with sim.physics(draw.physics):
        outcomes = sim.execute_many(pose, poses, threads=threads)
    classes = np.array([GOOD if o.success else BAD for o in outcomes], dtype=np.int64)
    if slip_mid > 0:
        slipped = np.array([o.success and o.lift < LIFT_HEIGHT - slip_mid for o in outcomes])
        classes[slipped] = MID
        counts["held_slipped"] = counts.get("held_slipped", 0) + int(slipped.sum())
    keep = ~decomposition_blocks([o.blocked_by for o in outcomes], poses, surface, pose, boxes)
    counts[DECOMPOSITION_BLOCK] = counts.get(DECOMPOSITION_BLOCK, 0) + int((~keep).sum())
    for o, k in zip(outcomes, keep):
        if k:
            counts[o.reason] = counts.get(o.reason, 0) + 1
    return classes, keep


def scene_examples(
    mesh,
    gripper,
    num_views: int,
    num_points: int,
    rng: np.random.Generator,
    *,
    labels: str = "executed",
    physics: str = "training",
    scorer=None,
    per_view: int | None = SCENE_CANDIDATES,
    threads: int = EXECUTION_THREADS,
    slip_mid: float = 0.0,
    draws: int = 1,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict, np.ndarray]:
    """Online candidates on ``num_views`` simulated views of ``mesh``, labelled.

    Each view puts the mesh on the table in a random stable pose, captures one depth view and
    samples GPG candidates on it exactly as :mod:`grasptune.evaluation.trials` does. Of each
    view's candidates, ``per_view`` are labelled (:func:`_chosen`: the scorer's best and random
    others).

    ``labels="executed"``: each chosen candidate is executed in MuJoCo with the table, batched
    per view (:func:`grasptune.sim.tabletop.execute_grasps`), under the view's physics
    (``physics``): ``held`` is good; ``dropped``, ``missed``, ``unstable`` and ``blocked`` are
    bad, except a block by the convex decomposition where the true mesh is clear, which is
    dropped (the outcome says nothing about the real object). ``labels="force-closure"``: the
    truth rules of the module docstring on the same candidates.

    Args:
        mesh: ``trimesh.Trimesh``, metres, object frame; ``mesh.metadata["mass"]`` (kg) when
            known, else the simulation's default density.
        gripper: the :class:`~grasptune.gripper.GripperSpec`.
        num_views: views (each a new random stable pose and camera).
        num_points: P per returned region.
        rng: draws poses, cameras, noise, physics and the sampler's choices.
        labels: one of :data:`SCENE_LABELS`.
        physics: one of :data:`SCENE_PHYSICS`.
        scorer: ``scorer(candidates) -> (M,) scores`` ranking a view's candidates (the model
            being fine-tuned), or None (the chosen candidates are random).
        per_view: candidates labelled per view (None: all of them).
        threads: rollout threads of the executions.
        slip_mid: metres; when > 0, a ``held`` pick whose object rose less than the lift by
            more than this (it slid or turned in the fingers) is mid instead of good.
        draws: executed views under ``physics="training"``: each view's chosen candidates are
            picked under this many independent physics draws (the object settled under the
            first), one example per candidate and draw with the same region, so that a
            candidate's examples carry its hold rate over the physics ranges instead of one
            draw's outcome. Ignored otherwise.

    Returns:
        points (N, P, 3) float32 in the grasp frame, contexts (N, 6) float32 (the view's
        centroid in each grasp frame, metres, then the direction of gravity there), labels (N,)
        int64, counts by kind, and the view (N,) int64 each candidate came from (0 …
        ``num_views`` − 1).
    """
    from grasptune.errors import GrasptuneError
    from grasptune.geometry.surface import sample_even
    from grasptune.learn.model import resample_points
    from grasptune.learn.variation import NOMINAL_DRAW, TRAINING
    from grasptune.plan.cloud import capture_cloud
    from grasptune.plan.planner import view_candidates
    from grasptune.plan.scoring import grasp_context
    from grasptune.sensing.render import Renderer
    from grasptune.sensing.views import table_scene, view_camera
    from grasptune.sim.protocol import DEFAULT_DENSITY
    from grasptune.sim.scene import object_inertia
    from grasptune.sim.tabletop import TabletopSim, sample_resting_pose

    if labels not in SCENE_LABELS:
        raise GrasptuneError(f"scene labels must be one of {', '.join(SCENE_LABELS)}: {labels!r}")
    if physics not in SCENE_PHYSICS:
        raise GrasptuneError(
            f"scene physics must be one of {', '.join(SCENE_PHYSICS)}: {physics!r}"
        )
    if per_view is not None and per_view < SCENE_TOP:
        raise GrasptuneError(f"per_view must be at least {SCENE_TOP}, got {per_view}")
    mass = mesh.metadata.get("mass")
    inertia = object_inertia(mesh, mass=mass, density=None if mass is not None else DEFAULT_DENSITY)
    sim = TabletopSim(mesh, gripper, mass=inertia.mass) if labels == "executed" else None
    surface = sample_even(mesh, TRUTH_SPACING, rng).points
    # The physics draws have a stream of their own: they do not shift the poses, views and
    # candidates drawn from ``rng`` (the force-closure labels draw the same as without them).
    physics_rng = rng.spawn(1)[0]
    boxes = gripper.boxes().collision
    points, centroids, classes_all, view_all = [], [], [], []
    counts: dict[str, int] = {}
    drawn = sim is not None and physics == "training"  # executed under per-view draws
    for view_number in range(num_views):
        view_draws = [TRAINING.draw(physics_rng) for _ in range(draws)] if drawn else [NOMINAL_DRAW]
        pose = sample_resting_pose(mesh, rng)
        if sim is not None:
            with sim.physics(view_draws[0].physics):
                pose = sim.settle(pose)
        scene = table_scene(mesh.vertices, mesh.faces, pose)
        camera = view_camera(scene.vertices.mean(axis=0), rng)
        try:
            cloud = capture_cloud(scene, camera, rng, renderer=Renderer(scene))
        except GrasptuneError:
            continue  # nothing in view: this view adds nothing
        candidates = view_candidates(cloud, gripper, rng)
        if candidates is None or len(candidates) == 0:
            continue  # no hand fits
        chosen = _chosen(candidates, scorer, per_view, rng)
        poses = candidates.poses[chosen]
        if sim is not None:
            labelled = [
                _executed_classes(sim, draw, pose, poses, threads, slip_mid, surface, boxes, counts)
                for draw in view_draws
            ]
        else:
            hit = truth_collisions(surface, pose, poses, boxes)
            mu = min_friction_on_truth(poses, mesh, pose, gripper.max_opening)
            classes = friction_classes(mu)
            centre = pose[:3, :3] @ inertia.com + pose[:3, 3]
            turns = gravity_torque(poses, centre, inertia.mass) >= MAX_GRAVITY_TORQUE
            classes[hit | turns] = BAD
            counts["hidden"] = counts.get("hidden", 0) + int(hit.sum())
            counts["turning"] = counts.get("turning", 0) + int((turns & ~hit).sum())
            labelled = [(classes, np.ones(len(chosen), dtype=bool))]
        # One region per candidate, shared by its draws' examples.
        used = np.flatnonzero(np.any([keep for _, keep in labelled], axis=0))
        index = chosen[used]
        regions = resample_points(candidates.points[index], num_points, rng)
        contexts = grasp_context(candidates.centroids[index], candidates.poses[index])
        for classes, keep in labelled:
            mine = keep[used]
            points.append(regions[mine])
            centroids.append(contexts[mine])
            classes_all.append(classes[used][mine])
            view_all.append(np.full(int(mine.sum()), view_number, dtype=np.int64))
    if not points:
        empty = np.zeros((0, num_points, 3), np.float32)
        none = np.zeros(0, np.int64)
        return empty, np.zeros((0, 6), np.float32), none, {}, none
    labels_all = np.concatenate(classes_all)
    info = {
        "scene_views": num_views,
        "scene_labels": labels,
        "scene_physics": physics if labels == "executed" else None,
        "scene_draws": draws if drawn else 1,
        "scene_candidates": len(labels_all),
        "scene_outcomes": counts,
        "scene_mass": inertia.mass,
    }
    return (
        np.concatenate(points),
        np.concatenate(centroids),
        labels_all,
        info,
        np.concatenate(view_all),
    )
