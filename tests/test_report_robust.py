"""hybridwalk.report.robust: robust.json re-checked against the model and its box, then rendered."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from hybridwalk.model.chain import load_model
from hybridwalk.model.gains import Gains, ModeGains
from hybridwalk.model.parameter_box import load_parameter_box
from hybridwalk.report.certdata import CertificateError, VerdictMismatch
from hybridwalk.report.markup import markdown
from hybridwalk.report.robust import recheck_robust, robust_blocks
from hybridwalk.synthesis.robust import robust_study

BOX = ('format = "hybridwalk-parameter-box"\nformat_version = 1\nmodel = "chain2"\ndescription = "t"\n'
       '[[interval]]\nfield = "mass"\nrel = 0.1\nbasis = "t"\n[[interval]]\nfield = "P"\nrel = 0.1\nbasis = "t"\n'
       '[[interval]]\nfield = "N"\nlo = 0.1\nhi = 0.3\nbasis = "t"\n')


@pytest.fixture(scope="module")
def record(tmp_path_factory):
    path = tmp_path_factory.mktemp("box") / "box.toml"
    path.write_text(BOX)
    model = load_model("chain2")
    gains = Gains("chain2", {"ss": ModeGains(np.full(2, 40.0), np.full(2, 1.0), np.full(2, 0.2))}, {}, "test")
    study = robust_study(load_parameter_box(path, model), gains, parameter_box=str(path), tune=True)
    return model, json.loads(json.dumps(study.to_record()))


def test_a_record_hybridwalk_robust_wrote_passes(record):
    model, rec = record
    assert recheck_robust(rec, model) == 4          # two gain sets x two joint boxes
    text = markdown(robust_blocks(rec))
    assert "## Over the parameter box" in text and "the robust gains" in text
    assert text.count("| ss |") == 4


@pytest.mark.parametrize("path, value, where", [
    (("model_digest",), "0" * 64, "model_digest"),
    (("given_gains", "ss", "condition_b", "gamma_0", 0), 1.0, "gamma_0"),
    (("given_gains", "ss", "condition_b", "verdict"), "flip", "condition_b.verdict"),
    (("given_gains", "ss", "boxes", "limits", "condition_a", "lambda_min_T"), 1e6, "lambda_min_T"),
    (("given_gains", "ss", "boxes", "torus", "condition_a", "verdict"), "flip", "condition_a.verdict"),
    (("given_gains", "ss", "boxes", "torus", "theorem", "verdict"), "flip", "theorem.verdict"),
    (("given_gains", "ss", "parameters", "drives", "j1_motor", "P", 0), 1.0, "parameters"),
    (("given_gains", "ss", "gains", "K1"), [1e3, 1e3], "lambda_min_T"),
    (("robust_synthesis", "modes", "ss", "gains", "K3", 1), 50.0, "gamma_0"),
])
def test_a_tampered_record_is_refused_at_the_entry(record, path, value, where):
    model, rec = record
    bad = copy.deepcopy(rec)
    node = bad
    for k in path[:-1]:
        node = node[k]
    old = node[path[-1]]
    if value == "flip":
        value = {"certified": "refuted", "refuted": "certified", "not_found": "certified"}[old]
    node[path[-1]] = value
    with pytest.raises(VerdictMismatch, match=where.replace(".", r"\.")):
        recheck_robust(bad, model)


def test_the_given_gains_must_be_the_certificates(record):
    model, rec = record
    other = {"ss": {k: [v[0] * 1.5, v[1]] for k, v in rec["given_gains"]["ss"]["gains"].items()}}
    with pytest.raises(VerdictMismatch, match="given_gains.ss.gains"):
        recheck_robust(rec, model, certified_gains=other)
    assert recheck_robust(rec, model, certified_gains={"ss": rec["given_gains"]["ss"]["gains"]}) == 4


def test_a_record_of_another_shape_is_one_clear_error(record):
    model, rec = record
    bad = copy.deepcopy(rec)
    del bad["given_gains"]["ss"]["condition_b"]
    with pytest.raises(CertificateError, match="not a record `hybridwalk robust` wrote"):
        recheck_robust(bad, model)
