"""Gain files: the shipped COMAN file loads and round-trips through gains_to_toml ->
gains_from_dict; every malformed field is refused with one message naming it (library and CLI)."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from hybridwalk.cli import main
from hybridwalk.errors import GainsError
from hybridwalk.model import load_model
from hybridwalk.model.gains import default_gains_path, gains_from_dict, gains_to_toml, load_gains

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "hybridwalk" / "data" / "gains" / "coman.toml"


def _same(a, b) -> None:
    assert a.model == b.model and a.mirrors == b.mirrors and list(a.modes) == list(b.modes)
    for name in a.modes:
        for k in ("K1", "K2", "K3"):
            np.testing.assert_array_equal(getattr(a.mode(name), k), getattr(b.mode(name), k))


def test_shipped_gains_load(coman):
    g = load_gains(None, coman)
    assert default_gains_path(coman) == SHIPPED
    assert g.source == "coman.toml" and list(g.modes) == list(coman.mode_names) and g.mirrors == {"lss": "rss"}
    assert g.mode("lss") is g.mode("rss")                       # a mirror takes its source's gains
    for m in coman.modes:
        assert g.mode(m.name).K1.shape == (m.n_drives,) and np.all(g.mode(m.name).K1 > 0)


def test_round_trip_through_toml(coman, tmp_path):
    g = load_gains(None, coman)
    text = gains_to_toml(g, header="line one\n\nline three")
    assert text.splitlines()[:3] == ["# line one", "#", "# line three"]
    _same(gains_from_dict(tomllib.loads(text), coman), g)
    # the shipped file is gains_to_toml's text (its header aside), floats written exactly
    body = [line for line in SHIPPED.read_text().splitlines() if not line.startswith("#")]
    assert gains_to_toml(g).splitlines() == body
    path = tmp_path / "g.toml"
    path.write_text(text)
    _same(load_gains(path, coman), g)


def _data(**changes):
    data = tomllib.loads(SHIPPED.read_text())
    for where, value in changes.items():
        *parents, key = where.split("__")
        table = data
        for p in parents:
            table = table[p]
        if value is None:
            del table[key]
        else:
            table[key] = value
    return data


@pytest.mark.parametrize("changes,message", [
    ({"format": "other"}, "format must be 'hybridwalk-gains'"),
    ({"format_version": 2}, "format_version must be 1"),
    ({"model": "chain2"}, "model must be 'coman'"),
    ({"extra": 1}, "extra is not a known field"),
    ({"modes": None}, "modes is missing"),
    ({"modes__walk": {"K1": [1.0]}}, "modes.walk is not a mode of coman"),
    ({"modes__rss__K1": [1.0] * 5}, "modes.rss.K1 must have 6 entries"),
    ({"modes__rss__K1": [0.0] * 6}, "modes.rss.K1[0] must be > 0"),
    ({"modes__rss__K2": [-1.0] + [0.0] * 5}, "modes.rss.K2[0] must be >= 0"),
    ({"modes__rss__K3": [True] * 6}, "modes.rss.K3[0] must be a number"),
    ({"modes__rss__K3": "fast"}, "modes.rss.K3 must be an array of 6 numbers"),
    ({"modes__rss__K2": None}, "modes.rss.K2 is missing"),
    ({"modes__rss__K4": [1.0] * 6}, "modes.rss.K4 is not a known field"),
    ({"modes__lss__mirror_of": "ds"}, "modes.lss.mirror_of must be 'rss'"),
    ({"modes__lss__K1": [1.0] * 6}, "modes.lss.K1 is not allowed beside mirror_of"),
])
def test_bad_fields_are_refused_by_name(coman, changes, message):
    with pytest.raises(GainsError, match=r"^bad\.toml: ") as exc:
        gains_from_dict(_data(**changes), coman, label="bad.toml")
    assert message in str(exc.value)


def test_files_that_cannot_be_read(coman, tmp_path):
    with pytest.raises(GainsError, match="no such gain file"):
        load_gains(tmp_path / "missing.toml", coman)
    bad = tmp_path / "bad.toml"
    bad.write_text("format = ")
    with pytest.raises(GainsError, match="bad.toml: not valid TOML"):
        load_gains(bad, coman)
    with pytest.raises(GainsError, match="ships no gains"):
        load_gains(None, load_model("chain2"))
    with pytest.raises(GainsError, match="no gains for mode 'walk'"):
        load_gains(None, coman).mode("walk")


BAD_GAINS = {
    "negative gain": ('K1 = [55.86485747972472,', 'K1 = [-55.8,', "modes.rss.K1[0] must be > 0"),
    "wrong size": ('K2 = [0.005150999014082558, ', 'K2 = [', "modes.ds.K2 must have 6 entries"),
    "NaN": ('K3 = [0.9111935859314979,', 'K3 = [nan,', "modes.rss.K3[0] must be finite"),
    "missing mode": ('[modes.lss]\nmirror_of = "rss"\n', '', "modes.lss is missing"),
    "unknown key": ('[modes.lss]\n', '[modes.lss]\nK4 = [1.0]\n', "modes.lss.K4 is not allowed"),
}


@pytest.mark.parametrize("case", sorted(BAD_GAINS))
def test_bad_gain_file_one_line_exit_2(case, tmp_path, capsys):
    old, new, message = BAD_GAINS[case]
    text = SHIPPED.read_text()
    assert old in text
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace(old, new, 1))
    out = tmp_path / "out"
    code = main(["certify", "--gains", str(bad), "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and message in err[0], err
    assert not out.exists()
