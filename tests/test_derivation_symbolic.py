"""Symbolic mechanics against independent computations: finite differences, matrix identities,
the mirror relation, and closed forms on the small models."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from hybridwalk.model import load_model
from hybridwalk.derivation.symbolic import derive, gravity_torque

from conftest import COMAN_MODES, box_sample


def _lambdify(d, expr, with_dq=False):
    args = [d.q, d.dq] if with_dq else [d.q]
    f = sp.lambdify(args, expr, "numpy")
    return lambda *a: np.asarray(f(*a), dtype=float)


@pytest.mark.parametrize("mode", COMAN_MODES)
def test_tau_g_is_minus_gradient_of_potential(coman_derivations, rng, mode):
    d = coman_derivations[mode]
    U = _lambdify(d, d.potential)
    tau = _lambdify(d, d.tau_g)
    h = 1e-6
    for q in box_sample(d.mode, rng, 5):
        fd = np.array([(U(q + h * e) - U(q - h * e)) / (2 * h) for e in np.eye(d.n)])
        np.testing.assert_allclose(tau(q).ravel(), -fd, atol=1e-6)


@pytest.mark.parametrize("mode", COMAN_MODES)
def test_dtau_g_dq_symmetric_and_finite_difference_of_tau_g(coman_derivations, rng, mode):
    d = coman_derivations[mode]
    tau = _lambdify(d, d.tau_g)
    H = _lambdify(d, d.dtau_g_dq)
    h = 1e-6
    for q in box_sample(d.mode, rng, 5):
        Hq = H(q)
        np.testing.assert_allclose(Hq, Hq.T, atol=1e-12)
        fd = np.column_stack([(tau(q + h * e) - tau(q - h * e)).ravel() / (2 * h) for e in np.eye(d.n)])
        np.testing.assert_allclose(Hq, fd, atol=1e-6)


@pytest.mark.parametrize("mode", COMAN_MODES)
def test_mass_matrix_symmetric_positive_definite(coman_derivations, rng, mode):
    d = coman_derivations[mode]
    M = _lambdify(d, d.mass_matrix)
    for q in rng.uniform(-np.pi, np.pi, size=(20, d.n)):
        Mq = M(q)
        np.testing.assert_allclose(Mq, Mq.T, atol=1e-14)
        assert np.linalg.eigvalsh(Mq).min() > 0


@pytest.mark.parametrize("mode", COMAN_MODES)
def test_mass_matrix_from_kinetic_energy(coman_derivations, rng, mode):
    """q'^T M q' / 2 equals the kinetic energy of the links computed from finite-difference COM
    velocities and link angular rates (an independent route to M)."""
    d = coman_derivations[mode]
    M = _lambdify(d, d.mass_matrix)
    links = d.mode.links
    n = d.n

    def com_points(q):
        # independent forward kinematics in plain numpy
        phi = np.cumsum(q) + np.array([lk.axis for lk in links])
        p = np.zeros(2)
        out = []
        for lk, a in zip(links, phi):
            ea, ec = np.array([np.sin(a), np.cos(a)]), np.array([np.cos(a), -np.sin(a)])
            out.append(p + lk.com_along * ea + lk.com_across * ec)
            p = p + lk.length * ea
        return np.array(out)

    q, dq = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)
    h = 1e-6
    v = (com_points(q + h * dq) - com_points(q - h * dq)) / (2 * h)
    omega = np.cumsum(dq)
    T = 0.5 * sum(lk.mass * vi @ vi + lk.inertia * w ** 2 for lk, vi, w in zip(links, v, omega))
    assert 0.5 * dq @ M(q) @ dq == pytest.approx(T, rel=1e-8)


@pytest.mark.slow
@pytest.mark.parametrize("mode", COMAN_MODES)
def test_mdot_minus_2c_is_skew(coman_derivations, rng, mode):
    d = coman_derivations[mode]
    M = _lambdify(d, d.mass_matrix)
    C = _lambdify(d, d.coriolis, with_dq=True)
    h = 1e-6
    for _ in range(5):
        q, dq = rng.uniform(-1, 1, d.n), rng.uniform(-2, 2, d.n)
        Mdot = (M(q + h * dq) - M(q - h * dq)) / (2 * h)
        Nmat = Mdot - 2 * C(q, dq)
        np.testing.assert_allclose(Nmat, -Nmat.T, atol=1e-7)


def test_pendulum_closed_form():
    d = derive(load_model("pendulum1"), mode="ss")
    for q in (-2.0, 0.3, 1.0):
        assert gravity_torque(d, [q])[0] == pytest.approx(1.0 * 9.81 * 0.5 * np.sin(q), rel=1e-15)
    M = float(d.mass_matrix[0, 0])
    assert M == pytest.approx(0.02 + 1.0 * 0.5 ** 2)


def test_chain2_hessian_closed_form(rng):
    d = derive(load_model("chain2"), mode="ss")
    H = _lambdify(d, d.dtau_g_dq)
    g, A1, A2 = 9.81, 3.0, 1.0
    for q1, q2 in rng.uniform(-np.pi, np.pi, size=(10, 2)):
        cs = np.cos(q1 + q2)
        expected = g * np.array([[A1 * np.cos(q1) + A2 * cs, A2 * cs], [A2 * cs, A2 * cs]])
        np.testing.assert_allclose(H(np.array([q1, q2])), expected, atol=1e-12)


def test_lss_is_not_derived_again(coman_derivations):
    lss, rss = coman_derivations["lss"], coman_derivations["rss"]
    assert lss.mirrored_from == "rss"
    assert lss.tau_g is rss.tau_g and lss.mass_matrix is rss.mass_matrix


def test_mirror_relation_in_physical_coordinates(coman, coman_derivations, rng):
    """tau_phys_L(q) = W^T tau_phys_R(W q) with W = E_R E_L^T the left/right exchange of the
    physical joints; tau_phys = E tau_mode(E^T q) (E a signed permutation)."""
    E_R, E_L = coman.embedding("rss"), coman.embedding("lss")
    W = E_R @ E_L.T
    assert not np.allclose(W, np.eye(6))  # a real exchange of the legs
    names = coman.physical_joints
    for i, j in zip(*np.nonzero(W)):
        assert names[i][2:] == names[j][2:] and names[i][0] != names[j][0]
    tau_R = _lambdify(coman_derivations["rss"], coman_derivations["rss"].tau_g)
    tau_L = _lambdify(coman_derivations["lss"], coman_derivations["lss"].tau_g)
    for qp in rng.uniform(-1, 1, size=(10, 6)):
        left = E_L @ tau_L(E_L.T @ qp).ravel()
        right = W.T @ (E_R @ tau_R(E_R.T @ (W @ qp)).ravel())
        np.testing.assert_allclose(left, right, atol=1e-12)


def test_coman_total_mass_and_standing_gravity(coman_derivations):
    """The SS chain carries everything but the support foot (17.65 - 0.666 kg); standing upright
    the support-ankle torque balances the small forward COM offset."""
    d = coman_derivations["rss"]
    assert sum(lk.mass for lk in d.mode.links) == pytest.approx(17.65 - 0.666467, abs=1e-4)
    com = np.asarray(sp.lambdify([d.q], d.com)(np.zeros(6)), dtype=float).ravel()
    total = sum(lk.mass for lk in d.mode.links)
    tau0 = gravity_torque(d, np.zeros(6))[0]
    assert tau0 == pytest.approx(9.81 * total * com[0], rel=1e-12)
