"""Rigorous bounds of eigenvalues and norms of symmetric (interval) matrices, batched over numpy.

Floats are exact inputs; how each bound is made sound:

* **Positive definiteness** (:func:`certify_positive_definite`): the exact LDL^T factorisation of
  every symmetric matrix in an interval matrix is carried out in interval arithmetic (right-looking
  Schur updates S_ik -= S_ij S_kj / S_jj). By the inclusion property each exact pivot lies in its
  interval pivot; if every interval pivot has a positive lower end, every exact pivot is positive,
  so the factorisation exists with D > 0 and the matrix is positive definite.
* **Eigenvalue bounds** (:func:`lambda_max_upper`): a float estimate e of lambda_max(A) (power
  iteration or eigh; not trusted) gives the candidate c' = e + 1e-12 ||A||_inf (then 1e-9 and
  1e-5 where the test below fails), and floating-point
  Cholesky of At = fl(c' I - A) is run. If it completes, Higham's backward error bound
  (*Accuracy and Stability of Numerical Algorithms*, Thm 10.3) with Rump's trace argument
  (BIT 46, 2006) gives c' I - A >= -(gamma' tr(At) + u max At_ii) I, gamma' =
  gamma_{n+1} / (1 - gamma_{n+1}); so lambda_max(A) <= c' + gamma' tr(At) + u max At_ii, rounded
  up. Underflow is excluded by requiring every nonzero Cholesky entry to lie in [2^-500, 2^500].
  Where Cholesky fails, a second method: X = eigh(A) gives Y = X^T A X; by Ostrowski's theorem
  lambda_max(A) = lambda_max(Y) / theta with theta in the range of lambda(X^T X), which lies within
  ||X^T X - I||_inf of 1; Y (nearly diagonal) is bounded by its Gershgorin discs, the float matrix
  products enclosed by the a-priori bound |fl(A B) - A B| <= gamma_k |A| |B| + k eta (Higham §3.5,
  any summation order, with or without FMA). Gershgorin on A is the last resort. The radius of
  an interval matrix adds its largest row sum (Weyl). :func:`certify_positive_definite` (interval
  LDL^T) is a third, independent check used by the tests.
* **Spectral radius of a nonnegative matrix** (:func:`perron_upper`): Collatz-Wielandt,
  rho(M) <= max_i (M x)_i / x_i for any x > 0 (rho is at most the norm ||D^-1 M D||_inf with
  D = diag(x)); x is a float estimate of the Perron vector, and M x and the ratios are rounded up.
* **Spectral norm of an interval matrix** (:func:`norm2_upper`): the smaller of
  max(|lambda|(mid)) + rho(rad) (Weyl: ||M||_2 <= ||mid||_2 + ||M - mid||_2 <= ||mid||_2 + rho(rad))
  and rho(mag) (||M||_2 <= || |M| ||_2 <= ||mag||_2 = rho(mag), mag = entrywise max |M_ij|).

The only numpy reductions (``@``, ``sum``) on the rigorous side are covered by a-priori error
bounds (``_mm``, ``_rowsum_upper``: gamma_k with k the number of terms, any summation order);
every elementwise step on a bound is rounded up with ``np.nextafter``.

>>> A = np.array([[2.0, 1.0], [1.0, 2.0]])                        # eigenvalues 1 and 3
>>> b = float(lambda_max_upper(Interval.of(A)))
>>> 3.0 <= b <= 3.0 + 1e-10
True
"""

from __future__ import annotations

import numpy as np

from hybridwalk.bounds.interval import Interval, down, up

__all__ = [
    "certify_positive_definite", "cholesky_completes", "lambda_max_below", "lambda_max_upper",
    "lambda_max_upper_point", "lambda_min_lower", "top_eigen_estimate", "gershgorin_upper",
    "perron_upper", "norm2_upper", "matmul",
]


