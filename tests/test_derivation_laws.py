"""The compliant dynamics (1)-(4) conserve energy when unforced and undamped, and the generated
forward_dynamics balances energy exactly against its dissipation and input power."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

from hybridwalk.derivation import laws
from hybridwalk.derivation.codegen import _mechanics_sx

from conftest import COMAN_MODES


def _energy_parts(d):
    U = sp.lambdify([d.q], d.potential, "numpy")
    M = sp.lambdify([d.q], d.mass_matrix, "numpy")
    mode = d.mode
    S, P, J = mode.S, mode.P, mode.J

    def energy(x):
        n, m = d.n, mode.n_drives
        q, th, dq, dth = x[:n], x[n:n + m], x[n + m:2 * n + m], x[2 * n + m:]
        stretch = S @ q - th
        return (0.5 * dq @ np.asarray(M(q), float) @ dq + 0.5 * dth @ (J * dth) + float(U(q))
                + 0.5 * stretch @ (P * stretch))

    return energy


def _initial_state(d, rng):
    mode = d.mode
    q0 = rng.uniform(-0.3, 0.3, d.n)
    th0 = mode.S @ q0 + rng.uniform(-0.05, 0.05, mode.n_drives)
    return np.concatenate([q0, th0, rng.uniform(-1, 1, d.n), rng.uniform(-1, 1, mode.n_drives)])


@pytest.mark.slow
@pytest.mark.parametrize("mode", COMAN_MODES)
def test_unforced_undamped_dynamics_conserve_energy(coman_derivations, rng, mode):
    d = coman_derivations[mode]
    m = d.mode
    q, dq, tau_g, _, M, C, _, _ = _mechanics_sx(d)
    theta, dtheta, u = ca.SX.sym("theta", m.n_drives), ca.SX.sym("dtheta", m.n_drives), ca.SX.sym("u", m.n_drives)
    zeros_j, zeros_d = np.zeros(d.n), np.zeros(m.n_drives)
    ddq, ddth = laws.compliant_dynamics(q, theta, dq, dtheta, u, M, C, tau_g, zeros_j, m.P, m.J, zeros_d, m.V, m.S)
    x = ca.vertcat(q, theta, dq, dtheta)
    f = ca.Function("f", [x, u], [ca.vertcat(dq, dtheta, ddq, ddth)])
    rhs = lambda t, s: np.asarray(f(s, zeros_d)).ravel()
    energy = _energy_parts(d)
    x0 = _initial_state(d, rng)
    sol = solve_ivp(rhs, (0.0, 2.0), x0, method="DOP853", rtol=1e-11, atol=1e-12, dense_output=False,
                    t_eval=np.linspace(0, 2, 21))
    assert sol.success
    E = np.array([energy(s) for s in sol.y.T])
    assert np.max(np.abs(E - E[0])) / abs(E[0]) < 1e-6
    assert np.ptp(sol.y[0]) > 1e-3  # it really moved


@pytest.mark.slow
@pytest.mark.parametrize("mode", COMAN_MODES)
def test_generated_dynamics_energy_balance(coman, coman_functions, coman_derivations, rng, mode):
    """dE/dt = -q'^T N q' - theta'^T D theta' + theta'^T V u for the generated function with damping
    and a constant input; integrated, E(T) - E(0) equals the integrated power."""
    d = coman_derivations[mode]
    m = d.mode
    fd = coman_functions[mode]["forward_dynamics"]
    n, k = d.n, m.n_drives
    u = rng.uniform(-1, 1, k)
    N, D, V = m.N, m.D, m.V

    def rhs(t, s):
        x = s[:-1]
        dq, dth = x[n + k:2 * n + k], x[2 * n + k:]
        power = -dq @ (N * dq) - dth @ (D * dth) + dth @ (V * u)
        return np.concatenate([np.asarray(fd(x, u)).ravel(), [power]])

    energy = _energy_parts(d)
    x0 = _initial_state(d, rng)
    sol = solve_ivp(rhs, (0.0, 1.0), np.concatenate([x0, [0.0]]), method="DOP853", rtol=1e-11, atol=1e-12)
    assert sol.success
    xT, work = sol.y[:-1, -1], sol.y[-1, -1]
    assert energy(xT) - energy(x0) == pytest.approx(work, abs=1e-6 * abs(energy(x0)))
    assert abs(work) > 1e-3


@pytest.mark.slow
@pytest.mark.parametrize("mode", COMAN_MODES)
def test_motor_equilibrium_rate_is_the_time_derivative_of_the_motor_equilibrium(coman_derivations, rng, mode):
    """theta_d' (motor_equilibrium_rate, on the derivation's d tau_g/dq) equals CasADi's own
    Jacobian of theta_d(q_d) (motor_equilibrium, on tau_g) times q_d', at random q_d, q_d', in
    every mode (the DS split (S^T)^+ included)."""
    d = coman_derivations[mode]
    m = d.mode
    q, _, tau_g, dtau, *_ = _mechanics_sx(d)
    dq_d = ca.SX.sym("dq_d", d.n)
    theta_d = laws.motor_equilibrium(q, tau_g, m.P, m.S)
    f = ca.Function("f", [q, dq_d], [laws.motor_equilibrium_rate(dq_d, dtau, m.P, m.S),
                                     ca.mtimes(ca.jacobian(theta_d, q), dq_d)])
    for _ in range(5):
        rate = rng.uniform(-1, 1, d.n)
        got, want = (np.asarray(v).ravel() for v in f(rng.uniform(-0.6, 0.6, d.n), rate))
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
        assert np.abs(want - m.S @ rate).max() > 1e-3   # the gravity term is there


def test_rate_feedforward_kinds(rng):
    """none: zero; motor: K2 theta_d'; rates: that plus K3 S q_d'; anything else refused."""
    S = np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    dth, dq = rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 2)
    K2, K3 = rng.uniform(0.1, 1, 3), rng.uniform(0.1, 1, 3)
    out = {k: np.asarray(laws.rate_feedforward(k, ca.DM(dth), ca.DM(dq), ca.DM(K2), ca.DM(K3), S)).ravel()
           for k in laws.FEEDFORWARDS}
    np.testing.assert_array_equal(out["none"], np.zeros(3))
    np.testing.assert_allclose(out["motor"], K2 * dth, rtol=1e-15)
    np.testing.assert_allclose(out["rates"], K2 * dth + K3 * (S @ dq), rtol=1e-15)
    with pytest.raises(ValueError, match="feedforward must be one of none, motor, rates, got 'both'"):
        laws.rate_feedforward("both", ca.DM(dth), ca.DM(dq), ca.DM(K2), ca.DM(K3), S)
