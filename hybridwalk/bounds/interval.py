"""Vectorised interval arithmetic over numpy with outward rounding, and a sympy-tree evaluator.

An :class:`Interval` holds two float64 arrays ``lo <= hi`` of any (broadcastable) shape. Every
operation returns an interval that contains every exact real result for exact real operands in
the input intervals (the *inclusion property*). How soundness is ensured:

* **Basic operations** (+, -, *, /, sqrt) are correctly rounded in IEEE 754 binary64 (numpy
  elementwise ufuncs, round to nearest, no fused multiply-add, no extended precision on x86-64).
  The exact result therefore lies between the two floats adjacent to the computed one, and every
  computed lower (upper) end is moved at least one float down (up), to pred(x) (succ(x)) or
  beyond (:func:`down`, :func:`up`). Underflow is covered the same way (the spacing of subnormals
  is 2^-1074); an overflow gives an infinite, still enclosing, end. No numpy reduction (``sum``, ``@``) is used on
  intervals: sums are loops of rounded adds.
* **cos, sin and asin** are libm functions, not correctly rounded. Extrema are located rigorously:
  ``[a, b]`` contains k pi (cos) or pi/2 + k pi (sin) only if the integer k lies in
  ``[a/pi, b/pi]`` widened by 1e-15 relative (the float pi and the division are accurate to
  2e-16 relative), and then the end +-1 is used exactly. Values at the end points come from
  ``np.cos`` / ``np.sin`` and are widened by ``2^-45 |v| + 2^-50 (1 + |x|)``, more than a thousand
  ulps; glibc documents < 1 ulp and SVML 4 ulp, and ``tests/test_interval.py`` measures the error
  against arb ball arithmetic (python-flint). Arguments beyond 1e9 in magnitude give [-1, 1].
  asin is increasing on [-1, 1]: its ends' values, widened the same way.
* **Constants**: a float is exact; pi is enclosed by ``[math.pi, nextafter(math.pi, inf)]``
  (checked against arb in the tests); rationals and wide floats are divided / rounded outward.

Rigorous eigenvalue and norm bounds of (interval) matrices are in :mod:`hybridwalk.bounds.spectral`.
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
from dataclasses import dataclass
from fractions import Fraction
from typing import Callable

import numpy as np
import sympy as sp

__all__ = ["Interval", "PI", "down", "up", "tree_evaluator"]

_INF = np.inf
_TRIG_REL = 2.0 ** -45          # relative widening of libm cos/sin values
_TRIG_ABS = 2.0 ** -50          # absolute widening, per unit of (1 + |argument|)
_TRIG_MAX_ARG = 1e9             # beyond this, cos and sin are enclosed by [-1, 1]


#: phi = u (1 + 2u) and eta = 2^-1074 of Rump, Zimmermann, Boldo and Melquiond (2009).
_PHI = 2.0 ** -53 * (1.0 + 2.0 ** -52)
_SUBNORMAL_MIN = 2.0 ** -1074
#: Arrays of fewer elements, and any with an end of magnitude 2^1000 or more (or inf or nan: x - e
#: would be nan at x = inf), take np.nextafter: faster below this size, and exact everywhere.
_FAST_MIN = 1024
_FAST_MAX_MAG = 2.0 ** 1000


def _step(x, sign: float) -> np.ndarray:
    """x + sign (phi |x| + eta), each operation rounded to nearest: Algorithm 1 of Rump,
    Zimmermann, Boldo and Melquiond, "Computing predecessor and successor in rounding to nearest",
    BIT 49 (2009) 419-431, whose Theorem 2.1 gives succ(x) <= x + e (pred(x) >= x - e) for
    every finite x (e = fl(fl(phi |x|) + eta)); in binary64 it is succ(x) itself but in a narrow
    range near underflow, where it is the float after. About 10x fewer cycles per element than
    np.nextafter (``tests/test_bounds_interval.py`` compares the two on every binade)."""
    if np.size(x) < _FAST_MIN:
        return np.nextafter(x, sign * _INF)
    e = np.abs(x, dtype=np.float64)
    if not e.max() < _FAST_MAX_MAG:  # also False for nan
        return np.nextafter(x, sign * _INF)
    e *= _PHI
    e += _SUBNORMAL_MIN
    return x + e if sign > 0 else x - e


def down(x) -> np.ndarray:
    """A float at or below the float below x: a lower bound of any exact value that rounds to x."""
    return _step(x, -1.0)


def up(x) -> np.ndarray:
    """A float at or above the float above x: an upper bound of any exact value that rounds to x."""
    return _step(x, 1.0)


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

    def asin(self) -> "Interval":
        """Enclosure of arcsin over each interval in [-1, 1] (increasing there): the libm values at
        the ends widened as cos and sin's (module docstring), clipped to [-pi/2, pi/2] enclosed.
        An interval reaching outside [-1, 1] is a ValueError (arcsin is not defined there)."""
        if np.any(self.lo < -1.0) or np.any(self.hi > 1.0):
            raise ValueError("interval asin of an interval reaching outside [-1, 1]")
        fa, fb = np.arcsin(self.lo), np.arcsin(self.hi)
        lo = down(fa - (_TRIG_REL * np.abs(fa) + _TRIG_ABS))
        hi = up(fb + (_TRIG_REL * np.abs(fb) + _TRIG_ABS))
        half_pi = float(np.nextafter(math.pi / 2, _INF))                 # math.pi / 2 is just below pi / 2
        return Interval(np.maximum(lo, -half_pi), np.minimum(hi, half_pi))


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

    outputs = [visit(sp.Float(e) if isinstance(e, (int, float)) else e) for e in exprs]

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
