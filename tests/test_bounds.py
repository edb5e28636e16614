"""The certified Hessian bound alpha (DESIGN §5): the identity it rests on, soundness of every box
bound, known answers on the small models, soundness and tightness on COMAN, the general sympy
path against the structured one, condition (a') and the ``bound`` command."""

from __future__ import annotations

import json

import numpy as np
import pytest
import sympy as sp
from scipy.optimize import minimize

from hybridwalk.bounds import alpha_bound, box_bounds, certify_min_eigenvalue, hessian_norm
from hybridwalk.cli import main
from hybridwalk.enclosure import ChainHessian, TreeHessian, enclosure_for
from hybridwalk.errors import OptionError
from hybridwalk.model import load_model, planar_chain
from hybridwalk.symbolic import derive

from conftest import COMAN_MODES

BOXES = ("limits", "torus")
G = 9.81


def _sympy_hessian(d):
    """d tau_g/dq from the symbolic Jacobian, independently of hybridwalk's enclosures."""
    f = sp.lambdify([d.q], d.dtau_g_dq, "numpy")
    return lambda q: np.asarray(f(np.asarray(q, dtype=float)), dtype=float)


def _sympy_hessians(d):
    """Vectorised: (B, n) -> (B, n, n), from the symbolic Jacobian (every entry depends on q)."""
    f = sp.lambdify([d.q], d.dtau_g_dq, "numpy")
    return lambda Q: np.moveaxis(np.asarray(f(np.asarray(Q, dtype=float).T), dtype=float), -1, 0)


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


# ------------------------------------------------------------------ the identity and the bounds


@pytest.mark.parametrize("mode", COMAN_MODES)
def test_hessian_is_sum_of_rank_one_terms(coman_derivations, rng, mode):
    """d tau_g/dq = sum_m w_m v_m v_m^T, w_m = g (A_m cos phi_m - B_m sin phi_m), against sympy."""
    d = coman_derivations[mode]
    H = _sympy_hessian(d)
    A, B = d.moments.T
    axis = np.array([float(sp.N(d.angles[m].as_independent(*d.q, as_Add=True)[0])) for m in range(d.n)])
    for q in rng.uniform(-np.pi, np.pi, size=(20, d.n)):
        phi = axis + np.cumsum(q)
        w = G * (A * np.cos(phi) - B * np.sin(phi))
        V = np.triu(np.ones((d.n, d.n)))                 # column m is v_m (ones on joints 0..m)
        expected = H(q)
        np.testing.assert_allclose(V @ np.diag(w) @ V.T, expected, atol=1e-12 * np.abs(expected).max())
        np.testing.assert_allclose(ChainHessian(d).hessians(q[None])[0], expected, atol=1e-12 * np.abs(expected).max())


@pytest.mark.parametrize("name", ["pendulum1", "chain2"])
def test_structured_and_tree_enclosures_agree_in_floats(small, rng, name):
    d = small[name]
    q = rng.uniform(-4, 4, size=(50, d.n))
    np.testing.assert_allclose(ChainHessian(d).hessians(q), TreeHessian(d).hessians(q), atol=1e-12)
    np.testing.assert_allclose(ChainHessian(d).hessians(q)[:, :, :], np.array([_sympy_hessian(d)(x) for x in q]), atol=1e-12)


def test_structured_constants_enclose_the_model_numbers(coman_derivations):
    d = coman_derivations["rss"]
    h = ChainHessian(d)
    R = G * np.hypot(*d.moments.T)
    beta = np.arctan2(d.moments[:, 1], d.moments[:, 0])
    assert np.all(h.R.lo <= R * (1 + 1e-15)) and np.all(R * (1 - 1e-15) <= h.R.hi)
    axis = np.array([0, 0, 0, np.pi, np.pi, np.pi])
    assert np.all(h.offset.lo <= axis + beta + 1e-15) and np.all(axis + beta - 1e-15 <= h.offset.hi)
    assert np.all(h.offset.hi - h.offset.lo < 1e-14)


