"""The one SDP layer of the switched searches: solving, the solver fallback, balancing, unknowns.

* **Solving** (:func:`solve`): cvxpy with Clarabel or SCS; the solver's status in the small
  vocabulary :data:`SolverStatus` ("solved", "inaccurate", "infeasible", "infeasible_inaccurate",
  "solver_error"). A status of "inaccurate" is never a certificate by itself: nothing is accepted
  without the independent check (:mod:`hybridwalk.switched.check`).
* **Fallback** (:func:`first_verified`): the solvers are tried in the order given (``solvers``,
  default :data:`SOLVERS`: Clarabel, then SCS), the next one when the previous gave no answer or
  an answer that failed the check, until one answer passes the check or a solver's status is
  final (infeasible). :func:`exhausted_verdict` names the outcome when none passed, in the
  verdict vocabulary of :mod:`hybridwalk.verdicts`.
* **Balancing** (:func:`balancing_scales`, :func:`scaled_system`, :func:`unscale`): states are
  balanced (x = D z, D diagonal, powers of 2 so the change of variables is exact) before the LMIs,
  and certificates are returned in the original coordinates: P = D^-1 P~ D^-1.
* **Unknowns** (:func:`symmetric_unknown`, :func:`modewise_unknowns`, :func:`flow_constraints`):
  symmetric matrices, invariant under a :class:`hybridwalk.switched.systems.Symmetry` when the
  system has one (S P S^T = P, on an orthonormal basis of the invariant subspace), and the flow
  LMIs of :func:`hybridwalk.switched.blocks.flow_conditions`, normalised to block <= -I.
"""

from __future__ import annotations

import functools
import warnings
from collections.abc import Collection
from dataclasses import dataclass
from typing import Any, Callable, Generic, Literal, TypeVar

import cvxpy as cp
import numpy as np
import scipy.linalg

from cvxpy.reductions.solution import Solution

from hybridwalk.switched.blocks import flow_conditions, lyapunov_block
from hybridwalk.switched.cache import current as current_cache
from hybridwalk.switched.cache import CacheMiss, fresh_if_rejected, problem_key, solving_refused
from hybridwalk.switched.systems import SwitchedSystem, Symmetry
from hybridwalk.verdicts import Verdict

__all__ = ["SOLVERS", "SCS_OPTIONS", "CLARABEL_OPTIONS", "solver_options", "SolverStatus", "INFEASIBLE", "EVERY_STATUS", "Progress", "solve", "Attempt",
           "first_verified", "exhausted_verdict", "balancing_scales", "scaled_system", "unscale", "common_space",
           "invariant_basis", "symmetric_unknown", "symmetric_part", "modewise_unknowns", "is_hurwitz",
           "flow_constraints", "expand_multipliers", "multiplier_values", "record_head"]

