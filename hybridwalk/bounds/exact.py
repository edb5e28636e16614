"""Exact checks of positive (semi)definiteness: in rationals (python-flint ``fmpq``: LDL^T, or the
signs of the characteristic polynomial) and LDL^T in ball arithmetic (``arb``), the one kernel
every exact check of the package runs on.

Every IEEE double is a rational number, so a float matrix can be tested *exactly*: the LDL^T
factorisation without pivoting of a symmetric matrix S exists with all pivots d_k > 0 if and only
if S is positive definite (Sylvester's criterion on the leading minors). For positive
*semi*definiteness a zero pivot is allowed when its whole remaining row is zero (then that row
and column of S are zero after the elimination so far, and the rest is tested alone); a negative
pivot, or a zero pivot with a nonzero row, refutes it. In rationals the pivots are exact, so the
verdict has no rounding error at all. In ball arithmetic (a matrix enclosing, e.g., exp(A T))
every pivot's ball must be strictly positive, so the verdict holds for every matrix in the
enclosure; semidefiniteness admits only pivots that are exactly zero (radius 0).

:func:`fmpq_positive` decides the same question for a rational matrix without factorising it
(FLINT computes it in C, about ten times faster than the rational LDL^T in Python): a symmetric
S has real eigenvalues l_1..l_n, and det(t I - S) = sum_j (-1)^j e_j t^(n-j) with e_j the
elementary symmetric polynomials of the l_i (e_0 = 1). If every l_i >= 0, every e_j >= 0;
conversely, if every e_j >= 0 then (-1)^n det(-s I - S) = sum_j e_j s^(n-j) >= s^n > 0 for s > 0,
so no eigenvalue is negative: S >= 0 if and only if every e_j >= 0, and S > 0 if and only if
every e_j > 0 (e_n = det S > 0 excludes a zero eigenvalue). The polynomial is computed exactly,
in integers: S times the positive common denominator of its entries.

>>> import numpy as np
>>> is_positive_definite(np.array([[2.0, 1.0], [1.0, 2.0]]))
True
>>> fmpq_positive(fmpq_matrix([[1.0, 1.0], [1.0, 1.0]]), semidefinite=True)
True
>>> arb_positive(arb_matrix([[1.0, 1.0], [1.0, 1.0]]))
False
>>> certified_min_eigenvalue(np.array([[2.0, 1.0], [1.0, 2.0]])) <= 1.0
True
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Sequence
from typing import Callable

import flint
import numpy as np

__all__ = ["ARB_PREC", "to_fmpq", "fmpq_matrix", "fmpq_blocks", "arb_blocks", "arb_matrix", "arb_precision", "fmpq_positive",
           "arb_positive", "ldl_pivots", "is_positive_definite", "certified_lower_bound", "certified_min_eigenvalue"]

#: Ball-arithmetic precision (bits) of the exact checks that need arb (e.g. enclosures of exp(A T)).
ARB_PREC = 128


def to_fmpq(x: float) -> flint.fmpq:
    """The exact rational value of a finite double."""
    num, den = float(x).as_integer_ratio()
    return flint.fmpq(num, den)


def fmpq_matrix(A: np.ndarray | Sequence) -> flint.fmpq_mat:
    """A float matrix (or vector, as one row) as the exact rational matrix of its entries."""
    A = np.atleast_2d(np.asarray(A, float))
    return flint.fmpq_mat([[to_fmpq(x) for x in row] for row in A])


def _block_rows(blocks: Sequence[Sequence]) -> list[list]:
    rows = []
    for block_row in blocks:
        for i in range(block_row[0].nrows()):
            rows.append([B[i, j] for B in block_row for j in range(B.ncols())])
    return rows


def fmpq_blocks(blocks: Sequence[Sequence[flint.fmpq_mat]]) -> flint.fmpq_mat:
    """The block matrix [[B_11, B_12, ...], [B_21, ...], ...] of rational matrices (exact)."""
    return flint.fmpq_mat(_block_rows(blocks))


def arb_blocks(blocks: Sequence[Sequence[flint.arb_mat]]) -> flint.arb_mat:
    """The block matrix [[B_11, B_12, ...], [B_21, ...], ...] of ball matrices (the balls kept)."""
    return flint.arb_mat(_block_rows(blocks))


def arb_matrix(A: np.ndarray | Sequence) -> flint.arb_mat:
    """A float matrix as an arb_mat of exact balls (every binary64 number is a dyadic rational)."""
    return flint.arb_mat(np.atleast_2d(np.asarray(A, float)).tolist())


@contextlib.contextmanager
def arb_precision(bits: int = ARB_PREC) -> Iterator[None]:
    """Run a block with python-flint's working precision at ``bits`` (restored afterwards)."""
    old = flint.ctx.prec
    flint.ctx.prec = bits
    try:
        yield
    finally:
        flint.ctx.prec = old


