"""What a reconstruction observed, and grasps kept off surface no camera saw.

A mushroom (a wide cap on a thin stem) stands on the table: every view is above the table, so
the cap's underside faces away from every camera and the space under it is filled down to the
table by fusion. The fused top must be marked observed, the filled wall under the cap and the
base unobserved, and grasps generated with the check must never touch either.
"""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest
import trimesh

from grasptune.errors import GrasptuneError
from grasptune.io.dataset import read_grasps
from grasptune.io.hashing import file_sha256
from grasptune.pipeline import GenerateConfig, generate, sidecar_observation
from grasptune.reconstruct.capture import read_capture
from grasptune.reconstruct.fusion import FusionConfig, fuse
from grasptune.reconstruct.observed import (
    OBSERVED_RADIUS,
    ObservedSurface,
    observation_normals,
    observed_path,
    read_observation,
    write_observation,
)
from grasptune.reconstruct.output import sidecar_path, write_reconstruction
from grasptune.reconstruct.plan import plan_views
from grasptune.reconstruct.synthetic import render_capture
from grasptune.sensing.camera import D435_COLOUR_640
from grasptune.sensing.sensor import get_sensor

STEM_RADIUS, STEM_HEIGHT = 0.012, 0.03
CAP_RADIUS, CAP_HEIGHT = 0.035, 0.015


def mushroom() -> trimesh.Trimesh:
    """A 70 mm wide, 15 mm thick cap on a 24 mm wide, 30 mm high stem standing on z = 0."""
    stem = trimesh.creation.cylinder(radius=STEM_RADIUS, height=STEM_HEIGHT, sections=48)
    stem.apply_translation((0, 0, STEM_HEIGHT / 2))
    cap = trimesh.creation.cylinder(radius=CAP_RADIUS, height=CAP_HEIGHT, sections=64)
    cap.apply_translation((0, 0, STEM_HEIGHT + CAP_HEIGHT / 2))
    return trimesh.util.concatenate([stem, cap])


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """A 16-view capture of the mushroom, its reconstruction written with its files."""
    root = tmp_path_factory.mktemp("observed")
    mesh = mushroom()
    size = float(np.linalg.norm(mesh.extents))
    intrinsics = D435_COLOUR_640.resized(320, 240)
    plan = plan_views(16, object_size=size, intrinsics=intrinsics)
    render_capture(mesh.vertices, mesh.faces, plan, get_sensor("d435"), root / "capture",
                   np.random.default_rng(0))  # fmt: skip
    capture = read_capture(root / "capture")
    rec = fuse(capture, FusionConfig())
    out = root / "mushroom_rec.obj"
    write_reconstruction(rec, capture, FusionConfig(), out)
    object_to_world = np.array(capture.scene["object_to_world"])
    return root, rec, out, object_to_world


def object_frame(points, object_to_world):
    """(N, 3) world points in the mushroom's own frame (z up from the table)."""
    world_to_object = np.linalg.inv(object_to_world)
    return points @ world_to_object[:3, :3].T + world_to_object[:3, 3]


def off_observed(contacts, object_to_world):
    """(N,) bool: a contact on the filled wall under the cap or on the base, which no camera saw."""
    local = object_frame(contacts, object_to_world)
    radial = np.hypot(local[:, 0], local[:, 1])
    under = (local[:, 2] < STEM_HEIGHT - 0.004) & (radial > STEM_RADIUS + 0.004)
    return under | (local[:, 2] < 0.002)


def test_top_observed_under_the_cap_and_base_not(made):
    _, rec, _, object_to_world = made
    local = object_frame(rec.vertices, object_to_world)
    radial = np.hypot(local[:, 0], local[:, 1])
    observed = rec.vertex_observation <= OBSERVED_RADIUS
    top = local[:, 2] > STEM_HEIGHT + CAP_HEIGHT - 0.002
    base = local[:, 2] < 0.001
    # The filled wall under the cap: well below the cap, out beyond the stem (where fusion
    # put surface that no view measured).
    under = (local[:, 2] > 0.006) & (local[:, 2] < STEM_HEIGHT - 0.006)
    under &= radial > STEM_RADIUS + 0.006
    assert top.sum() > 100 and base.sum() > 100 and under.sum() > 100
    assert observed[top].mean() > 0.97
    assert observed[base].mean() < 0.02
    assert observed[under].mean() < 0.05
    # The cap's rim, seen from the side by the low views, is observed as well.
    rim = (radial > CAP_RADIUS - 0.002) & (local[:, 2] > STEM_HEIGHT + 0.004)
    rim &= local[:, 2] < STEM_HEIGHT + CAP_HEIGHT - 0.004
    assert observed[rim].mean() > 0.9


