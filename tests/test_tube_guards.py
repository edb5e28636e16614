"""hybridwalk.tube.guards: the FSM's guards over a funnel, against the FSM itself (fsm_step) run on
the bounds, the force bounds against the chain plant's own force model, and on COMAN's report
stretch (the FSM proved to stay in RSS)."""

from __future__ import annotations

import copy
import json
from dataclasses import replace

import numpy as np
import pytest

from hybridwalk.model.gains import load_gains
from hybridwalk.tube import funnel as fu
from hybridwalk.tube.closed_loop import from_deflections
from hybridwalk.bounds.interval import Interval
from hybridwalk.tube.guards import (ds_exit_window, ds_guard_forces, fsm_words, guard_forces, no_switch, switch_filters,
                                    switch_window)
from hybridwalk.model.modes import embedding
from hybridwalk.tubes import FunnelOptions, funnel_along_walk, funnel_solutions, recheck_funnel, tube_bytes
from hybridwalk.walk.plant import Plant
from hybridwalk.walk.fsm import FsmOptions, FsmState, fsm_step

FSM = FsmOptions(F_high=150.0, F_low=100.0, dwell=0.0, filter_tau=0.05)
T = 2.0 + 0.001 * np.arange(1, 31)                                   # 30 control instants after t = 2.0


def _run_fsm(F0: float, raw: np.ndarray, swing: np.ndarray | None = None, F0_swing: float = 0.0,
             times: np.ndarray = T) -> list[str]:
    """fsm_step in RSS from the filter states (F0_swing, F0) at t = 2.0 over the raw support
    forces ``raw`` and the swing foot's ``swing`` (default 0) at ``times``: the modes after each sample."""
    state, modes = FsmState("rss", 0.0, F0_swing, F0, 2.0), []
    for t, f, g in zip(times, raw, np.zeros(len(raw)) if swing is None else swing):
        state = fsm_step(state, float(g), float(f), float(t), FSM)
        modes.append(state.mode)
    return modes


def test_the_bound_is_the_fsm_at_the_worst_forces_and_the_needed_filter_state_is_tight():
    """With the raw forces at their bounds (a dip to 80 N < F_low), the FSM run from F0_needed
    stays in RSS and from just below it leaves; from any forces above the bounds it stays."""
    force = np.where((T > 2.005) & (T < 2.02), 80.0, 140.0)
    r = no_switch(T, force, True, 0.02, band=0.005, F_low=FSM.F_low, filter_tau=FSM.filter_tau,
                  t_before=2.0, F0_walk=130.0)
    assert r["proved"] and r["support_min"] == pytest.approx(80.0) and FSM.F_low < r["F0_needed"] < 130.0
    assert set(_run_fsm(r["F0_needed"], force)) == {"rss"}
    assert set(_run_fsm(r["F0_needed"] * (1 - 1e-6), force)) != {"rss"}        # just below: the FSM leaves
    rng = np.random.default_rng(0)
    for _ in range(20):                                               # forces above the bounds: never leaves
        assert set(_run_fsm(130.0, force + rng.uniform(0, 50, 30))) == {"rss"}
    assert r["filtered_min"] >= FSM.F_low
    # a filter state below F_low entering (the FSM's dwell held the mode) is no obstacle when the
    # filtered force is back above F_low at the first instant
    low = no_switch(T, np.full(30, 200.0), True, 0.02, band=0.005, F_low=FSM.F_low, filter_tau=FSM.filter_tau,
                    t_before=2.0, F0_walk=99.0)
    assert low["proved"] and low["F0_needed"] < 99.0 and set(_run_fsm(99.0, np.full(30, 200.0))) == {"rss"}
    assert set(_run_fsm(low["F0_needed"] * (1 - 1e-6), np.full(30, 200.0))) != {"rss"}


def _bounds(Fz: tuple[float, float], height: tuple[float, float], share: tuple[float, float], K: int = 30):
    """WindowBounds of K windows with only the guards' fields set (F_z, swing sole height and lever share)."""
    z = np.zeros(K)
    return fu.WindowBounds(z, z, z, np.zeros((K, 1)), np.zeros((K, 1)), np.full(K, Fz[0]), z, np.zeros((K, 2)),
                           np.full(K, height[0]), np.full(K, Fz[1]), np.full(K, height[1]),
                           np.tile(np.array(share, float), (K, 1)), np.zeros(1))


