"""hybridwalk.tubes and ``hybridwalk tube``: the funnel along 2 ms of COMAN's right support, its
record, its re-check (a tampered record is caught) and hostile options (one line, exit 2)."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from conftest import ROOT
from hybridwalk.cli import main
from hybridwalk.errors import OptionError
from hybridwalk.model.gains import load_gains
from hybridwalk.records import pack_upper, unpack_upper
from hybridwalk.tubes import (FunnelOptions, funnel_along_walk, recheck_funnel, simulate_in_funnel, tube_bytes,
                              write_funnel)

SHORT = FunnelOptions(duration=0.002)


@pytest.fixture(scope="module")
def run(coman, coman_artifacts):
    return funnel_along_walk(coman, load_gains(None, coman), coman_artifacts, SHORT)


def test_two_milliseconds_of_right_support_are_certified_and_say_what_they_cover(run):
    r = run.record
    assert r["verdict"] == "certified", r["message"]
    assert r["windows"] == 20 and r["mode"] == "rss" and abs(r["t1"] - r["t0"] - 0.002) < 1e-12
    assert "Not covered: the rest of the gait, the switches before and after the stretch, the impacts" in r["claim"]
    assert r["fsm"]["proved"] and "the foot-force FSM stays in RSS throughout" in r["claim"]
    assert "evaluated at the walk's 1 ms control instants and held in between" in r["claim"]
    assert "1 kHz" not in r["claim"]                                  # the sampling is covered
    half, start = np.array(r["half_width_max"]), np.array(r["start_half_width"])
    assert np.all(0 < start) and np.all(start <= half) and np.all(half < SHORT.radius)      # inside the box
    track, sim = np.array(r["tracking_bound_max"]), np.array(r["simulated_error_max"])
    assert np.all(track >= np.array(r["nominal_lag_max"])) and np.all(track < sim + 1e-3)
    assert max(r["voltage_max"]) < 24.0
    # the chain walk (the same sampled law, RK4 on the mode chain) inside the proved funnel at each
    # of its 1 ms samples: its distance from the nominal against the window's proved half-width
    dev, hw = np.array(r["simulated_deviation"]), np.array(r["half_width_windows"])
    windows = np.minimum(np.arange(len(dev)) * SHORT.per_ms, len(hw) - 1)
    assert np.all(dev <= hw[windows]) and dev.max() < 0.01 * hw.min()
    # the support foot: its normal force, friction and centre of pressure proved over every window's
    # box, and the chain walk's centre of pressure at its samples (its state inside the window's box)
    # within the window's enclosure, p - (-heel) >= the heel margin and toe - p >= the toe margin
    assert r["normal_force_min"] > 0 and 0 < r["friction_needed_max"] < 1
    assert "its centre of pressure at least" in r["claim"] and min(r["cop_margin_min"]) > 0
    margin, cop, foot = np.array(r["cop_margin_windows"]), np.array(r["simulated_cop"]), r["foot"]
    assert np.array_equal(margin.min(axis=0), r["cop_margin_min"]) and len(cop) == len(dev)
    assert np.all(margin[windows, 0] <= cop + foot["heel"]) and np.all(margin[windows, 1] <= foot["toe"] - cop)


def test_the_continuous_law_is_an_option_and_says_the_sampling_is_not_covered(coman, coman_artifacts):
    r = funnel_along_walk(coman, load_gains(None, coman), coman_artifacts,
                          FunnelOptions(duration=0.001, law="continuous")).record
    assert r["verdict"] == "certified", r["message"]
    assert "continuous in time" in r["claim"] and r["claim"].endswith("the controller's 1 kHz sampling.")
    assert "P_end_upper_f32_base64" not in r["check"]


def test_the_record_rechecks_and_tampering_is_caught(run, coman, coman_artifacts):
    gains = load_gains(None, coman).mode("rss")
    rec = json.loads(tube_bytes(run.record))
    assert recheck_funnel(rec, coman, gains, coman_artifacts) == ""
    bigger = copy.deepcopy(rec)
    bigger["rho0"] *= 50
    assert "recomputed verdict is not_found" in recheck_funnel(bigger, coman, gains, coman_artifacts)
    smaller = copy.deepcopy(rec)
    smaller["half_width_max"][4] /= 2
    assert "half-widths or tracking bounds differ" in recheck_funnel(smaller, coman, gains, coman_artifacts)
    for key, at in (("cop_margin_windows", (7, 1)), ("cop_margin_min", (0,)), ("normal_force_min", None)):
        tampered = copy.deepcopy(rec)                                  # a contact bound made larger
        if at is None:
            tampered[key] *= 1.01
        elif len(at) == 2:
            tampered[key][at[0]][at[1]] += 1e-4
        else:
            tampered[key][at[0]] += 1e-4
        assert "contact bounds" in recheck_funnel(tampered, coman, gains, coman_artifacts)
    broken = copy.deepcopy(rec)
    del broken["check"]["P_upper_f32_base64"]
    assert "malformed" in recheck_funnel(broken, coman, gains, coman_artifacts)
    short = copy.deepcopy(rec)                                        # a metric node missing
    short["check"]["P_end_upper_f32_base64"] = short["check"]["P_end_upper_f32_base64"][:-8]
    assert "malformed" in recheck_funnel(short, coman, gains, coman_artifacts)
    scaled = copy.deepcopy(rec)                                       # the metric before the samples halved
    P_end = unpack_upper(scaled["check"]["P_end_upper_f32_base64"], 48)
    scaled["check"]["P_end_upper_f32_base64"] = pack_upper(P_end / 2)
    assert recheck_funnel(scaled, coman, gains, coman_artifacts) != ""


def test_solutions_from_the_start_set_stay_inside_and_from_a_wider_one_leave(run, coman, coman_artifacts):
    """40 solutions of the sampled closed loop from the start set (half on its boundary), each
    with its own voltage at every sample: inside the proved funnel at every node; from a start set
    30 times wider (not certified) some leave, so the simulation can refute."""
    gains = load_gains(None, coman).mode("rss")
    rec = json.loads(tube_bytes(run.record))
    assert np.all(simulate_in_funnel(rec, coman, gains, coman_artifacts, count=40, substeps=4) < 1)
    wide = copy.deepcopy(rec)
    wide["rho0"] *= 30
    assert np.any(simulate_in_funnel(wide, coman, gains, coman_artifacts, count=40, substeps=4) > 1)


def test_write_funnel_writes_the_record_under_out(run, coman, tmp_path):
    path = write_funnel(coman, run, tmp_path)
    assert path == tmp_path / "coman" / "tube.json" and json.loads(path.read_text()) == json.loads(tube_bytes(run.record))


@pytest.mark.parametrize("field, value", [("duration", 1.5), ("radius", float("nan")), ("per_ms", 0), ("defect_pieces", 2.5),
                                          ("decay", -1.0)])
def test_options_out_of_range_are_refused(field, value):
    with pytest.raises(OptionError, match=field):
        FunnelOptions(**{field: value})


@pytest.mark.parametrize("argv, message", [
    (["--mode", "xyz"], "tube: mode must be a mode of coman (rss, lss, ds), got 'xyz'"),
    (["--at", "1.5"], "leaves the rss phase"),
    (["--radius", "0"], "argument --radius: must be a finite number in (0, 0.1], got '0'"),
])
def test_hostile_options_get_one_line_and_exit_2(argv, message, tmp_path, capsys):
    with pytest.raises(SystemExit) if argv[0] == "--radius" else _no_exit() as info:
        code = main(["tube", "--out", str(tmp_path), "--derivations", str(ROOT / "derivations"), *argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
    assert (info.value.code if info is not None and hasattr(info, "value") else code) == 2
    assert not any(tmp_path.iterdir())


class _no_exit:
    def __enter__(self):
        return None

    def __exit__(self, *exc):
        return False


def test_the_report_rechecks_tube_json_and_refuses_a_tampered_one(run, coman, tmp_path, capsys, monkeypatch):
    import shutil
    monkeypatch.chdir(ROOT)                        # the report opens derivations/<model> to re-check
    out = tmp_path / "out"
    shutil.copytree(ROOT / "certificates" / "coman", out / "coman",           # tube-gains.json: tests/test_tube_gains.py
                    ignore=shutil.ignore_patterns("*.png", "report.*", "tube-gains.json"))
    write_funnel(coman, run, out)
    assert main(["report", "--out", str(out)]) == 0
    assert "## A certified funnel along a stretch of the walk" in (out / "coman" / "report.md").read_text()
    rec = json.loads((out / "coman" / "tube.json").read_text())
    rec["rho0"] *= 50
    (out / "coman" / "tube.json").write_bytes(tube_bytes(rec))
    capsys.readouterr()
    assert main(["report", "--out", str(out)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "tube.json: the recomputed verdict is not_found" in err[0]


def test_gains_that_do_not_contract_at_the_decay_get_a_smaller_one_or_an_honest_no(coman, coman_artifacts):
    """The robust gains' slowest decay (about 1.6 1/s) is below the default metric decay 2: the
    continuous law's metric is redesigned at a smaller decay, and the record says which (the
    sampled law's metric, with its jumps, stays positive definite at the default)."""
    import dataclasses
    gains = load_gains(ROOT / "certificates" / "coman" / "gains-robust.toml", coman)
    r = funnel_along_walk(coman, gains, coman_artifacts, dataclasses.replace(SHORT, law="continuous")).record
    assert r["verdict"] in ("certified", "not_found") and "claim" in r
    if r["verdict"] == "certified":
        assert r["decay_used"] < SHORT.decay


