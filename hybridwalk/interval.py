"""Vectorised interval arithmetic over numpy with outward rounding, and sound matrix bounds.

An :class:`Interval` holds two float64 arrays ``lo <= hi`` of any (broadcastable) shape. Every
operation returns an interval that contains every exact real result for exact real operands in
the input intervals (the *inclusion property*). How soundness is ensured:

* **Basic operations** (+, -, *, /, sqrt) are correctly rounded in IEEE 754 binary64 (numpy
  elementwise ufuncs, round to nearest, no fused multiply-add, no extended precision on x86-64).
  The exact result therefore lies between the two floats adjacent to the computed one, and every
  computed lower (upper) end is moved one float down (up) with ``np.nextafter`` toward -inf
  (+inf). Underflow is covered the same way (the spacing of subnormals is 2^-1074). No numpy
  reduction (``sum``, ``@``) is ever used on the rigorous side: sums are loops of rounded adds.
* **cos and sin** are libm functions, not correctly rounded. Extrema are located rigorously:
  ``[a, b]`` contains k pi (cos) or pi/2 + k pi (sin) only if the integer k lies in
  ``[a/pi, b/pi]`` widened by 1e-15 relative (the float pi and the division are accurate to
  2e-16 relative), and then the end +-1 is used exactly. Values at the end points come from
  ``np.cos`` / ``np.sin`` and are widened by ``2^-45 |v| + 2^-50 (1 + |x|)``, more than a thousand
  ulps; glibc documents < 1 ulp and SVML 4 ulp, and ``tests/test_interval.py`` measures the error
  against arb ball arithmetic (python-flint). Arguments beyond 1e9 in magnitude give [-1, 1].
* **Constants**: a float is exact; pi is enclosed by ``[math.pi, nextafter(math.pi, inf)]``
  (checked against arb in the tests); rationals and wide floats are divided / rounded outward.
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

:func:`tree_evaluator` walks a sympy expression tree (Add, Mul, Pow with integer or 1/2 exponent,
sin, cos, symbols, numbers, pi) node by node, on floats or on intervals, without lambdify, eval or
sympify. Identical sub-trees are evaluated once (a sound reuse: the same exact value lies in the
one enclosure).

>>> x = Interval.of(0.1, 0.2)
>>> y = x + x * 3.0
>>> bool(y.lo <= 0.4 <= y.hi), bool(y.lo <= 0.8 <= y.hi)
(True, True)
>>> c = Interval.of(-0.5, 4.0).cos()
>>> float(c.lo), float(c.hi)
(-1.0, 1.0)
"""

from __future__ import annotations

import math
from fractions import Fraction
from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np
import sympy as sp

__all__ = [
    "Interval", "PI", "certify_positive_definite", "cholesky_completes", "lambda_max_upper",
    "lambda_max_upper_point", "lambda_max_below", "lambda_min_lower", "top_eigen_estimate",
    "perron_upper", "norm2_upper", "gershgorin_upper", "tree_evaluator",
]

_INF = np.inf
_TRIG_REL = 2.0 ** -45          # relative widening of libm cos/sin values
_TRIG_ABS = 2.0 ** -50          # absolute widening, per unit of (1 + |argument|)
_TRIG_MAX_ARG = 1e9             # beyond this, cos and sin are enclosed by [-1, 1]


def down(x) -> np.ndarray:
    """The float below: a lower bound of any exact value that rounds to x."""
    return np.nextafter(x, -_INF)


def up(x) -> np.ndarray:
    """The float above: an upper bound of any exact value that rounds to x."""
    return np.nextafter(x, _INF)


