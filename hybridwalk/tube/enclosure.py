"""Rigorous enclosures of the deviation dynamics over each window's box.

With the nominal p(t) (:class:`hybridwalk.tube.nominal.HermiteNominal`) and d = x - p(t),

    d' = f(t, p(t) + d) - p'(t) = J d + delta(t),     delta(t) = f(t, p(t)) - p'(t),

where, by the mean-value theorem row by row, row i of J is df_i/dx at some point of the segment
[p(t), p(t) + d]. Over window k = [t_k, t_{k+1}] and the box

    B_k = hull{p(t) : t in window k} + {|d_i| <= r_i}

(convex, so it holds every such segment while |d_i| <= r_i), J lies in the interval matrix
df/dx(window k, B_k), evaluated with outward rounding (:class:`hybridwalk.bounds.interval.Interval`),
so d' in {A d + w : A in [A_c - A_r, A_c + A_r], w in [w_c - w_r, w_c + w_r]} (midpoint and
radius rounded so that the interval is inside: :meth:`Interval.mid_rad`). The defect delta is
enclosed by the mean-value form in t on ``subdivisions`` pieces of the window:
delta(t_k) = f(t_k, x_k) - m_k (a point evaluation: zero up to rounding with the default
slopes), delta' = df/dt + J p' - p'' over each piece, swept from the left end and from the right
end, the two enclosures intersected. Valid **only while the state stays in B_k**: the tube's
containment condition (:mod:`hybridwalk.tube.design`) closes that loop.

:class:`WindowEnclosure` also accepts enclosures computed elsewhere (``rigorous=False`` for
sampled ones: then nothing built on them is a certificate).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from hybridwalk.bounds.interval import Interval, up
from hybridwalk.records import as_lists
from hybridwalk.tube.nominal import HermiteNominal, IntervalSystem, matvec

__all__ = ["WindowEnclosure", "enclose_window", "enclose_windows", "hull"]


@dataclass(frozen=True)
class WindowEnclosure:
    """d' in {A d + w : |A - A_c| <= A_r, |w - w_c| <= w_r} (entrywise) for t in [t0, t1] while
    |d_i| <= radius_i. ``rigorous``: computed with outward rounding over the whole box (else,
    e.g., from samples: evidence, not a proof)."""

    t0: float
    t1: float
    radius: np.ndarray
    A_c: np.ndarray
    A_r: np.ndarray
    w_c: np.ndarray
    w_r: np.ndarray
    rigorous: bool = True

    def to_record(self) -> dict[str, Any]:
        return {"t0": self.t0, "t1": self.t1, "radius": as_lists(self.radius), "A_c": as_lists(self.A_c),
                "A_r": as_lists(self.A_r), "w_c": as_lists(self.w_c), "w_r": as_lists(self.w_r),
                "rigorous": self.rigorous}

    @staticmethod
    def from_record(rec: dict[str, Any]) -> "WindowEnclosure":
        arr = lambda k: np.asarray(rec[k], float)  # noqa: E731
        return WindowEnclosure(float(rec["t0"]), float(rec["t1"]), arr("radius"), arr("A_c"), arr("A_r"),
                               arr("w_c"), arr("w_r"), bool(rec["rigorous"]))

    def contains(self, other: "WindowEnclosure") -> bool:
        """Is every (A, w) of ``other`` in this one (same window and radius)? For the re-check:
        a recomputed enclosure must lie inside the stored one."""
        def inside(c, r, c2, r2):   # exact c - r <= c2 - r2 and c2 + r2 <= c + r, from rounded bounds of each side
            lo, hi = Interval.of(c) - r, Interval.of(c) + r
            lo2, hi2 = Interval.of(c2) - r2, Interval.of(c2) + r2
            same = (np.asarray(c) == np.asarray(c2)) & (np.asarray(r2) <= np.asarray(r))   # exact by itself
            return bool(np.all(same | ((lo.hi <= lo2.lo) & (hi2.hi <= hi.lo))))
        return (self.t0 == other.t0 and self.t1 == other.t1 and np.array_equal(self.radius, other.radius)
                and inside(self.A_c, self.A_r, other.A_c, other.A_r) and inside(self.w_c, self.w_r, other.w_c, other.w_r))


def hull(parts: list[Interval]) -> Interval:
    """The interval hull of intervals of one shape."""
    return Interval(np.min([p.lo for p in parts], axis=0), np.max([p.hi for p in parts], axis=0))


def _meet(a: Interval, b: Interval) -> Interval:
    return Interval(np.maximum(a.lo, b.lo), np.minimum(a.hi, b.hi))


def enclose_window(system: IntervalSystem, nominal: HermiteNominal, k: int, radius: np.ndarray,
                   subdivisions: int = 8) -> WindowEnclosure:
    """The enclosure of window k of ``nominal`` with the box half-widths ``radius`` (module
    docstring)."""
    radius = np.asarray(radius, float)
    t0, t1 = float(nominal.t[k]), float(nominal.t[k + 1])
    h = nominal.coefficients(k)[4]
    edges = np.linspace(0.0, t1 - t0, subdivisions + 1)
    pieces = [nominal.over(k, edges[j], float(h.hi) if j == subdivisions - 1 else edges[j + 1])
              for j in range(subdivisions)]
    pad = Interval.of(-radius, radius)
    boxes = [p + pad for _, p, _, _ in pieces]
    T = hull([T for T, _, _, _ in pieces])
    J = system.jacobian(T, hull(boxes))
    ddelta = []
    for Tj, pj, dpj, ddpj in pieces:
        Jp = system.jacobian(Tj, pj)
        ddelta.append(system.dfdt(Tj, pj) + matvec(Jp, dpj) - ddpj)
    at = lambda i: system.f(Interval.of(nominal.t[i]), Interval.of(nominal.x[i])) - nominal.m[i]  # noqa: E731
    widths = [Interval.of(0.0, up(edges[j + 1] - edges[j])) for j in range(subdivisions - 1)]
    widths.append(Interval.of(0.0, up(float(h.hi) - edges[-2])))
    left, D = [], at(k)
    for dd, W in zip(ddelta, widths):
        left.append(D + W * dd)
        D = left[-1]
    right, D = [], at(k + 1)
    for dd, W in zip(reversed(ddelta), reversed(widths)):
        right.append(D - W * dd)
        D = right[-1]
    delta = hull([_meet(a, b) for a, b in zip(left, reversed(right))])
    A_c, A_r = J.mid_rad()
    w_c, w_r = delta.mid_rad()
    return WindowEnclosure(t0, t1, radius, A_c, A_r, w_c, w_r, True)


def enclose_windows(system: IntervalSystem, nominal: HermiteNominal, radius: np.ndarray,
                    subdivisions: int = 8) -> tuple[WindowEnclosure, ...]:
    """Every window's enclosure; ``radius`` (n,) for all windows or (K, n) per window."""
    K = len(nominal.t) - 1
    radius = np.broadcast_to(np.asarray(radius, float), (K, nominal.x.shape[1]))
    return tuple(enclose_window(system, nominal, k, radius[k], subdivisions) for k in range(K))
