"""Where the pads of a closing hand first touch (grasptune.geometry.pads)."""

import math

import numpy as np
import pytest
import trimesh

from grasptune.geometry.force_closure import min_friction
from grasptune.geometry.normals import neighbourhood_normals, normal_cloud, rim_normals
from grasptune.geometry.pads import (
    RIM_LEAD,
    RIM_WIDTH,
    pad_contacts,
    rim_directions,
    surface_triangles,
)

DEPTH = 0.0005


def grasp_frame(approach=(0.0, 0.0, -1.0), closing=(0.0, 1.0, 0.0)) -> np.ndarray:
    x, y = np.asarray(approach, float), np.asarray(closing, float)
    return np.column_stack([x, y, np.cross(x, y)])


def region_box(franka) -> np.ndarray:
    return franka.boxes().closing_region


def test_a_pad_meeting_a_step_first_touches_the_step(franka):
    """A 30 mm block with a 4 mm high, 6 mm wide ridge on its −y side: the −y pad (18 mm wide
    along z, so it spans the ridge) stops on the ridge's top, 4 mm before the block's face;
    the centre line, which passes beside the ridge, would say the face."""
    block = trimesh.creation.box(extents=(0.04, 0.03, 0.04))
    ridge = trimesh.creation.box(extents=(0.04, 0.004, 0.006))
    ridge.apply_translation((0.0, -0.017, 0.006))  # its top at y = -0.019, centred at z = 6 mm
    mesh = trimesh.util.concatenate([block, ridge])
    rotation = grasp_frame()  # approach -z, closing +y, so the grasp frame's z is world -x
    pads = pad_contacts(
        surface_triangles(mesh), rotation[None], np.zeros((1, 3)), region_box(franka), DEPTH
    )
    assert pads.found[0]
    contact = pads.contacts[0]
    assert contact[0, 1] == pytest.approx(-0.019, abs=1e-4)  # on the ridge's top ...
    assert abs(contact[0, 2] - 0.006) <= 0.003 + 1e-9  # ... within its 6 mm width
    assert contact[1, 1] == pytest.approx(0.015, abs=1e-4)  # the +y pad on the block's face
    assert pads.widths[0] == pytest.approx(0.034, abs=2e-4)


def test_a_tilted_face_is_touched_by_the_pad_edge_and_needs_tan_alpha(franka):
    """A symmetric wedge (faces tilted ±20° from the pads, wider towards the palm): both pads
    first touch at their palm-side edge, the contacts' normals are the faces' (20° off the
    closing axis) and force closure needs μ = tan 20°."""
    alpha = math.radians(20.0)
    length, tip = 0.05, 0.004  # along the approach; half-width at the tip (far from the palm)
    half_base = tip + length * math.tan(alpha)
    # Wedge in the grasp frame: x (approach) from -length/2 (palm side, wide) to +length/2.
    section = np.array(
        [[-length / 2, -half_base], [length / 2, -tip], [length / 2, tip], [-length / 2, half_base]]
    )
    corners = [[x, y, z] for x, y in section for z in (-0.02, 0.02)]  # extruded along z
    wedge = trimesh.Trimesh(np.array(corners)).convex_hull
    identity = np.eye(3)[None]  # the grasp frame is the mesh frame
    pads = pad_contacts(
        surface_triangles(wedge), identity, np.zeros((1, 3)), region_box(franka), DEPTH
    )
    local = pads.local[0]
    assert pads.on_rim[0].all()  # the pads' edges touch: the faces' normals push
    half_pad = franka.pad_length / 2
    # The patch is the strip within the pad's give of the touching edge: its centroid lies
    # half the strip's width inside it.
    strip = DEPTH / math.tan(alpha)
    np.testing.assert_allclose(local[:, 0], -half_pad + strip / 2, atol=1e-9)
    cloud = normal_cloud(wedge, 0.002, np.random.default_rng(1))
    facing = np.array([[0.0, -1.0, 0.0], [0.0, 1.0, 0.0]])
    normals, _ = neighbourhood_normals(cloud, pads.contacts[0], facing)
    # Outward normals of the faces: towards ∓y and towards the narrow end (+x).
    expected = np.array(
        [[math.sin(alpha), -math.cos(alpha), 0.0], [math.sin(alpha), math.cos(alpha), 0.0]]
    )
    np.testing.assert_allclose(normals, expected, atol=1e-9)
    mu = min_friction(pads.contacts, normals[None])[0]
    assert mu == pytest.approx(math.tan(alpha), abs=0.02)
    # The touching rims run along z (the palm-side x border), and the faces lean about them:
    # the rim-aware normal is the faces' too.
    assert (pads.rim_axes[0] == 2).all()
    along_z = np.array([[0.0, 0.0, 1.0]] * 2)
    np.testing.assert_allclose(
        rim_normals(cloud, pads.contacts[0], facing, along_z)[0], expected, atol=1e-9
    )


