"""``hybridwalk tune --switched``: the retuned gains keep the per-mode conditions (re-derived here
from T, R and the voltage budget), raise the certified LDI decay rate (re-checked by the
independent LMI check on the new gains), and leave the other modes alone."""

from __future__ import annotations

import numpy as np
import pytest

from hybridwalk.switched.lyapunov import mode_lyapunov
from hybridwalk.switched.systems import SwitchedSystem
from hybridwalk.bounds.alpha import alpha_bound
from hybridwalk.cli import main
from hybridwalk.model.gains import load_gains
from hybridwalk.per_mode.regulation import closed_loop
from hybridwalk.per_mode.theorems import dissipation_matrix, stiffness_matrix
from hybridwalk.switched.error_dynamics import error_dynamics
from hybridwalk.synthesis.switched import SwitchedTuningOptions, switched_gain_file_header, tune_switched
from hybridwalk.synthesis.tuning import TuningOptions, holding_voltage
from hybridwalk.model.postures import nominal_postures


@pytest.fixture(scope="module")
def retuned(coman, coman_derivations, coman_functions):
    base = load_gains(None, coman)
    loops = {m: closed_loop(coman_derivations[m].mode, coman_functions[m]) for m in coman.mode_names}
    alpha = alpha_bound(coman_derivations["ds"], "torus").upper
    gains, results = tune_switched(coman, coman_derivations, loops, base, {"ds": alpha},
                                   SwitchedTuningOptions(max_evaluations=10))
    return base, loops, alpha, gains, results


@pytest.mark.slow
def test_retuned_gains_keep_the_per_mode_conditions(coman, retuned):
    base, loops, alpha, gains, results = retuned
    o = TuningOptions()
    mode = coman.mode("ds")
    g = gains.mode("ds")
    assert np.linalg.eigvalsh(stiffness_matrix(mode, g.K1)).min() >= (1 + o.alpha_margin) * alpha
    R = dissipation_matrix(mode, g.K2, g.K3)
    assert np.linalg.eigvalsh((R + R.T) / 2).min() >= o.min_dissipation
    hold = holding_voltage(loops["ds"], nominal_postures(coman, "ds"))
    assert hold + g.K1[0] * o.design_error + (g.K2[0] + g.K3[0]) * o.design_rate <= o.voltage_limit
    for m in ("rss", "lss"):                       # single support untouched
        for a, b in zip(gains.mode(m).__dict__.values(), base.mode(m).__dict__.values()):
            np.testing.assert_array_equal(a, b)
    assert results["ds"].evaluations <= 10


def test_retuned_decay_rate_is_certified_and_no_worse(coman, coman_derivations, retuned):
    base, loops, alpha, gains, results = retuned
    r = results["ds"]
    assert r.decay_before is not None and r.decay_after >= r.decay_before
    e = error_dynamics(coman, coman_derivations["ds"], loops["ds"], gains)
    system = SwitchedSystem({"ds": (e.A_center,)}, {}, {"ds": (e.B, e.C)})
    cert = mode_lyapunov(system, "ds", exact=True)
    assert cert.certified and cert.exact is True and cert.decay_rate == pytest.approx(r.decay_after, rel=1e-9)
    # the claim at the vertices of the LDI, with the returned P (independent of the S-procedure)
    P = cert.P["ds"]
    for s in np.array(np.meshgrid(*[[-1.0, 1.0]] * e.B.shape[1])).reshape(e.B.shape[1], -1).T:
        V = e.A_center + e.B @ np.diag(s) @ e.C
        assert np.linalg.eigvalsh(V.T @ P + P @ V + 2 * cert.decay_rate * P).max() < 0


def test_tune_switched_refuses_a_model_without_transitions(tmp_path, capsys):
    code = main(["tune", "--switched", "--model", "pendulum1", "-o", str(tmp_path / "g.toml")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "no transitions" in err
    assert not (tmp_path / "g.toml").exists()
    assert main(["tune", "--max-evaluations", "3", "-o", str(tmp_path / "g.toml")]) == 2
    assert "--switched" in capsys.readouterr().err


@pytest.mark.slow
def test_compared_gains_are_judged_like_the_certified_ones(coman, coman_derivations, retuned):
    """switched.retune: the compared gains' mode-wise LDI decay rates are the certified ones of an
    independent search on their own error dynamics; the report's statement names the figure."""
    from hybridwalk.report.switched import retune_statement
    from hybridwalk.switched.certificate import gains_comparison
    from hybridwalk.walk.gait import GaitTiming, planned_gait

    base, loops, alpha, gains, results = retuned
    gait = GaitTiming(planned_gait(coman), None, "planned")
    retune = gains_comparison(coman, coman_derivations, loops, gains, gait, "test")
    out = retune.to_record()
    assert out["robust_dwell"] == {"segments": 0, "verdict": "not_run", "holds_over": []}
    assert retune.mode_wise["ds"].verdict == out["mode_wise"]["ds"]["verdict"] == "certified"
    assert out["mode_wise"]["ds"]["exact"] is True
    assert out["mode_wise"]["ds"]["decay_rate"] == pytest.approx(results["ds"].decay_after, rel=0.02)
    assert out["gains"]["ds"]["K1"] == list(gains.mode("ds").K1)
    sw = {"retune": out, "dwell_time": {"ds_given_single_support": {"ds": {}}}, "mode_wise": {"gravity_ldi": {}},
          "robust_dwell": {"segments": 0, "verdict": "not_run", "holds_over": []}}
    assert (f"DS LDI decay rate over the joint box {out['mode_wise']['ds']['decay_rate']:.4g} 1/s;"
            in retune_statement(sw))


def test_compare_gains_needs_the_switched_walk(tmp_path, capsys):
    for extra in ([], ["--switched", "--no-walk"]):
        code = main(["certify", "--out", str(tmp_path), "--compare-gains", "x.toml", *extra])
        err = capsys.readouterr().err
        assert code == 2 and err.count("\n") == 1 and "--compare-gains" in err
    assert not any(tmp_path.iterdir())


def test_switched_gain_file_header(coman, retuned):
    base, loops, alpha, gains, results = retuned
    lines = switched_gain_file_header(coman, "start.toml", SwitchedTuningOptions(max_evaluations=10), results).splitlines()
    assert lines[0].endswith("produced by `hybridwalk tune --switched` from start.toml;")
    assert lines[1] == "do not edit by hand: rerun the synthesis instead (hybridwalk/synthesis/switched.py)."
    assert lines[2].startswith("options: {'alpha_margin': 0.1, ") and lines[2].endswith(", max_evaluations 10")
    r = results["ds"]
    assert lines[3].startswith(f"ds: certified gravity-LDI decay rate over the joint box {r.decay_before:.6g} 1/s -> "
                               f"{r.decay_after:.6g} 1/s ({r.evaluations} evaluations); K1 {r.after.K1[0]:.6g}, ")
    assert lines[4].startswith("judged by their dwell times: ") and len(lines) == 5