#: The default solver order: Clarabel first, SCS as the fallback when Clarabel fails or its answer fails the check.
SOLVERS: tuple[str, ...] = ("CLARABEL", "SCS")
#: SCS settings of the fallback (first-order: a cap on iterations keeps it bounded in time).
SCS_OPTIONS = {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iters": 20_000}
#: Clarabel settings: one thread (on 2 shared cores its threads mostly wait on each other:
#: 13.5 s against 17.6 s per robust dwell SDP, issue 12; and the answer does not depend on the
#: machine's core count). Independent SDPs run in worker processes instead.
CLARABEL_OPTIONS = {"max_threads": 1}

SolverStatus = Literal["solved", "inaccurate", "infeasible", "infeasible_inaccurate", "solver_error"]
#: The statuses that say the problem has no solution (the solver's word, not a proof).
INFEASIBLE: frozenset[str] = frozenset({"infeasible", "infeasible_inaccurate"})
#: Every status: as ``final`` of :func:`first_verified`, a solver without an answer ends the search.
EVERY_STATUS: frozenset[str] = frozenset({"solved", "inaccurate", "infeasible", "infeasible_inaccurate", "solver_error"})
_FROM_CVXPY: dict[str, SolverStatus] = {"optimal": "solved", "optimal_inaccurate": "inaccurate",
                                        "infeasible": "infeasible", "infeasible_inaccurate": "infeasible_inaccurate",
                                        "unbounded": "solver_error"}

Progress = Callable[[str], None] | None
T = TypeVar("T")


def _check_solvers(solvers: tuple[str, ...]) -> None:
    unknown = [s for s in solvers if s not in SOLVERS]
    if unknown or not solvers:
        raise ValueError(f"solvers must be among {SOLVERS}, got {solvers}")


def solver_options(solver: str) -> dict[str, Any]:
    """The options ``solver`` is called with (:data:`CLARABEL_OPTIONS`, :data:`SCS_OPTIONS`)."""
    return dict(SCS_OPTIONS if solver == "SCS" else CLARABEL_OPTIONS)


def solve(problem: cp.Problem, solver: str) -> SolverStatus:
    """Solve with ``solver`` ("CLARABEL" with :data:`CLARABEL_OPTIONS` or "SCS" with
    :data:`SCS_OPTIONS`); the status in :data:`SolverStatus` (an unknown one or an exception ->
    "solver_error"). cvxpy's "may be inaccurate" warnings are silenced: the status says it, and
    nothing is accepted without the independent check anyway.

    With a :class:`hybridwalk.switched.cache.SolveCache` in use, the problem is looked up first
    (:func:`hybridwalk.switched.cache.problem_key`, before cvxpy compiles it): a hit sets the
    variables (re-verified by the caller like a fresh answer), a miss is compiled, solved and kept
    (inside :func:`hybridwalk.switched.cache.hits_only` a miss raises
    :class:`hybridwalk.switched.cache.CacheMiss` instead)."""
    _check_solvers((solver,))
    cache = current_cache()
    const = cp.SCS if solver == "SCS" else cp.CLARABEL
    options = solver_options(solver)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            key = None
            vars_ = problem.variables()
            if cache is not None:
                key = problem_key(problem, solver, options)
                found = cache.lookup(key, [v.shape for v in vars_])
                if found is not None:
                    status, values = found
                    primal = {v.id: val for v, val in zip(vars_, values) if val is not None}
                    problem.unpack(Solution(status, 0.0, primal if status in cp.settings.SOLUTION_PRESENT else {},
                                            {}, {}))
                    return _FROM_CVXPY.get(problem.status, "solver_error")
            if solving_refused():
                raise CacheMiss(key)
            data, chain, inverse = problem.get_problem_data(const)
            raw = chain.solve_via_data(problem, data, False, False, options)
            problem.unpack_results(raw, chain, inverse)
    except (cp.error.SolverError, ArithmeticError, ValueError):
        return "solver_error"
    if key is not None:
        values = [None if v.value is None else np.asarray(v.value, float) for v in vars_]
        if all(x is None or np.all(np.isfinite(x)) for x in values):
            cache.store(key, problem.status, values)
    return _FROM_CVXPY.get(problem.status, "solver_error")


# ------------------------------------------------------------------------ the fallback


@dataclass(frozen=True)
class Attempt(Generic[T]):
    """One solver's try: its status, whether it returned an answer, and the answer when it passed
    the independent check (``certificate``, else None)."""

    solver: str
    status: SolverStatus
    answered: bool
    certificate: T | None = None


def first_verified(attempt: Callable[[str], Attempt[T]], solvers: tuple[str, ...],
                   final: Collection[str] = INFEASIBLE) -> tuple[Attempt[T], ...]:
    """The one solver fallback loop: ``attempt(solver)`` for each solver in order until an
    attempt's answer passed the check (its ``certificate`` is set) or an attempt without an answer
    has a status in ``final`` (the solver reports the problem infeasible: trying another solver
    would not make that a certificate). Every attempt made, in order; the last one decides:
    verified, final (``not last.answered and last.status in final``) or, when neither, the
    solvers are exhausted (:func:`exhausted_verdict`)."""
    _check_solvers(solvers)
    tried = []
    for solver in solvers:
        a = fresh_if_rejected(lambda: attempt(solver))
        tried.append(a)
        if a.certificate is not None or (not a.answered and a.status in final):
            break
    return tuple(tried)


def exhausted_verdict(attempts: tuple[Attempt, ...]) -> Verdict:
    """The verdict when no attempt passed the check: "check_failed" if some solver returned an
    answer (which the check rejected), "not_found" if the last solver reports the problem
    infeasible, else "solver_error" (no solver gave an answer)."""
    if any(a.answered for a in attempts):
        return "check_failed"
    if attempts and attempts[-1].status in INFEASIBLE:
        return "not_found"
    return "solver_error"


# ------------------------------------------------------------------------------ balancing


def _pow2(x: np.ndarray) -> np.ndarray:
    return 2.0 ** np.round(np.log2(np.asarray(x, float)))


def balancing_scales(system: SwitchedSystem) -> tuple[dict[str, np.ndarray], np.ndarray | None]:
    """Diagonal scalings D_i (x_i = D_i z_i), powers of 2 (exact), from scipy's matrix_balance of
    sum |A| per mode; made symmetric under the system's symmetry, and consistent with the
    embeddings (a common-space scaling D_c balanced on the embedded modes, D_i read from it)."""
    sym = system.symmetry
    scales = {}
    for m, vertices in system.A.items():
        total = sum(np.abs(A) for A in vertices)
        if m in system.uncertainty:
            B, C = system.uncertainty[m]
            total = total + np.abs(B) @ np.abs(C)
        _, (s, _) = scipy.linalg.matrix_balance(total + 1e-300, permute=False, separate=True)
        scales[m] = np.asarray(s, float)
    if sym is not None:  # geometric mean over the orbit (S maps coordinates to coordinates)
        scales = {m: np.sqrt(scales[m] * np.abs(sym.maps[m]).T @ scales[sym.modes[m]]) for m in scales}
    common = None
    if system.embeddings is not None:
        N = next(iter(system.embeddings.values())).shape[0]
        logs, weight = np.zeros(N), np.zeros(N)
        for m, Phi in system.embeddings.items():
            W = np.abs(Phi)
            logs += W @ np.log2(scales[m])
            weight += W.sum(axis=1)
        common = 2.0 ** np.round(logs / np.maximum(weight, 1e-300))
        for m, Phi in system.embeddings.items():  # D_i from D_c: exact when Phi has one block per row
            W = np.abs(Phi)
            scales[m] = 2.0 ** np.round((W.T @ np.log2(common)) / np.maximum(W.sum(axis=0), 1e-300))
    return {m: _pow2(s) for m, s in scales.items()}, common


def scaled_system(system: SwitchedSystem, scales: dict[str, np.ndarray], common: np.ndarray | None) -> SwitchedSystem:
    """The system in balanced coordinates z_i = D_i^-1 x_i (common space: D_c^-1)."""
    D = {m: np.diag(s) for m, s in scales.items()}
    Di = {m: np.diag(1 / s) for m, s in scales.items()}
    A = {m: tuple(Di[m] @ V @ D[m] for V in vs) for m, vs in system.A.items()}
    G = {(i, j): Di[j] @ Gm @ D[i] for (i, j), Gm in system.resets.items()}
    U = {m: (Di[m] @ B, C @ D[m]) for m, (B, C) in system.uncertainty.items()}
    E = None
    if system.embeddings is not None and common is not None:
        E = {m: np.diag(1 / common) @ Phi @ D[m] for m, Phi in system.embeddings.items()}
    sym = system.symmetry
    if sym is not None:  # the maps permute coordinates; conjugate them by the scalings
        sym = Symmetry(sym.modes, {m: Di[sym.modes[m]] @ S @ D[m] for m, S in sym.maps.items()},
                       None if sym.common is None or E is None else np.diag(1 / common) @ sym.common @ np.diag(common))
    return SwitchedSystem(A, G, U, E, sym)


def unscale(P: np.ndarray, s: np.ndarray) -> np.ndarray:
    """P in x from P~ in z = D^-1 x: P = D^-1 P~ D^-1 (exact: D is a power of 2)."""
    return P / s[:, None] / s[None, :]


def common_space(system: SwitchedSystem) -> SwitchedSystem:
    """The system with identity embeddings (and no symmetry) when it has no embeddings, so that
    :func:`balancing_scales` gives every mode the same scaling; else the system itself."""
    if system.embeddings is not None:
        return system
    return SwitchedSystem(system.A, system.resets, system.uncertainty,
                          {m: np.eye(system.dim(m)) for m in system.modes}, None)


# ------------------------------------------------------------------------------ unknowns


def invariant_basis(S: np.ndarray) -> np.ndarray:
    """Orthonormal basis (n^2 x d) of vec of the symmetric matrices with S P S^T = P (read-only;
    computed once per S: every trial of a search asks again for the same S)."""
    S = np.ascontiguousarray(S, float)
    return _invariant_basis(S.shape[0], S.tobytes())


@functools.lru_cache(maxsize=64)
def _invariant_basis(n: int, data: bytes) -> np.ndarray:
    S = np.frombuffer(data, float).reshape(n, n)
    cols = []
    for i in range(n):
        for j in range(i, n):
            E = np.zeros((n, n))
            E[i, j] = E[j, i] = 1.0
            cols.append(((E + S @ E @ S.T) / 2).ravel())
    U, s, _ = np.linalg.svd(np.array(cols).T, full_matrices=False)
    Q = U[:, s > 1e-9 * s[0]]
    Q.setflags(write=False)
    return Q


def symmetric_unknown(n: int, S: np.ndarray | None) -> Any:
    """A symmetric cvxpy unknown, invariant under S (S P S^T = P) when S is not the identity."""
    if S is None or np.array_equal(S, np.eye(n)):
        return cp.Variable((n, n), symmetric=True)
    Q = invariant_basis(S)
    X = cp.reshape(Q @ cp.Variable(Q.shape[1]), (n, n), order="C")
    return (X + X.T) / 2


def symmetric_part(M: Any) -> Any:
    """(M + M^T) / 2 of a matrix or a cvxpy expression."""
    return (M + M.T) / 2


def modewise_unknowns(system: SwitchedSystem, modes: list[str]) -> dict[str, Any]:
    """P_m for every mode: an unknown for each representative, its mirror image for the rest."""
    sym = system.symmetry
    P = {}
    for m in modes:
        fixed = sym is not None and sym.modes[m] == m
        P[m] = symmetric_unknown(system.dim(m), sym.maps[m] if fixed else None)
        if sym is not None and sym.modes[m] != m:
            S = sym.maps[m]
            P[sym.modes[m]] = S @ P[m] @ S.T
    return P


def is_hurwitz(A: np.ndarray) -> bool:
    """Every eigenvalue of A in the open left half-plane (float)."""
    return bool(np.linalg.eigvals(A).real.max() < 0)


def flow_constraints(system: SwitchedSystem, P: dict | None, modes: list[str], beta: float,
                     nodes: dict | None = None, dwell: dict[str, float] | None = None,
                     rates: dict | None = None) -> tuple[list, dict]:
    """cvxpy constraints (normalised: block <= -I) and multiplier variables of the flow LMIs
    (:func:`hybridwalk.switched.blocks.flow_conditions`, ``rates`` = 1 / dwell as Parameters);
    P_m >= I where the flow LMI does not imply P_m > 0 (A not Hurwitz)."""
    cons, mult = [], {}
    for f in flow_conditions(system, modes, P, beta, dwell, nodes, {}, rates):
        lam = cp.Variable(f.unc[0].shape[1], nonneg=True) if f.unc is not None else None
        blk = lyapunov_block(f.A, f.P, f.unc, lam, f.beta, f.Pdot, bmat=cp.bmat, diag=cp.diag)
        cons.append(symmetric_part(blk) << -np.eye(blk.shape[0]))
        if lam is not None:
            mult[f.name] = lam
    for m in modes:
        if not is_hurwitz(system.A[m][0]):  # P > 0 is implied by the flow LMI only for a Hurwitz A
            for X in (nodes[m] if nodes is not None else (P[m],)):
                cons.append(symmetric_part(X) >> np.eye(system.dim(m)))
    return cons, mult


def expand_multipliers(system: SwitchedSystem, mult: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Multipliers of mirror-image blocks: the same values (the blocks are congruent)."""
    sym = system.symmetry
    out = dict(mult)
    if sym is None:
        return out
    for name, lam in mult.items():
        head, rest = name.split("[", 1)
        m, tail = rest.split("]", 1)
        out.setdefault(f"{head}[{sym.modes[m]}]{tail}", lam)
    return out


def multiplier_values(mult: dict[str, Any]) -> dict[str, np.ndarray]:
    """The solver's multiplier values, clipped at 0 (a multiplier must be >= 0 for the check)."""
    return {k: np.maximum(np.asarray(v.value, float).ravel(), 0.0) for k, v in mult.items()}



def record_head(kind: str, result: Any) -> dict[str, Any]:
    """The first keys of every search result's record: kind, verdict, solver, solver status, message."""
    return {"kind": kind, "verdict": result.verdict, "solver": result.solver, "solver_status": result.solver_status,
            "message": result.message}
