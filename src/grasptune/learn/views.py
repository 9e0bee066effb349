"""Closing regions as a depth camera sees them: one side of the object, sparse and noisy.

A dataset's closing regions come from a dense cloud over the whole mesh (``/grasps/closing_region``,
1 mm spacing), but at grasp time the network sees the closing region cut from one depth view,
voxelised at 3 mm (:mod:`grasptune.plan.cloud`). Trained on the first and run on the second, a
network meets points it never saw. So training regions are rebuilt the way the camera would make
them:

1. the surface is sampled about ``spacing`` apart (3 mm, the online voxel size);
2. each sample is visible from a view direction d when its outward normal faces d and a ray from
   it along d leaves the mesh without hitting it (an orthographic camera far away along d; the real
   one is 0.45–0.7 m away, so this slightly over-estimates what it sees at the silhouette);
3. each grasp takes a random view among those on the palm's side of the object, with the
   approach within :data:`~grasptune.constants.MAX_APPROACH_VIEW_ANGLE` of the viewing direction
   (−d): the online sampler keeps only hands that come in from the camera's side in the same way
   (:func:`grasptune.plan.candidates.sample_candidates`), since a hand coming from behind the
   object would meet surfaces nobody has seen;
4. Gaussian noise of ``noise`` metres (1 mm: the D435-like sensor's axial σ at about 0.6 m,
   ``sensing/sensor.py``) moves the visible points; then the region is cut and resampled as
   the dataset's regions are.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from grasptune.constants import MAX_APPROACH_VIEW_ANGLE
from grasptune.geometry.closing_region import closing_regions
from grasptune.geometry.point_grid import build_grid
from grasptune.geometry.rotations import fibonacci_sphere, points_in_frames
from grasptune.geometry.surface import sample_even

VIEW_SPACING = 0.003
"""Surface sample spacing of the simulated view, metres (GPG's 3 mm voxels)."""
VIEW_NOISE = 0.001
"""Isotropic point noise, metres (axial σ of the D435-like sensor near 0.6 m)."""
NUM_VIEWS = 32
"""View directions over the sphere (a training object has no up)."""
RAY_OFFSET = 1e-4
"""Start of the visibility ray off the surface, metres (clears the sample's own face)."""
FACING = 0.05
"""A sample faces a view when n · d exceeds this (grazing points are not measured)."""


class ViewRegions(NamedTuple):
    """Closing regions from simulated single views.

    Attributes:
        points: (M, P, 3) float32, metres, grasp frame.
        counts: (M,) int, visible points in each region before resampling.
        view: (M,) int, the view direction each grasp used.
        visible_collision: (M,) bool, a palm or finger box holds a visible point (only when
            collision boxes were given; else all False). The online sampler would never propose
            such a hand.
        centroids: (M, 3) float32, metres, the mean of the view's visible (noisy) points in each
            grasp's frame: the network's second input (:class:`~grasptune.learn.model.ModelConfig`
            ``centroid_input``), as the online sampler gives it for a depth view.
    """

    points: np.ndarray
    counts: np.ndarray
    view: np.ndarray
    visible_collision: np.ndarray
    centroids: np.ndarray


def visibility(mesh, points: np.ndarray, normals: np.ndarray, directions: np.ndarray):
    """Which surface points an orthographic camera along each direction sees.

    Args:
        mesh: ``trimesh.Trimesh``, metres.
        points: (S, 3) surface points, metres, object frame.
        normals: (S, 3) outward unit normals.
        directions: (V, 3) unit vectors from the object towards each camera.

    Returns:
        (V, S) bool.
    """
    facing = normals @ directions.T > FACING  # (S, V)
    seen = np.zeros((len(directions), len(points)), dtype=bool)
    for v, d in enumerate(directions):  # V ray casts of all the facing points at once
        candidates = np.flatnonzero(facing[:, v])
        if len(candidates) == 0:
            continue
        origins = points[candidates] + RAY_OFFSET * normals[candidates]
        rays = np.broadcast_to(d, origins.shape)
        blocked = mesh.ray.intersects_any(origins, rays)
        seen[v, candidates[~blocked]] = True
    return seen


def view_regions(
    mesh,
    poses: np.ndarray,
    region_box: np.ndarray,
    num_points: int,
    rng: np.random.Generator,
    spacing: float = VIEW_SPACING,
    noise: float = VIEW_NOISE,
    num_views: int = NUM_VIEWS,
    collision_boxes: np.ndarray | None = None,
) -> ViewRegions:
    """Closing regions of ``poses`` as single noisy views show them.

    Args:
        mesh: ``trimesh.Trimesh`` the grasps were made for, metres, object frame.
        poses: (M, 4, 4) grasp poses in the object frame (columns x approach, y closing, z).
        region_box: (2, 3) the closing region's (lo, hi) corners in the grasp frame, metres.
        num_points: P per resampled region.
        rng: draws the samples, the views, the noise and the resampling.
        spacing: surface sample spacing, metres.
        noise: point noise σ, metres.
        num_views: view directions over the sphere.
        collision_boxes: (B, 2, 3) the gripper's palm and finger boxes, grasp frame: when given,
            each hand is also tested against its view's visible points.
    """
    from grasptune.geometry.collision import collides

    samples = sample_even(mesh, spacing, rng)
    directions = fibonacci_sphere(num_views)  # (V, 3)
    seen = visibility(mesh, samples.points, samples.normals, directions)  # (V, S)
    approach = poses[:, :3, 0]  # (M, 3)
    # (M, V): camera on the palm's side, approach near the viewing direction -d
    behind_palm = approach @ directions.T < -np.cos(MAX_APPROACH_VIEW_ANGLE)
    # Fall back to the best-placed view when none is strictly on the palm's side.
    none = ~behind_palm.any(axis=1)
    behind_palm[none, np.argmin(approach[none] @ directions.T, axis=1)] = True
    weights = behind_palm / behind_palm.sum(axis=1, keepdims=True)
    view = (weights.cumsum(axis=1) < rng.random((len(poses), 1))).sum(axis=1)
    view = np.minimum(view, num_views - 1)

    out = np.zeros((len(poses), num_points, 3), dtype=np.float32)
    counts = np.zeros(len(poses), dtype=np.int64)
    visible_collision = np.zeros(len(poses), dtype=bool)
    centroids = np.zeros((len(poses), 3), dtype=np.float32)
    for v in np.unique(view):
        mine = np.flatnonzero(view == v)
        visible = samples.points[seen[v]]
        if len(visible) == 0:
            continue
        visible = visible + rng.normal(0.0, noise, visible.shape)
        grid = build_grid(visible, 0.01)
        regions = closing_regions(
            grid, poses[mine, :3, :3], poses[mine, :3, 3], region_box, num_points, rng
        )
        out[mine] = regions.points
        counts[mine] = regions.counts
        centroids[mine] = points_in_frames(
            visible.mean(axis=0), poses[mine, :3, :3], poses[mine, :3, 3]
        )
        if collision_boxes is not None:
            visible_collision[mine] = collides(
                grid, poses[mine, :3, :3], poses[mine, :3, 3], collision_boxes
            )
    return ViewRegions(out, counts, view, visible_collision, centroids)
