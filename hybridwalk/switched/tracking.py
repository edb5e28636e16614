"""A bound on the tracking error of the switched closed loop for a moving reference (docs/design.md §7.3).

For a reference q_d(t) with |q_d,k'| <= r (rad/s, every joint) the error e = x - x_eq(q_d(t)) of
mode i obeys, to first order at the walking posture (:mod:`hybridwalk.switched.error_dynamics`),

    e' = A_i e + B_r,i q_d',        B_r,i = -d x_eq,i / d q_d = -[I; d theta_d/d q_d; 0; 0],

and at a switch i -> j it jumps, e+ = G_ij e- + Delta_ij, with Delta_ij the jump of the
equilibrium (:func:`hybridwalk.switched.error_dynamics.jump_enclosure`). With the Lyapunov matrices P_i of a
Geromel-Colaneri dwell-time certificate at dwell times tau_i (:func:`hybridwalk.switched.dwell.dwell_time`):

* per mode, an invariant ellipsoid (:func:`hybridwalk.switched.ellipsoid.invariant_ellipsoid`): the response
  zeta to the reference rate from zero satisfies zeta^T P_i zeta <= r^2 c_i;
* kappa_ij = ||P_j^1/2 G_ij exp(A_i tau_i) P_i^-1/2|| < 1 (the certificate), which bounds every
  stay of length >= tau_i (exp(A_i s) contracts in the P_i-norm); gamma_ij = ||P_j^1/2 G_ij
  P_i^-1/2||; delta_ij = max ||Delta_ij||_P_j over the jump boxes.

With s_k = ||e(t_k+)||_P at the start of the k-th stay (mode i), e(t) = exp(A_i (t - t_k)) e(t_k+)
+ zeta(t), so ||e(t)||_P_i <= s_k + r sqrt(c_i) inside the stay, and at its end

    s_{k+1} <= kappa_ij s_k + gamma_ij r sqrt(c_i) + delta_ij.

The least fixed point s* of s_j = max_i (kappa_ij s_i + b_ij) (it exists when every cycle's
product of kappas is < 1, which the certificate guarantees) bounds every walk that starts within
it, and every walk approaches it geometrically; the joint errors are then
|e_k| <= (s_i* + r sqrt(c_i)) sqrt((P_i^-1)_kk) in mode i. The bound is reported for the rate
alone (Delta = 0), the jumps alone (r = 0) and both. Every matrix inequality behind a number
(the ellipsoid LMI; E^T G^T P_j G E <= kappa^2 P_i; G^T P_j G <= gamma^2 P_i) is re-checked in
floating point with margins and, on request, exactly (rationals; arb for exp).
"""

from __future__ import annotations

from dataclasses import dataclass

import flint
import numpy as np
import scipy.linalg

from hybridwalk.bounds.exact import ARB_PREC, arb_matrix, arb_positive, arb_precision, fmpq_matrix, fmpq_positive, to_fmpq
from hybridwalk.switched.ellipsoid import ellipsoid_exact, ellipsoid_margin, invariant_ellipsoid
from hybridwalk.switched.systems import SwitchedSystem

__all__ = ["TrackingBound", "tracking_bound"]

#: Relative inflation of the float values of kappa and gamma before they are re-checked.
INFLATE = 1e-6


@dataclass(frozen=True)
class TrackingBound:
    """The tracking-error bound (module docstring). Per mode: ``c`` (r = 1), ``alpha``, ``mu``,
    ``margin`` (largest eigenvalue of the ellipsoid LMI); per transition: ``kappa``, ``gamma``,
    ``delta``; fixed points ``s`` per mode for "combined", "rate", "jumps"; ``joint_bound``:
    variant -> mode -> per-coordinate bound (rad) of the link angles; ``physical``: variant ->
    per physical joint, the maximum over the modes."""

    rate: float
    dwell: dict[str, float]
    c: dict[str, float]
    alpha: dict[str, float]
    mu: dict[str, np.ndarray]
    margin: dict[str, float]
    kappa: dict[tuple[str, str], float]
    gamma: dict[tuple[str, str], float]
    delta: dict[tuple[str, str], float]
    s: dict[str, dict[str, float]]
    joint_bound: dict[str, dict[str, np.ndarray]]
    physical: dict[str, np.ndarray]
    verified: bool
    exact: bool | None
    message: str


def _gain(X: np.ndarray, P: np.ndarray) -> float:
    """sqrt(lambda_max(P^-1/2 X P^-1/2)), X symmetric PSD, P > 0."""
    L = np.linalg.cholesky(P)
    Li = scipy.linalg.solve_triangular(L, np.eye(len(P)), lower=True)
    return float(np.sqrt(max(np.linalg.eigvalsh(Li @ X @ Li.T).max(), 0.0)))


def _fixed_point(kappa, b, modes, *, iters: int = 100_000, rtol: float = 1e-12):
    s = dict.fromkeys(modes, 0.0)
    for _ in range(iters):
        new = dict(s)
        for (i, j), k in kappa.items():
            new[j] = max(new[j], k * s[i] + b[(i, j)])
        if all(abs(new[m] - s[m]) <= rtol * max(new[m], 1e-300) for m in modes):
            return new
        s = new
    return None


