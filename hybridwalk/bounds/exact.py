"""Exact rational checks of positive definiteness (python-flint ``fmpq``).

Every IEEE double is a rational number, so a float matrix can be tested *exactly*: the LDL^T
factorisation without pivoting of a symmetric matrix exists with all pivots d_k > 0 if and only
if the matrix is positive definite (Sylvester's criterion on the leading minors). The pivots are
computed in exact rational arithmetic, so the verdict has no rounding error at all.

>>> import numpy as np
>>> is_positive_definite(np.array([[2.0, 1.0], [1.0, 2.0]]))
True
>>> certified_min_eigenvalue(np.array([[2.0, 1.0], [1.0, 2.0]])) <= 1.0
True
"""

from __future__ import annotations

from typing import Callable

import flint
import numpy as np

__all__ = ["to_fmpq", "ldl_pivots", "is_positive_definite", "certified_lower_bound", "certified_min_eigenvalue"]


def to_fmpq(x: float) -> flint.fmpq:
    """The exact rational value of a finite double."""
    num, den = float(x).as_integer_ratio()
    return flint.fmpq(num, den)


def ldl_pivots(A: np.ndarray, shift: float = 0.0) -> list[flint.fmpq] | None:
    """Exact pivots of LDL^T of (A + A^T)/2 - shift I, or None at the first non-positive pivot."""
    A = np.asarray(A, dtype=float)
    n = A.shape[0]
    if A.shape != (n, n) or not np.all(np.isfinite(A)):
        raise ValueError(f"need a finite square matrix, got shape {A.shape}")
    half = flint.fmpq(1, 2)
    s = to_fmpq(shift)
    W = [[(to_fmpq(A[i, j]) + to_fmpq(A[j, i])) * half - (s if i == j else 0) for j in range(n)] for i in range(n)]
    pivots = []
    for k in range(n):
        d = W[k][k]
        if d <= 0:
            return None
        pivots.append(d)
        row_k = W[k]
        for i in range(k + 1, n):
            if W[i][k] == 0:
                continue
            f = W[i][k] / d
            row_i = W[i]
            for j in range(k + 1, n):
                row_i[j] -= f * row_k[j]
    return pivots


def is_positive_definite(A: np.ndarray, shift: float = 0.0) -> bool:
    """Exactly: is the symmetric part of A minus ``shift`` I positive definite?"""
    return ldl_pivots(A, shift) is not None


def certified_lower_bound(estimate: float, holds: Callable[[float], bool], step: float, tries: int = 60) -> float:
    """The first c = estimate - step 4^k (k = 0, 1, ...) for which the exact test ``holds(c)``
    passes (e.g. "sym A - c I is positive definite": then lambda_min > c is proven)."""
    for _ in range(tries):
        c = estimate - step
        if holds(c):
            return c
        step *= 4.0
    raise ArithmeticError("could not certify a lower bound")


def certified_min_eigenvalue(A: np.ndarray, *, rel: float = 1e-9) -> float:
    """A float c with lambda_min(sym A) > c proven exactly (sym A - c I is positive definite).

    c starts just below the floating-point estimate and moves down until the exact test passes.
    """
    A = np.asarray(A, dtype=float)
    lam = float(np.linalg.eigvalsh((A + A.T) / 2).min())
    try:
        return certified_lower_bound(lam, lambda c: is_positive_definite(A, c), rel * max(abs(lam), 1.0))
    except ArithmeticError:
        raise ArithmeticError("could not certify a lower bound of the smallest eigenvalue") from None
