"""The drive saturation against a direct numpy reading of its definition, the current limit
read as motor torque, and the band-free case equal to a plain clamp."""

from __future__ import annotations

import casadi as ca
import numpy as np

from hybridwalk.model.drives import DriveLimits, shipped_drive_limits
from hybridwalk.walk.saturation import drive_saturation, mode_saturation


def _casadi(u_max, gain, band):
    u, w = ca.SX.sym("u", len(u_max)), ca.SX.sym("w", len(u_max))
    return ca.Function("sat", [u, w], [drive_saturation(u, w, u_max, gain, band)])


def test_saturation_is_the_band_then_the_supply(rng):
    u_max, gain, band = np.full(4, 24.0), np.full(4, 25.52 / 6.175), np.full(4, 8.03)
    f = _casadi(u_max, gain, band)
    for _ in range(200):
        u, w = rng.uniform(-60, 60, 4), rng.uniform(-8, 8, 4)
        out = np.asarray(f(u, w)).ravel()
        emf = gain * w
        expected = np.clip(np.clip(u, emf - band, emf + band), -u_max, u_max)
        np.testing.assert_array_equal(out, expected)
        # what it means: the motor torque V u - D w within 8.03 V x V unless the supply binds
        V, D = 6.175, 25.52
        tau = V * out - D * w
        inside = np.abs(emf) <= u_max - band
        assert np.all(np.abs(tau[inside]) <= V * band[0] * (1 + 1e-12))
        assert np.all(np.abs(out) <= 24.0)
        untouched = (np.abs(u - emf) <= band) & (np.abs(u) <= u_max)
        np.testing.assert_array_equal(out[untouched], u[untouched])


def test_no_current_limit_is_a_plain_clamp(rng):
    f = _casadi(np.full(3, 5.0), np.full(3, 4.0), np.full(3, np.inf))
    u, w = rng.uniform(-20, 20, 3), rng.uniform(-100, 100, 3)
    np.testing.assert_array_equal(np.asarray(f(u, w)).ravel(), np.clip(u, -5.0, 5.0))


def test_mode_saturation_in_mode_coordinates_equals_physical(coman, rng):
    """The band is odd in the sign of E_m: saturating in the mode's coordinates and embedding
    equals saturating the physical voltages with each physical drive's own limits."""
    lim = shipped_drive_limits(coman)
    for mode in coman.mode_names:
        Em = coman.motor_embedding(mode)
        sat = mode_saturation(lim, coman, mode)
        u, w = ca.SX.sym("u", 6), ca.SX.sym("w", 6)
        f = ca.Function("f", [u, w], [sat(u, w)])
        for _ in range(20):
            up, wp = rng.uniform(-40, 40, 6), rng.uniform(-5, 5, 6)
            mode_out = Em @ np.asarray(f(Em.T @ up, Em.T @ wp)).ravel()
            g, b = 25.52 / 6.175, 12 * 25.52 / 6.175 ** 2   # D/V, i_max D / V^2 = 8.03 V
            phys = np.clip(np.clip(up, g * wp - b, g * wp + b), -24, 24)
            np.testing.assert_allclose(mode_out, phys, rtol=1e-14, atol=1e-13)
    assert not DriveLimits.voltage_only(coman).has_current_limit