def certify_positive_definite(M: Interval) -> np.ndarray:
    """True where every symmetric matrix in the interval matrix M (..., n, n) is positive definite.

    Interval LDL^T: the entries M_ij with i >= j define the symmetric matrix. False means "not
    certified", not "indefinite".

    >>> A = Interval.of(np.array([[2.0, 1.0], [1.0, 2.0]]))
    >>> bool(certify_positive_definite(A)), bool(certify_positive_definite(-A))
    (True, False)
    """
    lo = np.array(np.broadcast_to(M.lo, M.shape), dtype=float)
    hi = np.array(np.broadcast_to(M.hi, M.shape), dtype=float)
    n = lo.shape[-1]
    iu = np.triu_indices(n, 1)
    lo[..., iu[0], iu[1]] = lo[..., iu[1], iu[0]]   # symmetrise from the lower triangle
    hi[..., iu[0], iu[1]] = hi[..., iu[1], iu[0]]
    S = Interval(lo, hi)
    ok = np.ones(lo.shape[:-2], dtype=bool)
    for j in range(n):
        p = S[..., 0, 0]
        ok &= p.lo > 0.0
        if j == n - 1:
            break
        good = p.lo > 0.0          # where a pivot failed the rest is irrelevant: divide by 1
        p = Interval(np.where(good, p.lo, 1.0)[..., None, None], np.where(good, p.hi, 1.0)[..., None, None])
        col = S[..., 1:, 0]
        outer = Interval(col.lo[..., :, None], col.hi[..., :, None]) * Interval(col.lo[..., None, :], col.hi[..., None, :])
        sq = col.square()
        k = np.arange(n - j - 1)
        outer.lo[..., k, k], outer.hi[..., k, k] = sq.lo, sq.hi
        S = S[..., 1:, 1:] - outer / p
    return ok


def _symmetrised(M: Interval) -> Interval:
    """The interval matrix whose (i, j) and (j, i) entries are both the lower-triangle entry."""
    lo = np.array(np.broadcast_to(M.lo, M.shape), dtype=float)
    hi = np.array(np.broadcast_to(M.hi, M.shape), dtype=float)
    iu = np.triu_indices(lo.shape[-1], 1)
    lo[..., iu[0], iu[1]] = lo[..., iu[1], iu[0]]
    hi[..., iu[0], iu[1]] = hi[..., iu[1], iu[0]]
    return Interval(lo, hi)


def gershgorin_upper(M: Interval) -> np.ndarray:
    """max_i (hi_ii + sum_{j != i} mag_ij) >= lambda_max of every symmetric M in the interval
    matrix, each add rounded up."""
    M = _symmetrised(M)
    n = M.lo.shape[-1]
    mag = M.mag()
    acc = np.diagonal(M.hi, axis1=-2, axis2=-1).copy()
    for j in range(n):
        term = mag[..., :, j].copy()
        term[..., j] = 0.0
        acc = up(acc + term)
    return acc.max(axis=-1)


UNIT_ROUNDOFF = 2.0 ** -53                  # unit roundoff of binary64
_ETA = 2.0 ** -1022              # covers underflow in a dot product (a sum of k terms: k * 2^-1074)


