"""The controller's 1 kHz sampling in the funnel (issue 14): the PDD law evaluated at the sample
instants t_j and its voltage held until the next one, as the walk's controller does.

**Setting.** Between samples y' = g(y, u_j) = f0(y) + B u_j (B = df/du: V / J in the
deflections' rows), and u_j = kappa(y(t_j), q_d(t_j)) = L y(t_j) + kappa(0, q_d(t_j)), affine in y
(eqs. (7), (11): u = K1 (S q_d - theta) - K2 theta' - K3 S q' + u_gc(q_d)). The nominal x_nom
is the sampled closed loop's own response (:func:`held_nominal`), with held voltages
u_j^nom = kappa(x_nom(t_j), q_d(t_j)). For a solution y, z = T^-1 (y - x_nom) and its held sample
z_j = z(t_j) give, exactly (u_j - u_j^nom = L T z_j),

    z'   = T^-1 (f0(y) - f0(x_nom)) + T^-1 B L T z_j + w,   w = T^-1 (g(x_nom, u_j^nom) - x_nom'),
    z_j' = 0 between samples,   z_j := z at every sample instant.

So zeta = (z, z_j) flows with the Jacobian A = [[J0_z, B_z L_z], [0, 0]], J0 = df/dy - B L
(:meth:`hybridwalk.tube.closed_loop.ModeLoop.held_jacobian`; its second derivatives are the
continuous loop's, B L being constant), and jumps zeta+ = Pi zeta, Pi = [[I, 0], [I, 0]], at the
samples. The funnel (:func:`hybridwalk.tube.funnel.window_bounds` with a :class:`SampledLaw`) checks
V = zeta^T P(t) zeta on zeta with the same rate and defect bounds as the continuous law, and at each
sample node bounds the reset rigorously: rho(t_j+) <= gamma_j rho(t_j-) with gamma_j^2 >=
lambda_max(W Pi^T P(t_j+) Pi W^T), W = chol(P(t_j-))^-1 (:func:`reset_factors`). The metric design
(:func:`held_metric`, floats) makes P(t_j-) = [[S + w I, -w I], [-w I, w I]], w = mu tr(S)/n, with
S the sum of the blocks of P(t_j+): V(t_j-) = z^T S z + w |z - z_j|^2 >= V(t_j+) after the reset
(z_j := z), so gamma_j = 1 up to rounding. V must see z_j (z' depends on it through B L), and the
weight w on the *drift* z - z_j since the last sample does it at the smallest cost: the drift is
zero right after a sample and grows over one period only, so carried backward through each period
the weight hardly inflates the metric. The earlier design, ``jump_weight="sample"``, weighed the
held sample itself, P(t_j-) = [[S, 0], [0, w I]]: a term of the size of the whole error, which,
carried backward through every period, made the metric grow backward (the funnel widen forward)
by a fixed factor per period (``benchmarks/study_funnel.py`` measures both, side by side). A
larger mu lets V see z_j better and raises the rate bound (the drift's own rate enters V'); its
default per weight is :data:`JUMP_MU`. A solution starting at a sample instant t_0 has
z_j = z(t_0): its start set is V(z_0, z_0) = z_0^T S_0 z_0 <= rho_0^2 (:func:`start_metric`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hybridwalk.bounds.interval import Interval, down, up
from hybridwalk.bounds.spectral import gershgorin_upper, lambda_max_upper, matmul
from hybridwalk.tube.closed_loop import ModeLoop
from hybridwalk.tube.metric import lyapunov_metric
from hybridwalk.tube.nominal import HermiteNominal, rk4_step

__all__ = ["JUMP_WEIGHTS", "JUMP_MU", "SampledLaw", "held_nominal", "reference_at", "held_voltages", "law_matrix", "held_metric", "metric_slopes",
           "metric_control_points", "positive_definite", "reset_factors", "start_metric", "sampled_law"]


#: What the metric's jump before each sample weighs (module docstring): the drift z - z_j since the
#: sample (the default) or the held sample z_j itself (the earlier design, kept as the baseline).
JUMP_WEIGHTS = ("drift", "sample")
#: The default weight mu of each (``benchmarks/study_funnel.py`` compares them on COMAN's stretch).
JUMP_MU = {"drift": 0.1, "sample": 0.01}


@dataclass(frozen=True)
class SampledLaw:
    """What the funnel check needs of the sampled law (module docstring): ``samples`` (K+1,) bool,
    a sample (reset) at node k; ``P_end`` (K+1, 2n, 2n), the metric just before each node
    (:func:`held_metric`; the window k ends with P_end[k+1], starts with P[k]); ``u`` (K, m), the
    nominal's held voltage enclosed in each window (:func:`held_voltages`); ``BLz`` (n, n),
    T^-1 B L T enclosed (:func:`law_matrix`)."""

    samples: np.ndarray
    P_end: np.ndarray
    u: Interval
    BLz: Interval


def held_nominal(loop: ModeLoop, reference: HermiteNominal, y0: np.ndarray, nodes: np.ndarray,
                 samples: np.ndarray) -> HermiteNominal:
    """The nominal of the sampled law: RK4 with the voltage held, one step per window, u_j =
    kappa(y(t_j), q_d(t_j)) at each sample node (q_d(t_j) the reference's own node value), as the
    Hermite spline whose slopes jump with the voltage (``m_end``: the slope under the previous
    sample's voltage). A design only; its defect is enclosed by the check."""
    if not samples[0]:
        raise ValueError("held_nominal: the stretch must start at a sample instant")
    Y, U = [np.asarray(y0, float)], []
    for k in range(len(nodes) - 1):
        if samples[k]:
            U.append(np.ravel(loop.voltage(Y[-1], *reference_at(reference, nodes[k], rate=True))))
        Y.append(rk4_step(lambda _, v: loop.rhs_held(v, U[-1]), nodes[k], Y[-1], nodes[k + 1] - nodes[k]))
    Y = np.array(Y)
    u_of = np.array(U)[np.cumsum(samples[:-1]) - 1]                    # (K,) the held voltage of each window
    m = np.vstack([loop.rhs_held(Y[:-1].T, u_of.T).T, loop.rhs_held(Y[-1], u_of[-1])[None]])
    m_end = np.vstack([m[:1], loop.rhs_held(Y[1:].T, u_of.T).T])
    return HermiteNominal(nodes, Y, m, m_end)


def reference_at(reference: HermiteNominal, t: float, *, rate: bool = False):
    """q_d at a node of the reference (exactly its stored value; a sample instant is one), with
    ``rate`` the pair (q_d, q_d'): the spline's slope there, the walk's
    :meth:`~hybridwalk.walk.trajectory.Walk.reference_rate` that a feedforward reads."""
    i = int(np.searchsorted(reference.t, t))
    if i >= len(reference.t) or reference.t[i] != t:
        raise ValueError(f"the sample instant {t!r} is not a node of the reference")
    return (reference.x[i], reference.m[i]) if rate else reference.x[i]


def held_voltages(loop: ModeLoop, reference: HermiteNominal, nominal: HermiteNominal, samples: np.ndarray) -> Interval:
    """kappa(x_nom(t_j), q_d(t_j)) (with a feedforward, plus u_ff(q_d(t_j), q_d'(t_j))) enclosed at
    each sample node (point boxes), for every window of its sample period: (K, m)."""
    nodes = np.flatnonzero(samples[:-1])
    qd, dqd = (np.array(v) for v in zip(*[reference_at(reference, nominal.t[k], rate=True) for k in nodes]))
    u = loop.voltage(Interval.of(nominal.x[nodes].T), Interval.of(qd.T), Interval.of(dqd.T))       # (m, S)
    pick = np.cumsum(samples[:-1]) - 1
    return Interval(u.lo.T[pick], u.hi.T[pick])


def law_matrix(loop: ModeLoop, T: np.ndarray, Ti: np.ndarray) -> Interval:
    """T^-1 B L T, enclosed (n, n)."""
    return matmul(matmul(Ti, loop.B_box), loop.L @ T)


def _pi_block(P: np.ndarray) -> np.ndarray:
    """S = P11 + P12 + P21 + P22 of a (2n, 2n) matrix (floats): Pi^T P Pi = [[S, 0], [0, 0]]."""
    n = P.shape[-1] // 2
    return P[..., :n, :n] + P[..., :n, n:] + P[..., n:, :n] + P[..., n:, n:]


def start_metric(P0: np.ndarray) -> np.ndarray:
    """S_0 of the start set z_0^T S_0 z_0 <= rho_0^2 (floats; V(z_0, z_0) exactly)."""
    return _pi_block(P0)


def held_metric(loop: ModeLoop, nominal: HermiteNominal, T: np.ndarray, Ti: np.ndarray, decay: float,
                samples: np.ndarray, weight: str = "drift", mu: float | None = None,
                warmup: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """(P+, P-) (K+1, 2n, 2n) along the nominal (module docstring): the backward Lyapunov DE
    (:func:`hybridwalk.tube.metric.lyapunov_metric`) of the augmented flow, with P- at the sample
    nodes weighing the drift (``weight="drift"``: [[S + w I, -w I], [-w I, w I]]) or the held
    sample (``"sample"``: [[S, 0], [0, w I]]), w = mu tr(S)/n (``mu`` default :data:`JUMP_MU`);
    the terminal value from ``warmup`` sample periods of the last node's frozen flow (from the
    identity). A design in floats."""
    if weight not in JUMP_WEIGHTS:
        raise ValueError(f"held_metric: weight must be one of {', '.join(JUMP_WEIGHTS)}, got {weight!r}")
    mu = JUMP_MU[weight] if mu is None else mu
    n = T.shape[0]
    J0 = np.einsum("ij,njk,kl->nil", Ti, loop.jacobian_float(nominal.x.T) - loop.B @ loop.L, T)
    BLz = Ti @ loop.B @ loop.L @ T
    A = np.zeros((len(nominal.t), 2 * n, 2 * n))
    A[:, :n, :n], A[:, :n, n:] = J0, BLz

    def jump(P: np.ndarray) -> np.ndarray:
        S = _pi_block(P)
        w = (mu * np.trace(S) / n) * np.eye(n)
        if weight == "sample":
            return np.block([[S, np.zeros_like(S)], [np.zeros_like(S), w]])
        return np.block([[S + w, -w], [-w, w]])

    period = int(np.flatnonzero(samples[1:])[0]) + 1
    frozen_t = nominal.t[-1] - (nominal.t[-1] - nominal.t[-1 - period]) * np.arange(warmup * period, -1, -1) / period
    frozen = np.repeat(A[-1:], len(frozen_t), axis=0)
    marks = np.zeros(len(frozen_t), bool)
    marks[::period] = True
    start = lyapunov_metric(frozen, frozen_t, decay, np.eye(2 * n), samples=marks, jump=jump,
                            terminal=np.eye(2 * n))[0][0]
    terminal = jump(start) if samples[-1] else start
    return lyapunov_metric(A, nominal.t, decay, np.eye(2 * n), samples=samples, jump=jump, terminal=terminal)


def metric_slopes(P: np.ndarray, law: SampledLaw, t: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(D at the start, D at the end) of each window k (N, 2n, 2n): the node slopes of the sampled
    law's cubic Hermite metric (:func:`hybridwalk.tube.funnel.window_bounds`), finite differences
    of the stored nodes within each sample period (P+ at its first node, P- at its last; central
    inside, second-order one-sided at its ends; the secant for a period of one window). Floats,
    from the stored matrices alone (elementwise, so a re-check recomputes them bit for bit): any
    slopes define a metric, and the check decides."""
    starts = np.flatnonzero(law.samples)
    out = []
    for node in (k, k + 1):
        D = np.empty((len(k),) + P.shape[1:])
        for w, (j, kk) in enumerate(zip(node, k)):
            i = np.searchsorted(starts, kk, side="right")                       # the window's sample period
            j0, j1 = starts[i - 1], (starts[i] if i < len(starts) else len(t) - 1)
            value = lambda r: law.P_end[r] if r == j1 else P[r]  # noqa: E731
            hp = (t[j1] - t[j0]) / (j1 - j0)
            if j1 - j0 == 1:
                D[w] = (value(j1) - value(j0)) / hp
            elif j == j0:
                D[w] = (-3 * value(j0) + 4 * value(j0 + 1) - value(j0 + 2)) / (2 * hp)
            elif j == j1:
                D[w] = (3 * value(j1) - 4 * value(j1 - 1) + value(j1 - 2)) / (2 * hp)
            else:
                D[w] = (value(j + 1) - value(j - 1)) / (2 * hp)
        out.append(D)
    return out[0], out[1]


def metric_control_points(P: np.ndarray, law: SampledLaw | None, t: np.ndarray,
                          k: np.ndarray) -> list[tuple[np.ndarray, Interval]]:
    """[(C_i, dP/dt's i-th coefficient)] of the metric over the windows k, in Bernstein form: the
    continuous law's P(t) is linear in each window (its two ends, the common slope); the sampled
    law's is the cubic Hermite interpolant with the node slopes of
    :func:`metric_slopes` (its metric varies fast inside each sample period:
    linear interpolation over 0.1 ms windows cost it about +25 1/s of rate on COMAN), with the
    control points C_0 = P_k, C_1 = P_k + h/3 D_k, C_2 = P_k+1- - h/3 D_k+1, C_3 = P_k+1- and
    dP/dt = sum_i B_i(s) F_i, F = the degree-elevated 3/h (C_i+1 - C_i), enclosed. With
    M(s) = dP/dt + J^T P + P J = sum_i B_i(s) (F_i + J^T C_i + C_i J) (Bernstein weights B_i >= 0,
    summing to 1), M - 2 c P <= 0 at every control point gives it on the whole window, and
    (P(s)^-1)_ii <= max_i (C_i^-1)_ii (the inverse is operator convex)."""
    h = Interval.of(t[k + 1]) - t[k]
    hh = Interval(h.lo[:, None, None], h.hi[:, None, None])
    P0, P1 = P[k], (P if law is None else law.P_end)[k + 1]
    if law is None:
        slope = (Interval.of(P1) - P0) / hh
        return [(P0, slope), (P1, slope)]
    D0, D1 = metric_slopes(P, law, t, k)
    third = (t[k + 1] - t[k])[:, None, None] / 3
    C = [P0, P0 + third * D0, P1 - third * D1, P1]                      # floats: they define the cubic
    # where an inner control point is not positive definite, that window's metric is linear (its
    # control points, convex combinations of the ends, are)
    linear = ~(positive_definite(C[1]) & positive_definite(C[2]))
    if np.any(linear):
        C[1], C[2] = C[1].copy(), C[2].copy()
        C[1][linear], C[2][linear] = (2 * P0[linear] + P1[linear]) / 3, (P0[linear] + 2 * P1[linear]) / 3
    E = [(Interval.of(C[i + 1]) - C[i]) * 3.0 / hh for i in range(3)]
    F = [E[0], (E[0] + E[1] * 2.0) / 3.0, (E[1] * 2.0 + E[2]) / 3.0, E[2]]
    return list(zip(C, F))


def positive_definite(C: np.ndarray) -> np.ndarray:
    """Per matrix of the batch (N, n, n): whether float Cholesky completes (a screen only: the
    check bounds every control point's eigenvalues rigorously)."""
    ok = np.ones(len(C), bool)
    for i, Ci in enumerate(C):
        try:
            np.linalg.cholesky(Ci)
        except np.linalg.LinAlgError:
            ok[i] = False
    return ok


def reset_factors(P_plus: np.ndarray, P_minus: np.ndarray, nodes: np.ndarray) -> np.ndarray:
    """gamma at the sample nodes ``nodes`` (rounded up): for any float W, zeta^T Pi^T P+ Pi zeta
    <= gamma^2 zeta^T P- zeta with gamma^2 = lambda_max(W Pi^T P+ Pi W^T) / lambda_min(W P- W^T)
    (zeta = W^T xi), bounded rigorously; W = chol(P-)^-1 in floats makes the ratio nearly the
    generalised eigenvalue (module docstring)."""
    n = P_plus.shape[-1] // 2
    Pp, Pm = P_plus[nodes], P_minus[nodes]
    S = (Interval.of(Pp[:, :n, :n]) + Pp[:, :n, n:]) + (Interval.of(Pp[:, n:, :n]) + Pp[:, n:, n:])
    W = np.linalg.inv(np.linalg.cholesky(Pm))
    Wn = W[:, :, :n]                                                   # Pi^T P+ Pi = [[S, 0], [0, 0]]
    top = lambda_max_upper(matmul(matmul(Wn, S), np.swapaxes(Wn, 1, 2)))
    low = -gershgorin_upper(-matmul(matmul(W, Pm), np.swapaxes(W, 1, 2)))      # = I up to rounding
    if not np.all(low > 0):
        raise ValueError("reset_factors: a metric node before a sample is not positive definite")
    return up(np.sqrt(up(np.maximum(top, 0.0) / down(low))))


def sampled_law(loop: ModeLoop, reference: HermiteNominal, nominal: HermiteNominal, T: np.ndarray, Ti: np.ndarray,
                decay: float, samples: np.ndarray, jump_weight: str = "drift") -> tuple[np.ndarray, SampledLaw]:
    """(P+, the :class:`SampledLaw`) of a held-voltage nominal: the metric design
    (:func:`held_metric` with ``jump_weight``) and the held voltages, for
    :func:`hybridwalk.tube.funnel.funnel`."""
    P, P_end = held_metric(loop, nominal, T, Ti, decay, samples, jump_weight)
    return P, SampledLaw(np.asarray(samples, bool), P_end, held_voltages(loop, reference, nominal, samples),
                         law_matrix(loop, T, Ti))
