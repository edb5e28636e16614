"""Enclosures of the deviation dynamics (hybridwalk.tube.enclosure) against sampling, and the
cubic Hermite nominal (hybridwalk.tube.nominal)."""

from __future__ import annotations

import numpy as np

from hybridwalk.bounds.interval import Interval
from hybridwalk.tube.enclosure import WindowEnclosure, enclose_window
from hybridwalk.tube.nominal import HermiteNominal, matvec
from tests.tube_systems import Pendulum


def _nominal(pend: Pendulum) -> HermiteNominal:
    t = np.linspace(0.0, 1.0, 11)
    r, dr, _ = pend.ref(t)
    return HermiteNominal.of_system(pend, t, np.stack([r, dr], 1))


def test_the_spline_interpolates_and_its_enclosures_hold():
    pend = Pendulum()
    nom = _nominal(pend)
    assert np.allclose(nom(nom.t), nom.x)
    for k in (0, 4, 9):
        T, p, dp, ddp = nom.over(k, 0.0, nom.t[k + 1] - nom.t[k])
        ts = np.linspace(nom.t[k], nom.t[k + 1], 50)
        values = nom(ts)
        assert np.all(p.lo <= values.min(0)) and np.all(values.max(0) <= p.hi)
        slopes = np.diff(values, axis=0) / np.diff(ts)[:, None]      # mean values of p' lie in its enclosure
        assert np.all(dp.lo <= slopes.min(0)) and np.all(slopes.max(0) <= dp.hi)
        assert T.lo <= nom.t[k] and nom.t[k + 1] <= T.hi


def test_the_window_enclosure_contains_sampled_jacobians_and_defects():
    pend = Pendulum(kp=16.0)
    nom = _nominal(pend)
    radius = np.array([0.3, 1.0])
    rng = np.random.default_rng(0)
    for k in (0, 3, 7):
        W = enclose_window(pend, nom, k, radius, subdivisions=8)
        lo_A, hi_A = W.A_c - W.A_r, W.A_c + W.A_r
        for _ in range(200):
            t = rng.uniform(nom.t[k], nom.t[k + 1])
            x = nom(np.array([t]))[0] + rng.uniform(-1, 1, 2) * radius
            J = np.asarray(pend.jacobian(t, x), float)
            assert np.all(lo_A <= J) and np.all(J <= hi_A)
            _, p, dp, _ = nom.over(k, t - nom.t[k], t - nom.t[k])           # the point t: p'(t) enclosed
            defect = pend.f(Interval.of(t), p) - dp
            assert np.all(W.w_c - W.w_r <= defect.lo) and np.all(defect.hi <= W.w_c + W.w_r)
        assert W.rigorous and W.contains(W)
        assert WindowEnclosure.from_record(W.to_record()).contains(W)


def test_matvec_encloses_the_product():
    A = Interval.of(np.array([[1.0, -2.0], [0.5, 3.0]]), np.array([[1.5, -1.0], [0.5, 3.5]]))
    v = Interval.of(np.array([0.1, -0.2]), np.array([0.3, 0.1]))
    out = matvec(A, v)
    rng = np.random.default_rng(1)
    for _ in range(100):
        a = A.lo + (A.hi - A.lo) * rng.random((2, 2))
        x = v.lo + (v.hi - v.lo) * rng.random(2)
        assert np.all(out.lo <= a @ x) and np.all(a @ x <= out.hi)