def _mm(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """P = fl(A @ B) and E >= |P - A B| entrywise: the a-priori bound gamma_k |A| |B| + k eta
    (any summation order, with or without FMA), with the float evaluation of |A| |B| itself
    covered by using 3 (k + 1) u instead of gamma_k = k u / (1 - k u)."""
    k = A.shape[-1]
    E = up(up((3 * (k + 1) * UNIT_ROUNDOFF) * (np.abs(A) @ np.abs(B))) + k * _ETA)
    return A @ B, E


def matmul(A, B) -> Interval:
    """An enclosure of the exact products A @ B (batched like ``@``) for float or interval A, B, in
    midpoint-radius form (Rump 1999): with A = <Am, Ar>, B = <Bm, Br>, every product lies in
    <fl(Am Bm), |Am| Br + Ar |Bm| + Ar Br + E>, E the a-priori error bound of fl(Am Bm)
    (:func:`_mm`), the radius products rounded up (:func:`_mm_upper`). Exact floats have Ar = 0.

    >>> C = matmul(np.array([[1.0, 2.0]]), Interval.of(np.array([[1.0], [0.0]]), np.array([[1.0], [0.5]])))
    >>> float(C.lo[0, 0]) <= 1.0 and float(C.hi[0, 0]) >= 2.0
    True
    """
    Am, Ar = A.mid_rad() if isinstance(A, Interval) else (np.asarray(A, float), None)
    Bm, Br = B.mid_rad() if isinstance(B, Interval) else (np.asarray(B, float), None)
    C, rad = _mm(Am, Bm)
    if Br is not None:
        rad = up(rad + _mm_upper(np.abs(Am), Br))
    if Ar is not None:
        rad = up(rad + _mm_upper(Ar, np.abs(Bm) if Br is None else up(np.abs(Bm) + Br)))
    return Interval(down(C - rad), up(C + rad))


def _mm_upper(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """An upper bound of the exact product of nonnegative A and B."""
    k = A.shape[-1]
    return up(up((A @ B) * (1.0 + 3 * (k + 1) * UNIT_ROUNDOFF)) + k * _ETA)


def _rowsum_upper(A: np.ndarray) -> np.ndarray:
    """An upper bound of the exact row sums of nonnegative A (..., n, n) -> (..., n)."""
    k = A.shape[-1]
    return up(A.sum(axis=-1) * (1.0 + 3 * (k + 1) * UNIT_ROUNDOFF))


def _point_lambda_max_upper(A: np.ndarray) -> np.ndarray:
    """Rigorous upper bound of lambda_max of exact symmetric float matrices A (..., n, n).

    X from eigh(A) (floats, nearly orthogonal) gives Y = X^T A X, enclosed as fl(.) +- E by
    :func:`_mm`; by Ostrowski's theorem lambda_max(Y) = theta lambda_max(A) with theta in
    [sigma_min(X)^2, sigma_max(X)^2], and sigma(X)^2 lies in 1 -+ ||X^T X - I||_inf. Gershgorin's
    discs of the nearly diagonal Y bound lambda_max(Y)."""
    n = A.shape[-1]
    _, X = np.linalg.eigh(A)
    Xt = np.swapaxes(X, -1, -2)
    P, E1 = _mm(A, X)
    Y, E2 = _mm(Xt, P)
    E = up(E2 + _mm_upper(np.abs(Xt), E1))
    G, EG = _mm(Xt, X)
    eye = np.eye(n, dtype=bool)
    dev = up(up(np.abs(np.where(eye, G - 1.0, G))) + EG)
    sG = _rowsum_upper(dev).max(axis=-1)
    s_lo, s_hi = down(1.0 - sG), up(1.0 + sG)
    off = np.where(eye, 0.0, up(np.abs(Y) + E))
    radius = _rowsum_upper(off)
    gam = up(up(np.diagonal(Y, axis1=-2, axis2=-1) + np.diagonal(E, axis1=-2, axis2=-1)) + radius).max(axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        bound = np.where(gam >= 0.0, up(gam / s_lo), up(gam / s_hi))
    bad = ~(s_lo > 0.0) | ~np.isfinite(bound)
    if bad.any():
        bound = np.where(bad, gershgorin_upper(Interval.of(A)), bound)
    return bound


_TINY_R, _HUGE_R = 2.0 ** -500, 2.0 ** 500   # Cholesky entries in this range: no underflow anywhere
_EIGH_MARGINS = (1e-12, 1e-9, 1e-5)          # c' = estimate + margin * (row-sum norm), tried in turn
_ESTIMATE_MARGINS = (1e-9, 1e-5)


def cholesky_completes(A: np.ndarray) -> np.ndarray:
    """True where floating-point Cholesky of the symmetric float matrices A (..., n, n) runs to
    completion: every pivot > 0, and every nonzero |r_ij| in [2^-500, 2^500] (so no product or
    quotient underflows). Right-looking, i.e. the textbook algorithm with the inner products
    summed in index order; numpy's elementwise operations are correctly rounded, without FMA."""
    S = np.array(A, dtype=float)
    n = S.shape[-1]
    ok = np.ones(S.shape[:-2], dtype=bool)
    with np.errstate(over="ignore", invalid="ignore"):   # inf / nan entries fail the checks below
        _cholesky_steps(S, ok, n)
    return ok


def _cholesky_steps(S: np.ndarray, ok: np.ndarray, n: int) -> None:
    for j in range(n):
        p = S[..., 0, 0]
        good = p > 0.0
        r = np.sqrt(np.where(good, p, 1.0))
        ok &= good & (r >= _TINY_R) & (r <= _HUGE_R)
        if j == n - 1:
            break
        col = S[..., 1:, 0] / r[..., None]
        a = np.abs(col)
        ok &= np.all((a == 0.0) | ((a >= _TINY_R) & (a <= _HUGE_R)), axis=-1)
        S = S[..., 1:, 1:] - col[..., :, None] * col[..., None, :]


def _gamma_prime(n: int) -> float:
    """An upper bound of gamma_{n+1} / (1 - gamma_{n+1}), gamma_k = k u / (1 - k u)."""
    g = (n + 1) * UNIT_ROUNDOFF / (1.0 - (n + 1) * UNIT_ROUNDOFF)
    return g / (1.0 - g) * (1.0 + 1e-6)


def _cholesky_upper(A: np.ndarray, est: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """(ok, bound): lambda_max(A) <= bound where ok, for exact symmetric float A.

    Cholesky of At = fl(c' I - A), c' = estimate + margin. If it completes, R^T R = At + dA with
    |dA| <= gamma_{n+1} |R^T| |R| (Higham, *Accuracy and Stability*, Thm 10.3; the proof uses only
    the rounding of each operation, not definiteness), so ||dA||_2 <= gamma_{n+1} ||R||_F^2 and
    ||R||_F^2 = tr(At + dA) <= tr(At) / (1 - gamma_{n+1}) (Rump, BIT 46 (2006)). The diagonal of
    At carries one rounding, |e_i| <= u |At_ii|. Hence c' I - A >= -(gamma' tr(At) + u max At_ii) I.
    """
    n = A.shape[-1]
    scale = np.abs(A).sum(axis=-1).max(axis=-1)
    c1 = up(est + margin * scale + 1e-300)
    eye = np.eye(n, dtype=bool)
    At = np.where(eye, c1[..., None, None] - A, -A)
    ok = cholesky_completes(At)
    diag = np.diagonal(At, axis1=-2, axis2=-1)
    tr = up(np.abs(diag).sum(axis=-1) * (1.0 + 3 * (n + 1) * UNIT_ROUNDOFF))
    extra = up(up(_gamma_prime(n) * tr) + up(UNIT_ROUNDOFF * np.abs(diag).max(axis=-1)))
    return ok, up(c1 + extra)


def lambda_max_below(A: np.ndarray, c, err=0.0) -> np.ndarray:
    """True where lambda_max(A') <= c is certified for every symmetric A' with ||A' - A||_2 <= err
    (A exact float matrices (..., n, n)): one Cholesky test of :func:`_cholesky_upper` at a
    candidate just below c - err, leaving room for its backward-error term.

    >>> A = np.array([[2.0, 1.0], [1.0, 2.0]])                    # eigenvalues 1 and 3
    >>> bool(lambda_max_below(A, 3.0 + 1e-9)), bool(lambda_max_below(A, 3.0 - 1e-9))
    (True, False)
    """
    A = np.asarray(A, dtype=float)
    n = A.shape[-1]
    c = np.broadcast_to(np.asarray(c, dtype=float), A.shape[:-2])
    err = np.broadcast_to(np.asarray(err, dtype=float), A.shape[:-2])
    d = np.abs(np.diagonal(A, axis1=-2, axis2=-1))
    room = 2.0 * (_gamma_prime(n) * (n * np.abs(c) + d.sum(axis=-1)) + UNIT_ROUNDOFF * (np.abs(c) + d.max(axis=-1)))
    ok, bound = _cholesky_upper(A, down(down(c - err) - room), 0.0)
    return ok & (up(bound + err) <= c)


def top_eigen_estimate(A: np.ndarray, x0: np.ndarray, steps: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """(Rayleigh quotient, vector) after ``steps`` of steepest ascent of the Rayleigh quotient
    from x0: Rayleigh-Ritz on span{x, A x}, batched (float, not rigorous). It only supplies the
    candidate that :func:`lambda_max_upper_point` certifies."""
    x = np.array(np.broadcast_to(x0, A.shape[:-1]), dtype=float)
    x = x / (np.linalg.norm(x, axis=-1, keepdims=True) + 1e-300)
    Ax = (A @ x[..., None])[..., 0]
    a = np.einsum("...i,...i->...", x, Ax)
    for _ in range(steps):
        z = Ax - a[..., None] * x
        z = z - np.einsum("...i,...i->...", x, z)[..., None] * x
        nz = np.linalg.norm(z, axis=-1)
        live = nz > 1e-14 * (np.abs(a) + np.linalg.norm(Ax, axis=-1) + 1e-300)
        z = z / np.where(live, nz, 1.0)[..., None]
        Az = (A @ z[..., None])[..., 0]
        b = np.einsum("...i,...i->...", z, Ax)
        c = np.einsum("...i,...i->...", z, Az)
        lam = 0.5 * (a + c) + np.sqrt((0.5 * (a - c)) ** 2 + b * b)
        use_first = a >= c
        p = np.where(use_first, lam - c, b)
        q = np.where(use_first, b, lam - a)
        nrm = np.hypot(p, q)
        ok = live & (nrm > 0.0)
        p, q = np.where(ok, p / np.where(ok, nrm, 1.0), 1.0), np.where(ok, q / np.where(ok, nrm, 1.0), 0.0)
        x = p[..., None] * x + q[..., None] * z
        Ax = p[..., None] * Ax + q[..., None] * Az
        a = np.einsum("...i,...i->...", x, Ax)
    return a, x


def lambda_max_upper_point(A: np.ndarray, x0: np.ndarray | None = None, floor: np.ndarray | None = None
                           ) -> tuple[np.ndarray, np.ndarray]:
    """(bound, vector): a rigorous upper bound of lambda_max of the exact symmetric float matrices
    A (..., n, n), and the eigenvector estimate. The candidate (from ``x0`` by
    :func:`top_eigen_estimate`, or from eigh when x0 is None; raised to ``floor`` when given, for
    callers that need no bound below it) is certified by :func:`_cholesky_upper`; where that
    fails, a looser candidate, then :func:`_point_lambda_max_upper`."""
    A = np.asarray(A, dtype=float)
    if not np.all(np.isfinite(A)):
        raise ValueError("lambda_max_upper: the matrix has non-finite entries")
    if x0 is None:
        lam, V = np.linalg.eigh(A)
        est, x = lam[..., -1], V[..., :, -1]
        margins = _EIGH_MARGINS
    else:
        est, x = top_eigen_estimate(A, x0)
        margins = _ESTIMATE_MARGINS
    if floor is not None:
        est = np.maximum(est, floor)
    bound = np.full(est.shape, np.inf)
    todo = np.ones(est.shape, dtype=bool)
    for margin in margins:              # a looser candidate where the estimate is not converged
        ok, b = _cholesky_upper(A[todo], est[todo], margin)
        sub = bound[todo]
        sub[ok] = b[ok]
        bound[todo] = sub
        todo[todo] = ~ok
        if not todo.any():
            break
    if todo.any():
        bound[todo] = _point_lambda_max_upper(A[todo])
    return bound, x


def lambda_max_upper(M: Interval, x0: np.ndarray | None = None, *, vectors: bool = False):
    """A rigorous upper bound of lambda_max over the symmetric matrices of M (..., n, n).

    lambda_max(M) <= lambda_max(mid) + rho(rad) (Weyl; ||M - mid||_2 <= ||rad||_2 <= max row sum
    of rad), lambda_max(mid) by :func:`lambda_max_upper_point`. With ``vectors=True`` also
    returns the eigenvector estimates (warm starts for sub-boxes).

    >>> float(lambda_max_upper(Interval.of(np.array([[2.0, 1.0], [1.0, 2.0]])))) - 3.0 < 1e-7
    True
    """
    M = _symmetrised(M)
    if not (np.all(np.isfinite(M.lo)) and np.all(np.isfinite(M.hi))):
        raise ValueError("lambda_max_upper: the interval matrix has non-finite entries")
    mid, rad = M.mid_rad()
    bound, x = lambda_max_upper_point(mid, x0)
    if np.any(rad):
        bound = up(bound + _rowsum_upper(rad).max(axis=-1))
    return (bound, x) if vectors else bound


def lambda_min_lower(M: Interval, x0: np.ndarray | None = None, *, vectors: bool = False):
    """A rigorous lower bound of lambda_min over the symmetric matrices of M (..., n, n)."""
    if vectors:
        b, x = lambda_max_upper(-M, x0, vectors=True)
        return -b, x
    return -lambda_max_upper(-M, x0)


def perron_upper(A: np.ndarray) -> np.ndarray:
    """Collatz-Wielandt upper bound of the spectral radius of nonnegative A (..., n, n):
    rho(A) <= max_i (A x)_i / x_i for x > 0, x a float Perron-vector estimate, rounded up.

    >>> float(perron_upper(np.array([[1.0, 1.0], [1.0, 1.0]]))) - 2.0 < 1e-12
    True
    """
    A = np.asarray(A, dtype=float)
    if np.any(A < 0.0) or not np.all(np.isfinite(A)):
        raise ValueError("perron_upper needs a finite nonnegative matrix")
    n = A.shape[-1]
    S = 0.5 * (A + np.swapaxes(A, -1, -2))        # only to estimate x; the bound uses A itself
    _, V = np.linalg.eigh(S)
    x = np.abs(V[..., :, -1])
    x = np.maximum(x, 1e-9 * x.max(axis=-1, keepdims=True) + 1e-300)
    y = np.zeros(A.shape[:-1])
    for j in range(n):
        y = up(y + up(A[..., :, j] * x[..., j:j + 1]))
    return up(y / x).max(axis=-1)


def norm2_upper(M: Interval) -> np.ndarray:
    """A rigorous upper bound of ||M||_2 over the symmetric matrices of M (..., n, n): the smaller
    of ||mid||_2 + rho(rad) and rho(mag) (module docstring).

    >>> M = Interval.of(np.array([[1.0, 0.0], [0.0, -3.0]]), np.array([[1.0, 0.1], [0.1, -3.0]]))
    >>> 3.0 <= float(norm2_upper(M)) < 3.01
    True
    """
    M = _symmetrised(M)
    mid, rad = M.mid_rad()
    P = Interval.of(mid)
    mid_norm = np.maximum(lambda_max_upper(P), -lambda_min_lower(P))
    return np.minimum(up(mid_norm + perron_upper(rad)), perron_upper(M.mag()))
