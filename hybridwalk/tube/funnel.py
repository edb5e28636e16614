"""A funnel along a nominal trajectory: a clock-dependent quadratic metric designed by the
Lyapunov differential equation and checked rigorously window by window (issue 14).

**Setting.** x' = f(t, x) (a :class:`hybridwalk.tube.closed_loop.ModeLoop` along its reference),
a nominal x_nom(t) (the cubic Hermite spline :class:`hybridwalk.tube.nominal.HermiteNominal`
through float samples; its windows are the spline's pieces), the deviation d = x - x_nom(t) in
scaled coordinates z = T^-1 d (``scaling``: T and T^-1 exact inverses of each other), and
P(t) = (1 - s) P_k + s P_{k+1} inside window k. With V = z^T P(t) z and rho = sqrt(V):

    z' = J_z z + w,   J_z = T^-1 J T,   w = T^-1 (f(t, x_nom) - x_nom')   (the nominal's defect),

row by row J is df/dx at points of the segment [x_nom(t), x(t)] (mean value theorem).

**What is checked, per window k, rigorously** (outward-rounded intervals, :mod:`hybridwalk.bounds`):

1. *The box.* B_k = hull{x_nom(t) : t in window k} + T {|z_i| <= r_i}, enclosed as
   x_c + T [-rho_box, rho_box], x_c the float midpoint state, rho_box = r + (the nominal's
   excursion from x_c in z).
2. *The rate* (centred form). Over B_k, J_z lies in J_z(x_c) + sum_i delta_i [D_i],
   |delta_i| <= rho_box_i, [D_i] an enclosure of dJ_z/dz_i over B_k
   (:meth:`~hybridwalk.tube.closed_loop.ModeLoop.second_factored`). With W ~ chol(P_e)^-1
   (any float matrix) at each end e and K_i = W ([D_i]^T P_e + P_e [D_i]) W^T, Weyl's inequality
   bounds beta_e >= lambda_max(W (Pdot + J_z^T P_e + P_e J_z) W^T) by lambda_max of the centre
   matrix plus ||sum_i delta_i K_i||_2 <= rho(sum_i rho_box_i |K_i|) (the Perron root of a
   nonnegative matrix bounds the norm of every matrix it dominates entrywise,
   :func:`hybridwalk.bounds.spectral.perron_upper`), and with mu_e <= lambda(W P_e W^T)
   <= nu_e, Pdot + J_z^T P_e + P_e J_z <= 2 c_e P_e for c_e = beta_e / (2 nu_e) (beta_e <= 0) or
   beta_e / (2 mu_e). The matrix is affine in t for fixed J_z (P(t) is), so c_k = max(c_e)
   bounds V' <= 2 c_k V + 2 sqrt(V) omega_k on the whole window. With a sampled law P(t) is the
   cubic Hermite interpolant instead, and the same bound is taken at its four Bernstein control
   points (:func:`hybridwalk.tube.sampled.metric_control_points`: the weights are nonnegative and sum
   to one).
3. *The defect* (:func:`defect_bound`). On sub-intervals [a, b] of the window, Taylor's theorem
   about the midpoint c: w(c) and w'(c) = J x_nom' + (df/dq_d) q_d' - x_nom'' at the point and
   w'' over [a, b] give |w| <= |w(c)| + e |w'(c)| + e^2/2 |w''| (e the half-length; the slack is
   of second order in b - a); omega_k >= sqrt(w^T C_i w) at every control point of the metric (P(t)
   is their convex combination), bounded by the smaller of sqrt(|w|^T |C_i| |w|) and
   sqrt(lambda_max(C_i)) ||w||_2.
4. *The funnel.* rho' <= c_k rho + omega_k gives rho_{k+1} = e^{c_k h} rho_k + omega_k h
   e^{max(c_k, 0) h}, and on the window rho <= rho_bar_k = e^{max(c_k,0) h} (rho_k + omega_k h)
   (all rounded up).
5. *Containment.* The ellipsoid {z^T P_e z <= rho_bar_k^2} lies in the box |z_i| < r_i at both
   ends, hence for every t in the window: the half-width rho_bar_k sqrt((P_e^-1)_ii) is bounded
   by rho_bar_k ||W e_i||_2 / sqrt(mu_e) (P^-1 = W^T (W P W^T)^-1 W).

**Claim** (when every window passes). Every solution of the system that starts at t_0 with
z^T P_0 z <= rho_0^2 stays in the box of every window (a first exit would contradict 5, by the
comparison argument of :mod:`hybridwalk.tube.design`) and satisfies z^T P(t) z <= rho_k^2
bounds along the windows: a tube around x_nom with half-widths ``half_widths`` (in x's own
coordinates for the link angles). It is about that system over [t_0, t_K] (its model, reference,
mode) and nothing else.

The metric is designed in floats (:func:`lyapunov_metric`: -P' = (A + lam I)^T P + P (A + lam I)
+ Q backward along A(t) = J_z(x_nom(t))) and is not trusted: only the checks above decide.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from hybridwalk.bounds.interval import Interval, down, up
from hybridwalk.bounds.spectral import gershgorin_upper, lambda_max_upper, matmul, perron_upper
from hybridwalk.records import as_lists
from hybridwalk.tube.closed_loop import ModeLoop, trail, transposed
from hybridwalk.tube.defect import defect_bound, reference_piece
from hybridwalk.tube.enclosure import hull
from hybridwalk.tube.metric import lyapunov_metric
from hybridwalk.tube.nominal import HermiteNominal, rk4_step
from hybridwalk.tube.processes import in_processes, single_threaded_blas
from hybridwalk.tube.sampled import SampledLaw, metric_control_points, reset_factors, sampled_law
from hybridwalk.verdicts import Verdict

__all__ = ["WindowBounds", "Funnel", "lyapunov_metric", "window_bounds", "propagate", "largest_start", "check_funnel",
           "deflection_scaling", "nominal_along", "refined_nodes", "metric_along", "stretch_bounds", "funnel", "defect_bound", "reference_piece",
           "sampled_rate", "longest_prefix", "box_radius", "BOX_SHAPES", "window_boxes"]

_ULP = 2.0 ** -50


def _exp_up(x: np.ndarray) -> np.ndarray:
    return up(np.exp(up(x)) * (1.0 + _ULP))


#: The per-window fields of :class:`WindowBounds`.
PER_WINDOW = ("t", "rate", "defect", "half_width", "voltage", "normal_force", "friction", "cop_margin",
              "swing_clearance", "normal_force_max", "swing_height_max", "lever_share")


@dataclass(frozen=True)
class WindowBounds:
    """Per window k (arrays of length K): the rate bound c_k (1/s), the defect bound omega_k
    (metric units per s), the half-width factors hw (K, n_x): the half-width of z_i is at most
    rho_bar_k hw_ki, the largest |u| over the window's box (K, m) (V; eqs. (7), (11)), the support
    foot's smallest normal force F_z (N) and largest |F_x| / F_z over the box (K,)
    (:meth:`~hybridwalk.tube.closed_loop.ModeLoop.support_reaction`), the smallest distance of its
    centre of pressure from the heel and from the toe over the box (K, 2) (m; negative: it may
    leave the sole; -inf: not bounded, F_z not proved positive or no foot table;
    :meth:`~hybridwalk.tube.closed_loop.ModeLoop.support_reaction`), the swing foot's smallest
    heel or toe height above the floor over the box (K,) (m; -inf: no foot table;
    :meth:`~hybridwalk.tube.closed_loop.ModeLoop.swing_height`), for the FSM's guards
    (:mod:`hybridwalk.tube.guards`) the largest F_z and swing sole height (K,) and the lever rule's
    share [lo, hi] (K, 2), the swing foot's in single support and the left foot's in double support (:meth:`~hybridwalk.tube.closed_loop.ModeLoop.lever_share`)
    over the box, the box half-widths r (n_x,)
    they were computed for, and with a sampled law the reset factor gamma at the end of each
    window (K,) (:func:`hybridwalk.tube.sampled.reset_factors`; None: no resets)."""

    t: np.ndarray
    rate: np.ndarray
    defect: np.ndarray
    half_width: np.ndarray
    voltage: np.ndarray
    normal_force: np.ndarray
    friction: np.ndarray
    cop_margin: np.ndarray
    swing_clearance: np.ndarray
    normal_force_max: np.ndarray
    swing_height_max: np.ndarray
    lever_share: np.ndarray
    radius: np.ndarray
    reset: np.ndarray | None = None

    @staticmethod
    def joined(parts: list["WindowBounds"]) -> "WindowBounds":
        """The bounds of consecutive chunks of windows, as one."""
        reset = None if parts[0].reset is None else np.concatenate([p.reset for p in parts])
        return WindowBounds(*(np.concatenate([getattr(p, f) for p in parts]) for f in PER_WINDOW),
                            parts[0].radius, reset)

    def first(self, L: int) -> "WindowBounds":
        """The bounds of the first L windows."""
        return WindowBounds(*(getattr(self, f)[:L] for f in PER_WINDOW), self.radius,
                            None if self.reset is None else self.reset[:L])


@dataclass(frozen=True)
class Funnel:
    """A funnel check's outcome (module docstring). ``rho`` (K+1,) are the proved bounds of
    sqrt(z^T P z) at the nodes, ``rho_bar`` (K,) over each window, ``half_widths`` (K, n_x) the
    proved half-widths of z over each window."""

    verdict: Verdict
    message: str
    decay: float
    rho0: float
    bounds: WindowBounds
    rho: np.ndarray
    rho_bar: np.ndarray
    half_widths: np.ndarray
    metric: np.ndarray | None = None
    law: SampledLaw | None = None

    def to_record(self) -> dict[str, Any]:
        b = self.bounds
        return {"kind": "funnel", "verdict": self.verdict, "message": self.message, "decay": self.decay,
                "rho0": self.rho0, "t": as_lists(b.t), "box_radius": as_lists(b.radius),
                "rate_max": float(b.rate.max()), "defect_max": float(b.defect.max()),
                "half_width_max": as_lists(self.half_widths.max(axis=0))}


def _sym_congruence(W: np.ndarray, X: Interval) -> Interval:
    return matmul(matmul(W, X), np.swapaxes(W, -1, -2))


def window_boxes(nominal: HermiteNominal, T: np.ndarray, Ti: np.ndarray, radius: np.ndarray,
                 windows: np.ndarray) -> tuple[Interval, np.ndarray, np.ndarray]:
    """(X, centres, rho) of the windows ``windows``: X (n, N) = y_c + T [-rho, rho], y_c the nominal
    at mid-window ((N, n) centres), rho = ``radius`` ((n, 1) or (n, N), scaled coordinates) + the
    nominal's excursion from y_c over the window, rounded up: X holds nominal(t) + T z, |z| <= radius."""
    k = np.asarray(windows)
    h = nominal.t[k + 1] - nominal.t[k]
    xc = nominal(nominal.t[k] + h / 2)                                  # (N, n) float centres
    pieces = [nominal.over(k, 0.0, 0.5 * h[:, None]), nominal.over(k, 0.5 * h[:, None], up(h)[:, None])]
    box = hull([p for _, p, _, _ in pieces])                            # (N, n)
    exc = matmul(Ti, trail(box - xc)).mag()                             # (n, N)
    rho = up(np.asarray(radius, float) + exc)
    return Interval.of(xc.T) + matmul(T, Interval(-rho, rho)), xc, rho


