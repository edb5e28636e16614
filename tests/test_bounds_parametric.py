"""alpha over joint box x parameter box (hybridwalk.bounds.parametric)."""

import tomllib
from importlib import resources

import numpy as np
import pytest

from hybridwalk.bounds.alpha import alpha_bound
from hybridwalk.bounds.enclosure import enclosure_for
from hybridwalk.bounds.parametric import (BoxChainHessian, alpha_over_box, moment_boxes, parameter_samples,
                                          sampled_alpha)
from hybridwalk.derivation.symbolic import derive
from hybridwalk.model.chain import load_model, model_from_dict
from hybridwalk.model.parameter_box import apply_parameter_box, mode_box

TOL = 1e-3


def _chain2_dict():
    return tomllib.loads(resources.files("hybridwalk").joinpath("data", "models", "chain2.toml").read_text())


def _chain2_box():
    box = {"format": "hybridwalk-parameter-box", "format_version": 1, "model": "chain2", "interval": [
        {"field": "mass", "rel": 0.2, "basis": "test"},
        {"field": "com_along", "lo": 0.4, "hi": 0.7, "basis": "test"},
        {"field": "com_across", "lo": -0.05, "hi": 0.1, "basis": "test"},
        {"field": "length", "names": ["lower"], "lo": 0.9, "hi": 1.1, "basis": "test"}]}
    return apply_parameter_box(box, load_model("chain2"))


def _model_at(point):
    """chain2 as a model file with the links' values of one point of the box."""
    data = _chain2_dict()
    for raw, link in zip(data["modes"]["ss"]["links"], point.links):
        raw.update({f: getattr(link, f) for f in ("mass", "com_along", "com_across", "length")})
    return model_from_dict(data)


@pytest.mark.parametrize("joints", ["torus", "limits"])
def test_box_alpha_contains_every_sampled_alpha(joints):
    model = _chain2_box()
    box = mode_box(model, "ss")
    r = alpha_over_box(derive(model, "ss"), box, joints, samples=4)
    assert r.bound.status == "converged" and r.bound.gap <= TOL
    assert r.sampled_lower <= r.upper
    points = parameter_samples(box, 30, seed=7)
    for point in points:                     # each point's own certified alpha, from its own model file
        own = alpha_bound(derive(_model_at(point), "ss"), joints)
        assert own.lower <= r.upper, (own.lower, r.upper)
        assert own.upper <= r.upper * (1 + TOL)
    widest = max(alpha_bound(derive(_model_at(p), "ss"), joints).upper for p in points)
    assert widest < r.upper * (1 + TOL) and r.upper < 1.6 * widest        # not vacuous either


def test_point_samples_agree_with_their_models():
    box = mode_box(_chain2_box(), "ss")
    d = derive(_chain2_box(), "ss")
    for point in parameter_samples(box, 3, seed=1):
        v, q = sampled_alpha(d, point, "limits", samples=256, starts=2)
        own = alpha_bound(derive(_model_at(point), "ss"), "limits")
        assert own.lower * (1 - 1e-6) <= v <= own.upper


@pytest.mark.parametrize("model, mode, joints", [("chain2", "ss", "torus"), ("chain2", "ss", "limits"),
                                                 ("coman", "rss", "limits"), ("coman", "ds", "torus")])
def test_degenerate_box_is_the_nominal_alpha(model, mode, joints):
    m = load_model(model)
    d = derive(m, mode)
    nominal = alpha_bound(d, joints)
    r = alpha_over_box(d, mode_box(m, mode), joints, samples=0)
    assert r.bound.status == "converged"
    assert abs(r.upper - nominal.upper) <= TOL * nominal.upper
    assert r.sampled_lower == pytest.approx(nominal.lower, rel=TOL) and r.sampled_lower <= nominal.upper


def test_moment_and_polar_boxes_enclose_every_point():
    model = _chain2_box()
    box = mode_box(model, "ss")
    d = derive(model, "ss")
    A, B = moment_boxes(box)
    enc = BoxChainHessian(d, box)
    for point in parameter_samples(box, 50, seed=3):
        pd = derive(_model_at(point), "ss")
        a, b = pd.moments[:, 0], pd.moments[:, 1]
        assert np.all((A.lo <= a) & (a <= A.hi) & (B.lo <= b) & (b <= B.hi))
        R, beta = 9.81 * np.hypot(a, b), np.arctan2(b, a)
        assert np.all((enc.R.lo <= R) & (R <= enc.R.hi))
        assert np.all((enc.offset.lo <= enc.axis + beta) & (enc.axis + beta <= enc.offset.hi))
        q = np.random.default_rng(0).uniform(-3, 3, size=(20, 2))
        H = enclosure_for(pd).hessians(q)
        top = enc.hessians(q)                   # the Loewner-largest of the relaxation
        assert np.all(np.linalg.eigvalsh(top - H).min(axis=-1) >= -1e-9)
