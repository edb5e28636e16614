"""Grid searches bracketed from a hint (hybridwalk.switched.bisection)."""

from __future__ import annotations

import math
import random

import pytest
from hybridwalk.switched.bisection import candidates, grid_mantissa, lowest_certified


@pytest.mark.parametrize("lo, hi, tol", [(0.154, 1.0, 0.1), (0.0, 2.0, 0.03), (1e-3, 7.3, 0.01)])
def test_candidates_are_exact_grid_points_closer_than_the_tolerance(lo, hi, tol):
    pts = candidates(lo, hi, tol)
    M = grid_mantissa(tol)
    assert pts[-1] == hi and all(lo < p for p in pts) and pts == sorted(set(pts))
    for p in pts[:-1]:
        m, e = math.frexp(p)  # p = m 2^e, 0.5 <= m < 1: an integer mantissa in [M, 2M)
        k = next(k for k in range(M.bit_length() - 1, M.bit_length() + 2) if M <= m * 2 ** k < 2 * M)
        assert (m * 2 ** k).is_integer()
    assert all(b - a < tol * b for a, b in zip(pts, pts[1:]))
    assert pts[0] - max(lo, 0.0) < tol * pts[0] or lo <= 0
    # the grid does not depend on the bracket: a point is a candidate of every bracket holding it
    inner = candidates(pts[2], pts[-3], tol)
    assert set(inner[:-1]) <= set(pts)


def _search(n: int, edge: int, hint, top=None):
    calls = []

    def decide(v):
        calls.append(v)
        return v >= edge, v
    pts = [float(i) for i in range(n)]
    return lowest_certified(pts, decide, hint, top=top), calls


def test_every_hint_finds_the_edge_of_monotone_outcomes():
    rng = random.Random(1)
    for _ in range(3000):
        n, edge = rng.randint(1, 80), None
        edge = rng.randint(0, n)  # certified iff index >= edge (edge == n: none)
        for hint in (None, rng.uniform(-2, n + 2), float(edge), float("nan")):
            e, calls = _search(n, edge, hint)
            assert len(calls) == len(set(calls))  # no trial twice
            if edge == n:
                assert not e.found and e.deciding() == ((n - 1.0, n - 1.0),)
                continue
            assert e.value == edge and e.below == (None if edge == 0 else edge - 1.0)
            assert [v for v, _ in e.deciding()] == ([] if edge == 0 else [edge - 1.0]) + [float(edge)]
            if hint == float(edge) and edge > 0:  # (a hint <= 0 is no hint)
                assert len(calls) <= 2  # the hint and the point under it
            if hint is None:
                assert len(calls) <= math.ceil(math.log2(n + 1)) + 2


def test_a_wrong_hint_widens_geometrically():
    _, calls = _search(1000, 10, 900.0)
    assert len(calls) <= 2 * math.ceil(math.log2(1000)) + 1
    _, calls = _search(1000, 990, 10.0)
    assert len(calls) <= 2 * math.ceil(math.log2(1000)) + 1


def test_a_known_top_is_not_tried_again():
    e, calls = _search(10, 3, None, top=(True, 9.0))
    assert e.value == 3 and 9.0 not in calls


def test_non_monotone_outcomes_still_give_a_verified_edge():
    """Certified at 3 and from 6 up, not at 4 and 5: every search ends at a certified point whose
    lower neighbour failed (or the lowest point); which one may depend on the hint."""
    good = {3, 6, 7, 8, 9}
    for hint in (None, 3.0, 4.0, 8.0):
        e = lowest_certified([float(i) for i in range(10)], lambda v: (v in good, v), hint)
        assert e.value in good and (e.below is None or e.below not in good) and e.value - 1 == e.below
    assert lowest_certified([float(i) for i in range(10)], lambda v: (v in good, v), 3.0).value == 3.0


def test_descending_points_snap_the_hint_to_the_easy_side():
    pts = [5.0, 4.0, 3.0, 2.0, 1.0, 0.0]  # decay rates: certified at 2 and below
    calls = []

    def decide(v):
        calls.append(v)
        return v <= 2.0, v
    e = lowest_certified(pts, decide, 2.5)
    assert e.value == 2.0 and e.below == 3.0 and calls == [2.0, 3.0]
