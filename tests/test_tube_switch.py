"""hybridwalk.tube_switch: COMAN's right support through its switch to DS, certified across the
reset (the reset image of the RSS funnel inside the DS funnel of every switching instant; wider
windows and shorter DS funnels than the study's), the claim's words, and the refusals."""

import numpy as np
import pytest

from hybridwalk.errors import OptionError
from hybridwalk.model.gains import load_gains
from hybridwalk.tube_switch import SwitchOptions, funnel_through_switch
from hybridwalk.tubes import FunnelOptions


@pytest.fixture(scope="module")
def through(coman, coman_artifacts):
    options = SwitchOptions(stretch=FunnelOptions(at=0.888, duration=0.232, radius=1e-4, per_ms=5), ds_duration=0.015,
                            ds_radius=6e-3, ds_per_ms=5)        # 0.2 ms windows and 15 ms DS funnels: a cheaper run
    return funnel_through_switch(coman, load_gains(None, coman), coman_artifacts, options, workers=1)


@pytest.mark.slow
def test_the_right_support_is_certified_through_its_switch_to_ds(through):
    r = through.record
    assert r["verdict"] == "certified", r["message"]
    assert r["t_a"] <= r["switch_walk"] <= r["t_b"]                 # the chain walk's own switch is in the window
    ratios = np.array(r["containment_ratio"])
    assert len(ratios) == len(r["switch_t"]) == len(through.ds) >= 5 and np.all(ratios <= 1.0)
    assert np.all(ratios > 0.01)                                    # a bound, not a vacuous one
    lo, hi = r["span"]
    assert 0.1 < lo < hi < lo + 2e-3                                 # the feet's span over the window, under 2 mm wide
    for d, t in zip(through.ds, r["switch_t"]):
        assert d.funnel.verdict == "certified" and d.nominal.t[0] == t
    assert "switches to DS at a control instant between" in r["claim"] and "Not covered: the switch out of DS" in r["claim"]
    # 15 ms DS funnels end before the FSM's dwell: no exit is proved, and the claim says why
    assert len(r["exits"]) == len(r["switch_t"]) and all(e["earliest"] is None and e["to"] is None for e in r["exits"])
    assert r["exit"]["to"] is None and "the guard to LSS is not proved before the DS funnel from" in r["claim"]
    assert r["exit"]["walk"] == pytest.approx(6.562, abs=2e-3)       # the chain walk's own exit, for the record
    assert all(p["normal_force_min"] > 0 and min(p["zmp_margin_min"]) > 0 for p in r["ds_funnels"])


def test_a_stretch_without_a_proved_switch_is_refused(coman, coman_artifacts):
    r = funnel_through_switch(coman, load_gains(None, coman), coman_artifacts, SwitchOptions(stretch=FunnelOptions()),
                              workers=1).record
    assert r["verdict"] == "not_found" and "no switch to DS is proved" in r["message"]
    assert "Nothing is claimed past it" in r["claim"]


@pytest.mark.parametrize("kwargs, message", [
    ({"ds_starts": "all"}, "ds_starts must be"),
    ({"ds_duration": 0.0}, "ds_duration must be"),
    ({"ds_radius": float("nan")}, "ds_radius must be"),
    ({"ds_per_ms": 2.5}, "ds_per_ms must be"),
    ({"ds_duration": 0.5, "ds_per_ms": 100}, "windows per DS funnel"),
    ({"stretch": FunnelOptions(law="continuous")}, "sampled law"),
])
def test_hostile_switch_options_are_refused(kwargs, message):
    with pytest.raises(OptionError, match=message):
        SwitchOptions(**kwargs)


@pytest.mark.parametrize("argv, message", [
    (["--ds-radius", "1e-3"], "belong to `tube --through-switch`"),
    (["--ds-per-ms", "4"], "belong to `tube --through-switch`"),
    (["--through-switch", "--compare-gains"], "a run of its own"),
])
def test_hostile_through_switch_options_get_one_line_and_exit_2(argv, message, tmp_path, capsys):
    from conftest import ROOT
    from hybridwalk.cli import main
    code = main(["tube", "--out", str(tmp_path), "--derivations", str(ROOT / "derivations"), *argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and message in err[0]
    assert not any(tmp_path.iterdir())


def test_the_command_writes_tube_switch_json_and_says_when_nothing_is_proved(tmp_path, capsys):
    import json
    from conftest import ROOT
    from hybridwalk.cli import main
    code = main(["tube", "--out", str(tmp_path), "--derivations", str(ROOT / "derivations"), "--through-switch"])
    r = json.loads((tmp_path / "coman" / "tube-switch.json").read_text())
    assert code == 1 and r["verdict"] == "not_found" and "no switch to DS is proved" in capsys.readouterr().out