@dataclass(frozen=True)
class Interval:
    """Arrays of closed intervals [lo, hi]; float operands are exact points."""

    lo: np.ndarray
    hi: np.ndarray

    @staticmethod
    def of(lo, hi=None) -> "Interval":
        """The interval [lo, hi] (a point if hi is omitted); ends are taken as exact floats."""
        lo = np.asarray(lo, dtype=float)
        hi = lo if hi is None else np.asarray(hi, dtype=float)
        return Interval(lo, hi)

    @property
    def shape(self) -> tuple[int, ...]:
        return np.broadcast_shapes(np.shape(self.lo), np.shape(self.hi))

    def __getitem__(self, key) -> "Interval":
        return Interval(self.lo[key], self.hi[key])

    def contains(self, x) -> np.ndarray:
        return (self.lo <= x) & (x <= self.hi)

    def mid_rad(self) -> tuple[np.ndarray, np.ndarray]:
        """A float midpoint m and a radius r, rounded up, with [lo, hi] inside [m - r, m + r]."""
        m = 0.5 * self.lo + 0.5 * self.hi
        r = np.maximum(up(self.hi - m), up(m - self.lo))
        return m, np.maximum(r, 0.0)

    def nonnegative(self) -> "Interval":
        """The interval clipped at 0 from below: for quantities known to be >= 0 (sums of squares),
        whose outward-rounded lower end may dip below 0."""
        return Interval(np.maximum(self.lo, 0.0), np.maximum(self.hi, 0.0))

    def mag(self) -> np.ndarray:
        """max |x| over the interval (exact)."""
        return np.maximum(np.abs(self.lo), np.abs(self.hi))

    # -- arithmetic --------------------------------------------------------------------------
    def __neg__(self) -> "Interval":
        return Interval(-self.hi, -self.lo)

    def __add__(self, other) -> "Interval":
        o = _as_interval(other)
        return Interval(down(self.lo + o.lo), up(self.hi + o.hi))

    __radd__ = __add__

    def __sub__(self, other) -> "Interval":
        o = _as_interval(other)
        return Interval(down(self.lo - o.hi), up(self.hi - o.lo))

    def __rsub__(self, other) -> "Interval":
        return _as_interval(other) - self

    def __mul__(self, other) -> "Interval":
        o = _as_interval(other)
        with np.errstate(over="ignore"):
            p = (self.lo * o.lo, self.lo * o.hi, self.hi * o.lo, self.hi * o.hi)
        lo = np.minimum(np.minimum(p[0], p[1]), np.minimum(p[2], p[3]))
        hi = np.maximum(np.maximum(p[0], p[1]), np.maximum(p[2], p[3]))
        return Interval(down(lo), up(hi))

    __rmul__ = __mul__

    def __truediv__(self, other) -> "Interval":
        o = _as_interval(other)
        if np.any((o.lo <= 0.0) & (o.hi >= 0.0)):
            raise ZeroDivisionError("interval division by an interval that contains 0")
        with np.errstate(over="ignore"):          # an infinite end still encloses
            p = (self.lo / o.lo, self.lo / o.hi, self.hi / o.lo, self.hi / o.hi)
        lo = np.minimum(np.minimum(p[0], p[1]), np.minimum(p[2], p[3]))
        hi = np.maximum(np.maximum(p[0], p[1]), np.maximum(p[2], p[3]))
        return Interval(down(lo), up(hi))

    def __rtruediv__(self, other) -> "Interval":
        return _as_interval(other) / self

    def square(self) -> "Interval":
        """x^2, tighter than x * x when the interval contains 0."""
        a2, b2 = self.lo * self.lo, self.hi * self.hi
        lo = np.where((self.lo <= 0.0) & (self.hi >= 0.0), 0.0, down(np.minimum(a2, b2)))
        return Interval(np.maximum(lo, 0.0), up(np.maximum(a2, b2)))

    def __pow__(self, k: int) -> "Interval":
        if not isinstance(k, (int, np.integer)):
            raise TypeError(f"Interval ** needs an integer exponent, got {k!r}")
        if k < 0:
            return 1.0 / (self ** (-k))
        result: Interval = Interval.of(np.ones(self.shape))
        base, k = self, int(k)
        while k:                       # square and multiply: each step is a sound enclosure
            if k & 1:
                result = result * base
            k >>= 1
            if k:
                base = base.square()
        return result

    def sqrt(self) -> "Interval":
        if np.any(self.lo < 0.0):
            raise ValueError("interval sqrt of an interval with negative numbers")
        return Interval(np.maximum(down(np.sqrt(self.lo)), 0.0), up(np.sqrt(self.hi)))

    def cos(self) -> "Interval":
        """Enclosure of cos over each interval: extrema at k pi, ends widened for libm error."""
        return _trig(self, np.cos, 0.0)

    def sin(self) -> "Interval":
        """Enclosure of sin over each interval: extrema at pi/2 + k pi."""
        return _trig(self, np.sin, 0.5)


def _as_interval(x) -> Interval:
    return x if isinstance(x, Interval) else Interval.of(x)


PI = Interval.of(math.pi, float(np.nextafter(math.pi, _INF)))
"""An enclosure of pi: math.pi is the float just below pi."""


