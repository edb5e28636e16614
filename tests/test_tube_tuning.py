"""hybridwalk.tube_tuning and ``hybridwalk tube --synthesise``: on 1 ms of COMAN's right support with
three search funnels, the gains written meet the per-mode conditions and the drive limit, their
certified objective (the default: the largest tracking bound; re-certified from the written file) is no worse than the starting gains', the
files do not depend on the worker count and are the same twice; the choice between winner and
start, and the drive limit, on a stand-in funnel; hostile options refused in one line, exit 2."""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import ROOT
from hybridwalk.bounds.alpha import alpha_bound
from hybridwalk.cli import main
from hybridwalk.errors import OptionError
from hybridwalk.model.drives import shipped_drive_limits
from hybridwalk.model.gains import load_gains
from hybridwalk.model.postures import nominal_postures
from hybridwalk.per_mode.regulation import derive_closed_loops
from hybridwalk.synthesis.tuning import TuningOptions, gain_conditions, holding_voltage
from hybridwalk import tube_tuning as tg
from hybridwalk.tubes import FunnelOptions, funnel_along_walk

CHEAP = ["--duration", "0.001", "--search-duration", "0.001", "--max-evaluations", "3"]


def _synthesise(out, workers: int) -> int:
    return main(["tube", "--synthesise", *CHEAP, "--workers", str(workers), "--out", str(out),
                 "--derivations", str(ROOT / "derivations")])


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The cheap synthesis twice: one worker, then two."""
    a, b = tmp_path_factory.mktemp("one"), tmp_path_factory.mktemp("two")
    return (_synthesise(a, 1), a / "coman"), (_synthesise(b, 2), b / "coman")


def test_the_files_are_the_same_twice_and_for_any_worker_count(runs):
    (code_a, a), (code_b, b) = runs
    assert code_a == code_b == 0
    for name in (tg.GAINS_FILE, tg.RECORD_FILE):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


def test_the_gains_meet_the_conditions_and_are_certified_no_worse_than_the_start(runs, coman, coman_artifacts):
    (_, folder), _ = runs
    record = json.loads((folder / tg.RECORD_FILE).read_text())
    gains, start = load_gains(folder / tg.GAINS_FILE, coman), load_gains(None, coman)
    assert "produced by `hybridwalk tube --synthesise`" in (folder / tg.GAINS_FILE).read_text()
    rss = gains.mode("rss")
    z = np.array([rss.K1[0], rss.K2[0], rss.K3[0]])
    assert all(np.array_equal(k, np.full(6, v)) for k, v in zip((rss.K1, rss.K2, rss.K3), z))   # uniform
    assert all(np.array_equal(getattr(gains.mode("lss"), k), getattr(rss, k)) for k in ("K1", "K2", "K3"))
    assert all(np.array_equal(getattr(gains.mode("ds"), k), getattr(start.mode("ds"), k)) for k in ("K1", "K2", "K3"))
    # the per-mode theorems' conditions with margins and the voltage budget, recomputed here
    derivations, loops = derive_closed_loops(coman)
    alpha = alpha_bound(derivations["rss"], "torus", max_seconds=1e9).upper
    margins = gain_conditions(coman.mode("rss"), alpha, holding_voltage(loops["rss"], nominal_postures(coman, "rss")),
                              TuningOptions())(z)
    assert np.all(margins >= 0), margins
    # the written gains re-certified over the full stretch: the record's objective, within the drive limit,
    # and no worse than the starting gains'
    again = funnel_along_walk(coman, gains, coman_artifacts, FunnelOptions(duration=0.001)).record
    u_max = shipped_drive_limits(coman).mode_bounds(coman, "rss")[0]
    assert again["verdict"] == "certified" and np.all(np.array(again["voltage_max"]) <= u_max)
    kept = record[record["chosen"]]
    assert tg.tube_objective(again, u_max) == kept["objective"] == -max(again["tracking_bound_max"])  # the default
    assert kept["objective"] >= record["start"]["objective"] > -1
    # the search's log: one entry per funnel, the first at the starting gains
    ev = record["search"]["evaluations"]
    assert 1 <= len(ev) <= 3 and np.isclose(ev[0]["K1"], start.mode("rss").K1[0], rtol=1e-12)
    assert all(e["objective"] == (-max(e["tracking_bound_max"]) if e["within_drive_limit"] else -1.0) for e in ev)


def _stand_in(model, gains, artifacts, options, *, workers=1):
    """A stand-in for the funnel: J grows with K1 over the short stretch and shrinks with it over
    the long one; above K1 = 70 the voltage exceeds every limit."""
    k1 = float(gains.mode("rss").K1[0])
    j = 1e-4 * (k1 if options.duration < 0.002 else 100.0 - k1) / 60.0
    volts = 30.0 if k1 > 70 else 10.0
    rec = {"verdict": "certified", "voltage_max": [volts] * 6, "start_half_width": [j, 2 * j]}
    return type("Run", (), {"record": rec})()


def test_the_start_is_kept_when_the_winner_is_not_better_over_the_full_stretch(coman, monkeypatch):
    monkeypatch.setattr(tg, "funnel_along_walk", _stand_in)
    options = tg.TubeTuningOptions(FunnelOptions(duration=0.002), 0.001, 12, objective="start")
    result = tg.synthesise_tube_gains(coman, load_gains(None, coman), None, options)
    r = result.record
    assert r["winner"]["K1"] > r["start"]["K1"] and r["winner"]["objective"] < r["start"]["objective"]
    assert r["chosen"] == "start" and not result.improved
    assert np.array_equal(result.gains.mode("rss").K1, load_gains(None, coman).mode("rss").K1)
    assert r["winner"]["K1"] <= 70                                  # over the drive limit: J = 0, never the winner
    assert all(e["objective"] == 0.0 for e in r["search"]["evaluations"] if e["K1"] > 70)


@pytest.mark.parametrize("objective, value, worst", [("start", 2e-4, 0.0), ("tracking", -0.3, -1.0)])
def test_the_objective_is_the_worst_without_a_certificate_or_over_the_drive_limit(objective, value, worst):
    rec = {"verdict": "certified", "voltage_max": [1.0, 5.0], "start_half_width": [3e-4, 2e-4],
           "tracking_bound_max": [0.3, 0.05]}
    assert tg.tube_objective(rec, np.array([24.0, 24.0]), objective) == value
    assert tg.tube_objective(rec, np.array([24.0, 4.0]), objective) == worst
    assert tg.tube_objective(rec | {"verdict": "not_found"}, np.array([24.0, 24.0]), objective) == worst
    with pytest.raises(ValueError, match="objective must be one of"):
        tg.tube_objective(rec, np.array([24.0, 24.0]), "lag")


@pytest.mark.parametrize("kwargs, message", [({"search_duration": 0.05}, "search duration"),
                                             ({"search_duration": float("nan")}, "search duration"),
                                             ({"max_evaluations": 0}, "max_evaluations"),
                                             ({"max_evaluations": 2.5}, "max_evaluations"),
                                             ({"objective": "lag"}, "the objective must be one of tracking, start")])
def test_options_out_of_range_are_refused(kwargs, message):
    with pytest.raises(OptionError, match=message):
        tg.TubeTuningOptions(FunnelOptions(duration=0.02), **kwargs)


@pytest.mark.parametrize("argv, message", [
    (["--synthesise", "--search-duration", "0.05"], "the search duration must be a number in [0.001, 0.02]"),
    (["--synthesise", "--max-evaluations", "0"], "argument --max-evaluations: must be an integer in [1, 200], got '0'"),
    (["--synthesise", "--search-duration", "inf"], "argument --search-duration: must be a finite number"),
    (["--max-evaluations", "3"], "--search-duration, --max-evaluations and --objective belong to `tube --synthesise`"),
    (["--objective", "start"], "--search-duration, --max-evaluations and --objective belong to `tube --synthesise`"),
    (["--synthesise", "--objective", "lag"], "argument --objective: invalid choice"),
    (["--synthesise", "--compare-gains"], "--compare-gains and --synthesise are two different runs"),
    (["--synthesise", "--mode", "ds"], "tube: mode must be a single-support mode of coman"),
])
def test_hostile_options_get_one_line_and_exit_2(argv, message, tmp_path, capsys):
    try:
        code = main(["tube", "--out", str(tmp_path), "--derivations", str(ROOT / "derivations"), *argv])
    except SystemExit as exc:                   # argparse's own refusals
        code = exc.code
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and message in err[0], err
    assert not any(tmp_path.iterdir())


def test_with_a_feedforward_the_gains_are_for_that_law_and_go_to_their_own_files(tmp_path, coman):
    """``--feedforward rates``: the search's and the full stretch's funnels are the law with the
    feedforward, and the files are gains-tube-rates.toml and .json (gains-tube.toml untouched)."""
    code = main(["tube", "--synthesise", *CHEAP, "--feedforward", "rates", "--out", str(tmp_path),
                 "--derivations", str(ROOT / "derivations")])
    folder = tmp_path / "coman"
    assert code == 0 and tg.tuning_files("rates") == ("gains-tube-rates.toml", "gains-tube-rates.json")
    assert sorted(p.name for p in folder.iterdir()) == ["gains-tube-rates.json", "gains-tube-rates.toml"]
    record = json.loads((folder / "gains-tube-rates.json").read_text())
    assert record["funnel_options"]["feedforward"] == "rates"
    assert "K2 theta_d' + K3 q_d'" in record[record["chosen"]]["claim"]
    assert load_gains(folder / "gains-tube-rates.toml", coman).mode("rss").K1.shape == (6,)
