import numpy as np
import pytest
import trimesh

from grasptune.geometry.force_closure import min_friction
from grasptune.geometry.rotations import orientation_set
from grasptune.samplers.antipodal import (
    AntipodalOptions,
    dexnet_reference_approach,
    sample_antipodal_grasps,
    sample_cone_axes,
)
from grasptune.samplers.candidates import (
    Funnel,
    SamplerContext,
    SamplingOptions,
    evaluate_candidates,
)
from grasptune.samplers.collect import CandidateBatch
from grasptune.samplers.orientation import (
    OrientationOptions,
    OrientationSource,
    lattice_multiplier,
    sample_orientation_grasps,
)

EXTENTS = np.array([0.03, 0.05, 0.12])


def evaluate_one(context, first_contact, rotation):
    """Evaluate one candidate: c1 (3,) with the inward normal along the closing axis."""
    closing = rotation[:, 1]
    batch = CandidateBatch(
        first_contacts=np.asarray(first_contact, float)[None],
        first_normals=-closing[None],
        closing=closing[None],
        approaches=lambda index: np.repeat(rotation[None, None], len(index), axis=0),
        visit=np.zeros(1, dtype=np.int64),
        tried=1,
        normal_filtered=0,
    )
    funnel = Funnel()
    return evaluate_candidates(context, batch, funnel), funnel


SAMPLERS = {"orientation": sample_orientation_grasps, "antipodal": sample_antipodal_grasps}


@pytest.fixture(scope="module")
def box_context(franka):
    box = trimesh.creation.box(extents=EXTENTS)
    box.apply_translation([0.1, 0.2, 0.3])  # off-centre frame
    return SamplerContext(box, franka, SamplingOptions(), np.random.default_rng(0))


@pytest.fixture(scope="module")
def box_line_context(franka):
    """The box with Dex-Net's centre-line contacts and the triangles' own normals."""
    box = trimesh.creation.box(extents=EXTENTS)
    box.apply_translation([0.1, 0.2, 0.3])
    options = SamplingOptions(contact_model="centre-line", normal_radius=0.0)
    return SamplerContext(box, franka, options, np.random.default_rng(0))


def test_axis_aligned_box_grasp_width_equals_extent(box_context):
    """Closing straight across each face pair gives exactly the box's extent as the width."""
    centre = np.array([0.1, 0.2, 0.3])
    grasps = []
    for axis in (0, 1):  # 30 and 50 mm fit the 80 mm Franka; 120 mm does not
        closing = np.eye(3)[axis]
        approach = np.eye(3)[2]
        rot = np.column_stack([-approach, closing, np.cross(-approach, closing)])
        c1 = centre - closing * EXTENTS[axis] / 2 + approach * (EXTENTS[2] / 2 - 0.005)
        found, funnel = evaluate_one(box_context, c1, rot)
        grasps.append(found)
        assert len(grasps[-1]) == 1, funnel
        assert grasps[-1].widths[0] == pytest.approx(EXTENTS[axis], abs=1e-6)
        # The pads' contacts are the centroids of random samples (1 per mm²) of the two faces
        # they press on: their line is within about a degree of the closing axis.
        assert grasps[-1].min_friction[0] < 0.03
        assert np.allclose(grasps[-1].normals[0], [-closing, closing], atol=1e-9)
    closing = np.eye(3)[2]  # across the 120 mm: wider than the gripper
    rot = np.column_stack([np.eye(3)[0], closing, np.cross(np.eye(3)[0], closing)])
    none, funnel = evaluate_one(box_context, centre - closing * EXTENTS[2] / 2, rot)
    assert len(none) == 0 and funnel.removed["no_opposite_contact"] == 1


@pytest.mark.parametrize("method", ["orientation", "antipodal"])
def test_centre_line_box_grasps_span_the_box_and_are_valid(box_line_context, franka, method):
    result = SAMPLERS[method](box_line_context, 800, np.random.default_rng(5))
    grasps = result.grasps
    assert len(grasps) == 800 and not result.exhausted
    assert grasps.widths.max() <= franka.max_opening
    assert grasps.min_friction.max() <= 2.0
    # Contacts are on the surface, the grasp point is their midpoint.
    centre = np.array([0.1, 0.2, 0.3])
    on_face = np.isclose(np.abs(grasps.contacts - centre), EXTENTS / 2, atol=1e-6)  # (N, 2, 3)
    assert on_face.any(axis=-1).all()
    face = np.argmax(on_face, axis=-1)  # (N, 2) the axis of each contact's face
    opposite = face[:, 0] == face[:, 1]
    # Across opposite faces a chord is at least the box's extent along their normal ...
    assert np.all(grasps.widths[opposite] >= EXTENTS[face[opposite, 0]] - 1e-6)
    # ... and across an edge the two contact angles add up to 90 degrees, so mu >= tan 45.
    assert np.all(grasps.min_friction[~opposite] >= 1.0 - 1e-6)
    assert opposite.sum() > 100
    np.testing.assert_allclose(grasps.origins, grasps.contacts.mean(axis=1), atol=1e-12)
    # Closing axis along the contact line.
    line = grasps.contacts[:, 1] - grasps.contacts[:, 0]
    line /= np.linalg.norm(line, axis=1, keepdims=True)
    np.testing.assert_allclose(np.sum(line * grasps.rotations[:, :, 1], axis=1), 1.0, atol=1e-6)
    f = result.funnel
    assert f.tried == sum(f.removed.values()) + f.distinct and f.kept == 800


