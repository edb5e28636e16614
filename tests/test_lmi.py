"""Switched-system LMIs on textbook cases with known answers, and the independent re-check."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from hybridwalk.lmi import SwitchedSystem, common_lyapunov, dwell_time, verify

# Both have symmetric part -I: P = I is a common quadratic Lyapunov function (decay rate 1).
SHARED = SwitchedSystem({"a": (np.array([[-1.0, 1.0], [-1.0, -1.0]]),), "b": (np.array([[-1.0, -2.0], [2.0, -1.0]]),)},
                        {("a", "b"): np.eye(2), ("b", "a"): np.eye(2)})

# Both Hurwitz (eigenvalues -0.1 +- i sqrt(2)), but switching between them can diverge.
A1 = np.array([[-0.1, -1.0], [2.0, -0.1]])
A2 = np.array([[-0.1, -2.0], [1.0, -0.1]])
UNSTABLE_PAIR = SwitchedSystem({"a": (A1,), "b": (A2,)}, {("a", "b"): np.eye(2), ("b", "a"): np.eye(2)})


def test_common_function_found_for_a_shared_pair():
    r = common_lyapunov(SHARED, exact=True)
    assert r.verdict == "certified" and r.exact is True
    assert r.decay_rate == pytest.approx(1.0, rel=5e-3)
    P = r.P["a"]
    for A in (SHARED.A["a"][0], SHARED.A["b"][0]):
        assert np.linalg.eigvalsh(A.T @ P + P @ A + 2 * 0.99 * r.decay_rate * P).max() < 0


def test_no_common_function_for_a_destabilising_pair():
    r = common_lyapunov(UNSTABLE_PAIR)
    assert r.verdict == "not_found" and r.solver_status == "infeasible" and not r.P
    assert "infeasible" in r.message


def _monodromy_radius(period: float) -> float:
    return max(abs(np.linalg.eigvals(scipy.linalg.expm(A2 * period) @ scipy.linalg.expm(A1 * period))))


def test_dwell_time_of_a_destabilising_pair_separates_fast_and_slow_switching():
    r = dwell_time(UNSTABLE_PAIR, exact=True, mode_dependent=False)
    assert r.verdict == "certified" and r.exact is True
    T = r.dwell["a"]
    assert 0 < T < 10
    # periodic switching with period T (dwell T in each mode) converges, as certified ...
    assert _monodromy_radius(T) < 1
    # ... and some faster periodic switching diverges, so no certificate could go much lower
    fast = [p for p in np.linspace(0.05, T, 200) if _monodromy_radius(p) > 1]
    assert fast, "expected a divergent switching faster than the certified dwell time"
    x = np.array([1.0, 0.0])
    p = max(fast, key=_monodromy_radius)
    for _ in range(200):
        x = scipy.linalg.expm(A2 * p) @ scipy.linalg.expm(A1 * p) @ x
    assert np.linalg.norm(x) > 1e3


def test_mode_dependent_dwell_times_are_no_larger():
    uniform = dwell_time(UNSTABLE_PAIR, mode_dependent=False)
    md = dwell_time(UNSTABLE_PAIR, mode_dependent=True)
    assert md.verdict == "certified"
    assert all(md.dwell[m] <= uniform.dwell[m] * (1 + 1e-9) for m in ("a", "b"))
    ok, _, _, _ = verify(UNSTABLE_PAIR, md.P, dwell=md.dwell)
    assert ok


def test_a_tampered_certificate_fails_verification():
    r = dwell_time(UNSTABLE_PAIR, mode_dependent=False)
    ok, _, _, _ = verify(UNSTABLE_PAIR, r.P, dwell=r.dwell, exact=True)
    assert ok
    tampered = {m: P.copy() for m, P in r.P.items()}
    tampered["a"][0, 0] *= 0.5
    ok, _, _, msg = verify(UNSTABLE_PAIR, tampered, dwell=r.dwell, exact=True)
    assert not ok and "failed" in msg
    short = {m: 0.5 * T for m, T in r.dwell.items()}  # claiming a shorter dwell time than certified
    ok, _, _, _ = verify(UNSTABLE_PAIR, r.P, dwell=short)
    assert not ok


def test_unstable_mode_is_never_certified():
    unstable = SwitchedSystem({"a": (np.array([[0.1, 1.0], [-1.0, 0.1]]),), "b": (A2,)},
                              {("a", "b"): np.eye(2), ("b", "a"): np.eye(2)})
    assert common_lyapunov(unstable).verdict == "not_found"
    assert dwell_time(unstable, T_max=5.0).verdict == "not_found"