def test_measured_planes_follow_the_surface(made):
    _, rec, _, object_to_world = made
    local = object_frame(rec.observations.astype(float), object_to_world)
    normals = rec.observation_normals @ np.linalg.inv(object_to_world)[:3, :3].T
    top = local[:, 2] > STEM_HEIGHT + CAP_HEIGHT - 0.001
    top &= np.hypot(local[:, 0], local[:, 1]) < CAP_RADIUS - 0.005
    tilt = np.degrees(np.arccos(np.abs(normals[top, 2])))
    assert top.sum() > 200 and np.median(tilt) < 3.0 and np.percentile(tilt, 95) < 8.0


def test_grasps_with_the_check_never_touch_unobserved_surface(made, tmp_path):
    _, rec, out, object_to_world = made
    observed = sidecar_observation(out)
    on = generate(out, tmp_path / "on.h5", GenerateConfig(num_grasps=300, seed=0))
    off = generate(out, tmp_path / "off.h5",
                   GenerateConfig(num_grasps=300, seed=0, observed_only=False))  # fmt: skip
    grasps, _ = read_grasps(tmp_path / "on.h5")
    everywhere, _ = read_grasps(tmp_path / "off.h5")
    assert len(grasps) == 300 and on.funnel["removed"]["unobserved_contact"] > 0
    assert "unobserved_contact" not in off.funnel["removed"]
    contacts = grasps.contacts.reshape(-1, 3)
    # Every contact is within the check's radius of an observation. (The stored normals are the
    # contacts' force directions, the pad's own where the object meets the pad's face; the
    # plane test, which the sampler ran with the surface's normals, is not repeated here.)
    assert (observed.tree.query(contacts)[0] <= observed.radius).all()
    assert not off_observed(contacts, object_to_world).any()
    # Without the check, grasps do rest on the base and the filled wall (the test can fail).
    assert off_observed(everywhere.contacts.reshape(-1, 3), object_to_world).any()
    # The dataset records what the check used.
    with h5py.File(tmp_path / "on.h5") as f:
        config = json.loads(f["grasps"].attrs["config"])
    assert config["observed_only"] is True
    assert config["observation"]["radius_m"] == OBSERVED_RADIUS
    assert config["observation"]["points"] == len(rec.observations)


def test_observation_file_round_trip_and_sidecar(made):
    _, rec, out, _ = made
    side = json.loads(sidecar_path(out).read_text())
    entry = side["observation"]
    assert entry["file"] == observed_path(out).name == "mushroom_rec.observed.npz"
    assert entry["points"] == len(rec.observations)
    assert 0.3 < entry["observed_vertex_share"] < 0.95
    read = read_observation(observed_path(out), out)
    assert np.array_equal(read.points, rec.observations.astype(np.float64))
    assert np.array_equal(read.normals, rec.observation_normals, equal_nan=True)
    with np.load(observed_path(out)) as data:
        assert np.array_equal(data["vertex_distance"], rec.vertex_observation)
        assert len(data["vertex_distance"]) == len(rec.vertices)


def copy_reconstruction(made, tmp_path):
    _, _, out, _ = made
    copy = tmp_path / out.name
    for path in (out, sidecar_path(out), observed_path(out)):
        (tmp_path / path.name).write_bytes(path.read_bytes())
    return copy


def test_missing_broken_or_stale_observation_is_a_clear_error(made, tmp_path):
    copy = copy_reconstruction(made, tmp_path)
    config = GenerateConfig(num_grasps=20)
    observed_path(copy).unlink()
    with pytest.raises(GrasptuneError, match=r"missing.*--any-surface"):
        generate(copy, tmp_path / "a.h5", config)
    # --any-surface does not read it at all.
    generate(copy, tmp_path / "b.h5", GenerateConfig(num_grasps=20, observed_only=False))
    observed_path(copy).write_bytes(b"not a zip file")
    with pytest.raises(GrasptuneError, match="cannot read observation file"):
        generate(copy, tmp_path / "c.h5", config)
    copy = copy_reconstruction(made, tmp_path)
    with open(copy, "a") as f:
        f.write("# edited\n")
    with pytest.raises(GrasptuneError, match="sha256 differs"):
        generate(copy, tmp_path / "d.h5", config)
    assert not any((tmp_path / n).exists() for n in ("a.h5", "c.h5", "d.h5"))


