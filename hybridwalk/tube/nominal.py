"""The systems a tube is about and the nominal trajectory it is centred on.

* :class:`IntervalSystem`: x' = f(t, x) with its Jacobian df/dx and its time derivative df/dt,
  each written once and evaluated either on float arrays (simulation; a trailing axis of samples
  is allowed) or on :class:`hybridwalk.bounds.interval.Interval` (rigorous enclosures). The helpers
  :func:`stack`, :func:`sin`, :func:`cos` and :func:`matvec` let one definition serve both.
* :class:`HermiteNominal`: the nominal x_nom(t), the cubic Hermite spline through samples
  (t_k, x_k) with slopes m_k (by default m_k = f(t_k, x_k)). On [t_k, t_k + h] it is the cubic
  p(t_k + u) = a0 + a1 u + a2 u^2 + a3 u^3 with a0 = x_k, a1 = m_k,
  a2 = (3 (x_{k+1} - x_k)/h - 2 m_k - m_{k+1})/h, a3 = (m_k + m_{k+1} - 2 (x_{k+1} - x_k)/h)/h^2;
  :meth:`HermiteNominal.over` encloses p, p', p'' over u in a subinterval [u0, u1] of [0, h]
  (u >= 0, so the powers of U are tight) by interval arithmetic on these coefficients, which are
  themselves enclosed from the float samples with outward rounding: the enclosures hold for the
  exact spline of the stored floats.
"""

from __future__ import annotations

from typing import Protocol, Sequence

import numpy as np

from hybridwalk.bounds.interval import Interval

__all__ = ["IntervalSystem", "stack", "sin", "cos", "matvec", "rk4_step", "HermiteNominal", "reference_spline"]


class IntervalSystem(Protocol):
    """x' = f(t, x) on floats and on intervals (one definition, :mod:`hybridwalk.tube.nominal`).

    ``f(t, x)`` -> (n,), ``jacobian(t, x)`` -> (n, n) (df/dx), ``dfdt(t, x)`` -> (n,) (the
    partial derivative in t); for intervals every result must enclose the exact values over the
    boxes t, x (outward rounding: build them from :class:`hybridwalk.bounds.interval.Interval`
    operations)."""

    n: int

    def f(self, t, x): ...

    def jacobian(self, t, x): ...

    def dfdt(self, t, x): ...


def stack(parts: Sequence, axis: int = 0):
    """np.stack of float arrays or of intervals (ends stacked; floats taken as exact points)."""
    if any(isinstance(p, Interval) for p in parts):
        ps = [p if isinstance(p, Interval) else Interval.of(p) for p in parts]
        shape = np.broadcast_shapes(*[p.shape for p in ps])
        return Interval(np.stack([np.broadcast_to(p.lo, shape) for p in ps], axis),
                        np.stack([np.broadcast_to(p.hi, shape) for p in ps], axis))
    return np.stack([np.asarray(p, float) for p in parts], axis)


def sin(x):
    """sin of a float array or its rigorous enclosure over an interval."""
    return x.sin() if isinstance(x, Interval) else np.sin(x)


def cos(x):
    """cos of a float array or its rigorous enclosure over an interval."""
    return x.cos() if isinstance(x, Interval) else np.cos(x)


def matvec(A: Interval, v: Interval) -> Interval:
    """A v for an interval matrix and vector: the products, summed by rounded adds (no numpy
    reduction on intervals)."""
    prod = A * Interval(np.asarray(v.lo)[None, :], np.asarray(v.hi)[None, :])
    out = prod[:, 0]
    for j in range(1, A.shape[1]):
        out = out + prod[:, j]
    return out


def rk4_step(f, t: float, y: np.ndarray, h: float) -> np.ndarray:
    """One classical Runge-Kutta step of y' = f(t, y) from (t, y) over h (floats; the nominals and
    the simulations beside a funnel)."""
    k1 = f(t, y)
    k2 = f(t + h / 2, y + h / 2 * k1)
    k3 = f(t + h / 2, y + h / 2 * k2)
    return y + h / 6 * (k1 + 2 * k2 + 2 * k3 + f(t + h, y + h * k3))


