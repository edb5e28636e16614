"""The exact kernel (hybridwalk.bounds.exact): rational and ball LDL^T against numpy's spectra."""

from __future__ import annotations

import numpy as np
import pytest
from hybridwalk.bounds.exact import (ARB_PREC, arb_matrix, arb_positive, arb_precision, certified_min_eigenvalue,
                                     fmpq_blocks, fmpq_matrix, fmpq_positive, is_positive_definite, ldl_pivots)


def _random(rng, n: int, kind: str) -> np.ndarray:
    """A symmetric matrix with eigenvalues well away from 0 (pd, indefinite), or exactly singular
    PSD with integer entries (semidefinite: X X^T, X n x (n-1), so rounding cannot blur it)."""
    if kind == "semidefinite":
        X = rng.integers(-3, 4, size=(n, n - 1)).astype(float)
        return X @ X.T
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    lam = rng.uniform(0.5, 2.0, n) * (1 if kind == "pd" else np.where(np.arange(n) % 2, -1, 1))
    return (Q * lam) @ Q.T


@pytest.mark.parametrize("kind", ["pd", "indefinite", "semidefinite"])
def test_fmpq_and_arb_agree_with_the_spectrum(rng, kind):
    for n in (1, 2, 4, 7):
        if kind != "pd" and n == 1:            # a 1 x 1 matrix is neither indefinite nor singular here
            continue
        for _ in range(5):
            S = _random(rng, n, kind)
            lam = np.linalg.eigvalsh(S)
            with arb_precision(ARB_PREC):
                pd = (fmpq_positive(fmpq_matrix(S)), arb_positive(arb_matrix(S)))
                psd = (fmpq_positive(fmpq_matrix(S), semidefinite=True),
                       arb_positive(arb_matrix(S), semidefinite=True))
            if kind == "pd":
                assert pd == (True, True) and psd == (True, True) and lam.min() > 0
            elif kind == "indefinite":
                assert pd == (False, False) and psd == (False, False) and lam.min() < 0
            else:
                # singular: never definite; PSD exactly (rationals); balls prove PSD only where
                # every zero pivot comes out exactly zero, so they may not decide, never contradict
                assert pd == (False, False) and psd[0] is True and psd[1] <= psd[0]


@pytest.mark.slow
def test_a_matrix_negative_by_1e14_is_rejected_although_numpy_says_pd(rng):
    """M = X X^T (integers, exactly singular), then 1e-14 off one diagonal entry: v^T S v < 0 for
    M's null vector v, so S is indefinite exactly; numpy's eigvalsh, within its rounding error
    eps ||S||, can still report every eigenvalue positive. The exact kernel never does."""
    fooled = 0
    for _ in range(400):
        X = rng.integers(-3, 4, size=(4, 3)).astype(float)
        S = X @ X.T
        v = np.linalg.svd(X.T)[2][-1]
        k = int(np.argmax(np.abs(v)))
        S[k, k] -= 1e-14
        assert S[k, k] < (X @ X.T)[k, k]                     # the shift survived rounding
        assert not fmpq_positive(fmpq_matrix(S)) and not fmpq_positive(fmpq_matrix(S), semidefinite=True)
        assert not arb_positive(arb_matrix(S)) and not arb_positive(arb_matrix(S), semidefinite=True)
        assert not is_positive_definite(S)
        fooled += bool(np.linalg.eigvalsh(S).min() > 0)
    assert fooled > 0, "expected numpy to call some of these positive definite"


def test_the_characteristic_polynomial_decides_as_the_rational_ldl(rng):
    """fmpq_positive (signs of det(t I - sym(S)), in integers) against the rational LDL^T pivots
    (ldl_pivots) on non-symmetric matrices of mixed magnitudes and on the boundary: an exactly
    singular PSD matrix shifted by +-2^-40 (and 0) on the diagonal."""
    for n in (2, 5, 9, 24):
        for _ in range(4):
            A = rng.normal(size=(n, n)) * 10.0 ** rng.integers(-6, 6, size=(n, n))
            A = A @ A.T + rng.normal(size=(n, n)) * 1e-3 + np.diag(rng.uniform(-1, 1, n))
            assert fmpq_positive(fmpq_matrix(A)) == (ldl_pivots(A) is not None)
        X = rng.integers(-3, 4, size=(n, n - 1)).astype(float)
        for shift, pd, psd in ((2.0 ** -40, True, True), (0.0, False, True), (-(2.0 ** -40), False, False)):
            S = X @ X.T + shift * np.eye(n)
            assert (fmpq_positive(fmpq_matrix(S)), fmpq_positive(fmpq_matrix(S), semidefinite=True)) == (pd, psd)
            assert (ldl_pivots(S) is not None) == pd


def test_semidefinite_flag_on_exact_zeros():
    Z = np.zeros((3, 3))
    assert fmpq_positive(fmpq_matrix(Z), semidefinite=True) and not fmpq_positive(fmpq_matrix(Z))
    assert arb_positive(arb_matrix(Z), semidefinite=True) and not arb_positive(arb_matrix(Z))
    K = np.array([[0.0, 1.0], [1.0, 0.0]])        # zero pivot with a nonzero row: indefinite
    assert not fmpq_positive(fmpq_matrix(K), semidefinite=True)
    assert not arb_positive(arb_matrix(K), semidefinite=True)


def test_blocks_and_certified_eigenvalue():
    A, B = fmpq_matrix([[1.0, 2.0], [3.0, 4.0]]), fmpq_matrix([[5.0], [6.0]])
    M = fmpq_blocks([[A, B], [B.transpose(), fmpq_matrix([[7.0]])]])
    assert M.nrows() == 3 and M[0, 2] == 5 and M[2, 1] == 6 and M[2, 2] == 7
    S = np.array([[2.0, 1.0], [1.0, 2.0]])
    c = certified_min_eigenvalue(S)
    assert c <= 1.0 and is_positive_definite(S, c) and not is_positive_definite(S, 1.0)
