"""The mode graph: the certificates' switching graph is the FSM's transition table mapped onto
the model's double- and single-support modes, and the reset matrices G_ij of the certificates
are the reset maps of the simulator written as one matrix."""

from __future__ import annotations

import numpy as np
import pytest

from hybridwalk.model.chain import load_model
from hybridwalk.model.modes import (SWITCH_KINDS, TRANSITIONS, double_support_modes, reset_map, reset_maps,
                                    switching_graph)


def test_switching_graph_is_the_fsm_table(coman):
    fsm = {(t.source, t.target) for t in TRANSITIONS}
    assert set(switching_graph(coman, include_direct=True)) == fsm
    assert set(switching_graph(coman)) == {(t.source, t.target) for t in TRANSITIONS if t.paper}
    # the order of the certificates' SDPs: double -> single, single -> double, each in model order
    assert switching_graph(coman) == (("ds", "rss"), ("ds", "lss"), ("rss", "ds"), ("lss", "ds"))
    assert switching_graph(coman, include_direct=True)[4:] == (("rss", "lss"), ("lss", "rss"))
    assert SWITCH_KINDS == (("double", "single"), ("single", "single"), ("single", "double"))


def test_a_single_mode_model_has_no_switching_graph():
    model = load_model("pendulum1")
    assert double_support_modes(model) == ()
    assert switching_graph(model) == () == switching_graph(model, include_direct=True)
    assert reset_maps(model) == {}


@pytest.mark.parametrize("direct", [False, True])
def test_reset_matrices_are_the_reset_maps(coman, direct):
    """G_ij = Phi_j^+ Phi_i is blkdiag(Rq, Rm, Rq, Rm) of the simulator's reset map (which uses
    numpy's pseudo-inverse: equal to rounding), and maps a state as ResetMap.apply does."""
    graph = switching_graph(coman, include_direct=direct)
    G = reset_maps(coman, graph)
    assert tuple(G) == graph
    rng = np.random.default_rng(1)
    for (i, j), Gij in G.items():
        r = reset_map(coman, i, j)
        nq, nm = r.Rq.shape[1], r.Rm.shape[1]
        x = rng.normal(size=2 * (nq + nm))
        np.testing.assert_allclose(Gij @ x, r.apply(x), rtol=0, atol=0)  # one computation: G is the blocks of the reset map
        assert Gij.shape == (2 * (r.Rq.shape[0] + r.Rm.shape[0]), 2 * (nq + nm))
    if direct:   # SS -> SS keeps the physical configuration: a signed permutation
        Gd = G[("rss", "lss")]
        assert set(np.unique(Gd)) <= {-1.0, 0.0, 1.0} and np.all(np.abs(Gd).sum(axis=1) == 1)