def window_bounds(loop: ModeLoop, reference: HermiteNominal, nominal: HermiteNominal, T: np.ndarray,
                  Ti: np.ndarray, P: np.ndarray, radius: np.ndarray, windows: np.ndarray,
                  defect_pieces: int = 1, law: SampledLaw | None = None) -> WindowBounds:
    """Items 1-3 and the factors of 5 of the module docstring for the windows ``windows`` (indices
    into the nominal's pieces, which must each lie in one piece of ``reference``); the defect on
    ``defect_pieces`` sub-intervals of each window (:func:`defect_bound`). With ``law`` (the
    controller's sampling, :mod:`hybridwalk.tube.sampled`) the metric P (and ``law.P_end``) is on
    zeta = (z, z_j): the flow Jacobian is [[J0_z, B_z L_z], [0, 0]], the half-width factors are
    those of z, and each window ending at a sample node gets its reset factor."""
    k = np.asarray(windows)
    n = T.shape[0]
    if np.count_nonzero(T - np.diag(np.diag(T))) or not np.array_equal(T @ Ti, np.eye(n)):
        raise ValueError("window_bounds: the scaling T must be diagonal, with T^-1 its exact inverse")
    radius = np.asarray(radius, float)
    X, xc, rho_box = window_boxes(nominal, T, Ti, radius[:, None], k)
    na = n if law is None else 2 * n                                    # the metric's dimension
    at_centre = Interval.of(xc.T)
    Jz = matmul(matmul(Ti, loop.jacobian(at_centre) if law is None else loop.held_jacobian(at_centre)), T)
    if law is not None:
        Jz = _augmented(Jz, law.BLz)
    pre = loop.preconditioned(X)
    R, Z = loop.second_factored(X, pre)                                 # d(J)/dy_j rows: U R Z_j
    nq, m = loop.n, loop.m
    U = np.zeros((na, nq))                                              # z rows of q'' and delta''
    U[nq + m:2 * nq + m] = Ti[nq + m:2 * nq + m, nq + m:2 * nq + m]
    c = loop.core                                                       # delta'' rows end there (then constants)
    U[2 * nq + m:c] = -Ti[2 * nq + m:c, 2 * nq + m:c] @ loop.S
    live = [i for i in range(n) if np.any(Z.lo[:, i] != 0.0) or np.any(Z.hi[:, i] != 0.0)]
    Hm = loop.motor_second(X)                                           # theta'' rows' own curvature (DS)
    Um = np.zeros((na, m))                                              # z rows of delta'' from theta''
    Um[2 * nq + m:c] = Ti[2 * nq + m:c, 2 * nq + m:c]
    live_m = [] if Hm is None else [i for i in range(n) if np.any(Hm.lo[:, i] != 0.0) or np.any(Hm.hi[:, i] != 0.0)]
    points = metric_control_points(P, law, nominal.t, k)
    rates, factors = [], []
    for Pe, Pdot in points:
        W = np.linalg.inv(np.linalg.cholesky(Pe))
        PJ = matmul(Pe, Jz)
        centre = _sym_congruence(W, Pdot + PJ + transposed(PJ))
        beta = lambda_max_upper(centre)
        WPUR = matmul(matmul(matmul(W, Pe), U), R)                      # (N, n, nq), nearly a point
        spread = np.zeros((len(k), na, na))                             # sum_i rho_i |K_i|, rounded up
        WPUm = matmul(matmul(W, Pe), Um)
        for i in sorted(set(live) | set(live_m)):                       # dJ_z/dz_i = (U R Z_i + Um Hm_i) T T_ii
            A = [matmul(WPUR, Z[:, i])] if i in live else []
            A += [matmul(WPUm, Hm[:, i])] if i in live_m else []
            H = matmul(A[0] if len(A) == 1 else A[0] + A[1], T * T[i, i])   # (N, na, n): only z's columns
            HW = matmul(H, np.swapaxes(W[:, :, :n], 1, 2))
            K = HW + transposed(HW)
            spread = up(spread + up(rho_box[i][:, None, None] * K.mag()))
        beta = up(beta + perron_upper(spread))                          # ||sum delta_i K_i|| <= rho(spread)
        G = _sym_congruence(W, Interval.of(Pe))                         # = I up to rounding: Gershgorin is tight
        mu, nu = -gershgorin_upper(-G), gershgorin_upper(G)
        if not np.all(mu > 0):
            raise ValueError("window_bounds: a metric control point is not positive definite")
        rates.append(np.where(beta <= 0, beta / (2 * up(nu)), up(beta / (2 * down(mu)))))
        col = up(np.sqrt(up(np.sum(up(W * W), axis=1)[:, :n] * (1 + na * 2.0 ** -52))))   # ||W e_i||_2, (N, n)
        factors.append(up(col / down(np.sqrt(down(mu)))[:, None]))
    half_width = np.max(factors, axis=0)
    rate = np.max(rates, axis=0)
    w = defect_bound(loop, reference, nominal, Ti, k, defect_pieces, held=None if law is None else law.u[k])
    w = np.vstack([w, np.zeros((na - n, len(k)))])                                 # (na, N): z_j' = 0
    # omega >= sqrt(w^T P(t) w) over the window: w^T P(t) w is a convex combination of w^T C_i w over
    # the metric's control points (its ends for a linear metric); each bounded by the smaller of
    # |w|^T |C_i| |w| and lambda_max(C_i) ||w||^2
    wt = np.abs(w.T)[..., None]                                                    # (N, n, 1)
    quad = np.max([matmul(np.swapaxes(wt, 1, 2), matmul(np.abs(Pe), wt)).hi[:, 0, 0] for Pe, _ in points], axis=0)
    lam_P = np.max([lambda_max_upper(Interval.of(Pe)) for Pe, _ in points], axis=0)
    norm = up(np.sqrt(up(lam_P)) * up(np.sqrt(up(np.sum(up(w * w), axis=0) * (1 + na * 2.0 ** -52)))))
    defect = np.minimum(norm, up(np.sqrt(up(quad))))
    kr, u0, u1 = reference_piece(reference, nominal.t[k], nominal.t[k + 1])
    _, qd, dqd, _ = reference.over(kr, u0, u1)
    voltage = loop.voltage(X, trail(qd), trail(dqd)).mag().T
    reaction, cop = loop.support_reaction(X, pre)
    F = reaction[:2]
    heel, toe = loop.cop_limits()                                       # the sole's, or DS's support polygon's
    cop_margin = (np.full((len(k), 2), -np.inf) if loop.foot is None else
                  np.stack([(cop + heel).lo, (toe - cop).lo], axis=1))                  # p - (-heel), toe - p
    with np.errstate(divide="ignore"):
        friction = np.where(F.lo[1] > 0, up(F.mag()[0] / np.maximum(down(F.lo[1]), 1e-300)), np.inf)
    reset = None
    if law is not None:                                                 # a sample at the window's end node
        reset = np.ones(len(k))
        at = np.flatnonzero(law.samples[k + 1] & (k + 1 < len(nominal.t) - 1))
        if len(at):
            reset[at] = reset_factors(P, law.P_end, k[at] + 1)
    height, share = loop.swing_height(X), loop.lever_share(X, reaction, cop)
    return WindowBounds(nominal.t[k], rate, defect, half_width, voltage, F.lo[1], friction, cop_margin, height.lo,
                        F.hi[1], height.hi, np.stack([share.lo, share.hi], axis=1), radius, reset)