def test_guard_forces_are_the_plants_lever_rule_at_the_corners():
    """Support in [F_z,lo (1 - w_hi s_hi), F_z,hi (1 - w_lo s_lo)], swing <= F_z,hi w_hi s_hi, with
    w = 1 - h / band: the plant's split at the corners of the boxes (h 2-3 mm, s 0.4-0.5)."""
    lo, hi, swing = guard_forces(_bounds((140.0, 150.0), (0.002, 0.003), (0.4, 0.5)), np.arange(3), 0.005)
    assert lo == pytest.approx(140.0 * (1 - 0.6 * 0.5)) and hi == pytest.approx(150.0 * (1 - 0.4 * 0.4))
    assert swing == pytest.approx(150.0 * 0.6 * 0.5)
    assert np.all(lo <= 140.0 * (1 - 0.6 * 0.5)) and np.all(hi >= 150.0 * (1 - 0.4 * 0.4))          # rounded outward
    off = guard_forces(_bounds((140.0, 150.0), (0.002, 0.003), (0.4, 0.5)), np.arange(3), 0.0)  # no lever rule
    assert off[0] == pytest.approx(140.0, rel=1e-15) and off[1] == pytest.approx(150.0, rel=1e-15)
    assert np.all(off[0] <= 140.0) and np.all(off[1] >= 150.0) and np.all(off[2] <= 1e-300)


def test_the_switching_window_holds_the_fsms_switch_for_every_force_in_the_bounds():
    """Support forces falling through F_low: the FSM (fsm_step), from filter states in [F_low,
    F0_max] and raw forces anywhere within the bounds, leaves RSS for DS at an instant in
    [earliest, latest], and at the bounds' ends it does so at the window's ends; with the swing
    foot's bound above F_high the target is not proved."""
    times = 2.0 + 0.001 * np.arange(1, 301)
    ramp = np.concatenate([np.full(200, 160.0), np.linspace(160.0, 40.0, 50), np.full(50, 40.0)])
    lo, hi, swing = ramp - 8.0, ramp + 8.0, np.full(300, 100.0)
    w = switch_window(times, lo, hi, swing, F_low=FSM.F_low, F_high=FSM.F_high, filter_tau=FSM.filter_tau,
                      t_before=2.0, F0_max=300.0)
    assert w["to"] == "ds" and times[200] < w["earliest"] < w["latest"] <= times[-1] and w["clear_samples"] == 300
    first = lambda modes: float(times[modes.index("ds")])  # noqa: E731
    assert first(_run_fsm(FSM.F_low, lo, times=times)) == w["earliest"]
    assert first(_run_fsm(300.0, hi, swing, 300.0, times=times)) == w["latest"]
    rng = np.random.default_rng(1)
    for _ in range(50):
        modes = _run_fsm(rng.uniform(FSM.F_low, 300.0), rng.uniform(lo, hi), rng.uniform(0, swing), rng.uniform(0, 300),
                         times=times)
        assert "lss" not in modes and w["earliest"] <= first(modes) <= w["latest"]
    args = dict(F_low=FSM.F_low, F_high=FSM.F_high, filter_tau=0.05, t_before=2.0, F0_max=300.0)
    assert switch_window(times, lo, hi, np.full(300, 160.0), **args)["to"] is None      # the swing foot may reach F_high
    never = switch_window(times, lo + 100, hi + 100, swing, **args)
    assert never["earliest"] is None and never["latest"] is None and never["to"] is None
    entry = no_switch(times, lo, False, -1e-4, band=0.005, F_low=FSM.F_low, filter_tau=0.05, t_before=2.0,
                      F0_walk=130.0) | {"switch": w}
    words = fsm_words(entry, "rss", 2.26)
    assert f"leaves RSS for DS at a control instant between {w['earliest']:.3f} s and {w['latest']:.3f} s" in words
    assert "the chain walk's at 2.260 s" in words and "after the switch the swing foot may touch" in words
    assert "leaves RSS" not in fsm_words(entry | {"switch": never}, "rss")       # no window: not claimed


DWELL = FsmOptions(F_high=150.0, F_low=100.0, dwell=0.1, filter_tau=0.05)


def _run_ds(left0: float, right0: float, left: np.ndarray, right: np.ndarray, times: np.ndarray) -> tuple[float, str]:
    """fsm_step in DS, entered at t = 2.0 with the filter states (left0, right0), over raw forces at
    ``times``: (the instant it leaves DS, the mode it leaves for), (nan, "ds") if it stays."""
    state = FsmState("ds", 2.0, left0, right0, 2.0)
    for t, fl, fr in zip(times, left, right):
        state = fsm_step(state, float(fl), float(fr), float(t), DWELL)
        if state.mode != "ds":
            return float(t), state.mode
    return float("nan"), "ds"


