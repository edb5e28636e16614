"""hybridwalk robust: verdicts over a parameter box, robust gains, robust.json and the command."""

import json
from pathlib import Path

import numpy as np
import pytest

from hybridwalk.cli import main
from hybridwalk.model.chain import load_model
from hybridwalk.model.gains import Gains, ModeGains, gains_to_toml
from hybridwalk.model.parameter_box import apply_parameter_box, mode_box
from hybridwalk.per_mode.robust import T_CORNER
from hybridwalk.per_mode.theorems import dissipation_matrix, stiffness_matrix
from hybridwalk.synthesis.robust import robust_study, summary_text
from hybridwalk.synthesis.tuning import TuningOptions, synthesize
from hybridwalk.verdicts import VERDICTS

BOX = {"format": "hybridwalk-parameter-box", "format_version": 1, "model": "chain2", "interval": [
    {"field": "mass", "rel": 0.1, "basis": "test"}, {"field": "P", "rel": 0.1, "basis": "test"},
    {"field": "N", "lo": 0.1, "hi": 0.3, "basis": "test"}, {"field": "V", "rel": 0.05, "basis": "test"}]}


def _chain2():
    return apply_parameter_box(json.loads(json.dumps(BOX)), load_model("chain2"))


def _gains(K1, K2, K3):
    return Gains("chain2", {"ss": ModeGains(np.full(2, K1), np.full(2, K2), np.full(2, K3))}, {}, "test")


def test_robust_gains_meet_every_constraint_at_sampled_points():
    model = _chain2()
    options = TuningOptions(maxiter=15)
    s = synthesize(model, options, robust=True)
    t = s.modes["ss"]
    box = mode_box(model, "ss")
    g = s.gains.mode("ss")
    rng = np.random.default_rng(0)
    for _ in range(30):
        p = box.corner(**{f: str(rng.choice(["lo", "hi", "nominal"])) for f in ("P", "V", "N", "D")})
        assert np.linalg.eigvalsh(stiffness_matrix(p, g.K1)).min() >= (1 + options.alpha_margin) * t.alpha - 1e-6
        R = dissipation_matrix(p, g.K2, g.K3)
        assert np.linalg.eigvalsh((R + R.T) / 2).min() >= options.min_dissipation - 1e-9
    assert t.lambda_min_T == pytest.approx(np.linalg.eigvalsh(stiffness_matrix(box.corner(**T_CORNER), g.K1)).min())
    assert t.alpha >= s.alphas["ss"].upper and "robust margins over the parameter box" in s.gain_file()
    study = robust_study(model, s.gains)
    for b in study.given["ss"].boxes.values():
        assert b.theorem.verdict == "certified" and b.condition_a.verdict == "certified"


def test_study_record_and_verdicts():
    model = _chain2()
    weak = _gains(5.0, 1.0, 3.0)               # K1 too small for (a), K3 too large for (b) at N = 0.1
    study = robust_study(model, weak, parameter_box="test")
    rec = json.loads(json.dumps(study.to_record(), allow_nan=False))
    assert rec["format"] == "hybridwalk-robust" and rec["model_digest"] == load_model("chain2").digest
    ss = rec["given_gains"]["ss"]
    assert ss["condition_b"]["verdict"] == "refuted" and min(ss["condition_b"]["gamma_0"]) < 0
    for box in ("torus", "limits"):
        assert ss["boxes"][box]["condition_a"]["verdict"] == "refuted"
        assert ss["boxes"][box]["theorem"]["verdict"] == "not_found"
        for key in ("condition_a", "condition_a_prime", "theorem"):
            assert ss["boxes"][box][key]["verdict"] in VERDICTS
    assert "given_gains ss: (b) refuted" in summary_text(rec)


def test_command_writes_robust_json(tmp_path):
    box, gains = tmp_path / "box.toml", tmp_path / "gains.toml"
    box.write_text('format = "hybridwalk-parameter-box"\nformat_version = 1\nmodel = "chain2"\n'
                   '[[interval]]\nfield = "mass"\nrel = 0.1\nbasis = "test"\n')
    gains.write_text(gains_to_toml(_gains(60.0, 1.0, 0.5)))
    out = tmp_path / "out"
    assert main(["robust", "--model", "chain2", "--gains", str(gains), "--parameter-box", str(box),
                 "--out", str(out)]) == 0
    rec = json.loads((out / "chain2" / "robust.json").read_text())
    assert rec["parameter_box"] == str(box) and set(rec["summary"]["given_gains"]) == {"ss"}
    assert not (out / "chain2" / "gains-robust.toml").exists()


@pytest.mark.parametrize("extra, why", [
    ([], "gives no intervals: name a parameter-box file"),
    (["--parameter-box", "nope.toml"], "nope.toml: no such parameter-box file"),
    (["--parameter-box", "coman"], "is 'coman', but the model is 'chain2'"),
])
def test_command_errors_are_one_line(tmp_path, capsys, extra, why):
    gains = tmp_path / "gains.toml"
    gains.write_text(gains_to_toml(_gains(60.0, 1.0, 0.5)))
    code = main(["robust", "--model", "chain2", "--gains", str(gains), "--out", str(tmp_path / "o"), *extra])
    err = capsys.readouterr().err
    assert code == 2 and why in err and err.count("\n") == 1
    assert not Path(tmp_path / "o" / "chain2" / "robust.json").exists()