def _trig(x: Interval, f: Callable, shift: float) -> Interval:
    """cos (shift 0) or sin (shift 1/2) over [lo, hi]. f has its maximum 1 at pi (shift + 2j),
    its minimum -1 at pi (shift + 2j + 1), for integer j."""
    lo, hi = np.broadcast_arrays(np.asarray(x.lo, float), np.asarray(x.hi, float))
    fa, fb = f(lo), f(hi)
    err_a = _TRIG_REL * np.abs(fa) + _TRIG_ABS * (1.0 + np.abs(lo))
    err_b = _TRIG_REL * np.abs(fb) + _TRIG_ABS * (1.0 + np.abs(hi))
    vmin = down(np.minimum(down(fa - err_a), down(fb - err_b)))
    vmax = up(np.maximum(up(fa + err_a), up(fb + err_b)))
    with np.errstate(invalid="ignore", over="ignore"):
        ta, tb = lo / math.pi - shift, hi / math.pi - shift
        margin_a = 1e-15 * (np.abs(ta) + 1.0)
        margin_b = 1e-15 * (np.abs(tb) + 1.0)
        k_min, k_max = np.ceil(ta - margin_a), np.floor(tb + margin_b)
    count = k_max - k_min + 1.0                     # integers possibly in [ta, tb]
    has_even = (count >= 2.0) | ((count == 1.0) & (np.mod(k_min, 2.0) == 0.0))
    has_odd = (count >= 2.0) | ((count == 1.0) & (np.mod(k_min, 2.0) == 1.0))
    huge = ~(np.abs(lo) <= _TRIG_MAX_ARG) | ~(np.abs(hi) <= _TRIG_MAX_ARG)
    vmax = np.where(has_even | huge, 1.0, np.minimum(vmax, 1.0))
    vmin = np.where(has_odd | huge, -1.0, np.maximum(vmin, -1.0))
    return Interval(vmin, vmax)


def exact_sum(terms: list[Interval]) -> Interval:
    """Sum of a list of intervals, one rounded add at a time."""
    total = terms[0]
    for t in terms[1:]:
        total = total + t
    return total


# ------------------------------------------------------------------------------ matrix bounds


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


_U = 2.0 ** -53                  # unit roundoff of binary64
_ETA = 2.0 ** -1022              # covers underflow in a dot product (a sum of k terms: k * 2^-1074)


