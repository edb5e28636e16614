"""Certificates: schema, determinism, verdicts that flip with bad gains, bad gain files, the
report, the shipped gains, and an independent numpy re-check of the committed COMAN certificate."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
import numpy as np
import pytest

from hybridwalk.bounds import alpha as bounds
from hybridwalk.per_mode.modes import CertifyOptions, certify_modes
from hybridwalk.pipeline import build_certificate
from hybridwalk.per_mode.regulation import derive_closed_loops
from hybridwalk.cli import main
from hybridwalk.pipeline import certificate_bytes
from hybridwalk.model.gains import gains_from_dict, load_gains
from hybridwalk.model import load_model
from hybridwalk.report.render import render_report
from hybridwalk.per_mode.theorems import uniform_K1_for_lambda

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


def test_certificate_matches_schema_and_is_deterministic(chain2_certificate):
    model, cert = chain2_certificate
    jsonschema.validate(cert, SCHEMA)
    again = build_certificate(model, _gains(model), FAST)
    assert certificate_bytes(again) == certificate_bytes(cert)
    m = cert["modes"]["ss"]
    for box in ("torus", "limits"):
        assert m["boxes"][box]["theorem"]["verdict"] == "certified"
    assert m["regulation"]["converged"]


def test_chain2_alpha_closed_form(chain2_certificate):
    _, cert = chain2_certificate
    g, A1, A2 = 9.81, 3.0, 1.0
    exact = g * (A1 + 2 * A2 + np.sqrt(A1 ** 2 + 4 * A2 ** 2)) / 2
    al = cert["modes"]["ss"]["boxes"]["torus"]["alpha"]
    assert al["lower"] <= exact * (1 + 1e-12) and exact <= al["upper"]


@pytest.mark.parametrize("change,condition", [("small_K1", "(a)"), ("large_K3", "(b)")])
def test_verdict_flips_with_violating_gains(change, condition):
    model = load_model("pendulum1")
    gains = _gains(model, factor=0.5) if change == "small_K1" else _gains(model, K3=10.0)
    derivations, loops = derive_closed_loops(model)
    out = certify_modes(model, derivations, loops, gains, FAST)
    for box in ("torus", "limits"):
        r = out["modes"]["ss"]["boxes"][box]
        assert r["theorem"]["verdict"] == "not certified"
        assert any(why.startswith(condition) for why in r["theorem"]["reasons"]), r["theorem"]["reasons"]
    if change == "small_K1":
        assert out["modes"]["ss"]["boxes"]["torus"]["condition_a"]["verdict"] == "fails"
        assert out["modes"]["ss"]["boxes"]["torus"]["condition_a_prime"]["status"] == "refuted"
    else:
        assert out["modes"]["ss"]["margins"]["condition_b"] == "fails"


BAD_GAINS = {
    "negative gain": ('K1 = [55.86552229604129,', 'K1 = [-55.8,', "modes.rss.K1[0] must be > 0"),
    "wrong size": ('K2 = [0.005150999014082558, ', 'K2 = [', "modes.ds.K2 must have 6 entries"),
    "NaN": ('K3 = [0.9104747781310829,', 'K3 = [nan,', "modes.rss.K3[0] must be finite"),
    "missing mode": ('[modes.lss]\nmirror_of = "rss"\n', '', "modes.lss is missing"),
    "unknown key": ('[modes.lss]\n', '[modes.lss]\nK4 = [1.0]\n', "modes.lss.K4 is not allowed"),
}


@pytest.mark.parametrize("case", sorted(BAD_GAINS))
def test_bad_gain_file_one_line_exit_2(case, tmp_path, capsys):
    old, new, message = BAD_GAINS[case]
    text = (ROOT / "hybridwalk" / "data" / "gains" / "coman.toml").read_text()
    assert old in text
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace(old, new, 1))
    out = tmp_path / "out"
    code = main(["certify", "--gains", str(bad), "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and message in err[0], err
    assert not out.exists()


def test_report_renders_deterministically(chain2_certificate):
    _, cert = chain2_certificate
    files = render_report(cert)
    assert set(files) == {"report.md", "report.html", "alpha_bounds.png", "margins.png", "regulation.png"}
    for name, data in files.items():
        if name.endswith(".png"):
            assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000
    assert render_report(cert) == files
    md = files["report.md"].decode()
    assert "| ss | torus |" in md and "certified" in md


def test_shipped_gains_come_from_the_synthesis():
    from hybridwalk.synthesis.tuning import synthesize

    model = load_model("coman")
    shipped = load_gains(None, model)
    gains, results, _ = synthesize(model)
    for name in model.mode_names:
        for k in ("K1", "K2", "K3"):
            np.testing.assert_array_equal(getattr(gains.mode(name), k), getattr(shipped.mode(name), k))
    for r in results.values():  # the synthesis' own constraints, re-checked
        assert r.lambda_min_T >= 1.1 * r.alpha and r.lambda_min_sym_R >= 0.05 and r.voltage_budget_used <= 24.0


def test_committed_coman_certificate_rechecks_with_numpy_alone():
    """What a third party would do: read certificate.json and re-verify its verdicts with numpy."""
    cert = json.loads((ROOT / "certificates" / "coman" / "certificate.json").read_text())
    jsonschema.validate(cert, SCHEMA)
    assert cert["model"]["digest"] == load_model("coman").digest
    for name, m in cert["modes"].items():
        T, R = np.array(m["matrices"]["T"]), np.array(m["matrices"]["R"])
        lam_T = np.linalg.eigvalsh(T).min()
        lam_R = np.linalg.eigvalsh((R + R.T) / 2).min()
        assert m["margins"]["lambda_min_T"]["value"] <= lam_T <= m["margins"]["lambda_min_T"]["value"] * (1 + 1e-6)
        for box, r in m["boxes"].items():
            if r["theorem"]["verdict"] == "certified":
                assert lam_R > 0
                if r["condition_a"]["verdict"] == "holds":
                    assert lam_T > r["alpha"]["upper"]
            al = r["alpha"]
            assert al["lower"] <= al["upper"] <= al["lower"] * (1 + al["tol"]) * (1 + 1e-12)


def test_mirror_mode_reuses_its_source_and_equals_a_recomputation():
    """LSS is RSS re-labelled: certify takes its alpha, (a') and regulation from RSS; the record
    equals LSS computed on its own (here: the joint-limit box, (a') with LSS's T, the regulation
    runs with LSS's loop and gains, all in LSS's coordinates)."""
    from hybridwalk.per_mode.modes import _a_prime, _alpha, _alpha_record, _regulation
    from hybridwalk.pipeline import certificate_header
    from hybridwalk.per_mode.theorems import stiffness_matrix
    from hybridwalk.model.postures import nominal_postures

    model = load_model("coman")
    gains = load_gains(None, model)
    derivations, loops = derive_closed_loops(model)
    out = certify_modes(model, derivations, loops, gains, FAST)
    jsonschema.validate(certificate_header(model, gains, FAST) | out, SCHEMA)
    lss = out["modes"]["lss"]
    assert list(out["modes"]) == list(model.mode_names)
    assert lss["mirror_of"] == "rss" and lss["reused_from_source"] == ["alpha", "condition_a_prime", "regulation"]
    assert "reused_from_source" not in out["modes"]["rss"]

    d, g = derivations["lss"], gains.mode("lss")
    alpha, history = _alpha(d, "limits", FAST, None)
    rec = lss["boxes"]["limits"]
    assert rec["alpha"] == _alpha_record(alpha, history)
    assert rec["condition_a_prime"] == _a_prime(d, stiffness_matrix(d.mode, g.K1), "limits", FAST, None)
    assert lss["regulation"] == _regulation(loops["lss"], g, nominal_postures(model, "lss")[1], FAST)
    assert rec["theorem"]["verdict"] == "certified"
