"""The Hessian enclosures behind alpha (hybridwalk.bounds.enclosure): the rank-one identity they rest on
(against the sympy Jacobian), the Loewner-order vertex property, and soundness of every box
bound and threshold test against dense samples of the symbolic Jacobian."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from hybridwalk.bounds.alpha import hessian_norm
from hybridwalk.bounds.enclosure import ChainHessian, TreeHessian, enclosure_for
from hybridwalk.bounds.interval import up
from hybridwalk.model import load_model
from hybridwalk.bounds.spectral import lambda_max_below
from hybridwalk.derivation.symbolic import derive

from conftest import COMAN_MODES, sympy_hessian as _sympy_hessian, sympy_hessians as _sympy_hessians

G = 9.81




@pytest.fixture(scope="module")
def small():
    return {name: derive(load_model(name), "ss") for name in ("pendulum1", "chain2")}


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


@pytest.mark.slow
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


@pytest.mark.slow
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


@pytest.mark.slow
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


def test_auto_falls_back_to_general_for_non_chain_expressions(small):
    from dataclasses import replace
    d = small["chain2"]
    q1, q2 = d.q
    odd = replace(d, angles=sp.ImmutableMatrix([q1, 2 * q1 + q2]))     # not a planar chain's angles
    assert enclosure_for(odd).name == "general"
    with pytest.raises(TypeError):
        ChainHessian(odd)
