"""Common and mode-wise quadratic Lyapunov functions (hybridwalk.switched.lyapunov) on textbook cases."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import A2, B_K, C_K, OSC, SHARED, UNSTABLE_PAIR
from hybridwalk.switched.check import verify
from hybridwalk.switched.lyapunov import common_lyapunov, mode_lyapunov
from hybridwalk.switched.systems import SwitchedSystem


@pytest.mark.slow
def test_common_function_found_for_a_shared_pair():
    r = common_lyapunov(SHARED, exact=True)
    assert r.verdict == "certified" and r.exact is True
    assert r.decay_rate == pytest.approx(1.0, rel=5e-3)
    P = r.P["a"]
    for A in (SHARED.A["a"][0], SHARED.A["b"][0]):
        assert np.linalg.eigvalsh(A.T @ P + P @ A + 2 * 0.99 * r.decay_rate * P).max() < 0
    rec = r.to_record()
    assert rec["verdict"] == "certified" and rec["decay_rate"] == r.decay_rate
    assert rec["P"]["a"] == P.tolist() and len(rec["history"]) == len(r.history)


def test_no_common_function_for_a_destabilising_pair():
    r = common_lyapunov(UNSTABLE_PAIR)
    assert r.verdict == "not_found" and r.solver_status == "infeasible" and not r.P
    assert "infeasible" in r.message


def test_unstable_mode_is_never_certified():
    unstable = SwitchedSystem({"a": (np.array([[0.1, 1.0], [-1.0, 0.1]]),), "b": (A2,)},
                              {("a", "b"): np.eye(2), ("b", "a"): np.eye(2)})
    assert common_lyapunov(unstable).verdict == "not_found"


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
    assert not verify(sys_u, {}, decay_rate=r.decay_rate, multipliers=r.multipliers).ok
    assert verify(sys_u, r.P, decay_rate=r.decay_rate, multipliers=r.multipliers, exact=True).ok
    bad = {k: -v for k, v in r.multipliers.items()}
    assert not verify(sys_u, r.P, decay_rate=r.decay_rate, multipliers=bad).ok
    assert not verify(sys_u, r.P, decay_rate=r.decay_rate, multipliers={}).ok


def test_the_solver_order_is_an_argument():
    r = common_lyapunov(SHARED, beta_tol=1e-2, solvers=("SCS",))
    assert r.verdict == "certified" and r.solver == "SCS" and {h["solver"] for h in r.history} == {"SCS"}
    assert common_lyapunov(SHARED, beta_tol=1e-2).solver == "CLARABEL"
    with pytest.raises(ValueError):
        common_lyapunov(SHARED, solvers=("MOSEK",))
