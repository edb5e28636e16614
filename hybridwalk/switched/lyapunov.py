"""Quadratic Lyapunov functions of switched systems by LMIs: common, and one mode alone.

* :func:`common_lyapunov`: one P > 0 with He(P_i A_i) + 2 beta P_i < 0 for every vertex (and
  every delta, by the S-procedure of :mod:`hybridwalk.switched.blocks`) and G^T P_j G <= P_i for
  every reset, where P_i = Phi_i^T P Phi_i when the modes live in a common space through
  embeddings Phi_i, else P_i = P. Stability under arbitrary switching, with the largest decay rate
  beta found by a grid search (:mod:`hybridwalk.switched.bisection`).
* :func:`mode_lyapunov`: one mode alone, the same inequality (quadratic stability of the mode's
  inclusion), with the decay rate certified for the returned P.

The solver only proposes (:mod:`hybridwalk.switched.sdp`: balanced coordinates, the solver
fallback); every returned certificate passed :func:`hybridwalk.switched.check.verify`, in floating
point with explicit margins and, on request, exactly. The converse, a certificate that no common
function exists, is :func:`hybridwalk.switched.dual.common_infeasibility`. :class:`LmiResult` is
also the result of the dwell-time searches (:mod:`hybridwalk.switched.dwell`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import cvxpy as cp
import numpy as np

from hybridwalk.switched.bisection import candidates, lowest_certified
from hybridwalk.switched.cache import fresh_if_rejected
from hybridwalk.switched.check import verify
from hybridwalk.records import as_lists
from hybridwalk.switched.sdp import (SOLVERS, Attempt, Progress, SolverStatus, balancing_scales,
                                     common_space, exhausted_verdict, expand_multipliers, first_verified,
                                     flow_constraints, is_hurwitz, multiplier_values, record_head, scaled_system, solve,
                                     symmetric_part, symmetric_unknown, unscale)
from hybridwalk.switched.systems import SwitchedSystem, representatives
from hybridwalk.verdicts import Verdict

__all__ = ["LmiResult", "lmi_failure", "common_lyapunov", "mode_lyapunov"]


@dataclass(frozen=True)
class LmiResult:
    """A certificate (verdict "certified") or an honest failure with the reason.

    verdict     : "certified", "not_found" (the solver reports the LMIs infeasible, or no verified
                  certificate exists within the search range), "check_failed" (the solver's
                  answer did not pass the independent check) or "solver_error" (no solver answered)
    P           : mode -> Lyapunov matrix (the same matrix for every mode of a common one,
                  Phi_i^T P Phi_i with embeddings); for robust dwell, P_i(T_i)
    P_common    : the common-space P of a common function with embeddings
    P_nodes     : robust dwell: mode -> (P_i(0), ..., P_i(T_i)) at the segment ends
    multipliers : S-procedure multipliers lambda >= 0 per LMI block name
    decay_rate  : beta (V' <= -2 beta V), else None
    dwell       : mode -> dwell time T_i, else None
    margins     : name of each LMI block -> its largest eigenvalue (must be < 0), float check
    exact       : True/False when the exact check ran, None when not requested
    history     : trials of a bisection: dicts with the trial value, solver, status, outcome
    """

    kind: str
    verdict: Verdict
    solver: str | None
    solver_status: SolverStatus | None
    P: dict[str, np.ndarray] = field(repr=False)
    decay_rate: float | None
    dwell: dict[str, float] | None
    margins: dict[str, float]
    exact: bool | None
    message: str
    P_common: np.ndarray | None = field(default=None, repr=False)
    P_nodes: dict[str, tuple[np.ndarray, ...]] | None = field(default=None, repr=False)
    multipliers: dict[str, np.ndarray] = field(default_factory=dict, repr=False)
    history: tuple[dict, ...] = ()

    @property
    def certified(self) -> bool:
        return self.verdict == "certified"

    def to_record(self) -> dict[str, Any]:
        """As plain data for certificate.json (every matrix of the certificate)."""
        return record_head(self.kind, self) | {
            "decay_rate": self.decay_rate, "dwell": self.dwell, "exact": self.exact, "margins": self.margins,
            "P": {m: as_lists(P) for m, P in self.P.items()},
            "P_common": None if self.P_common is None else as_lists(self.P_common),
            "P_nodes": None if self.P_nodes is None else {m: [as_lists(X) for X in v] for m, v in self.P_nodes.items()},
            "multipliers": {k: as_lists(v) for k, v in self.multipliers.items()},
            "history": [dict(h) for h in self.history],
        }


def lmi_failure(kind: str, verdict: Verdict, solver: str | None, status: SolverStatus | None, message: str,
                history=()) -> LmiResult:
    """An :class:`LmiResult` without a certificate (empty P and margins)."""
    return LmiResult(kind, verdict, solver, status, {}, None, None, {}, None, message, history=tuple(history))


# ----------------------------------------------------------------------- common function


def _feasible_common(sys_s: SwitchedSystem, beta: float, solver: str):
    modes, trans = representatives(sys_s)
    if sys_s.embeddings is None:
        n = sys_s.dim(sys_s.modes[0])
        X = symmetric_unknown(n, None)
        P = {m: X for m in sys_s.modes}
        needs_pd = not any(is_hurwitz(sys_s.A[m][0]) for m in sys_s.modes)
    else:
        N = next(iter(sys_s.embeddings.values())).shape[0]
        X = symmetric_unknown(N, None if sys_s.symmetry is None else sys_s.symmetry.common)
        P = {m: Phi.T @ X @ Phi for m, Phi in sys_s.embeddings.items()}
        needs_pd = not any(is_hurwitz(sys_s.A[m][0]) and np.linalg.matrix_rank(Phi) == N
                           for m, Phi in sys_s.embeddings.items())
    cons, mult = flow_constraints(sys_s, P, modes, beta)
    if needs_pd:
        cons.append(symmetric_part(X) >> np.eye(X.shape[0]))
    for i, j in trans:
        G = sys_s.resets[(i, j)]
        cons.append(symmetric_part(G.T @ P[j] @ G - P[i]) << 0)
    status = solve(cp.Problem(cp.Minimize(0), cons), solver)
    if X.value is None:
        return status, None, None
    return status, (X.value + X.value.T) / 2, multiplier_values(mult)


def common_lyapunov(system: SwitchedSystem, *, beta_tol: float = 1e-3, exact: bool = False,
                    progress: Progress = None, solvers: tuple[str, ...] = SOLVERS,
                    hint: float | None = None) -> LmiResult:
    """The common quadratic Lyapunov function with the largest decay rate (module docstring).

    The first trial (beta = 0) falls back along ``solvers``; the search on beta (on the grid of
    ``beta_tol``, relative, below the modes' smallest decay -max Re lambda(A); bracketed from
    ``hint`` when given: :mod:`hybridwalk.switched.bisection`) then stays with the solver whose
    answer passed the check. ``history``: the first trial's attempts and the trials that decide
    the rate (the same with or without a hint).

    >>> a = np.array([[-1.0, 1.0], [-1.0, -1.0]])          # sym part -I: P = I, decay rate 1
    >>> r = common_lyapunov(SwitchedSystem({"a": (a,), "b": (a.T,)}, {}), beta_tol=1e-2)
    >>> r.verdict, round(r.decay_rate, 1)
    ('certified', 1.0)
    >>> a1, a2 = np.array([[-0.1, 1.0], [-2.0, -0.1]]), np.array([[-0.1, 2.0], [-1.0, -0.1]])
    >>> common_lyapunov(SwitchedSystem({"a1": (a1,), "a2": (a2,)}, {})).verdict  # each stable; switching diverges
    'not_found'
    """
    if system.embeddings is None and len({system.dim(m) for m in system.modes}) != 1:
        raise ValueError("a common Lyapunov function needs all modes in one state space (or embeddings)")
    # one scaling for every mode: the common X of the balanced system is then one P (a symmetric
    # system without embeddings keeps its per-mode scalings, which the symmetry ties together)
    scales, common = balancing_scales(system if system.symmetry is not None else common_space(system))
    sys_s = scaled_system(system, scales, common)

    def unscaled(X):
        if system.embeddings is None:
            Pm = unscale(X, scales[system.modes[0]])
            return {m: Pm for m in system.modes}, None
        Pc = unscale(X, common)
        return {m: Phi.T @ Pc @ Phi for m, Phi in system.embeddings.items()}, Pc

    history: list[dict] = []

    def attempt(beta: float, solver: str) -> Attempt:
        status, X, mult = _feasible_common(sys_s, beta, solver)
        found = None
        if X is not None:
            P, Pc = unscaled(X)
            mult = expand_multipliers(system, mult)
            check = verify(system, P, decay_rate=beta, multipliers=mult, exact=exact)
            found = (P, Pc, mult, check) if check.ok else None
        history.append({"decay_rate": beta, "solver": solver, "status": status,
                        "outcome": "certified" if found else "not certified"})
        return Attempt(solver, status, X is not None, found)

    attempts = first_verified(lambda solver: attempt(0.0, solver), solvers, final={"infeasible"})
    last = attempts[-1]
    if last.certificate is None:
        if not last.answered and last.status == "infeasible":
            return lmi_failure("common", "not_found", last.solver, last.status,
                               f"no common quadratic Lyapunov function: {last.solver} reports {last.status}", history)
        return lmi_failure("common", exhausted_verdict(attempts), last.solver, last.status,
                           f"no verified common Lyapunov function (last solver status {last.status})", history)
    solver = last.solver
    hi = min(-float(np.linalg.eigvals(A).real.max()) for m in sys_s.modes for A in sys_s.A[m])
    first = len(history)
    records: dict[float, list[dict]] = {}

    def decide(beta: float) -> tuple[bool, Attempt]:
        if progress:
            progress(f"common decay rate {beta:.4g} 1/s")
        start = len(history)
        trial = fresh_if_rejected(lambda: attempt(beta, solver))
        records[beta] = history[start:]
        return trial.certificate is not None, trial

    # decay rates from hard to easy: the grid of beta_tol below hi, descending, then 0 (certified above)
    points = ([] if hi <= 0 else candidates(0.0, hi, beta_tol)[-2::-1]) + [0.0]
    edge = lowest_certified(points, decide, hint, top=(True, last))
    history = history[:first] + [r for b, _ in edge.deciding() if b != 0.0 for r in records[b]]
    lo, best = edge.value, edge.result
    P, Pc, mult, check = best.certificate
    return LmiResult("common", "certified", solver, best.status, P, lo, None, check.margins, check.exact,
                     check.message, P_common=Pc, multipliers=mult, history=tuple(history))


# -------------------------------------------------------------------------- one mode alone


def mode_lyapunov(system: SwitchedSystem, mode: str, *, exact: bool = False,
                  solvers: tuple[str, ...] = SOLVERS) -> LmiResult:
    """A quadratic Lyapunov function of one mode's inclusion (all vertices, the S-procedure for
    the uncertainty), then the largest decay rate beta certified *for that P* (an SDP in the
    multipliers and beta only; not maximised over P). Solvers in the order ``solvers``."""
    sub = SwitchedSystem({mode: system.A[mode]}, {},
                         {mode: system.uncertainty[mode]} if mode in system.uncertainty else {})
    scales, _ = balancing_scales(sub)
    sys_s = scaled_system(sub, scales, None)

    def attempt(solver: str) -> Attempt:
        X = symmetric_unknown(sub.dim(mode), None)
        cons, mult = flow_constraints(sys_s, {mode: X}, [mode], 0.0)
        status = solve(cp.Problem(cp.Minimize(0), cons), solver)
        if X.value is None:
            return Attempt(solver, status, False)
        P = {mode: unscale((X.value + X.value.T) / 2, scales[mode])}
        beta, lam = _decay_for(sys_s, mode, (X.value + X.value.T) / 2, solver)
        for b, m_ in ((beta, lam), (0.0, multiplier_values(mult))):
            if m_ is None:
                continue
            check = verify(sub, P, decay_rate=b, multipliers=m_, exact=exact)
            if check.ok:
                return Attempt(solver, status, True, LmiResult("mode", "certified", solver, status, P, b, None,
                                                               check.margins, check.exact, check.message,
                                                               multipliers=m_))
        return Attempt(solver, status, True)

    attempts = first_verified(attempt, solvers, final={"infeasible"})
    last = attempts[-1]
    if last.certificate is not None:
        return last.certificate
    if not last.answered and last.status == "infeasible":
        return lmi_failure("mode", "not_found", last.solver, last.status, f"{mode}: no quadratic Lyapunov function "
                           f"of the inclusion ({last.solver} reports {last.status})")
    return lmi_failure("mode", exhausted_verdict(attempts), last.solver, last.status,
                       f"{mode}: no verified quadratic Lyapunov function (last status {last.status})")


def _decay_for(sys_s: SwitchedSystem, mode: str, P: np.ndarray, solver: str):
    """max beta with the flow LMIs of ``mode`` at fixed P (linear in beta and the multipliers);
    returned 10 % inside the optimum so the check has room."""
    beta = cp.Variable()
    cons, mult = [], {}
    unc = sys_s.uncertainty.get(mode)
    for v, A in enumerate(sys_s.A[mode]):
        lam = cp.Variable(unc[0].shape[1], nonneg=True) if unc is not None else None
        top = A.T @ P + P @ A + 2 * beta * P
        if unc is not None:
            B, C = unc
            blk = cp.bmat([[top + C.T @ cp.diag(lam) @ C, P @ B], [B.T @ P, -cp.diag(lam)]])
            mult[f"lyapunov[{mode}][{v}]"] = lam
        else:
            blk = top
        cons.append((blk + blk.T) / 2 << 0)
    solve(cp.Problem(cp.Maximize(beta), cons), solver)
    if beta.value is None or not beta.value > 0:
        return 0.0, None
    b = 0.9 * float(beta.value)
    if unc is None:
        return b, {}
    # re-solve the multipliers at the backed-off rate, maximising the margin
    t = cp.Variable()
    cons, mult = [], {}
    for v, A in enumerate(sys_s.A[mode]):
        lam = cp.Variable(unc[0].shape[1], nonneg=True)
        B, C = unc
        blk = cp.bmat([[A.T @ P + P @ A + 2 * b * P + C.T @ cp.diag(lam) @ C, P @ B], [B.T @ P, -cp.diag(lam)]])
        cons.append((blk + blk.T) / 2 << -t * np.eye(blk.shape[0]))
        mult[f"lyapunov[{mode}][{v}]"] = lam
    cons.append(t <= 1.0)
    solve(cp.Problem(cp.Maximize(t), cons), solver)
    if t.value is None:
        return 0.0, None
    return b, multiplier_values(mult)
