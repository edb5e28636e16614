"""The certified Hessian bound alpha (docs/design.md §5): the identity it rests on, soundness of every box
bound, known answers on the small models, soundness and tightness on COMAN, the general sympy
path against the structured one, condition (a') and the ``bound`` command."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.optimize import minimize

from hybridwalk.bounds.alpha import alpha_bound, box_bounds, certify_min_eigenvalue, hessian_norm
from hybridwalk.cli import main
from hybridwalk.errors import OptionError
from hybridwalk.model import load_model, planar_chain
from hybridwalk.derivation.symbolic import derive

from conftest import COMAN_MODES, sympy_hessian as _sympy_hessian, sympy_hessians as _sympy_hessians

BOXES = ("limits", "torus")
G = 9.81




def _norm(H):
    return float(np.abs(np.linalg.eigvalsh(H)).max())


@pytest.fixture(scope="module")
def small():
    return {name: derive(load_model(name), "ss") for name in ("pendulum1", "chain2")}


@pytest.fixture(scope="module")
def coman_alpha(coman_derivations):
    cache = {}

    def get(mode, box):
        if (mode, box) not in cache:
            cache[mode, box] = alpha_bound(coman_derivations[mode], box)
        return cache[mode, box]
    return get


# --------------------------------------------------------------------------- known answers


@pytest.mark.parametrize("box", BOXES)
def test_pendulum_alpha_is_m_g_lc(small, box):
    r = alpha_bound(small["pendulum1"], box)
    exact = 1.0 * G * 0.5                               # = 4.905, attained at q = 0 (in both boxes)
    assert r.status == "converged" and r.lower <= exact <= r.upper
    assert r.lower == pytest.approx(exact, rel=1e-14) and r.upper <= exact * (1 + 1e-10)
    assert r.witness == pytest.approx([0.0], abs=1e-6)


@pytest.mark.parametrize("box", BOXES)
def test_chain2_alpha_closed_form(small, box):
    A1, A2 = 3.0, 1.0                                   # see hybridwalk/data/models/chain2.toml
    exact = G * (A1 + 2 * A2 + np.sqrt(A1 ** 2 + 4 * A2 ** 2)) / 2
    r = alpha_bound(small["chain2"], box)
    assert r.status == "converged" and r.lower <= exact <= r.upper and r.upper / r.lower <= 1 + 1e-3


@pytest.mark.slow
def test_chain2_on_a_box_without_the_upright_pose(small):
    """A box that excludes q = 0: the answer is checked against a dense grid."""
    d = small["chain2"]
    box = np.array([[0.4, 1.2], [-2.0, -1.0]])
    r = alpha_bound(d, box)
    g1, g2 = np.meshgrid(np.linspace(0.4, 1.2, 401), np.linspace(-2.0, -1.0, 401))
    grid = hessian_norm(d, np.column_stack([g1.ravel(), g2.ravel()]))
    assert r.status == "converged" and grid.max() <= r.upper and r.lower >= grid.max() * (1 - 1e-9)
    assert r.boxes_processed > 1


# ------------------------------------------------------------------------------------ COMAN


@pytest.mark.slow
@pytest.mark.parametrize("box", BOXES)
@pytest.mark.parametrize("mode", COMAN_MODES)
def test_coman_upper_bound_is_sound(coman_derivations, coman_alpha, mode, box):
    """upper >= the maximum over 10^5 fresh samples and over local ascents from the best of them
    (sympy Jacobian, derivative-free Powell: nothing shared with hybridwalk's search)."""
    d = coman_derivations[mode]
    r = coman_alpha(mode, box)
    _, b = box_bounds(d, box)
    rng = np.random.default_rng(20240601)
    Q = rng.uniform(b[:, 0], b[:, 1], size=(100_000, d.n))
    Hs = _sympy_hessians(d)(Q)
    values = np.abs(np.linalg.eigvalsh(Hs)).max(axis=1)
    assert values.max() <= r.upper
    H = _sympy_hessian(d)
    for q0 in Q[np.argsort(values)[-3:]]:
        res = minimize(lambda q: -_norm(H(q)), q0, method="Powell", bounds=list(map(tuple, b)),
                       options={"xtol": 1e-9, "ftol": 1e-13, "maxfev": 3000})
        assert -res.fun <= r.upper
        assert -res.fun <= r.lower * (1 + 1e-9)          # the search found the best point too


@pytest.mark.slow
@pytest.mark.parametrize("box", BOXES)
@pytest.mark.parametrize("mode", COMAN_MODES)
def test_coman_bound_is_tight_and_attained(coman_derivations, coman_alpha, mode, box):
    d = coman_derivations[mode]
    r = coman_alpha(mode, box)
    assert r.status == "converged" and r.upper / r.lower <= 1.001 and r.gap == pytest.approx(r.upper / r.lower - 1)
    assert r.lower == pytest.approx(_norm(_sympy_hessian(d)(r.witness)), rel=1e-12)
    assert np.all(r.box_bounds[:, 0] <= r.witness) and np.all(r.witness <= r.box_bounds[:, 1])
    assert r.method == "interval-bnb/structured" and r.boxes_processed >= 1 and r.seconds > 0


@pytest.mark.parametrize("box", BOXES)
def test_lss_and_rss_give_the_same_alpha(coman_alpha, box):
    lss, rss = coman_alpha("lss", box), coman_alpha("rss", box)
    assert (lss.lower, lss.upper) == (rss.lower, rss.upper)
    np.testing.assert_array_equal(lss.witness, rss.witness)


def test_torus_alpha_is_the_all_vertex_eigenvalue(coman_derivations, coman_alpha):
    """On the torus the w_m range independently over [-R_m, R_m]: alpha = lambda_max(H(R))."""
    for mode in COMAN_MODES:
        d = coman_derivations[mode]
        R = G * np.hypot(*d.moments.T)
        V = np.triu(np.ones((d.n, d.n)))
        exact = np.linalg.eigvalsh(V @ np.diag(R) @ V.T)[-1]
        r = coman_alpha(mode, "torus")
        assert r.lower == pytest.approx(exact, rel=1e-12) and exact <= r.upper * (1 + 1e-14)


def test_budget_exhausted_is_still_an_upper_bound(coman_derivations, coman_alpha):
    r = alpha_bound(coman_derivations["rss"], "limits", max_boxes=50)
    assert r.status == "budget_exhausted" and "budget exhausted" in r.message
    assert r.upper >= coman_alpha("rss", "limits").lower and r.gap > 1e-3


def test_alpha_is_deterministic(coman_derivations):
    a = alpha_bound(coman_derivations["ds"], "limits", seed=3)
    b = alpha_bound(coman_derivations["ds"], "limits", seed=3)
    assert (a.lower, a.upper, a.boxes_processed) == (b.lower, b.upper, b.boxes_processed)
    np.testing.assert_array_equal(a.witness, b.witness)


# ----------------------------------------------------------------------- the general path


@pytest.mark.parametrize("name, box, tol", [("pendulum1", "torus", 1e-3), ("chain2", "limits", 1e-3),
                                            ("chain2", "torus", 1e-3), ("coman-ds", "limits", 1e-2)])
@pytest.mark.slow
def test_general_path_agrees_with_structured(small, coman_derivations, name, box, tol):
    d = coman_derivations["ds"] if name == "coman-ds" else small[name]
    g = alpha_bound(d, box, tol=tol, method="general", max_seconds=60)
    s = alpha_bound(d, box, tol=tol, method="structured")
    assert g.method == "interval-bnb/general" and g.status == "converged" and g.gap <= tol
    assert g.lower <= s.upper and s.lower <= g.upper


@pytest.mark.slow
def test_larger_generated_chain(rng):
    d = derive(planar_chain(4), "ss")
    r = alpha_bound(d, "limits")
    Q = rng.uniform(-1, 1, size=(20_000, 4))
    assert r.status == "converged" and hessian_norm(d, Q).max() <= r.upper


# ------------------------------------------------------------------------ condition (a')


def _T_D(d, K1=60.0):
    S, P, V = d.mode.S, np.diag(d.mode.P), np.diag(d.mode.V)
    return np.block([[S.T @ P @ S, -S.T @ P], [-P @ S, V * K1 + P]])


def _lambda_min_samples(d, T, Q):
    A = np.broadcast_to(T, (len(Q),) + T.shape).copy()
    A[:, :d.n, :d.n] -= _sympy_hessians(d)(Q)
    return np.linalg.eigvalsh(A)[:, 0]


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["ds", "rss"])
def test_certify_min_eigenvalue_on_coman(coman_derivations, rng, mode):
    """Condition (a'): T - blkdiag(d tau_g/dq, 0) > 0 on the joint box, T = T_D or T_S (S = I)."""
    d = coman_derivations[mode]
    T = _T_D(d)
    r = certify_min_eigenvalue(d, T, c=0.0, box="limits")
    assert (r.verdict, r.status) == ("certified", "converged") and r.lower >= 0.0 and r.margin == r.lower
    lam = _lambda_min_samples(d, T, rng.uniform(d.mode.limits[:, 0], d.mode.limits[:, 1], size=(50_000, d.n)))
    assert r.lower <= lam.min() and r.upper <= lam.min() + 1e-9 and r.upper - r.lower <= 1e-2 * abs(r.upper)
    assert r.upper == pytest.approx(_lambda_min_samples(d, T, r.witness[None])[0], rel=1e-12)
    refuted = certify_min_eigenvalue(d, T, c=r.upper + 1.0, box="limits")
    assert (refuted.verdict, refuted.status) == ("refuted", "converged") and refuted.margin < 0


