"""hybridwalk.tube.sampled: the controller's sampling in the funnel. The soft pendulum with its law
sampled every 0.01 s: certified, and simulations of the sampled closed loop from the boundary of the
start set stay inside; the reset factors against the generalised eigenvalues they bound."""

import numpy as np
import pytest

from hybridwalk.tube import funnel as fu
from hybridwalk.tube.sampled import held_metric, reset_factors, start_metric
from tests.tube_systems import soft_pendulum


def held_steps(loop, y, u, span: float, steps: int):
    """RK4 of the held-voltage closed loop over ``span`` in ``steps`` steps (u held)."""
    h = span / steps
    for _ in range(steps):
        k1 = loop.rhs_held(y, u)
        k2 = loop.rhs_held(y + h / 2 * k1, u)
        k3 = loop.rhs_held(y + h / 2 * k2, u)
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + loop.rhs_held(y + h * k3, u))
    return y


@pytest.fixture(scope="module")
def sampled(tmp_path_factory):
    return soft_pendulum(tmp_path_factory.mktemp("softpend"), "sampled")


def test_the_held_nominal_is_the_sampled_closed_loop(sampled):
    """The nominal's voltage is the law at each sample (state and reference there) and held; a
    fine RK4 of the sampled closed loop (20 steps per window) stays within 1e-7 of it."""
    loop, reference, nominal, T, Ti, samples = sampled
    y = nominal.x[0].copy()
    for k in range(len(nominal.t) - 1):
        if samples[k]:
            u = np.ravel(loop.voltage(y, reference.x[np.searchsorted(reference.t, nominal.t[k])]))
        y = held_steps(loop, y, u, nominal.t[k + 1] - nominal.t[k], 20)
        assert np.abs(y - nominal.x[k + 1]).max() < 1e-7, k
        np.testing.assert_allclose(nominal.m_end[k + 1], loop.rhs_held(nominal.x[k + 1], u), rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("weight, reset_excess", [("drift", 1e-4), ("sample", 1e-6)])
def test_the_sampled_pendulum_funnel_is_certified_and_holds_its_simulations(sampled, weight, reset_excess):
    """16 solutions of the sampled closed loop from the boundary of the start set (z_0^T S_0 z_0 =
    rho_0^2, the held sample z_0 itself), the voltage recomputed from each solution's own state at
    every sample: inside the proved half-widths at every node, and V(z, z_j) <= rho there; for both
    metric designs at the samples. The reset factors are 1 but for the metric rounded to float32
    (the drift design's blocks +-w cancel on z = z_j, so its rounding shows more: 1.00003 measured)."""
    loop, reference, nominal, T, Ti, samples = sampled
    F = fu.funnel(loop, reference, nominal, T, Ti, np.full(4, 0.05), 0.5, defect_pieces=4, samples=samples,
                  jump_weight=weight)
    assert F.verdict == "certified", F.message
    assert F.law is not None and np.all(F.bounds.reset <= 1 + reset_excess)
    S0 = start_metric(F.metric[0])
    rng = np.random.default_rng(0)
    v = rng.normal(size=(4, 16))
    z0 = F.rho0 * v / np.sqrt(np.einsum("in,ij,jn->n", v, S0, v))
    y = nominal.x[0][:, None] + T @ z0
    for k in range(len(nominal.t) - 1):
        if samples[k]:
            zj = Ti @ (y - nominal.x[k][:, None])
            qd = reference.x[np.searchsorted(reference.t, nominal.t[k])]
            u = np.stack([np.ravel(loop.voltage(y[:, i], qd)) for i in range(y.shape[1])], axis=1)
        y = held_steps(loop, y, u, nominal.t[k + 1] - nominal.t[k], 10)
        z = Ti @ (y - nominal.x[k + 1][:, None])
        assert np.all(np.abs(z) <= F.half_widths[k][:, None]), k
        zeta = np.vstack([z, zj])
        Pk = F.law.P_end[k + 1]                                    # the metric just before node k + 1
        assert np.all(np.sqrt(np.einsum("in,ij,jn->n", zeta, Pk, zeta)) <= F.rho[k + 1] / F.bounds.reset[k] * (1 + 1e-12))


@pytest.mark.parametrize("weight", ["drift", "sample"])
def test_reset_factors_bound_the_generalised_eigenvalue_and_are_one_for_the_design(sampled, weight):
    loop, reference, nominal, T, Ti, samples = sampled
    P, Pm = held_metric(loop, nominal, T, Ti, 0.5, samples, weight)
    nodes = np.flatnonzero(samples)[1:-1]
    gamma = reset_factors(P, Pm, nodes)
    assert np.all(gamma >= 1.0) and np.all(gamma <= 1 + 1e-9)      # V(t_j-) >= V(t_j+) on z_j = z: exactly 1
    halved = reset_factors(P, 0.5 * Pm, nodes)                     # V may double at the reset
    n = 4
    for g, k in zip(halved, nodes):
        Pi = np.block([[np.eye(n), np.zeros((n, n))], [np.eye(n), np.zeros((n, n))]])
        top = np.linalg.eigvals(np.linalg.solve(0.5 * Pm[k], Pi.T @ P[k] @ Pi)).real.max()
        assert np.sqrt(top) <= g <= np.sqrt(top) * (1 + 1e-9)
        assert g == pytest.approx(np.sqrt(2), rel=1e-9)


def test_metric_slopes_are_exact_for_a_quadratic_metric_and_one_sided_at_the_samples():
    """Second-order finite differences within each sample period: exact for P(t) quadratic in t
    (a different quadratic in each period, so a jump at the sample is not differenced across)."""
    from hybridwalk.tube.sampled import SampledLaw, metric_slopes
    t = np.linspace(0.0, 0.004, 9)                                    # two windows per 1 ms sample
    samples = np.zeros(9, bool)
    samples[::2] = True
    A, B = np.array([[2.0, 0.5], [0.5, 1.0]]), np.array([[0.3, 0.1], [0.1, -0.2]])
    quad = lambda j, s: (1.0 + j) * np.eye(2) + s * A + s ** 2 * B      # noqa: E731   period j, s from its start
    dquad = lambda s: A + 2 * s * B                                     # noqa: E731
    P, P_end = np.zeros((9, 2, 2)), np.zeros((9, 2, 2))
    for i in range(9):
        j = min(i // 2, 3)                                             # the period node i starts (or ends, i = 8)
        P[i] = quad(j, t[i] - t[2 * j])
        P_end[i] = quad(j - 1, t[i] - t[2 * j - 2]) if samples[i] and 0 < i < 8 else P[i]
    law = SampledLaw(samples, P_end, None, None)
    k = np.arange(8)
    D0, D1 = metric_slopes(P, law, t, k)
    for w in k:
        j = w // 2
        np.testing.assert_allclose(D0[w], dquad(t[w] - t[2 * j]), atol=1e-9)
        np.testing.assert_allclose(D1[w], dquad(t[w + 1] - t[2 * j]), atol=1e-9)


def test_coman_sampled_law_rate_bound_contracts_at_a_hundredth_of_a_milliradian(coman, coman_artifacts):
    """COMAN's RSS closed loop with its law sampled at 1 kHz, 0.1 ms windows, box 1e-5: the
    rigorous rate bound of the cubic Hermite metric is negative (measured -1.3 1/s on 2026-12-17;
    the metric linear in each window gave +26)."""
    from hybridwalk.model.gains import load_gains
    from hybridwalk.tubes import FunnelOptions, walk_stretch
    from hybridwalk.tube.sampled import sampled_law
    st = walk_stretch(coman, load_gains(None, coman), coman_artifacts, FunnelOptions(duration=0.002))
    P, law = sampled_law(st.loop, st.reference, st.nominal, st.T, st.Ti, 2.0, st.samples)
    b = fu.window_bounds(st.loop, st.reference, st.nominal, st.T, st.Ti, P, np.full(24, 1e-5), np.arange(0, 20, 3), 2,
                         law)
    assert np.all(b.rate < 0), b.rate


def test_a_window_whose_cubic_control_point_is_indefinite_gets_the_linear_metric():
    """Slopes that would make an inner control point indefinite: that window's metric is linear
    (control points (2 P_0 + P_1)/3 and (P_0 + 2 P_1)/3, positive definite), the others keep theirs."""
    from hybridwalk.tube.sampled import SampledLaw, metric_control_points
    t = np.array([0.0, 5e-4, 1e-3])
    samples = np.array([True, False, True])
    P = np.array([np.eye(2), np.eye(2), 100 * np.eye(2)])
    points = metric_control_points(P, SampledLaw(samples, P.copy(), None, None), t, np.arange(2))
    (C0, _), (C1, F1), (C2, _), (C3, _) = points
    np.testing.assert_allclose(C1[0], (2 * P[0] + P[1]) / 3)           # the one-sided slope -99/h would give -15.5 I
    np.testing.assert_allclose(C2[0], (P[0] + 2 * P[1]) / 3)
    assert np.all(np.linalg.eigvalsh(C1) > 0) and np.all(np.linalg.eigvalsh(C2) > 0)
    assert not np.allclose(C1[1], (2 * P[1] + P[2]) / 3)               # window 1 keeps its cubic
    assert np.all(F1.lo[0] <= 0.0) and np.all(F1.hi[0] >= 0.0)          # the linear window's dP/dt is 0 here


def test_the_defect_bound_holds_against_the_cubic_metric_inside_each_window(sampled):
    """omega_k bounds sqrt(w^T P(t) w) at every time of the window, the cubic P(t) between its
    control points included (sampled at 11 times of each of 20 windows; w the held-law defect of
    the nominal, zero in the held sample's rows)."""
    from math import comb
    from hybridwalk.tube.sampled import metric_control_points, sampled_law
    loop, reference, nominal, T, Ti, samples = sampled
    P, law = sampled_law(loop, reference, nominal, T, Ti, 0.5, samples)
    k = np.arange(0, 200, 10)
    b = fu.window_bounds(loop, reference, nominal, T, Ti, P, np.full(4, 0.05), k, 4, law)
    C = [c for c, _ in metric_control_points(P, law, nominal.t, k)]
    for w_index, kk in enumerate(k):
        h = nominal.t[kk + 1] - nominal.t[kk]
        x0, x1, m0, m1 = nominal.x[kk], nominal.x[kk + 1], nominal.m[kk], nominal.m_end[kk + 1]
        slope = (x1 - x0) / h
        a2, a3 = (3 * slope - 2 * m0 - m1) / h, (m0 + m1 - 2 * slope) / h ** 2
        for s in np.linspace(0.0, 1.0, 11):
            u = s * h
            x, dx = x0 + m0 * u + a2 * u ** 2 + a3 * u ** 3, m0 + 2 * a2 * u + 3 * a3 * u ** 2
            w = np.concatenate([Ti @ (loop.rhs_held(x, law.u.lo[kk]) - dx), np.zeros(4)])
            Ps = sum(comb(3, i) * s ** i * (1 - s) ** (3 - i) * C[i][w_index] for i in range(4))
            assert np.sqrt(w @ Ps @ w) <= b.defect[w_index] * (1 + 1e-9), (kk, s)