def test_the_command_line_defaults_are_the_options_defaults():
    """`hybridwalk tube` without options checks FunnelOptions() (one set of defaults)."""
    from hybridwalk.cli import build_parser
    args = build_parser().parse_args(["tube", "--out", "x"])
    o = FunnelOptions()
    assert (args.mode, args.at, args.duration, args.radius, args.decay, args.per_ms, args.defect_pieces, args.law,
            args.box, args.jump_weight) == (o.mode, o.at, o.duration, o.radius, o.decay, o.per_ms, o.defect_pieces, o.law,
                                            o.box, o.jump_weight)


@pytest.fixture(scope="module")
def rates_run(coman, coman_artifacts):
    return funnel_along_walk(coman, load_gains(None, coman), coman_artifacts, FunnelOptions(duration=0.002, feedforward="rates"))


def test_the_rates_feedforward_funnel_is_certified_rechecks_and_says_so(rates_run, run, coman, coman_artifacts):
    """The sampled law with the reference-rate feedforward (beyond the paper): its own chain walk
    (the same law, so its own stretch), certified, re-checked; the record's feedforward changed
    to none is the paper's law, whose held voltages differ: the re-check refuses it."""
    r = rates_run.record
    assert r["verdict"] == "certified", r["message"]
    assert r["options"]["feedforward"] == "rates" and "K2 theta_d' + K3 q_d' (beyond the paper)" in r["claim"]
    assert "feedforward" not in run.record["claim"]
    gains = load_gains(None, coman).mode("rss")
    rec = json.loads(tube_bytes(r))
    assert recheck_funnel(rec, coman, gains, coman_artifacts) == ""
    paper = copy.deepcopy(rec)
    paper["options"]["feedforward"] = "none"
    assert recheck_funnel(paper, coman, gains, coman_artifacts) != ""
    # the simulated closed loop with the same law from the start set stays inside
    assert np.all(simulate_in_funnel(rec, coman, gains, coman_artifacts, count=20, substeps=4) < 1)
    # the chain walk runs the feedforward too: its tracking error at the stretch is smaller
    assert max(r["simulated_error_max"]) < max(run.record["simulated_error_max"])


@pytest.mark.parametrize("fields, message", [({"feedforward": "fast"}, "feedforward must be one of none, motor, rates"),
                                             ({"feedforward": "motor", "law": "continuous"}, "the sampled law's")])
def test_a_feedforward_is_one_of_the_list_and_the_sampled_laws(fields, message):
    with pytest.raises(OptionError, match=message):
        FunnelOptions(**fields)


@pytest.mark.parametrize("argv, message", [
    (["--feedforward", "motor", "--compare-gains"], "--feedforward does not go with it"),
    (["--feedforward", "motor", "--law", "continuous"], "the sampled law's"),
])
def test_feedforward_options_that_do_not_go_together_exit_2(argv, message, tmp_path, capsys):
    code = main(["tube", "--out", str(tmp_path), "--derivations", str(ROOT / "derivations"), *argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and message in err[0]
    assert not any(tmp_path.iterdir())