@pytest.mark.slow
def test_certify_min_eigenvalue_budget(coman_derivations):
    d = coman_derivations["rss"]
    r = certify_min_eigenvalue(d, _T_D(d), c=0.0, box="limits", tol=1e-6, max_boxes=100)
    assert (r.verdict, r.status) == ("budget_exhausted", "budget_exhausted") and r.lower <= r.upper
    assert "budget exhausted" in r.message


def test_certify_min_eigenvalue_checks_T(small):
    with pytest.raises(OptionError, match="symmetric"):
        certify_min_eigenvalue(small["chain2"], np.array([[1.0, 2.0], [0.0, 1.0]]))
    with pytest.raises(OptionError, match="N >= 2"):
        certify_min_eigenvalue(small["chain2"], np.eye(1))


def test_options_are_validated(small):
    d = small["chain2"]
    with pytest.raises(OptionError, match="box must be"):
        alpha_bound(d, "cube")
    with pytest.raises(OptionError, match=r"\(2, 2\) array"):
        alpha_bound(d, np.zeros((3, 2)))
    with pytest.raises(OptionError, match="tol"):
        alpha_bound(d, tol=0.0)
    with pytest.raises(OptionError, match="max_boxes"):
        alpha_bound(d, max_boxes=0)
    with pytest.raises(OptionError, match="method must be"):
        alpha_bound(d, method="magic")


