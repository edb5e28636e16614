"""Enclosures of linear systems with interval data (the funnel's q'' solves, issue 14)."""

from __future__ import annotations

import numpy as np

from hybridwalk.bounds.interval import Interval, down, up
from hybridwalk.bounds.spectral import matmul

__all__ = ["solve_enclosure"]


def solve_enclosure(M: Interval, B: Interval) -> Interval:
    """An enclosure of {M^-1 B : M in [M], B in [B]} for batches (N, n, n) and (N, n, m).

    With R = mid(M)^-1 (floats, any approximation) and E = I - R [M] (enclosed), if
    beta = || |E| ||_inf < 1 then every M in [M] is invertible and, for each column b of B,
    e = M^-1 b - R b satisfies e = E (R b + e), so ||e||_inf <= ||E R b||_inf / (1 - beta):
    M^-1 B lies in R [B] + [-delta, delta] with delta the column norms of E (R [B]) over
    (1 - beta), rounded up. Raises ValueError when beta >= 1 (the box is too wide to prove M
    invertible this way)."""
    Mm, _ = M.mid_rad()
    R = np.linalg.inv(Mm)
    n = Mm.shape[-1]
    RM = matmul(R, M)
    eye = np.eye(n)
    E = Interval(eye - RM.hi, eye - RM.lo)
    beta = up(np.sum(E.mag(), axis=-1) * (1.0 + 4 * n * 2.0 ** -53)).max(axis=-1)
    if not np.all(beta < 1.0):
        raise ValueError(f"solve_enclosure: ||I - R M||_inf reaches {float(beta.max()):.3g} >= 1 over the box "
                         "(too wide to prove M invertible; use smaller boxes)")
    X0 = matmul(R, B)
    delta = up(matmul(E, X0).mag().max(axis=-2) * (1.0 + 4 * n * 2.0 ** -53) / (1.0 - beta)[:, None])
    delta = up(delta * (1.0 + 2.0 ** -50))
    return Interval(down(X0.lo - delta[:, None, :]), up(X0.hi + delta[:, None, :]))