@pytest.mark.parametrize("method", ["orientation", "antipodal"])
def test_pad_contacts_on_a_box_are_where_the_pads_first_touch(box_context, franka, method):
    """Each pad closes over its whole face: its contact lies on the box within the pad's
    footprint, the width is where the fingers stop (the region's extreme points), and μ is the
    force closure of those contacts with the faces' normals."""
    result = SAMPLERS[method](box_context, 600, np.random.default_rng(5))
    grasps = result.grasps
    assert len(grasps) == 600
    centre = np.array([0.1, 0.2, 0.3])
    depth = np.min(EXTENTS / 2 - np.abs(grasps.contacts - centre), axis=-1)  # (N, 2) inside
    assert depth.min() >= -1e-9 and depth.max() <= 2 * box_context.options.pad_depth
    local = np.einsum("nji,nkj->nki", grasps.rotations, grasps.contacts - grasps.origins[:, None])
    half_pad = np.array([franka.pad_length, franka.pad_width]) / 2
    assert np.all(np.abs(local[..., [0, 2]]) <= half_pad + 1e-9)
    assert np.all(local[:, 0, 1] < 0) and np.all(local[:, 1, 1] > 0)
    # Each contact is its patch's centroid, at most the patch's depth behind the first point.
    behind = grasps.widths - (local[:, 1, 1] - local[:, 0, 1])
    assert behind.min() >= -1e-9 and behind.max() <= 2 * box_context.options.pad_depth + 1e-9
    assert grasps.widths.max() <= franka.max_opening - 2 * box_context.options.clearance
    # Where a pad's rim presses on a face the normal is the face's (flat: the neighbourhood mean
    # is exact); where a face or an edge meets the pad's face inside its rim, the pad's own.
    # Any other normal mixes two faces: only a contact within the normals' radius of an edge.
    closing = grasps.rotations[:, :, 1]
    facing = np.stack([-closing, closing], axis=1)
    face_normal = np.abs(grasps.normals).max(axis=-1) > 1 - 1e-9
    pad_normal = np.all(np.isclose(grasps.normals, facing, atol=1e-12), axis=-1)
    mixed = ~(face_normal | pad_normal)
    to_planes = np.sort(EXTENTS / 2 - np.abs(grasps.contacts - centre), axis=-1)  # (N, 2, 3)
    to_edge = to_planes[..., 1]  # on a face (the nearest plane), the second nearest is an edge
    radius = box_context.options.normal_radius
    assert mixed.any() and np.all(to_edge[mixed] <= radius + 2 * box_context.options.pad_depth)
    assert np.mean(face_normal | pad_normal) > 0.5
    assert face_normal.mean() > 0.3 and pad_normal.mean() > 0.1
    np.testing.assert_allclose(
        grasps.min_friction, min_friction(grasps.contacts, grasps.normals), rtol=1e-12
    )
    f = result.funnel
    assert f.tried == sum(f.removed.values()) + f.distinct