def test_the_exit_from_ds_holds_the_fsms_switch_for_every_force_and_entry_state_in_the_bounds():
    """The load moving to the left foot (F_L rising through F_high, F_z = 200 N): the FSM
    (fsm_step, with its dwell), from entry filter states and raw forces anywhere in the bounds,
    leaves DS for LSS at an instant in [earliest, latest]; at the bounds' ends it does so at the
    window's ends; where the right foot may reach F_high first the target is not proved."""
    times = 2.0 + 0.001 * np.arange(1, 301)
    ramp = np.concatenate([np.linspace(60.0, 190.0, 200), np.full(100, 190.0)])
    left, right = Interval(ramp - 6.0, ramp + 6.0), Interval(200.0 - ramp - 6.0, 200.0 - ramp + 6.0)
    kw = dict(since=2.0, dwell=DWELL.dwell, F_high=DWELL.F_high, F_low=DWELL.F_low, filter_tau=DWELL.filter_tau,
              left0=(0.0, 140.0), right0=(60.0, 100.0), target="lss")
    w = ds_exit_window(times, left, right, **kw)
    assert w["to"] == "lss" and 2.1 < w["earliest"] < w["latest"] < times[-1] and w["other_at"] is None
    assert _run_ds(140.0, 60.0, left.hi, right.lo, times) == (w["earliest"], "lss")
    assert _run_ds(0.0, 100.0, left.lo, right.hi, times) == (w["latest"], "lss")
    rng = np.random.default_rng(2)
    for _ in range(50):
        t, to = _run_ds(rng.uniform(0, 140), rng.uniform(60, 100), rng.uniform(left.lo, left.hi),
                        rng.uniform(right.lo, right.hi), times)
        assert to == "lss" and w["earliest"] <= t <= w["latest"]
    # forces over F_high from the start: the dwell decides, the instant 0.1 s after the entry in
    # floats either way (t - since is 0.1 + 1e-16 here) and proved at the next
    over = ds_exit_window(times, Interval.of(np.full(300, 180.0)), Interval.of(np.full(300, 20.0)), **kw)
    assert over["earliest"] == times[99] and over["latest"] == times[100] and over["to"] == "lss"
    assert _run_ds(140.0, 60.0, np.full(300, 180.0), np.full(300, 20.0), times)[0] in (times[99], times[100])
    # the right foot may carry more than F_high and more than the left: another row may fire
    both = ds_exit_window(times, left, Interval(right.lo + 90.0, right.hi + 90.0), **kw)
    assert both["to"] is None and both["other_at"] is not None
    short = ds_exit_window(times[:150], left[:150], right[:150], **kw)     # the guard is not proved within them
    assert short["latest"] is None and short["to"] is None


def test_the_filters_entering_ds_hold_the_fsms_filtered_forces_at_its_switch():
    """switch_filters: for raw forces anywhere in the bounds (support falling through F_low, the
    swing foot's lever share) and filter states in the premises' ranges, the FSM's filtered forces
    at the instant it leaves RSS lie in the intervals given for that instant."""
    from types import SimpleNamespace
    K, times = 300, 2.0 + 0.001 * np.arange(1, 301)
    ramp = np.concatenate([np.full(200, 160.0), np.linspace(160.0, 40.0, 50), np.full(50, 40.0)])
    b = replace(_bounds((0.0, 0.0), (0.002, 0.003), (0.3, 0.4), K), normal_force=ramp - 8.0, normal_force_max=ramp + 8.0)
    nodes = SimpleNamespace(t=np.append(times, times[-1] + 0.001))
    fsm = {"contact_band": 0.005, "F_low": FSM.F_low, "filter_tau": FSM.filter_tau, "t_before": 2.0,
           "switch": {"F0_max": 300.0}}
    at, t, support, swing = switch_filters(fsm, b, nodes, nodes)
    assert len(at) == len(t) == K and np.all(support.hi <= FSM.F_low) and np.all(swing.lo == 0.0)
    lo, hi, up = guard_forces(b, np.arange(K), 0.005)                # the swing sole 2-3 mm up: it shares the load
    rng = np.random.default_rng(4)
    for _ in range(30):
        state = FsmState("rss", 0.0, float(rng.uniform(0.0, 300.0)), float(rng.uniform(FSM.F_low, 300.0)), 2.0)
        for i, (tt, f, g) in enumerate(zip(times, rng.uniform(lo, hi), rng.uniform(0.0, up))):
            state = fsm_step(state, float(g), float(f), float(tt), FSM)
            if state.mode != "rss":
                assert support.lo[i] <= state.F_R <= support.hi[i] and swing.lo[i] <= state.F_L <= swing.hi[i]
                break
        else:
            raise AssertionError("the FSM did not leave RSS")


