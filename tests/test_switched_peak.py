"""Peak-to-peak gains (hybridwalk.switched.peak): closed forms, then the COMAN modes of the committed
certificate against a float quadrature, the worst-case (bang-bang) input and the invariant
ellipsoids, which can only be larger."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from hybridwalk.switched.ellipsoid import rate_ellipsoid
from hybridwalk.switched.peak import l1_gain

CERT = Path(__file__).resolve().parents[1] / "certificates" / "coman" / "certificate.json"


def _closed(upper: float, lower: float, exact: float, rtol: float) -> None:
    assert lower <= exact <= upper
    assert upper - lower <= rtol * exact


def test_first_order_lag_and_damped_oscillator():
    """int_0^inf e^-at = 1/a; int_0^inf e^-st |sin wt| dt = w / (s^2 + w^2) coth(pi s / (2 w))."""
    g = l1_gain(np.array([[-2.0]]), np.array([[1.0]]), np.array([[1.0]]))
    assert g.verified and g.lyapunov == "modal"
    _closed(g.upper[0], g.lower[0], 0.5, 1e-5)
    s, w = 0.7, 40.0
    A = np.array([[-s, w], [-w, -s]])
    g = l1_gain(A, np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]]))
    _closed(g.upper[0], g.lower[0], w / (s * s + w * w) / np.tanh(np.pi * s / (2 * w)), 1e-4)


def test_jordan_block_falls_back_to_a_lyapunov_equation():
    """A = [[-1, 1], [0, -1]] has no modal basis; h(t) = t e^-t, whose integral is 1 (the
    Lyapunov-equation norms are looser, hence the larger tail)."""
    g = l1_gain(np.array([[-1.0, 1.0], [0.0, -1.0]]), np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]]))
    assert g.verified and g.lyapunov == "lyapunov equation"
    _closed(g.upper[0], g.lower[0], 1.0, 1e-3)


def test_unstable_system_is_not_verified():
    g = l1_gain(np.array([[0.5]]), np.array([[1.0]]), np.array([[1.0]]))
    assert not g.verified and np.isinf(g.upper).all()


@pytest.fixture(scope="module")
def modes():
    cert = json.loads(CERT.read_text())["switched"]
    out = {}
    for m in ("rss", "ds"):
        A, B = np.array(cert["modes"][m]["A"]), np.array(cert["modes"][m]["rate_input"])
        C = np.eye(len(A))[:B.shape[1]]
        out[m] = (A, B, C, l1_gain(A, B, C), np.array(cert["tracking"]["per_mode"][m]["bound_per_rate"]))
    return out


def _float_l1(A, B, C, horizon: float, dt: float, chunk: int = 256) -> np.ndarray:
    """Trapezoidal int_0^horizon |C exp(A t) B| dt on samples from scipy's expm (float only)."""
    E = scipy.linalg.expm(A * dt)
    powers = [np.eye(len(A))]
    for _ in range(chunk):
        powers.append(E @ powers[-1])
    CP = np.einsum("ki,jin->jkn", C, np.array(powers))          # C E^j, j = 0..chunk
    Y, total = B.copy(), np.zeros((C.shape[0], B.shape[1]))
    for _ in range(int(np.ceil(horizon / dt / chunk))):
        H = np.abs(CP @ Y)                                      # |h| at t + j dt
        total += (H[0] / 2 + H[1:-1].sum(axis=0) + H[-1] / 2) * dt
        Y = powers[-1] @ Y
    return total.sum(axis=1)


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["rss", "ds"])
def test_coman_gain_brackets_a_float_quadrature(mode, modes):
    """The rigorous bounds bracket a fine trapezoidal rule (step 2e-5 s, twice the horizon; its
    own error is ~1e-8 relative, hence the 1e-7 slack) and are within 1e-4 of each other."""
    A, B, C, g, _ = modes[mode]
    assert g.verified, g.message
    est = _float_l1(A, B, C, 2 * g.horizon, 2e-5)
    assert np.all(g.upper >= est * (1 - 1e-7)) and np.all(g.lower <= est * (1 + 1e-7))
    assert np.all(g.upper <= est * (1 + 1e-4))
    assert np.all(g.tail <= 1e-5 * g.upper)


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["rss", "ds"])
def test_bang_bang_input_attains_the_gain(mode, modes):
    """d_l(s) = sign h_kl(T - s) (r = 1), simulated exactly for piecewise-constant input on a
    1e-4 s grid (one simulation per joint k, as the columns of X), drives joint k to within 0.1 %
    of its gain at T, and no joint ever past the largest bound."""
    A, B, C, g, _ = modes[mode]
    dt = 1e-4
    steps = int(round(g.horizon / dt))
    n, m = B.shape
    Z = np.zeros((n + m, n + m))
    Z[:n, :n], Z[:n, n:] = A * dt, B * dt
    EZ = scipy.linalg.expm(Z)
    E, Gam = EZ[:n, :n], EZ[:n, n:]
    H = np.empty((steps, C.shape[0], m))          # h at the cell midpoints
    Y = scipy.linalg.expm(A * dt / 2) @ B
    for j in range(steps):
        H[j] = C @ Y
        Y = E @ Y
    X, peak = np.zeros((n, C.shape[0])), 0.0
    for j in range(steps):
        X = E @ X + Gam @ np.sign(H[steps - 1 - j]).T
        peak = max(peak, float(np.abs(C @ X).max()))
    assert np.all(np.diag(C @ X) >= 0.999 * g.upper)
    assert peak <= g.upper.max()


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["rss", "ds"])
def test_ellipsoid_bounds_are_not_below_the_exact_worst_case(mode, modes):
    """The peak-to-peak gain is the exact worst case, so any valid bound is >= its rigorous lower
    bound: the committed per-mode ellipsoid bounds and a fresh :func:`hybridwalk.switched.ellipsoid.rate_ellipsoid`."""
    A, B, C, g, committed = modes[mode]
    assert np.all(committed >= g.lower)
    abscissa = -float(np.linalg.eigvals(A).real.max())
    el = rate_ellipsoid(A, B, C.shape[0], alpha=abscissa, blocks=(len(A) // 2, len(A) // 2))
    assert el.verified
    assert np.all(el.bound >= g.lower)


@pytest.mark.slow
def test_per_mode_record_reports_the_tighter_verified_bound(modes):
    """The certificate's per-mode record keeps both bounds and reports, joint by joint, the
    smaller verified one (the exact worst case here), in plain JSON; a bound from the ellipsoid
    checked in floating point only is "numerical", never "certified"."""
    from hybridwalk.switched.error_bounds import ModeTracking
    A, B, C, g, _ = modes["ds"]
    el = rate_ellipsoid(A, B, C.shape[0], alpha=-float(np.linalg.eigvals(A).real.max()), blocks=(9, 9))
    rec = json.loads(json.dumps(ModeTracking(el, g, 2.0, np.zeros(3)).to_record()))
    assert rec["verdict"] == "certified" and rec["exact"] and rec["bound_source"] == ["l1"] * 3
    np.testing.assert_array_equal(rec["bound"], 2.0 * g.upper)
    np.testing.assert_array_equal(rec["ellipsoid"]["bound"], 2.0 * el.bound)
    assert np.all(np.array(rec["l1_lower_bound"]) <= np.array(rec["l1_bound"]))
    unverified = ModeTracking(el, dataclasses.replace(g, verified=False), 1.0, np.zeros(3)).to_record()
    assert unverified["bound_source"] == ["ellipsoid"] * 3 and unverified["bound"] == list(el.bound)
    assert el.exact is None and unverified["verdict"] == "numerical" and unverified["exact"] is False
    neither = ModeTracking(dataclasses.replace(el, verdict="check_failed"), dataclasses.replace(g, verified=False), 1.0,
                           np.zeros(3))
    assert neither.verdict == "not_found" and neither.bound_source == ("none",) * 3