def _augmented(Jz: Interval, BLz: Interval) -> Interval:
    """[[J0_z, B_z L_z], [0, 0]] (N, 2n, 2n) of the sampled law's flow (:mod:`hybridwalk.tube.sampled`)."""
    N, n = Jz.shape[0], Jz.shape[1]
    lo, hi = np.zeros((N, 2 * n, 2 * n)), np.zeros((N, 2 * n, 2 * n))
    lo[:, :n, :n], hi[:, :n, :n] = Jz.lo, Jz.hi
    lo[:, :n, n:], hi[:, :n, n:] = BLz.lo, BLz.hi
    return Interval(lo, hi)


def propagate(b: WindowBounds, h: np.ndarray, rho0: float) -> tuple[np.ndarray, np.ndarray]:
    """(rho (K+1,), rho_bar (K,)) of item 4, rounded up; with resets (a sampled law) rho_{k+1} is
    multiplied by the reset factor at the end of window k."""
    rho = [float(rho0)]
    grow = _exp_up(np.maximum(b.rate, 0.0) * h)
    step = _exp_up(b.rate * h)
    push = up(up(b.defect * up(h)) * grow)
    reset = np.ones(len(h)) if b.reset is None else b.reset
    for k in range(len(h)):
        rho.append(float(up(reset[k] * up(up(step[k] * rho[-1]) + push[k]))))
    rho = np.array(rho)
    return rho, up(grow * up(rho[:-1] + up(b.defect * up(h))))


