import math

import numpy as np
import pytest

from grasptune.constants import GRASPNET_FRICTION_SWEEP, POINTNETGPD_FRICTION_SWEEP
from grasptune.geometry.force_closure import graspnet_score, min_friction, sweep_labels


def force_closed_oracle(c1, c2, n1, n2, mu):
    """Scalar Nguyen test, written without angles: the contact line lies in both friction cones.

    A unit force direction f lies in the cone of friction mu about the inward normal m when
    f . m > 0 and |f x m| <= mu (f . m), i.e. its tangential part is at most mu times its normal
    part.
    """

    def sub(a, b):
        return [x - y for x, y in zip(a, b)]

    def dot(a, b):
        return sum(x * y for x, y in zip(a, b))

    def cross(a, b):
        return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]

    def in_cone(force, inward):
        normal = dot(force, inward)
        tangential = math.sqrt(dot(cross(force, inward), cross(force, inward)))
        return normal > 0 and tangential <= mu * normal * (1 + 1e-9)

    line = sub(c2, c1)
    if dot(line, line) == 0:
        return False
    # Finger 1 pushes along the line towards c2, finger 2 against it.
    return in_cone(line, [-x for x in n1]) and in_cone([-x for x in line], [-x for x in n2])


def test_vectorised_force_closure_matches_scalar_oracle():
    rng = np.random.default_rng(7)
    n = 3000
    contacts = rng.normal(size=(n, 2, 3)) * 0.03
    line = contacts[:, 1] - contacts[:, 0]
    line /= np.linalg.norm(line, axis=1, keepdims=True)
    # Normals near antipodal with random perturbations, some far off.
    normals = np.stack([-line, line], axis=1) + rng.normal(size=(n, 2, 3)) * rng.uniform(
        0, 1.5, size=(n, 1, 1)
    )
    normals /= np.linalg.norm(normals, axis=2, keepdims=True)
    mu = min_friction(contacts, normals)
    for level in (0.2, 0.4, 0.8, 1.2, 2.0):
        expected = [
            force_closed_oracle(*(c.tolist() for c in (contacts[i, 0], contacts[i, 1])),
                                normals[i, 0].tolist(), normals[i, 1].tolist(), level)
            for i in range(n)
        ]  # fmt: skip
        got = mu <= level + 1e-9
        assert np.mean(got == np.array(expected)) > 0.999  # ties within rounding only
    labels = sweep_labels(mu, POINTNETGPD_FRICTION_SWEEP)
    for i in range(0, n, 7):
        ok = [lv for lv in sorted(POINTNETGPD_FRICTION_SWEEP) if mu[i] <= lv + 1e-9]
        assert labels[i] == (ok[0] if ok else -1.0)


def test_antipodal_and_tangent_contacts():
    contacts = np.array([[[0, -0.02, 0], [0, 0.02, 0]]], dtype=float)
    antipodal = np.array([[[0, -1, 0], [0, 1, 0]]], dtype=float)
    assert min_friction(contacts, antipodal)[0] == pytest.approx(0.0, abs=1e-12)
    tilt = np.deg2rad(30)
    tilted = np.array([[[0, -np.cos(tilt), np.sin(tilt)], [0, 1, 0]]])
    assert min_friction(contacts, tilted)[0] == pytest.approx(np.tan(tilt))
    tangent = np.array([[[1.0, 0, 0], [0, 1, 0]]])
    assert np.isinf(min_friction(contacts, tangent)[0])
    inward = np.array([[[0, 1.0, 0], [0, 1, 0]]])  # normal pointing the wrong way
    assert np.isinf(min_friction(contacts, inward)[0])


def test_graspnet_labels_and_score():
    mu = np.array([0.1, 0.2, 0.55, 1.2, 1.5])
    labels = sweep_labels(mu, GRASPNET_FRICTION_SWEEP)
    np.testing.assert_allclose(labels, [0.2, 0.2, 0.6, 1.2, -1])
    score = graspnet_score(labels)
    np.testing.assert_allclose(score, [0.9, 0.9, 0.5, -0.1, -1.0], atol=1e-12)
    # every force-closed grasp ranks above the one that is not, μ = 1.2 included
    assert np.argsort(-score, kind="stable").tolist() == [0, 1, 2, 3, 4]
