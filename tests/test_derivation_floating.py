"""The floating biped's M, h, g, energy, centre of mass and foot sites against Pinocchio (a model
built independently in tests/pinocchio_biped.py from the same bodies), at random states."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from hybridwalk.derivation.floating import floating_functions
from hybridwalk.model.biped import SITE_NAMES, frames, planar_biped, site_index, world_point

from pinocchio_biped import pinocchio_biped, pinocchio_sites


@pytest.fixture(scope="module")
def biped(coman):
    return planar_biped(coman)


@pytest.fixture(scope="module")
def functions(biped):
    return floating_functions(biped)


def _states(n, seed=1):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield rng.uniform(-1, 1, 9), rng.uniform(-3, 3, 9)


def test_derivation_is_fast_and_cached(biped, functions):
    assert functions.derivation_seconds + functions.translation_seconds < 10.0
    assert floating_functions(biped) is functions


def test_mass_matrix_bias_gravity_equal_pinocchio(biped, functions):
    model, data, perm, _ = pinocchio_biped(biped)
    for q, dq in _states(10):
        qp, vp = q[perm], dq[perm]
        M, h, g = (np.array(a) for a in functions.dynamics(q, dq))
        Mp = pin.crba(model, data, qp)
        Mp = np.triu(Mp) + np.triu(Mp, 1).T
        np.testing.assert_allclose(M[np.ix_(perm, perm)], Mp, atol=1e-9, rtol=0)
        np.testing.assert_allclose(h.ravel()[perm], pin.rnea(model, data, qp, vp, np.zeros(9)), atol=1e-9, rtol=0)
        np.testing.assert_allclose(g.ravel()[perm], pin.computeGeneralizedGravity(model, data, qp), atol=1e-9, rtol=0)
        T, V, com = (np.array(a) for a in functions.energy(q, dq))
        assert T.item() == pytest.approx(pin.computeKineticEnergy(model, data, qp, vp), abs=1e-9)
        # pinocchio's potential energy is -m g . c; ours is m g z
        assert V.item() == pytest.approx(pin.computePotentialEnergy(model, data, qp), abs=1e-9)
        c = pin.centerOfMass(model, data, qp)
        np.testing.assert_allclose(com.ravel(), [c[0], c[2]], atol=1e-12)


def test_sites_and_their_jacobians_equal_pinocchio(biped, functions):
    model, data, perm, frame_ids = pinocchio_biped(biped)
    for q, dq in _states(10, seed=2):
        s, J, b = (np.array(a) for a in functions.sites(q, dq))
        sp_, Jp, bp = pinocchio_sites(model, data, frame_ids, q[perm], dq[perm])
        # the foot angle is a sum of coordinates, pinocchio's is wrapped to (-pi, pi]
        for side in ("left", "right"):
            k = site_index(side, "foot_angle")
            assert np.isclose(np.cos(s[k, 0] - sp_[k]), 1.0, atol=1e-12)
            sp_[k] = s[k, 0]
        np.testing.assert_allclose(s.ravel(), sp_, atol=1e-12)
        np.testing.assert_allclose(J[:, perm], Jp, atol=1e-9, rtol=0)
        np.testing.assert_allclose(b.ravel(), bp, atol=1e-9, rtol=0)


def test_sites_are_the_forward_kinematics(biped, functions):
    q = np.random.default_rng(4).uniform(-1, 1, 9)
    s = np.array(functions.sites(q, np.zeros(9))[0]).ravel()
    f = frames(biped, q)
    for side in ("left", "right"):
        foot = f[biped.foot_body(side)]
        heel, toe = (world_point(foot, p) for p in biped.foot.contact_points)
        expect = (*foot, *heel, *toe)
        got = [s[site_index(side, n)] for n in SITE_NAMES]
        np.testing.assert_allclose(got, expect, atol=1e-14)
