"""The shared real scans (YCB and others) and the bundled example load and yield grasps."""

import numpy as np
import pytest

from conftest import REPO, shared_meshes
from grasptune.geometry.pads import SNAP_DISTANCE
from grasptune.io.mesh import load_object
from grasptune.samplers.antipodal import sample_antipodal_grasps
from grasptune.samplers.candidates import SamplerContext, SamplingOptions
from grasptune.samplers.orientation import sample_orientation_grasps

EXAMPLES = [REPO / "examples" / "048_hammer.obj", REPO / "examples" / "006_mustard_bottle.obj"]
MESHES = [*shared_meshes(), *EXAMPLES]


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_bundled_example_needs_no_repair(path):
    """The bundled meshes load as they are: closed, outward, one piece, in metres."""
    obj = load_object(path)
    assert obj.notes == ()
    assert obj.watertight and obj.mesh.volume > 0


@pytest.mark.parametrize("path", MESHES, ids=lambda p: p.stem)
def test_real_mesh_loads_and_yields_grasps(path, franka):
    obj = load_object(path)
    assert obj.unit_scale == 1.0  # all are in metres
    assert obj.watertight, obj.notes  # the main shells are closed
    assert 0.015 < obj.extents.max() < 0.4
    context = SamplerContext(obj.mesh, franka, SamplingOptions(), np.random.default_rng(0))
    for sampler in (sample_orientation_grasps, sample_antipodal_grasps):
        result = sampler(context, 300, np.random.default_rng(1))
        grasps = result.grasps
        assert len(grasps) == 300, (sampler.__name__, result.funnel)
        assert np.all(grasps.min_friction <= 2.0)
        assert np.all(grasps.widths <= franka.max_opening)
        # The contacts lie on the mesh surface (a pad's patch centroid is kept only within
        # SNAP_DISTANCE of a patch point).
        _, distance, _ = obj.mesh.nearest.on_surface(grasps.contacts.reshape(-1, 3))
        assert distance.max() <= SNAP_DISTANCE


def test_shared_objects_are_present():
    if not shared_meshes():
        pytest.skip("../shared/objects is not beside this checkout")
    assert len(shared_meshes()) >= 10
