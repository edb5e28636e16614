"""Each mode's closed loop: its equilibrium (q_d, theta_d, 0, 0) is at rest, checked against the
static equations with tau_g from the symbolic derivation (numpy, not the generated code); the
simulated regulation converges with stable gains and is reported not converged with
destabilising ones; the records are plain data."""

from __future__ import annotations

import json

import numpy as np
import pytest
import sympy as sp

from hybridwalk.model import load_model
from hybridwalk.model.gains import ModeGains, load_gains
from hybridwalk.model.postures import nominal_postures
from hybridwalk.per_mode.regulation import (closed_loop, derive_closed_loops, equilibrium, equilibrium_residual,
                                            simulate_regulation)


@pytest.fixture(scope="module")
def pendulum():
    model = load_model("pendulum1")
    derivations, loops = derive_closed_loops(model)
    return model, derivations["ss"], loops["ss"]


@pytest.mark.parametrize("mode_name", ["rss", "lss", "ds"])
def test_equilibrium_residual_vanishes_at_the_nominal_postures(coman, coman_derivations, coman_functions, mode_name):
    """theta_d solves the static link equation S^T P (S q_d - theta_d) = tau_g(q_d) ((10)/(14)),
    with tau_g evaluated from the sympy expression; and the closed loop's residual is zero there."""
    d = coman_derivations[mode_name]
    mode = d.mode
    loop = closed_loop(mode, coman_functions[mode_name])
    g = load_gains(None, coman).mode(mode_name)
    tau_g = sp.lambdify([d.q], d.tau_g, "numpy")
    postures = nominal_postures(coman, mode_name)
    assert len(postures) >= 3
    for q in postures:
        x = equilibrium(loop, q)
        j, n = mode.n_joints, mode.n_drives
        theta = x[j:j + n]
        np.testing.assert_array_equal(x[:j], q)
        np.testing.assert_array_equal(x[j + n:], 0.0)
        tau = np.asarray(tau_g(q), dtype=float).ravel()
        np.testing.assert_allclose(mode.S.T @ (mode.P * (mode.S @ q - theta)), tau, atol=1e-9)
        r = equilibrium_residual(loop, g, q)
        assert r.residual < 1e-9
        np.testing.assert_array_equal(r.theta_d, theta)
        assert r.to_record() == {"q_d": q.tolist(), "theta_d": theta.tolist(), "residual": r.residual}


def test_stable_gains_converge(pendulum):
    """lambda_min(T) well above alpha = m g l_c = 4.905: every run ends at the equilibrium."""
    model, d, loop = pendulum
    g = ModeGains(np.array([20.0]), np.array([1.0]), np.array([0.5]))
    reg = simulate_regulation(loop, g, np.array([0.2]), runs=3, duration=6.0)
    assert reg.verdict == "numerical"
    assert reg.final_error.max() < reg.tolerance and reg.initial_error.min() > 10 * reg.tolerance


def test_destabilising_gains_are_reported_not_converged(pendulum):
    """K1 = 0.3: the motor spring cannot hold the upright pendulum (lambda_min(T) ~ 0.9 < 4.905),
    the runs fall away from q_d: verdict not_found, never "numerical"."""
    model, d, loop = pendulum
    g = ModeGains(np.array([0.3]), np.array([1.0]), np.array([0.5]))
    reg = simulate_regulation(loop, g, np.array([0.0]), runs=3, duration=6.0)
    assert reg.verdict == "not_found"
    assert reg.final_error.max() > 100 * reg.tolerance
    assert reg.to_record()["verdict"] == "not_found"


def test_regulation_record(pendulum):
    model, d, loop = pendulum
    g = ModeGains(np.array([20.0]), np.array([1.0]), np.array([0.5]))
    reg = simulate_regulation(loop, g, np.array([0.2]), runs=2, duration=3.0, samples=121)
    rec = reg.to_record()
    assert list(rec) == ["q_d", "runs", "duration", "tolerance", "verdict", "initial_error_max", "final_error_max",
                         "t", "error_norm"]
    assert rec["runs"] == 2 and rec["duration"] == 3.0 and rec["t"][0] == 0.0
    assert len(rec["t"]) == len(rec["error_norm"][0]) == 61          # every second of 121 samples
    assert rec["final_error_max"] == float(reg.final_error.max())
    assert json.loads(json.dumps(rec)) == rec


def test_prepared_runs_on_another_thread_give_the_same_numbers(pendulum):
    """regulation_runs builds here and integrates wherever the returned function is called (certify_modes
    runs it on a second thread beside the alpha bounds): the same record as simulate_regulation."""
    from concurrent.futures import ThreadPoolExecutor

    from hybridwalk.per_mode.regulation import regulation_runs

    model, d, loop = pendulum
    g = ModeGains(np.array([20.0]), np.array([1.0]), np.array([0.5]))
    direct = simulate_regulation(loop, g, np.array([0.2]), runs=3, duration=3.0, seed=4)
    with ThreadPoolExecutor(1) as pool:
        threaded = pool.submit(regulation_runs(loop, g, np.array([0.2]), runs=3, duration=3.0, seed=4)).result()
    assert threaded.to_record() == direct.to_record()
    np.testing.assert_array_equal(threaded.error_norm, direct.error_norm)
