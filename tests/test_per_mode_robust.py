"""Theorems 1/2 over a parameter box (hybridwalk.per_mode.robust): corners, verdicts, records."""

import json
import tomllib
from importlib import resources

import numpy as np
import pytest

from hybridwalk.bounds.alpha import alpha_bound
from hybridwalk.derivation.symbolic import derive
from hybridwalk.model.chain import model_from_dict
from hybridwalk.model.gains import ModeGains
from hybridwalk.model.parameter_box import apply_parameter_box, mode_box
from hybridwalk.per_mode.robust import (GAMMA_CORNER, T_CORNER, certify_mode_over_box, robust_condition_b)
from hybridwalk.per_mode.theorems import gamma_exact, stiffness_matrix
from hybridwalk.verdicts import VERDICTS


def _pendulum_box(**ranges):
    data = tomllib.loads(resources.files("hybridwalk").joinpath("data", "models", "pendulum1.toml").read_text())
    model = model_from_dict(data)
    entries = [{"field": f, "lo": lo, "hi": hi, "basis": "test"} for f, (lo, hi) in ranges.items()]
    return apply_parameter_box({"format": "hybridwalk-parameter-box", "format_version": 1, "model": "pendulum1",
                                "interval": entries}, model)


def _points(box, n=40, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield box.corner(**{f: str(rng.choice(["lo", "hi", "nominal"])) for f in ("P", "V", "D", "N", "mass")})


def test_corners_are_the_worst_points():
    model = _pendulum_box(P=(300.0, 500.0), V=(5.0, 7.0), D=(20.0, 30.0), N=(0.1, 0.3), mass=(0.8, 1.2))
    box = mode_box(model, "ss")
    K1, K2, K3 = np.array([10.0]), np.array([1.0]), np.array([0.5])
    lam_lo = np.linalg.eigvalsh(stiffness_matrix(box.corner(**T_CORNER), K1)).min()
    g_lo = gamma_exact(box.corner(**GAMMA_CORNER), K2, K3).min()
    for p in _points(box):
        assert np.linalg.eigvalsh(stiffness_matrix(p, K1)).min() >= lam_lo - 1e-12
        assert gamma_exact(p, K2, K3).min() >= g_lo - 1e-15


@pytest.mark.parametrize("N_lo, verdict", [(0.15, "certified"), (0.05, "refuted")])
def test_condition_b_flips_at_the_low_damping(N_lo, verdict):
    # gamma_0 = N - (V K3)^2 / (4 (D + V K2)); with K2 = 0 and this K3 it is N - 0.1 (no D, V interval)
    box = mode_box(_pendulum_box(N=(N_lo, 0.3)), "ss")
    D, V = box.nominal.drives[0].D, box.nominal.drives[0].V
    K3 = np.array([2 * np.sqrt(0.1 * D) / V])                # gamma_0 = N - 0.1 exactly at the nominal D, V
    b = robust_condition_b(box, np.array([0.0]), K3)
    assert b.verdict == verdict
    assert b.gamma_0[0] == pytest.approx(N_lo - 0.1, abs=1e-12)


def test_pendulum_over_box_agrees_with_its_points():
    model = _pendulum_box(P=(350.0, 450.0), mass=(0.9, 1.5), com_along=(0.4, 0.6))
    box = mode_box(model, "ss")
    d = derive(model, "ss")
    gains = ModeGains(np.array([2.0]), np.array([1.0]), np.array([0.0]))
    r = certify_mode_over_box(d, box, gains)
    rec = json.loads(json.dumps(r.to_record()))
    torus = r.boxes["torus"]
    assert torus.alpha.upper == pytest.approx(9.81 * 1.5 * 0.6, rel=1e-3)        # m g l_c at the top corner
    assert torus.alpha.sampled_lower <= 9.81 * 1.5 * 0.6 <= torus.alpha.upper
    T_lo = stiffness_matrix(box.corner(**T_CORNER), gains.K1)
    lam = np.linalg.eigvalsh(T_lo).min()
    assert torus.condition_a.verdict == ("certified" if lam > torus.alpha.upper else "refuted")
    assert r.condition_b.verdict == "certified"
    for b in rec["boxes"].values():
        for key in ("condition_a", "condition_a_prime", "theorem"):
            assert b[key]["verdict"] in VERDICTS
    # (a') exactly: T_lo - diag(m g l_c cos q, 0) on the torus is worst at m g l_c = 8.829
    exact = np.linalg.eigvalsh(T_lo - np.diag([9.81 * 1.5 * 0.6, 0.0])).min()
    ap = torus.condition_a_prime
    assert ap.verdict == ("certified" if exact > 0 else "refuted")
    assert ap.lower <= exact + 1e-9


def test_degenerate_box_matches_the_nominal_certificate():
    model = _pendulum_box()
    d = derive(model, "ss")
    gains = ModeGains(np.array([2.0]), np.array([1.0]), np.array([0.0]))
    r = certify_mode_over_box(d, mode_box(model, "ss"), gains)
    nominal = alpha_bound(d, "limits")
    assert abs(r.boxes["limits"].alpha.upper - nominal.upper) <= 1e-3 * nominal.upper
