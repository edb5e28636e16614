"""The per-mode certificate: schema, determinism, the verdicts of (a), (a'), (b) and the theorem
with violating gains, the mirror mode's reuse, and an independent numpy re-check of the committed
COMAN certificate. (Bad gain files: test_model_gains.py; the report: test_report_modes.py; the
shipped gains: test_synthesis_tuning.py.)"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import jsonschema
import numpy as np
import pytest

from hybridwalk.bounds import alpha as bounds
from hybridwalk.model import load_model
from hybridwalk.model.gains import gains_from_dict, load_gains
from hybridwalk.model.postures import nominal_postures
from hybridwalk.report.recheck import load_certificate, recheck
from hybridwalk.per_mode.modes import (CertifyOptions, alpha_run, certify_modes, condition_a, condition_a_prime,
                                       regulation_run, walk_box)
from hybridwalk.per_mode.regulation import derive_closed_loops
from hybridwalk.per_mode.theorems import stiffness_matrix, uniform_K1_for_lambda
from hybridwalk.pipeline import build_certificate, certificate_bytes, certificate_header

ROOT = Path(__file__).resolve().parents[1]
SCHEMA = json.loads((ROOT / "hybridwalk" / "schemas" / "certificate.schema.json").read_text())
FAST = CertifyOptions(regulation_runs=3, regulation_duration=8.0)


def _gains(model, factor=1.5, K2=1.0, K3=0.5):
    """Gains computed from the model: lambda_min(T) = factor * alpha_torus (never typed in)."""
    modes = {}
    derivations, _ = derive_closed_loops(model)
    for mode in model.modes:
        alpha = bounds.alpha_bound(derivations[mode.name], "torus").upper
        K1 = uniform_K1_for_lambda(mode, factor * alpha)
        n = mode.n_drives
        modes[mode.name] = {"K1": [K1] * n, "K2": [K2] * n, "K3": [K3] * n}
    return gains_from_dict({"format": "hybridwalk-gains", "format_version": 1, "model": model.name,
                            "modes": modes}, model)


@pytest.fixture(scope="module")
def chain2_certificate():
    model = load_model("chain2")
    return model, build_certificate(model, _gains(model), FAST)


@pytest.mark.slow
def test_certificate_matches_schema_and_is_deterministic(chain2_certificate):
    model, cert = chain2_certificate
    jsonschema.validate(cert, SCHEMA)
    again = build_certificate(model, _gains(model), FAST)
    assert certificate_bytes(again) == certificate_bytes(cert)
    m = cert["modes"]["ss"]
    for box in ("torus", "limits"):
        assert m["boxes"][box]["theorem"]["verdict"] == "certified"
    assert m["regulation"]["verdict"] == "numerical"


@pytest.mark.slow
def test_chain2_alpha_closed_form(chain2_certificate):
    _, cert = chain2_certificate
    g, A1, A2 = 9.81, 3.0, 1.0
    exact = g * (A1 + 2 * A2 + np.sqrt(A1 ** 2 + 4 * A2 ** 2)) / 2
    al = cert["modes"]["ss"]["boxes"]["torus"]["alpha"]
    assert al["lower"] <= exact * (1 + 1e-12) and exact <= al["upper"]


@pytest.mark.slow
def test_small_K1_refutes_a_and_a_prime_and_the_theorem_is_not_found():
    """lambda_min(T) = alpha / 2: (a) and (a') are refuted on both boxes (for pendulum1 both boxes
    contain q = 0, where ||d tau_g/dq|| = m g l_c), (b) holds, and the theorem is not_found (its
    conditions are sufficient only: never refuted)."""
    model = load_model("pendulum1")
    derivations, loops = derive_closed_loops(model)
    out = certify_modes(model, derivations, loops, _gains(model, factor=0.5), FAST)
    m = out.modes["ss"]
    assert m.margins.condition_b == "certified"
    for box in ("torus", "limits"):
        r = m.boxes[box]
        assert r.condition_a.verdict == "refuted" and r.condition_a.margin < 0
        assert r.condition_a_prime.verdict == "refuted" and r.condition_a_prime.upper < 0
        assert (r.theorem.verdict, r.theorem.via, r.theorem.unmet) == ("not_found", None, ("a", "a_prime"))
        rec = out.to_record()["modes"]["ss"]["boxes"][box]["theorem"]
        assert rec == {"verdict": "not_found", "via": None, "unmet": ["a", "a_prime"]}


@pytest.mark.slow
def test_large_K3_fails_b_only():
    """K3 = 10 breaks (b) (gamma_0 < 0) while (a) and (a') still hold: (b) is the only unmet condition."""
    model = load_model("pendulum1")
    derivations, loops = derive_closed_loops(model)
    out = certify_modes(model, derivations, loops, _gains(model, K3=10.0), FAST)
    m = out.modes["ss"]
    assert m.margins.condition_b == "not_found" and m.margins.lambda_min_sym_R <= 0
    assert m.margins.lambda_min_gamma_0 < 0
    for box in ("torus", "limits"):
        r = m.boxes[box]
        assert r.condition_a.verdict == "certified" and r.condition_a_prime.verdict == "certified"
        assert (r.theorem.verdict, r.theorem.via, r.theorem.unmet) == ("not_found", None, ("b",))


def test_condition_a_verdicts_at_the_bracket():
    """(a) against an alpha bracket [lower, upper]: above upper certified, at or below lower
    refuted, in between not_found; the margins are against upper."""
    d = derive_closed_loops(load_model("pendulum1"))[0]["ss"]
    alpha = dataclasses.replace(bounds.alpha_bound(d, "torus"), lower=4.0, upper=5.0)   # a wide bracket
    assert condition_a(5.0 * (1 + 1e-12), alpha).verdict == "certified"
    assert condition_a(5.0, alpha).verdict == "not_found"
    assert condition_a(4.5, alpha).verdict == "not_found"
    assert condition_a(4.0, alpha).verdict == "refuted"
    assert condition_a(1.0, alpha).verdict == "refuted"
    a = condition_a(10.0, alpha)
    assert a.to_record() == {"verdict": "certified", "margin": 5.0, "relative_margin": 1.0}


@pytest.mark.slow
def test_committed_coman_certificate_rechecks_with_numpy_alone():
    """What a third party would do: read certificate.json and re-verify its verdicts from its own
    numbers (hybridwalk.report.recheck, what `hybridwalk report` runs: numpy and exact LDL^T on T,
    R and the alpha brackets). Every COMAN mode is certified on both boxes through (a) and (b)."""
    path = ROOT / "certificates" / "coman" / "certificate.json"
    cert = load_certificate(path)
    assert cert["model"]["digest"] == load_model("coman").digest
    recheck(cert, path)
    for name, m in cert["modes"].items():
        assert m["margins"]["condition_b"] == "certified"
        for box, r in m["boxes"].items():
            assert r["theorem"] == {"verdict": "certified", "via": ["a", "b"], "unmet": []}, (name, box)
        assert m["regulation"]["verdict"] == "numerical"


@pytest.mark.slow
def test_mirror_mode_reuses_its_source_and_equals_a_recomputation():
    """LSS is RSS re-labelled: certify takes its alpha, (a') and regulation from RSS; the record
    equals LSS computed on its own (here: the joint-limit box, (a') with LSS's T, the regulation
    runs with LSS's loop and gains, all in LSS's coordinates)."""
    model = load_model("coman")
    gains = load_gains(None, model)
    derivations, loops = derive_closed_loops(model)
    out = certify_modes(model, derivations, loops, gains, FAST)
    record = out.to_record()
    jsonschema.validate(certificate_header(model, gains, FAST) | record, SCHEMA)
    lss = record["modes"]["lss"]
    assert list(record["modes"]) == list(model.mode_names)
    assert lss["mirror_of"] == "rss" and lss["reused_from_source"] == ["alpha", "condition_a_prime", "regulation"]
    assert "reused_from_source" not in record["modes"]["rss"]

    d, g = derivations["lss"], gains.mode("lss")
    rec = lss["boxes"]["limits"]
    assert rec["alpha"] == alpha_run(d, "limits", FAST).to_record()
    assert rec["condition_a_prime"] == condition_a_prime(d, stiffness_matrix(d.mode, g.K1), "limits", FAST).to_record()
    assert lss["regulation"] == regulation_run(loops["lss"], g, nominal_postures(model, "lss")[1], FAST).to_record()
    assert rec["theorem"]["verdict"] == "certified"


def test_walk_boxes_come_from_the_visited_ranges_else_from_the_gait():
    from hybridwalk.per_mode.modes import walk_boxes
    from hybridwalk.walk.gait import GaitTiming

    r = {"ss": np.array([[0.1, 0.3], [-0.2, -0.1]])}
    gait = GaitTiming({"ss": 1.0}, {"ss": 1.0}, "the chain walk", visited={"ss": r["ss"] + 1.0})
    boxes, source = walk_boxes(0.05, gait, ("the physical walk", r))
    assert source == "the physical walk" and np.allclose(boxes["ss"], walk_box(r["ss"], 0.05))
    boxes, source = walk_boxes(0.05, gait)
    assert source == "the chain walk" and np.allclose(boxes["ss"], walk_box(r["ss"] + 1.0, 0.05))
    assert walk_boxes(0.05) == (None, "") == walk_boxes(0.05, GaitTiming({"ss": 1.0}, None, "planned"))


def test_walk_boxes_given_later_give_the_same_certificate():
    model = load_model("chain2")
    derivations, loops = derive_closed_loops(model)
    gains = _gains(model)
    boxes = {"ss": walk_box(np.array([[-0.2, 0.3], [0.1, 0.9]]), FAST.walk_margin)}
    asked = []

    def later():
        asked.append(1)
        return boxes, "a test walk"
    lazy = certify_modes(model, derivations, loops, gains, FAST, walk_later=later).to_record()
    assert len(asked) == 1
    assert lazy == certify_modes(model, derivations, loops, gains, FAST, walk_boxes=boxes,
                                 walk_source="a test walk").to_record()
    assert lazy["modes"]["ss"]["boxes"]["walk"]["box_source"] == "a test walk"
