"""hybridwalk.tube.gain_sets: the compared gain sets are what their files say, and Table II's K1 is
the uniform value uniform_K1_for_lambda gives for its lambda_min(T)."""

from __future__ import annotations

import json
import shutil

import numpy as np

from conftest import ROOT
from hybridwalk.model.gains import load_gains
from hybridwalk.per_mode.modes import TABLE_II
from hybridwalk.per_mode.theorems import uniform_K1_for_lambda
from hybridwalk.tube.gain_sets import FEEDFORWARD_SETS, FILE_FEEDFORWARDS, GAIN_FILES, gain_sets, table_ii_column

FOLDER = ROOT / "certificates" / "coman"


def _same(a, b) -> bool:
    return all(np.array_equal(getattr(a, k), getattr(b, k)) for k in ("K1", "K2", "K3"))


def test_the_sets_are_the_shipped_gains_table_ii_and_the_files_there(coman):
    sets = gain_sets(coman, FOLDER)
    files = [(key, name) for key, _, name in GAIN_FILES if (FOLDER / name).is_file()]
    extra = [f"{k}+rates" for k in FEEDFORWARD_SETS if k == "shipped" or k in [key for key, _ in files]]
    assert [s.key for s in sets] == ["shipped", "table_ii"] + [key for key, _ in files] + extra
    assert {"retuned", "robust"} <= {s.key for s in sets}
    shipped = load_gains(None, coman)
    for s, (key, name) in zip(sets[2:], files):
        from_file = load_gains(FOLDER / name, coman)
        assert s.source == name and all(_same(s.gains.mode(m), from_file.mode(m)) for m in coman.mode_names)
    assert all(_same(sets[0].gains.mode(m), shipped.mode(m)) for m in coman.mode_names)
    assert [s.key for s in gain_sets(coman, None)] == ["shipped", "table_ii", "shipped+rates"]
    # the feedforward sets: the same gains, the law with the rates feedforward; the others the comparison's law
    by_key = {s.key: s for s in sets}
    for key in extra:
        s, plain = by_key[key], by_key[key.removesuffix("+rates")]
        assert s.feedforward == "rates" and s.gains is plain.gains and "rate feedforward" in s.label
    assert all(s.feedforward == FILE_FEEDFORWARDS.get(s.key) for s in sets if not s.key.endswith("+rates"))


def test_table_ii_k1_is_uniform_k1_for_lambda_and_the_certificates_recovered_value(coman):
    table = gain_sets(coman)[1].gains
    shipped = load_gains(None, coman)
    recovered = json.loads((FOLDER / "certificate.json").read_text())["paper"]["recovered"]
    for name in coman.mode_names:
        mode, column = coman.mode(name), table_ii_column(coman, name)
        source = coman.mode(mode.mirror_of) if mode.mirror_of else mode
        K1 = uniform_K1_for_lambda(source, TABLE_II[column]["lambda_min_T"])
        g = table.mode(name)
        assert np.array_equal(g.K1, np.full(mode.n_drives, K1)) and K1 == recovered[column]["uniform_K1"]
        assert np.array_equal(g.K2, shipped.mode(name).K2) and np.array_equal(g.K3, shipped.mode(name).K3)
    assert table_ii_column(coman, "ds") == "ds" and table_ii_column(coman, "rss") == table_ii_column(coman, "lss") == "ss"


def test_a_tube_synthesis_file_joins_the_list_as_synthesised_for_the_funnel(coman, tmp_path):
    shutil.copy(FOLDER / "gains-robust.toml", tmp_path / "gains-tube.toml")
    sets = gain_sets(coman, tmp_path)
    assert [(s.key, s.label) for s in sets][2:] == [("tube", "synthesised for the funnel"),
                                                    ("shipped+rates", "shipped, with the rate feedforward (beyond the paper)"),
                                                    ("tube+rates", "synthesised for the funnel, with the rate feedforward "
                                                                   "(beyond the paper)")]
    robust = load_gains(FOLDER / "gains-robust.toml", coman)
    assert _same(sets[2].gains.mode("rss"), robust.mode("rss"))
