import numpy as np
import pytest

from grasptune.geometry.dedup import deduplicate
from grasptune.geometry.rotations import (
    FLIP_ABOUT_APPROACH,
    grasp_rotation_distance,
    orientation_set,
    random_rotation,
    rotate_about_axes,
)

DIST, ANGLE = 0.005, np.deg2rad(10)


def duplicate_pairs(rotations, origins, distance, angle):
    """Brute force: every pair (i < j) within both tolerances."""
    i, j = np.triu_indices(len(rotations), 1)
    near = np.linalg.norm(origins[i] - origins[j], axis=1) <= distance
    near &= grasp_rotation_distance(rotations[i], rotations[j]) <= angle
    return np.stack([i[near], j[near]], axis=1)


def greedy_oracle(rotations, origins, badness, distance, angle):
    """Greedy suppression in quality order, one grasp at a time, against all kept so far."""
    kept = []
    for i in np.lexsort((np.arange(len(badness)), badness)):
        if kept:
            k = np.array(kept)
            near = np.linalg.norm(origins[k] - origins[i], axis=1) <= distance
            turned = grasp_rotation_distance(rotations[k], np.repeat(rotations[[i]], len(k), 0))
            if np.any(near & (turned <= angle)):
                continue
        kept.append(i)
    return np.sort(kept)


def test_a_grasp_rotated_180_degrees_about_its_approach_is_a_duplicate(rng):
    rot = random_rotation(rng)[None]
    rotations = np.concatenate([rot, rot @ FLIP_ABOUT_APPROACH])
    origins = np.zeros((2, 3))
    keep = deduplicate(rotations, origins, np.array([0.9, 0.3]), DIST, ANGLE)
    assert keep.tolist() == [1]  # the better (lower friction) one


def test_grasps_beyond_either_tolerance_are_distinct(rng):
    rot = random_rotation(rng)
    x = rot[:, 0]
    turned = rotate_about_axes(rot.T, np.repeat(x[None], 3, axis=0), np.full(3, np.deg2rad(12)))
    rotations = np.stack([rot, rot, turned.T])
    origins = np.array([[0, 0, 0], [0.006, 0, 0], [0, 0, 0]], dtype=float)
    keep = deduplicate(rotations, origins, np.zeros(3), DIST, ANGLE)
    assert keep.tolist() == [0, 1, 2]


def _perturbed(rotations, rng, max_angle):
    axes = rng.normal(size=(len(rotations), 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = rng.uniform(0, max_angle, len(rotations))
    columns = [rotate_about_axes(rotations[:, :, c], axes, angles) for c in range(3)]
    return np.stack(columns, axis=-1)


def test_kernel_equals_a_one_at_a_time_oracle(rng):
    base = np.concatenate([orientation_set(30, 6, random_rotation(rng))] * 4)
    rotations = _perturbed(base, rng, np.deg2rad(15))
    origins = rng.uniform(0, 0.012, size=(len(rotations), 3))
    badness = rng.random(len(rotations))
    keep = deduplicate(rotations, origins, badness, DIST, ANGLE)
    np.testing.assert_array_equal(keep, greedy_oracle(rotations, origins, badness, DIST, ANGLE))
    assert 10 < len(keep) < len(rotations) - 10  # both outcomes occur


@pytest.mark.slow
def test_many_duplicates_on_a_tiny_object(rng):
    """100,000 grasps inside 2 mm (5e9 pairs): only kept grasps are compared, so this is quick."""
    rotations = _perturbed(np.repeat(random_rotation(rng)[None], 100_000, 0), rng, np.pi)
    origins = rng.uniform(0, 0.002, size=(100_000, 3))
    keep = deduplicate(rotations, origins, rng.random(100_000), DIST, ANGLE)
    pairs = duplicate_pairs(rotations[keep], origins[keep], DIST, ANGLE)
    assert len(pairs) == 0 and 100 < len(keep) < 5000


def test_dedup_invariants(rng):
    """Kept grasps are pairwise distinct; every removed one has a better kept duplicate."""
    rotations = np.concatenate([orientation_set(20, 4, random_rotation(rng))] * 5)
    origins = rng.uniform(0, 0.01, size=(len(rotations), 3))
    badness = rng.random(len(rotations))
    keep = deduplicate(rotations, origins, badness, DIST, ANGLE)
    kept = set(keep.tolist())
    pairs = duplicate_pairs(rotations, origins, DIST, ANGLE)
    assert not any(a in kept and b in kept for a, b in pairs)
    for r in set(range(len(rotations))) - kept:
        partners = [b if a == r else a for a, b in pairs if r in (a, b)]
        assert any(p in kept and badness[p] <= badness[r] for p in partners)
    # Independent of the input order.
    perm = rng.permutation(len(rotations))
    keep_perm = deduplicate(rotations[perm], origins[perm], badness[perm], DIST, ANGLE)
    assert sorted(perm[keep_perm].tolist()) == sorted(kept)
