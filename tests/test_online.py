"""Online candidates: the virtual camera's cloud and GPG-style hand sampling on a table scene."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from grasptune.constants import APPROACH_DISTANCE
from grasptune.errors import GrasptuneError
from grasptune.geometry.collision import collides_oracle
from grasptune.plan.candidates import default_min_points, local_frames, sample_candidates
from grasptune.plan.cloud import SceneCloud, capture_cloud, preprocess_cloud
from grasptune.sensing.camera import look_at
from grasptune.sensing.sensor import DEPTH_UNIT, get_sensor
from grasptune.sensing.views import table_scene, view_camera

BOX_EXTENTS = (0.06, 0.08, 0.10)
TARGET = np.array([0.0, 0.0, 0.05])


def box_mesh() -> trimesh.Trimesh:
    """A 60 x 80 x 100 mm box resting on z = 0."""
    box = trimesh.creation.box(extents=BOX_EXTENTS)
    box.apply_translation(TARGET)
    return box


@pytest.fixture(scope="module")
def box_views():
    """Two views of the box (seeds 0 and 1): (mesh, raw cloud, preprocessed cloud)."""
    mesh = box_mesh()
    scene = table_scene(mesh.vertices, mesh.faces)
    views = []
    for seed in (0, 1):
        rng = np.random.default_rng(seed)
        camera = view_camera(TARGET, rng)
        raw = capture_cloud(scene, camera, rng)
        views.append((mesh, raw, preprocess_cloud(raw), camera))
    return views


@pytest.fixture(scope="module")
def box_candidates(box_views, franka):
    """GPG's hands on each view, without the hidden-finger test (tested on its own below)."""
    return [
        sample_candidates(cloud, franka, np.random.default_rng(10 + i), max_hidden_points=None)
        for i, (_, _, cloud, _) in enumerate(box_views)
    ]


@pytest.mark.slow
def test_hidden_finger_test_drops_hands_that_enter_the_unseen_box(box_views, franka):
    from grasptune.plan.candidates import hidden_finger_points

    dense = trimesh.sample.sample_surface_even(box_mesh(), 30000, seed=0)[0]
    boxes = franka.boxes().collision
    for i, (_, _, cloud, _) in enumerate(box_views):
        every = sample_candidates(
            cloud, franka, np.random.default_rng(10 + i), max_hidden_points=None
        )
        seen = sample_candidates(cloud, franka, np.random.default_rng(10 + i))
        assert 0 < len(seen) < len(every)
        rot, org = seen.poses[:, :3, :3], seen.poses[:, :3, 3]
        assert hidden_finger_points(cloud, rot, org, franka).max() == 0
        # Hands that collide with the true box (its hidden sides included): far fewer kept.
        hit_all = collides_oracle(dense, every.poses[:, :3, :3], every.poses[:, :3, 3], boxes)
        hit_seen = collides_oracle(dense, rot, org, boxes)
        assert hit_all.mean() > 0.1
        assert hit_seen.mean() < 0.5 * hit_all.mean()


def test_view_camera_looks_at_the_target_from_the_band():
    rng = np.random.default_rng(3)
    for _ in range(20):
        pose = view_camera(TARGET, rng)
        offset = pose[:3, 3] - TARGET
        distance = np.linalg.norm(offset)
        assert 0.45 <= distance <= 0.7
        elevation = np.degrees(np.arcsin(offset[2] / distance))
        assert 35.0 <= elevation <= 65.0
        np.testing.assert_allclose(pose[:3, 2], -offset / distance, atol=1e-12)  # optical axis
        np.testing.assert_allclose(pose[:3, :3].T @ pose[:3, :3], np.eye(3), atol=1e-12)
        assert np.linalg.det(pose[:3, :3]) == pytest.approx(1.0)
    again = view_camera(TARGET, np.random.default_rng(3))
    np.testing.assert_array_equal(again, view_camera(TARGET, np.random.default_rng(3)))