def test_to_dict_keys_keep_their_order(small):
    """The JSON of `bound --json` and of the certificate: keys in the documented order."""
    d = small["pendulum1"]
    a = alpha_bound(d, "torus").to_dict()
    assert list(a) == ["model", "mode", "box", "box_bounds", "lower", "upper", "witness", "method", "tol", "gap",
                       "status", "message", "boxes_processed", "seconds"]
    e = certify_min_eigenvalue(d, np.diag([50.0, 50.0]), box="torus").to_dict()
    assert list(e) == ["model", "mode", "box", "box_bounds", "c", "lower", "upper", "margin", "witness", "method",
                       "tol", "verdict", "status", "message", "boxes_processed", "seconds"]
    assert e["margin"] == e["lower"] - e["c"] and json.dumps([a, e])


def test_to_record_is_the_certificate_record(small):
    """The certificate.json records: documented keys in order, plain data, no wall time, and the
    values of the result (the same as to_dict's)."""
    d = small["pendulum1"]
    r = alpha_bound(d, "torus")
    a = r.to_record()
    assert list(a) == ["lower", "upper", "witness", "method", "tol", "gap", "status", "message", "boxes_processed",
                       "box_bounds"]
    assert all(a[k] == v for k, v in r.to_dict().items() if k in a) and a["witness"] == r.witness.tolist()
    e = certify_min_eigenvalue(d, np.diag([50.0, 50.0]), box="torus").to_record()
    assert list(e) == ["c", "lower", "upper", "margin", "witness", "method", "verdict", "status", "message",
                       "boxes_processed"]
    assert (e["verdict"], e["status"]) == ("certified", "converged")
    assert json.loads(json.dumps([a, e])) == [a, e]


# ---------------------------------------------------------------------------- the command


def test_bound_command_json(capsys):
    assert main(["bound", "--model", "chain2", "--box", "torus", "--json"]) == 0
    (row,) = json.loads(capsys.readouterr().out)
    assert row["mode"] == "ss" and row["status"] == "converged" and row["lower"] <= row["upper"]
    assert row["method"] == "interval-bnb/structured" and len(row["witness"]) == 2


def test_bound_command_table(capsys):
    assert main(["bound", "--model", "pendulum1", "--mode", "ss"]) == 0
    out = capsys.readouterr().out
    assert "4.905000" in out and "converged" in out and "witness" in out


@pytest.mark.slow
def test_bound_command_errors(capsys):
    assert main(["bound", "--model", "pendulum1", "--mode", "ds"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "no mode 'ds'" in err
    with pytest.raises(SystemExit) as usage:                      # an option out of range: a usage error
        main(["bound", "--model", "pendulum1", "--tol", "-1"])
    assert usage.value.code == 2 and "--tol" in capsys.readouterr().err
    assert main(["bound", "--model", "coman", "--mode", "rss", "--max-boxes", "3"]) == 1
    assert "budget_exhausted" in capsys.readouterr().out