def largest_start(b: WindowBounds, h: np.ndarray) -> float:
    """The largest rho_0 (float, rounded down) for which item 5 can hold: rho_bar_k is affine in
    rho_0, rho_bar_k = A_k rho_0 + B_k, and hw_k rho_bar_k < r is needed in every window;
    negative when the defect alone breaks containment."""
    one, _ = propagate(b, h, 1.0)
    zero, zero_bar = propagate(b, h, 0.0)
    _, one_bar = propagate(b, h, 1.0)
    A = one_bar - zero_bar
    with np.errstate(invalid="ignore", over="ignore"):
        limit = (b.radius[None, :] / b.half_width - zero_bar[:, None]) / A[:, None]
    best = float(down(np.min(limit) * (1 - 1e-9)))
    return best if np.isfinite(best) else -1.0          # an infinite growth bound: no start set


def check_funnel(b: WindowBounds, h: np.ndarray, rho0: float, decay: float) -> Funnel:
    """Items 4-5 at the start bound ``rho0``: "certified" when every window's ellipsoid lies in its
    open box, else "not_found" with the first window where it does not; without a start set at
    all, the message gives the longest stretch from the start that has one
    (:func:`longest_prefix`: by how much the stretch is too long)."""
    rho, rho_bar = propagate(b, h, rho0)
    half = up(rho_bar[:, None] * b.half_width)
    inside = half < b.radius[None, :]
    if rho0 > 0 and np.all(inside):
        return Funnel("certified", f"funnel certified over {len(h)} windows from rho_0 = {rho0:.4g}", decay, rho0, b,
                      rho, rho_bar, half)
    if rho0 > 0:
        k = int(np.argmin(np.all(inside, axis=1)))
        return Funnel("not_found", f"window {k} (t = {b.t[k]:.5f} s): the funnel leaves the box", decay, rho0, b,
                      rho, rho_bar, half)
    L, start = longest_prefix(b, h)
    out = int(np.argmax(np.any(up(propagate(b, h, 0.0)[1][:, None] * b.half_width) >= b.radius[None, :], axis=1)))
    why = (f"no start set: even rho_0 = 0 leaves the box in window {out} (t = {b.t[out]:.5f} s; the defect and the "
           f"rate bounds up to {float(b.rate.max()):.3g} 1/s push the funnel out)")
    if L:
        why += (f"; the longest stretch from the start with a funnel is {L} windows, to t = {b.t[L - 1] + h[L - 1]:.5f} s "
                f"(from rho_0 = {start:.4g})")
    return Funnel("not_found", why, decay, rho0, b, rho, rho_bar, half)


