"""Bisections on a fixed grid, bracketed from a hint (issue 12: warm-started searches).

The dwell-time searches (:mod:`hybridwalk.switched.dwell`) and the decay-rate search
(:mod:`hybridwalk.switched.lyapunov`) look for the edge of a set of certified values: every trial
is one SDP, verified like every result, and a larger dwell time (a smaller decay rate) is easier to
certify. The trial values are points of one fixed grid of the tolerance ``tol`` (relative),

    G(tol) = { m 2^e : M <= m < 2M, e an integer },   M = ceil(1 / tol),

exact binary floats whose neighbours g < g' satisfy g' - g = 2^e <= g' / (M + 1) < tol g'. A
search returns the *edge* of the certified candidates: a certified point whose lower neighbour
(among the candidates) is not certified, or the lowest candidate. Both trials at the edge are
made by every search, so the edge, and what is recorded of it (:meth:`Edge.deciding`), depend only
on the trial outcomes, not on the order in which the search made them:

* **cold** (no hint): bisection on the candidates' indices; the top candidate is tried only
  when the first trial below it fails (it decides nothing otherwise).
* **hinted**: the hint (e.g. the edge in the previous certificate.json) is snapped up to a
  candidate and tried, then its lower neighbour; when they are the edge (an unchanged problem)
  the search ends after these two trials. A wrong hint widens the bracket geometrically (1, 2,
  4, ... candidates away) until it holds the edge, then bisects. A hint is never trusted: it
  only orders the trials, every value claimed is one the search verified.

When the outcomes are monotone along the candidates (all certified above some point, none
below) every search finds the same edge, hinted or cold. When they are not (a solver reporting a
problem infeasible above a certified one), a hinted search may end at another edge than the cold
one: each is a verified certificate whose neighbour below failed, within ``tol`` of that failure.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from typing import Callable, Generic, TypeVar

__all__ = ["FLOOR_OCTAVES", "grid_mantissa", "candidates", "Edge", "lowest_certified"]

#: Below a zero lower end, candidates go down FLOOR_OCTAVES octaves from the upper end.
FLOOR_OCTAVES = 12

R = TypeVar("R")


def grid_mantissa(tol: float) -> int:
    """M = ceil(1 / tol) of the grid G(tol) (module docstring)."""
    if not 0 < tol < 1:
        raise ValueError(f"the relative tolerance must be in (0, 1), got {tol}")
    return math.ceil(1 / tol)


def candidates(lo: float, hi: float, tol: float) -> list[float]:
    """The trial values of a search in (lo, hi], ascending: the points of G(tol) strictly between
    lo and hi, then hi itself (the upper end, which need not lie on the grid). A lower end
    ``lo <= 0`` is raised to 2^-FLOOR_OCTAVES ``hi`` (candidates stay finite)."""
    if not hi > 0 or not math.isfinite(hi):
        raise ValueError(f"the upper end must be positive and finite, got {hi}")
    M = grid_mantissa(tol)
    floor = lo if lo > 0 else math.ldexp(hi, -FLOOR_OCTAVES)
    e_lo = math.frexp(floor)[1] - M.bit_length() - 1
    e_hi = math.frexp(hi)[1] - M.bit_length() + 1
    points = sorted(g for e in range(e_lo, e_hi + 1) for m in range(M, 2 * M)
                    if floor <= (g := math.ldexp(m, e)) < hi and (lo < g))
    return points + [hi]


@dataclass(frozen=True)
class Edge(Generic[R]):
    """The result of :func:`lowest_certified`.

    value, result : the edge (the lowest certified candidate found) and its trial's result; both
                    None when no candidate is certified
    below, below_result : the candidate under the edge and its failed trial's result (None when
                    the edge is the lowest candidate); with no edge, the top candidate and its
                    failed trial's result
    trials        : every trial as (value, result), in the order the search made them
    """

    value: float | None
    result: R | None
    below: float | None
    below_result: R | None
    trials: tuple[tuple[float, R], ...]

    @property
    def found(self) -> bool:
        return self.value is not None

    def deciding(self) -> tuple[tuple[float, R], ...]:
        """The trials that decide the edge, ascending: the failed one under it (with no edge, the
        failed top candidate) and the edge's own. The same for every search order that reaches
        this edge (module docstring)."""
        out = () if self.below is None else ((self.below, self.below_result),)
        return out + (() if self.value is None else ((self.value, self.result),))


def lowest_certified(points: list[float], decide: Callable[[float], tuple[bool, R]],
                     hint: float | None = None, *, top: tuple[bool, R] | None = None) -> Edge[R]:
    """The edge of the certified values among ``points`` (ordered from hard to easy: ascending
    dwell times, descending decay rates): ``decide(value)`` runs one trial and says whether it
    certified. Cold bisection or, with ``hint``, a bracket grown from the hint, snapped to the
    nearest candidate on the easy side (module docstring). The value before ``points[0]`` counts
    as not certified (the caller's lower end); ``top``: the outcome of the last candidate when
    the caller has it already (not tried again)."""
    n = len(points)
    if n == 0:
        raise ValueError("no candidates")
    outcome: dict[int, tuple[bool, R]] = {} if top is None else {n - 1: top}
    trials: list[tuple[float, R]] = []

    def ok(i: int) -> bool:
        if i not in outcome:
            outcome[i] = decide(points[i])
            trials.append((points[i], outcome[i][1]))
        return outcome[i][0]

    def none() -> Edge[R]:
        return Edge(None, None, points[n - 1], outcome[n - 1][1], tuple(trials))

    lo, hi = -1, n  # lo: not certified (-1: below the candidates); hi: certified (n: none known yet)
    if hint is not None and math.isfinite(hint) and hint > 0:
        ascending = points[0] <= points[-1]
        k = min(bisect.bisect_left(points, hint) if ascending else bisect.bisect_left([-p for p in points], -hint),
                n - 1)
        if ok(k):
            hi, step = k, 1
            while hi > 0:
                j = max(hi - step, 0)
                if not ok(j):
                    lo = j
                    break
                hi, step = j, 2 * step
        else:
            lo, step = k, 1
            while hi == n:
                if lo == n - 1:
                    return none()
                j = min(lo + step, n - 1)
                if ok(j):
                    hi = j
                else:
                    lo, step = j, 2 * step
    while hi - lo > 1:
        if hi == n and lo == n - 2:  # only the top candidate is left
            if not ok(n - 1):
                return none()
            hi = n - 1
            continue
        mid = (lo + min(hi, n - 1)) // 2
        if ok(mid):
            hi = mid
            continue
        lo = mid
        if hi == n:  # nothing certified yet: is the top candidate certified at all?
            if not ok(n - 1):
                return none()
            hi = n - 1
    return Edge(points[hi], outcome[hi][1], None if lo < 0 else points[lo], None if lo < 0 else outcome[lo][1],
                tuple(trials))
