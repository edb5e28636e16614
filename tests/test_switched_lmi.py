"""Switched-system LMIs on textbook cases with known answers, and the independent re-check."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from conftest import A1, A2, growth_under_switching, monodromy_radius as _monodromy_radius
from hybridwalk.switched.lmi import SwitchedSystem, common_lyapunov, dwell_time, verify

# Both have symmetric part -I: P = I is a common quadratic Lyapunov function (decay rate 1).
SHARED = SwitchedSystem({"a": (np.array([[-1.0, 1.0], [-1.0, -1.0]]),), "b": (np.array([[-1.0, -2.0], [2.0, -1.0]]),)},
                        {("a", "b"): np.eye(2), ("b", "a"): np.eye(2)})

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
    assert growth_under_switching(max(fast, key=_monodromy_radius)) > 1e3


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


# --------------------------------------------------------------- embeddings, uncertainty, symmetry

from hybridwalk.switched.lmi import (Symmetry, dwell_certificate, min_dwell, mode_lyapunov, rate_ellipsoid,  # noqa: E402
                            robust_dwell, solver_order)


def test_common_function_through_embeddings():
    """A 2-state mode and a 1-state mode living on the first axis; the reset into the small mode
    projects. P = I works: -I and -1 are both Lyapunov-stable with rate 1."""
    sys_e = SwitchedSystem({"big": (-np.eye(2),), "small": (np.array([[-1.0]]),)},
                           {("big", "small"): np.array([[1.0, 0.0]]), ("small", "big"): np.array([[1.0], [0.0]])},
                           embeddings={"big": np.eye(2), "small": np.array([[1.0], [0.0]])})
    r = common_lyapunov(sys_e, exact=True)
    assert r.verdict == "certified" and r.exact is True and r.P_common.shape == (2, 2)
    assert r.decay_rate == pytest.approx(1.0, rel=5e-3)
    np.testing.assert_allclose(r.P["small"], r.P_common[:1, :1])


# A damped oscillator with an uncertain stiffness k in [1 - rho, 1 + rho]: x'' + 0.4 x' + k x = 0.
OSC = np.array([[0.0, 1.0], [-1.0, -0.4]])
B_K, C_K = np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]])


@pytest.mark.parametrize("rho", [0.1, 0.3])
def test_s_procedure_covers_every_vertex(rho):
    sys_u = SwitchedSystem({"m": (OSC,)}, {}, {"m": (rho * B_K, C_K)})
    r = mode_lyapunov(sys_u, "m", exact=True)
    assert r.verdict == "certified" and r.exact is True and r.decay_rate > 0
    P = r.P["m"]
    for V in sys_u.vertices("m"):                       # the S-procedure implies every vertex LMI
        assert np.linalg.eigvalsh(V.T @ P + P @ V + 2 * r.decay_rate * P).max() < 0


def test_uncertainty_beyond_stability_is_not_found():
    """k in [1 - 1.2, 1 + 1.2] contains negative stiffness: the vertex k = -0.2 is unstable."""
    sys_u = SwitchedSystem({"m": (OSC,)}, {}, {"m": (1.2 * B_K, C_K)})
    assert max(np.linalg.eigvals(V).real.max() for V in sys_u.vertices("m")) > 0
    r = mode_lyapunov(sys_u, "m")
    assert r.verdict == "not_found" and not r.P and r.solver_status is not None


def test_tampered_multipliers_fail():
    sys_u = SwitchedSystem({"m": (OSC,)}, {}, {"m": (0.3 * B_K, C_K)})
    r = mode_lyapunov(sys_u, "m")
    assert r.verdict == "certified"
    assert not verify(sys_u, {}, decay_rate=r.decay_rate, multipliers=r.multipliers)[0]
    assert verify(sys_u, r.P, decay_rate=r.decay_rate, multipliers=r.multipliers, exact=True)[0]
    bad = {k: -v for k, v in r.multipliers.items()}
    assert not verify(sys_u, r.P, decay_rate=r.decay_rate, multipliers=bad)[0]
    assert not verify(sys_u, r.P, decay_rate=r.decay_rate, multipliers={})[0]


# UNSTABLE_PAIR is symmetric: A2 = S A1 S^T for the rotation S (then the resets map I -> -I).
ROT = np.array([[0.0, 1.0], [-1.0, 0.0]])
SYM_PAIR = SwitchedSystem({"a": (A1,), "b": (A2,)}, {("a", "b"): np.eye(2), ("b", "a"): -np.eye(2)},
                          symmetry=Symmetry({"a": "b", "b": "a"}, {"a": ROT, "b": ROT.T}))


def test_a_broken_symmetry_is_refused():
    with pytest.raises(ValueError, match="symmetry does not hold"):
        SwitchedSystem({"a": (A1,), "b": (A1,)}, UNSTABLE_PAIR.resets,
                       symmetry=Symmetry({"a": "b", "b": "a"}, {"a": ROT, "b": ROT.T}))


def test_symmetric_search_finds_the_same_dwell_time():
    plain = dwell_time(UNSTABLE_PAIR, mode_dependent=False, tol=1e-2)
    sym = dwell_time(SYM_PAIR, mode_dependent=False, tol=1e-2, exact=True)
    assert sym.verdict == "certified" and sym.exact is True
    assert sym.dwell["a"] == sym.dwell["b"] == pytest.approx(plain.dwell["a"], rel=3e-2)
    np.testing.assert_allclose(sym.P["b"], ROT @ sym.P["a"] @ ROT.T, rtol=1e-12, atol=1e-12)


def test_min_dwell_and_fixed_dwell_certificates():
    T = dwell_time(UNSTABLE_PAIR, mode_dependent=False).dwell["a"]
    r = min_dwell(UNSTABLE_PAIR, "b", {"a": 3 * T}, T_max=3 * T)
    assert r.verdict == "certified" and r.dwell["b"] <= T * (1 + 1e-9) and r.dwell["a"] == 3 * T
    assert dwell_certificate(UNSTABLE_PAIR, {"a": 2 * T, "b": 2 * T}).verdict == "certified"
    fast = dwell_certificate(UNSTABLE_PAIR, {"a": 0.05 * T, "b": 0.05 * T})
    assert fast.verdict == "not_found" and not fast.P


def test_robust_dwell_with_piecewise_linear_functions():
    """With an uncertain stiffness on both modes the piecewise-linear conditions certify a long
    dwell time, are verified exactly, and refuse one far below the nominal T*."""
    T = dwell_time(UNSTABLE_PAIR, mode_dependent=False).dwell["a"]
    unc = {m: (0.05 * np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]])) for m in ("a", "b")}
    sys_u = SwitchedSystem(UNSTABLE_PAIR.A, UNSTABLE_PAIR.resets, unc)
    r = robust_dwell(sys_u, {"a": 3 * T, "b": 3 * T}, segments=8, exact=True)
    assert r.verdict == "certified" and r.exact is True and len(r.P_nodes["a"]) == 9
    tampered = dict(r.P_nodes)
    tampered["a"] = tuple(0.5 * X if k == 0 else X for k, X in enumerate(r.P_nodes["a"]))
    assert not verify(sys_u, r.P, dwell=r.dwell, P_nodes=tampered, multipliers=r.multipliers)[0]
    assert robust_dwell(sys_u, {"a": 0.1 * T, "b": 0.1 * T}, segments=8).verdict != "certified"


def test_robust_min_dwell_brackets_the_shortest_certified_dwell():
    """The bisection returns a verified certificate (re-checked exactly) at a dwell time no shorter
    than what the nominal system needs (periodic switching between the nominal modes at a
    divergent period is a member of the LDI, so no sound certificate may go below it), and every
    rejected trial lies below the returned dwell time."""
    from hybridwalk.switched.lmi import robust_min_dwell

    T = dwell_time(UNSTABLE_PAIR, mode_dependent=False).dwell["a"]
    unc = {m: (0.05 * np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]])) for m in ("a", "b")}
    sys_u = SwitchedSystem(UNSTABLE_PAIR.A, UNSTABLE_PAIR.resets, unc)
    r = robust_min_dwell(sys_u, "b", {"a": 3 * T}, 0.0, 3 * T, segments=8, tol=0.05, exact=True)
    assert r.verdict == "certified" and r.exact is True and r.dwell["a"] == 3 * T
    Tb = r.dwell["b"]
    assert 0 < Tb <= 3 * T
    ok, *_ = verify(sys_u, r.P, dwell=r.dwell, P_nodes=r.P_nodes, multipliers=r.multipliers, exact=True)
    assert ok
    assert all(h["dwell"] < Tb for h in r.history if h["outcome"] != "certified")
    assert any(h["outcome"] != "certified" for h in r.history) and len(r.history) >= 3
    # stays of 3T in a and Tb in b: the nominal periodic switching contracts, as certified
    mono = scipy.linalg.expm(A2 * Tb) @ scipy.linalg.expm(A1 * 3 * T)
    assert max(abs(np.linalg.eigvals(mono))) < 1
    # an infeasible upper end comes back as not found, never as a certificate
    bad = robust_min_dwell(sys_u, "b", {"a": 0.02 * T}, 0.0, 0.02 * T, segments=8)
    assert bad.verdict != "certified" and not bad.P


def test_rate_ellipsoid_bounds_a_first_order_lag():
    """x' = -2 x + d, |d| <= 1: sup |x| = 1/2 exactly (d = sign); the bound is sound and close."""
    r = rate_ellipsoid(np.array([[-2.0]]), np.array([[1.0]]), 1, exact=True)
    assert r.verified and r.exact is True
    assert 0.5 <= r.bound[0] <= 0.5 * 1.05


def test_solver_order_is_scoped():
    with solver_order("SCS"):
        r = common_lyapunov(SHARED, beta_tol=1e-2)
    assert r.verdict == "certified" and r.solver == "SCS"
    assert common_lyapunov(SHARED, beta_tol=1e-2).solver == "CLARABEL"
    with pytest.raises(ValueError):
        with solver_order("MOSEK"):
            pass