def test_cloud_lies_on_the_mesh_within_the_sensor_noise(box_views):
    sensor = get_sensor("d435")
    for mesh, raw, cloud, camera in box_views:
        assert len(raw) > 3000
        depth = (raw.points - camera[:3, 3]) @ camera[:3, 2]  # along the optical axis
        sigma = sensor.axial_sigma(depth)
        distance = np.abs(trimesh.proximity.signed_distance(mesh, raw.points))
        # Depth noise is along the ray, so the distance to the surface is at most the depth
        # error (1/cos of the ray's off-axis angle ~ 1.1): 4 sigma plus half the 1 mm unit.
        outside = distance > 4.0 * 1.1 * sigma + DEPTH_UNIT / 2
        assert outside.mean() < 0.01, f"{outside.mean():.2%} points off the mesh"
        assert distance.max() < 0.01  # no table or flying points far from the box
        # No table point survives: nothing near z = 0, nothing beside the box at table height.
        assert raw.points[:, 2].min() > 0.003
        low = raw.points[:, 2] < 0.01
        assert np.all(distance[low] < 0.005)
        # The preprocessed cloud: 3 mm voxels, unit normals towards the camera, on the mesh.
        assert cloud.voxel == 0.003 and len(cloud) < len(raw)
        np.testing.assert_allclose(np.linalg.norm(cloud.normals, axis=1), 1.0, atol=1e-6)
        towards = np.sum(cloud.normals * (camera[:3, 3] - cloud.points), axis=1)
        assert np.all(towards >= 0)
        assert np.abs(trimesh.proximity.signed_distance(mesh, cloud.points)).max() < 0.01


