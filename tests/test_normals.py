"""Contact normals from the surrounding surface (grasptune.geometry.normals)."""

import math

import numpy as np
import pytest
import trimesh

from grasptune.geometry.normals import neighbourhood_normals, normal_cloud, rim_normals
from grasptune.geometry.surface import sample_uniform


def noisy(mesh: trimesh.Trimesh, sigma: float, seed: int = 0) -> trimesh.Trimesh:
    """``mesh`` with every vertex moved by Gaussian noise of ``sigma`` metres per axis."""
    rng = np.random.default_rng(seed)
    return trimesh.Trimesh(mesh.vertices + rng.normal(0, sigma, mesh.vertices.shape), mesh.faces)


def angles_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=-1), -1, 1)))


def test_on_a_noisy_sphere_the_neighbourhood_is_much_closer_to_the_truth_than_a_triangle():
    """A 4 cm sphere triangulated at about 1.5 mm with 0.15 mm vertex noise (scan-like): the
    triangles' normals scatter by several degrees about the radial direction; their mean over
    2 mm is within a fraction of that."""
    sphere = noisy(trimesh.creation.icosphere(subdivisions=6, radius=0.04), 0.00015)
    rng = np.random.default_rng(1)
    cloud = normal_cloud(sphere, 0.002, rng)
    probe = sample_uniform(sphere, 3000, rng)
    truth = probe.points / np.linalg.norm(probe.points, axis=1, keepdims=True)
    smoothed, counts = neighbourhood_normals(cloud, probe.points, probe.normals)
    triangle_error = angles_deg(probe.normals, truth)
    smoothed_error = angles_deg(smoothed, truth)
    assert np.median(triangle_error) > 4.0
    assert np.median(smoothed_error) < np.median(triangle_error) / 2.5
    assert np.quantile(smoothed_error, 0.99) < 12.0
    # About 50 samples within 2 mm at 4 per mm²; a probe on a sliver whose noisy normal points
    # into the sphere finds only its own face's samples facing its way.
    outward = np.sum(probe.normals * truth, axis=1) > 0
    assert counts[outward].min() > 20
    np.testing.assert_allclose(np.linalg.norm(smoothed, axis=1), 1.0)


def test_a_thin_wall_keeps_its_two_sides():
    """A 1 mm wall: both faces lie within the 2 mm radius of a contact on either side, but each
    side's normal stays its own (averaging across would give a zero or a sideways normal)."""
    wall = trimesh.creation.box(extents=(0.06, 0.001, 0.06))
    cloud = normal_cloud(wall, 0.002, np.random.default_rng(0))
    points = np.array([[0.0, 0.0005, 0.0], [0.0, -0.0005, 0.0], [0.01, 0.0005, -0.02]])
    references = np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0], [0.0, 1.0, 0.0]])
    normals, counts = neighbourhood_normals(cloud, points, references)
    np.testing.assert_allclose(normals, references, atol=1e-12)
    assert counts.min() > 20


def test_a_contact_next_to_an_edge_gets_its_face_normal_not_the_mean_of_both_faces():
    box = trimesh.creation.box(extents=(0.04, 0.04, 0.04))
    cloud = normal_cloud(box, 0.002, np.random.default_rng(0))
    # 1 mm from the edge between the +x and the +z faces, on the +x face.
    point = np.array([[0.02, 0.0, 0.019]])
    normals, _ = neighbourhood_normals(cloud, point, np.array([[1.0, 0.0, 0.0]]))
    assert angles_deg(normals, np.array([[1.0, 0.0, 0.0]]))[0] < 1e-6


def test_on_a_noisy_box_a_contact_within_half_a_millimetre_of_an_edge_keeps_its_face():
    """Scan-like noise (0.05 mm on 1.5 mm triangles): the 2 mm neighbourhood of a point 0.1-0.5
    mm from the edge between the +x and +y faces holds both faces; the normal is the face the
    point lies on, within the noise (a few degrees so near the edge), on either side (the
    weighted mean of the second pass leans 12-28° towards the other face there)."""
    solid = trimesh.creation.box(extents=(0.06, 0.04, 0.08))
    vertices, faces = trimesh.remesh.subdivide_to_size(solid.vertices, solid.faces, 0.0015)
    box = noisy(trimesh.Trimesh(vertices, faces), 0.00005, seed=1)
    cloud = normal_cloud(box, 0.002, np.random.default_rng(2))
    gaps = np.array([0.0001, 0.0002, 0.0003, 0.0005])
    on_x = np.stack([np.full(4, 0.03), 0.02 - gaps, np.linspace(-0.02, 0.02, 4)], axis=1)
    on_y = np.stack([0.03 - gaps, np.full(4, 0.02), np.linspace(-0.02, 0.02, 4)], axis=1)
    between = np.tile([[1.0, 1.0, 0.0]], (4, 1)) / math.sqrt(2.0)  # faces both
    for points, face in ((on_x, [1.0, 0.0, 0.0]), (on_y, [0.0, 1.0, 0.0])):
        normals, counts = neighbourhood_normals(cloud, points, between)
        assert np.all(angles_deg(normals, np.array([face])) < 4.0), angles_deg(
            normals, np.array([face])
        )
        assert counts.min() > 8


