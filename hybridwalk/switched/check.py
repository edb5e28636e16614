"""The independent re-check of Lyapunov and dwell-time certificates (numpy and python-flint; no cvxpy).

The matrix inequalities a certificate must satisfy are those of :func:`hybridwalk.switched.blocks.lmi_blocks`
(Lyapunov, S-procedure, reset, Geromel-Colaneri dwell and piecewise-linear flow blocks).
:func:`verify` checks them in floating point, with a margin relative to each block's norm, and on
request exactly: every float of a certificate is a rational number, so the blocks are formed in
exact rational arithmetic (python-flint ``fmpq_mat``) and tested by LDL^T with every pivot
positive (Sylvester, :func:`hybridwalk.bounds.exact.fmpq_positive`); the matrix exponentials of
the dwell conditions are enclosed in ball arithmetic (``arb_mat.exp`` at
:data:`hybridwalk.bounds.exact.ARB_PREC` bits) and the LDL^T runs on balls, every pivot's ball
strictly positive (:func:`hybridwalk.bounds.exact.arb_positive`). The searches
(:mod:`hybridwalk.switched.lyapunov`, :mod:`hybridwalk.switched.dwell`) only propose; this module
decides. Certificates of infeasibility are checked by :mod:`hybridwalk.switched.dual_check`.
"""

from __future__ import annotations

from dataclasses import dataclass

import flint
import numpy as np

from hybridwalk.bounds.exact import (ARB_PREC, arb_matrix, arb_positive, arb_precision, fmpq_blocks, fmpq_matrix,
                                     fmpq_positive, to_fmpq)
from hybridwalk.switched.blocks import flow_conditions, lmi_blocks
from hybridwalk.switched.systems import SwitchedSystem

__all__ = ["FLOAT_MARGIN", "SEMIDEFINITE_TOL", "CheckResult", "verify"]

#: Float check: every block's largest eigenvalue must be below -FLOAT_MARGIN * ||block||.
FLOAT_MARGIN = 1e-11
#: Float check of a semidefinite block: largest eigenvalue <= SEMIDEFINITE_TOL * ||block||.
SEMIDEFINITE_TOL = 1e-12


@dataclass(frozen=True)
class CheckResult:
    """The outcome of :func:`verify`.

    ok      : every block passed the float check (and the exact one, when it ran)
    margins : block name (:func:`hybridwalk.switched.blocks.lmi_blocks`) -> its largest eigenvalue
    exact   : True/False when the exact check ran, None when it did not
    message : what passed, or the first blocks that failed
    """

    ok: bool
    margins: dict[str, float]
    exact: bool | None
    message: str


def _float_margins(blocks: dict[str, np.ndarray]) -> dict[str, float]:
    return {k: float(np.linalg.eigvalsh((B + B.T) / 2).max()) for k, B in blocks.items()}


def _exact_block(A, P, unc, lam, beta: float, Pdot) -> flint.fmpq_mat:
    """The Lyapunov / S-procedure block in exact rationals (same formula as the float one)."""
    Aq, Pq = fmpq_matrix(A), fmpq_matrix(P)
    top = Aq.transpose() * Pq + Pq * Aq + fmpq_matrix(np.eye(len(P))) * to_fmpq(2 * beta) * Pq
    if Pdot is not None:
        top = top + Pdot
    if unc is None:
        return top
    Bq, Cq = fmpq_matrix(unc[0]), fmpq_matrix(unc[1])
    Lq = fmpq_matrix(np.diag(lam))
    TR = Pq * Bq
    return fmpq_blocks([[top + Cq.transpose() * Lq * Cq, TR], [TR.transpose(), -Lq]])


