"""Enclosures of the gravity Hessian d tau_g/dq (paper eq. (6)) over boxes of joint angles.

Two implementations of one small protocol, :class:`HessianEnclosure` (used by
:mod:`hybridwalk.bounds.alpha`):

:class:`ChainHessian` (structured, planar chains). With U_g = g sum_m (A_m cos phi_m - B_m sin phi_m)
and phi_m = c_m + q_1 + ... + q_m (``Derivation.moments``, ``Derivation.angles``)::

    d tau_g/dq = H(w) = sum_m w_m v_m v_m^T,   w_m = g (A_m cos phi_m - B_m sin phi_m)
                                                    = R_m cos(phi_m + beta_m),
    R_m = g hypot(A_m, B_m),  beta_m = atan2(B_m, A_m),  v_m = (1, .., 1, 0, .., 0) (m + 1 ones).

Each v_m v_m^T is positive semidefinite, so H(w) is monotone in w for the Loewner order: for w in
a box [w_lo, w_hi], H(w_lo) <= H(w) <= H(w_hi). Hence, exactly,

    sup_{w in box} ||H(w)||_2 = max(lambda_max(H(w_hi)), lambda_max(-H(w_lo)))          (*)
    inf_{w in box} lambda_min(T - blkdiag(H(w), 0)) = lambda_min(T - blkdiag(H(w_hi), 0))

(a special vertex of the convex / concave dependence on w). On a q-box each phi_m + beta_m is
an interval sum, each w_m an interval cosine times R_m, and (*) is bounded by the rigorous
eigenvalue bounds of :mod:`hybridwalk.bounds.interval` applied to H(w_hi), H(w_lo) (their entries, suffix
sums of floats, enclosed with outward rounding). R_m and beta_m are computed from the links'
masses and lengths (binary64 numbers taken exactly) and g with arb ball arithmetic
(python-flint, 128 bits) and rounded outward; the axis constants c_m (0, pi, ...) are enclosed by
the sympy-tree evaluator. The bounded function is thus the exact one the model's numbers define.

(*) is exact for the w-box but the w-box forgets that the phi_m of one q-box move together: its
error is first order in the box width. Where the test "(*) <= c" fails, a **mean-value form** is
tried (:meth:`ChainHessian.taylor`, :func:`_centered_below`): with q = centre + delta,
w(q) <= a + b o (C delta) (Taylor with an interval remainder; C the cumulative-sum matrix), hence
H(w(q)) <= H(a) + sum_i delta_i G_i with G_i = sum_{m >= i} b_m v_m v_m^T, and lambda_max of that
affine family over the delta-box is bounded through the 2 x 2 reduction on an approximate top
eigenvector (first order exact, error second order in the width).

:class:`TreeHessian` (general). Every entry of ``Derivation.dtau_g_dq`` is evaluated over the box
by :func:`hybridwalk.bounds.interval.tree_evaluator`, and the spectral norm of the interval matrix is
bounded by :func:`hybridwalk.bounds.interval.norm2_upper` (the smaller of ||mid|| + rho(rad) and
rho(mag)). It works for any expression the tree walker supports, but the interval matrix forgets
that its entries move together, so it converges at first order only.
"""

from __future__ import annotations

from fractions import Fraction
from typing import Protocol

import numpy as np
import sympy as sp
from flint import arb, ctx, fmpq

from hybridwalk.bounds.interval import Interval, down, tree_evaluator, up
from hybridwalk.bounds.spectral import (UNIT_ROUNDOFF, lambda_max_below, lambda_max_upper_point, lambda_min_lower, norm2_upper,
                       top_eigen_estimate)
from hybridwalk.errors import OptionError
from hybridwalk.derivation.symbolic import Derivation

__all__ = ["HessianEnclosure", "ChainHessian", "TreeHessian", "enclosure_for", "arb_to_interval", "exact_arb"]


