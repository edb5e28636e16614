"""The matrix inequalities of the switched-system certificates, one formula for the search and the check.

For a certificate (Lyapunov matrices P_i, or nodes of piecewise-linear P_i(t), with S-procedure
multipliers lambda) the blocks that must be negative definite are

* Lyapunov blocks He(P_i A_i^(v)) + 2 beta P_i, or with the uncertainty (B_i, C_i) the
  S-procedure block [[He(P A) + 2 beta P + C^T diag(lambda) C, P B], [B^T P, -diag(lambda)]]
  (with z = C x, p = diag(delta) z, |p_k| <= |z_k|, it implies x^T (He(P (A + B diag(delta) C))
  + 2 beta P) x < 0 for every x != 0 and every delta in the box, time-varying or not);
* resets G_ij^T P_j G_ij - P_i (semidefinite) of a common / mode-wise function;
* Geromel-Colaneri dwell blocks exp(A_i T_i)^T G_ij^T P_j G_ij exp(A_i T_i) - P_i;
* the piecewise-linear flow blocks P_i(t)' + He(P_i(t) A) at both ends of every segment and the
  jump blocks G_ij^T P_j(0) G_ij - P_i(T_i) of a robust dwell certificate.

:func:`flow_conditions` enumerates the flow inequalities (:class:`Flow`), which the SDPs
(:mod:`hybridwalk.switched.sdp`) and the checks (:mod:`hybridwalk.switched.check`) both read.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import Callable

import numpy as np
import scipy.linalg

from hybridwalk.switched.systems import SwitchedSystem

__all__ = ["lyapunov_block", "dwell_matrix", "lmi_blocks", "Flow", "flow_conditions"]


def lyapunov_block(A: np.ndarray, P, unc: tuple[np.ndarray, np.ndarray] | None, lam, beta: float, Pdot=None,
                   bmat: Callable = np.block, diag: Callable = np.diag):
    """He(P A) + 2 beta P (+ Pdot), with the S-procedure block [[.. + C^T L C, P B], [B^T P, -L]],
    L = diag(lam), for the uncertainty (B, C). P, lam may be numpy arrays or cvxpy expressions
    (then ``bmat=cp.bmat, diag=cp.diag``): the one formula of the solver side and of the check."""
    top = A.T @ P + P @ A + 2 * beta * P
    if Pdot is not None:
        top = top + Pdot
    if unc is None:
        return top
    B, C = unc
    L = diag(lam)
    return bmat([[top + C.T @ L @ C, P @ B], [B.T @ P, -L]])


def dwell_matrix(system: SwitchedSystem, i: str, T: float) -> np.ndarray:
    """exp(A_i T) of the mode's nominal matrix, in floating point (scipy; the exact check encloses it in arb)."""
    return scipy.linalg.expm(system.A[i][0] * T)


def lmi_blocks(system: SwitchedSystem, P: dict[str, np.ndarray], *, decay_rate: float = 0.0,
               dwell: dict[str, float] | None = None, P_nodes: dict[str, tuple[np.ndarray, ...]] | None = None,
               multipliers: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
    """The matrices that must be negative definite (``reset[...]``: semidefinite), by name.

    Without ``dwell``: a common / mode-wise function (Lyapunov block per vertex, G^T P_j G - P_i
    per reset). With ``dwell`` and no ``P_nodes``: Geromel-Colaneri (exp(A_i T_i) from scipy
    here; the exact check encloses it in arb). With ``P_nodes``: the piecewise-linear robust
    dwell conditions. Uncertain modes need ``multipliers`` for their S-procedure blocks.
    """
    mult = multipliers or {}
    blocks: dict[str, np.ndarray] = {}
    for f in flow_conditions(system, system.modes, P, decay_rate, dwell, P_nodes, mult):
        blocks[f.name] = lyapunov_block(f.A, f.P, f.unc, f.lam, f.beta, f.Pdot)
    for m in system.modes:
        for k, Pk in enumerate(P_nodes[m] if P_nodes else (P[m],)):
            blocks[f"P[{m}]{'' if not P_nodes else f'[{k}]'} > 0"] = -Pk
    for (i, j), G in system.resets.items():
        if P_nodes is not None:
            blocks[f"jump[{i}->{j}]"] = G.T @ P_nodes[j][0] @ G - P_nodes[i][-1]
        elif dwell is None:
            blocks[f"reset[{i}->{j}]"] = G.T @ P[j] @ G - P[i]
        else:
            GE = G @ dwell_matrix(system, i, dwell[i])
            blocks[f"dwell[{i}->{j}]"] = GE.T @ P[j] @ GE - P[i]
    return blocks


@dataclass(frozen=True)
class Flow:
    """One flow condition: He(P A) + 2 beta P (+ Pdot) < 0, with the S-procedure when unc is set;
    ``segment`` = (k, K) for the k-th of K segments of a piecewise-linear P(t)."""

    name: str
    mode: str
    A: np.ndarray
    P: object
    unc: tuple[np.ndarray, np.ndarray] | None
    lam: object
    Pdot: object
    beta: float
    segment: tuple[int, int] | None = None


def flow_conditions(system: SwitchedSystem, modes: Iterable[str], P: dict | None, decay_rate: float,
                    dwell: dict[str, float] | None, P_nodes: dict | None, mult: dict,
                    rates: dict | None = None) -> Iterator[Flow]:
    """Every flow condition of ``modes`` (a :class:`Flow` each), for a fixed P or for the nodes
    of piecewise-linear P_i(t) with Pdot = K (P_{k+1} - P_k) / T_i; ``rates``: 1 / T_i per mode
    in place of ``dwell`` (cvxpy Parameters: the conditions are then affine in them)."""
    for m in modes:
        unc = system.uncertainty.get(m)
        for v, A in enumerate(system.A[m]):
            if P_nodes is None:
                name = f"lyapunov[{m}][{v}]"
                yield Flow(name, m, A, P[m], unc, mult.get(name), None, decay_rate)
                continue
            nodes = P_nodes[m]
            K = len(nodes) - 1
            for k in range(K):
                Pdot = (nodes[k + 1] - nodes[k]) * (K / dwell[m] if rates is None else K * rates[m])
                for end in (k, k + 1):
                    name = f"flow[{m}][{v}][{k}][{end - k}]"
                    yield Flow(name, m, A, nodes[end], unc, mult.get(name), Pdot, 0.0, (k, K))
            name = f"lyapunov[{m}][{v}]"
            yield Flow(name, m, A, nodes[-1], unc, mult.get(name), None, 0.0)
