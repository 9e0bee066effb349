"""How wide a resting object is at its centre of mass (geometry/footprint.py)."""

from __future__ import annotations

import numpy as np
import trimesh

from grasptune.console import span_note
from grasptune.evaluation.trials import summarise
from grasptune.geometry.footprint import resting_span, span_at_centre

CAN = (0.102, 0.084, 0.058)
"""A potted meat can's box, metres."""

PAD = 0.018


def rotation(angle: float, axis) -> np.ndarray:
    return trimesh.transformations.rotation_matrix(angle, axis)


def surface(mesh: trimesh.Trimesh, count: int = 20_000) -> np.ndarray:
    return trimesh.sample.sample_surface_even(mesh, count, seed=0)[0]


def test_a_box_is_as_wide_as_its_narrower_side_on_the_table_in_any_heading():
    box = trimesh.creation.box(CAN)
    points, centre = surface(box), np.zeros(3)
    for heading in np.linspace(0.0, np.pi, 7):
        turn = rotation(heading, [0, 0, 1])
        on_face = resting_span(points, centre, turn, PAD)
        upright = resting_span(points, centre, turn @ rotation(np.pi / 2, [1, 0, 0]), PAD)
        on_end = resting_span(points, centre, turn @ rotation(np.pi / 2, [0, 1, 0]), PAD)
        # 1° between the closing axes: within cos(0.5°) of the side's width
        assert 0.0838 < on_face <= 0.0841
        assert 0.0578 < upright <= 0.0581 and 0.0578 < on_end <= 0.0581


def test_a_hammer_is_narrow_at_its_centre_of_mass_though_its_outline_is_wide():
    """A T of a 300 x 30 mm handle and a 30 x 130 mm head lying flat: 130 mm across its
    outline, but between pads at its centre of mass only the 30 mm handle."""
    handle = trimesh.creation.box((0.30, 0.03, 0.03))
    head = trimesh.creation.box((0.03, 0.13, 0.03))
    head.apply_translation((0.165, 0.0, 0.0))
    hammer = trimesh.util.concatenate([handle, head])
    centre = np.array([0.0, 0.0, 0.0])  # within the handle
    span = resting_span(surface(hammer), centre, np.eye(4), PAD)
    assert abs(span - 0.03) < 2e-4


def test_the_span_is_the_smallest_extent_of_the_band_between_the_pads():
    rng = np.random.default_rng(0)
    points = rng.uniform(-1.0, 1.0, size=(20_000, 2)) * (0.05, 0.03)  # a 100 x 60 mm rectangle
    assert abs(span_at_centre(points, (0.0, 0.0), PAD) - 0.06) < 1e-3
    # held 5 mm from a short side: closing along the long axis the band spans 100 mm, along
    # the short axis 60 mm
    assert abs(span_at_centre(points, (0.045, 0.0), PAD) - 0.06) < 1e-3


def test_no_finite_point_has_no_width():
    assert span_at_centre(np.full((3, 2), np.nan), (0.0, 0.0), PAD) == 0.0
    assert span_at_centre(np.zeros((0, 2)), (0.0, 0.0), PAD) == 0.0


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
    # records written before the split (no such key) give no split
    old = [{k: v for k, v in r.items() if k != "wider_than_opening"} for r in records]
    assert "within_opening" not in summarise(old, 0.0)


def test_the_note_names_both_parts_and_is_silent_without_wide_trials():
    records = [record(0, True, True, False), record(1, False, True, True)]
    note = span_note({**summarise(records, 0.0), "ceiling_k": 4})
    assert note.startswith("in 1 of 2 trials the object lay wider")
    assert "0 held, ceiling 1, ranking gap 1; in the other 1: 1 held, ceiling 1" in note
    assert span_note(summarise([record(0, True, True, False)], 0.0)) is None
    assert span_note({"trials": 3}) is None  # a summary from before the split
