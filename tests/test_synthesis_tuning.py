"""``hybridwalk tune``: the synthesis reproduces the shipped gain file byte for byte; its gains
meet their own conditions (a), (b) and the voltage budget, re-checked with numpy from the model's
P, V, D, N, S and the generated control law; options no gains can meet are refused in one line."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from hybridwalk.cli import main
from hybridwalk.errors import InfeasibleError
from hybridwalk.model import load_model
from hybridwalk.model.gains import ModeGains, gains_from_dict
from hybridwalk.model.postures import nominal_postures
from hybridwalk.per_mode.regulation import closed_loop, equilibrium
from hybridwalk.synthesis.tuning import (ModeTuning, TuningOptions, gain_file_header, synthesize, tune_mode)

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "hybridwalk" / "data" / "gains" / "coman.toml"


@pytest.fixture(scope="module")
def coman_synthesis():
    return synthesize(load_model("coman"))


@pytest.mark.slow
def test_the_shipped_gain_file_is_the_synthesis_output(coman_synthesis):
    assert coman_synthesis.gain_file() == SHIPPED.read_text()
    assert list(coman_synthesis.modes) == ["rss", "ds"]            # lss is rss's mirror, not tuned
    assert coman_synthesis.gains.mirrors == {"lss": "rss"}


@pytest.mark.slow
def test_synthesised_gains_meet_their_conditions(coman, coman_functions, coman_synthesis):
    """(a) lambda_min(T) >= 1.1 alpha_torus, (b) lambda_min(sym R) >= 0.05 and the voltage budget,
    with T, R written out from the model's parameters and the holding voltage from the generated
    control law at each posture's equilibrium (with the synthesised gains: it must not depend on
    them)."""
    o = TuningOptions()
    for name, r in coman_synthesis.modes.items():
        mode = coman.mode(name)
        g = coman_synthesis.gains.mode(name)
        S, P, V = mode.S, np.diag(mode.P), np.diag(mode.V)
        T = np.block([[S.T @ P @ S, -S.T @ P], [-P @ S, V @ np.diag(g.K1) + P]])
        R = np.block([[np.diag(mode.N), np.zeros((mode.n_joints, mode.n_drives))],
                      [V @ np.diag(g.K3) @ S, np.diag(mode.D) + V @ np.diag(g.K2)]])
        alpha = coman_synthesis.alphas[name].upper
        assert r.alpha == alpha and coman_synthesis.alphas[name].status == "converged"
        assert np.linalg.eigvalsh(T).min() >= (1 + o.alpha_margin) * alpha
        assert np.linalg.eigvalsh((R + R.T) / 2).min() >= o.min_dissipation
        f = coman_functions[name]
        loop = closed_loop(mode, f)
        hold = 0.0
        for q in nominal_postures(coman, name):
            x = equilibrium(loop, q)
            theta = x[mode.n_joints:mode.n_joints + mode.n_drives]
            u = np.asarray(f["control"](q, q, theta, np.zeros(mode.n_joints), np.zeros(mode.n_drives),
                                        g.K1, g.K2, g.K3)).ravel()
            hold = max(hold, float(np.abs(u).max()))
        assert hold == pytest.approx(r.holding_voltage, rel=1e-9)
        budget = hold + g.K1[0] * o.design_error + (g.K2[0] + g.K3[0]) * o.design_rate
        assert budget <= o.voltage_limit and budget == pytest.approx(r.voltage_budget_used, rel=1e-9)
        for k in (g.K1, g.K2, g.K3):                               # uniform over the drives
            assert np.all(k == k[0])
        assert r.decay_rate > 0


@pytest.mark.slow
def test_the_gain_file_round_trips(coman, coman_synthesis):
    again = gains_from_dict(tomllib.loads(coman_synthesis.gain_file()), coman)
    for name in coman.mode_names:
        for k in ("K1", "K2", "K3"):
            np.testing.assert_array_equal(getattr(again.mode(name), k), getattr(coman_synthesis.gains.mode(name), k))


def test_gain_file_header():
    model = load_model("pendulum1")
    r = ModeTuning("ss", ModeGains(np.ones(1), np.ones(1), np.ones(1)), decay_rate=2.5, lambda_min_T=6.0,
                   lambda_min_sym_R=0.125, alpha=5.0, holding_voltage=0.5, voltage_budget_used=3.25)
    lines = gain_file_header(model, TuningOptions(), {"ss": r}).splitlines()
    assert lines[0] == (f"Gains for model pendulum1 (digest {model.digest[:16]}), produced by `hybridwalk tune`;")
    assert lines[2].startswith("options: {'alpha_margin': 0.1, ") and "'K1_range': [1.0, 400.0]" in lines[2]
    assert lines[3:] == ["ss: decay rate 2.5 1/s, lambda_min(T) 6 > (1 + margin) alpha_torus = 5.5, "
                         "lambda_min(sym R) 0.125, voltage budget 3.25 V"]


def test_infeasible_options_are_refused(coman, coman_derivations, coman_functions):
    """A voltage limit below the holding voltage: no gains can meet the budget."""
    loop = closed_loop(coman_derivations["rss"].mode, coman_functions["rss"])
    with pytest.raises(InfeasibleError, match=r"rss: no gains satisfy the conditions within the ranges "
                                          r"\(worst: the voltage budget, short by [0-9.]+\)"):
        tune_mode(loop, 50.0, nominal_postures(coman, "rss"), TuningOptions(voltage_limit=0.5, maxiter=2))


@pytest.mark.slow
def test_tune_command_refuses_infeasible_options_in_one_line(tmp_path, capsys):
    out = tmp_path / "gains.toml"
    code = main(["tune", "--model", "pendulum1", "--voltage-limit", "0.001", "-o", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "ss: no gains satisfy the conditions" in err[0], err
    assert not out.exists()


def test_log_gain_search_keeps_the_best_point_it_evaluated_and_never_calls_cost_outside_the_conditions():
    from hybridwalk.synthesis.tuning import log_gain_search

    called = []

    def cost(z):
        called.append(z.copy())
        return float(np.sum((np.log(z + [0, 1e-6, 1e-6]) - np.log([80.0, 2.0, 0.5])) ** 2)) / 100 - 0.5

    def conditions(z):                                    # K1 <= 70 and K2 >= 1: the rest is infeasible
        return np.array([70.0 - z[0], z[1] - 1.0])

    search = log_gain_search(np.array([50.0, 3.0, 0.9]), conditions, TuningOptions(), cost, 12)
    assert all(np.all(conditions(z) >= 0) for z in called) and len(called) <= len(search.costs) <= 12
    best = search.best_evaluated
    assert search.costs[tuple(np.round(best, 12))] == min(search.costs.values()) <= search.cost_best <= search.cost_start
    assert np.all(conditions(best) >= 0)
    again = log_gain_search(np.array([50.0, 3.0, 0.9]), conditions, TuningOptions(), cost, 12)
    assert list(again.costs.items()) == list(search.costs.items())          # deterministic