def test_sidecar_without_observation_falls_back_with_a_note(made, tmp_path):
    copy = copy_reconstruction(made, tmp_path)
    side = json.loads(sidecar_path(copy).read_text())
    del side["observation"]
    sidecar_path(copy).write_text(json.dumps(side))
    result = generate(copy, tmp_path / "a.h5", GenerateConfig(num_grasps=50, seed=2))
    assert any("records no observed surface" in note for note in result.notes)
    plain = generate(copy, tmp_path / "b.h5",
                     GenerateConfig(num_grasps=50, seed=2, observed_only=False))  # fmt: skip
    assert np.array_equal(read_grasps(tmp_path / "a.h5")[0].poses,
                          read_grasps(tmp_path / "b.h5")[0].poses)  # fmt: skip
    assert result.funnel == plain.funnel


def test_plain_mesh_is_generated_on_exactly_as_before(tmp_path):
    mesh = tmp_path / "can.obj"
    trimesh.creation.cylinder(radius=0.03, height=0.1, sections=48).export(mesh)
    a = generate(mesh, tmp_path / "a.h5", GenerateConfig(num_grasps=100))
    b = generate(mesh, tmp_path / "b.h5", GenerateConfig(num_grasps=100, observed_only=False))
    ga, gb = read_grasps(tmp_path / "a.h5")[0], read_grasps(tmp_path / "b.h5")[0]
    assert np.array_equal(ga.poses, gb.poses) and np.array_equal(ga.widths, gb.widths)
    assert a.funnel == b.funnel and "unobserved_contact" not in a.funnel["removed"]


def plane_cloud(rng, noise=0.0003):
    """A 1 mm grid on z = 0, 40 x 40 mm, with axial noise."""
    x, y = np.meshgrid(np.arange(-0.02, 0.02, 0.001), np.arange(-0.02, 0.02, 0.001))
    points = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)
    points[:, 2] += rng.normal(0, noise, len(points))
    return points


def test_contact_check_on_a_measured_plane():
    rng = np.random.default_rng(0)
    points = plane_cloud(rng)
    normals = observation_normals(points)
    tilt = np.degrees(np.arccos(np.abs(normals[:, 2])))
    # 0.3 mm noise over a 3 mm disc of about 28 points: a median 2.9 degrees (measured), well
    # inside the check's 10 (the edge, with half discs, is left out)
    interior = np.abs(points[:, :2]).max(axis=1) < 0.016
    assert np.median(tilt[interior]) < 4.0 and np.percentile(tilt[interior], 99) < 9.0
    lone = np.array([[0.1, 0.1, 0.1]])  # a lone point has no measured plane
    cloud = np.vstack([points, lone])
    normals = observation_normals(cloud)
    assert np.isnan(normals[-1]).all()
    surface = ObservedSurface(cloud, normals)

    def tilted(deg):
        return [np.sin(np.deg2rad(deg)), 0.0, np.cos(np.deg2rad(deg))]

    contacts = np.array([[0, 0, 0.0005], [0, 0, 0.0005], [0, 0, 0.0005], [0, 0, -0.001],
                         [0, 0, 0.004], [0.1, 0.1, 0.1], [0.03, 0, 0]])  # fmt: skip
    face = np.array([tilted(0), tilted(5), tilted(20), [0, 0, -1], tilted(0), tilted(0),
                     tilted(0)])  # fmt: skip
    ok = surface.supports(contacts, face)
    # on the plane, within 10 deg (either side); tilted 20 deg; 4 mm off; on the lone point
    # (no plane); 11 mm beyond the plane's edge.
    assert ok.tolist() == [True, True, False, True, False, False, False]
    unchecked = ObservedSurface(cloud, normals, max_normal_angle_deg=None)
    assert unchecked.supports(contacts, face).tolist() == [True, True, True, True, False, True,
                                                           False]  # fmt: skip


def test_write_and_read_observation_refuse_bad_files(tmp_path):
    rng = np.random.default_rng(1)
    points = plane_cloud(rng)
    mesh = tmp_path / "m.obj"
    mesh.write_text("v 0 0 0\n")
    digest = file_sha256(mesh)
    path = tmp_path / "m.observed.npz"
    meta = write_observation(path, points, observation_normals(points), np.zeros(1), digest, 0.001)
    read = read_observation(path, mesh)
    assert np.allclose(read.points, points, atol=1e-7)
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    assert json.loads(str(arrays["meta"])) == meta  # the returned description is the file's
    # the radius is read from the file, not taken from the default
    wider = {**meta, "radius_m": 0.003}
    np.savez(path, **{**arrays, "meta": np.array(json.dumps(wider))})
    assert read_observation(path, mesh).radius == 0.003
    bad = json.loads(str(arrays["meta"]))
    bad["version"] = 99
    np.savez(path, **{**arrays, "meta": np.array(json.dumps(bad))})
    with pytest.raises(GrasptuneError, match="version 99"):
        read_observation(path, mesh)
    np.savez(path, points=points)
    with pytest.raises(GrasptuneError, match="cannot read observation file"):
        read_observation(path, mesh)
