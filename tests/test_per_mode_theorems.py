"""T_S, T_D, R, gamma, gamma_0 on hand-computed cases; the exact Schur form against sym(R);
the equilibrium residual of (17)/(29); recovering K1 from Table II."""

from __future__ import annotations

import numpy as np
import pytest

from hybridwalk.model import load_model, model_from_dict
from hybridwalk.per_mode.theorems import (dissipation_matrix, gamma_exact, gamma_paper, stiffness_matrix,
                                  theorem_margins, uniform_K1_for_lambda)


def _one_joint_two_drives():
    link = {"name": "rod", "joint": "j", "length": 1.0, "mass": 1.0, "com_along": 0.5, "inertia": 0.02,
            "limits": [-1.0, 1.0], "N": 0.4}
    drive = {"joint": "j", "J": 0.1, "D": 20.0}
    data = {"format": "hybridwalk-model", "format_version": 1, "name": "twodrive", "gravity": 9.81,
            "modes": {"ds": {"links": [link], "drives": [
                drive | {"name": "a", "P": 300.0, "V": 5.0}, drive | {"name": "b", "P": 500.0, "V": 7.0}]}}}
    return model_from_dict(data).mode("ds")


def test_one_joint_by_hand():
    mode = load_model("pendulum1").mode("ss")  # P = 400, V = 6, D = 25, N = 0.2
    T = stiffness_matrix(mode, np.array([10.0]))
    np.testing.assert_array_equal(T, [[400.0, -400.0], [-400.0, 460.0]])
    R = dissipation_matrix(mode, np.array([2.0]), np.array([3.0]))
    np.testing.assert_array_equal(R, [[0.2, 0.0], [18.0, 37.0]])
    assert gamma_paper(mode, np.array([2.0]), np.array([3.0]))[0] == pytest.approx(0.2 * 37.0 - 18.0 ** 2 / 4)
    assert gamma_exact(mode, np.array([2.0]), np.array([3.0]))[0, 0] == pytest.approx(0.2 - 18.0 ** 2 / (4 * 37.0))


def test_one_joint_two_drives_by_hand():
    mode = _one_joint_two_drives()
    T = stiffness_matrix(mode, np.array([10.0, 20.0]))
    np.testing.assert_array_equal(T, [[800.0, -300.0, -500.0], [-300.0, 350.0, 0.0], [-500.0, 0.0, 640.0]])
    K2, K3 = np.array([1.0, 2.0]), np.array([0.5, 0.25])
    R = dissipation_matrix(mode, K2, K3)
    np.testing.assert_array_equal(R, [[0.4, 0.0, 0.0], [2.5, 25.0, 0.0], [1.75, 0.0, 34.0]])
    assert gamma_paper(mode, K2, K3) is None  # the paper's (16) is undefined for j != n
    g0 = gamma_exact(mode, K2, K3)
    assert g0.shape == (1, 1)
    assert g0[0, 0] == pytest.approx(0.4 - 2.5 ** 2 / (4 * 25.0) - 1.75 ** 2 / (4 * 34.0))


@pytest.mark.parametrize("mode_name", ["rss", "ds"])
def test_gamma_0_is_the_schur_complement_of_sym_R(coman, rng, mode_name):
    mode = coman.mode(mode_name)
    n = mode.n_drives
    for _ in range(20):
        K2, K3 = rng.uniform(0, 3, n), rng.uniform(0, 3, n)
        R = dissipation_matrix(mode, K2, K3)
        sym = (R + R.T) / 2
        g0 = gamma_exact(mode, K2, K3)
        j = mode.n_joints
        X, Y, Z = sym[:j, :j], sym[j:, :j], sym[j:, j:]
        np.testing.assert_allclose(g0, X - Y.T @ np.linalg.inv(Z) @ Y, atol=1e-12)
        # sym R = L blkdiag(gamma_0, Z) L^T with L = [[I, Y^T Z^-1], [0, I]]
        L = np.block([[np.eye(j), Y.T @ np.linalg.inv(Z)], [np.zeros((n, j)), np.eye(n)]])
        blk = np.block([[g0, np.zeros((j, n))], [np.zeros((n, j)), Z]])
        np.testing.assert_allclose(L @ blk @ L.T, sym, atol=1e-10)
        assert (np.linalg.eigvalsh(sym).min() > 0) == (np.linalg.eigvalsh(g0).min() > 0)
        if gamma_paper(mode, K2, K3) is not None:  # (15) has the sign of the Schur form
            np.testing.assert_allclose(gamma_paper(mode, K2, K3) / (mode.D + mode.V * K2), np.diag(g0), rtol=1e-12)


def test_margins_are_certified_lower_bounds(coman, rng):
    mode = coman.mode("ds")
    K1, K2, K3 = rng.uniform(5, 60, 6), rng.uniform(0, 2, 6), rng.uniform(0, 1, 6)
    m = theorem_margins(mode, K1, K2, K3)
    lam_T = np.linalg.eigvalsh(stiffness_matrix(mode, K1)).min()
    assert lam_T - 1e-6 * lam_T < m.lambda_min_T < lam_T
    R = dissipation_matrix(mode, K2, K3)
    assert m.lambda_min_sym_R < np.linalg.eigvalsh((R + R.T) / 2).min()


@pytest.mark.parametrize("mode_name,table_ii", [("rss", 74.688), ("ds", 128.400)])
def test_recover_uniform_K1_from_table_ii(coman, mode_name, table_ii):
    mode = coman.mode(mode_name)
    K1 = uniform_K1_for_lambda(mode, table_ii)
    lam = np.linalg.eigvalsh(stiffness_matrix(mode, np.full(mode.n_drives, K1))).min()
    assert lam == pytest.approx(table_ii, abs=1e-8)
    if mode_name == "rss":  # closed form for a 2x2 block [[p, -p], [-p, p + v k]]: lambda = p + a - sqrt(p^2 + a^2)
        p, lam_ = 395.46, table_ii
        a = (2 * lam_ * p - lam_ ** 2) / (2 * p - 2 * lam_)
        assert K1 == pytest.approx(2 * a / 6.175, rel=1e-10)


@pytest.mark.parametrize("mode_name", ["rss", "lss", "ds"])
def test_theta_d_makes_the_equilibrium_residual_vanish(coman, coman_functions, rng, mode_name):
    """At (q_d, theta_d(q_d), 0, 0) with u = control(...), the closed loop is at rest: the
    residuals of (27)-(28) / (30)-(31), i.e. xdot = 0, vanish to 1e-12."""
    f = coman_functions[mode_name]
    mode = coman.mode(mode_name)
    n = mode.n_drives
    for _ in range(5):
        q_d = rng.uniform(mode.limits[:, 0], mode.limits[:, 1]) * 0.5
        th_d = np.asarray(f["theta_d"](q_d)).ravel()
        K1, K2, K3 = rng.uniform(5, 80, n), rng.uniform(0, 3, n), rng.uniform(0, 3, n)
        u = f["control"](q_d, q_d, th_d, np.zeros(mode.n_joints), np.zeros(n), K1, K2, K3)
        x = np.concatenate([q_d, th_d, np.zeros(mode.n_joints + n)])
        xdot = np.asarray(f["forward_dynamics"](x, u)).ravel()
        assert np.abs(xdot).max() < 1e-12 * max(1.0, np.abs(x).max()) * 10
        # the static equations directly: S^T P (S q - theta) = tau_g(q), eq. (27)/(30)
        tau = np.asarray(f["tau_g"](q_d)).ravel()
        np.testing.assert_allclose(mode.S.T @ (mode.P * (mode.S @ q_d - th_d)), tau, atol=1e-12)