def _ldl(W: list[list], semidefinite: bool, is_zero: Callable[[object], bool]) -> list | None:
    """Pivots of LDL^T without pivoting of the symmetric W (list of rows, modified in place), or
    None as soon as a pivot refutes (semi)definiteness (module docstring). ``is_zero``: is an entry
    exactly zero (rationals: == 0; balls: exact zero)."""
    n = len(W)
    pivots = []
    for k in range(n):
        d = W[k][k]
        rest = range(k + 1, n)
        if semidefinite and is_zero(d):
            if not all(is_zero(W[k][j]) for j in rest):
                return None
            pivots.append(d)
            continue
        if not d > 0:
            return None
        pivots.append(d)
        row_k = W[k]
        for i in rest:
            if is_zero(W[i][k]):
                continue
            f = W[i][k] / d
            row_i = W[i]
            for j in rest:
                row_i[j] -= f * row_k[j]
    return pivots


def _symmetric_part(S) -> list[list]:
    n = S.nrows()
    return [[(S[i, j] + S[j, i]) / 2 for j in range(n)] for i in range(n)]


def fmpq_positive(S: flint.fmpq_mat, *, semidefinite: bool = False) -> bool:
    """Exactly: is sym(S) = (S + S^T)/2 positive definite (positive semidefinite with
    ``semidefinite``)? By the signs of its characteristic polynomial, in integers (module
    docstring): the same verdict as the rational LDL^T, computed by FLINT in C."""
    Z, d = ((S + S.transpose()) / 2).numer_denom()   # sym(S) = Z / d, d > 0: the same signs
    c = Z.charpoly().coeffs()                        # det(t I - Z) = sum_k c[k] t^k
    n = len(c) - 1
    e = [c[n - j] if j % 2 == 0 else -c[n - j] for j in range(n + 1)]   # e_j(eigenvalues) = (-1)^j c[n - j]
    return all(v >= 0 for v in e) if semidefinite else all(v > 0 for v in e)


def arb_positive(S: flint.arb_mat, *, semidefinite: bool = False) -> bool:
    """Rigorously, for every matrix in the ball matrix S: is its symmetric part positive definite
    (semidefinite with ``semidefinite``)? LDL^T in ball arithmetic, every pivot's ball > 0 (or,
    for semidefinite, exactly 0 with an exactly zero remaining row)."""
    return _ldl(_symmetric_part(S), semidefinite, lambda x: x.is_exact() and x == 0) is not None


def ldl_pivots(A: np.ndarray, shift: float = 0.0) -> list[flint.fmpq] | None:
    """Exact pivots of LDL^T of (A + A^T)/2 - shift I, or None at the first non-positive pivot."""
    A = np.asarray(A, dtype=float)
    n = A.shape[0]
    if A.shape != (n, n) or not np.all(np.isfinite(A)):
        raise ValueError(f"need a finite square matrix, got shape {A.shape}")
    S = fmpq_matrix(A) - flint.fmpq_mat(n, n, [to_fmpq(shift) if i == j else 0 for i in range(n) for j in range(n)])
    return _ldl(_symmetric_part(S), False, lambda x: x == 0)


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
