"""The analytic truth of benchmarks/contacts.py, the yardstick of the force-closure labels: the
nearest face of the exact primitives and the contact normal of a pad's rim on an edge. No
benchmark runs here."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture(scope="module")
def contacts():
    sys.path.insert(0, str(BENCHMARKS))  # contacts.py imports record.py beside it
    try:
        spec = importlib.util.spec_from_file_location(
            "benchmarks_contacts", BENCHMARKS / "contacts.py"
        )
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(BENCHMARKS))
    return module


def test_a_point_inside_an_edge_gets_the_face_it_is_nearer_to(contacts):
    """The box is 60 x 40 x 80 mm: a point 0.14 mm inside the x face and 0.10 mm inside the y
    face is nearer to the y face, although |x| / 30 mm exceeds |y| / 20 mm."""
    point = np.array([[-0.03 + 0.00014, 0.02 - 0.00010, 0.016]])
    np.testing.assert_array_equal(contacts.analytic_normals("box", point), [[0.0, 1.0, 0.0]])
    # The cylinder (radius 30 mm, half-height 45 mm): 0.10 mm inside the side, 0.12 mm below the
    # cap, although |z| / 45 mm exceeds r / 30 mm.
    point = np.array([[0.03 - 0.0001, 0.0, 0.045 - 0.00012]])
    np.testing.assert_allclose(contacts.analytic_normals("cylinder", point), [[1.0, 0.0, 0.0]])
    point = np.array([[0.03 - 0.0002, 0.0, 0.045 - 0.0001]])
    np.testing.assert_allclose(contacts.analytic_normals("cylinder", point), [[0.0, 0.0, 1.0]])


def test_a_rim_across_an_edge_presses_perpendicular_to_both(contacts):
    """A rim along (1, -1, 0)/sqrt(2) on the box's edge between its +x and +y faces: the two
    faces lean opposite ways along the rim, so the normal is the combination of +x and +y
    perpendicular to the rim, at a point nearer the y face (where the old rule took the x face
    for the nearest and missed the edge) and at one nearer the x face."""
    for point in ([0.03 - 0.00014, 0.02 - 0.00010, 0.0], [0.03 - 0.00010, 0.02 - 0.00014, 0.0]):
        rim = np.array([[1.0, -1.0, 0.0]]) / np.sqrt(2.0)
        normal = contacts.rim_truth_normals("box", np.array([point]), rim)[0]
        np.testing.assert_allclose(normal, [1 / np.sqrt(2.0), 1 / np.sqrt(2.0), 0.0], atol=1e-12)
    # A rim whose direction both faces lean the same way along: the nearest face's normal.
    rim = np.array([[0.0, 0.0, 1.0]])
    point = np.array([[0.03 - 0.00014, 0.02 - 0.00010, 0.0]])
    np.testing.assert_allclose(contacts.rim_truth_normals("box", point, rim), [[0.0, 1.0, 0.0]])