def test_a_reference_pointing_off_the_surface_side_still_finds_the_surface_normal():
    """A noisy triangle can be tilted by tens of degrees: any reference on the right side gives
    the surface's normal (here a flat face, exact)."""
    box = trimesh.creation.box(extents=(0.04, 0.04, 0.04))
    cloud = normal_cloud(box, 0.002, np.random.default_rng(0))
    tilt = math.radians(60)
    reference = np.array([[math.cos(tilt), math.sin(tilt), 0.0]])
    normals, _ = neighbourhood_normals(cloud, np.array([[0.02, 0.0, 0.0]]), reference)
    np.testing.assert_allclose(normals, [[1.0, 0.0, 0.0]], atol=1e-12)


def test_points_off_the_surface_or_not_finite_get_their_reference_back():
    box = trimesh.creation.box(extents=(0.04, 0.04, 0.04))
    cloud = normal_cloud(box, 0.002, np.random.default_rng(0))
    points = np.array([[0.1, 0.0, 0.0], [np.nan, 0.0, 0.0]])
    references = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    normals, counts = neighbourhood_normals(cloud, points, references)
    np.testing.assert_array_equal(normals, references)
    np.testing.assert_array_equal(counts, [0, 0])


def test_rim_normals_change_only_where_an_edge_crosses_the_rim():
    """On a smooth sphere a rim leaves the neighbourhood normal as it is (it is already
    perpendicular to a rim that touches inside its length); a zero rim is no rim; the shapes
    must agree."""
    ball = trimesh.creation.icosphere(subdivisions=5, radius=0.03)
    cloud = normal_cloud(ball, 0.002, np.random.default_rng(0))
    points = np.array([[0.0, -0.03, 0.0], [0.03, 0.0, 0.0]])
    references = points / 0.03
    plain, _ = neighbourhood_normals(cloud, points, references)
    rims = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    with_rims, counts = rim_normals(cloud, points, references, rims)
    np.testing.assert_allclose(with_rims, plain)
    assert np.all(counts > 0)
    with pytest.raises(ValueError):
        rim_normals(cloud, points, references, rims[:1])


def test_the_normal_cloud_gives_each_face_its_share_of_samples():
    """Stratified by area: every face's count is within one of its share, the points lie on
    their faces, and the total is the requested count up to the rounding."""
    from grasptune.geometry.surface import sample_stratified

    mesh = noisy(trimesh.creation.icosphere(subdivisions=3, radius=0.03), 0.0005)
    samples = sample_stratified(mesh, 20_000, np.random.default_rng(0))
    share = 20_000 * mesh.area_faces / mesh.area
    counts = np.bincount(samples.faces, minlength=len(mesh.faces))
    assert np.all(np.abs(counts - share) < 1.0)
    assert abs(len(samples.faces) - 20_000) < 4 * math.sqrt(len(mesh.faces))
    _, distance, _ = trimesh.proximity.closest_point(mesh, samples.points[::50])
    assert distance.max() < 1e-9
    np.testing.assert_allclose(samples.normals, mesh.face_normals[samples.faces])


def test_stratified_samples_make_the_neighbourhood_normal_less_noisy(monkeypatch):
    """On a noisy sphere the same density of independently drawn samples adds the noise of
    multinomial counts per face to the mean; the stratified cloud's normals are closer to the
    radial truth."""
    import grasptune.geometry.normals as normals_module

    sphere = noisy(trimesh.creation.icosphere(subdivisions=6, radius=0.04), 0.00005, seed=3)
    probe = sample_uniform(sphere, 3000, np.random.default_rng(1))
    truth = probe.points / np.linalg.norm(probe.points, axis=1, keepdims=True)
    stratified = normal_cloud(sphere, 0.002, np.random.default_rng(2))
    monkeypatch.setattr(normals_module, "sample_stratified", sample_uniform)
    independent = normal_cloud(sphere, 0.002, np.random.default_rng(2))
    errors = {}
    for name, cloud in (("stratified", stratified), ("independent", independent)):
        normals, _ = neighbourhood_normals(cloud, probe.points, probe.normals)
        errors[name] = np.median(angles_deg(normals, truth))
    assert errors["stratified"] < 0.85 * errors["independent"], errors
