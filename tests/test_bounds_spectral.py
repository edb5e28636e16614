"""Rigorous eigenvalue and norm bounds: against arb eigenvalue balls (python-flint acb_mat.eig),
against each other (Cholesky test, Ostrowski, Gershgorin, interval LDL^T), and against every
member of an interval matrix."""

from __future__ import annotations

import numpy as np
import pytest
from flint import acb_mat, arb, arb_mat, ctx

from hybridwalk.bounds.interval import Interval
from hybridwalk.bounds.spectral import (
    _point_lambda_max_upper, certify_positive_definite, cholesky_completes, gershgorin_upper, lambda_max_below,
    lambda_max_upper, lambda_max_upper_point, lambda_min_lower, norm2_upper, perron_upper,
)

ctx.prec = 200


def _arb_eigs(A: np.ndarray):
    """Rigorous eigenvalue balls of a symmetric float matrix (real parts), from acb_mat.eig."""
    M = acb_mat(arb_mat([[float(v) for v in row] for row in A]))
    return sorted((e.real for e in M.eig()), key=lambda z: float(z.mid()))


@pytest.mark.slow
@pytest.mark.parametrize("n", [1, 2, 3, 6, 12])
def test_lambda_max_upper_is_sound_and_tight(rng, n):
    for _ in range(20):
        X = rng.normal(size=(n, n)) * 10.0 ** rng.uniform(-3, 3)
        A = X + X.T
        if rng.uniform() < 0.3:                                   # clustered top eigenvalues
            Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
            A = Q @ np.diag(np.r_[np.ones(min(n, 2)), rng.normal(size=n - min(n, 2))]) @ Q.T
            A = 0.5 * (A + A.T)
        top = _arb_eigs(A)[-1]
        scale = np.abs(A).sum(axis=1).max()
        for bound in (lambda_max_upper(Interval.of(A)), lambda_max_upper_point(A, rng.normal(size=n))[0],
                      _point_lambda_max_upper(A), gershgorin_upper(Interval.of(A))):
            assert arb(float(bound)) >= top
        assert float(lambda_max_upper(Interval.of(A))) - float(top.mid()) <= 1e-8 * scale
        assert -float(lambda_min_lower(Interval.of(A))) >= float(-_arb_eigs(A)[0].mid()) - 1e-12 * scale


def test_batched_bounds_and_independent_ldl_check(rng):
    """Batched bounds vs numpy, and the interval LDL^T confirms c I - A > 0 at each bound."""
    A = rng.normal(size=(500, 6, 6))
    A = A + np.swapaxes(A, 1, 2)
    ub = lambda_max_upper(Interval.of(A))
    lam = np.linalg.eigvalsh(A)[:, -1]
    assert np.all(ub >= lam) and np.all(ub - lam <= 1e-9 * np.abs(A).sum(-1).max(-1))
    assert certify_positive_definite(Interval.of(ub[:, None, None] * 1.000001 * np.eye(6) - A + 1e-9 * np.eye(6))).all()
    assert not certify_positive_definite(Interval.of((lam[:, None, None] - 1e-6) * np.eye(6) - A)).any()


def test_interval_matrix_bounds_cover_every_member(rng):
    mid = rng.normal(size=(5, 5))
    mid = mid + mid.T
    rad = np.abs(rng.normal(size=(5, 5))) * 0.05
    rad = rad + rad.T
    M = Interval.of(mid - rad, mid + rad)
    ub, lb, nb = float(lambda_max_upper(M)), float(lambda_min_lower(M)), float(norm2_upper(M))
    for _ in range(2000):
        E = rng.uniform(-1, 1, size=(5, 5)) * rad
        E = np.triu(E) + np.triu(E, 1).T
        lam = np.linalg.eigvalsh(mid + E)
        assert lam[-1] <= ub and lam[0] >= lb and np.abs(lam).max() <= nb


@pytest.mark.parametrize("n", [2, 5, 9])
def test_perron_upper(rng, n):
    for _ in range(20):
        A = np.abs(rng.normal(size=(n, n)))
        A[rng.uniform(size=(n, n)) < 0.3] = 0.0
        rho = float(max(abs(complex(e.mid())) for e in acb_mat(arb_mat(A.tolist())).eig()))
        assert perron_upper(A) >= rho * (1 - 1e-12)
    P = np.abs(rng.normal(size=(n, n))) + 0.1
    rho = np.abs(np.linalg.eigvals(P)).max()
    assert perron_upper(P + P.T) <= np.abs(np.linalg.eigvalsh(P + P.T)).max() * (1 + 1e-8)
    assert perron_upper(P) >= rho


def test_cholesky_completes():
    assert cholesky_completes(np.array([[2.0, 1.0], [1.0, 2.0]]))
    assert not cholesky_completes(np.array([[1.0, 2.0], [2.0, 1.0]]))
    assert not cholesky_completes(np.array([[1e-320, 0.0], [0.0, 1.0]]))      # underflow range refused
    assert not cholesky_completes(np.array([[np.nan, 0.0], [0.0, 1.0]]))


def test_non_finite_matrices_are_refused():
    with pytest.raises(ValueError, match="non-finite"):
        lambda_max_upper(Interval.of(np.array([[np.inf]])))
    with pytest.raises(ValueError):
        perron_upper(np.array([[-1.0]]))


def test_lambda_max_below_is_a_sound_threshold_test(rng):
    A = rng.normal(size=(400, 5, 5))
    A = A + np.swapaxes(A, 1, 2)
    lam = np.linalg.eigvalsh(A)[:, -1]
    scale = np.abs(A).sum(-1).max(-1)
    assert lambda_max_below(A, lam + 1e-9 * scale).all()
    assert not lambda_max_below(A, lam - 1e-9 * scale).any()
    assert not lambda_max_below(A, lam + 1e-9 * scale, err=2e-9 * scale).any()


def test_matmul_encloses_every_product_of_members_and_exact_float_products():
    from fractions import Fraction

    from hybridwalk.bounds.spectral import matmul
    rng = np.random.default_rng(5)
    Am, Bm = rng.normal(size=(3, 4, 5)), rng.normal(size=(3, 5, 2))
    Ar, Br = 0.01 * rng.uniform(size=Am.shape), 0.02 * rng.uniform(size=Bm.shape)
    A, B = Interval.of(Am - Ar, Am + Ar), Interval.of(Bm - Br, Bm + Br)
    for left, right in ((A, B), (Am, B), (A, Bm)):
        C = matmul(left, right)
        for _ in range(30):
            a = Am + (Ar * rng.uniform(-1, 1, Am.shape) if isinstance(left, Interval) else 0)
            b = Bm + (Br * rng.uniform(-1, 1, Bm.shape) if isinstance(right, Interval) else 0)
            assert np.all(C.lo <= a @ b) and np.all(a @ b <= C.hi)
    C = matmul(Am[0], Bm[0])                               # floats: the exact rational product inside
    exact = [[sum(Fraction(Am[0][i, k]) * Fraction(Bm[0][k, j]) for k in range(5)) for j in range(2)] for i in range(4)]
    assert all(Fraction(C.lo[i, j]) <= exact[i][j] <= Fraction(C.hi[i, j]) for i in range(4) for j in range(2))
    assert np.max(C.hi - C.lo) < 1e-13
