"""Lyapunov certificates for switched linear systems with resets, by LMIs (cvxpy + Clarabel).

A switched system (:class:`SwitchedSystem`) is a set of modes i, each with state dimension n_i,
vertex matrices A_i^(v) and optionally a structured uncertainty,

    x' = (A_i^(v) + B_i diag(delta(t)) C_i) x,      |delta_k(t)| <= 1, delta measurable,

(a linear differential inclusion: for every fixed delta the matrix is affine in delta, so its
range over the box is the polytope spanned by the 2^k sign patterns), and resets
x_j(t+) = G_ij x_i(t-) for the allowed transitions i -> j (docs/design.md §7). Searches:

* :func:`common_lyapunov`: one P > 0 with He(P_i A_i) + 2 beta P_i < 0 for every vertex (and
  every delta, by the S-procedure below) and G^T P_j G <= P_i for every reset, where
  P_i = Phi_i^T P Phi_i when the modes live in a common space through embeddings Phi_i
  (``embeddings``), else P_i = P. Stability under arbitrary switching, with the largest decay rate
  beta found by bisection.
* :func:`common_infeasibility`: the converse, a certificate that *no* common quadratic function
  exists (theorem of alternatives; :mod:`hybridwalk.switched.check` states the two forms it proves).
  The dual SDP, in balanced coordinates,

      maximise t - w sum_ij tr W_ij  over Z_iv >= 0, W_ij >= 0, t <= 1
      subject to  M(Z, W) >= t I,  sum_iv tr Z_iv = 1,

  (M the adjoint matrix of :func:`hybridwalk.switched.check.adjoint`, one Z per mode and vertex, one W
  per reset; the small weight w keeps the reset multipliers bounded where they do not matter).
  Without the weight and the cap, its optimum t* is (by SDP duality) the smallest s for which some
  P >= 0, tr P = 1, has He(P_i A_i) <= s I and G^T P_j G <= P_i: t* > 0 is exactly the robust
  infeasibility that a rounded dual can prove (t* <= 0: "not_found", a CQLF may exist).
  The solver's Z, W are made PSD (eigenvalues clipped at 0, plus 1e-9 lambda_max I, so rounding
  cannot spoil it), mapped back to the original coordinates (Z = D_i Z~ D_i, exact with powers
  of 2) and re-checked there by :func:`hybridwalk.switched.check.verify_infeasibility`, exactly.
* :func:`mode_lyapunov`: one mode alone, the same inequality (quadratic stability of the mode's
  inclusion), with the decay rate certified for the returned P.
* :func:`dwell_time`: Geromel and Colaneri (2006), with resets: P_i > 0, He(P_i A_i) < 0 and
  exp(A_i^T T_i) G_ij^T P_j G_ij exp(A_i T_i) - P_i < 0 for every transition; then every
  switching signal that stays at least T_i in mode i is globally exponentially stable. Uniform
  T* by bisection, then mode-dependent T_i by bisection mode by mode; :func:`min_dwell` lowers
  one mode's T_i with the others held at given values; :func:`dwell_certificate` checks given
  dwell times. One matrix per mode, no uncertainty (exp is not convex in A).
* :func:`robust_dwell`: the same question for uncertain modes, with P_i(t) piecewise linear on
  [0, T_i] (K segments, then constant; Allerhand and Shaked 2011): P_i(t)' + He(P_i(t) A) < 0 at
  both ends of every segment and for every delta (affine in t and in A, so the end points and the
  S-procedure cover the segment and the polytope), G_ij^T P_j(0) G_ij <= P_i(T_i). Then
  V = x^T P_sigma(t - t_k) x never increases, so dwell times >= T_i are stable. Checked at given
  dwell times (one SDP; it is too large to bisect within the time budget).
* :func:`invariant_ellipsoid`: for x' = A x + B d, |d_k| <= 1 and a given P: alpha and mu >= 0
  with [[He(P A) + alpha P, P B], [B^T P, -diag(mu)]] <= 0, so V' <= -alpha V + sum(mu) and
  {V <= sum(mu) / alpha} is invariant. :func:`rate_ellipsoid` searches the ellipsoid itself
  (in Q = P^-1, where the joint bounds sqrt(Q_kk) are linear) to bound chosen coordinates.

S-procedure for the uncertainty: with z = C x and p = diag(delta) z, |p_k| <= |z_k|, so for
multipliers lambda_k >= 0 the block

    [[He(P A) + 2 beta P + C^T diag(lambda) C,  P B], [B^T P, -diag(lambda)]]  < 0

implies x^T (He(P (A + B diag(delta) C)) + 2 beta P) x < 0 for every x != 0 and every delta in
the box, time-varying or not. It is one LMI of size n + k instead of 2^k vertex LMIs.

The solver only proposes: every returned certificate is re-checked by :func:`verify`
(:mod:`hybridwalk.switched.check`, which defines the systems and the checks and never imports
cvxpy), in floating point with explicit margins (largest eigenvalue of each LMI block) and, on request, exactly
(rational LDL^T of each block with python-flint's fmpq; exp(A T) enclosed by arb_mat.exp in ball
arithmetic at 128 bits, never taken from scipy). A solver status of "optimal_inaccurate" is
never a certificate by itself; when the check fails, the search is retried with the fallback
solver (SCS), and a certificate that still fails its check is reported as not found, with the
reason. "infeasible" is reported with the solver's status. States are balanced (x = D z, D
diagonal, powers of 2 so the change of variables is exact) before the LMIs, and certificates
are returned in the original coordinates. A :class:`Symmetry` of the system (e.g. the mirror
LSS <-> RSS) lets the search look for an invariant certificate only, which is no loss (the
average of a certificate and its mirror image is one) and halves the LMIs; the check is always
run on the full system.
"""

from __future__ import annotations

import contextlib
import dataclasses
import warnings
from dataclasses import dataclass, field
from typing import Callable