def _mm(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """P = fl(A @ B) and E >= |P - A B| entrywise: the a-priori bound gamma_k |A| |B| + k eta
    (any summation order, with or without FMA), with the float evaluation of |A| |B| itself
    covered by using 3 (k + 1) u instead of gamma_k = k u / (1 - k u)."""
    k = A.shape[-1]
    E = up(up((3 * (k + 1) * _U) * (np.abs(A) @ np.abs(B))) + k * _ETA)
    return A @ B, E


def _mm_upper(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """An upper bound of the exact product of nonnegative A and B."""
    k = A.shape[-1]
    return up(up((A @ B) * (1.0 + 3 * (k + 1) * _U)) + k * _ETA)


def _rowsum_upper(A: np.ndarray) -> np.ndarray:
    """An upper bound of the exact row sums of nonnegative A (..., n, n) -> (..., n)."""
    k = A.shape[-1]
    return up(A.sum(axis=-1) * (1.0 + 3 * (k + 1) * _U))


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
    g = (n + 1) * _U / (1.0 - (n + 1) * _U)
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
    tr = up(np.abs(diag).sum(axis=-1) * (1.0 + 3 * (n + 1) * _U))
    extra = up(up(_gamma_prime(n) * tr) + up(_U * np.abs(diag).max(axis=-1)))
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
    room = 2.0 * (_gamma_prime(n) * (n * np.abs(c) + d.sum(axis=-1)) + _U * (np.abs(c) + d.max(axis=-1)))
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


# ------------------------------------------------------------------------- sympy tree walker


def _constant(e: sp.Expr) -> tuple[float, Interval]:
    """A sympy number as (float value, rigorous enclosure)."""
    if e is sp.pi:
        return math.pi, PI
    if isinstance(e, sp.Integer):
        v = float(int(e))
        exact = abs(int(e)) <= 2 ** 53
        return v, Interval.of(v) if exact else Interval.of(down(v), up(v))
    if isinstance(e, sp.Rational):
        return float(e), _constant(sp.Integer(e.p))[1] / _constant(sp.Integer(e.q))[1]
    if isinstance(e, sp.Float):
        v = float(e)
        sign, man, exp, _ = e._mpf_
        exact = man == 0 or (Fraction(v) == (-1) ** sign * Fraction(man) * Fraction(2) ** exp)
        return v, Interval.of(v) if exact else Interval.of(down(v), up(v))
    raise TypeError(f"tree_evaluator: unsupported constant {e!r} ({type(e).__name__})")


def tree_evaluator(exprs, symbols) -> Callable:
    """Compile sympy expressions into a node program; returns ``evaluate(values)``.

    ``values`` is one entry per symbol, all float arrays or all :class:`Interval`; the result is a
    list, one per expression, of the same kind (broadcast to the values' common shape). Supported
    nodes: symbols, integers, rationals, floats, pi, Add, Mul, Pow (integer exponent or 1/2),
    sin, cos; anything else raises ``TypeError`` at compile time.

    >>> q = sp.symbols("q1:3", real=True)
    >>> f = tree_evaluator([2 * sp.cos(q[0] + q[1]) + q[0] ** 2], q)
    >>> f([np.array(0.0), np.array(0.0)])[0]
    array(2.)
    >>> r = f([Interval.of(-0.1, 0.1), Interval.of(0.0)])[0]
    >>> bool(r.lo <= 2 * np.cos(0.1) and r.hi >= 2.0 + 0.01)
    True
    """
    index: dict[sp.Basic, int] = {}
    program: list[tuple] = []
    sym_pos = {s: i for i, s in enumerate(symbols)}

    def visit(e: sp.Basic) -> int:
        if e in index:
            return index[e]
        if e.is_Symbol:
            if e not in sym_pos:
                raise TypeError(f"tree_evaluator: unknown symbol {e}")
            node = ("sym", sym_pos[e])
        elif e.is_Number or e is sp.pi:
            node = ("const",) + _constant(e)
        elif isinstance(e, sp.Add):
            node = ("add", tuple(visit(a) for a in e.args))
        elif isinstance(e, sp.Mul):
            node = ("mul", tuple(visit(a) for a in e.args))
        elif isinstance(e, sp.Pow):
            base, ex = e.args
            if isinstance(ex, sp.Integer):
                node = ("pow", visit(base), int(ex))
            elif ex == sp.Rational(1, 2):
                node = ("sqrt", visit(base))
            else:
                raise TypeError(f"tree_evaluator: unsupported exponent in {e}")
        elif isinstance(e, (sp.sin, sp.cos)):
            node = (type(e).__name__, visit(e.args[0]))
        else:
            raise TypeError(f"tree_evaluator: unsupported node {type(e).__name__} in {e}")
        program.append(node)
        index[e] = len(program) - 1
        return index[e]

    outputs = [visit(sp.sympify(e) if isinstance(e, (int, float)) else e) for e in exprs]

    def evaluate(values):
        intervals = isinstance(values[0], Interval)
        shape = np.broadcast_shapes(*[v.shape if intervals else np.shape(v) for v in values])
        reg: list = []
        for node in program:
            op = node[0]
            if op == "sym":
                r = values[node[1]]
            elif op == "const":
                r = node[2] if intervals else node[1]
            elif op == "add":
                r = reg[node[1][0]]
                for a in node[1][1:]:
                    r = r + reg[a]
            elif op == "mul":
                r = reg[node[1][0]]
                for a in node[1][1:]:
                    r = r * reg[a]
            elif op == "pow":
                b, k = reg[node[1]], node[2]
                if intervals:
                    r = b ** k
                else:
                    r = b ** float(k)
            elif op == "sqrt":
                r = reg[node[1]].sqrt() if intervals else np.sqrt(reg[node[1]])
            elif op == "sin":
                r = reg[node[1]].sin() if intervals else np.sin(reg[node[1]])
            else:
                r = reg[node[1]].cos() if intervals else np.cos(reg[node[1]])
            reg.append(r)
        out = []
        for i in outputs:
            r = reg[i]
            if intervals:
                out.append(Interval(np.broadcast_to(r.lo, shape).copy(), np.broadcast_to(r.hi, shape).copy()))
            else:
                out.append(np.broadcast_to(np.asarray(r, dtype=float), shape).copy())
        return out

    return evaluate