def tracking_bound(system: SwitchedSystem, P: dict[str, np.ndarray], dwell: dict[str, float],
                   rate_input: dict[str, np.ndarray], jumps: dict[tuple[str, str], object], rate: float,
                   joints: dict[str, np.ndarray], *, exact: bool = False) -> TrackingBound:
    """The bound of the module docstring.

    system     : the nominal switched system (one matrix per mode, resets)
    P, dwell   : a verified dwell-time certificate and the dwell times it certifies
    rate_input : mode -> B_r (n_i x j_i); jumps: transition -> an object with ``bound(P_j)``
    rate       : r (rad/s); joints: mode -> E_i (physical joints x mode joints)
    """
    modes = system.modes
    c, alpha, mu, margin = {}, {}, {}, {}
    problems = []
    done: list[tuple[str, tuple]] = []
    for m in modes:
        A = system.A[m][0]
        same = [k for k, key in done if all(np.array_equal(x, y) for x, y in zip(key, (A, rate_input[m], P[m])))]
        if same:                       # a mirror image with identical matrices: the same numbers
            c[m], alpha[m], mu[m], margin[m] = c[same[0]], alpha[same[0]], mu[same[0]], margin[same[0]]
            continue
        done.append((m, (A, rate_input[m], P[m])))
        cm, am, mm = invariant_ellipsoid(A, rate_input[m], P[m], alphas=3)
        if not np.isfinite(cm):
            problems.append(f"{m}: no invariant ellipsoid for the reference rate")
        c[m], alpha[m], mu[m] = cm, am, mm
        margin[m] = ellipsoid_margin(A, rate_input[m], P[m], am, mm) if np.isfinite(cm) else float("nan")
        if np.isfinite(cm) and not margin[m] <= 0:
            problems.append(f"{m}: ellipsoid LMI margin {margin[m]:.3g} > 0")
    kappa, gamma, delta = {}, {}, {}
    for (i, j), G in system.resets.items():
        E = scipy.linalg.expm(system.A[i][0] * dwell[i])
        GE = G @ E
        k = _gain(GE.T @ P[j] @ GE, P[i]) * (1 + INFLATE)
        g = _gain(G.T @ P[j] @ G, P[i]) * (1 + INFLATE)
        kappa[(i, j)], gamma[(i, j)], delta[(i, j)] = k, g, jumps[(i, j)].bound(P[j])
        for name, X, val in (("kappa", GE.T @ P[j] @ GE, k), ("gamma", G.T @ P[j] @ G, g)):
            lam = float(np.linalg.eigvalsh(X - val ** 2 * P[i]).max())
            if not lam < 0:
                problems.append(f"{name}[{i}->{j}]: largest eigenvalue {lam:.3g}")
        if not k < 1:
            problems.append(f"kappa[{i}->{j}] = {k:.6g} >= 1: the dwell times are not certified")
    variants = {"combined": (rate, 1.0), "rate": (rate, 0.0), "jumps": (0.0, 1.0)}
    s, joint_bound, physical = {}, {}, {}
    for name, (r, jump) in variants.items():
        b = {(i, j): (gamma[(i, j)] * r * np.sqrt(c[i]) if r else 0.0) + jump * delta[(i, j)]
             for (i, j) in system.resets}
        fp = _fixed_point(kappa, b, modes) if not problems else None
        if fp is None:
            problems.append(f"{name}: the switching recursion has no finite fixed point")
            continue
        s[name] = fp
        joint_bound[name] = {}
        phys = np.zeros(next(iter(joints.values())).shape[0])
        for m in modes:
            j = joints[m].shape[1]
            diag = np.diag(np.linalg.inv(P[m]))[:j]
            jb = (fp[m] + r * np.sqrt(c[m])) * np.sqrt(diag)
            joint_bound[name][m] = jb
            phys = np.maximum(phys, np.abs(joints[m]) @ jb)
        physical[name] = phys
    ex = None
    if exact and not problems:
        ex = _exact(system, P, dwell, rate_input, alpha, mu, kappa, gamma)
        if not ex:
            problems.append("exact check failed")
    ok = not problems
    msg = "float checks passed" + ("; exact checks passed" if ex else "") if ok else "; ".join(problems)
    return TrackingBound(rate, dict(dwell), c, alpha, mu, margin, kappa, gamma, delta, s, joint_bound, physical,
                         ok, ex, msg)


def _exact(system, P, dwell, rate_input, alpha, mu, kappa, gamma) -> bool:
    """Rational / arb re-checks of the ellipsoid LMIs and of the kappa, gamma inequalities."""
    for m in system.modes:
        if not ellipsoid_exact(system.A[m][0], rate_input[m], P[m], alpha[m], mu[m]):
            return False
    with arb_precision(ARB_PREC):
        for (i, j), G in system.resets.items():
            Gq, Pj, Pi = fmpq_matrix(G), fmpq_matrix(P[j]), fmpq_matrix(P[i])
            g2 = to_fmpq(gamma[(i, j)]) * to_fmpq(gamma[(i, j)])
            if not fmpq_positive(Pi * g2 - Gq.transpose() * Pj * Gq, semidefinite=True):   # G^T P_j G <= gamma^2 P_i
                return False
            E = (arb_matrix(system.A[i][0]) * flint.arb(dwell[i])).exp()
            GE = arb_matrix(G) * E
            B = GE.transpose() * arb_matrix(P[j]) * GE - arb_matrix(P[i]) * flint.arb(kappa[(i, j)]) ** 2
            if not arb_positive(-B):                                    # E^T G^T P_j G E < kappa^2 P_i
                return False
    return True
