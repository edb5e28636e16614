"""hybridwalk.tube.guards: the FSM's guards over a funnel, against the FSM itself (fsm_step) run on
the bounds, and on COMAN's report stretch (the FSM proved to stay in RSS)."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from hybridwalk.model.gains import load_gains
from hybridwalk.tube.guards import fsm_words, no_switch
from hybridwalk.tubes import FunnelOptions, funnel_along_walk, recheck_funnel, tube_bytes
from hybridwalk.walk.fsm import FsmOptions, FsmState, fsm_step

FSM = FsmOptions(F_high=150.0, F_low=100.0, dwell=0.0, filter_tau=0.05)
T = 2.0 + 0.001 * np.arange(1, 31)                                   # 30 control instants after t = 2.0


def _run_fsm(F0: float, raw: np.ndarray) -> list[str]:
    """fsm_step in RSS from the filter state F0 at t = 2.0 over the raw support forces ``raw``
    (the swing foot's force 0): the modes after each sample."""
    state, modes = FsmState("rss", 0.0, 0.0, F0, 2.0), []
    for t, f in zip(T, raw):
        state = fsm_step(state, 0.0, float(f), float(t), FSM)
        modes.append(state.mode)
    return modes


def test_the_bound_is_the_fsm_at_the_worst_forces_and_the_needed_filter_state_is_tight():
    """With the raw forces at their bounds (a dip to 80 N < F_low), the FSM run from F0_needed
    stays in RSS and from just below it leaves; from any forces above the bounds it stays."""
    force = np.where((T > 2.005) & (T < 2.02), 80.0, 140.0)
    r = no_switch(T, force, np.full(30, 0.02), 0.02, band=0.005, F_low=FSM.F_low, filter_tau=FSM.filter_tau,
                  t_before=2.0, F0_walk=130.0)
    assert r["proved"] and r["support_min"] == pytest.approx(80.0) and FSM.F_low < r["F0_needed"] < 130.0
    assert set(_run_fsm(r["F0_needed"], force)) == {"rss"}
    assert set(_run_fsm(r["F0_needed"] * (1 - 1e-6), force)) != {"rss"}        # just below: the FSM leaves
    rng = np.random.default_rng(0)
    for _ in range(20):                                               # forces above the bounds: never leaves
        assert set(_run_fsm(130.0, force + rng.uniform(0, 50, 30))) == {"rss"}
    assert r["filtered_min"] >= FSM.F_low


def test_the_swing_foot_near_the_floor_lowers_the_support_and_touching_proves_nothing():
    force = np.full(30, 140.0)
    near = no_switch(T, force, np.full(30, 0.002), 0.002, band=0.005, F_low=FSM.F_low, filter_tau=0.05,
                     t_before=2.0, F0_walk=130.0)
    assert near["support_min"] == pytest.approx(140.0 * 0.4) and not near["proved"]      # 56 N, far below F_low
    assert "is not proved: from the chain walk's filter state 130 N" in fsm_words(near, "rss")
    lever_off = no_switch(T, force, np.full(30, 0.002), 0.002, band=0.0, F_low=FSM.F_low, filter_tau=0.05,
                          t_before=2.0, F0_walk=130.0)
    assert lever_off["proved"] and lever_off["support_min"] == pytest.approx(140.0, rel=1e-15)
    touching = no_switch(T, force, np.full(30, -1e-4), -1e-4, band=0.005, F_low=FSM.F_low, filter_tau=0.05,
                         t_before=2.0, F0_walk=130.0)
    assert not touching["proved"] and touching["F0_needed"] is None
    assert "the swing foot may touch the floor" in fsm_words(touching, "rss")


@pytest.fixture(scope="module")
def record(coman, coman_artifacts):
    return json.loads(tube_bytes(funnel_along_walk(coman, load_gains(None, coman), coman_artifacts,
                                                   FunnelOptions(duration=0.003)).record))


def test_on_comans_stretch_the_fsm_stays_in_rss_and_a_tampered_entry_is_caught(record, coman, coman_artifacts):
    """The report's stretch (3 ms of it): the swing sole above the floor (proved), the support's
    filtered force above F_low from the chain walk's filter state; the chain walk's own FSM
    indeed stayed in RSS; the re-check recomputes the entry and refuses a changed one."""
    fsm = record["fsm"]
    assert fsm["proved"] and fsm["swing_clearance_min"] > 0 and fsm["samples"] == 3
    assert fsm["F0_needed"] <= fsm["F0_walk"] and fsm["filtered_min"] >= fsm["F_low"]
    assert "the foot-force FSM stays in RSS throughout" in record["claim"]
    gains = load_gains(None, coman).mode("rss")
    assert recheck_funnel(record, coman, gains, coman_artifacts) == ""
    for key, value in (("F0_walk", fsm["F0_walk"] - 60.0), ("swing_clearance_min", 0.01), ("proved", False)):
        bad = copy.deepcopy(record)
        bad["fsm"][key] = value
        assert "FSM guard bounds" in recheck_funnel(bad, coman, gains, coman_artifacts)
    broken = copy.deepcopy(record)
    del broken["fsm"]["F_low"]
    assert recheck_funnel(broken, coman, gains, coman_artifacts) == "the record's fsm entry is malformed"