def test_loewner_monotonicity_gives_the_vertex_maximum(rng):
    """H(w) = sum w_m v_m v_m^T is monotone in w, so over a w-box lambda_max is largest at w_hi and
    lambda_min smallest at w_lo: the exact sup of ||H|| over the box is at one of two vertices."""
    for n in (2, 4, 7):
        V = np.triu(np.ones((n, n)))
        H = lambda w: V @ np.diag(w) @ V.T                 # noqa: E731
        for _ in range(20):
            c, r = rng.normal(size=n) * 10, np.abs(rng.normal(size=n))
            lo, hi = c - r, c + r
            top, bottom = np.linalg.eigvalsh(H(hi))[-1], np.linalg.eigvalsh(H(lo))[0]
            W = rng.uniform(lo, hi, size=(500, n))
            lam = np.linalg.eigvalsh(np.einsum("ij,bj,kj->bik", V, W, V))
            assert lam[:, -1].max() <= top + 1e-9 and lam[:, 0].min() >= bottom - 1e-9
            corners = lo + (hi - lo) * rng.integers(0, 2, size=(200, n))
            lam = np.linalg.eigvalsh(np.einsum("ij,bj,kj->bik", V, corners, V))
            assert lam[:, -1].max() <= top + 1e-9


@pytest.mark.parametrize("method", ["structured", "general"])
@pytest.mark.parametrize("mode", COMAN_MODES)
def test_every_box_bound_is_sound(coman_derivations, rng, mode, method):
    d = coman_derivations[mode]
    enc = enclosure_for(d, method)
    Hv = _sympy_hessians(d)
    T = np.diag(np.full(d.n + 2, 300.0))
    T[:d.n, d.n:] = 5.0
    T[d.n:, :d.n] = 5.0
    for width in (2 * np.pi, 0.5, 0.01):
        lo = rng.uniform(-np.pi, np.pi, size=(8, d.n))
        hi = lo + width * rng.uniform(0.2, 1.0, size=(8, d.n))
        ub, _ = enc.norm_upper(lo, hi)
        lb, _ = enc.eig_lower(T, lo, hi)
        M = enc.interval_hessians(lo, hi)
        for b in range(8):
            Hs = Hv(rng.uniform(lo[b], hi[b], size=(300, d.n)))
            assert np.abs(np.linalg.eigvalsh(Hs)).max() <= ub[b]
            A = np.broadcast_to(T, (300,) + T.shape).copy()
            A[:, :d.n, :d.n] -= Hs
            assert np.linalg.eigvalsh(A)[:, 0].min() >= lb[b]
            assert np.all(M.lo[b] <= Hs + 1e-12) and np.all(Hs - 1e-12 <= M.hi[b])


@pytest.mark.parametrize("mode", COMAN_MODES)
def test_threshold_tests_are_sound_and_bite(coman_derivations, rng, mode):
    """norm_below / eig_above (box form, then the mean-value form) certify only true statements:
    on small boxes, at a level just above the sampled maximum, whatever they certify holds for a
    denser sample with the box corners; and they do certify a good share of such boxes."""
    d = coman_derivations[mode]
    enc = ChainHessian(d)
    Hv = _sympy_hessians(d)
    T = np.diag(np.full(d.n, 150.0))
    lim = d.mode.limits
    certified = centered = 0
    for width in (0.2, 0.05, 0.01):
        lo = rng.uniform(lim[:, 0], lim[:, 1] - width, size=(40, d.n))
        hi = lo + width
        Qs = [rng.uniform(lo[b], hi[b], size=(200, d.n)) for b in range(40)]
        vals = np.array([hessian_norm(d, Q).max() for Q in Qs])
        lam = np.array([np.linalg.eigvalsh(T - enc.hessians(Q))[:, 0].min() for Q in Qs])
        c_norm, c_eig = vals * (1 + 2e-3), lam - 2e-3 * np.abs(lam)
        ok_norm = enc.norm_below(lo, hi, c_norm)
        ok_eig = enc.eig_above(T, lo, hi, c_eig)
        box_only = np.array([bool(x) for x in _box_test(enc, lo, hi, c_norm)])
        certified += ok_norm.sum() + ok_eig.sum()
        centered += (ok_norm & ~box_only).sum()
        for b in range(40):
            corners = lo[b] + width * rng.integers(0, 2, size=(64, d.n))
            Hs = Hv(np.vstack([corners, rng.uniform(lo[b], hi[b], size=(2000, d.n))]))
            if ok_norm[b]:
                assert np.abs(np.linalg.eigvalsh(Hs)).max() <= c_norm[b]
            if ok_eig[b]:
                assert np.linalg.eigvalsh(T - Hs)[:, 0].min() >= c_eig[b]
    assert certified >= 60 and centered >= 5


