"""An independent audit of kept grasps on real scans, with the mesh instead of the samples.

The samplers test collision against surface samples and the closing path with single rays. Here
every box of the open gripper is filled with a grid of points and tested with the mesh's own
inside test, the contacts are checked to lie on the mesh, and the stored minimal friction is
recomputed from normals found with trimesh's own queries at the contacts. For pad contacts, the
volume each pad sweeps before its contact is checked to hold no part of the object.
"""

import numpy as np
import pytest

from conftest import shared_meshes
from grasptune.geometry.force_closure import min_friction
from grasptune.geometry.pads import SNAP_DISTANCE
from grasptune.io.mesh import load_object
from grasptune.samplers.antipodal import sample_antipodal_grasps
from grasptune.samplers.candidates import SamplerContext, SamplingOptions
from grasptune.samplers.orientation import sample_orientation_grasps

AUDITED = ("006_mustard_bottle", "019_pitcher_base", "065-a_cups", "052_extra_large_clamp")


def box_grid(lo, hi, step=0.003):
    axes = [np.arange(a + step / 2, b, step) for a, b in zip(lo, hi)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


def audited_grasps(name, sampler, franka, options):
    """60 of 400 grasps of a shared scan, its mesh; skips without the shared objects."""
    paths = [p for p in shared_meshes() if p.stem == name]
    if not paths:
        pytest.skip("shared objects not available")
    mesh = load_object(paths[0]).mesh
    context = SamplerContext(mesh, franka, options, np.random.default_rng(0))
    grasps = sampler(context, 400, np.random.default_rng(1)).grasps
    pick = np.random.default_rng(2).choice(len(grasps), size=60, replace=False)
    return grasps.take(pick), mesh


def assert_open_hand_is_outside(grasps, mesh, franka):
    """No part of the open gripper is inside the object (3 mm grid in every box) by more than
    half a millimetre: the collision test checks surface samples 3 mm apart, so a hand may
    graze a surface between two samples, never cut into it."""
    local = np.concatenate([box_grid(lo, hi) for lo, hi in franka.boxes().collision])
    world = np.einsum("nij,pj->npi", grasps.rotations, local) + grasps.origins[:, None]
    inside = mesh.contains(world.reshape(-1, 3)).reshape(len(grasps), -1)
    depth = np.zeros(0)
    if inside.any():
        depth = mesh.nearest.on_surface(world[inside])[1]
    assert not (depth > 0.0005).any(), f"{inside.any(axis=1).sum()} of {len(grasps)} penetrate"


def mesh_samples(mesh):
    """trimesh's own area sampler, 16 samples per mm²: (S, 3) points and (S, 3) face normals."""
    import trimesh

    samples, faces = trimesh.sample.sample_surface(mesh, int(mesh.area / 0.0625e-6), seed=7)
    return samples, mesh.face_normals[faces]


def reference_normals(samples, points, facing, radius, rims=None) -> np.ndarray:
    """The contact normal as ``grasptune.geometry.normals`` defines it, computed another way: a
    KD-tree ball query of trimesh's samples, the mean of the samples' face normals facing like
    ``facing``, then their mean weighted by cos⁸ of their angle to that first mean. Where a rim
    direction is given (``rims``, non-zero rows) and the facing normals leaning each way along
    it lean by more than 10° on average (an edge crosses the rim), their combination with no
    component along it, pairing the normals that lean one way with those leaning the other:
    (M, 3)."""
    from scipy.spatial import cKDTree

    points_, normals = samples
    tree = cKDTree(points_)
    out = np.empty_like(points)
    for i, near in enumerate(tree.query_ball_point(points, radius)):
        n = normals[near]
        n = n[n @ facing[i] > 0]
        first = n.sum(axis=0) / np.linalg.norm(n.sum(axis=0))
        mean = (np.clip(n @ first, 0, None)[:, None] ** 8 * n).sum(axis=0)
        out[i] = mean / np.linalg.norm(mean)
        if rims is not None and np.any(rims[i]):
            lean = n @ rims[i]
            plus, minus, level = lean > 1e-9, lean < -1e-9, np.abs(lean) <= 1e-9
            edge = np.sin(np.radians(10.0))  # an edge crosses: each side leans > 10° on average
            if plus.any() and minus.any() and min(lean[plus].mean(), -lean[minus].mean()) > edge:
                a, b = lean[plus].sum(), -lean[minus].sum()
                pair = b * n[plus].sum(axis=0) + a * n[minus].sum(axis=0)
                pair += (a + b) * n[level].sum(axis=0)
                out[i] = pair / np.linalg.norm(pair)
    return out


def reference_rims(samples, grasps, franka, border=0.001) -> np.ndarray:
    """(N, 2, 3) the direction of the rim each pad touches first, found from trimesh's samples
    in the pads' footprint: its first sample (the extreme along ∓y) in the border along a z side
    of the pad gives the grasp's x axis, along an x side its z axis; zero in a corner or inside
    the border."""
    points, _ = samples
    lo, hi = franka.boxes().closing_region
    rims = np.zeros((len(grasps), 2, 3))
    for g in range(len(grasps)):
        rotation = grasps.rotations[g]
        local = (points - grasps.origins[g]) @ rotation
        local = local[np.all((local >= lo) & (local <= hi), axis=1)]
        for side, first in ((0, np.argmin(local[:, 1])), (1, np.argmax(local[:, 1]))):
            x, z = local[first, 0], local[first, 2]
            beyond_x = x < lo[0] + border or x > hi[0] - border
            beyond_z = z < lo[2] + border or z > hi[2] - border
            if beyond_z and not beyond_x:
                rims[g, side] = rotation[:, 0]
            elif beyond_x and not beyond_z:
                rims[g, side] = rotation[:, 2]
    return rims


@pytest.mark.parametrize("name", AUDITED)
@pytest.mark.parametrize("sampler", [sample_orientation_grasps, sample_antipodal_grasps])
def test_pad_contact_grasps_pass_a_volumetric_audit(name, sampler, franka):
    options = SamplingOptions()
    grasps, mesh = audited_grasps(name, sampler, franka, options)
    assert_open_hand_is_outside(grasps, mesh, franka)

    # 1. Each contact is on the surface, up to the pads' snap distance.
    _, distance, _ = mesh.nearest.on_surface(grasps.contacts.reshape(-1, 3))
    assert distance.max() <= SNAP_DISTANCE

    # 2. Before its contact, each pad sweeps through empty space: a 1 mm grid of its face,
    #    from the open finger to 1.5 mm short of its first point (the dense cloud has a point
    #    per mm², so a feature may reach about that much nearer), holds no point of the mesh.
    lo, hi = franka.boxes().closing_region
    face = box_grid([lo[0], 0.0, lo[2]], [hi[0], 0.001, hi[2]], step=0.001)[:, [0, 2]]
    local = np.einsum("nji,nkj->nki", grasps.rotations, grasps.contacts - grasps.origins[:, None])
    for side, sign in ((0, -1.0), (1, 1.0)):
        stop = np.abs(local[:, side, 1]) + options.pad_depth + 0.0015  # (N,) |y| of the stop
        travel = np.linspace(0.0, 1.0, 12)
        ys = sign * (lo[1] * -1 - travel[None, :] * (lo[1] * -1 - stop[:, None]))  # (N, T)
        swept = np.zeros((len(grasps), len(travel), len(face), 3))
        swept[..., 0] = face[None, None, :, 0]
        swept[..., 1] = ys[:, :, None]
        swept[..., 2] = face[None, None, :, 1]
        world = np.einsum("nij,ntpj->ntpi", grasps.rotations, swept) + grasps.origins[:, None, None]
        inside = mesh.contains(world.reshape(-1, 3)).reshape(len(grasps), -1)
        assert inside.mean() < 1e-3, f"pad {side}: {inside.any(axis=1).sum()} sweeps hit the object"

    # 3. Where a pad's rim touched (the stored normal is not the pad's own), the normal agrees
    #    with trimesh's own neighbourhood query, perpendicular to the rim found from trimesh's
    #    samples; and so does μ, with the pad's normal elsewhere. grasptune's mean is over about
    #    50 samples (4 per mm²), the reference's over 200: they differ by the smaller sample's
    #    scatter, a degree or two on a scan's faces, and by more than 10° at up to a fifth of
    #    the rim contacts on the rough rims of a cup or a clamp.
    facing = np.stack([-grasps.rotations[:, :, 1], grasps.rotations[:, :, 1]], axis=1)
    rim = ~np.all(np.isclose(grasps.normals, facing, atol=1e-12), axis=-1)  # (N, 2)
    assert rim.any()
    samples = mesh_samples(mesh)
    rims = reference_rims(samples, grasps, franka)
    reference = reference_normals(
        samples, grasps.contacts[rim], facing[rim], options.normal_radius, rims[rim]
    )
    angle = np.degrees(np.arccos(np.clip(np.sum(reference * grasps.normals[rim], axis=-1), -1, 1)))
    assert np.median(angle) < 2.5 and np.mean(angle < 10.0) > 0.8
    expected = facing.copy()
    expected[rim] = reference
    recomputed = min_friction(grasps.contacts, expected)
    close = np.abs(np.arctan(recomputed) - np.arctan(grasps.min_friction)) < np.radians(4)
    assert close.mean() > 0.8


@pytest.mark.parametrize("name", AUDITED)
@pytest.mark.parametrize("sampler", [sample_orientation_grasps, sample_antipodal_grasps])
def test_centre_line_grasps_pass_a_volumetric_audit(name, sampler, franka):
    options = SamplingOptions(contact_model="centre-line", normal_radius=0.0)
    grasps, mesh = audited_grasps(name, sampler, franka, options)
    assert_open_hand_is_outside(grasps, mesh, franka)

    # 2. Contacts on the surface; recomputed minimal friction matches the stored one.
    _, distance, faces = mesh.nearest.on_surface(grasps.contacts.reshape(-1, 3))
    assert distance.max() < 1e-5
    normals = mesh.face_normals[faces].reshape(-1, 2, 3)
    recomputed = min_friction(grasps.contacts, normals)
    # Contacts on an edge may pick either neighbouring face: compare the bulk.
    assert np.mean(np.abs(np.arctan(recomputed) - np.arctan(grasps.min_friction)) < 1e-3) > 0.95

    # 3. The centre line between the open fingers meets the surface only at the two contacts.
    y = grasps.rotations[:, :, 1]
    half = franka.max_opening / 2
    t = np.linspace(-half, half, 400)
    line = grasps.origins[:, None] + t[None, :, None] * y[:, None]
    solid = mesh.contains(line.reshape(-1, 3)).reshape(len(grasps), -1)
    runs = np.sum(np.diff(solid.astype(int), axis=1) == 1, axis=1) + solid[:, 0]
    assert np.all(runs <= 1)  # one solid stretch: the part being grasped