def test_ds_guard_forces_are_the_lever_rule_at_the_corners():
    """F_L in [F_z,lo s_lo, F_z,hi s_hi], F_R in [F_z,lo (1 - s_hi), F_z,hi (1 - s_lo)], rounded outward."""
    left, right = ds_guard_forces(Interval.of(np.full(3, 140.0), np.full(3, 150.0)),
                                  Interval.of(np.full(3, 0.6), np.full(3, 0.7)))
    assert left.lo == pytest.approx(140.0 * 0.6) and left.hi == pytest.approx(150.0 * 0.7)
    assert right.lo == pytest.approx(140.0 * 0.3) and right.hi == pytest.approx(150.0 * 0.4)
    assert np.all(left.lo <= 140.0 * 0.6) and np.all(right.hi >= 150.0 * (1 - 0.6))


def test_the_swing_foot_near_the_floor_lowers_the_support_and_touching_proves_nothing():
    force = guard_forces(_bounds((140.0, 140.0), (0.002, 0.002), (0.0, 1.0)), np.arange(30), 0.005)[0]
    near = no_switch(T, force, True, 0.002, band=0.005, F_low=FSM.F_low, filter_tau=0.05,
                     t_before=2.0, F0_walk=130.0)
    assert near["support_min"] == pytest.approx(140.0 * 0.4) and not near["proved"]      # 56 N, far below F_low
    assert "is not proved: from the chain walk's filter state 130 N" in fsm_words(near, "rss")
    force = guard_forces(_bounds((140.0, 140.0), (0.002, 0.002), (0.0, 1.0)), np.arange(30), 0.0)[0]
    lever_off = no_switch(T, force, True, 0.002, band=0.0, F_low=FSM.F_low, filter_tau=0.05,
                          t_before=2.0, F0_walk=130.0)
    assert lever_off["proved"] and lever_off["support_min"] == pytest.approx(140.0, rel=1e-15)
    touching = no_switch(T, force, False, -1e-4, band=0.005, F_low=FSM.F_low, filter_tau=0.05,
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


@pytest.fixture(scope="module")
def near_switch(coman, coman_artifacts):
    """A 4 ms certified stretch 20 ms before the chain walk leaves RSS (the swing sole within the
    lever rule's band) and its window bounds."""
    run = funnel_along_walk(coman, load_gains(None, coman), coman_artifacts,
                            FunnelOptions(at=1.068, duration=0.004, radius=2.5e-4))
    return json.loads(tube_bytes(run.record)), run.funnel.bounds


def test_the_force_bounds_hold_the_chain_plants_forces_along_solutions_in_the_funnel(near_switch, coman, coman_artifacts):
    """At every control instant of the stretch, the chain plant's own force model (Plant.sense: its
    CoM, ZMP and lever rule) at the states of solutions from the start set (RK4, the sampled law)
    gives F_R within [support lower, support upper] and F_L below the swing bound; the bounds are
    within a few percent (the box is narrow)."""
    record, b = near_switch
    assert record["verdict"] == "certified" and record["fsm"]["swing_clearance_min"] > 0
    gains = load_gains(None, coman).mode("rss")
    nodes, ref = np.asarray(record["check"]["t"]), np.asarray(record["check"]["reference"]["t"])
    at = np.flatnonzero(np.isin(nodes[:-1], ref))
    lo, hi, swing = guard_forces(b, at, record["fsm"]["contact_band"])
    plant, E, S = Plant(coman_artifacts), embedding(coman, "rss"), np.asarray(coman.mode("rss").S, float)
    checked = 0
    for k, y in funnel_solutions(record, coman, gains, coman_artifacts, count=12, substeps=4, seed=2):
        j = np.flatnonzero(at == k + 1)
        if not len(j):
            continue
        for col in from_deflections(y.T, S) @ E.T:
            f = np.asarray(plant.sense["rss"](col, np.zeros(2))[1]).ravel()
            assert lo[j[0]] <= f[1] <= hi[j[0]] and f[0] <= swing[j[0]]
            checked += 1
    assert checked >= 12 * 3 and np.all(hi - lo < 0.2 * hi)