import cvxpy as cp
import flint
import numpy as np
import scipy.linalg

from hybridwalk.bounds.exact import to_fmpq
from hybridwalk.switched.check import (ARB_PREC, SwitchedSystem, Symmetry, _fmpq_mat, _fmpq_negative, _flow_conditions,
                        _dwell_matrix, _lyapunov_block, adjoint, flow_vertices, lmi_blocks, verify,
                        verify_infeasibility)

__all__ = ["SwitchedSystem", "Symmetry", "LmiResult", "common_lyapunov", "DualResult", "common_infeasibility",
           "verify_infeasibility", "mode_lyapunov", "dwell_time", "min_dwell",
           "dwell_certificate", "robust_dwell", "robust_min_dwell", "solver_order", "invariant_ellipsoid", "RateEllipsoid",
           "rate_ellipsoid", "rate_ellipsoid_exact", "ellipsoid_margin", "ellipsoid_exact", "verify", "lmi_blocks", "SOLVERS", "ARB_PREC"]

_FROM_CVXPY = {"optimal": "solved", "optimal_inaccurate": "inaccurate", "infeasible": "infeasible",
               "infeasible_inaccurate": "infeasible_inaccurate", "unbounded": "solver_error"}
#: Solver order: Clarabel first, SCS as the fallback when Clarabel fails or its answer fails the check.
SOLVERS = ("CLARABEL", "SCS")
_ORDER = [SOLVERS]


@contextlib.contextmanager
def solver_order(*solvers: str):
    """Use another solver order inside the block (benchmarks: ``with solver_order("SCS"):``)."""
    unknown = [s for s in solvers if s not in SOLVERS]
    if unknown or not solvers:
        raise ValueError(f"solvers must be among {SOLVERS}, got {solvers}")
    _ORDER.append(tuple(solvers))
    try:
        yield
    finally:
        _ORDER.pop()


def _solvers() -> tuple[str, ...]:
    return _ORDER[-1]
