"""The foot-force FSM on synthetic force profiles, and the reset maps between mode coordinates."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hybridwalk.errors import OptionError
from hybridwalk.model.modes import MODES, TRANSITIONS, reset_jump, reset_map, transition_table
from hybridwalk.walk.fsm import FsmOptions, FsmState, fsm_step

W = 100.0  # a robot weight (N) for the synthetic profiles
RAW = dict(filter_tau=0.0)


def run(profile, options, t, mode="ds"):
    """Modes after each sample of a force profile [(F_L, F_R)] at times t."""
    state = FsmState(mode, float(t[0]))
    out = []
    for (fl, fr), tk in zip(profile, t):
        state = fsm_step(state, fl, fr, float(tk), options)
        out.append(state.mode)
    return out


def segments(modes):
    seq = [modes[0]]
    for m in modes[1:]:
        if m != seq[-1]:
            seq.append(m)
    return seq


def walking_profile(n_steps, dt=1e-3, t_ss=0.6, t_ds=0.2, noise=0.0, rng=None):
    """Load moving L -> R -> L ... : DS ramps of the weight between the feet, SS holds, then
    back to standing evenly (0.5 W on each foot)."""
    F_L = []
    share = [0.5] * int(0.3 / dt)                              # standing
    share += list(np.linspace(0.5, 1.0, int(t_ds / 2 / dt)))  # shift onto the left foot
    for k in range(n_steps):
        share += [share[-1]] * int(t_ss / dt)
        target = 0.0 if share[-1] > 0.5 else 1.0
        share += list(np.linspace(share[-1], target, int(t_ds / dt)))
    share += [share[-1]] * int(t_ss / dt)
    share += list(np.linspace(share[-1], 0.5, int(t_ds / 2 / dt))) + [0.5] * int(0.3 / dt)  # stand
    F_L = W * np.array(share)
    if noise:
        F_L = F_L + rng.normal(0.0, noise, len(F_L))
    prof = np.column_stack([F_L, W - F_L])
    return prof, np.arange(len(prof)) * dt


def test_table_contains_the_rows_of_fig2():
    rows = {(t.source, t.target): t for t in TRANSITIONS}
    assert [str(a) for a in rows[("ds", "lss")].guard][0] == "F_L > F_high"
    assert [str(a) for a in rows[("ds", "rss")].guard][0] == "F_R > F_high"
    assert [str(a) for a in rows[("lss", "ds")].guard] == ["F_L < F_low"]
    assert [str(a) for a in rows[("rss", "ds")].guard] == ["F_R < F_low"]
    assert {(t.source, t.target) for t in TRANSITIONS if t.paper} == {("ds", "lss"), ("ds", "rss"), ("lss", "ds"), ("rss", "ds")}
    assert len(transition_table().splitlines()) == len(TRANSITIONS)


@pytest.mark.parametrize("filter_tau", [0.0, 0.02])
def test_walking_profile_gives_the_expected_sequence(filter_tau):
    prof, t = walking_profile(4)
    modes = run(prof, FsmOptions(F_high=0.85 * W, F_low=0.6 * W, dwell=0.1, filter_tau=filter_tau), t)
    assert segments(modes) == ["ds", "lss", "ds", "rss", "ds", "lss", "ds", "rss", "ds", "lss", "ds"]


def test_hysteresis_prevents_chattering_under_noise(rng):
    """Noise of sigma 3 N around the thresholds: with hysteresis (band 25 N) every phase is entered
    once; without it (F_low = F_high, no dwell, no filter) the FSM chatters."""
    prof, t = walking_profile(4, noise=3.0, rng=rng)
    with_h = run(prof, FsmOptions(F_high=0.85 * W, F_low=0.6 * W, dwell=0.0, **RAW), t)
    assert segments(with_h) == ["ds", "lss", "ds", "rss", "ds", "lss", "ds", "rss", "ds", "lss", "ds"]
    without = run(prof, FsmOptions(F_high=0.85 * W, F_low=0.85 * W, dwell=0.0, **RAW), t)
    assert len(segments(without)) > 3 * len(segments(with_h))


def test_minimum_dwell_is_respected(rng):
    prof, t = walking_profile(4, noise=3.0, rng=rng)
    dwell = 0.15
    modes = run(prof, FsmOptions(F_high=0.85 * W, F_low=0.85 * W, dwell=dwell, **RAW), t)
    switches = [t[k] for k in range(1, len(modes)) if modes[k] != modes[k - 1]]
    assert len(switches) >= 8
    assert np.diff(switches).min() >= dwell - 1e-12
    # a guard that holds during the dwell fires at the first sample with t - since >= dwell
    o = FsmOptions(F_high=0.85 * W, F_low=0.6 * W, dwell=0.1, **RAW)
    state = FsmState("ds", 0.0)
    ts = np.arange(0, 0.2, 1e-3)
    fired = [tk for tk in ts if (state := fsm_step(state, W, 0.0, float(tk), o)).since == tk and state.mode == "lss"]
    assert fired and fired[0] == pytest.approx(0.1, abs=1e-12) and fired[0] >= 0.1


def test_forces_exactly_at_the_thresholds_do_not_switch():
    o = FsmOptions(F_high=85.0, F_low=60.0, dwell=0.0, **RAW)
    ds = FsmState("ds", 0.0)
    assert fsm_step(ds, 85.0, 15.0, 1.0, o).mode == "ds"                       # F_L == F_high: strict
    assert fsm_step(ds, math.nextafter(85.0, 1e9), 15.0, 1.0, o).mode == "lss"
    assert fsm_step(ds, 15.0, 85.0, 1.0, o).mode == "ds"
    assert fsm_step(ds, 15.0, math.nextafter(85.0, 1e9), 1.0, o).mode == "rss"
    lss = FsmState("lss", 0.0)
    assert fsm_step(lss, 60.0, 40.0, 1.0, o).mode == "lss"                     # F_L == F_low: stays
    assert fsm_step(lss, math.nextafter(60.0, -1e9), 40.0, 1.0, o).mode == "ds"
    rss = FsmState("rss", 0.0)
    assert fsm_step(rss, 40.0, 60.0, 1.0, o).mode == "rss"
    assert fsm_step(rss, 40.0, math.nextafter(60.0, -1e9), 1.0, o).mode == "ds"
    # at exactly the dwell the switch is allowed
    assert fsm_step(FsmState("ds", 0.0), 90.0, 10.0, 0.1, FsmOptions(85.0, 60.0, dwell=0.1, **RAW)).mode == "lss"


def test_direct_single_support_exchange():
    o = FsmOptions(F_high=85.0, F_low=60.0, dwell=0.0, **RAW)
    assert fsm_step(FsmState("rss", 0.0), 90.0, 10.0, 1.0, o).mode == "lss"
    assert fsm_step(FsmState("lss", 0.0), 10.0, 90.0, 1.0, o).mode == "rss"


def test_force_filter_is_the_discrete_first_order_lag():
    tau, dt = 0.05, 1e-3
    o = FsmOptions(F_high=1e9, F_low=0.0, dwell=0.0, filter_tau=tau)
    state = fsm_step(FsmState("ds", 0.0), 0.0, 0.0, 0.0, o)
    ys = []
    for k in range(1, 200):
        state = fsm_step(state, 100.0, 50.0, k * dt, o)
        ys.append((state.F_L, state.F_R))
    k = np.arange(1, 200)
    expected = 1.0 - (tau / (tau + dt)) ** k
    np.testing.assert_allclose(np.array(ys), np.column_stack([100 * expected, 50 * expected]), rtol=1e-12)


def test_options_are_validated():
    with pytest.raises(OptionError, match="F_low .* must not exceed F_high"):
        FsmOptions(F_high=50.0, F_low=60.0)
    with pytest.raises(OptionError, match="dwell must be a finite number >= 0"):
        FsmOptions(F_high=50.0, F_low=40.0, dwell=-1.0)


# ----------------------------------------------------------------------------------- resets


def _pairs():
    return [(a, b) for a in MODES for b in MODES if a != b]


@pytest.mark.parametrize("source,target", _pairs())
def test_motors_are_never_reset(coman, rng, source, target):
    r = reset_map(coman, source, target)
    Ema, Emb = coman.motor_embedding(source), coman.motor_embedding(target)
    for theta in rng.uniform(-1, 1, size=(5, Ema.shape[1])):
        np.testing.assert_allclose(Emb @ (r.Rm @ theta), Ema @ theta, atol=1e-14)


@pytest.mark.parametrize("source,target", [(a, b) for a, b in _pairs() if b != "ds"])
def test_resets_into_single_support_keep_the_physical_configuration(coman, rng, source, target):
    r = reset_map(coman, source, target)
    Ea, Eb = coman.embedding(source), coman.embedding(target)
    for q in rng.uniform(-1, 1, size=(5, Ea.shape[1])):
        np.testing.assert_allclose(Eb @ (r.Rq @ q), Ea @ q, atol=1e-14)
        assert reset_jump(r, coman, q) == pytest.approx(0.0, abs=1e-14)


@pytest.mark.parametrize("source", ["lss", "rss"])
def test_single_to_double_support_averages_the_legs_and_reports_the_jump(coman, rng, source):
    """The DS model's joint is the average of the two legs (physical signs: q_ds = -(l + r) / 2);
    what it cannot represent is the half difference, so the jump is sqrt(2) ||(l - r) / 2||."""
    r = reset_map(coman, source, "ds")
    Ea = coman.embedding(source)
    names = coman.physical_joints
    left = [names.index(f"l_{j}") for j in ("ankle", "knee", "hip")]
    right = [names.index(f"r_{j}") for j in ("ankle", "knee", "hip")]
    for q in rng.uniform(-1, 1, size=(5, Ea.shape[1])):
        qp = Ea @ q
        np.testing.assert_allclose(r.Rq @ q, -(qp[left] + qp[right]) / 2, atol=1e-14)
        assert reset_jump(r, coman, q) == pytest.approx(np.sqrt(2) * np.linalg.norm((qp[left] - qp[right]) / 2), rel=1e-12)
    # legs already equal: nothing is lost
    same = np.zeros(6)
    same[left] = same[right] = [0.1, 0.4, -0.3]
    assert reset_jump(r, coman, Ea.T @ same) == pytest.approx(0.0, abs=1e-14)


def test_reset_map_applies_to_a_full_state(coman, rng):
    r = reset_map(coman, "rss", "lss")
    x = rng.uniform(-1, 1, 24)
    y = r.apply(x)
    E_r, E_l = coman.embedding("rss"), coman.embedding("lss")
    np.testing.assert_allclose(E_l @ y[:6], E_r @ x[:6], atol=1e-14)
    np.testing.assert_allclose(E_l @ y[12:18], E_r @ x[12:18], atol=1e-14)
