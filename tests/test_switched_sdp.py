"""The SDP layer (hybridwalk.switched.sdp): the solver fallback, balancing, invariant unknowns."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROT, SYM_PAIR, UNSTABLE_PAIR
from hybridwalk.switched.sdp import (EVERY_STATUS, Attempt, balancing_scales, exhausted_verdict, first_verified,
                                     invariant_basis, scaled_system, unscale)


def test_the_fallback_stops_at_the_first_verified_answer():
    calls = []

    def attempt(solver):
        calls.append(solver)
        return Attempt(solver, "solved", True, "P" if solver == "SCS" else None)
    tried = first_verified(attempt, ("CLARABEL", "SCS"))
    assert calls == ["CLARABEL", "SCS"] and tried[-1].certificate == "P"
    calls.clear()
    first_verified(attempt, ("SCS", "CLARABEL"))
    assert calls == ["SCS"]


def test_an_infeasible_status_ends_the_search_unless_told_otherwise():
    def attempt(solver):
        return Attempt(solver, "infeasible", False)
    assert len(first_verified(attempt, ("CLARABEL", "SCS"))) == 1
    assert len(first_verified(attempt, ("CLARABEL", "SCS"), final=())) == 2
    assert exhausted_verdict(first_verified(attempt, ("CLARABEL", "SCS"))) == "not_found"

    def no_answer(solver):
        return Attempt(solver, "solver_error", False)
    assert len(first_verified(no_answer, ("CLARABEL", "SCS"))) == 2
    assert len(first_verified(no_answer, ("CLARABEL", "SCS"), final=EVERY_STATUS)) == 1
    assert exhausted_verdict(first_verified(no_answer, ("CLARABEL", "SCS"))) == "solver_error"
    failed = (Attempt("CLARABEL", "solved", True), Attempt("SCS", "infeasible", False))
    assert exhausted_verdict(failed) == "check_failed"
    with pytest.raises(ValueError):
        first_verified(attempt, ("MOSEK",))


def test_balancing_is_exact_and_respects_the_symmetry():
    skewed = type(UNSTABLE_PAIR)({"a": (np.array([[-1.0, 1e4], [-1e-4, -1.0]]),)}, {})
    scales, common = balancing_scales(skewed)
    s = scales["a"]
    assert common is None and np.all(np.log2(s) == np.round(np.log2(s)))        # powers of 2
    A_s = scaled_system(skewed, scales, None).A["a"][0]
    assert abs(A_s[0, 1]) < 1e2 and abs(A_s[1, 0]) > 1e-2
    P = np.array([[2.0, 0.3], [0.3, 5.0]])
    np.testing.assert_array_equal(unscale(P, s) * s[:, None] * s[None, :], P)   # exact
    sym_scales, _ = balancing_scales(SYM_PAIR)
    np.testing.assert_array_equal(np.abs(ROT).T @ sym_scales["b"], sym_scales["a"])


def test_invariant_basis_spans_the_invariant_symmetric_matrices():
    S = np.array([[0.0, 1.0], [1.0, 0.0]])
    Q = invariant_basis(S)
    assert Q.shape == (4, 2)                      # [[a, b], [b, a]]
    for col in Q.T:
        X = col.reshape(2, 2)
        np.testing.assert_allclose(S @ X @ S.T, X, atol=1e-12)
        np.testing.assert_allclose(X, X.T, atol=1e-12)
