"""The matrix inequalities of the certificates (hybridwalk.switched.blocks)."""

from __future__ import annotations

import numpy as np
import scipy.linalg
from conftest import B_K, C_K, OSC, UNSTABLE_PAIR
from hybridwalk.switched.blocks import flow_conditions, lmi_blocks, lyapunov_block
from hybridwalk.switched.systems import SwitchedSystem


def test_blocks_of_a_dwell_certificate():
    P = dict.fromkeys(UNSTABLE_PAIR.modes, np.eye(2))
    blocks = lmi_blocks(UNSTABLE_PAIR, P, dwell={"a": 0.5, "b": 0.5})
    assert set(blocks) == {"lyapunov[a][0]", "lyapunov[b][0]", "P[a] > 0", "P[b] > 0", "dwell[a->b]", "dwell[b->a]"}
    E = scipy.linalg.expm(UNSTABLE_PAIR.A["a"][0] * 0.5)
    np.testing.assert_allclose(blocks["dwell[a->b]"], E.T @ E - np.eye(2))


def test_s_procedure_block_bounds_every_vertex():
    """x^T (He(P A_v)) x <= [x; p]^T block [x; p] with p = diag(delta) C x: the block < 0 implies
    every vertex LMI (checked numerically at both vertices)."""
    rho, lam = 0.3, np.array([0.7])
    P = scipy.linalg.solve_continuous_lyapunov(OSC.T, -np.eye(2))
    blk = lyapunov_block(OSC, P, (rho * B_K, C_K), lam, 0.0)
    assert blk.shape == (3, 3) and np.linalg.eigvalsh(blk).max() < 0
    for s in (-1.0, 1.0):
        V = OSC + s * rho * B_K @ C_K
        assert np.linalg.eigvalsh(V.T @ P + P @ V).max() < 0


def test_piecewise_linear_flow_conditions():
    sys_u = SwitchedSystem({"m": (OSC,)}, {})
    nodes = {"m": (np.eye(2), 2 * np.eye(2), 3 * np.eye(2))}
    flows = list(flow_conditions(sys_u, ["m"], None, 0.0, {"m": 1.0}, nodes, {}))
    assert [f.name for f in flows] == ["flow[m][0][0][0]", "flow[m][0][0][1]", "flow[m][0][1][0]", "flow[m][0][1][1]",
                                       "lyapunov[m][0]"]
    np.testing.assert_allclose(flows[0].Pdot, 2 * np.eye(2))     # (P_1 - P_0) K / T
