"""A one-object URDF is an object input: its mesh scaled and placed in the link frame, its mass
stored with the dataset; bad URDFs are one clear error."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from grasptune.errors import GrasptuneError
from grasptune.io.mesh import load_object

URDF = """<robot name="blob">
  <link name="body">
    <inertial><mass value="{mass}"/></inertial>
    <visual>
      <geometry><mesh filename="visual.obj" scale="1 1 1"/></geometry>
    </visual>
    <collision>
      <origin xyz="{xyz}" rpy="{rpy}"/>
      <geometry><mesh filename="{mesh}" scale="{scale}"/></geometry>
    </collision>
  </link>
</robot>
"""


def write_urdf(
    folder, mass="0.3", xyz="0 0 0", rpy="0 0 0", mesh="body.obj", scale="0.001 0.001 0.001"
):
    # A 50 x 60 x 80 mm box in millimetres, as asset libraries often ship them.
    trimesh.creation.box((50.0, 60.0, 80.0)).export(folder / "body.obj")
    trimesh.creation.box((1.0, 1.0, 1.0)).export(folder / "visual.obj")
    path = folder / "blob.urdf"
    path.write_text(URDF.format(mass=mass, xyz=xyz, rpy=rpy, mesh=mesh, scale=scale))
    return path


def test_a_urdf_gives_its_scaled_collision_mesh_and_mass(tmp_path):
    obj = load_object(write_urdf(tmp_path))
    np.testing.assert_allclose(sorted(obj.mesh.extents), [0.05, 0.06, 0.08], rtol=1e-9)
    assert obj.mass == pytest.approx(0.3) and obj.name == "blob" and obj.unit_scale == 1.0


def test_the_geometry_origin_places_the_mesh(tmp_path):
    obj = load_object(write_urdf(tmp_path, xyz="0.1 0 0", rpy="0 0 1.5707963267948966"))
    lo, hi = obj.mesh.bounds
    np.testing.assert_allclose((lo + hi) / 2, [0.1, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(hi - lo, [0.06, 0.05, 0.08], atol=1e-9)  # turned 90° about z


def test_generate_stores_the_urdf_mass(tmp_path):
    from grasptune.io.dataset import object_mass
    from grasptune.pipeline import GenerateConfig, generate

    urdf = write_urdf(tmp_path)
    config = GenerateConfig(num_grasps=30, num_directions=256, num_rolls=8)
    generate(urdf, tmp_path / "a.h5", config)
    assert object_mass(tmp_path / "a.h5") == pytest.approx(0.3)
    from dataclasses import replace

    generate(urdf, tmp_path / "b.h5", replace(config, mass=0.5))  # --mass wins
    assert object_mass(tmp_path / "b.h5") == pytest.approx(0.5)


@pytest.mark.parametrize(
    "change, words",
    [
        ({"mass": "-1"}, "mass must be a positive"),
        ({"mesh": "missing.obj"}, "does not exist"),
        ({"mesh": "package://robot/meshes/x.obj"}, "package URI"),
        ({"scale": "1 1"}, "scale must be 3 numbers"),
        ({"rpy": "0 zero 0"}, "rpy must be 3 numbers"),
    ],
)
def test_bad_urdfs_are_one_clear_error(tmp_path, change, words):
    with pytest.raises(GrasptuneError, match=words):
        load_object(write_urdf(tmp_path, **change))


def test_not_a_urdf_and_several_bodies_are_refused(tmp_path):
    path = tmp_path / "x.urdf"
    path.write_text("<robot><link name='a'>")
    with pytest.raises(GrasptuneError, match=r"cannot read .* as a URDF"):
        load_object(path)
    path.write_text("<sdf/>")
    with pytest.raises(GrasptuneError, match="not a URDF"):
        load_object(path)
    trimesh.creation.box((0.05, 0.05, 0.05)).export(tmp_path / "b.obj")
    link = "<link name='{}'><visual><geometry><mesh filename='b.obj'/></geometry></visual></link>"
    path.write_text(f"<robot>{link.format('a')}{link.format('b')}</robot>")
    with pytest.raises(GrasptuneError, match="2 links with meshes"):
        load_object(path)
    path.write_text("<robot><link name='a'/></robot>")
    with pytest.raises(GrasptuneError, match="no link with a mesh"):
        load_object(path)
    # A collision shape of a mesh and a box: reading the mesh alone would lose the box.
    part = "<collision><geometry>{}</geometry></collision>"
    shapes = part.format("<mesh filename='b.obj'/>") + part.format("<box size='0.1 0.1 0.1'/>")
    path.write_text(f"<robot><link name='a'>{shapes}</link></robot>")
    with pytest.raises(GrasptuneError, match=r"has 2 geometries.*join them into one mesh"):
        load_object(path)


def test_a_folder_of_urdfs_is_a_batch_of_them(tmp_path):
    """A folder holding URDFs next to their meshes (pybullet's random_urdfs layout) is the
    URDFs, not every mesh file in it."""
    from grasptune.batch.objects import batch_objects

    write_urdf(tmp_path)
    found = batch_objects([tmp_path])
    assert [(o.name, o.path.suffix) for o in found] == [("blob", ".urdf")]


def test_a_folder_of_object_folders_is_a_batch_of_their_urdfs(tmp_path):
    """pybullet's random_urdfs/NNN/NNN.urdf: one subfolder per object, each holding a URDF and
    its mesh; the objects come in folder-name order."""
    from grasptune.batch.objects import batch_objects

    for number in ("002", "001"):
        (tmp_path / number).mkdir()
        write_urdf(tmp_path / number).rename(tmp_path / number / f"{number}.urdf")
    (tmp_path / "empty").mkdir()
    found = batch_objects([tmp_path])
    assert [(o.name, o.path.suffix) for o in found] == [("001", ".urdf"), ("002", ".urdf")]
    assert [o.name for o in batch_objects([tmp_path / "001"])] == ["001"]
    with pytest.raises(GrasptuneError, match="nor do its subfolders"):
        batch_objects([tmp_path / "empty"])


def test_a_batch_of_a_urdf_ships_its_mesh_and_keeps_its_mass(tmp_path):
    import grasptune
    from grasptune.batch.objects import batch_objects
    from grasptune.batch.runner import BatchConfig, run_batch
    from grasptune.pipeline import GenerateConfig

    folder = tmp_path / "objects"
    folder.mkdir()
    write_urdf(folder)
    config = BatchConfig(GenerateConfig(num_grasps=30, num_directions=256, num_rolls=8), None)
    result = run_batch(batch_objects([folder]), tmp_path / "out", config)
    assert result.ran == ["blob"] and not result.failed, result.entries
    assert grasptune.load_dataset(tmp_path / "out" / "blob.h5").mass == pytest.approx(0.3)
    entry = result.entries["blob"]
    assert entry["mass"] == pytest.approx(0.3) and entry["given_mass"] is None  # the URDF's
    # Editing the mesh the URDF names makes the object run again.
    trimesh.creation.box((40.0, 60.0, 80.0)).export(folder / "body.obj")
    assert run_batch(batch_objects([folder]), tmp_path / "out", config).ran == ["blob"]