def test_pads_on_a_sphere_touch_where_its_normal_faces_them(franka):
    """A flat pad meets a sphere where the sphere's normal is along the closing axis whenever
    that tangent point lies on the pad: the contacts are the two tangent points, μ is near 0
    and the width is the diameter (a centre line off the centre would need friction). Off the
    pad, the pad's edge touches first."""
    sphere = trimesh.creation.icosphere(subdivisions=5, radius=0.03)
    context = SamplerContext(sphere, franka, SamplingOptions(), np.random.default_rng(0))
    grasps = sample_orientation_grasps(context, 400, np.random.default_rng(1)).grasps
    closing = grasps.rotations[:, :, 1]
    centre = np.einsum("nji,nj->ni", grasps.rotations, -grasps.origins)  # in the grasp frame
    on_pad = (np.abs(centre[:, 0]) < franka.pad_length / 2 - 0.001) & (
        np.abs(centre[:, 2]) < franka.pad_width / 2 - 0.001
    )
    assert on_pad.sum() > 30 and (~on_pad).sum() > 50
    tangent = np.stack([-0.03 * closing, 0.03 * closing], axis=1)
    offset = np.linalg.norm(grasps.contacts - tangent, axis=-1)  # (N, 2)
    assert offset[on_pad].max() < 0.004
    np.testing.assert_allclose(grasps.widths[on_pad], 0.06, atol=1e-3)
    assert np.quantile(grasps.min_friction[on_pad], 0.9) < 0.12
    # Off the pad the contacts lie on its rim: |x| = L/2 or |z| = H/2 in the grasp frame.
    local = np.einsum("nji,nkj->nki", grasps.rotations, grasps.contacts - grasps.origins[:, None])
    half_pad = np.array([franka.pad_length, franka.pad_width]) / 2
    rim = np.max(np.abs(local[..., [0, 2]]) / half_pad, axis=-1)
    assert np.median(rim[~on_pad]) > 0.85


def test_centre_line_sphere_grasps_are_symmetric_and_near_antipodal_with_a_tight_filter(franka):
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=0.03)
    options = SamplingOptions(contact_model="centre-line", normal_radius=0.0)
    context = SamplerContext(sphere, franka, options, np.random.default_rng(0))
    rng = np.random.default_rng(1)
    result = sample_orientation_grasps(context, 300, rng)
    grasps = result.grasps
    # On a sphere both contact angles of a chord are equal, so min mu is tan of either angle.
    radial = grasps.contacts / np.linalg.norm(grasps.contacts, axis=-1, keepdims=True)
    line = grasps.contacts[:, 1] - grasps.contacts[:, 0]
    line /= np.linalg.norm(line, axis=1, keepdims=True)
    angle0 = np.arccos(np.clip(np.sum(-radial[:, 0] * line, axis=1), -1, 1))
    angle1 = np.arccos(np.clip(np.sum(radial[:, 1] * line, axis=1), -1, 1))
    np.testing.assert_allclose(angle0, angle1, atol=0.01)  # points lie on facets
    # Facet normals differ from the radial direction by a degree or two.
    np.testing.assert_allclose(np.arctan(grasps.min_friction), angle0, atol=np.deg2rad(3))
    # Through the centre a grasp needs (almost) no friction.
    tight = sample_orientation_grasps(
        context, 200, rng, OrientationOptions(normal_filter_friction=0.15)
    )
    assert len(tight.grasps) == 200
    assert tight.grasps.min_friction.max() < 0.25  # facets of the icosphere add a little


def test_same_seed_same_grasps(box_context):
    a = sample_orientation_grasps(box_context, 300, np.random.default_rng(9)).grasps
    b = sample_orientation_grasps(box_context, 300, np.random.default_rng(9)).grasps
    c = sample_orientation_grasps(box_context, 300, np.random.default_rng(10)).grasps
    np.testing.assert_array_equal(a.poses, b.poses)
    assert not np.array_equal(a.poses, c.poses)


def test_lattice_order_visits_every_pair_once_across_uneven_batches(box_context, rng):
    rotations = orientation_set(6, 4, None)
    source = OrientationSource(box_context, rotations, OrientationOptions(), rng)
    n, total = len(box_context.surface.points), source.capacity
    sizes = [1, 7, 1000, 33, 4096]
    sizes.append(total - sum(sizes))
    starts = np.cumsum([0, *sizes[:-1]])
    points, orients = zip(*(source.pairs(int(a), b) for a, b in zip(starts, sizes)))
    pair = np.concatenate(orients) * n + np.concatenate(points)
    assert np.array_equal(np.sort(pair), np.arange(total))
    # Every run of n consecutive visits covers each point once (each orientation ~ n/k times).
    first_run = np.concatenate(points)[:n]
    assert np.array_equal(np.sort(first_run), np.arange(n))


def test_lattice_multiplier_is_coprime():
    for total in (2, 12, 7 * 12, 4096 * 64 * 5611):
        step = lattice_multiplier(total)
        assert np.gcd(step, total) == 1 and 0 < step < max(total, 2)


