"""Invariant ellipsoids under a bounded input (hybridwalk.switched.ellipsoid)."""

from __future__ import annotations

import numpy as np
import scipy.linalg
from conftest import OSC
from hybridwalk.switched.ellipsoid import (ellipsoid_exact, ellipsoid_margin, invariant_ellipsoid, rate_ellipsoid,
                                           rate_ellipsoid_exact)


def test_rate_ellipsoid_bounds_a_first_order_lag():
    """x' = -2 x + d, |d| <= 1: sup |x| = 1/2 exactly (d = sign); the bound is sound and close."""
    r = rate_ellipsoid(np.array([[-2.0]]), np.array([[1.0]]), 1, exact=True)
    assert r.verified and r.verdict == "certified" and r.exact is True
    assert 0.5 <= r.bound[0] <= 0.5 * 1.05
    rec = r.to_record(3.0)
    assert rec["verified"] is True and rec["bound"] == [3.0 * r.bound[0]] and list(rec)[-1] == "bound"


def test_a_shrunk_rate_ellipsoid_fails_the_exact_check():
    A, B = np.array([[-2.0]]), np.array([[1.0]])
    r = rate_ellipsoid(A, B, 1)
    assert rate_ellipsoid_exact(A, B, r.Q, r.alpha, r.mu)
    assert not rate_ellipsoid_exact(A, B, r.Q, r.alpha, 0.5 * r.mu)


def test_invariant_ellipsoid_of_a_damped_oscillator():
    B = np.array([[0.0], [1.0]])
    P = scipy.linalg.solve_continuous_lyapunov(OSC.T, -np.eye(2))        # He(P A) = -I
    assert np.linalg.eigvalsh(OSC.T @ P + P @ OSC).max() < 0
    c, alpha, mu = invariant_ellipsoid(OSC, B, P, alphas=4)
    assert np.isfinite(c) and alpha > 0 and ellipsoid_margin(OSC, B, P, alpha, mu) <= 0
    assert ellipsoid_exact(OSC, B, P, alpha, mu)
    assert not ellipsoid_exact(OSC, B, P, alpha, 0.1 * mu)
