"""The switched part of the report words the record: statements composed from the numbers and
verdicts (exact and float-only, refuted or merely not found), the excluded FSM transitions said
plainly, the robust rows, the compared gains, and the CLI's one-line summaries."""

from __future__ import annotations

import pytest
import copy
import json
from pathlib import Path

from hybridwalk.report.markup import markdown
from hybridwalk.report.switched import (gait_statement, infeasibility_note, retune_statement, summary_lines,
                                        switched_blocks)

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = json.loads((ROOT / "certificates" / "coman" / "certificate.json").read_text())


def _exact(rec: dict) -> dict:
    """The record as the exact checks would have left it (what the report must word differently)."""
    sw = copy.deepcopy(rec)
    for r in [sw["dwell_time"]["uniform"], sw["dwell_time"]["at_gait"], *sw["dwell_time"]["ds_given_single_support"].values(),
              *sw["mode_wise"]["gravity_ldi"].values(), sw["common"]["linearisation_dual"]]:
        r["verdict"], r["exact"] = "certified", True
    sw["common"]["linearisation"]["verdict"] = sw["common"]["gravity_ldi"]["verdict"] = "refuted"
    for row in sw["gait_comparison"]["rows"]:
        row["verdict"] = "certified"
    return sw


def _md(sw: dict) -> str:
    return markdown(switched_blocks(dict(COMMITTED, switched=sw)))


@pytest.mark.slow
def test_float_only_section_is_worded_as_float_only(coman_switched):
    _, sw = coman_switched
    text = gait_statement(sw)
    assert "The default walk stays at least RSS 1 s, LSS 1 s, DS 0.25 s as planned." in text
    T = max(sw["dwell_time"]["uniform"]["dwell"].values())
    assert f"stays at least T* = {T:.3g} s in each mode is exponentially stable for the linearisations at the " \
           "crouch (float check only): the walk's stays are that long (a statement about those linear models switched " \
           "as the walk switches, not about the walking robot)." in text
    assert ("No common quadratic Lyapunov function exists (proved infeasible (dual certificate verified in floating "
            "point; exact check not run)), so this dwell time is needed") in text
    md = _md(sw)
    assert "| uniform dwell time T* | linearisations, resets | numerical |" in md
    assert "| common quadratic Lyapunov function | linearisations, resets | not_found | none |" in md
    assert "| certified |" not in md.split("### Against the walk")[0] and "float + exact" not in md


def test_exact_section_says_what_it_said_before(coman_switched):
    _, rec = coman_switched
    sw = _exact(rec)
    text = gait_statement(sw)
    assert ("No common quadratic Lyapunov function exists (proved infeasible (dual certificate verified, exact)), so "
            "this dwell time is needed: switching faster than the modes settle is not covered.") in text
    assert "(float check only)" not in text
    assert infeasibility_note(sw["common"]) == "proved infeasible (dual certificate verified, exact)"
    md = _md(sw)
    assert "| common quadratic Lyapunov function | linearisations, resets | refuted | none |" in md
    assert "| no common quadratic Lyapunov function (dual certificate) | linearisations, resets | certified |" in md
    assert ("common (gravity LDI): implied: the linearisations at the posture belong to the gravity LDI, and they "
            "admit no common quadratic function (proved infeasible (dual certificate verified, exact))") in md
    assert "| uniform dwell time T* (linearisations) |" in md and "| shortest stay 0.25 s | yes |" in md


def test_the_excluded_fsm_transitions_are_said_plainly(coman_switched):
    _, sw = coman_switched
    assert ("Every switched claim is about the switching graph DS -> RSS, DS -> LSS, RSS -> DS, LSS -> DS; the FSM's "
            "direct transitions RSS -> LSS, LSS -> RSS are not covered") in gait_statement(sw)
    assert "RSS -> LSS, LSS -> RSS are not covered" in _md(sw)


def test_robust_rows_and_statement(coman_switched):
    """A robust section as ``--robust-dwell`` writes it: certified over the walk's envelope, not
    over the joint box, with the shortest certified DS dwell there."""
    _, rec = coman_switched
    sw = _exact(rec)
    ok, no = copy.deepcopy(sw["dwell_time"]["at_gait"]), copy.deepcopy(sw["dwell_time"]["at_gait"])
    no.update(verdict="not_found", exact=None, P={}, margins={}, message="no piecewise-linear certificate")
    ds = copy.deepcopy(ok) | {"dwell": {"rss": 1.0, "lss": 1.0, "ds": 0.2861875}, "mode": "ds",
                               "single_support": {"rss": 1.0, "lss": 1.0},
                               "history": [{"dwell": 1.0, "solver": "CLARABEL", "status": "solved", "outcome": "certified"}]}
    sw["robust_dwell"] = {"segments": 4, "walk_envelope": {"at_gait": ok}, "joint_box": {"at_gait": no, "ds_dwell": ds},
                          "verdict": "certified", "holds_over": ["walk_envelope"]}
    stays = sw["gait"]["shortest_stay"]
    sw["gait_comparison"]["rows"] += [
        {"question": "robust_at_gait", "system": "gravity_ldi", "box": "walk_envelope", "mode": None, "certified_s": None,
         "against_s": stays, "verdict": "certified", "covers": True},
        {"question": "robust_at_gait", "system": "gravity_ldi", "box": "joint_box", "mode": None, "certified_s": None,
         "against_s": stays, "verdict": "not_found", "covers": False},
        {"question": "robust_ds_dwell", "system": "gravity_ldi", "box": "joint_box", "mode": "ds",
         "certified_s": 0.2861875, "against_s": {"ds": stays["ds"]}, "verdict": "certified", "covers": False}]
    text = gait_statement(sw)
    assert ("Over the walk's envelope (gravity LDI, inertia frozen) the switched system is certified at the gait's "
            "shortest stays.") in text
    assert ("Over the joint-limit box (gravity LDI, inertia frozen) the switched system is NOT certified at the gait's "
            "shortest stays; the shortest certified DS dwell there is 0.286 s against the gait's 0.25 s.") in text
    md = _md(sw)
    assert ("| robust DS dwell time with single support at the gait (gravity LDI over the joint-limit box) | 0.2862 s "
            "| DS 0.25 s | no |") in md
    assert "robust dwell, joint box, at gait: no piecewise-linear certificate" in md


def test_retune_statement_and_summaries(coman_switched):
    _, sw = coman_switched
    rt = sw["retune"]
    text = retune_statement(sw)
    base = sw["mode_wise"]["gravity_ldi"]["ds"]["decay_rate"]
    assert text.startswith("Gains from gains-switched.toml: DS LDI decay rate over the joint box "
                           f"{rt['mode_wise']['ds']['decay_rate']:.4g} 1/s (certified gains: {base:.4g} 1/s);")
    assert "RSS LDI" not in text and text.endswith("their walk's shortest stays RSS 1 s, LSS 1 s, DS 0.25 s.")
    lines = summary_lines(sw)
    assert lines == [f"switched: {gait_statement(sw)}", f"switched, compared: {text}"]
    assert summary_lines({k: v for k, v in sw.items() if k != "retune"}) == lines[:1]