def test_a_box_edge_tilted_across_the_rim_pushes_perpendicular_to_both_edges(franka):
    """A box turned 30° about the pads' width axis (z) presses an edge across each pad, whose
    valid normal is the pad's own (it lies between the edge's two faces). Tilted 15° more about
    the approach axis (x), the edge crosses the pad's border along z and the rim there touches
    first: the contact is an edge against an edge, so its normal is perpendicular to both, the
    untilted normal turned with the box, 15° off the closing axis. Neither face's normal (45°
    and more away) nor their mean (15° away from it in the other direction) is right."""
    beta = math.radians(15.0)
    turn = trimesh.transformations.rotation_matrix(math.radians(30.0), [0, 0, 1])
    tilt = trimesh.transformations.rotation_matrix(beta, [1, 0, 0])
    box = trimesh.creation.box(extents=(0.03, 0.03, 0.04))  # edges along z
    box.apply_transform(tilt @ turn)
    pads = pad_contacts(
        surface_triangles(box), np.eye(3)[None], np.zeros((1, 3)), region_box(franka), DEPTH
    )
    assert pads.on_rim[0].all()
    assert (pads.rim_axes[0] == 0).all()  # the rims along x, at the z borders
    cloud = normal_cloud(box, 0.002, np.random.default_rng(1))
    facing = np.array([[0.0, -1.0, 0.0], [0.0, 1.0, 0.0]])
    along_x = np.array([[1.0, 0.0, 0.0]] * 2)
    np.testing.assert_array_equal(rim_directions(np.eye(3)[None], pads)[0], along_x)
    normals, counts = rim_normals(cloud, pads.contacts[0], facing, along_x)
    expected = facing @ tilt[:3, :3].T  # ∓y turned by the tilt
    angles = np.degrees(np.arccos(np.clip(np.sum(normals * expected, axis=1), -1, 1)))
    assert np.all(angles < 0.01), angles  # flat faces: exact
    assert np.all(counts > 20)
    # The neighbourhood normal alone is a face's or a mean of the two weighted by how much of
    # each lies within its radius of the contact: farther from it.
    plain, _ = neighbourhood_normals(cloud, pads.contacts[0], facing)
    plain_angles = np.degrees(np.arccos(np.clip(np.sum(plain * expected, axis=1), -1, 1)))
    assert np.all(plain_angles > angles + 2.0), (angles, plain_angles)


@pytest.mark.parametrize("beta_deg", [4.0, 5.5, 6.0, 8.0])
def test_an_edge_leans_into_the_rim_exactly_past_the_pads_give(franka, beta_deg):
    """A box edge across the pad, tilted by β about the approach axis, rises towards one end of
    the pad by RIM_WIDTH · tan β over the rim's border: the rim touches first exactly when that
    exceeds RIM_LEAD (β > 5.71°), whatever the mesh's triangulation, since the sweep clips the
    triangles instead of sampling them."""
    threshold = math.degrees(math.atan(RIM_LEAD / RIM_WIDTH))
    turn = trimesh.transformations.rotation_matrix(math.radians(30.0), [0, 0, 1])
    tilt = trimesh.transformations.rotation_matrix(math.radians(beta_deg), [1, 0, 0])
    box = trimesh.creation.box(extents=(0.03, 0.03, 0.04))
    box.apply_transform(tilt @ turn)
    pads = pad_contacts(
        surface_triangles(box), np.eye(3)[None], np.zeros((1, 3)), region_box(franka), DEPTH
    )
    assert pads.on_rim[0].tolist() == [beta_deg > threshold] * 2


def test_a_patch_in_two_pieces_snaps_to_the_surface(franka):
    """Two 3 mm bars side by side, 10 mm apart, their faces level: the pad touches both, the
    patch's centroid lies in the gap, so the contact is moved onto one bar."""
    bars = []
    for z in (-0.0065, 0.0065):
        bar = trimesh.creation.box(extents=(0.04, 0.03, 0.003))
        bar.apply_translation((0.0, 0.0, z))
        bars.append(bar)
    mesh = trimesh.util.concatenate(bars)
    # Grasp frame: approach -x... any approach works as long as the grasp frame's z is world z.
    rotation = grasp_frame(approach=(1.0, 0.0, 0.0), closing=(0.0, 1.0, 0.0))
    pads = pad_contacts(
        surface_triangles(mesh), rotation[None], np.zeros((1, 3)), region_box(franka), DEPTH
    )
    z = pads.contacts[0, :, 2]
    assert np.all(np.abs(np.abs(z) - 0.0065) <= 0.0015 + 1e-9)
    # Each patch is both bars' 3 mm faces across the pad's length, and their sides down to the
    # patch's depth: 2 × L × (3 mm + 2 × depth).
    expected = 2 * franka.pad_length * (0.003 + 2 * DEPTH)
    np.testing.assert_allclose(pads.patch_areas[0], expected, rtol=1e-9)


def test_a_tangent_point_or_an_edge_across_the_pad_is_not_a_rim_contact(franka):
    """A sphere centred between the pads touches each at its tangent point, in the pad's middle;
    a box turned 45° about the pads' width axis presses an edge across each whole pad: neither is
    the pad's rim pressing on a face, so the pad's own normal pushes."""
    ball = trimesh.creation.icosphere(subdivisions=5, radius=0.02)
    pads = pad_contacts(
        surface_triangles(ball), np.eye(3)[None], np.zeros((1, 3)), region_box(franka), DEPTH
    )
    assert not pads.on_rim[0].any()
    np.testing.assert_allclose(pads.contacts[0], [[0, -0.02, 0], [0, 0.02, 0]], atol=1e-3)
    box = trimesh.creation.box(extents=(0.03, 0.03, 0.04))  # edges along z, the pads' width
    box.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 4, [0, 0, 1]))
    pads = pad_contacts(
        surface_triangles(box), np.eye(3)[None], np.zeros((1, 3)), region_box(franka), DEPTH
    )
    assert not pads.on_rim[0].any()
    np.testing.assert_allclose(pads.widths[0], 0.03 * np.sqrt(2), atol=2e-4)
    np.testing.assert_allclose(pads.local[0, :, 0], 0.0, atol=1e-3)  # on the edges, x = 0


def test_an_empty_region_is_not_found(franka):
    ball = trimesh.creation.icosphere(radius=0.01)
    far = np.array([[0.5, 0.0, 0.0]])
    pads = pad_contacts(surface_triangles(ball), np.eye(3)[None], far, region_box(franka), DEPTH)
    assert not pads.found[0] and np.isnan(pads.contacts).all() and pads.widths[0] == 0
