"""The per-mode part of the report: the verdict table reads each record's verdict (exact cells,
not substrings: "certified" is also in "not certified"), the sentences are composed from the
records' numbers, and rendering is deterministic."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import pytest

from hybridwalk.report.markup import markdown
from hybridwalk.report.modes import (a_prime_text, condition_a_reason, condition_a_text, gains_blocks,
                                     mode_text_blocks, theorem_reasons, theorem_verdict)
from hybridwalk.report.render import render_report

ROOT = Path(__file__).resolve().parents[1]
HEADER = {"model": {"name": "toy", "digest": "0" * 64, "description": ""}, "gains_source": "test",
          "versions": {"hybridwalk": "0"}, "assumptions": ["none"]}


def _alpha(lower: float, upper: float) -> dict:
    return {"lower": lower, "upper": upper, "witness": [0.0], "method": "m", "tol": 1e-3, "gap": upper / lower - 1,
            "status": "converged", "message": "", "boxes_processed": 1, "box_bounds": [[-1.0, 1.0]],
            "history": [[1, lower, 0]]}


def _a_prime(verdict: str, lower: float, upper: float) -> dict:
    return {"c": 0.0, "lower": lower, "upper": upper, "margin": lower, "witness": [0.0], "method": "m",
            "verdict": verdict, "status": "converged", "message": f"(a') message {lower}", "boxes_processed": 1}


def _certificate(theorem: dict, a: str = "certified", a_prime: str = "certified", lam_R: float = 0.25) -> dict:
    """A one-mode, one-joint certificate record with the given verdicts (numbers chosen by hand)."""
    box = {"region": "r", "alpha": _alpha(4.0, 5.0),
           "condition_a": {"verdict": a, "margin": 6.0 - 5.0, "relative_margin": 0.2},
           "condition_a_prime": _a_prime(a_prime, 1.5 if a_prime == "certified" else -1.5, 2.0), "theorem": theorem}
    mode = {"n_joints": 1, "n_drives": 1, "joints": ["j"], "mirror_of": None,
            "gains": {"K1": [1.0], "K2": [0.5], "K3": [0.25]},
            "matrices": {"S": [[1.0]], "T": [[1.0, -1.0], [-1.0, 2.0]], "R": [[1.0, 0.0], [0.0, 1.0]]},
            "margins": {"lambda_min_T": {"value": 6.0, "method": "m"}, "lambda_min_sym_R": {"value": lam_R, "method": "m"},
                        "gamma": {"values": [1.0], "lambda_min": 1.0, "form": "f"},
                        "gamma_0": {"values": [1.0], "lambda_min": 1.0, "form": "f0"},
                        "condition_b": "certified" if lam_R > 0 else "not_found"},
            "boxes": {"torus": box, "limits": copy.deepcopy(box)},
            "equilibrium": [{"q_d": [0.0], "theta_d": [0.0], "residual": 0.0}],
            "regulation": {"q_d": [0.0], "runs": 1, "duration": 1.0, "tolerance": 1e-3, "verdict": "numerical",
                           "initial_error_max": 0.1, "final_error_max": 1e-5, "t": [0.0, 1.0],
                           "error_norm": [[0.1, 1e-5]]}}
    paper = {"table_ii": {"ss": {"alpha": 51.2735, "lambda_min_T": 74.688, "lambda_min_gamma": 0.5931}},
             "recovered": {"ss": {"mode": "ss", "lambda_min_T_table_ii": 4.5, "uniform_K1": 2.0, "method": "m",
                                  "condition_a": {"torus": {"verdict": "not_found", "margin": -0.5,
                                                            "relative_margin": -0.1},
                                                  "limits": {"verdict": "not_found", "margin": -0.5,
                                                             "relative_margin": -0.1}},
                                  "condition_a_prime_limits": _a_prime("refuted", -1.0, -0.5)}}}
    return HEADER | {"modes": {"ss": mode}, "paper": paper}


CERTIFIED = {"verdict": "certified", "via": ["a", "b"], "unmet": []}


def _verdict_rows(cert: dict) -> list[list[str]]:
    """The rows of the per-mode verdict table (the first table after the "Verdicts" heading)."""
    blocks = mode_text_blocks(cert)
    i = next(k for k, b in enumerate(blocks) if b.kind == "h2" and b.content == "Verdicts")
    table = next(b for b in blocks[i:] if b.kind == "table")
    head, *rows = table.content
    assert head[-1] == "verdict" and head[6] == "(a)"
    return rows


@pytest.mark.parametrize("theorem,a,a_prime,lam_R,cell", [
    (CERTIFIED, "certified", "certified", 0.25, "certified via (a) and (b)"),
    ({"verdict": "certified", "via": ["a_prime", "b"], "unmet": ["a"]}, "not_found", "certified", 0.25,
     "certified via (a') and (b); (a) alone does not hold"),
    ({"verdict": "not_found", "via": None, "unmet": ["b"]}, "certified", "certified", -0.25, "not certified"),
    ({"verdict": "not_found", "via": None, "unmet": ["a", "a_prime"]}, "refuted", "refuted", 0.25, "not certified"),
])
def test_the_verdict_column_reads_the_record(theorem, a, a_prime, lam_R, cell):
    rows = _verdict_rows(_certificate(theorem, a, a_prime, lam_R))
    assert [r[:2] for r in rows] == [["ss", "torus"], ["ss", "limits"]]
    for r in rows:
        assert r[-1] == cell
        assert r[6] == {"certified": "holds", "refuted": "fails", "not_found": "undecided"}[a]
        assert r[7] == a_prime_text(_a_prime(a_prime, 1.5 if a_prime == "certified" else -1.5, 2.0))


def test_the_table_follows_the_record_not_a_recomputation():
    """Flipping only the theorem's verdict in the record flips the rendered cell (the report does
    not re-derive verdicts from the numbers)."""
    cert = _certificate(CERTIFIED)
    cert["modes"]["ss"]["boxes"]["limits"]["theorem"] = {"verdict": "not_found", "via": None, "unmet": ["a"]}
    rows = _verdict_rows(cert)
    assert [r[-1] for r in rows] == ["certified via (a) and (b)", "not certified"]


def test_reasons_are_composed_from_the_records_numbers():
    cert = _certificate({"verdict": "not_found", "via": None, "unmet": ["b", "a", "a_prime"]}, "refuted", "refuted",
                        -0.25)
    m = cert["modes"]["ss"]
    assert theorem_reasons(m, "torus") == [
        "(b) fails: lambda_min(sym R) = -0.25 <= 0",
        "(a) fails: lambda_min(T) = 6 <= ||d tau_g/dq(witness)|| = 4: no valid alpha exists",
        "(a') refuted: (a') message -1.5",
    ]
    md = markdown(mode_text_blocks(cert))
    for box in ("torus", "limits"):
        assert f"ss / {box}: (b) fails: lambda_min(sym R) = -0.25 <= 0" in md.splitlines()
    # Table II: (a) with the recovered gain, against our alpha of that mode and box
    assert "ss with the Table II gain, torus: alpha_lower = 4 < lambda_min(T) = 4.5 <= alpha_upper" in md.splitlines()


def test_condition_a_words_and_reasons():
    alpha = {"lower": 4.0, "upper": 5.0}
    assert [condition_a_text(v) for v in ("certified", "refuted", "not_found")] == ["holds", "fails", "undecided"]
    assert condition_a_reason({"verdict": "certified"}, 6.0, alpha) == "lambda_min(T) = 6 > alpha_upper = 5"
    assert condition_a_reason({"verdict": "not_found"}, 4.5, alpha) == (
        "alpha_lower = 4 < lambda_min(T) = 4.5 <= alpha_upper")
    assert theorem_verdict({"verdict": "not_found", "via": None, "unmet": ["b"]}) == "not certified"
    assert theorem_verdict(CERTIFIED, with_via=False) == "certified"


def test_certified_has_no_reasons_and_regulation_reads_its_verdict():
    cert = _certificate(CERTIFIED)
    assert theorem_reasons(cert["modes"]["ss"], "torus") == []
    assert not any(line.startswith("ss / ") for line in markdown(mode_text_blocks(cert)).splitlines())
    assert "(tolerance 0.001): converged." in markdown(gains_blocks(cert))
    cert["modes"]["ss"]["regulation"]["verdict"] = "not_found"
    assert "(tolerance 0.001): NOT converged." in markdown(gains_blocks(cert))


@pytest.mark.slow
def test_report_renders_deterministically():
    cert = _certificate(CERTIFIED)
    files = render_report(cert)
    assert set(files) == {"report.md", "report.html", "alpha_bounds.png", "margins.png", "regulation.png"}
    for name, data in files.items():
        if name.endswith(".png"):
            assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000
    assert render_report(cert) == files


def test_the_committed_report_says_what_the_committed_certificate_says():
    """Every row of the committed report's verdict table is the committed certificate's verdict."""
    folder = ROOT / "certificates" / "coman"
    cert = json.loads((folder / "certificate.json").read_text())
    text = (folder / "report.md").read_text()
    md = text[text.index("## Verdicts"):].split("\n## ")[0].splitlines()   # the verdict table's section
    for name, m in cert["modes"].items():
        for box, r in m["boxes"].items():
            (row,) = [line for line in md if line.startswith(f"| {name} | {box} |")]
            assert row.split(" | ")[-1] == theorem_verdict(r["theorem"]) + " |"
