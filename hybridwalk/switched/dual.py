"""A certificate that *no* common quadratic Lyapunov function exists (the theorem of alternatives).

:func:`common_infeasibility` solves the dual SDP, in balanced coordinates,

    maximise t - w sum_ij tr W_ij  over Z_iv >= 0, W_ij >= 0, t <= 1
    subject to  M(Z, W) >= t I,  sum_iv tr Z_iv = 1,

(M the adjoint matrix of :func:`hybridwalk.switched.dual_check.adjoint`, one Z per mode and
vertex, one W per reset; the small weight w = :data:`DUAL_W_WEIGHT` keeps the reset multipliers
bounded where they do not matter). Without the weight and the cap, its optimum t* is (by SDP
duality) the smallest s for which some P >= 0, tr P = 1, has He(P_i A_i) <= s I and
G^T P_j G <= P_i: t* > 0 is exactly the robust infeasibility that a rounded dual can prove
(t* <= 0: "not_found", a common function may exist). The solver's Z, W are made PSD (eigenvalues
clipped at 0, plus :data:`DUAL_SHIFT` lambda_max I, so rounding cannot spoil it), mapped back to
the original coordinates (Z = D_i Z~ D_i, exact with powers of 2) and re-checked there by
:func:`hybridwalk.switched.dual_check.verify_infeasibility`, exactly. :mod:`hybridwalk.switched.dual_check`
states the two forms (strong, weak) such a certificate proves.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import cvxpy as cp
import numpy as np

from hybridwalk.switched.dual_check import adjoint, flow_vertices, verify_infeasibility
from hybridwalk.records import as_lists
from hybridwalk.switched.sdp import (SOLVERS, Attempt, SolverStatus, balancing_scales, common_space,
                                     first_verified, record_head, scaled_system, solve, symmetric_part,
                                     unscale)
from hybridwalk.switched.systems import SwitchedSystem, transition_key
from hybridwalk.verdicts import Verdict

__all__ = ["DUAL_W_WEIGHT", "DUAL_SHIFT", "ADJOINT_FORMULA", "DualResult", "common_infeasibility"]

#: Weight w of sum tr W in the dual objective (module docstring).
DUAL_W_WEIGHT = 1e-6
#: The solver's dual matrices get DUAL_SHIFT lambda_max I added after clipping their eigenvalues at 0.
DUAL_SHIFT = 1e-9
#: How a third party recomputes the adjoint matrix of a recorded dual certificate (A_i and Phi_i
#: from the modes, G_ij from the resets; Z keys ``lyapunov[i][0]``: mode i, its matrix A).
ADJOINT_FORMULA = ("M = sum_i Phi_i (A_i Z_i + Z_i A_i^T) Phi_i^T + sum_(i->j) (Phi_j G_ij W_ij G_ij^T Phi_j^T "
                   "- Phi_i W_ij Phi_i^T); Z_i, W_ij and M must be positive semidefinite, M positive definite for "
                   "the strong form")


@dataclass(frozen=True)
class DualResult:
    """A verified certificate that no common quadratic Lyapunov function exists, or why not.

    verdict        : "certified" (the dual passed :func:`verify_infeasibility`: the non-existence
                     is proved), else "not_found" (no answer, or one that does not prove it: with
                     t* <= 0 a common function may exist; the reason in ``message``). A caller asking "does a common function exist?" reads
                     "certified" here as "refuted" there.
    Z, W           : the dual matrices in the original coordinates, by flow name
                     (:func:`hybridwalk.switched.dual_check.flow_vertices`) and by transition
    dual_value     : the solver's optimum t (balanced coordinates), None without an answer
    strong, min_eigenvalue, trace, margins, exact : from the check (:class:`DualCheck`)
    statement      : the primal problem proved infeasible ("" when not certified)
    history        : one dict per solver tried: solver, status, dual value, outcome
    """

    verdict: Verdict
    solver: str | None
    solver_status: SolverStatus | None
    Z: dict[str, np.ndarray] = field(repr=False)
    W: dict[tuple[str, str], np.ndarray] = field(repr=False)
    dual_value: float | None
    strong: bool
    min_eigenvalue: float | None
    trace: float | None
    margins: dict[str, float]
    exact: bool | None
    statement: str
    message: str
    history: tuple[dict, ...] = ()

    @property
    def certified(self) -> bool:
        return self.verdict == "certified"

    def to_record(self) -> dict[str, Any]:
        """As plain data for certificate.json (every matrix the re-check needs)."""
        return record_head("common_dual", self) | {
            "proves": self.statement, "exact": self.exact, "strong": self.strong,
            "dual_value": self.dual_value, "min_eigenvalue_M": self.min_eigenvalue, "trace_Z": self.trace,
            "margins": self.margins, "adjoint": ADJOINT_FORMULA,
            "Z": {k: as_lists(Z) for k, Z in self.Z.items()},
            "W": {transition_key(k): as_lists(W) for k, W in self.W.items()},
            "history": [dict(h) for h in self.history],
        }


def _psd_part(X: np.ndarray) -> np.ndarray:
    """sym(X) with its eigenvalues clipped at 0, plus DUAL_SHIFT lambda_max I (positive definite
    after rounding unless X has no positive eigenvalue: then 0); exactly symmetric."""
    lam, V = np.linalg.eigh((X + X.T) / 2)
    top = max(float(lam.max()), 0.0)
    Y = (V * np.maximum(lam, 0.0)) @ V.T + DUAL_SHIFT * top * np.eye(len(X))
    return (Y + Y.T) / 2


def _dual_sdp(sys_s: SwitchedSystem, solver: str):
    """The dual SDP of the module docstring; (status, t, Z, W) with Z, W made PSD, or Nones."""
    Z = {name: cp.Variable((sys_s.dim(m),) * 2, PSD=True) for name, m, _ in flow_vertices(sys_s)}
    W = {k: cp.Variable((sys_s.dim(k[0]),) * 2, PSD=True) for k in sys_s.resets}
    t = cp.Variable()
    M = adjoint(sys_s, Z, W)
    cons = [symmetric_part(M) >> t * np.eye(M.shape[0]), sum(cp.trace(X) for X in Z.values()) == 1, t <= 1]
    penalty = DUAL_W_WEIGHT * sum(cp.trace(X) for X in W.values()) if W else 0
    status = solve(cp.Problem(cp.Maximize(t - penalty), cons), solver)
    if t.value is None or any(X.value is None for X in [*Z.values(), *W.values()]):
        return status, None, None, None
    return (status, float(t.value), {k: _psd_part(X.value) for k, X in Z.items()},
            {k: _psd_part(X.value) for k, X in W.items()})


def common_infeasibility(system: SwitchedSystem, *, exact: bool = True,
                         solvers: tuple[str, ...] = SOLVERS) -> DualResult:
    """A certificate that no common quadratic Lyapunov function exists (module docstring): the
    dual SDP in balanced coordinates, its answer re-checked in the original coordinates by
    :func:`verify_infeasibility` (exactly unless ``exact`` is False); "certified" only when the
    check passes. Every solver of ``solvers`` is tried in order until one answer passes (an
    infeasible dual ends nothing: the next solver may still answer). Uncertain modes are taken by
    their vertices (a P for the S-procedure LMIs would satisfy every vertex LMI, so it is ruled
    out as well).

    >>> a, b = np.array([[-0.1, -1.0], [2.0, -0.1]]), np.array([[-0.1, -2.0], [1.0, -0.1]])
    >>> r = common_infeasibility(SwitchedSystem({"a": (a,), "b": (b,)}, {}))
    >>> r.verdict, r.exact, r.strong
    ('certified', True, True)
    """
    if system.embeddings is None and len({system.dim(m) for m in system.modes}) != 1:
        raise ValueError("a common Lyapunov function needs all modes in one state space (or embeddings)")
    space = common_space(system)
    scales, common = balancing_scales(space)
    sys_s = scaled_system(space, scales, common)
    mode_of = {name: m for name, m, _ in flow_vertices(system)}
    history: list[dict] = []
    reason = "no solver answer"

    def attempt(solver: str) -> Attempt:
        nonlocal reason
        status, t, Zs, Ws = _dual_sdp(sys_s, solver)
        rec = {"solver": solver, "status": status, "dual_value": t}
        history.append(rec)
        if t is None:
            rec["outcome"] = reason = f"no answer ({status})"
            return Attempt(solver, status, False)
        Z = {k: unscale(X, 1 / scales[mode_of[k]]) for k, X in Zs.items()}     # D Z~ D
        W = {k: unscale(X, 1 / scales[k[0]]) for k, X in Ws.items()}
        check = verify_infeasibility(system, Z, W, exact=exact)
        rec["outcome"] = "verified" if check.ok else f"check failed ({check.message})"
        if check.ok:
            return Attempt(solver, status, True, (t, Z, W, check))
        reason = f"dual optimum t = {t:.3g} ({solver} {status}); {check.message}"
        return Attempt(solver, status, True)

    attempts = first_verified(attempt, solvers, final=())
    last = attempts[-1]
    if last.certificate is None:
        return DualResult("not_found", last.solver, last.status, {}, {}, None, False, None, None, {},
                          None, "", f"no verified certificate of infeasibility: {reason}", tuple(history))
    t, Z, W, check = last.certificate
    return DualResult("certified", last.solver, last.status, Z, W, t, check.strong, check.min_eigenvalue,
                      check.trace, check.margins, check.exact, check.statement,
                      f"no common quadratic Lyapunov function: dual certificate verified ({check.message})",
                      tuple(history))