class HessianEnclosure(Protocol):
    """What :mod:`hybridwalk.bounds.alpha` needs from a Hessian backend."""

    name: str
    n: int

    def hessians(self, q: np.ndarray) -> np.ndarray:
        """(B, n) -> (B, n, n) float d tau_g/dq."""

    def quad_grad(self, q: np.ndarray, x: np.ndarray) -> np.ndarray:
        """(B, n), (B, n) -> (B, n): gradient in q of x^T d tau_g/dq (q) x."""

    def split_scores(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """(B, n): how much bisecting each coordinate of each box is expected to tighten it."""

    def interval_hessians(self, lo: np.ndarray, hi: np.ndarray) -> Interval:
        """(B, n) box ends -> (B, n, n) entrywise enclosure of d tau_g/dq on each box."""

    def norm_upper(self, lo: np.ndarray, hi: np.ndarray, state: np.ndarray | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
        """(B, n) box ends -> (B,) rigorous upper bounds of sup ||d tau_g/dq||_2 on each box, and a
        per-box state (B, k) (eigenvector estimates) to pass back for its sub-boxes."""

    def eig_lower(self, T: np.ndarray, lo: np.ndarray, hi: np.ndarray, state: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray]:
        """(B,) rigorous lower bounds of inf lambda_min(T - blkdiag(d tau_g/dq, 0)) on each box,
        and a per-box state as for :meth:`norm_upper`."""

    def norm_below(self, lo: np.ndarray, hi: np.ndarray, c: np.ndarray | float) -> np.ndarray:
        """(B,) True where sup ||d tau_g/dq||_2 <= c on the box is certified (a cheaper test than
        :meth:`norm_upper`; False means "not certified")."""

    def eig_above(self, T: np.ndarray, lo: np.ndarray, hi: np.ndarray, c: np.ndarray | float) -> np.ndarray:
        """(B,) True where inf lambda_min(T - blkdiag(d tau_g/dq, 0)) >= c on the box is certified."""


def arb_to_interval(x: arb) -> tuple[float, float]:
    """Floats lo <= every point of the ball x <= hi."""
    lo, hi = float(x.lower()), float(x.upper())
    while not arb(lo) <= x:
        lo = float(np.nextafter(lo, -np.inf))
    while not arb(hi) >= x:
        hi = float(np.nextafter(hi, np.inf))
    return lo, hi


def exact_arb(x: float) -> arb:
    """A binary64 number as an exact arb ball."""
    return arb(fmpq(*Fraction(x).as_integer_ratio()))


def _suffix_sums(w: Interval) -> Interval:
    """S_k = sum_{m >= k} w_m along the last axis, one rounded add at a time."""
    n = w.lo.shape[-1]
    lo, hi = np.empty_like(w.lo), np.empty_like(w.hi)
    acc = w[..., n - 1]
    lo[..., n - 1], hi[..., n - 1] = acc.lo, acc.hi
    for k in range(n - 2, -1, -1):
        acc = acc + w[..., k]
        lo[..., k], hi[..., k] = acc.lo, acc.hi
    return Interval(lo, hi)


class ChainHessian:
    """The structured enclosure of a planar chain (module docstring, identity (*)).

    >>> from hybridwalk.model.chain import load_model
    >>> from hybridwalk.derivation.symbolic import derive
    >>> h = ChainHessian(derive(load_model("chain2"), "ss"))
    >>> np.round(h.hessians(np.zeros((1, 2)))[0], 6)
    array([[39.24,  9.81],
           [ 9.81,  9.81]])
    """

    name = "structured"

    def __init__(self, d: Derivation):
        n = d.n
        q = d.q
        offsets = []
        for m in range(n):
            const, rest = d.angles[m].as_independent(*q, as_Add=True)
            if sp.expand(rest - sum(q[: m + 1])) != 0:
                raise TypeError(f"angle {m + 1} is not c + q_1 + ... + q_{m + 1}: {d.angles[m]}")
            offsets.append(const)
        consts = tree_evaluator(offsets, q)([Interval.of(np.zeros(1))] * n)
        self.n, self.g = n, float(d.gravity)
        self.axis = np.array([float(np.asarray(c.lo).ravel()[0]) for c in consts])
        self.A, self.B = d.moments[:, 0].copy(), d.moments[:, 1].copy()
        R_ends, beta_ends = [], []
        old = ctx.prec
        ctx.prec = 128
        try:
            g = exact_arb(d.gravity)
            links = d.mode.links
            for m, link in enumerate(links):
                outboard = sum((exact_arb(lk.mass) for lk in links[m + 1:]), arb(0))
                A = exact_arb(link.mass) * exact_arb(link.com_along) + outboard * exact_arb(link.length)
                B = exact_arb(link.mass) * exact_arb(link.com_across)
                R_ends.append(arb_to_interval(g * (A * A + B * B).sqrt()))
                beta = arb(0) if (A.is_zero() and B.is_zero()) else arb.atan2(B, A)
                beta_ends.append(arb_to_interval(beta))
        finally:
            ctx.prec = old
        r_lo, r_hi = np.array(R_ends).T
        b_lo, b_hi = np.array(beta_ends).T
        self.R = Interval.of(np.maximum(r_lo, 0.0), r_hi)
        self.offset = Interval(np.array([c.lo.ravel()[0] for c in consts]),
                               np.array([c.hi.ravel()[0] for c in consts])) + Interval.of(b_lo, b_hi)
        self._idx = np.maximum.outer(np.arange(n), np.arange(n))
        self._sqrt_reach = np.sqrt(np.cumsum(np.asarray(r_hi)[::-1])[::-1])

    # -- float side --------------------------------------------------------------------------
    def _phi(self, q: np.ndarray) -> np.ndarray:
        return self.axis + np.cumsum(q, axis=-1)

    def hessians(self, q: np.ndarray) -> np.ndarray:
        phi = self._phi(np.asarray(q, dtype=float))
        w = self.g * (self.A * np.cos(phi) - self.B * np.sin(phi))
        S = np.cumsum(w[..., ::-1], axis=-1)[..., ::-1]
        return S[..., self._idx]

    def quad_grad(self, q: np.ndarray, x: np.ndarray) -> np.ndarray:
        phi = self._phi(np.asarray(q, dtype=float))
        dw = -self.g * (self.A * np.sin(phi) + self.B * np.cos(phi))
        s = np.cumsum(x, axis=-1)                                   # s_m = v_m . x
        t = dw * s * s
        return np.cumsum(t[..., ::-1], axis=-1)[..., ::-1]

    def split_scores(self, lo, hi):
        """width_i sqrt(sum_{m >= i} R_m): q_i moves every phi_m with m >= i, w_m by up to R_m
        times that, and the mean-value form's slack is second order, ~ reach_i width_i^2; the
        square root equalises it (on COMAN rss: 8361 boxes, against 20925 for the plain reach
        and 40805 for the width alone)."""
        return (hi - lo) * self._sqrt_reach

    # -- rigorous side -----------------------------------------------------------------------
    def w_box(self, lo: np.ndarray, hi: np.ndarray) -> Interval:
        """Enclosure of w_m = R_m cos(phi_m + beta_m) over each q-box, shape (B, n)."""
        return self.R * self.angle_box(lo, hi).cos()

    def angle_box(self, lo: np.ndarray, hi: np.ndarray) -> Interval:
        """Enclosure of phi_m + beta_m over each q-box, shape (B, n)."""
        theta = []
        acc = Interval.of(np.zeros(lo.shape[:-1]))
        for m in range(self.n):
            acc = acc + Interval(lo[..., m], hi[..., m])
            theta.append(acc + self.offset[m])
        return Interval(np.stack([t.lo for t in theta], -1), np.stack([t.hi for t in theta], -1))

    def _vertex(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(H, r): the float matrix H(w) for float w (B, n) and r >= max_jk |H_jk - exact H(w)_jk|
        (a-priori bound of recursive summation, gamma_n sum |w_m| <= 3 (n + 1) u sum |w_m|)."""
        S = np.cumsum(w[..., ::-1], axis=-1)[..., ::-1]
        r = up(up((3 * (self.n + 1) * UNIT_ROUNDOFF) * np.abs(w).sum(axis=-1)) * (1.0 + 4 * self.n * UNIT_ROUNDOFF))
        return S[..., self._idx], r

    def interval_hessians(self, lo: np.ndarray, hi: np.ndarray) -> Interval:
        """Entrywise enclosure of d tau_g/dq over each box (B, n, n)."""
        S = _suffix_sums(self.w_box(lo, hi))
        return Interval(S.lo[..., self._idx], S.hi[..., self._idx])

    def norm_upper(self, lo, hi, state=None):
        w = self.w_box(lo, hi)
        n = self.n
        top, bottom = self._vertex(w.hi), self._vertex(w.lo)
        bt, x = lambda_max_upper_point(top[0], None if state is None else state[:, :n])
        bb, y = lambda_max_upper_point(-bottom[0], None if state is None else state[:, n:], floor=bt)
        bt, bb = up(bt + n * top[1]), up(bb + n * bottom[1])        # Weyl: ||E||_2 <= n max|E_jk|
        return np.maximum(bt, bb), np.hstack([x, y])

    def eig_lower(self, T, lo, hi, state=None):
        H, r = self._vertex(self.w_box(lo, hi).hi)
        A, e = _t_minus_float(T, H, r)
        b, x = lambda_max_upper_point(-A, state)
        return down(-b - e), x

    def taylor(self, lo: np.ndarray, hi: np.ndarray, upper: bool, R: Interval | None = None
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(a, b, h): for q = c + delta in each box (c its float centre, |delta_i| <= h_i),
        w(q) <= a + b o Delta(delta) (upper=True) or w(q) >= a + b o Delta (upper=False), with
        Delta_m = delta_1 + ... + delta_m. From w_m = R_m cos(theta_m + Delta_m) =
        R_m cos theta_m - R_m sin theta_m Delta_m - R_m cos(xi) Delta_m^2 / 2: a holds the first
        and the remainder terms (and the rounding of b) as intervals, b the float slope. ``R``
        (default ``self.R``) may be given per box, shape (B, n)."""
        R = self.R if R is None else R
        c = 0.5 * lo + 0.5 * hi
        h = np.maximum(up(hi - c), up(c - lo))
        n = self.n
        theta_c, r = [], []
        acc, rad = Interval.of(np.zeros(lo.shape[:-1])), np.zeros(lo.shape[:-1])
        for m in range(n):
            acc = acc + c[:, m]
            rad = up(rad + h[:, m])
            theta_c.append(acc + self.offset[m])
            r.append(rad)
        th = Interval(np.stack([t.lo for t in theta_c], -1), np.stack([t.hi for t in theta_c], -1))
        r = np.stack(r, -1)
        slope = -(R * th.sin())
        b, b_rad = slope.mid_rad()
        box = th + Interval(-r, r)
        rem = (R * (-box.cos())) * Interval.of(np.zeros_like(r), up(0.5 * up(r * r)))
        val = R * th.cos()
        spread = up(b_rad * r)
        if upper:
            return up(up(val.hi + rem.hi) + spread), b, h
        return down(down(val.lo + rem.lo) - spread), b, h

    def _centered_below(self, lo, hi, c, upper: bool) -> np.ndarray:
        """Mean-value test: lambda_max(H(w(q))) <= c (upper=True) or lambda_max(-H(w(q))) <= c
        (upper=False) on each box, by :func:`_centered_below`."""
        a, b, h = self.taylor(lo, hi, upper)
        sign = 1.0 if upper else -1.0
        M0, r0 = self._vertex(sign * a)
        x0 = np.ones(M0.shape[:-1])
        return _centered_below(M0, up(self.n * r0), sign * b, h, top_eigen_estimate(M0, x0, 4)[1], c)

    def norm_below(self, lo, hi, c):
        w = self.w_box(lo, hi)
        (Ht, rt), (Hb, rb) = self._vertex(w.hi), self._vertex(w.lo)
        n = self.n
        c = np.broadcast_to(np.asarray(c, dtype=float), lo.shape[:-1])
        ok = []
        for H, r, upper in ((Ht, rt, True), (-Hb, rb, False)):
            good = lambda_max_below(H, c, up(n * r))
            redo = ~good
            if redo.any():                         # the mean-value form, where the box form fails
                good[redo] = self._centered_below(lo[redo], hi[redo], c[redo], upper)
            ok.append(good)
        return ok[0] & ok[1]

    def eig_above(self, T, lo, hi, c):
        H, r = self._vertex(self.w_box(lo, hi).hi)
        A, e = _t_minus_float(T, H, r)
        c = np.broadcast_to(np.asarray(c, dtype=float), lo.shape[:-1])
        good = lambda_max_below(-A, -c, e)
        redo = ~good
        if redo.any():
            a, b, h = self.taylor(lo[redo], hi[redo], True)
            Ha, ra = self._vertex(a)
            A0, e0 = _t_minus_float(T, Ha, ra)
            x = top_eigen_estimate(-A0, np.ones(A0.shape[:-1]), 10)[1]
            good[redo] = _centered_below(-A0, e0, b, h, x, -c[redo])
        return good


def _centered_below(M0: np.ndarray, e0: np.ndarray, b: np.ndarray, h: np.ndarray, x: np.ndarray, c) -> np.ndarray:
    """Certify lambda_max(M0* + sum_i delta_i G_i) <= c for all |delta_i| <= h_i, where
    G_i = sum_{m >= i} b_m v_m v_m^T (v_m padded with zeros to M0's size N) and the exact M0* is
    within e0 (2-norm) of the float M0 (..., N, N); x (..., N) is any nonzero float vector.

    In the orthonormal basis (x/|x|, x-perp), M = [[alpha, beta^T], [beta, D]] <= [[alpha, beta^T],
    [beta, d I]] with d = lambda_max(D), so lambda_max(M) <= the top eigenvalue of
    [[alpha, |beta|], [|beta|, d]], which is <= c iff c > alpha and (c - alpha)(c - d) >= |beta|^2.
    Over the box alpha <= (x^T M0 x + sum h_i |x^T G_i x|) / |x|^2 + e0,
    |beta| <= (|M0 x - t x| + sum h_i |G_i x|) / |x| + e0 (any t), and
    d <= lambda_max(M0 - mu x x^T) + sum h_i ||G_i|| + e0 (vectors orthogonal to x do not see the
    deflation), ||G_i|| <= sum_{m >= i} |b_m| (m + 1). Scalars and vectors are interval
    arithmetic; the last eigenvalue is one Cholesky test."""
    N, n = M0.shape[-1], b.shape[-1]
    c = np.broadcast_to(np.asarray(c, dtype=float), M0.shape[:-2])
    X = Interval.of(x)
    Y = Interval.of(np.zeros(x.shape))
    for j in range(N):                                         # M0 x, one rounded add at a time
        Y = Y + Interval.of(M0[..., :, j]) * x[..., j:j + 1]
    nu = _sum_last(X.square()).nonnegative()
    norm_x = nu.sqrt()
    xMx = _sum_last(X * Y)
    s = _cumsum_last(X[..., :n])                               # s_m = v_m . x
    g = _suffix_sum_last(s.square() * b)                       # x^T G_i x
    Sx = _suffix_sum_last(s * b)                               # (G_i x)_j = Sx_max(i, j), j < n
    sq = Sx.square()
    tail = _suffix_sum_last(sq)
    k = np.arange(1, n + 1, dtype=float)
    gx2 = sq * k + Interval(np.concatenate([tail.lo[..., 1:], np.zeros(tail.lo.shape[:-1] + (1,))], -1),
                            np.concatenate([tail.hi[..., 1:], np.zeros(tail.hi.shape[:-1] + (1,))], -1))
    gx = gx2.nonnegative().sqrt()                              # |G_i x|
    t = 0.5 * (xMx.lo + xMx.hi) / (0.5 * (nu.lo + nu.hi))
    res = _sum_last((Y - X * t[..., None]).square()).nonnegative().sqrt()
    hg = _sum_last(Interval.of(up(g.mag() * h)))
    alpha = up(((xMx + hg) / nu).hi + e0)
    beta = up(up(up(res.hi + _sum_last(Interval.of(up(gx.hi * h))).hi) / norm_x.lo) + e0)
    gnorm = _suffix_sum_last(Interval.of(up(np.abs(b) * k))).hi
    dG = up(_sum_last(Interval.of(up(gnorm * h))).hi + e0)
    gap = down(c - alpha)
    ok = gap > 0.0
    dstar = down(c - up(up(beta * beta) / np.where(ok, gap, 1.0)))
    mu = 2.0 * np.abs(M0).sum(axis=-1).max(axis=-1)
    xx = x[..., :, None] * x[..., None, :]
    M1 = M0 - mu[..., None, None] * xx
    e1 = up(up(4 * UNIT_ROUNDOFF) * (np.abs(M1) + mu[..., None, None] * np.abs(xx)).sum(axis=-1).max(axis=-1) * (1 + 8 * N * UNIT_ROUNDOFF))
    return ok & lambda_max_below(M1, down(dstar - dG), e1)


def _sum_last(x: Interval) -> Interval:
    total = x[..., 0]
    for j in range(1, x.lo.shape[-1]):
        total = total + x[..., j]
    return total


def _cumsum_last(x: Interval) -> Interval:
    out_lo, out_hi = np.empty_like(x.lo), np.empty_like(x.hi)
    acc = x[..., 0]
    out_lo[..., 0], out_hi[..., 0] = acc.lo, acc.hi
    for j in range(1, x.lo.shape[-1]):
        acc = acc + x[..., j]
        out_lo[..., j], out_hi[..., j] = acc.lo, acc.hi
    return Interval(out_lo, out_hi)


def _suffix_sum_last(x: Interval) -> Interval:
    return _suffix_sums(x)


def _t_minus_float(T: np.ndarray, H: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(A, e): A = fl(T - blkdiag(H, 0)) and e >= ||A - (T - blkdiag(H_exact, 0))||_2 when
    |H - H_exact| <= r entrywise (one rounding per entry, then Weyl with the row-sum norm)."""
    n, N = H.shape[-1], T.shape[0]
    A = np.array(np.broadcast_to(T, H.shape[:-2] + T.shape))
    A[..., :n, :n] = T[:n, :n] - H
    err = up(UNIT_ROUNDOFF * np.abs(A[..., :n, :n]).sum(axis=-1).max(axis=-1) * (1.0 + 4 * (N + 1) * UNIT_ROUNDOFF))
    return A, up(up(err + n * r) * (1.0 + 4 * UNIT_ROUNDOFF))


def _t_minus(T: np.ndarray, H: Interval) -> Interval:
    """T - blkdiag(H, 0) as an interval matrix (T exact floats)."""
    n = H.lo.shape[-1]
    shape = H.lo.shape[:-2] + T.shape
    lo, hi = np.broadcast_to(T, shape).copy(), np.broadcast_to(T, shape).copy()
    D = Interval.of(T[:n, :n]) - H
    lo[..., :n, :n], hi[..., :n, :n] = D.lo, D.hi
    return Interval(lo, hi)


class TreeHessian:
    """The general enclosure: interval evaluation of every entry's sympy tree."""

    name = "general"

    def __init__(self, d: Derivation):
        n = d.n
        self.n = n
        self._pairs = [(i, j) for i in range(n) for j in range(i + 1)]
        exprs = [d.dtau_g_dq[i, j] for i, j in self._pairs]
        self._eval = tree_evaluator(exprs, d.q)

    def split_scores(self, lo, hi):
        return hi - lo

    def _assemble(self, vals, batch: tuple[int, ...], intervals: bool):
        if intervals:
            lo, hi = np.empty(batch + (self.n, self.n)), np.empty(batch + (self.n, self.n))
            for (i, j), v in zip(self._pairs, vals):
                lo[..., i, j] = lo[..., j, i] = v.lo
                hi[..., i, j] = hi[..., j, i] = v.hi
            return Interval(lo, hi)
        H = np.empty(batch + (self.n, self.n))
        for (i, j), v in zip(self._pairs, vals):
            H[..., i, j] = H[..., j, i] = v
        return H

    def hessians(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        return self._assemble(self._eval([q[..., i] for i in range(self.n)]), q.shape[:-1], False)

    def quad_grad(self, q: np.ndarray, x: np.ndarray, h: float = 1e-6) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        out = np.empty(q.shape)
        for i in range(self.n):
            e = np.zeros(self.n)
            e[i] = h
            Hp, Hm = self.hessians(q + e), self.hessians(q - e)
            out[..., i] = np.einsum("...i,...ij,...j->...", x, Hp - Hm, x) / (2 * h)
        return out

    def interval_hessians(self, lo: np.ndarray, hi: np.ndarray) -> Interval:
        vals = self._eval([Interval(lo[..., i], hi[..., i]) for i in range(self.n)])
        return self._assemble(vals, lo.shape[:-1], True)

    def norm_upper(self, lo, hi, state=None):
        return norm2_upper(self.interval_hessians(lo, hi)), np.empty((len(lo), 0))

    def eig_lower(self, T, lo, hi, state=None):
        return lambda_min_lower(_t_minus(T, self.interval_hessians(lo, hi))), np.empty((len(lo), 0))

    def norm_below(self, lo, hi, c):
        return self.norm_upper(lo, hi)[0] <= c

    def eig_above(self, T, lo, hi, c):
        return self.eig_lower(T, lo, hi)[0] >= c


def enclosure_for(d: Derivation, method: str = "auto") -> HessianEnclosure:
    """The enclosure to use: ``structured`` for planar chains (``auto`` checks the identity
    d tau_g/dq = sum_m w_m v_m v_m^T against the symbolic Jacobian at fixed points first),
    ``general`` for the sympy-tree path."""
    if method not in ("auto", "structured", "general"):
        raise OptionError(f"method must be 'auto', 'structured' or 'general', got {method!r}")
    if method == "general":
        return TreeHessian(d)
    try:
        chain = ChainHessian(d)
    except TypeError:
        if method == "structured":
            raise
        return TreeHessian(d)
    if method == "auto":
        q = np.linspace(-2.0, 2.5, 3 * d.n).reshape(3, d.n)
        ref = TreeHessian(d).hessians(q)
        if not np.allclose(chain.hessians(q), ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max()):
            return TreeHessian(d)
    return chain
