"""Certificates that no common quadratic Lyapunov function exists (the dual of the CQLF LMIs),
against independent facts: fast switching that diverges, the Shorten-Narendra criterion for
pairs of 2 x 2 systems, the primal search finding P, a numpy re-implementation of the adjoint
matrix (hybridwalk.switched.dual; the check itself: test_switched_dual_check.py). COMAN's
linearisations at the end."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
import numpy as np
import pytest
import scipy.linalg

from conftest import (A_BIG, A_SMALL, EMBED, RESETS, SHARED, UNSTABLE_PAIR as PAIR, growth_under_switching,
                      monodromy_radius, numpy_adjoint)
from hybridwalk.model.gains import load_gains
from hybridwalk.per_mode.regulation import closed_loop
from hybridwalk.report.switched import infeasibility_note
from hybridwalk.switched.certificate import _common
from hybridwalk.switched.dual import common_infeasibility
from hybridwalk.switched.error_dynamics import SwitchedOptions, error_dynamics, gravity_ldi, nominal_system

from hybridwalk.switched.lyapunov import common_lyapunov
from hybridwalk.switched.systems import SwitchedSystem

ROOT = Path(__file__).resolve().parents[1]
SCHEMA = json.loads((ROOT / "hybridwalk" / "schemas" / "certificate.schema.json").read_text())

def assert_dual_holds(system: SwitchedSystem, r) -> None:
    """The certificate re-checked with numpy alone: Z, W PSD, M positive definite."""
    assert r.verdict == "certified" and r.exact is True and r.strong, r.message
    for X in [*r.Z.values(), *r.W.values()]:
        assert np.linalg.eigvalsh(X).min() >= -1e-12 * max(np.abs(X).max(), 1e-300)
    M = numpy_adjoint(system, r.Z, r.W)
    d = 1 / np.sqrt(np.diag(M))
    assert np.linalg.eigvalsh(M * d[:, None] * d[None, :]).min() > 1e-6
    assert "no P >= 0, P != 0" in r.statement


def test_dual_certificate_for_a_pair_that_diverges_under_fast_switching():
    r = common_infeasibility(PAIR)
    assert_dual_holds(PAIR, r)
    assert r.min_eigenvalue > 0 and r.trace == pytest.approx(1.0, rel=1e-6)
    assert json.dumps(common_infeasibility(PAIR).to_record()) == json.dumps(r.to_record())   # deterministic
    # the independent fact: some periodic switching of these two stable modes diverges
    fast = [p for p in np.linspace(0.05, 3.0, 120) if monodromy_radius(p) > 1]
    assert fast and growth_under_switching(max(fast, key=monodromy_radius)) > 1e3


@pytest.mark.slow
def test_no_dual_certificate_when_a_common_function_exists():
    assert common_lyapunov(SHARED).verdict == "certified"
    r = common_infeasibility(SHARED)
    assert r.verdict == "not_found" and not r.Z and not r.statement
    assert "no verified certificate" in r.message


def _shorten_narendra(A: np.ndarray, B: np.ndarray) -> bool:
    """Two Hurwitz 2 x 2 matrices have a CQLF iff A B and A B^-1 have no negative real eigenvalue
    (Shorten and Narendra)."""
    for X in (A @ B, A @ np.linalg.inv(B)):
        ev = np.linalg.eigvals(X)
        if np.any((np.abs(ev.imag) < 1e-12) & (ev.real < 0)):
            return False
    return True


@pytest.mark.slow
def test_primal_and_dual_agree_with_the_shorten_narendra_criterion(rng):
    """Random Hurwitz pairs: the dual is certified exactly when the criterion says no CQLF exists
    and the primal exactly when it says one does; never both."""
    seen = []
    while len(seen) < 16:
        A, B = rng.normal(size=(2, 2)), rng.normal(size=(2, 2))
        if max(np.linalg.eigvals(A).real.max(), np.linalg.eigvals(B).real.max()) > -0.05:
            continue
        system = SwitchedSystem({"a": (A,), "b": (B,)}, {})
        exists = _shorten_narendra(A, B)
        primal, dual = common_lyapunov(system, beta_tol=0.1), common_infeasibility(system)
        assert not (primal.certified and dual.certified)
        assert (primal.certified, dual.certified) == (exists, not exists), (A, B, primal.message, dual.message)
        seen.append(exists)
    assert set(seen) == {True, False}


def test_infeasibility_from_a_reset_through_embeddings():
    flows_only = SwitchedSystem({"big": (A_BIG,), "small": (A_SMALL,)}, {}, embeddings=EMBED)
    assert common_lyapunov(flows_only).verdict == "certified"
    assert common_infeasibility(flows_only).verdict == "not_found"
    system = SwitchedSystem({"big": (A_BIG,), "small": (A_SMALL,)}, RESETS, embeddings=EMBED)
    r = common_infeasibility(system)
    assert_dual_holds(system, r)
    assert np.linalg.eigvalsh(r.W[("big", "small")]).max() > 0     # the reset's multiplier is used
    # independent fact: switching every T = 0.05 s diverges (x_1 doubles per cycle, decays e^-2T)
    T = 0.05
    cycle = (scipy.linalg.expm(A_BIG * T) @ RESETS[("small", "big")] @ scipy.linalg.expm(A_SMALL * T)
             @ RESETS[("big", "small")])
    x = np.array([1.0, 1.0])
    for _ in range(20):
        x = cycle @ x
    assert np.linalg.norm(x) > 1e4


# ------------------------------------------------------------------------------------- COMAN


@pytest.fixture(scope="module")
def coman_systems(coman, coman_derivations, coman_functions):
    gains = load_gains(None, coman)
    loops = {m: closed_loop(coman_derivations[m].mode, coman_functions[m]) for m in coman.mode_names}
    dyn = {m: error_dynamics(coman, coman_derivations[m], loops[m], gains) for m in coman.mode_names}
    return nominal_system(coman, dyn), gravity_ldi(coman, dyn)


@pytest.mark.slow
def test_coman_linearisations_have_no_common_function_proved_by_the_dual(coman_systems):
    """The solver reports the CQLF LMIs infeasible; the dual certificate proves it, re-checked with
    numpy here, and the ``common`` section says so: the common function (and the gravity LDI's,
    implied) refuted, schema-valid, worded by the report."""
    nominal, ldi = coman_systems
    common = _common(nominal, ldi, SwitchedOptions(), lambda _m: None)
    assert common.linearisation.verdict == "not_found" and common.linearisation.solver_status == "infeasible"
    assert common.gravity_ldi is None and (common.verdict, common.gravity_verdict) == ("refuted", "refuted")
    dual = common.dual
    assert_dual_holds(nominal, dual)
    out = common.to_record()
    rec = out["linearisation_dual"]
    assert out["linearisation"]["verdict"] == "refuted" and out["gravity_ldi"]["verdict"] == "refuted"
    assert rec["verdict"] == "certified" and rec["exact"] is True and rec["strong"] is True
    assert infeasibility_note(out) == "proved infeasible (dual certificate verified, exact)"
    jsonschema.validate(rec, {"$defs": SCHEMA["$defs"], "$ref": "#/$defs/dual_result"})
    jsonschema.validate(out["gravity_ldi"], {"$defs": SCHEMA["$defs"], "$ref": "#/$defs/implied_result"})
    Z = {k: np.array(v) for k, v in rec["Z"].items()}
    W = {tuple(k.split("->")): np.array(v) for k, v in rec["W"].items()}
    np.testing.assert_array_equal(numpy_adjoint(nominal, Z, W), numpy_adjoint(nominal, dual.Z, dual.W))
