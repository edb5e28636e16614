"""hybridwalk.bounds.casadi_interval: CasADi SX programs replayed on intervals."""

import casadi as ca
import numpy as np
import pytest

from hybridwalk.bounds.casadi_interval import SUPPORTED, IntervalFunction
from hybridwalk.bounds.interval import Interval


def _program():
    x, y = ca.SX.sym("x", 3), ca.SX.sym("y", 2)
    out1 = ca.vertcat(x[0] * ca.sin(x[1]) - x[2] / (2.0 + x[0] ** 2), ca.sqrt(1.5 + ca.cos(x[2]) * y[0]), -y[1] * 2)
    out2 = ca.reshape(ca.vertcat(1.0 / (3.0 + x[1]), x[0] * y[1], 0, x[2] - y[0]), 2, 2)  # a structural zero
    return ca.Function("f", [x, y], [out1, out2])


def test_the_enclosure_contains_every_sampled_value():
    f = _program()
    F = IntervalFunction(f)
    rng = np.random.default_rng(0)
    c, r = rng.uniform(-1, 1, (5, 40)), rng.uniform(0, 0.3, (5, 40))
    boxes = Interval.of(c - r, c + r)
    o1, o2 = F(boxes[:3], boxes[3:])
    assert o1.shape == (3, 1, 40) and o2.shape == (2, 2, 40)
    for _ in range(30):
        p = c + r * rng.uniform(-1, 1, c.shape)
        for n in range(40):
            v1, v2 = (np.array(v) for v in f(p[:3, n], p[3:, n]))
            assert np.all(o1.lo[..., n] <= v1) and np.all(v1 <= o1.hi[..., n])
            assert np.all(o2.lo[..., n] <= v2) and np.all(v2 <= o2.hi[..., n])


def test_a_point_box_gives_the_float_value_to_rounding_and_zeros_stay_exact():
    f = _program()
    x, y = np.array([0.3, -0.7, 1.1]), np.array([0.4, -2.0])
    o1, o2 = IntervalFunction(f)(Interval.of(x), Interval.of(y))
    v1 = np.array(f(x, y)[0])
    assert np.all(o1.lo <= v1) and np.all(v1 <= o1.hi) and np.max(o1.hi - o1.lo) < 1e-12   # trig values are widened by 2^-45 relative
    assert o2.lo[0, 1] == o2.hi[0, 1] == 0.0


def test_an_operation_outside_the_supported_set_is_refused_by_name():
    x = ca.SX.sym("x")
    with pytest.raises(ValueError, match="'exp' is not supported"):
        IntervalFunction(ca.Function("g", [x], [ca.exp(x)]))
    assert "sqrt" in SUPPORTED and "exp" not in SUPPORTED


def test_wrong_input_sizes_are_refused():
    F = IntervalFunction(_program())
    with pytest.raises(ValueError, match="2 inputs"):
        F(Interval.of(np.zeros(3)))
    with pytest.raises(ValueError, match="input 1 has 3 rows"):
        F(Interval.of(np.zeros(3)), Interval.of(np.zeros(3)))


def test_an_mx_function_is_expanded_first():
    x = ca.MX.sym("x", 2)
    F = IntervalFunction(ca.Function("h", [x], [ca.dot(x, x)]))
    (o,) = F(Interval.of(np.array([-1.0, 2.0]), np.array([1.0, 3.0])))
    assert o.lo[0, 0] <= 4.0 and o.hi[0, 0] >= 10.0
