import numpy as np
import pytest
import trimesh

from grasptune.errors import GrasptuneError
from grasptune.io.mesh import load_object


def test_box_loads_in_metres_off_centre(box_file):
    obj = load_object(box_file)
    np.testing.assert_allclose(sorted(obj.extents), [0.04, 0.06, 0.10], atol=1e-9)
    np.testing.assert_allclose(obj.mesh.bounds.mean(axis=0), [0.3, -0.2, 0.05], atol=1e-9)
    assert obj.unit_scale == 1.0 and obj.watertight and obj.mesh.volume > 0
    assert len(obj.sha256) == 64


def test_millimetre_mesh_is_detected_and_rescaled(tmp_path):
    box = trimesh.creation.box(extents=(40.0, 60.0, 100.0))  # millimetres
    box.export(tmp_path / "mm.stl")
    obj = load_object(tmp_path / "mm.stl")
    assert obj.unit_scale == 0.001
    np.testing.assert_allclose(sorted(obj.extents), [0.04, 0.06, 0.10])
    assert any("millimetres" in note for note in obj.notes)


def box_with_stray(path, extents, stray_size, offset):
    """A box of ``extents`` plus a small cube of ``stray_size`` at ``offset`` x, written to path."""
    body = trimesh.creation.box(extents=extents)
    stray = trimesh.creation.box(extents=(stray_size,) * 3)
    stray.apply_translation((offset, 0, 0))
    trimesh.util.concatenate([body, stray]).export(path)
    return path


def test_components_keep_main_body_and_say_so(tmp_path):
    obj = load_object(box_with_stray(tmp_path / "two.ply", (0.05, 0.05, 0.05), 0.002, 0.2))
    assert len(obj.mesh.faces) == 12
    assert any("main body" in note for note in obj.notes)
    # a part that overlaps the main body, or touches it, is joined to it
    obj = load_object(box_with_stray(tmp_path / "knob.ply", (0.05, 0.05, 0.05), 0.02, 0.03))
    assert obj.watertight and any("joined 2 touching parts" in n for n in obj.notes)
    assert obj.mesh.volume == pytest.approx(0.05**3 + 0.02**2 * 0.015, rel=0.01)
    assert obj.extents[0] == pytest.approx(0.065, rel=0.01)


def test_an_assembly_of_parts_a_hair_apart_is_one_body(tmp_path):
    """As pybullet's random_urdfs: primitives whose faces meet with a seam of 0.01 % of the
    object's size between them."""
    base = trimesh.creation.box((0.06, 0.04, 0.02))
    post = trimesh.creation.cylinder(radius=0.01, height=0.05, sections=32)
    post.apply_translation((0.0, 0.0, 0.01 + 0.025 + 1e-5))
    cap = trimesh.creation.box((0.03, 0.03, 0.01))
    cap.apply_translation((0.0, 0.0, 0.01 + 0.05 + 0.005 + 2e-5))
    trimesh.util.concatenate([base, post, cap]).export(tmp_path / "assembly.obj")
    obj = load_object(tmp_path / "assembly.obj")
    assert obj.watertight and len(obj.mesh.split(only_watertight=False)) == 1
    assert any("joined 3 touching parts into one body" in n for n in obj.notes)
    parts = base.volume + post.volume + cap.volume
    assert parts < obj.mesh.volume < 1.01 * parts  # grown by 0.06 % of the diagonal
    np.testing.assert_allclose(obj.extents, [0.06, 0.04, 0.08], rtol=0.01)


def test_a_mesh_in_centimetres_is_read_with_units_cm(tmp_path):
    trimesh.creation.box(extents=(5.0, 6.0, 8.0)).export(tmp_path / "cm.stl")
    guessed = load_object(tmp_path / "cm.stl")  # 11 units across: taken for millimetres
    assert guessed.unit_scale == 0.001 and any("--units cm" in n for n in guessed.notes)
    obj = load_object(tmp_path / "cm.stl", units="cm")
    assert obj.unit_scale == 0.01 and not obj.notes
    np.testing.assert_allclose(sorted(obj.extents), [0.05, 0.06, 0.08])


