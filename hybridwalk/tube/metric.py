"""The funnel's metric: P(t) from the backward Lyapunov differential equation (issue 14).

A design in floats, never trusted: :mod:`hybridwalk.tube.funnel` checks whatever matrices it is
given, window by window, with outward rounding. Along A(t) (linear between nodes),

    -P' = (A + lam I)^T P + P (A + lam I) + Q,

integrated backward by classical Runge-Kutta substeps. With resets (a sampled-data law, the state
augmented by the held sample, :mod:`hybridwalk.tube.sampled`) the metric jumps at the sample
nodes: P(t_j-) = jump(P(t_j+)), so that the reset z_j := z does not increase V.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import scipy.linalg as sl

__all__ = ["lyapunov_metric"]


def lyapunov_metric(A: np.ndarray, t: np.ndarray, decay: float, Q: np.ndarray | None = None,
                    substeps: int = 10, *, samples: np.ndarray | None = None,
                    jump: Callable[[np.ndarray], np.ndarray] | None = None,
                    terminal: np.ndarray | None = None) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """P_k (K+1, n, n) along A (K+1, n, n) at the nodes t, integrated backward from ``terminal``
    (default: the algebraic solution of A at the last node, which needs A + lam I Hurwitz).

    With ``samples`` (K+1,) bool and ``jump``: (P+, P-), the values just after and just before
    each node (equal where no sample; P- = jump(P+) at a sample node, the last node's P- is the
    terminal value itself)."""
    n = A.shape[-1]
    Q = np.eye(n) if Q is None else Q
    shift = decay * np.eye(n)
    if terminal is None:
        P = sl.solve_continuous_lyapunov((A[-1] + shift).T, -Q)
    else:
        P = np.asarray(terminal, float)
    P = 0.5 * (P + P.T)
    plus, minus = [P], [P]
    for k in range(len(t) - 1, 0, -1):
        dt = (t[k] - t[k - 1]) / substeps
        A_at = lambda s: A[k] + (A[k - 1] - A[k]) * s + shift  # noqa: E731   s: the backward fraction
        rhs = lambda X, Aj: Aj.T @ X + X @ Aj + Q  # noqa: E731               -P' (backward: + dt)
        for j in range(substeps):
            a, m, b = A_at(j / substeps), A_at((j + 0.5) / substeps), A_at((j + 1) / substeps)
            k1 = rhs(P, a)
            k2 = rhs(P + dt / 2 * k1, m)
            k3 = rhs(P + dt / 2 * k2, m)
            P = P + dt / 6 * (k1 + 2 * k2 + 2 * k3 + rhs(P + dt * k3, b))
        P = 0.5 * (P + P.T)
        plus.append(P)
        if samples is not None and samples[k - 1] and k > 1:
            P = jump(P)
        minus.append(P)
    if samples is None:
        return np.array(plus[::-1])
    return np.array(plus[::-1]), np.array(minus[::-1])