def test_local_frame_of_a_cylinder_side_has_its_axis_as_curvature_axis():
    """On a cylinder's side the normals turn about the axis: least curvature along z."""
    angle = np.linspace(0, np.pi, 400)
    height = np.linspace(0.0, 0.1, 60)
    a, h = np.meshgrid(angle, height)
    normals = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=-1).reshape(-1, 3)
    points = normals * 0.03 + np.stack([0 * a, 0 * a, h], axis=-1).reshape(-1, 3)
    cloud = SceneCloud(points, normals, np.array([0.0, 1.0, 0.05]), np.zeros(3), 0.0, 0.003)
    index = np.array([len(points) // 2 + 200, len(points) // 3 + 150])
    normal, binormal, curvature = local_frames(cloud, index)
    np.testing.assert_allclose(np.abs(curvature[:, 2]), 1.0, atol=1e-6)
    np.testing.assert_allclose(np.abs(np.sum(normal * normals[index], axis=1)), 1.0, atol=1e-3)
    np.testing.assert_allclose(binormal, np.cross(normal, curvature), atol=1e-12)


def test_sampler_finds_grasps_that_miss_the_table_and_the_cloud(box_views, box_candidates, franka):
    boxes = franka.boxes()
    pick = np.array([[(c >> a) & 1 for a in range(3)] for c in range(8)], dtype=bool)
    for (_, _, cloud, _), found in zip(box_views, box_candidates, strict=True):
        assert len(found) >= 200
        m = len(found)
        assert found.points.shape == (m, 750, 3) and found.points.dtype == np.float32
        assert found.poses.shape == (m, 4, 4) and found.counts.shape == (m,)
        rotations, origins = found.poses[:, :3, :3], found.poses[:, :3, 3]
        np.testing.assert_allclose(
            np.einsum("mji,mjk->mik", rotations, rotations), np.broadcast_to(np.eye(3), (m, 3, 3)),
            atol=1e-9,
        )  # fmt: skip
        np.testing.assert_allclose(np.linalg.det(rotations), 1.0, atol=1e-9)
        # Table: every corner of the palm and finger boxes, posed in the world, is above z = 0.
        for lo, hi in boxes.collision:
            corners = np.where(pick, hi, lo)  # (8, 3) grasp frame
            world = origins[:, None, :] + np.einsum("mij,cj->mci", rotations, corners)
            assert world[..., 2].min() >= 0.0
            # ... and at the pre-grasp pose the hand comes in from, 10 cm back along -x.
            start = world - APPROACH_DISTANCE * rotations[:, None, :, 0]
            assert start[..., 2].min() >= 0.0
        # Cloud: no point strictly inside the palm or a finger (the slow reference).
        assert not collides_oracle(cloud.points, rotations, origins, boxes.collision).any()
        # Closing regions: the points lie in the closing-region box, enough of them.
        lo, hi = boxes.closing_region
        assert np.all(found.points >= lo - 1e-6) and np.all(found.points <= hi + 1e-6)
        assert found.counts.min() >= default_min_points(franka, cloud.voxel)
        # The sampled point lies between the fingers, at least min_bite behind the tips.
        sample = cloud.points[found.sample_index]
        local = np.einsum("mji,mj->mi", rotations, sample - origins)
        assert np.all(np.abs(local[:, 1]) <= franka.max_opening / 2 + 1e-9)
        assert np.all(local[:, 0] <= franka.pad_length / 2 - 0.005 + 1e-9)
        # The network's second input: the cloud's mean, seen from each hand. Back in the world it
        # is one point, inside the box (TARGET at its centre).
        world_centroid = np.einsum("mij,mj->mi", rotations, found.centroids) + origins
        np.testing.assert_allclose(world_centroid, cloud.points.mean(axis=0)[None].repeat(m, 0),
                                   atol=1e-6)  # fmt: skip
        assert np.all(np.abs(world_centroid[0] - TARGET) < np.asarray(BOX_EXTENTS) / 2)


def test_sampler_closes_across_box_faces(box_candidates):
    """Closing axes cluster on the box's face normals, and some close across the 6 cm side."""
    closing = np.abs(np.concatenate([found.poses[:, :3, 1] for found in box_candidates]))
    nearest = np.degrees(np.arccos(np.clip(closing.max(axis=1), 0.0, 1.0)))
    # A uniformly random axis is within 15 deg of one of the 3 face normals (box faces are along
    # the world axes) with probability 3 (1 - cos 15 deg) = 0.10.
    assert np.mean(nearest < 15.0) > 0.15
    for found in box_candidates:
        closing = np.abs(found.poses[:, :3, 1])
        across = closing[:, 0] > np.cos(np.radians(15.0))
        assert across.sum() >= 20
        # Those reach over the whole 6 cm width: the region spans most of it.
        span = np.ptp(found.points[across, :, 1], axis=1)
        assert np.percentile(span, 90) > 0.04


def test_sampler_is_deterministic(box_views, box_candidates, franka):
    again = sample_candidates(
        box_views[0][2], franka, np.random.default_rng(10), max_hidden_points=None
    )
    np.testing.assert_array_equal(again.poses, box_candidates[0].poses)
    np.testing.assert_array_equal(again.points, box_candidates[0].points)


def test_camera_looking_away_is_a_clear_error(franka):
    mesh = box_mesh()
    scene = table_scene(mesh.vertices, mesh.faces)
    away = look_at(np.array([[0.0, 0.0, 0.6]]), np.array([2.0, 0.0, 1.5]))[0]  # the sky
    with pytest.raises(GrasptuneError, match="sees no object point"):
        capture_cloud(scene, away, np.random.default_rng(0))
    empty = SceneCloud(np.zeros((0, 3)), None, np.zeros(3), TARGET)
    with pytest.raises(GrasptuneError, match="empty"):
        sample_candidates(empty, franka, np.random.default_rng(0))


def test_object_below_the_table_is_refused():
    mesh = box_mesh()
    with pytest.raises(GrasptuneError, match="below the table"):
        table_scene(mesh.vertices - [0.0, 0.0, 0.01], mesh.faces)
