"""Interval primitives enclose the exact values: exact rational arithmetic (fractions) for the
field operations, arb balls (python-flint) for pi, sqrt, cos and sin, sympy at 40 digits for the
tree evaluator."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
import sympy as sp
from flint import arb, ctx
from hypothesis import given, settings
from hypothesis import strategies as st

from hybridwalk.bounds import interval
from hybridwalk.bounds.interval import PI, Interval, tree_evaluator

ctx.prec = 200
finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False)
unit = st.floats(min_value=0.0, max_value=1.0)


@st.composite
def intervals(draw, lo=-1e6, hi=1e6):
    a = draw(st.floats(min_value=lo, max_value=hi, allow_nan=False))
    b = draw(st.floats(min_value=lo, max_value=hi, allow_nan=False))
    return Interval.of(min(a, b), max(a, b))


def _inside(value: Fraction, x: Interval) -> bool:
    lo, hi = float(x.lo), float(x.hi)
    return (lo == -math.inf or Fraction(lo) <= value) and (hi == math.inf or value <= Fraction(hi))


def _pick(x: Interval, t: float) -> float:
    v = float(x.lo) + t * (float(x.hi) - float(x.lo))
    return min(max(v, float(x.lo)), float(x.hi))


@pytest.mark.slow
@settings(max_examples=300, deadline=None)
@given(intervals(), intervals(), unit, unit)
def test_field_operations_enclose_exact_results(x, y, s, t):
    """Including subnormal ends (quotients may overflow to an infinite, still enclosing, end)."""
    a, b = _pick(x, s), _pick(y, t)
    A, B = Fraction(a), Fraction(b)
    assert _inside(A + B, x + y)
    assert _inside(A - B, x - y)
    assert _inside(A * B, x * y)
    assert _inside(A * A, x.square())
    assert _inside(A ** 3, x ** 3)
    assert _inside(A * Fraction(0.1), x * 0.1)
    if not (float(y.lo) <= 0.0 <= float(y.hi)):
        assert _inside(A / B, x / y)


def test_division_by_an_interval_containing_zero_is_refused():
    with pytest.raises(ZeroDivisionError):
        Interval.of(1.0, 2.0) / Interval.of(-1.0, 1.0)


@settings(max_examples=200, deadline=None)
@given(st.floats(min_value=0.0, max_value=1e6), st.floats(min_value=0.0, max_value=1e6), unit)
def test_sqrt_encloses(a, b, t):
    x = Interval.of(min(a, b), max(a, b))
    v = _pick(x, t)
    r = x.sqrt()
    exact = arb(v).sqrt()
    assert arb(float(r.lo)) <= exact <= arb(float(r.hi))


def test_pi_enclosure():
    assert arb(float(PI.lo)) < arb.pi() < arb(float(PI.hi))


def _encloses(x: Interval, ball: arb) -> bool:
    """The ball (of a value in [-1, 1]) lies in [lo, hi]; an end at exactly +-1 may be touched by
    a ball around +-1, whose radius is the only reason it pokes out."""
    lo, hi = float(x.lo), float(x.hi)
    top = arb(hi) >= ball or (hi == 1.0 and ball.contains(1))
    bottom = arb(lo) <= ball or (lo == -1.0 and ball.contains(-1))
    return bool(top and bottom)


def _trig_case(draw):
    kind = draw(st.sampled_from(["narrow", "wide", "straddle", "huge"]))
    if kind == "narrow":
        a = draw(st.floats(min_value=-50.0, max_value=50.0))
        return a, a + draw(st.floats(min_value=0.0, max_value=1e-3))
    if kind == "wide":
        a = draw(st.floats(min_value=-50.0, max_value=50.0))
        return a, a + draw(st.floats(min_value=0.0, max_value=10.0))
    if kind == "straddle":                     # around k pi / 2, down to a few ulps
        k = draw(st.integers(min_value=-30, max_value=30))
        c = k * math.pi / 2
        e1 = draw(st.floats(min_value=0.0, max_value=1e-2))
        e2 = draw(st.floats(min_value=0.0, max_value=1e-2))
        return c - e1, c + e2
    a = draw(st.floats(min_value=-1e12, max_value=1e12))
    return a, a + draw(st.floats(min_value=0.0, max_value=1.0))


@pytest.mark.slow
@settings(max_examples=500, deadline=None)
@given(st.data())
def test_cos_and_sin_enclose_arb_values(data):
    a, b = _trig_case(data.draw)
    x = Interval.of(a, b)
    c, s = x.cos(), x.sin()
    points = [a, b, 0.5 * (a + b)] + [a + t * (b - a) for t in data.draw(st.lists(unit, min_size=1, max_size=5))]
    for p in points:
        p = min(max(p, a), b)
        assert _encloses(c, arb(p).cos()) and _encloses(s, arb(p).sin())
    # exact extrema inside the interval (the true ones: k pi for cos, pi/2 + k pi for sin)
    lo_k, hi_k = math.ceil(a / math.pi) - 1, math.floor(b / math.pi) + 1
    for k in range(lo_k, hi_k + 1) if hi_k - lo_k < 50 else []:
        kpi = arb.pi() * k
        if arb(a) <= kpi <= arb(b):
            assert (float(c.hi) == 1.0) if k % 2 == 0 else (float(c.lo) == -1.0)
        half = kpi + arb.pi() / 2
        if arb(a) <= half <= arb(b):
            assert (float(s.hi) == 1.0) if k % 2 == 0 else (float(s.lo) == -1.0)


@settings(max_examples=300, deadline=None)
@given(st.floats(min_value=-1.0, max_value=1.0), st.floats(min_value=0.0, max_value=1.0), st.lists(unit, min_size=1, max_size=4))
def test_asin_encloses_arb_values(a, width, ts):
    b = min(1.0, a + width)
    x = Interval.of(a, b)
    y = x.asin()
    for p in [a, b] + [a + t * (b - a) for t in ts]:
        p = min(max(p, a), b)
        assert _encloses(y, arb(p).asin())
    assert float(y.hi - y.lo) <= float(np.arcsin(b) - np.arcsin(a)) + 1e-12


def test_asin_refuses_arguments_outside_its_domain():
    with pytest.raises(ValueError, match="outside"):
        Interval.of(0.5, 1.0 + 1e-15).asin()


def test_cos_enclosure_is_tight_on_narrow_intervals():
    x = Interval.of(np.linspace(-20, 20, 1001), np.linspace(-20, 20, 1001) + 1e-6)
    c = x.cos()
    assert np.all(c.hi - c.lo <= 1e-6 + 1e-11)
    assert np.all(Interval.of(-0.1, 0.1).cos().hi == 1.0)
    assert float(Interval.of(3.0, 3.3).cos().lo) == -1.0


def test_libm_error_is_far_inside_the_widening(rng):
    """The enclosure widens libm values by 2^-45 |v| + 2^-50 (1 + |x|); measure the actual error."""
    x = np.concatenate([rng.uniform(-100, 100, 3000), np.arange(-60, 61) * (math.pi / 2),
                        np.nextafter(np.arange(-60, 61) * (math.pi / 2), np.inf)])
    worst = 0.0
    for f, g in ((np.cos, arb.cos), (np.sin, arb.sin)):
        v = f(x)
        for xi, vi in zip(x, v):
            err = abs(g(arb(float(xi))) - arb(float(vi)))
            allowed = 2.0 ** -45 * abs(vi) + 2.0 ** -50 * (1 + abs(xi))
            worst = max(worst, float(err.upper()) / allowed)
    assert worst < 0.01


# ------------------------------------------------------------------------------ tree walker

q = sp.symbols("q1:4", real=True)


@st.composite
def expressions(draw, depth=0):
    if depth >= 3 or draw(st.booleans()) and depth > 0:
        leaf = draw(st.sampled_from(["sym", "int", "float", "rational", "pi"]))
        return {"sym": lambda: q[draw(st.integers(0, 2))], "int": lambda: sp.Integer(draw(st.integers(-5, 5))),
                "float": lambda: sp.Float(draw(st.floats(-3, 3))), "pi": lambda: sp.pi,
                "rational": lambda: sp.Rational(draw(st.integers(-7, 7)), draw(st.integers(1, 9)))}[leaf]()
    op = draw(st.sampled_from(["add", "mul", "sin", "cos", "pow"]))
    a = draw(expressions(depth + 1))
    if op in ("sin", "cos"):
        return getattr(sp, op)(a)
    if op == "pow":
        return a ** draw(st.integers(0, 3))
    b = draw(expressions(depth + 1))
    return a + b if op == "add" else a * b


@pytest.mark.slow
@settings(max_examples=150, deadline=None)
@given(expressions(), st.lists(st.tuples(st.floats(-3, 3), st.floats(0, 2)), min_size=3, max_size=3), unit)
def test_tree_evaluator_encloses_the_expression(expr, box, t):
    f = tree_evaluator([expr], q)
    X = [Interval.of(a, a + w) for a, w in box]
    enclosure = f(X)[0]
    point = [a + t * w for a, w in box]
    point = [min(max(p, a), a + w) for p, (a, w) in zip(point, box)]
    exact = sp.N(expr.subs(dict(zip(q, [sp.Float(p, 30) for p in point]))), 40)
    value = float(f([np.array(p) for p in point])[0])
    assert float(enclosure.lo) - 1e-300 <= float(exact) <= float(enclosure.hi) + 1e-300
    assert math.isclose(value, float(exact), rel_tol=1e-9, abs_tol=1e-9)


def test_tree_evaluator_refuses_unknown_nodes():
    with pytest.raises(TypeError, match="unsupported"):
        tree_evaluator([sp.exp(q[0])], q)
    with pytest.raises(TypeError, match="unknown symbol"):
        tree_evaluator([sp.Symbol("z")], q)


def _every_binade() -> np.ndarray:
    """Floats of every binade of binary64 (subnormal to the largest), both signs: the powers of 2,
    their neighbours and random mantissas, and 0."""
    rng = np.random.default_rng(7)
    e = np.arange(-1074, 1024)
    pow2 = np.ldexp(1.0, e)
    mantissas = np.ldexp(rng.uniform(1.0, 2.0, (8, e.size)), np.maximum(e, -1022)).ravel()
    x = np.concatenate([pow2, np.nextafter(pow2, 0.0), np.nextafter(pow2, np.inf), mantissas, [0.0, np.finfo(float).max]])
    x = x[np.isfinite(x)]
    return np.concatenate([x, -x])


def test_up_and_down_are_at_least_one_float_away_on_every_binade():
    """The fast successor (Rump, Zimmermann, Boldo and Melquiond 2009) against np.nextafter: at or
    beyond the neighbouring float everywhere, and that float itself but near underflow."""
    x = _every_binade()
    assert x.size >= interval._FAST_MIN
    with np.errstate(over="ignore"):  # the largest float's successor is inf
        u, d = interval.up(x), interval.down(x)
        succ, pred = np.nextafter(x, np.inf), np.nextafter(x, -np.inf)
    assert np.all(u >= succ) and np.all(d <= pred)
    normal = (np.abs(x) >= 2.0 ** -1000) & (np.abs(x) < 2.0 ** 1000)
    assert np.array_equal(u[normal], succ[normal]) and np.array_equal(d[normal], pred[normal])
    # beyond the neighbour only by one more float (near underflow), never by more
    with np.errstate(over="ignore"):
        assert np.all(u <= np.nextafter(succ, np.inf)) and np.all(d >= np.nextafter(pred, -np.inf))
    # exact: the true value of x is strictly inside, checked in rationals on a sample
    for v, lo, hi in zip(x[::97], d[::97], u[::97]):
        assert Fraction(float(lo)) < Fraction(float(v)) < Fraction(float(hi))


def test_up_and_down_at_infinities_nan_and_huge_values_take_nextafter():
    """x - e would be nan at x = inf: arrays with inf, nan or an end of 2^1000 or more take
    np.nextafter, so the results are exactly its."""
    n = interval._FAST_MIN
    for special in (np.inf, -np.inf, np.nan, 2.0 ** 1000, np.finfo(float).max):
        x = np.full(n, 1.5)
        x[n // 2] = special
        with np.errstate(over="ignore"):  # nextafter(max, inf) = inf
            np.testing.assert_array_equal(interval.up(x), np.nextafter(x, np.inf))
            np.testing.assert_array_equal(interval.down(x), np.nextafter(x, -np.inf))
    assert interval.up(-np.inf) == -np.finfo(float).max and interval.down(np.inf) == np.finfo(float).max


def test_field_operations_on_large_arrays_enclose_the_exact_results():
    """Arrays large enough for the fast successor: +, -, * and / enclose the exact rational results."""
    rng = np.random.default_rng(3)
    n = 2 * interval._FAST_MIN
    a = rng.standard_normal(n) * 10.0 ** rng.integers(-30, 30, n)
    b = rng.standard_normal(n) * 10.0 ** rng.integers(-30, 30, n)
    A, B = Interval.of(a), Interval.of(b)
    ops = {"+": (A + B, lambda p, q: p + q), "-": (A - B, lambda p, q: p - q), "*": (A * B, lambda p, q: p * q),
           "/": (A / B, lambda p, q: p / q)}
    for name, (res, exact) in ops.items():
        for k in range(0, n, 7):
            v = exact(Fraction(float(a[k])), Fraction(float(b[k])))
            assert Fraction(float(res.lo[k])) <= v <= Fraction(float(res.hi[k])), (name, k)
            assert res.lo[k] < res.hi[k] or v == Fraction(float(res.lo[k]))
