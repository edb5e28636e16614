"""hybridwalk.report.tube_gains: the table of the funnels for each gain set says what each row
proves (from a record of a 1 ms funnel), and a failed re-check or a funnel not certified claims
nothing and says why."""

from __future__ import annotations

import copy

import pytest

from hybridwalk.report.markup import markdown
from hybridwalk.report.tube_gains import compared_blocks
from hybridwalk.tube.gain_sets import gain_sets
from hybridwalk.tube_gains import compare_gains
from hybridwalk.tubes import FunnelOptions


@pytest.fixture(scope="module")
def record(coman, coman_artifacts):
    return compare_gains(coman, coman_artifacts, gain_sets(coman)[:1], FunnelOptions(duration=0.001, per_ms=2))


def test_a_certified_row_gives_its_proved_numbers_and_the_words_say_what_is_proved(record):
    f = record["compared"][0]["funnel"]
    assert f["verdict"] == "certified", f["message"]
    text = markdown(compared_blocks({"record": record, "recheck": [""], "not_compared": []}, 24.0))
    row = next(line for line in text.splitlines() if line.startswith("| shipped |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1] == f"{f['t0']:.4g}-{f['t1']:.4g}" and cells[2] == "certified"
    assert cells[3] == f"{max(f['start_half_width']):.3g}" and cells[4] == f"{max(f['half_width_max']):.3g}"
    assert cells[5] == f"{max(f['tracking_bound_max']):.4g}" and cells[6] == f"{max(f['simulated_error_max']):.4g}"
    assert cells[8] == f"{max(f['voltage_max']):.3g} / 24" and cells[9] == f"{f['normal_force_min']:.4g}"
    assert cells[11] == f"{1e3 * f['cop_margin_min'][0]:.3g}" and cells[13] == f"{f['rate_max']:.3g}"
    assert f["fsm"]["proved"] and cells[14] == f"proved (swing sole >= {1e3 * f['fsm']['swing_clearance_min']:.3g} mm)"
    assert "1 of 1 certified" in text and "over 1 ms from 0.1 s into the middle RSS phase" in text
    assert "Not covered, as above: the rest of the gait, the switching, the impacts" in text
    assert "Not compared" not in text


def test_a_failed_recheck_or_a_funnel_not_certified_claims_nothing_and_says_why(record):
    bad = copy.deepcopy(record)
    bad["compared"].append(copy.deepcopy(bad["compared"][0]))
    second = bad["compared"][1]
    second["label"] = "other"
    second["funnel"].update(verdict="not_found", message="the rate bound is infinite at window 1",
                            longest_funnel_windows=1)
    why = ["the recomputed half-widths or tracking bounds differ from the record's", ""]
    text = markdown(compared_blocks({"record": bad, "recheck": why, "not_compared": ["synthesised for the funnel"]}))
    rows = [line for line in text.splitlines() if line.startswith(("| shipped |", "| other |"))]
    assert ("check_failed: the re-check found that the recomputed half-widths or tracking bounds differ from the "
            "record's; nothing of this row is claimed") in rows[0]
    assert ("not_found: the rate bound is infinite at window 1; the funnel check holds over its first 1 of 2 "
            "windows; nothing is claimed") in rows[1]
    assert all(row.rstrip(" |").endswith("| -") for row in rows)               # no numbers for either
    assert "0 of 2 certified" in text and "largest |u| (V) |" in text.replace("\\|", "|")
    assert "Not compared (their gain files are there now, the record is older): synthesised for the funnel" in text


def test_a_certified_row_whose_centre_of_pressure_reaches_beyond_the_sole_is_named_as_an_assumption(record):
    """The funnel certified, the CoP enclosure past the toe: the row keeps its numbers (the margin
    negative) and the words say that the foot's not tipping is assumed there, not proved."""
    past = copy.deepcopy(record)
    past["compared"][0]["funnel"]["cop_margin_min"] = [0.05, -0.0886]
    text = markdown(compared_blocks({"record": past, "recheck": [""], "not_compared": []}))
    assert "| -88.6 |" in text
    assert ("for shipped the funnel is certified but that the held foot does not tip is an assumption over it, not "
            "proved") in text
    assert "is an assumption over it" not in markdown(compared_blocks({"record": record, "recheck": [""],
                                                                      "not_compared": []}))