#: Strictness of the dwell-time reset LMIs in balanced coordinates (block <= -DWELL_EPS I).
DWELL_EPS = 1e-7
#: SCS settings of the fallback (first-order: a cap on iterations keeps it bounded in time).
SCS_OPTIONS = {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iters": 20_000}

Progress = Callable[[str], None] | None


@dataclass(frozen=True)
class LmiResult:
    """A certificate (verdict "certified") or an honest failure with the reason.

    verdict     : "certified", "not_found" (the solver proved infeasibility, or no verified
                  certificate exists within the search range), "check_failed" (the solver's
                  answer did not pass the independent check) or "solver_error"
    P           : mode -> Lyapunov matrix (the same matrix for every mode of a common one,
                  Phi_i^T P Phi_i with embeddings); for :func:`robust_dwell`, P_i(T_i)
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
    verdict: str
    solver: str | None
    solver_status: str | None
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


def _failure(kind: str, verdict: str, solver, status, message: str, history=()) -> LmiResult:
    return LmiResult(kind, verdict, solver, status, {}, None, None, {}, None, message, history=tuple(history))


# ------------------------------------------------------------------------------ balancing


def _pow2(x: np.ndarray) -> np.ndarray:
    return 2.0 ** np.round(np.log2(np.asarray(x, float)))


def _scales(system: SwitchedSystem) -> tuple[dict[str, np.ndarray], np.ndarray | None]:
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


def _scaled(system: SwitchedSystem, scales: dict[str, np.ndarray], common: np.ndarray | None) -> SwitchedSystem:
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


def _unscale(P: np.ndarray, s: np.ndarray) -> np.ndarray:
    """P in x from P~ in z = D^-1 x: P = D^-1 P~ D^-1 (exact: D is a power of 2)."""
    return P / s[:, None] / s[None, :]


# ------------------------------------------------------------------ solving and unknowns


def _solve(problem: cp.Problem, solver: str) -> str:
    """Solve; the status in the small vocabulary of ``_FROM_CVXPY`` (unknown -> solver_error).
    cvxpy's "may be inaccurate" warnings are silenced: the status says it, and nothing is
    accepted without the independent check anyway."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            if solver == "SCS":
                problem.solve(solver=cp.SCS, **SCS_OPTIONS)
            else:
                problem.solve(solver=cp.CLARABEL)
    except (cp.error.SolverError, ArithmeticError, ValueError):
        return "solver_error"
    return _FROM_CVXPY.get(problem.status, "solver_error")


def _invariant_basis(S: np.ndarray) -> np.ndarray:
    """Orthonormal basis (n^2 x d) of vec of the symmetric matrices with S P S^T = P."""
    n = len(S)
    cols = []
    for i in range(n):
        for j in range(i, n):
            E = np.zeros((n, n))
            E[i, j] = E[j, i] = 1.0
            cols.append(((E + S @ E @ S.T) / 2).ravel())
    U, s, _ = np.linalg.svd(np.array(cols).T, full_matrices=False)
    return U[:, s > 1e-9 * s[0]]


def _sym_unknown(n: int, S: np.ndarray | None):
    """A symmetric cvxpy unknown, invariant under S (S P S^T = P) when S is not the identity."""
    if S is None or np.array_equal(S, np.eye(n)):
        return cp.Variable((n, n), symmetric=True)
    Q = _invariant_basis(S)
    X = cp.reshape(Q @ cp.Variable(Q.shape[1]), (n, n), order="C")
    return (X + X.T) / 2


def _representatives(system: SwitchedSystem) -> tuple[list[str], list[tuple[str, str]]]:
    """Modes and transitions up to the symmetry (all of them without one)."""
    sym = system.symmetry
    modes, trans = [], []
    for m in system.modes:
        if sym is None or sym.modes[m] not in modes:
            modes.append(m)
    for key in system.resets:
        if sym is None or (sym.modes[key[0]], sym.modes[key[1]]) not in trans:
            trans.append(key)
    return modes, trans


def _modewise_unknowns(system: SwitchedSystem, modes: list[str]) -> dict:
    """P_m for every mode: an unknown for each representative, its mirror image for the rest."""
    sym = system.symmetry
    P = {}
    for m in modes:
        fixed = sym is not None and sym.modes[m] == m
        P[m] = _sym_unknown(system.dim(m), sym.maps[m] if fixed else None)
        if sym is not None and sym.modes[m] != m:
            S = sym.maps[m]
            P[sym.modes[m]] = S @ P[m] @ S.T
    return P


def _hurwitz(A: np.ndarray) -> bool:
    return bool(np.linalg.eigvals(A).real.max() < 0)


def _flow_constraints(system, P, modes, beta, nodes=None, dwell=None):
    """cvxpy constraints (normalised: block <= -I) and multiplier variables of the flow LMIs."""
    cons, mult = [], {}
    for f in _flow_conditions(system, modes, P, beta, dwell, nodes, {}):
        lam = cp.Variable(f.unc[0].shape[1], nonneg=True) if f.unc is not None else None
        blk = _lyapunov_block(f.A, f.P, f.unc, lam, f.beta, f.Pdot, bmat=cp.bmat, diag=cp.diag)
        cons.append((blk + blk.T) / 2 << -np.eye(blk.shape[0]))
        if lam is not None:
            mult[f.name] = lam
    for m in modes:
        if not _hurwitz(system.A[m][0]):  # P > 0 is implied by the flow LMI only for a Hurwitz A
            for X in (nodes[m] if nodes is not None else (P[m],)):
                cons.append((X + X.T) / 2 >> np.eye(system.dim(m)))
    return cons, mult


def _expand_multipliers(system: SwitchedSystem, mult: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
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


def _values(mult: dict) -> dict[str, np.ndarray]:
    return {k: np.maximum(np.asarray(v.value, float).ravel(), 0.0) for k, v in mult.items()}


# ----------------------------------------------------------------------- common function


def _feasible_common(sys_s: SwitchedSystem, beta: float, solver: str):
    modes, trans = _representatives(sys_s)
    if sys_s.embeddings is None:
        n = sys_s.dim(sys_s.modes[0])
        X = _sym_unknown(n, None)
        P = {m: X for m in sys_s.modes}
        needs_pd = not any(_hurwitz(sys_s.A[m][0]) for m in sys_s.modes)
    else:
        N = next(iter(sys_s.embeddings.values())).shape[0]
        X = _sym_unknown(N, None if sys_s.symmetry is None else sys_s.symmetry.common)
        P = {m: Phi.T @ X @ Phi for m, Phi in sys_s.embeddings.items()}
        needs_pd = not any(_hurwitz(sys_s.A[m][0]) and np.linalg.matrix_rank(Phi) == N
                           for m, Phi in sys_s.embeddings.items())
    cons, mult = _flow_constraints(sys_s, P, modes, beta)
    if needs_pd:
        cons.append((X + X.T) / 2 >> np.eye(X.shape[0]))
    for i, j in trans:
        G = sys_s.resets[(i, j)]
        cons.append(_psd_side(G.T @ P[j] @ G - P[i]) << 0)
    status = _solve(cp.Problem(cp.Minimize(0), cons), solver)
    if X.value is None:
        return status, None, None
    return status, (X.value + X.value.T) / 2, _values(mult)


def _psd_side(M):
    return (M + M.T) / 2


def _common_space(system: SwitchedSystem) -> SwitchedSystem:
    """The system with identity embeddings (and no symmetry) when it has no embeddings, so that
    :func:`_scales` gives every mode the same scaling; else the system itself."""
    if system.embeddings is not None:
        return system
    return SwitchedSystem(system.A, system.resets, system.uncertainty,
                          {m: np.eye(system.dim(m)) for m in system.modes}, None)


def common_lyapunov(system: SwitchedSystem, *, beta_tol: float = 1e-3, exact: bool = False,
                    progress: Progress = None) -> LmiResult:
    """The common quadratic Lyapunov function with the largest decay rate (module docstring).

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
    scales, common = _scales(system if system.symmetry is not None else _common_space(system))
    sys_s = _scaled(system, scales, common)

    def unscaled(X):
        if system.embeddings is None:
            Pm = _unscale(X, scales[system.modes[0]])
            return {m: Pm for m in system.modes}, None
        Pc = _unscale(X, common)
        return {m: Phi.T @ Pc @ Phi for m, Phi in system.embeddings.items()}, Pc

    def attempt(beta, solver):
        status, X, mult = _feasible_common(sys_s, beta, solver)
        if X is None:
            return status, None
        P, Pc = unscaled(X)
        mult = _expand_multipliers(system, mult)
        ok, margins, ex, msg = verify(system, P, decay_rate=beta, multipliers=mult, exact=exact)
        return status, ((P, Pc, mult, margins, ex, msg) if ok else None)

    history, last_status = [], None
    for solver in _solvers():
        status, found = attempt(0.0, solver)
        last_status = status
        history.append({"decay_rate": 0.0, "solver": solver, "status": status,
                        "outcome": "certified" if found else "not certified"})
        if found is None:
            if status == "infeasible":
                return _failure("common", "not_found", solver, status,
                                f"no common quadratic Lyapunov function: {solver} reports {status}", history)
            continue
        hi = min(-float(np.linalg.eigvals(A).real.max()) for m in sys_s.modes for A in sys_s.A[m])
        lo, best = 0.0, (0.0, found, status)
        while hi > 0 and hi - lo > beta_tol * max(hi, 1e-12):
            mid = (lo + hi) / 2
            if progress:
                progress(f"common decay rate {mid:.4g} 1/s")
            st, f = attempt(mid, solver)
            history.append({"decay_rate": mid, "solver": solver, "status": st,
                            "outcome": "certified" if f else "not certified"})
            if f is None:
                hi = mid
            else:
                lo, best = mid, (mid, f, st)
        beta, (P, Pc, mult, margins, ex, msg), status = best
        return LmiResult("common", "certified", solver, status, P, beta, None, margins, ex, msg,
                         P_common=Pc, multipliers=mult, history=tuple(history))
    verdict = "not_found" if last_status in ("infeasible", "infeasible_inaccurate") else "check_failed"
    return _failure("common", verdict, _solvers()[-1], last_status,
                    f"no verified common Lyapunov function (last solver status {last_status})", history)


# ------------------------------------------------------- no common function (the dual)

#: Weight w of sum tr W in the dual objective (module docstring).
DUAL_W_WEIGHT = 1e-6
#: The solver's dual matrices get DUAL_SHIFT lambda_max I added after clipping their eigenvalues at 0.
DUAL_SHIFT = 1e-9


@dataclass(frozen=True)
class DualResult:
    """A verified certificate that no common quadratic Lyapunov function exists, or why not.

    verdict        : "certified_infeasible" (the dual passed :func:`verify_infeasibility`) or
                     "not_found" (the reason in ``message``)
    Z, W           : the dual matrices in the original coordinates, by flow name
                     (:func:`hybridwalk.switched.check.flow_vertices`) and by transition
    dual_value     : the solver's optimum t (balanced coordinates), None without an answer
    strong, min_eigenvalue, trace, margins, exact : from the check (:class:`DualCheck`)
    statement      : the primal problem proved infeasible ("" when not certified)
    history        : one dict per solver tried: solver, status, dual value, outcome
    """

    verdict: str
    solver: str | None
    solver_status: str | None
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
        return self.verdict == "certified_infeasible"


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
    cons = [_psd_side(M) >> t * np.eye(M.shape[0]), sum(cp.trace(X) for X in Z.values()) == 1, t <= 1]
    penalty = DUAL_W_WEIGHT * sum(cp.trace(X) for X in W.values()) if W else 0
    status = _solve(cp.Problem(cp.Maximize(t - penalty), cons), solver)
    if t.value is None or any(X.value is None for X in [*Z.values(), *W.values()]):
        return status, None, None, None
    return (status, float(t.value), {k: _psd_part(X.value) for k, X in Z.items()},
            {k: _psd_part(X.value) for k, X in W.items()})


def common_infeasibility(system: SwitchedSystem, *, exact: bool = True) -> DualResult:
    """A certificate that no common quadratic Lyapunov function exists (module docstring): the
    dual SDP in balanced coordinates, its answer re-checked in the original coordinates by
    :func:`verify_infeasibility` (exactly unless ``exact`` is False); "certified_infeasible" only
    when the check passes. Uncertain modes are taken by their vertices (a P for the S-procedure
    LMIs would satisfy every vertex LMI, so it is ruled out as well).

    >>> a, b = np.array([[-0.1, -1.0], [2.0, -0.1]]), np.array([[-0.1, -2.0], [1.0, -0.1]])
    >>> r = common_infeasibility(SwitchedSystem({"a": (a,), "b": (b,)}, {}))
    >>> r.verdict, r.exact, r.strong
    ('certified_infeasible', True, True)
    """
    if system.embeddings is None and len({system.dim(m) for m in system.modes}) != 1:
        raise ValueError("a common Lyapunov function needs all modes in one state space (or embeddings)")
    space = _common_space(system)
    scales, common = _scales(space)
    sys_s = _scaled(space, scales, common)
    mode_of = {name: m for name, m, _ in flow_vertices(system)}
    history, status, reason = [], None, "no solver answer"
    for solver in _solvers():
        status, t, Zs, Ws = _dual_sdp(sys_s, solver)
        rec = {"solver": solver, "status": status, "dual_value": t}
        history.append(rec)
        if t is None:
            rec["outcome"] = reason = f"no answer ({status})"
            continue
        Z = {k: _unscale(X, 1 / scales[mode_of[k]]) for k, X in Zs.items()}     # D Z~ D
        W = {k: _unscale(X, 1 / scales[k[0]]) for k, X in Ws.items()}
        check = verify_infeasibility(system, Z, W, exact=exact)
        rec["outcome"] = "verified" if check.ok else f"check failed ({check.message})"
        if check.ok:
            return DualResult("certified_infeasible", solver, status, Z, W, t, check.strong, check.min_eigenvalue,
                              check.trace, check.margins, check.exact, check.statement,
                              f"no common quadratic Lyapunov function: dual certificate verified "
                              f"({check.message})", tuple(history))
        reason = f"dual optimum t = {t:.3g} ({solver} {status}); {check.message}"
    return DualResult("not_found", _solvers()[-1], status, {}, {}, None, False, None, None, {}, None, "",
                      f"no verified certificate of infeasibility: {reason}", tuple(history))


# -------------------------------------------------------------------------- one mode alone


def mode_lyapunov(system: SwitchedSystem, mode: str, *, exact: bool = False) -> LmiResult:
    """A quadratic Lyapunov function of one mode's inclusion (all vertices, the S-procedure for
    the uncertainty), then the largest decay rate beta certified *for that P* (an SDP in the
    multipliers and beta only; not maximised over P)."""
    sub = SwitchedSystem({mode: system.A[mode]}, {},
                         {mode: system.uncertainty[mode]} if mode in system.uncertainty else {})
    scales, _ = _scales(sub)
    sys_s = _scaled(sub, scales, None)
    status = None
    for solver in _solvers():
        X = _sym_unknown(sub.dim(mode), None)
        cons, mult = _flow_constraints(sys_s, {mode: X}, [mode], 0.0)
        status = _solve(cp.Problem(cp.Minimize(0), cons), solver)
        if X.value is None:
            if status == "infeasible":
                return _failure("mode", "not_found", solver, status, f"{mode}: no quadratic Lyapunov function "
                                f"of the inclusion ({solver} reports {status})")
            continue
        P = {mode: _unscale((X.value + X.value.T) / 2, scales[mode])}
        beta, lam = _decay_for(sys_s, mode, (X.value + X.value.T) / 2, solver)
        for b, m_ in ((beta, lam), (0.0, _values(mult))):
            if m_ is None:
                continue
            ok, margins, ex, msg = verify(sub, P, decay_rate=b, multipliers=m_, exact=exact)
            if ok:
                return LmiResult("mode", "certified", solver, status, P, b, None, margins, ex, msg, multipliers=m_)
    return _failure("mode", "check_failed" if status not in ("infeasible", "infeasible_inaccurate") else "not_found",
                    _solvers()[-1], status, f"{mode}: no verified quadratic Lyapunov function (last status {status})")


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
    _solve(cp.Problem(cp.Maximize(beta), cons), solver)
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
    _solve(cp.Problem(cp.Maximize(t), cons), solver)
    if t.value is None:
        return 0.0, None
    return b, _values(mult)


# ---------------------------------------------------------------------------- dwell time


def _feasible_dwell(sys_s: SwitchedSystem, dwell: dict[str, float], solver: str, eps: float):
    modes, trans = _representatives(sys_s)
    P = _modewise_unknowns(sys_s, modes)
    cons, _ = _flow_constraints(sys_s, P, modes, 0.0)
    for i, j in trans:
        GE = sys_s.resets[(i, j)] @ _dwell_matrix(sys_s, i, dwell[i])
        cons.append(_psd_side(GE.T @ P[j] @ GE - P[i]) << -eps * np.eye(sys_s.dim(i)))
    status = _solve(cp.Problem(cp.Minimize(0), cons), solver)
    try:
        values = {m: np.asarray(P[m].value, float) for m in sys_s.modes}
    except TypeError:
        return status, None
    if any(v.shape == () or not np.all(np.isfinite(v)) for v in values.values()):
        return status, None
    return status, {m: (v + v.T) / 2 for m, v in values.items()}


def _orbit(system: SwitchedSystem, m: str) -> tuple[str, ...]:
    """The modes tied to m by the symmetry (m and its image)."""
    sym = system.symmetry
    return (m,) if sym is None or sym.modes[m] == m else (m, sym.modes[m])


def _tied(system: SwitchedSystem, dwell: dict[str, float]) -> dict[str, float]:
    """Dwell times equal on each symmetry orbit (the representative's value)."""
    reps, _ = _representatives(system)
    out = dict(dwell)
    for m in reps:
        for k in _orbit(system, m):
            out[k] = dwell[m]
    return out


class _DwellSearch:
    """Trials of the Geromel-Colaneri LMIs on one (scaled) system, with their history.

    A trial is one SDP with Clarabel; SCS is tried when Clarabel's answer fails the float check
    (never accepted unchecked), and when ``fallback_on_error`` also when Clarabel gives no answer
    (used for the first trial: inside a bisection an undecided trial only keeps the bracket).
    A verified trial's P also holds for every larger dwell time on any mode (exp(A_i s)
    contracts in the P_i-norm, as He(P_i A_i) < 0), so :meth:`keep` lowers the trial's dwell
    times on the searched modes as far as that P allows (cheap numpy checks).
    """

    def __init__(self, system: SwitchedSystem, tol: float, eps: float):
        if any(len(v) != 1 for v in system.A.values()) or system.uncertainty:
            raise ValueError("dwell-time conditions need one matrix per mode and no uncertainty (see robust_dwell)")
        self.system, self.tol, self.eps = system, tol, eps
        self.scales, _ = _scales(system)
        self.sys_s = _scaled(system, self.scales, None)
        self.history: list[dict] = []

    def trial(self, dwell: dict[str, float], fallback_on_error: bool = False):
        dwell = _tied(self.system, dwell)
        for solver in _solvers():
            status, Ps = _feasible_dwell(self.sys_s, dwell, solver, self.eps)
            rec = {"dwell": dict(dwell), "solver": solver, "status": status}
            self.history.append(rec)
            if Ps is None:
                rec["outcome"] = "no solution"
                if status in ("infeasible", "infeasible_inaccurate") or not fallback_on_error:
                    return None
                continue
            P = {m: _unscale(Ps[m], self.scales[m]) for m in self.system.modes}
            ok, _, _, msg = verify(self.system, P, dwell=dwell)
            rec["outcome"] = "verified" if ok else f"check failed ({msg})"
            if ok:
                return P, solver, status
        return None

    def keep(self, dwell: dict[str, float], found, which) -> tuple[dict[str, float], tuple]:
        P, solver, status = found

        def scaled(f):
            return _tied(self.system, {m: (dwell[m] * f if m in which else dwell[m]) for m in dwell})
        lo, hi = 0.0, 1.0
        if verify(self.system, P, dwell=scaled(0.0))[0]:
            hi = 0.0
        while hi - lo > self.tol / 4:
            mid = (lo + hi) / 2
            if verify(self.system, P, dwell=scaled(mid))[0]:
                hi = mid
            else:
                lo = mid
        return scaled(hi), (P, solver, status)

    def bisect(self, start: dict[str, float], which, found, progress: Progress, label: str):
        """Lower the dwell times of ``which`` (all by one factor) from a verified ``start``."""
        best, cert = self.keep(start, found, which)
        ref = max(start[m] for m in which)
        lo, hi = 0.0, max(best[m] for m in which) / ref if ref > 0 else 0.0
        while hi > 0 and hi - lo > self.tol * hi:
            mid = (lo + hi) / 2
            trial_d = _tied(self.system, {m: (start[m] * mid if m in which else start[m]) for m in start})
            if progress:
                progress(f"{label} {max(trial_d[m] for m in which):.4g} s")
            f = self.trial(trial_d)
            if f is None:
                lo = mid
            else:
                best, cert = self.keep(trial_d, f, which)
                hi = max(best[m] for m in which) / ref
        return best, cert

    def result(self, dwell, cert, exact: bool, note: str = "") -> LmiResult:
        P, solver, status = cert
        ok, margins, ex, msg = verify(self.system, P, dwell=dwell, exact=exact)
        if not ok:
            return _failure("dwell_time", "check_failed", solver, status, msg, self.history)
        return LmiResult("dwell_time", "certified", solver, status, P, None, dwell, margins, ex,
                         msg + note, history=tuple(self.history))


def dwell_time(system: SwitchedSystem, *, T_max: float = 10.0, tol: float = 1e-2, eps: float = DWELL_EPS,
               mode_dependent: bool = True, exact: bool = False, progress: Progress = None) -> LmiResult:
    """The smallest certified uniform dwell time T* by bisection, then (``mode_dependent``) each
    mode's dwell time lowered in turn with the others held (one mode per symmetry orbit).

    ``tol`` is relative. The exact check runs on the final certificate; ``history`` lists every
    trial. See :class:`_DwellSearch` for how trials are decided.
    """
    search = _DwellSearch(system, tol, eps)
    top = dict.fromkeys(system.modes, T_max)
    found = search.trial(top, fallback_on_error=True)
    if found is None:
        last = search.history[-1]
        return _failure("dwell_time", "not_found", last["solver"], last["status"],
                        f"no verified dwell-time certificate with T <= {T_max} s "
                        f"(last solver status {last['status']})", search.history)
    best, cert = search.bisect(top, system.modes, found, progress, "uniform dwell time")
    uniform = max(best.values())
    if mode_dependent:
        for m in _representatives(system)[0]:
            best, cert = search.bisect(best, _orbit(system, m), cert, progress, f"dwell time of {m}")
    result = search.result(best, cert, exact, f"; uniform dwell time {uniform:.4g} s")
    return result


def min_dwell(system: SwitchedSystem, mode: str, fixed: dict[str, float], *, T_max: float = 10.0,
              tol: float = 1e-2, eps: float = DWELL_EPS, exact: bool = False, progress: Progress = None) -> LmiResult:
    """The smallest certified dwell time of ``mode`` (and its mirror image) when every other mode
    dwells at least ``fixed[m]``: T = 0 first, then bisection down from T_max."""
    search = _DwellSearch(system, tol, eps)
    orbit = _orbit(system, mode)
    zero = _tied(system, dict(fixed) | dict.fromkeys(orbit, 0.0))
    found = search.trial(zero, fallback_on_error=False)
    if found is not None:
        return search.result(zero, found, exact)
    top = _tied(system, dict(fixed) | dict.fromkeys(orbit, T_max))
    found = search.trial(top, fallback_on_error=True)
    if found is None:
        last = search.history[-1]
        return _failure("dwell_time", "not_found", last["solver"], last["status"],
                        f"no verified certificate with T[{mode}] <= {T_max} s and {fixed}", search.history)
    best, cert = search.bisect(top, orbit, found, progress, f"dwell time of {mode}")
    return search.result(best, cert, exact)


# ---------------------------------------------------------------------- robust dwell time


def robust_dwell(system: SwitchedSystem, dwell: dict[str, float], *, segments: int = 4, eps: float = DWELL_EPS,
                 exact: bool = False) -> LmiResult:
    """Piecewise-linear P_i(t) dwell-time conditions at the given dwell times (module docstring),
    for uncertain modes (S-procedure) or vertex lists. One SDP; verified like every result."""
    scales, _ = _scales(system)
    sys_s = _scaled(system, scales, None)
    modes, trans = _representatives(system)
    dwell = _tied(system, dwell)
    K = {m: (segments if dwell[m] > 0 else 0) for m in system.modes}
    status = None
    for solver in _solvers():
        nodes = {}
        for m in modes:
            reps = [_modewise_unknowns(sys_s, [m]) for _ in range(K[m] + 1)]
            for k in range(K[m] + 1):
                for key, X in reps[k].items():
                    nodes.setdefault(key, []).append(X)
        cons, mult = _flow_constraints(sys_s, None, modes, 0.0, nodes=nodes, dwell=dwell)
        for i, j in trans:
            G = sys_s.resets[(i, j)]
            cons.append(_psd_side(G.T @ nodes[j][0] @ G - nodes[i][-1]) << -eps * np.eye(sys_s.dim(i)))
        status = _solve(cp.Problem(cp.Minimize(0), cons), solver)
        try:
            vals = {m: tuple(_unscale(np.asarray((X.value + X.value.T) / 2, float), scales[m]) for X in nodes[m])
                    for m in system.modes}
        except (TypeError, AttributeError):
            vals = None
        if vals is None or any(v.shape == () for vs in vals.values() for v in vs):
            if status in ("infeasible", "infeasible_inaccurate"):
                return _failure("robust_dwell", "not_found", solver, status,
                                f"no piecewise-linear certificate ({segments} segments) at dwell {dwell}: "
                                f"{solver} reports {status}")
            continue
        m_vals = _expand_multipliers(system, _values(mult))
        P_end = {m: vs[-1] for m, vs in vals.items()}
        ok, margins, ex, msg = verify(system, P_end, dwell=dwell, P_nodes=vals, multipliers=m_vals, exact=exact)
        if ok:
            return LmiResult("robust_dwell", "certified", solver, status, P_end, None, dwell, margins, ex, msg,
                             P_nodes=vals, multipliers=m_vals)
    return _failure("robust_dwell", "check_failed" if status == "solved" or status == "inaccurate" else "not_found",
                    _solvers()[-1], status, f"no verified piecewise-linear certificate at dwell {dwell} "
                    f"(last solver status {status})")


def robust_min_dwell(system: SwitchedSystem, mode: str, fixed: dict[str, float], lo: float, hi: float, *,
                     segments: int = 4, tol: float = 0.1, eps: float = DWELL_EPS, exact: bool = False,
                     progress: Progress = None) -> LmiResult:
    """The shortest dwell time of ``mode`` (and its mirror image) in [lo, hi] for which
    :func:`robust_dwell` finds a verified certificate, the other modes held at ``fixed``: the
    upper end first, then bisection until the bracket is narrower than ``tol`` * its upper end.

    Every trial is one SDP and is verified like every result; a trial without a verified answer
    (infeasible, inaccurate or failing the check) counts as "not certified", so the returned
    dwell time is certified and the true shortest one may be smaller, never larger. ``history``
    lists the trials. The exact check (``exact``) runs on the returned certificate only."""
    orbit = _orbit(system, mode)

    def at(T: float) -> LmiResult:
        return robust_dwell(system, _tied(system, dict(fixed) | dict.fromkeys(orbit, T)), segments=segments,
                            eps=eps)

    history = []
    best = at(hi)
    history.append({"dwell": hi, "solver": best.solver, "status": best.solver_status, "outcome": best.verdict})
    if not best.certified:
        return dataclasses.replace(best, message=f"no robust certificate with T[{mode}] <= {hi:g} s: {best.message}",
                                   history=tuple(history))
    while hi - lo > tol * hi:
        mid = (lo + hi) / 2
        if progress:
            progress(f"robust dwell time of {mode}: {mid:.4g} s")
        r = at(mid)
        history.append({"dwell": mid, "solver": r.solver, "status": r.solver_status, "outcome": r.verdict})
        if r.certified:
            best, hi = r, mid
        else:
            lo = mid
    if exact:
        ok, margins, ex, msg = verify(system, best.P, dwell=best.dwell, P_nodes=best.P_nodes,
                                      multipliers=best.multipliers, exact=True)
        best = dataclasses.replace(best, verdict="certified" if ok else "check_failed", margins=margins, exact=ex,
                                   message=msg)
    return dataclasses.replace(best, history=tuple(history),
                               message=best.message + f"; shortest certified T[{mode}] = {hi:.4g} s "
                                       f"(search bracket down to {lo:.4g} s)")


# ------------------------------------------------------------------ invariant ellipsoids


def invariant_ellipsoid(A: np.ndarray, B: np.ndarray, P: np.ndarray, *, alphas: int = 12
                        ) -> tuple[float, float, np.ndarray]:
    """For x' = A x + B d, |d_k| <= 1, and a fixed P > 0: (c, alpha, mu) with

        [[He(P A) + alpha P, P B], [B^T P, -diag(mu)]] <= 0,   c = sum(mu) / alpha,

    so V = x^T P x obeys V' <= -alpha V + sum(mu) |d|_inf^2 and {V <= c} is invariant (and
    attracting). alpha is chosen on a grid in (0, 2 beta(P)) to minimise c; mu by an SDP.
    The returned block is checked in floating point by the caller (:func:`ellipsoid_margin`).
    """
    Pi = np.linalg.inv(np.linalg.cholesky(P))
    beta2 = -float(np.linalg.eigvalsh(Pi @ (A.T @ P + P @ A) @ Pi.T).max())  # He(PA) <= -beta2 P
    best = (np.inf, 0.0, np.zeros(B.shape[1]))
    scale = float(np.abs(P).max())
    for a in beta2 * (np.arange(1, alphas + 1) / (alphas + 1)):
        mu = cp.Variable(B.shape[1], nonneg=True)
        blk = cp.bmat([[(A.T @ P + P @ A + a * P) / scale, P @ B / scale], [B.T @ P / scale, -cp.diag(mu)]])
        prob = cp.Problem(cp.Minimize(cp.sum(mu)), [(blk + blk.T) / 2 << 0])
        if _solve(prob, _solvers()[0]) not in ("solved", "inaccurate") or mu.value is None:
            continue
        m = np.maximum(np.asarray(mu.value, float), 0.0) * scale
        m = m * (1 + 1e-6) + 1e-12 * scale           # a little room for the check
        if ellipsoid_margin(A, B, P, a, m) < 0 and m.sum() / a < best[0]:
            best = (float(m.sum() / a), float(a), m)
    return best


def ellipsoid_margin(A: np.ndarray, B: np.ndarray, P: np.ndarray, alpha: float, mu: np.ndarray) -> float:
    """Largest eigenvalue of the invariant-ellipsoid block (<= 0 means the claim holds); its
    scale is that of P."""
    blk = np.block([[A.T @ P + P @ A + alpha * P, P @ B], [B.T @ P, -np.diag(mu)]])
    return float(np.linalg.eigvalsh((blk + blk.T) / 2).max())


def ellipsoid_exact(A: np.ndarray, B: np.ndarray, P: np.ndarray, alpha: float, mu: np.ndarray) -> bool:
    """The invariant-ellipsoid block <= 0, exactly (rational LDL^T)."""
    Aq, Bq, Pq = _fmpq_mat(A), _fmpq_mat(B), _fmpq_mat(P)
    top = Aq.transpose() * Pq + Pq * Aq + Pq * to_fmpq(alpha)
    TR = Pq * Bq
    n, k = len(P), len(mu)
    rows = [[top[i, j] for j in range(n)] + [TR[i, j] for j in range(k)] for i in range(n)]
    rows += [[TR[j, i] for j in range(n)] + [(-to_fmpq(mu[i]) if i == j else flint.fmpq(0)) for j in range(k)]
             for i in range(k)]
    return _fmpq_negative(flint.fmpq_mat(rows), strict=False)


@dataclass(frozen=True)
class RateEllipsoid:
    """Invariant ellipsoid {e^T Q^-1 e <= r^2 sum(mu) / alpha} of x' = A x + B d, |d_k| <= r:

        [[Q A^T + A Q + alpha Q, B], [B^T, -diag(mu)]] <= 0,   Q > 0

    (the congruence of the P = Q^-1 form of :func:`invariant_ellipsoid`), so
    |x_k(t)| <= r sqrt(Q_kk sum(mu) / alpha) for all t once inside (and asymptotically from
    anywhere). ``bound``: that number per coordinate for r = 1; ``margin``: largest eigenvalue of
    the block (<= 0) relative to its norm; ``exact``: rational LDL^T of Q and of -block."""

    Q: np.ndarray = field(repr=False)
    alpha: float
    mu: np.ndarray
    bound: np.ndarray
    margin: float
    verified: bool
    exact: bool | None
    solver_status: str
    message: str


def rate_ellipsoid(A: np.ndarray, B: np.ndarray, coordinates: int, *, alpha: float | None = None,
                   blocks: tuple[int, ...] | None = None, exact: bool = False) -> RateEllipsoid:
    """The invariant ellipsoid minimising max_k Q_kk over the first ``coordinates`` states (the
    link angles), for a decay rate alpha (default: the spectral abscissa |max Re lambda(A)|),
    normalised by sum(mu) <= alpha. One SDP in balanced coordinates (``blocks``: sizes of state
    blocks that share one scale, e.g. (positions, rates) of a mechanical state: the geometric
    mean of their balanced scales, which conditions this SDP better than per-state scales); the
    result is re-checked."""
    sub = SwitchedSystem({"m": (A,)}, {})
    scales, _ = _scales(sub)
    s = scales["m"]
    if blocks is not None:
        edges = np.cumsum((0,) + tuple(blocks))
        s = np.concatenate([np.full(b - a, 2.0 ** np.round(np.log2(s[a:b]).mean())) for a, b in zip(edges, edges[1:])])
    As, Bs = A * s[None, :] / s[:, None], B / s[:, None]
    a = float(-np.linalg.eigvals(A).real.max()) if alpha is None else float(alpha)
    n, k = A.shape[0], B.shape[1]
    Q, mu, t = cp.Variable((n, n), symmetric=True), cp.Variable(k, nonneg=True), cp.Variable()
    blk = cp.bmat([[Q @ As.T + As @ Q + a * Q, Bs], [Bs.T, -cp.diag(mu)]])
    cons = [(blk + blk.T) / 2 << 0, cp.sum(mu) <= a] + [Q[i, i] * s[i] ** 2 <= t for i in range(coordinates)]
    status = _solve(cp.Problem(cp.Minimize(t), cons), _solvers()[0])
    if Q.value is None or mu.value is None:
        return RateEllipsoid(np.zeros((n, n)), a, np.zeros(k), np.full(coordinates, np.inf), np.inf, False, None,
                             status, f"no ellipsoid ({_solvers()[0]}: {status})")
    Qu = s[:, None] * ((Q.value + Q.value.T) / 2) * s[None, :]
    m = np.maximum(np.asarray(mu.value, float), 0.0)
    m = m * (1 + 1e-6) + 1e-9 * max(m.max(), 1e-300)          # room for the check
    block = np.block([[Qu @ A.T + A @ Qu + a * Qu, B], [B.T, -np.diag(m)]])
    lam = float(np.linalg.eigvalsh((block + block.T) / 2).max())
    rel = lam / max(np.linalg.norm(block, 2), 1e-300)
    pd = bool(np.linalg.eigvalsh(Qu).min() > 0)
    ok = pd and lam <= 0
    ex = rate_ellipsoid_exact(A, B, Qu, a, m) if exact and ok else None
    ok = ok and ex is not False
    bound = np.sqrt(np.diag(Qu)[:coordinates] * m.sum() / a)
    msg = ("float" + (" and exact" if ex else "") + " checks passed") if ok else \
        f"check failed (largest eigenvalue {lam:.3g}, Q > 0: {pd}, exact: {ex})"
    return RateEllipsoid(Qu, a, m, bound, rel, ok, ex, status, msg)


def rate_ellipsoid_exact(A: np.ndarray, B: np.ndarray, Q: np.ndarray, alpha: float, mu: np.ndarray) -> bool:
    """Exactly: Q > 0 and [[Q A^T + A Q + alpha Q, B], [B^T, -diag(mu)]] <= 0 (rational LDL^T)."""
    n, k = A.shape[0], B.shape[1]
    Aq, Bq, Qq = _fmpq_mat(A), _fmpq_mat(B), _fmpq_mat(Q)
    top = Qq * Aq.transpose() + Aq * Qq + Qq * to_fmpq(alpha)
    rows = [[top[i, j] for j in range(n)] + [Bq[i, j] for j in range(k)] for i in range(n)]
    rows += [[Bq[j, i] for j in range(n)] + [(-to_fmpq(mu[i]) if i == j else flint.fmpq(0)) for j in range(k)]
             for i in range(k)]
    return _fmpq_negative(-Qq, strict=True) and _fmpq_negative(flint.fmpq_mat(rows), strict=False)


def dwell_certificate(system: SwitchedSystem, dwell: dict[str, float], *, eps: float = DWELL_EPS,
                      exact: bool = False) -> LmiResult:
    """The Geromel-Colaneri certificate at given dwell times (one SDP, SCS as the fallback)."""
    search = _DwellSearch(system, 1e-2, eps)
    dwell = _tied(system, dwell)
    found = search.trial(dwell, fallback_on_error=True)
    if found is None:
        last = search.history[-1]
        return _failure("dwell_time", "not_found", last["solver"], last["status"],
                        f"no verified dwell-time certificate at {dwell} (last solver status {last['status']})",
                        search.history)
    return search.result(dwell, found, exact)