class HermiteNominal:
    """The cubic Hermite spline through (t_k, x_k) with slopes m_k (module docstring).

    ``t``: (K+1,) increasing; ``x``, ``m``: (K+1, n); ``m_end`` (K+1, n), default ``m``: the
    slopes at the pieces' right ends, where they differ from the next piece's slope at its start
    (a sampled-data nominal, whose rate jumps where the held voltage does): piece k has the slopes
    m_k and m_end_{k+1}."""

    def __init__(self, t: np.ndarray, x: np.ndarray, m: np.ndarray, m_end: np.ndarray | None = None) -> None:
        self.t = np.asarray(t, float)
        self.x = np.asarray(x, float)
        self.m = np.asarray(m, float)
        self.m_end = self.m if m_end is None else np.asarray(m_end, float)
        if (self.x.shape != self.m.shape or self.m_end.shape != self.m.shape or self.x.shape[0] != len(self.t)
                or np.any(np.diff(self.t) <= 0)):
            raise ValueError("HermiteNominal: t increasing, x, m and m_end of shape (len(t), n)")

    @staticmethod
    def of_system(system: IntervalSystem, t: np.ndarray, x: np.ndarray) -> "HermiteNominal":
        """The spline with slopes m_k = f(t_k, x_k) (floats): exact at the nodes up to rounding."""
        t, x = np.asarray(t, float), np.asarray(x, float)
        return HermiteNominal(t, x, np.asarray(system.f(t, x.T), float).T)

    def coefficients(self, k) -> tuple[Interval, Interval, Interval, Interval, Interval]:
        """(a0, a1, a2, a3, h) of window k, enclosed with outward rounding; ``k`` an index or an
        array of N indices (then a_i is (N, n) and h is (N, 1))."""
        k = np.asarray(k)
        h = Interval.of(self.t[k + 1]) - self.t[k]
        if k.ndim:
            h = Interval(h.lo[:, None], h.hi[:, None])
        x0, x1, m0, m1 = (Interval.of(v) for v in (self.x[k], self.x[k + 1], self.m[k], self.m_end[k + 1]))
        slope = (x1 - x0) / h
        a2 = (slope * 3.0 - m0 * 2.0 - m1) / h
        a3 = (m0 + m1 - slope * 2.0) / h.square()
        return x0, m0, a2, a3, h

    def over(self, k, u0, u1) -> tuple[Interval, Interval, Interval, Interval]:
        """(t, p, p', p'') enclosed for t = t_k + u, u in [u0, u1] with 0 <= u0 <= u1; ``k`` an
        index or an array of N indices (u0, u1 scalars or (N, 1) arrays; then t is (N, 1))."""
        a0, a1, a2, a3, _ = self.coefficients(k)
        U = Interval.of(np.maximum(u0, 0.0), u1)
        U2 = U.square()
        p = a0 + a1 * U + a2 * U2 + a3 * (U2 * U)
        dp = a1 + a2 * (U * 2.0) + a3 * (U2 * 3.0)
        ddp = a2 * 2.0 + a3 * (U * 6.0)
        tk = self.t[np.asarray(k)]
        return U + (tk[:, None] if np.ndim(tk) else tk), p, dp, ddp

    def __call__(self, t: np.ndarray) -> np.ndarray:
        """Float values p(t), shape (len(t), n) (for plots and tests)."""
        t = np.atleast_1d(np.asarray(t, float))
        k = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, len(self.t) - 2)
        h = (self.t[k + 1] - self.t[k])[:, None]
        u = (t - self.t[k])[:, None]
        x0, x1, m0, m1 = self.x[k], self.x[k + 1], self.m[k], self.m_end[k + 1]
        slope = (x1 - x0) / h
        a2 = (3 * slope - 2 * m0 - m1) / h
        a3 = (m0 + m1 - 2 * slope) / h ** 2
        return x0 + m0 * u + a2 * u ** 2 + a3 * u ** 3


def reference_spline(walk, mode: str, first: int, last: int) -> HermiteNominal:
    """q_d in ``mode``'s coordinates as the cubic Hermite spline through the walk's samples first..last
    (two more before, three after: the pieces a stretch's windows may reach), slopes by central differences."""
    tr, qr = walk.t[first - 2:last + 3], walk.reference(mode)[first - 2:last + 3]
    return HermiteNominal(tr, qr, np.gradient(qr, tr, axis=0))
