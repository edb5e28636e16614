"""Invariant ellipsoids of x' = A x + B d, |d_k| <= r: bounds on the state under a bounded input.

* :func:`invariant_ellipsoid`: for a given P > 0, alpha and mu >= 0 with
  [[He(P A) + alpha P, P B], [B^T P, -diag(mu)]] <= 0, so V = x^T P x obeys
  V' <= -alpha V + sum(mu) |d|_inf^2 and {V <= sum(mu) / alpha} is invariant.
* :func:`rate_ellipsoid`: the ellipsoid itself searched, in Q = P^-1 (where the coordinate
  bounds sqrt(Q_kk) are linear), to bound chosen coordinates (:class:`RateEllipsoid`).

Both are re-checked in floating point (:func:`ellipsoid_margin`) and, on request, exactly by
rational LDL^T (:func:`ellipsoid_exact`, :func:`rate_ellipsoid_exact`, on
:func:`hybridwalk.bounds.exact.fmpq_positive`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import cvxpy as cp
import numpy as np

from hybridwalk.bounds.exact import fmpq_blocks, fmpq_matrix, fmpq_positive, to_fmpq
from hybridwalk.records import as_lists
from hybridwalk.switched.sdp import (INFEASIBLE, SOLVERS, Attempt, SolverStatus, balancing_scales,
                                     first_verified, solve)
from hybridwalk.switched.systems import SwitchedSystem
from hybridwalk.verdicts import Verdict

__all__ = ["invariant_ellipsoid", "ellipsoid_margin", "ellipsoid_exact", "RateEllipsoid", "rate_ellipsoid",
           "rate_ellipsoid_exact"]


def invariant_ellipsoid(A: np.ndarray, B: np.ndarray, P: np.ndarray, *, alphas: int = 12,
                        solvers: tuple[str, ...] = SOLVERS) -> tuple[float, float, np.ndarray]:
    """For x' = A x + B d, |d_k| <= 1, and a fixed P > 0: (c, alpha, mu) with

        [[He(P A) + alpha P, P B], [B^T P, -diag(mu)]] <= 0,   c = sum(mu) / alpha,

    so V = x^T P x obeys V' <= -alpha V + sum(mu) |d|_inf^2 and {V <= c} is invariant (and
    attracting). alpha is chosen on a grid in (0, 2 beta(P)) to minimise c; mu by an SDP with the
    first of ``solvers`` (a grid point it does not solve is skipped: the grid is the fallback).
    The returned block is checked in floating point by the caller (:func:`ellipsoid_margin`).
    """
    Pi = np.linalg.inv(np.linalg.cholesky(P))
    beta2 = -float(np.linalg.eigvalsh(Pi @ (A.T @ P + P @ A) @ Pi.T).max())  # He(PA) <= -beta2 P
    best = (np.inf, 0.0, np.zeros(B.shape[1]))
    scale = float(np.abs(P).max())
    for a in beta2 * (np.arange(1, alphas + 1) / (alphas + 1)):
        mu = cp.Variable(B.shape[1], nonneg=True)
        blk = cp.bmat([[(A.T @ P + P @ A + a * P) / scale, P @ B / scale], [B.T @ P / scale, -cp.diag(mu)]])
        prob = cp.Problem(cp.Minimize(cp.sum(mu)), [(blk + blk.T) / 2 << 0])
        if solve(prob, solvers[0]) not in ("solved", "inaccurate") or mu.value is None:
            continue
        m = np.maximum(np.asarray(mu.value, float), 0.0) * scale
        m = m * (1 + 1e-6) + 1e-12 * scale           # a little room for the check
        if ellipsoid_margin(A, B, P, a, m) < 0 and m.sum() / a < best[0]:
            best = (float(m.sum() / a), float(a), m)
    return best


def ellipsoid_margin(A: np.ndarray, B: np.ndarray, P: np.ndarray, alpha: float, mu: np.ndarray) -> float:
    """Largest eigenvalue of the invariant-ellipsoid block (<= 0 means the claim holds); its
    scale is that of P."""
    blk = np.block([[A.T @ P + P @ A + alpha * P, P @ B], [B.T @ P, -np.diag(mu)]])
    return float(np.linalg.eigvalsh((blk + blk.T) / 2).max())


def ellipsoid_exact(A: np.ndarray, B: np.ndarray, P: np.ndarray, alpha: float, mu: np.ndarray) -> bool:
    """The invariant-ellipsoid block <= 0, exactly (rational LDL^T)."""
    Aq, Bq, Pq = fmpq_matrix(A), fmpq_matrix(B), fmpq_matrix(P)
    TR = Pq * Bq
    block = fmpq_blocks([[Aq.transpose() * Pq + Pq * Aq + Pq * to_fmpq(alpha), TR],
                         [TR.transpose(), -fmpq_matrix(np.diag(mu))]])
    return fmpq_positive(-block, semidefinite=True)


@dataclass(frozen=True)
class RateEllipsoid:
    """Invariant ellipsoid {e^T Q^-1 e <= r^2 sum(mu) / alpha} of x' = A x + B d, |d_k| <= r:

        [[Q A^T + A Q + alpha Q, B], [B^T, -diag(mu)]] <= 0,   Q > 0

    (the congruence of the P = Q^-1 form of :func:`invariant_ellipsoid`), so
    |x_k(t)| <= r sqrt(Q_kk sum(mu) / alpha) for all t once inside (and asymptotically from
    anywhere). ``bound``: that number per coordinate for r = 1; ``margin``: largest eigenvalue of
    the block (<= 0) relative to its norm; ``exact``: rational LDL^T of Q and of -block (None:
    not run). ``verdict``: "certified" (the checks passed), "check_failed", "not_found" (the
    solver reports the SDP infeasible) or "solver_error" (no answer)."""

    Q: np.ndarray = field(repr=False)
    alpha: float
    mu: np.ndarray
    bound: np.ndarray
    margin: float
    verdict: Verdict
    exact: bool | None
    solver_status: SolverStatus
    message: str

    @property
    def verified(self) -> bool:
        return self.verdict == "certified"

    def to_record(self, rate: float) -> dict[str, Any]:
        """As plain data for certificate.json, with the joint bounds for the input bound r = ``rate``."""
        return {"verified": self.verified, "exact": self.exact, "message": self.message,
                "solver_status": self.solver_status, "alpha": self.alpha, "mu": as_lists(self.mu),
                "Q": as_lists(self.Q), "relative_margin": self.margin, "bound_per_rate": as_lists(self.bound),
                "bound": as_lists(self.bound * rate)}


def rate_ellipsoid(A: np.ndarray, B: np.ndarray, coordinates: int, *, alpha: float | None = None,
                   blocks: tuple[int, ...] | None = None, exact: bool = False,
                   solvers: tuple[str, ...] = SOLVERS) -> RateEllipsoid:
    """The invariant ellipsoid minimising max_k Q_kk over the first ``coordinates`` states (the
    link angles), for a decay rate alpha (default: the spectral abscissa |max Re lambda(A)|),
    normalised by sum(mu) <= alpha. One SDP in balanced coordinates (``blocks``: sizes of state
    blocks that share one scale, e.g. (positions, rates) of a mechanical state: the geometric
    mean of their balanced scales, which conditions this SDP better than per-state scales); the
    result is re-checked, and the next of ``solvers`` tried when it fails."""
    scales, _ = balancing_scales(SwitchedSystem({"m": (A,)}, {}))
    s = scales["m"]
    if blocks is not None:
        edges = np.cumsum((0,) + tuple(blocks))
        s = np.concatenate([np.full(b - a, 2.0 ** np.round(np.log2(s[a:b]).mean())) for a, b in zip(edges, edges[1:])])
    As, Bs = A * s[None, :] / s[:, None], B / s[:, None]
    a = float(-np.linalg.eigvals(A).real.max()) if alpha is None else float(alpha)
    n, k = A.shape[0], B.shape[1]
    outcomes: list[RateEllipsoid] = []

    def attempt(solver: str) -> Attempt:
        Q, mu, t = cp.Variable((n, n), symmetric=True), cp.Variable(k, nonneg=True), cp.Variable()
        blk = cp.bmat([[Q @ As.T + As @ Q + a * Q, Bs], [Bs.T, -cp.diag(mu)]])
        cons = [(blk + blk.T) / 2 << 0, cp.sum(mu) <= a] + [Q[i, i] * s[i] ** 2 <= t for i in range(coordinates)]
        status = solve(cp.Problem(cp.Minimize(t), cons), solver)
        if Q.value is None or mu.value is None:
            outcomes.append(RateEllipsoid(np.zeros((n, n)), a, np.zeros(k), np.full(coordinates, np.inf), np.inf,
                                          "not_found" if status in INFEASIBLE else "solver_error", None, status,
                                          f"no ellipsoid ({solver}: {status})"))
            return Attempt(solver, status, False)
        Qu = s[:, None] * ((Q.value + Q.value.T) / 2) * s[None, :]
        m = np.maximum(np.asarray(mu.value, float), 0.0)
        m = m * (1 + 1e-6) + 1e-9 * max(m.max(), 1e-300)          # room for the check
        block = np.block([[Qu @ A.T + A @ Qu + a * Qu, B], [B.T, -np.diag(m)]])
        lam = float(np.linalg.eigvalsh((block + block.T) / 2).max())
        rel = lam / max(np.linalg.norm(block, 2), 1e-300)
        pd = bool(np.linalg.eigvalsh(Qu).min() > 0)
        ok = pd and lam <= 0
        ex = rate_ellipsoid_exact(A, B, Qu, a, m) if exact and ok else None
        ok = ok and ex is not False
        bound = np.sqrt(np.diag(Qu)[:coordinates] * m.sum() / a)
        msg = ("float" + (" and exact" if ex else "") + " checks passed") if ok else \
            f"check failed (largest eigenvalue {lam:.3g}, Q > 0: {pd}, exact: {ex})"
        outcomes.append(RateEllipsoid(Qu, a, m, bound, rel, "certified" if ok else "check_failed", ex, status, msg))
        return Attempt(solver, status, True, outcomes[-1] if ok else None)

    first_verified(attempt, solvers, INFEASIBLE)
    return outcomes[-1]


def rate_ellipsoid_exact(A: np.ndarray, B: np.ndarray, Q: np.ndarray, alpha: float, mu: np.ndarray) -> bool:
    """Exactly: Q > 0 and [[Q A^T + A Q + alpha Q, B], [B^T, -diag(mu)]] <= 0 (rational LDL^T)."""
    Aq, Bq, Qq = fmpq_matrix(A), fmpq_matrix(B), fmpq_matrix(Q)
    block = fmpq_blocks([[Qq * Aq.transpose() + Aq * Qq + Qq * to_fmpq(alpha), Bq],
                         [Bq.transpose(), -fmpq_matrix(np.diag(mu))]])
    return fmpq_positive(Qq) and fmpq_positive(-block, semidefinite=True)