def test_cone_axes_are_inside_the_friction_cone(rng):
    normals = rng.normal(size=(5000, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    axes = sample_cone_axes(normals, 2.0, rng)
    angle = np.arccos(np.clip(np.sum(-normals * axes, axis=1), -1, 1))
    assert angle.max() <= np.arctan(2.0) + 1e-9
    assert angle.max() > np.arctan(2.0) - 0.05  # and fill it
    x0 = dexnet_reference_approach(axes)
    np.testing.assert_allclose(np.sum(x0 * axes, axis=1), 0.0, atol=1e-12)
    assert np.all(np.abs(x0[:, 2]) < 1e-12)


def test_antipodal_keeps_one_dexnet_approach_per_axis(box_context):
    result = sample_antipodal_grasps(box_context, 500, np.random.default_rng(2))
    grasps = result.grasps
    assert len(np.unique(grasps.visit)) == len(grasps)  # one grasp per sampled axis
    closing = grasps.rotations[:, :, 1]
    x0 = dexnet_reference_approach(closing)
    z0 = np.cross(x0, closing)
    x = grasps.rotations[:, :, 0]
    angle = np.degrees(np.arctan2(np.sum(x * -z0, axis=1), np.sum(x * x0, axis=1)))
    assert np.allclose(angle / 30.0, np.round(angle / 30.0), atol=1e-6)
    assert set(np.round(angle).astype(int)) <= {-90, -60, -30, 0, 30, 60, 90}
    assert len(AntipodalOptions().approach_angles) == 7


def test_a_finger_that_would_meet_another_part_first_is_rejected(franka):
    """Two 5 mm plates 20 mm apart: closing across one plate alone would hit the other one."""
    plate = trimesh.creation.box(extents=(0.005, 0.06, 0.06))
    other = plate.copy()
    other.apply_translation((0.025, 0, 0))
    pair = trimesh.util.concatenate([plate, other])
    options = SamplingOptions(contact_model="centre-line")  # the test walks the centre line
    context = SamplerContext(pair, franka, options, np.random.default_rng(0))
    closing = np.array([1.0, 0, 0])
    approach = np.array([0, 0, -1.0])
    rot = np.column_stack([approach, closing, np.cross(approach, closing)])
    # c1 on plate A's outer face, closing towards plate B.
    grasps, funnel = evaluate_one(context, [-0.0025, 0.0, 0.02], rot)
    assert len(grasps) == 0 and funnel.removed["closing_blocked"] == 1
    # For every kept grasp, the centre line from each contact out to its finger's outer face
    # stays outside the object (checked point by point against the mesh's inside test).
    result = sample_orientation_grasps(context, 300, np.random.default_rng(3))
    g = result.grasps
    y = g.rotations[:, :, 1]
    reach = franka.max_opening / 2 - g.widths / 2 + franka.finger_thickness
    steps = np.linspace(0.001, 1.0, 60)[None, :, None] * reach[:, None, None]
    outward = np.concatenate(
        [g.contacts[:, 1, None] + steps * y[:, None], g.contacts[:, 0, None] - steps * y[:, None]]
    )
    assert len(g) == 300 and not pair.contains(outward.reshape(-1, 3)).any()


def test_fused_normal_filter_equals_numpy(box_context, rng):
    rotations = orientation_set(16, 8, None)
    options = OrientationOptions()
    source = OrientationSource(box_context, rotations, options, rng)
    for start, size in ((0, 500), (777, 3000)):
        point, orient = source.pairs(start, size)
        cos = np.sum(-source.normals[point] * source.closing[orient], axis=1)
        limit = np.cos(options.normal_filter_angle)
        batch = source.batch(start, size)
        visited = set((batch.visit - start).tolist())
        # Equal up to float32 rounding at the cone's edge.
        assert set(np.flatnonzero(cos >= limit + 1e-6)) <= visited
        assert visited <= set(np.flatnonzero(cos >= limit - 1e-6))
        visited = batch.visit - start
        np.testing.assert_array_equal(batch.first_contacts, source.points[point[visited]])
        np.testing.assert_array_equal(batch.closing, source.closing[orient[visited]])


def test_an_object_far_from_its_origin_gives_the_same_grasps(franka):
    """Ray casting is float32: it must work relative to the object, not the file's origin."""
    box = trimesh.creation.box(extents=EXTENTS)
    far = box.copy()
    far.apply_translation((300.0, -200.0, 50.0))
    results = []
    for mesh in (box, far):
        context = SamplerContext(mesh, franka, SamplingOptions(), np.random.default_rng(0))
        results.append(sample_orientation_grasps(context, 300, np.random.default_rng(1)))
    near_funnel, far_funnel = (r.funnel.to_dict() for r in results)
    assert far_funnel == near_funnel
    np.testing.assert_allclose(results[1].grasps.widths, results[0].grasps.widths, atol=1e-5)
