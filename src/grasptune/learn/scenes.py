"""Training examples from simulated tabletop views: the online candidates, labelled by the truth.

The dataset's grasps are made on the whole mesh, so every one of them is collision-free, and
their single-view regions (:mod:`grasptune.learn.views`) only approximate what the online
sampler proposes. At grasp time the sampler sees one side of the object and proposes hands whose
far finger may end inside the hidden side: with the first models, 24 of 30 picks on the mustard
bottle lying on its side were such hands, all ``blocked``. Their regions look like good grasps
seen from one side, and nothing in the datasets says how often that gamble loses on this object.

So the object's own mesh (which the user has: it is what the grasps were generated from) is also
put on the virtual table in random stable poses, seen by the same camera, and the online sampler
runs on each view exactly as in :mod:`grasptune.learn.evaluate`. Every candidate is labelled by
the truth: a palm or finger box that holds a point of the true mesh (2 mm surface samples) makes
it bad, and so does a gravity torque about the closing axis of :data:`MAX_GRAVITY_TORQUE` or
more (:func:`gravity_torque`); otherwise its class comes from force closure on the true mesh
(:func:`grasptune.learn.evaluate.true_min_friction`, the friction classes of
:mod:`grasptune.learn.labels`). The examples come with the regions the network will see, in
the proportions it will see them.

The torque rule: force closure says the pads can hold the contact forces, not that they can
stop the object turning between them when it is lifted. Its weight, off the closing axis, turns
it about that axis, and only the pads' torsional friction resists. ``benchmarks/sim_transfer.py``
executed random collision-free candidates force-closed at μ ≤ 0.5 on the table. Those with
0.2 N m or more held 48 % of the time on the hammer and 18 % on the mustard bottle, against
85 % and 90 % between 0.05 and 0.2 N m (README, "Simulation outcomes on a table"). The mass is the
tabletop simulation's (:func:`grasptune.sim.scene.object_inertia` at
:data:`grasptune.sim.protocol.DEFAULT_DENSITY`).

These examples are the same for every kind of dataset (the ablation of fine-tuning data compares
the datasets' grasps and labels on top of them); ``--scene-views 0`` turns them off.
"""

from __future__ import annotations

import numpy as np

from grasptune.learn.labels import BAD, friction_classes

SCENE_VIEWS = 12
"""Simulated views per object (about 500 candidates each: ~6,000 examples per object, as many
as its dataset)."""
TRUTH_SPACING = 0.002
"""Surface sample spacing of the true mesh for the collision labels, metres."""
MAX_GRAVITY_TORQUE = 0.2
"""Gravity torque about the closing axis, N m, from which a candidate is bad (the pads at the
25 N force cap: ``benchmarks/sim_transfer.py``)."""


def gravity_torque(poses: np.ndarray, centre_of_mass: np.ndarray, mass: float) -> np.ndarray:
    """Torque of the object's weight about each grasp's closing axis, N m.

    Args:
        poses: (M, 4, 4) grasp poses in the world (z up), metres.
        centre_of_mass: (3,) the object's centre of mass in the world, metres.
        mass: kg.

    Returns:
        (M,) ``|((c − o) × m g) · y|`` with o the grasp origin and y its closing axis.
    """
    from grasptune.sim.trial import GRAVITY

    weight = np.array([0.0, 0.0, -mass * GRAVITY])
    arm = np.asarray(centre_of_mass) - poses[:, :3, 3]
    return np.abs(np.einsum("mi,mi->m", np.cross(arm, weight), poses[:, :3, 1]))


def truth_collisions(
    surface: np.ndarray, object_pose: np.ndarray, poses: np.ndarray, boxes: np.ndarray
) -> np.ndarray:
    """Which hands hold a point of the true, posed object in a palm or finger box.

    Args:
        surface: (S, 3) surface samples of the object, metres, object frame
            (:data:`TRUTH_SPACING` apart).
        object_pose: (4, 4) object-to-world.
        poses: (M, 4, 4) grasp poses in the world.
        boxes: (B, 2, 3) the gripper's collision boxes, grasp frame.

    Returns:
        (M,) bool.
    """
    from grasptune.geometry.collision import collides
    from grasptune.geometry.point_grid import build_grid

    truth = build_grid(surface @ object_pose[:3, :3].T + object_pose[:3, 3], 0.005)
    return collides(truth, poses[:, :3, :3], poses[:, :3, 3], boxes)


def scene_examples(
    mesh, gripper, num_views: int, num_points: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
    """Online candidates on ``num_views`` simulated views of ``mesh``, labelled by the truth.

    Args:
        mesh: ``trimesh.Trimesh``, metres, object frame.
        gripper: the :class:`~grasptune.gripper.GripperSpec`.
        num_views: views (each a new random stable pose and camera).
        num_points: P per returned region.
        rng: draws poses, cameras, noise and the sampler's choices.

    Returns:
        points (N, P, 3) float32 in the grasp frame, centroids (N, 3) float32 (the view's
        centroid in each grasp frame, metres), labels (N,) int64, and counts by kind
        (``scene_hidden``: candidates colliding with the true mesh; ``scene_turning``: the
        others whose gravity torque makes them bad).
    """
    from grasptune.errors import GrasptuneError
    from grasptune.geometry.surface import sample_even
    from grasptune.learn.evaluate import TrialContext, true_min_friction
    from grasptune.learn.model import resample_points
    from grasptune.learn.online import (
        capture_cloud,
        preprocess_cloud,
        sample_candidates,
        table_scene,
        view_camera,
    )
    from grasptune.reconstruct.render import Renderer
    from grasptune.sim.protocol import DEFAULT_DENSITY
    from grasptune.sim.scene import object_inertia
    from grasptune.sim.tabletop import sample_resting_pose

    inertia = object_inertia(mesh, density=DEFAULT_DENSITY)  # as the tabletop simulation
    surface = sample_even(mesh, TRUTH_SPACING, rng).points
    boxes = gripper.boxes().collision
    points, centroids, labels = [], [], []
    collided = turning = 0
    for _ in range(num_views):
        pose = sample_resting_pose(mesh, rng)
        scene = table_scene(mesh.vertices, mesh.faces, pose)
        camera = view_camera(scene.vertices.mean(axis=0), rng)
        try:
            cloud = preprocess_cloud(capture_cloud(scene, camera, rng, renderer=Renderer(scene)))
            candidates = sample_candidates(cloud, gripper, rng)
        except GrasptuneError:
            continue  # nothing in view or no hand fits: this view adds nothing
        if len(candidates) == 0:
            continue
        hit = truth_collisions(surface, pose, candidates.poses, boxes)
        mu = true_min_friction(candidates, TrialContext(mesh, pose, gripper.max_opening))
        classes = friction_classes(mu)
        centre = pose[:3, :3] @ inertia.com + pose[:3, 3]
        turns = gravity_torque(candidates.poses, centre, inertia.mass) >= MAX_GRAVITY_TORQUE
        classes[hit | turns] = BAD
        collided += int(hit.sum())
        turning += int((turns & ~hit).sum())
        points.append(resample_points(candidates.points, num_points, rng))
        centroids.append(candidates.centroids)
        labels.append(classes)
    if not points:
        empty = np.zeros((0, num_points, 3), np.float32)
        return empty, np.zeros((0, 3), np.float32), np.zeros(0, np.int64), {}
    labels_all = np.concatenate(labels)
    info = {
        "scene_views": num_views,
        "scene_candidates": len(labels_all),
        "scene_hidden": collided,
        "scene_turning": turning,
    }
    return np.concatenate(points), np.concatenate(centroids), labels_all, info