def longest_prefix(b: WindowBounds, h: np.ndarray) -> tuple[int, float]:
    """(L, rho_0): the most windows from the start whose funnel has a start set (a shorter
    stretch has fewer conditions, so the length is found by bisection), and that set's
    :func:`largest_start`; (0, 0.0) when not even the first window has one."""
    lo, hi = 0, len(h)
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if largest_start(b.first(mid), h[:mid]) > 0:
            lo = mid
        else:
            hi = mid - 1
    return lo, (largest_start(b.first(lo), h[:lo]) if lo else 0.0)


def deflection_scaling(mode, gains, tau: float = 2.0 ** -7, constants: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(T, T^-1) of z = T^-1 y = (q, s delta, tau q', tau s delta'), s = P / (V K1) per drive
    (a unit of z in the deflection makes the spring torque the position loop makes from one
    radian of error) and the rate scale tau (s), each rounded to a power of two so that T and
    T^-1 are exact inverses; ``constants`` coordinates after them (a DS loop's span in the state,
    :class:`~hybridwalk.tube.closed_loop.ModeLoop`) unscaled (z = y, metres)."""
    n = len(mode.links)
    pow2 = lambda v: 2.0 ** np.round(np.log2(np.asarray(v, float)))  # noqa: E731
    s = pow2(np.asarray(mode.P, float) / (np.asarray(mode.V, float) * np.asarray(gains.K1, float)))
    t = float(pow2(tau))
    Ti = np.diag(np.concatenate([np.ones(n), s, np.full(n, t), t * s, np.ones(constants)]))
    return np.diag(1.0 / np.diag(Ti)), Ti


def nominal_along(loop: ModeLoop, y0: np.ndarray, nodes: np.ndarray) -> HermiteNominal:
    """The nominal: RK4 of the float closed loop from y0 over ``nodes`` (one step per window; a
    design only, its defect is enclosed by :func:`window_bounds`), as the Hermite spline with the
    slopes f(t_k, y_k)."""
    Y = [np.asarray(y0, float)]
    for k in range(len(nodes) - 1):
        Y.append(rk4_step(loop.f, nodes[k], Y[-1], nodes[k + 1] - nodes[k]))
    Y = np.array(Y)
    return HermiteNominal(nodes, Y, loop.f(nodes, Y.T).T)


def refined_nodes(reference: HermiteNominal, first: int, last: int, per_piece: int) -> np.ndarray:
    """``per_piece`` equal windows in each reference piece first..last-1, sharing the reference's
    own nodes exactly (so that no window straddles two pieces)."""
    return np.concatenate([np.linspace(reference.t[j], reference.t[j + 1], per_piece + 1)[:-1]
                           for j in range(first, last)] + [reference.t[last:last + 1]])


def metric_along(loop: ModeLoop, nominal: HermiteNominal, T: np.ndarray, Ti: np.ndarray, decay: float) -> np.ndarray:
    """:func:`lyapunov_metric` along the nominal's Jacobians in z = T^-1 y, at its nodes."""
    A = np.einsum("ij,njk,kl->nil", Ti, loop.jacobian_float(nominal.x.T), T)
    return lyapunov_metric(A, nominal.t, decay)


def stretch_bounds(loop: ModeLoop, reference: HermiteNominal, nominal: HermiteNominal, T: np.ndarray, Ti: np.ndarray,
                   P: np.ndarray, radius: np.ndarray, defect_pieces: int = 1, chunk: int = 100,
                   workers: int = 1, law: SampledLaw | None = None) -> WindowBounds:
    """:func:`window_bounds` of every window of the nominal, ``chunk`` windows at a time, in
    ``workers`` processes (each window's bounds depend on that window alone: the result is the
    same for any number of workers)."""
    K = len(nominal.t) - 1
    chunks = [np.arange(c, min(c + chunk, K)) for c in range(0, K, chunk)]
    with single_threaded_blas():
        return WindowBounds.joined(in_processes(_chunk_bounds, (loop, reference, nominal, T, Ti, P, radius,
                                                                defect_pieces, law), chunks, workers))


def _chunk_bounds(shared: tuple, k: np.ndarray) -> WindowBounds:
    *args, pieces, law = shared
    return window_bounds(*args, k, pieces, law)


#: The box shapes of :func:`funnel`: every scaled coordinate's half-width the same, or fitted to the metric.
BOX_SHAPES = ("fitted", "uniform")


def box_radius(P: np.ndarray, n: int, radius: float, shape: str = "fitted") -> np.ndarray:
    """The box half-widths r (n,) of the scaled coordinates z (item 1 of the module docstring):
    ``uniform``, r_i = ``radius``; ``fitted``, r_i proportional to the metric's half-width factor
    max_k sqrt((P_k^-1)_ii) over its nodes (for the sampled law's (z, z_j) metric, of z), the
    largest r_i = ``radius``, rounded up to 1/64 of it. The ellipsoids are then about as wide as the box in
    every coordinate, where a uniform box is up to four times wider than the funnel in some (and
    the second-order term of the rate bound, item 2, grows with the box, not with the funnel:
    on COMAN's 20 ms stretch at 3e-4, with the sampled law and before the centred forms of
    :mod:`hybridwalk.tube.closed_loop`, the rate bound fell from +8.0 to +0.6 1/s). Any r is sound
    (the checks are over the box r gives); this one is a float choice, recomputed from the stored
    metric by a re-check."""
    if shape not in BOX_SHAPES:
        raise ValueError(f"box shape must be one of {', '.join(BOX_SHAPES)}, got {shape!r}")
    if shape == "uniform":
        return np.full(n, float(radius))
    with single_threaded_blas():
        spread = np.sqrt(np.max(np.linalg.inv(np.asarray(P, float))[:, np.arange(n), np.arange(n)], axis=0))
    return float(radius) * np.ceil(64.0 * spread / spread.max()) / 64.0


def funnel(loop: ModeLoop, reference: HermiteNominal, nominal: HermiteNominal, T: np.ndarray, Ti: np.ndarray,
           radius: np.ndarray | float, decay: float, rho0: float | None = None, chunk: int = 100,
           defect_pieces: int = 1, workers: int = 1, samples: np.ndarray | None = None,
           box: str = "uniform", jump_weight: str = "drift") -> Funnel:
    """The metric of :func:`metric_along` (with ``samples``, the sample nodes of the controller's
    sampling: :func:`hybridwalk.tube.sampled.sampled_law` on zeta = (z, z_j), for a nominal of
    the held law), every window's bounds (:func:`stretch_bounds`), and the funnel check from
    ``rho0`` (default: :func:`largest_start`). When the closed loop does not contract at ``decay``
    along the nominal, the backward Lyapunov DE leaves the positive definite matrices: the decay
    is halved (at most three times; the Funnel's ``decay`` is the one used), then ValueError. The
    metric is rounded to float32 values (:func:`_float32`) before it is checked. ``box``: "uniform"
    (``radius`` an array of half-widths, or one for every coordinate) or "fitted" (``radius`` the
    largest, :func:`box_radius`). ``jump_weight``: the sampled law's metric design
    (:func:`hybridwalk.tube.sampled.held_metric`)."""
    with single_threaded_blas():
        P, law, decay = _designed(loop, reference, nominal, T, Ti, decay, samples, jump_weight)
    n = T.shape[0]
    r = (np.broadcast_to(np.asarray(radius, float), (n,)) if box == "uniform"
         else box_radius(P, n, float(np.max(radius)), box))                # an unknown shape: its ValueError
    b = stretch_bounds(loop, reference, nominal, T, Ti, P, r, defect_pieces, chunk, workers, law)
    h = np.diff(nominal.t)
    start = largest_start(b, h) if rho0 is None else float(rho0)
    return replace(check_funnel(b, h, start, decay), metric=P, law=law)


def _designed(loop: ModeLoop, reference: HermiteNominal, nominal: HermiteNominal, T: np.ndarray, Ti: np.ndarray,
              decay: float, samples: np.ndarray | None, jump_weight: str) -> tuple[np.ndarray, SampledLaw | None, float]:
    """(P, law, decay) of :func:`funnel`'s design: the metric, halving the decay (at most three
    times) until it is positive definite, rounded to float32 values."""
    law = None
    for _ in range(4):
        if samples is None:
            P = metric_along(loop, nominal, T, Ti, decay)
        else:
            P, law = sampled_law(loop, reference, nominal, T, Ti, decay, samples, jump_weight)
            law = replace(law, P_end=_float32(law.P_end))
        P = _float32(P)
        if not (np.all(np.isfinite(P)) and (law is None or np.all(np.isfinite(law.P_end)))):
            raise ValueError("the metric grows beyond float32's range backward along the stretch (shorten the stretch)")
        if all(np.all(np.linalg.eigvalsh(Pk) > 0) for Pk in (P if law is None else np.concatenate([P, law.P_end]))):
            break
        decay /= 2
    else:
        raise ValueError(f"the Lyapunov-DE metric is not positive definite along the nominal even at decay {decay:g} 1/s")
    return P, law, decay


def _float32(P: np.ndarray) -> np.ndarray:
    """The metric rounded to float32 values (kept in float64): what a record stores exactly in a
    quarter of the text (:func:`hybridwalk.records.pack_upper`); any matrix is as good as the check
    of it says."""
    return np.asarray(P, float).astype(np.float32).astype(float)


def sampled_rate(loop: ModeLoop, nominal: HermiteNominal, P: np.ndarray, T: np.ndarray, Ti: np.ndarray,
                 radius: np.ndarray, windows: np.ndarray, samples: int, rng: np.random.Generator) -> np.ndarray:
    """The rate of item 2 at ``samples`` random points of each window's box (random times, both
    ends' metrics; floats): a lower estimate of the worst rate, to compare a bound with (not
    rigorous, never used by a check)."""
    out = []
    for k in windows:
        h = nominal.t[k + 1] - nominal.t[k]
        Pdot = (P[k + 1] - P[k]) / h
        worst = -np.inf
        for _ in range(samples):
            y = nominal(np.array([nominal.t[k] + h * rng.uniform()]))[0] + T @ (radius * rng.uniform(-1, 1, len(radius)))
            Jz = Ti @ loop.jacobian_float(y[:, None])[0] @ T
            for Pe in (P[k], P[k + 1]):
                Li = np.linalg.inv(np.linalg.cholesky(Pe))
                worst = max(worst, np.linalg.eigvalsh(Li @ (Pdot + Jz.T @ Pe + Pe @ Jz) @ Li.T).max() / 2)
        out.append(worst)
    return np.array(out)