def _box_test(enc, lo, hi, c):
    """The box form alone (no mean-value form), to count what the latter adds."""
    from hybridwalk.interval import lambda_max_below, up
    w = enc.w_box(lo, hi)
    (Ht, rt), (Hb, rb) = enc._vertex(w.hi), enc._vertex(w.lo)
    return lambda_max_below(Ht, c, up(enc.n * rt)) & lambda_max_below(-Hb, c, up(enc.n * rb))


def test_taylor_enclosure_of_w(coman_derivations, rng):
    d = coman_derivations["rss"]
    enc = ChainHessian(d)
    lo = rng.uniform(-2, 2, size=(50, d.n))
    hi = lo + rng.uniform(0.0, 0.3, size=(50, d.n))
    for upper in (True, False):
        a, b, h = enc.taylor(lo, hi, upper)
        centre = 0.5 * lo + 0.5 * hi
        for k in range(50):
            Q = rng.uniform(lo[k], hi[k], size=(500, d.n))
            phi = enc.axis + np.cumsum(Q, axis=1)
            w = G * (enc.A * np.cos(phi) - enc.B * np.sin(phi))
            model = a[k] + b[k] * np.cumsum(Q - centre[k], axis=1)
            assert np.all(w <= model + 1e-12) if upper else np.all(w >= model - 1e-12)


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
    A1, A2 = 3.0, 1.0                                   # see hybridwalk/models/chain2.toml
    exact = G * (A1 + 2 * A2 + np.sqrt(A1 ** 2 + 4 * A2 ** 2)) / 2
    r = alpha_bound(small["chain2"], box)
    assert r.status == "converged" and r.lower <= exact <= r.upper and r.upper / r.lower <= 1 + 1e-3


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
def test_general_path_agrees_with_structured(small, coman_derivations, name, box, tol):
    d = coman_derivations["ds"] if name == "coman-ds" else small[name]
    g = alpha_bound(d, box, tol=tol, method="general", max_seconds=60)
    s = alpha_bound(d, box, tol=tol, method="structured")
    assert g.method == "interval-bnb/general" and g.status == "converged" and g.gap <= tol
    assert g.lower <= s.upper and s.lower <= g.upper


def test_auto_falls_back_to_general_for_non_chain_expressions(small):
    from dataclasses import replace
    d = small["chain2"]
    q1, q2 = d.q
    odd = replace(d, angles=sp.ImmutableMatrix([q1, 2 * q1 + q2]))     # not a planar chain's angles
    assert enclosure_for(odd).name == "general"
    with pytest.raises(TypeError):
        ChainHessian(odd)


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


@pytest.mark.parametrize("mode", ["ds", "rss"])
def test_certify_min_eigenvalue_on_coman(coman_derivations, rng, mode):
    """Condition (a'): T - blkdiag(d tau_g/dq, 0) > 0 on the joint box, T = T_D or T_S (S = I)."""
    d = coman_derivations[mode]
    T = _T_D(d)
    r = certify_min_eigenvalue(d, T, c=0.0, box="limits")
    assert r.status == "certified" and r.lower >= 0.0 and r.margin == r.lower
    lam = _lambda_min_samples(d, T, rng.uniform(d.mode.limits[:, 0], d.mode.limits[:, 1], size=(50_000, d.n)))
    assert r.lower <= lam.min() and r.upper <= lam.min() + 1e-9 and r.upper - r.lower <= 1e-2 * abs(r.upper)
    assert r.upper == pytest.approx(_lambda_min_samples(d, T, r.witness[None])[0], rel=1e-12)
    refuted = certify_min_eigenvalue(d, T, c=r.upper + 1.0, box="limits")
    assert refuted.status == "refuted" and refuted.margin < 0


def test_certify_min_eigenvalue_budget(coman_derivations):
    d = coman_derivations["rss"]
    r = certify_min_eigenvalue(d, _T_D(d), c=0.0, box="limits", tol=1e-6, max_boxes=100)
    assert r.status == "budget_exhausted" and r.lower <= r.upper and "budget exhausted" in r.message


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


def test_bound_command_errors(capsys):
    assert main(["bound", "--model", "pendulum1", "--mode", "ds"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "no mode 'ds'" in err
    assert main(["bound", "--model", "pendulum1", "--tol", "-1"]) == 2
    assert main(["bound", "--model", "coman", "--mode", "rss", "--max-boxes", "3"]) == 1
    assert "budget_exhausted" in capsys.readouterr().out