def test_several_objects_in_one_file_are_refused(tmp_path):
    can = trimesh.creation.cylinder(radius=0.03, height=0.1, sections=32)
    other = can.copy()
    other.apply_translation((0.1, 0, 0))
    trimesh.util.concatenate([can, other]).export(tmp_path / "two_cans.obj")
    with pytest.raises(GrasptuneError, match=r"2 separate bodies: 50% of its surface"):
        load_object(tmp_path / "two_cans.obj")


def test_inward_normals_are_turned_outward(tmp_path):
    box = trimesh.creation.box(extents=(0.05, 0.05, 0.05))
    box.invert()
    box.export(tmp_path / "inside_out.off")
    obj = load_object(tmp_path / "inside_out.off")
    assert obj.mesh.volume > 0
    assert any("outward" in note for note in obj.notes)


def test_small_hole_is_closed_and_open_mesh_still_loads(tmp_path):
    box = trimesh.creation.box(extents=(0.05, 0.05, 0.05))
    holed = trimesh.Trimesh(box.vertices, box.faces[1:], process=False)  # one triangle missing
    holed.export(tmp_path / "holed.obj")
    obj = load_object(tmp_path / "holed.obj")
    assert obj.watertight and any("holes" in note for note in obj.notes)
    cylinder = trimesh.creation.cylinder(radius=0.02, height=0.05, sections=32)
    top = cylinder.face_normals[:, 2] > 0.99
    trimesh.Trimesh(cylinder.vertices, cylinder.faces[~top]).export(tmp_path / "cup.obj")
    cup = load_object(tmp_path / "cup.obj")
    assert not cup.watertight and any("not closed" in note for note in cup.notes)


def test_missing_material_is_ignored(tmp_path):
    box = trimesh.creation.box(extents=(0.05, 0.05, 0.05))
    text = box.export(file_type="obj")
    (tmp_path / "mat.obj").write_text("mtllib nowhere.mtl\nusemtl ghost\n" + text)
    assert load_object(tmp_path / "mat.obj").watertight


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("", "is empty"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\n", "no triangles"),
        ("v 0 0 0\nv nan 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 3 4\nf 1 2 4\nf 2 3 4\n", "NaN"),
        ("v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0.1 0.1 0\nf 1 2 3\nf 2 4 3\n", "zero volume"),
    ],
)
def test_bad_meshes_give_clear_errors(tmp_path, content, message):
    path = tmp_path / "bad.obj"
    path.write_text(content)
    with pytest.raises(GrasptuneError, match=message):
        load_object(path)


def test_missing_and_unsupported_files(tmp_path):
    with pytest.raises(GrasptuneError, match="not found"):
        load_object(tmp_path / "nothing.obj")
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(GrasptuneError, match="unsupported mesh format"):
        load_object(tmp_path / "notes.txt")
    (tmp_path / "garbage.stl").write_bytes(b"\x00\xff" * 50)
    with pytest.raises(GrasptuneError):
        load_object(tmp_path / "garbage.stl")


def test_broken_face_indices_and_oversized_objects(tmp_path):
    (tmp_path / "broken.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n")
    with pytest.raises(GrasptuneError):
        load_object(tmp_path / "broken.obj")
    ply = tmp_path / "broken.ply"
    ply.write_text(
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
        "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
        "0 0 0\n0.1 0 0\n0 0.1 0\n3 0 1 7\n"
    )
    with pytest.raises(GrasptuneError, match=r"broken|no triangles|cannot read"):
        load_object(ply)
    box = trimesh.creation.box(extents=(40.0, 60.0, 100.0))  # millimetres
    box.export(tmp_path / "mm.stl")
    with pytest.raises(GrasptuneError, match="too large for a hand-held object"):
        load_object(tmp_path / "mm.stl", units="m")
    trimesh.creation.box(extents=(2.0, 2.0, 2.0)).export(tmp_path / "room.stl")  # metres
    with pytest.raises(GrasptuneError, match=r"3\.46 units across, read as millimetres.*3\.46 mm"):
        load_object(tmp_path / "room.stl")


def test_units_are_judged_on_the_main_body(tmp_path):
    """A scan in metres with a far-away speck is not mistaken for millimetres."""
    obj = load_object(box_with_stray(tmp_path / "speck.obj", (0.05, 0.06, 0.07), 0.001, 5.0))
    assert obj.unit_scale == 1.0
    np.testing.assert_allclose(sorted(obj.extents), [0.05, 0.06, 0.07])
