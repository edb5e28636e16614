"""The nominal's defect w = T^-1 (f(t, x_nom) - x_nom') over each window of a funnel, bounded
rigorously (issue 14; item 3 of :mod:`hybridwalk.tube.funnel`), for the continuous law and for the
sampled one (:mod:`hybridwalk.tube.sampled`)."""

from __future__ import annotations

import numpy as np

from hybridwalk.bounds.interval import Interval, down, up
from hybridwalk.bounds.spectral import matmul
from hybridwalk.tube.closed_loop import ModeLoop, lead, trail, transposed
from hybridwalk.tube.nominal import HermiteNominal

__all__ = ["defect_bound", "reference_piece"]


def defect_bound(loop: ModeLoop, reference: HermiteNominal, nominal: HermiteNominal, Ti: np.ndarray,
                 windows: np.ndarray, pieces: int = 1, batch: int = 2000, held: Interval | None = None) -> np.ndarray:
    """Item 3 of the module docstring: |T^-1 w(t)| (n, N) over each window, the window cut into
    ``pieces`` equal sub-intervals [a, b], by Taylor's theorem about the midpoint c, component by
    component:

        |w(t)| <= |w(c)| + e |w'(c)| + e^2 / 2 |w''([a, b])|,   e >= max(c - a, b - c),

    w(c) and w'(c) = J(x_nom(c)) x_nom'(c) + (df/dq_d) q_d'(c) - x_nom''(c) enclosed at the point
    (point boxes: tight), and w'' over [a, b] from the second derivatives,

        w'' = (dJ/dy)[x_nom'] x_nom' + J x_nom'' + (d2f/dq_d2)[q_d', q_d'] + (df/dq_d) q_d'' - x_nom'''

    (x_nom''' and q_d''' the splines' constant third derivatives; f is affine in y but for q'',
    :meth:`~hybridwalk.tube.closed_loop.ModeLoop.second_factored`, and in double support
    the spring shift in theta'', :meth:`~hybridwalk.tube.closed_loop.ModeLoop.motor_second`).
    The slack is of second order
    in b - a: the first-order form max(|w(a)|, |w(b)|) + (b - a)/2 |w'([a, b])| lost the
    cancellation inside w' (J x_nom' against x_nom'', each far larger than w' on COMAN's stiff
    drives) to first order. With ``held`` (the sampled law's held voltage of each window, (N, m))
    w = g(x_nom, u_j) - x_nom' with the held-voltage Jacobian J0, and q_d does not enter (the
    reference is sampled with the state)."""
    k = np.asarray(windows)
    n = nominal.x.shape[1]
    nq, m = loop.n, loop.m
    per = max(1, batch // pieces)                       # windows per batch
    out = np.empty((len(k), n))
    for s in range(0, len(k), per):
        kw = k[s:s + per]
        h = nominal.t[kw + 1] - nominal.t[kw]
        U = h[:, None] * np.arange(pieces + 1)[None, :] / pieces
        U[:, -1] = up(h)
        kk, aa, bb = np.repeat(kw, pieces), U[:, :-1].ravel(), U[:, 1:].ravel()
        cc = 0.5 * (aa + bb)
        e = up(np.maximum(up(bb - cc), up(cc - aa)))
        tk = nominal.t[kk]
        # at the midpoint c: w(c) and w'(c)
        _, p, dp, ddp = nominal.over(kk, cc[:, None], cc[:, None])
        _, qd, dqd, _ = reference.over(*reference_piece(reference, down(tk + cc), up(tk + cc)))
        X, QD = trail(p), trail(qd)
        if held is None:
            w0 = trail(loop.rhs(X, QD)) - dp
            w1 = (matmul(loop.jacobian(X), dp[..., None])[..., 0] + matmul(loop.dfdqd(QD), dqd[..., None])[..., 0] - ddp)
        else:
            u = held[s:s + per]
            u = Interval(np.repeat(u.lo, pieces, axis=0).T, np.repeat(u.hi, pieces, axis=0).T)     # (m, N pieces)
            w0 = trail(loop.rhs_held(X, u)) - dp
            w1 = matmul(loop.held_jacobian(X), dp[..., None])[..., 0] - ddp
        # over [a, b]: w''
        _, p, dp, ddp = nominal.over(kk, aa[:, None], bb[:, None])
        dddp = nominal.coefficients(kk)[3] * 6.0
        _, qd, dqd, ddqd = reference.over(*reference_piece(reference, down(tk + aa), up(tk + bb)))
        X, QD = trail(p), trail(qd)
        pre = loop.preconditioned(X)
        R, Z = loop.second_factored(X, pre)                             # (N, j, nq, n)
        Zv = matmul(Z, dp[:, None, :, None])[..., 0]                    # (N, j, nq): Z_j x_nom'
        acc = matmul(R, matmul(transposed(Zv), dp[..., None]))[..., 0]  # (N, nq): R sum_j x_nom'_j Z_j x_nom'
        zero = Interval.of(np.zeros((len(kk), nq + m)))
        motor = -matmul(loop.S, acc[..., None])[..., 0]
        Hm = loop.motor_second(X)                                       # (N, j, m, n) in DS, else None
        if Hm is not None:
            Hv = matmul(Hm, dp[:, None, :, None])[..., 0]               # (N, j, m)
            motor = motor + matmul(transposed(Hv), dp[..., None])[..., 0]
        second = _side_by_side([zero, acc, motor, Interval.of(np.zeros((len(kk), loop.n_const)))])
        if held is None:
            w2 = (second + matmul(loop.jacobian(X, pre), ddp[..., None])[..., 0] + lead(loop.dfdqd2(QD, trail(dqd)))
                  + matmul(loop.dfdqd(QD), ddqd[..., None])[..., 0] - dddp)
        else:
            w2 = second + matmul(loop.held_jacobian(X, pre), ddp[..., None])[..., 0] - dddp
        mag = [matmul(Ti, trail(v)).mag().T for v in (w0, w1, w2)]      # (N, n) each
        bound = up(mag[0] + up(e[:, None] * mag[1]) + up(up(0.5 * up(e * e))[:, None] * mag[2]))
        out[s:s + per] = bound.reshape(len(kw), pieces, n).max(axis=1)
    return out.T


def _side_by_side(parts: list[Interval]) -> Interval:
    """Interval blocks (N, n_i) side by side: (N, sum n_i)."""
    return Interval(np.concatenate([p.lo for p in parts], axis=1), np.concatenate([p.hi for p in parts], axis=1))


def reference_piece(reference: HermiteNominal, t0: np.ndarray, t1: np.ndarray):
    """(piece indices, u0, u1) of the time interval [t0, t1] in ``reference``. The windows are
    built inside pieces (:func:`refined_nodes` shares the reference's nodes), so ends beyond a
    piece by a few ulps are rounding and are clipped to it; anything more is a ValueError."""
    t0, t1 = np.asarray(t0, float), np.asarray(t1, float)
    kr = np.clip(np.searchsorted(reference.t, 0.5 * (t0 + t1), side="right") - 1, 0, len(reference.t) - 2)
    lo, hi = reference.t[kr], reference.t[kr + 1]
    slack = 8 * np.spacing(np.maximum(np.abs(lo), np.abs(hi)))
    if np.any(t1 > hi + slack) or np.any(t0 < lo - slack):
        raise ValueError("window_bounds: a window straddles two pieces of the reference spline")
    u0 = np.maximum(down(t0 - lo), 0.0)
    u1 = np.minimum(up(t1 - lo), up(hi - lo))
    return kr, u0[:, None], np.maximum(u1, u0)[:, None]

