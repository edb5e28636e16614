"""hybridwalk.tube_gains and ``hybridwalk tube --compare-gains``: one funnel per gain set over 1 ms
of COMAN's right support, each entry re-checked on its own (a tampered number, changed gains, an
unknown set or other options are caught), in processes with the in-process result, and hostile
options refused in one line with exit 2."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from conftest import ROOT
from hybridwalk.cli import main
from hybridwalk.errors import ArtifactError
from hybridwalk.tube.gain_sets import gain_sets
from hybridwalk.tube_gains import (TUBE_GAINS_FILE, compare_gains, compared_for_report, mode_gains, recheck_compared,
                                   write_compared)
from hybridwalk.tubes import FunnelOptions, funnel_along_walk

SHORT = FunnelOptions(duration=0.001, per_ms=2)


@pytest.fixture(scope="module")
def sets(coman):
    return gain_sets(coman)                  # shipped, the paper's Table II K1, shipped with the rates feedforward


@pytest.fixture(scope="module")
def record(coman, coman_artifacts, sets):
    return compare_gains(coman, coman_artifacts, sets, SHORT, workers=2)


def test_each_gain_set_gets_its_own_funnel_with_its_gains_as_in_one_process(record, coman, coman_artifacts, sets):
    assert record["kind"] == "funnel_gains" and record["options"] == SHORT.__dict__
    assert [e["key"] for e in record["compared"]] == ["shipped", "table_ii", "shipped+rates"]
    for entry, s in zip(record["compared"], sets):
        law = {"feedforward": s.feedforward} if s.feedforward else {}
        assert entry["label"] == s.label and entry["funnel"]["options"] == record["options"] | law
        g = mode_gains(entry["gains"])
        assert all(np.array_equal(getattr(g, k), getattr(s.gains.mode("rss"), k)) for k in ("K1", "K2", "K3"))
        assert entry["funnel"]["verdict"] == "certified", entry["funnel"]["message"]
    a, b, c = (e["funnel"] for e in record["compared"])
    assert a["half_width_max"] != b["half_width_max"]                     # the gains made a difference
    assert max(c["simulated_error_max"]) < max(a["simulated_error_max"])  # the feedforward tracks closer
    # the worker processes give what one process gives
    assert funnel_along_walk(coman, sets[1].gains, coman_artifacts, SHORT).record == b


def test_every_entry_is_rechecked_and_a_tampered_one_fails(record, coman, coman_artifacts, sets):
    first = record["compared"][0]
    done = (first["funnel"], mode_gains(first["gains"]))          # as if tube.json's, re-checked already
    assert recheck_compared(record, coman, coman_artifacts, sets, rechecked=done) == ["", "", ""]
    bad = copy.deepcopy(record)
    hw = bad["compared"][1]["funnel"]["half_width_max"]
    hw[2] = float(np.nextafter(hw[2], 1.0))                         # one stored number, one ulp
    why = recheck_compared(bad, coman, coman_artifacts, sets, rechecked=done)
    assert why[0] == why[2] == "" and "half-widths or tracking bounds differ" in why[1]
    bad = copy.deepcopy(record)
    bad["compared"][0]["gains"]["K1"][0] += 1.0
    bad["compared"][1]["key"] = "tube"
    bad["compared"][2]["funnel"]["options"]["feedforward"] = "none"          # the feedforward row as the paper's law
    assert recheck_compared(bad, coman, coman_artifacts, sets) == [
        "its gains are not hybridwalk/data/gains/coman.toml's now", "its gain set 'tube' is not there now",
        "its funnel's options are not the comparison's"]
    bad = copy.deepcopy(record)
    bad["compared"][0]["funnel"]["options"]["radius"] = 1e-3
    del bad["compared"][1]["gains"]
    why = recheck_compared(bad, coman, coman_artifacts, sets)
    assert why[0] == "its funnel's options are not the comparison's" and why[1].startswith("the entry is malformed")
    with pytest.raises(ValueError, match="not a tube-gains.json record of coman"):
        recheck_compared(dict(record, kind="funnel_walk"), coman, coman_artifacts, sets)


def test_the_report_reads_the_file_rechecks_it_and_names_sets_not_compared(record, coman, tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)                         # the report opens derivations/<model> to re-check
    path = write_compared(coman, record, tmp_path)
    assert path == tmp_path / "coman" / TUBE_GAINS_FILE
    (tmp_path / "coman" / "gains-tube.toml").write_bytes((ROOT / "certificates" / "coman" / "gains-robust.toml").read_bytes())
    bad = copy.deepcopy(record)
    bad["compared"][0]["funnel"]["normal_force_min"] += 1e-9
    write_compared(coman, bad, tmp_path)
    gains = json.loads((ROOT / "certificates" / "coman" / "certificate.json").read_text())["modes"]
    got = compared_for_report(tmp_path / "coman", coman, {m: r["gains"] for m, r in gains.items()})
    assert got["record"] == bad and got["not_compared"] == ["synthesised for the funnel",
                                                             "synthesised for the funnel, with the rate feedforward "
                                                             "(beyond the paper)"]
    assert "contact bounds" in got["recheck"][0] and got["recheck"][1] == got["recheck"][2] == ""
    (tmp_path / "coman" / TUBE_GAINS_FILE).write_text(json.dumps({"kind": "other"}))
    with pytest.raises(ArtifactError, match="tube-gains.json: not a tube-gains.json record"):
        compared_for_report(tmp_path / "coman", coman, {})
    assert compared_for_report(tmp_path, coman, {}) is None                   # no file there


@pytest.mark.parametrize("argv, message", [
    (["--compare-gains", "--gains", "g.toml"], "tube: --compare-gains compares the listed gain sets"),
    (["--compare-gains", "--workers", "0"], "argument --workers: must be an integer in [1, 16], got '0'"),
    (["--compare-gains", "--duration", "inf"], "argument --duration: must be a finite number in (0, 1.2] s"),
])
def test_hostile_options_get_one_line_and_exit_2(argv, message, tmp_path, capsys):
    try:
        code = main(["tube", "--out", str(tmp_path), "--derivations", str(ROOT / "derivations"), *argv])
    except SystemExit as exc:
        code = exc.code
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and message in err[-1]
    assert len(err) == 1 or err[0].startswith("usage:")             # argparse: its usage line, then one line
    assert not any(tmp_path.iterdir())