def _exact_check(system: SwitchedSystem, P, decay_rate: float, dwell, P_nodes, mult) -> tuple[bool, str]:
    """Exact rational checks of every block; arb enclosures (ARB_PREC bits) for exp(A T)."""
    for m in system.modes:
        for k, Pk in enumerate(P_nodes[m] if P_nodes else (P[m],)):
            if not fmpq_positive(fmpq_matrix(Pk)):
                return False, f"P[{m}][{k}] > 0"
    node_q = {m: [fmpq_matrix(X) for X in nodes] for m, nodes in (P_nodes or {}).items()}
    for f in flow_conditions(system, system.modes, P, decay_rate, dwell, P_nodes, mult):
        Pdot_q = None
        if f.segment is not None:  # (P_{k+1} - P_k) K / T exactly, from the stored nodes and T
            k, K = f.segment
            Pdot_q = (node_q[f.mode][k + 1] - node_q[f.mode][k]) * (to_fmpq(K) / to_fmpq(dwell[f.mode]))
        if not fmpq_positive(-_exact_block(f.A, f.P, f.unc, f.lam, f.beta, Pdot_q)):
            return False, f.name
    with arb_precision(ARB_PREC):
        for (i, j), G in system.resets.items():
            if P_nodes is not None or dwell is None:
                Pj = P_nodes[j][0] if P_nodes is not None else P[j]
                Pi = P_nodes[i][-1] if P_nodes is not None else P[i]
                Gq = fmpq_matrix(G)
                B = Gq.transpose() * fmpq_matrix(Pj) * Gq - fmpq_matrix(Pi)
                if not fmpq_positive(-B, semidefinite=P_nodes is None):
                    return False, f"reset {i}->{j}"
            else:
                E = (arb_matrix(system.A[i][0]) * flint.arb(dwell[i])).exp()
                GE = arb_matrix(G) * E
                B = GE.transpose() * arb_matrix(P[j]) * GE - arb_matrix(P[i])
                if not arb_positive(-B):
                    return False, f"dwell {i}->{j}"
    return True, ""


def verify(system: SwitchedSystem, P: dict[str, np.ndarray], *, decay_rate: float = 0.0,
           dwell: dict[str, float] | None = None, P_nodes: dict[str, tuple[np.ndarray, ...]] | None = None,
           multipliers: dict[str, np.ndarray] | None = None, margin: float = FLOAT_MARGIN, exact: bool = False
           ) -> CheckResult:
    """Re-check a certificate independently of the solver.

    Float check: every block's largest eigenvalue below -margin * ||block|| (the default margin is
    ~1e3 times the rounding error of a symmetric eigensolver, n eps ||block||; ``reset[...]``
    blocks of a common function may be singular and need only <= 1e-12 ||block||). Multipliers
    must be >= 0. Exact check (optional): rational LDL^T, arb enclosures of exp. Returns the
    :class:`CheckResult`.
    """
    mult = multipliers or {}
    absent = [m for m in system.modes if (P_nodes is None and m not in P) or (P_nodes is not None and m not in P_nodes)]
    if absent:
        return CheckResult(False, {}, None, f"no Lyapunov matrix for mode {absent[0]}")
    missing = [f.name for f in flow_conditions(system, system.modes, P, decay_rate, dwell, P_nodes, mult)
               if f.unc is not None and (f.lam is None or np.any(np.asarray(f.lam) < 0))]
    if missing:
        return CheckResult(False, {}, None, f"multipliers missing or negative for {missing[0]}")
    blocks = lmi_blocks(system, P, decay_rate=decay_rate, dwell=dwell, P_nodes=P_nodes, multipliers=mult)
    margins = _float_margins(blocks)
    bad = []
    for k, lam in margins.items():
        scale = max(np.linalg.norm(blocks[k], 2), 1e-300)
        semidefinite = k.startswith("reset")
        limit = SEMIDEFINITE_TOL * scale if semidefinite else -margin * scale
        if not lam < limit:
            bad.append(f"{k}: largest eigenvalue {lam:.3g}")
    if bad:
        return CheckResult(False, margins, None, "float check failed: " + "; ".join(bad[:3]))
    if not exact:
        return CheckResult(True, margins, None, "float check passed")
    ok, where = _exact_check(system, P, decay_rate, dwell, P_nodes, mult)
    return CheckResult(ok, margins, ok, "float and exact checks passed" if ok else f"exact check failed at {where}")
