"""The tube's matrix inequalities (hybridwalk.tube.blocks) and their re-check (hybridwalk.tube.check):
one formula in numpy and in ball arithmetic, the groups' bounds, a block that fails."""

from __future__ import annotations

import flint
import numpy as np
import pytest

from hybridwalk.tube.blocks import ARB, NUMPY, as_arb, flow_block, forcing_columns, group_weights, groups
from hybridwalk.tube.check import check_tube
from hybridwalk.tube.enclosure import WindowEnclosure


def _data(rng, grouping):
    n = 3
    A_c = rng.normal(size=(n, n)) - 3 * np.eye(n)
    A_r = np.abs(rng.normal(size=(n, n))) * (rng.random((n, n)) < 0.6) * 0.1
    P, P1 = np.eye(n) * 2.0, np.eye(n) * 1.5
    w_c, w_r = rng.normal(size=n) * 0.1, np.array([0.1, 0.0, 0.2])
    G = len(groups(A_r, grouping))
    sig, mu = rng.random(G), rng.random(int((w_r > 0).sum()))
    return n, A_c, A_r, P, P1, w_c, w_r, sig, mu


@pytest.mark.parametrize("grouping", ["entry", "row"])
def test_one_formula_in_numpy_and_in_balls(grouping):
    rng = np.random.default_rng(3)
    n, A_c, A_r, P, P1, w_c, w_r, sig, mu = _data(rng, grouping)
    E, W = (np.array(v, float) for v in group_weights(A_r, grouping))
    F = forcing_columns(w_r)
    Pdot = (P1 - P) / 0.1
    B = flow_block(A_c, P, Pdot, 0.7, E, W.T @ sig, sig, F, w_c.reshape(-1, 1), mu, NUMPY)
    Eb, Wb = group_weights(A_r, grouping, flint.arb)
    sb = [flint.arb(float(x)) for x in sig]
    Wsig = [sum((sb[g] * Wb[g][j] for g in range(len(sb))), flint.arb(0)) for j in range(n)]
    Bb = flow_block(as_arb(A_c), as_arb(P), (as_arb(P1) - as_arb(P)) * (flint.arb(1) / flint.arb(0.1)), flint.arb(0.7),
                    flint.arb_mat(Eb), Wsig, sb, as_arb(F), as_arb(w_c.reshape(-1, 1)), [flint.arb(float(x)) for x in mu], ARB)
    mid = np.array([[float(Bb[i, j].mid()) for j in range(Bb.ncols())] for i in range(Bb.nrows())])
    assert mid.shape == B.shape and np.allclose(mid, B, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("grouping", ["entry", "row"])
def test_the_group_bound_holds(grouping):
    """(A - A_c) d = E q with q_g^2 <= d^T diag(W_g) d for every A in the interval matrix, each W_g summing to 1."""
    rng = np.random.default_rng(4)
    n, A_c, A_r, *_ = _data(rng, grouping)
    E, W = (np.array(v, float) for v in group_weights(A_r, grouping))
    gs = groups(A_r, grouping)
    scale = E.sum(axis=0)                      # the group's size: A_r[i, j] or rho_i
    for _ in range(200):
        Delta = rng.uniform(-1, 1, (n, n)) * A_r
        d = rng.normal(size=n)
        q = np.array([Delta[i, j] * d[j] if j is not None else Delta[i] @ d for i, j in gs]) / scale
        assert np.allclose(E @ q, Delta @ d)
        assert np.all(q ** 2 <= W @ d ** 2 + 1e-12)
    assert np.allclose(W.sum(axis=1), 1.0)


def test_a_decaying_scalar_tube_is_checked_and_a_wrong_one_is_not():
    """d' = -d + w, |w| <= 0.5: {d^2 P <= 1} invariant for P = 1 (radius 1), decay 1.5 with mu = 1:
    block [[-2 + 1.5, 0.5, 0], [0.5, -1, 0], [0, 0, 1 - 1.5]] < 0. With w up to 2 it is not."""
    def win(w_r):
        return WindowEnclosure(0.0, 1.0, np.array([1.5]), np.array([[-1.0]]), np.zeros((1, 1)), np.zeros(1),
                               np.array([w_r]))
    args = dict(nodes=(np.eye(1), np.eye(1)), multipliers=({"sigma_start": np.zeros(0), "sigma_end": np.zeros(0),
                                                             "mu_start": np.ones(1), "mu_end": np.ones(1)},),
                decay=1.5, grouping="row", radii=np.array([[1.01], [1.01]]))
    ok = check_tube((win(0.5),), **args)
    assert ok.ok and ok.exact, ok.message
    bad = check_tube((win(2.0),), **args)
    assert not bad.ok and "flow[0]" in bad.message


def test_a_certain_linear_system_without_forcing_has_a_tube():
    """No uncertainty and no forcing (no multipliers at all): d' = -d, the tube shrinks."""
    from hybridwalk.tube.design import design_tube
    W = WindowEnclosure(0.0, 0.5, np.array([1.0, 1.0]), -np.eye(2), np.zeros((2, 2)), np.zeros(2), np.zeros(2))
    tube = design_tube((W,), decays=[0.5], initial_ellipsoid=np.eye(2) * 4.0)
    assert tube.verdict == "certified", tube.message
    assert tube.radii[1].max() < tube.radii[0].max() <= 0.5 + 1e-6
