"""The narrowest horizontal span of a resting object (geometry/footprint.py)."""

from __future__ import annotations

import numpy as np
import trimesh

from grasptune.evaluation.trials import summarise
from grasptune.geometry.footprint import narrowest_horizontal_span, narrowest_width

CAN = (0.102, 0.084, 0.058)
"""A potted meat can's box, metres."""


def rotation(angle: float, axis) -> np.ndarray:
    return trimesh.transformations.rotation_matrix(angle, axis)


def test_a_box_is_as_wide_as_its_narrower_side_on_the_table_in_any_heading():
    box = trimesh.creation.box(CAN)
    for heading in np.linspace(0.0, np.pi, 7):
        turn = rotation(heading, [0, 0, 1])
        assert np.isclose(narrowest_horizontal_span(box.vertices, turn), 0.084)  # on its face
        upright = turn @ rotation(np.pi / 2, [1, 0, 0])  # the 0.084 side vertical
        assert np.isclose(narrowest_horizontal_span(box.vertices, upright), 0.058)
        on_end = turn @ rotation(np.pi / 2, [0, 1, 0])  # the 0.102 side vertical
        assert np.isclose(narrowest_horizontal_span(box.vertices, on_end), 0.058)


def test_a_cylinder_lying_down_spans_its_diameter_and_standing_its_diameter_too():
    cylinder = trimesh.creation.cylinder(radius=0.03, height=0.2, sections=128)
    standing = narrowest_horizontal_span(cylinder.vertices, np.eye(4))
    lying = narrowest_horizontal_span(cylinder.vertices, rotation(np.pi / 2, [1, 0, 0]))
    assert abs(standing - 0.06) < 2e-5 and abs(lying - 0.06) < 1e-9


def test_the_width_is_the_smallest_extent_over_all_directions():
    rng = np.random.default_rng(0)
    for _ in range(5):
        points = rng.normal(size=(40, 2)) * rng.uniform(0.01, 0.1, size=2)
        angles = np.linspace(0.0, np.pi, 20_001)
        directions = np.stack([np.cos(angles), np.sin(angles)], axis=1)
        extents = points @ directions.T
        brute = (extents.max(axis=0) - extents.min(axis=0)).min()
        assert narrowest_width(points) <= brute + 1e-12
        assert narrowest_width(points) > brute - 1e-4 * brute  # the sampled angles miss it


def test_too_few_collinear_or_damaged_points_have_no_width():
    assert narrowest_width(np.zeros((2, 2))) == 0.0
    assert narrowest_width(np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]])) == 0.0
    assert narrowest_width(np.array([[0.0, 0.0], [1.0, 0.0], [np.nan, 1.0]])) == 0.0


def record(trial: int, success: bool, any_success: bool, wide: bool) -> dict:
    return {
        "trial": trial,
        "success": success,
        "any_success": any_success,
        "reason": "held" if success else "dropped",
        "wider_than_opening": wide,
    }


def test_the_summary_splits_success_ceiling_and_gap_by_how_wide_the_object_lay():
    records = [
        record(0, True, True, False),
        record(1, False, True, False),
        record(2, False, True, True),
        record(3, False, False, True),
        record(4, False, True, True),
        record(5, True, True, True),
    ]
    summary = summarise(records, 0.0)
    wide, rest = summary["wider_than_opening"], summary["within_opening"]
    assert wide == {"trials": 4, "successes": 1, "ceiling_trials": 3, "ranking_gap": 2}
    assert rest == {"trials": 2, "successes": 1, "ceiling_trials": 2, "ranking_gap": 1}
    for key in ("trials", "successes", "ceiling_trials", "ranking_gap"):
        assert wide[key] + rest[key] == summary[key]
    # records from before the split (no such key) give no split
    assert "wider_than_opening" not in summarise([{**r} for r in records[:0]], 0.0)
    old = [{k: v for k, v in r.items() if k != "wider_than_opening"} for r in records]
    assert "within_opening" not in summarise(old, 0.0)
