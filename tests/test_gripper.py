import math

import numpy as np
import pytest

from grasptune.errors import GrasptuneError
from grasptune.gripper import builtin_gripper_names, load_gripper, spec_from_dict


def test_builtin_grippers_load_with_plausible_dimensions():
    assert {"franka", "robotiq_2f85"} <= set(builtin_gripper_names())
    franka = load_gripper("franka")
    robotiq = load_gripper("robotiq_2f85")
    assert franka.max_opening == pytest.approx(0.080)
    assert robotiq.max_opening == pytest.approx(0.085)
    for spec in (franka, robotiq):
        assert spec.force_limit == 25.0
        assert 0.005 < spec.pad_length <= spec.finger_length < 0.1


def test_boxes_follow_the_grasp_frame(box_gripper):
    boxes = box_gripper.boxes()
    lo, hi = boxes.closing_region
    np.testing.assert_allclose(lo, [-0.01, -0.04, -0.01])
    np.testing.assert_allclose(hi, [0.01, 0.04, 0.01])
    palm, left, right = boxes.collision
    # Fingers end at the pad tips, start at the palm face; palm lies behind them.
    assert left[1, 0] == pytest.approx(0.01) and left[0, 0] == pytest.approx(0.01 - 0.05)
    assert left[1, 1] == pytest.approx(-0.04) and right[0, 1] == pytest.approx(0.04)
    assert palm[1, 0] == pytest.approx(left[0, 0])
    assert palm[1, 0] - palm[0, 0] == pytest.approx(0.03)


def test_user_yaml_path(tmp_path, box_gripper):
    import yaml

    path = tmp_path / "mine.yaml"
    path.write_text(yaml.safe_dump({**box_gripper.to_dict(), "name": "mine"}))
    assert load_gripper(path).name == "mine"


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"max_opening": -0.01}, "max_opening must be a positive"),
        ({"pad_width": math.nan}, "pad_width must be a positive"),
        ({"max_opening": 80.0}, "millimetres"),
        ({"pad_length": 0.2}, "exceeds finger_length"),
        ({"palm_depth": "deep"}, "must be a number"),
        ({"colour": "red"}, "unknown field"),
    ],
)
def test_invalid_specs_are_refused(box_gripper, change, message):
    data = {**box_gripper.to_dict(), **change}
    with pytest.raises(GrasptuneError, match=message):
        spec_from_dict(data, "test.yaml")


def test_a_spec_file_without_a_name_is_named_by_its_file(box_gripper, tmp_path):
    import yaml

    data = box_gripper.to_dict()
    del data["name"]
    path = tmp_path / "my_hand.yaml"
    path.write_text(yaml.safe_dump(data))
    assert load_gripper(path).name == "my_hand"


def test_missing_field_and_unknown_name():
    with pytest.raises(GrasptuneError, match="missing field"):
        spec_from_dict({"name": "x"}, "x.yaml")
    with pytest.raises(GrasptuneError, match="built-in grippers: franka"):
        load_gripper("nonexistent_hand")
    with pytest.raises(GrasptuneError, match="not found"):
        load_gripper("/no/such/file.yaml")


def test_broken_yaml_and_bad_names_are_one_line(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("name: [unclosed\nmax_opening: 0.08\n")
    with pytest.raises(GrasptuneError) as err:
        load_gripper(path)
    assert "not valid YAML at line" in str(err.value) and "\n" not in str(err.value)
    with pytest.raises(GrasptuneError, match="name must be a non-empty text"):
        spec_from_dict({**load_gripper("franka").to_dict(), "name": 5}, "x.yaml")
