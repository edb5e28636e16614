"""Lyapunov certificates for switched linear systems with resets, by LMIs (cvxpy + Clarabel).

A switched system (:class:`SwitchedSystem`) is a set of modes i, each with state dimension n_i,
vertex matrices A_i^(v) and optionally a structured uncertainty,

    x' = (A_i^(v) + B_i diag(delta(t)) C_i) x,      |delta_k(t)| <= 1, delta measurable,

(a linear differential inclusion: for every fixed delta the matrix is affine in delta, so its
range over the box is the polytope spanned by the 2^k sign patterns), and resets
x_j(t+) = G_ij x_i(t-) for the allowed transitions i -> j (DESIGN §7). Searches:

* :func:`common_lyapunov`: one P > 0 with He(P_i A_i) + 2 beta P_i < 0 for every vertex (and
  every delta, by the S-procedure below) and G^T P_j G <= P_i for every reset, where
  P_i = Phi_i^T P Phi_i when the modes live in a common space through embeddings Phi_i
  (``embeddings``), else P_i = P. Stability under arbitrary switching, with the largest decay rate
  beta found by bisection.
* :func:`mode_lyapunov`: one mode alone, the same inequality (quadratic stability of the mode's
  inclusion), with the decay rate certified for the returned P.
* :func:`dwell_time`: Geromel and Colaneri (2006), with resets: P_i > 0, He(P_i A_i) < 0 and
  exp(A_i^T T_i) G_ij^T P_j G_ij exp(A_i T_i) - P_i < 0 for every transition; then every
  switching signal that stays at least T_i in mode i is globally asymptotically stable. Uniform
  T* by bisection, then mode-dependent T_i by bisection mode by mode. One matrix per mode, no
  uncertainty (exp is not convex in A).
* :func:`robust_dwell`: the same question for uncertain modes, with P_i(t) piecewise linear on
  [0, T_i] (K segments, then constant; Allerhand and Shaked 2011): P_i(t)' + He(P_i(t) A) < 0 at
  both ends of every segment and for every delta (affine in t and in A, so the end points and the
  S-procedure cover the segment and the polytope), G_ij^T P_j(0) G_ij <= P_i(T_i). Then
  V = x^T P_sigma(t - t_k) x never increases, so dwell times >= T_i are stable. Checked at given
  dwell times (one SDP; it is too large to bisect within the time budget).
* :func:`invariant_ellipsoid`: for x' = A x + B d, |d_k| <= 1 and a given P: alpha and mu >= 0
  with [[He(P A) + alpha P, P B], [B^T P, -diag(mu)]] <= 0, so V' <= -alpha V + sum(mu) and
  {V <= sum(mu) / alpha} is invariant.

S-procedure for the uncertainty: with z = C x and p = diag(delta) z, |p_k| <= |z_k|, so for
multipliers lambda_k >= 0 the block

    [[He(P A) + 2 beta P + C^T diag(lambda) C,  P B], [B^T P, -diag(lambda)]]  < 0

implies x^T (He(P (A + B diag(delta) C)) + 2 beta P) x < 0 for every x != 0 and every delta in
the box, time-varying or not. It is one LMI of size n + k instead of 2^k vertex LMIs.

The solver only proposes: every returned certificate is re-checked by :func:`verify`, in floating
point with explicit margins (largest eigenvalue of each LMI block) and, on request, exactly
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
import itertools
import warnings
from dataclasses import dataclass, field
from typing import Callable

import cvxpy as cp
import flint
import numpy as np
import scipy.linalg

from .exact import to_fmpq

__all__ = ["SwitchedSystem", "Symmetry", "LmiResult", "common_lyapunov", "mode_lyapunov", "dwell_time", "min_dwell", "dwell_certificate",
           "robust_dwell", "solver_order", "invariant_ellipsoid", "RateEllipsoid", "rate_ellipsoid", "verify", "lmi_blocks", "SOLVERS"]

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
#: SCS settings of the fallback (first-order: a cap on iterations keeps it bounded in time).
SCS_OPTIONS = {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iters": 20_000}
#: Ball-arithmetic precision (bits) of the exact checks of exp(A T).
ARB_PREC = 128

Progress = Callable[[str], None] | None


# ------------------------------------------------------------------------------ systems


@dataclass(frozen=True)
class Symmetry:
    """An involutive symmetry: mode m goes to ``modes[m]``, its state by the orthogonal matrix
    ``maps[m]`` (x_pi(m) = S_m x_m), the common space by ``common`` (S_c).

    Required (checked by :class:`SwitchedSystem`): A_pi(m) = S_m A_m S_m^T for every vertex,
    B_pi(m) = S_m B_m, C_pi(m) = C_m S_m^T, G_pi(i)pi(j) = S_j G_ij S_i^T, and
    Phi_pi(m) S_m = S_c Phi_m. Then certificates may be sought with P_pi(m) = S_m P_m S_m^T.
    """

    modes: dict[str, str]
    maps: dict[str, np.ndarray]
    common: np.ndarray | None = None


@dataclass(frozen=True)
class SwitchedSystem:
    """Modes with vertex matrices, optional uncertainty (B_i, C_i) and embeddings, and resets.

    A           : mode -> vertex matrices (the first is the nominal one, used by exp)
    resets      : (i, j) -> G_ij (n_j x n_i), one per allowed transition
    uncertainty : mode -> (B_i, C_i): A + B_i diag(delta) C_i, |delta_k| <= 1
    embeddings  : mode -> Phi_i (N x n_i) into a common space (common Lyapunov functions)
    symmetry    : an optional :class:`Symmetry`
    """

    A: dict[str, tuple[np.ndarray, ...]]
    resets: dict[tuple[str, str], np.ndarray]
    uncertainty: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    embeddings: dict[str, np.ndarray] | None = None
    symmetry: Symmetry | None = None

    def __post_init__(self) -> None:
        for m, vs in self.A.items():
            if not vs or any(V.shape != vs[0].shape or V.shape[0] != V.shape[1] for V in vs):
                raise ValueError(f"mode {m!r}: vertex matrices must be square and of one size")
        for (i, j), G in self.resets.items():
            if i not in self.A or j not in self.A:
                raise ValueError(f"reset {i}->{j}: unknown mode")
            if G.shape != (self.dim(j), self.dim(i)):
                raise ValueError(f"reset {i}->{j}: G must be {self.dim(j)} x {self.dim(i)}, got {G.shape}")
        for m, (B, C) in self.uncertainty.items():
            if B.shape[0] != self.dim(m) or C.shape != (B.shape[1], self.dim(m)):
                raise ValueError(f"mode {m!r}: uncertainty needs B (n x k) and C (k x n), got {B.shape}, {C.shape}")
        if self.embeddings is not None:
            N = {Phi.shape[0] for Phi in self.embeddings.values()}
            if len(N) != 1 or set(self.embeddings) != set(self.A):
                raise ValueError("embeddings: one matrix per mode, all into the same space")
            for m, Phi in self.embeddings.items():
                if Phi.shape[1] != self.dim(m):
                    raise ValueError(f"embedding of {m!r} must have {self.dim(m)} columns, got {Phi.shape[1]}")
        if self.symmetry is not None:
            self._check_symmetry(self.symmetry)

    def _check_symmetry(self, s: Symmetry) -> None:
        def same(X, Y, what):
            if X.shape != Y.shape or not np.allclose(X, Y, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(Y).max())):
                raise ValueError(f"symmetry does not hold: {what}")
        for m in self.A:
            pm, S = s.modes[m], s.maps[m]
            if s.modes[pm] != m:
                raise ValueError(f"symmetry must be an involution on modes ({m} -> {pm})")
            same(S @ S.T, np.eye(len(S)), f"map of {m} is not orthogonal")
            same(s.maps[pm] @ S, np.eye(len(S)), f"maps of {pm} and {m} are not inverse")
            for V, W in zip(self.A[m], self.A[pm]):
                same(S @ V @ S.T, W, f"A[{pm}] = S A[{m}] S^T")
            if m in self.uncertainty:
                B, C = self.uncertainty[m]
                B2, C2 = self.uncertainty[pm]
                same(S @ B, B2, f"B[{pm}] = S B[{m}]")
                same(C @ S.T, C2, f"C[{pm}] = C[{m}] S^T")
            if self.embeddings is not None:
                if s.common is None:
                    raise ValueError("symmetry with embeddings needs the common-space map")
                same(self.embeddings[pm] @ S, s.common @ self.embeddings[m], f"Phi[{pm}] S = S_c Phi[{m}]")
        for (i, j), G in self.resets.items():
            key = (s.modes[i], s.modes[j])
            if key not in self.resets:
                raise ValueError(f"symmetry maps reset {i}->{j} to a missing one {key[0]}->{key[1]}")
            same(s.maps[j] @ G @ s.maps[i].T, self.resets[key], f"G[{key[0]}->{key[1]}] = S G[{i}->{j}] S^T")

    @property
    def modes(self) -> tuple[str, ...]:
        return tuple(self.A)

    def dim(self, mode: str) -> int:
        return self.A[mode][0].shape[0]

    def vertices(self, mode: str) -> list[np.ndarray]:
        """Every vertex of the mode's polytope: A^(v) + B diag(s) C for s in {-1, 1}^k.

        >>> s = SwitchedSystem({"m": (np.array([[-1.0]]),)}, {}, {"m": (np.array([[0.5]]), np.array([[1.0]]))})
        >>> [float(V[0, 0]) for V in s.vertices("m")]
        [-1.5, -0.5]
        """
        out = list(self.A[mode])
        if mode in self.uncertainty:
            B, C = self.uncertainty[mode]
            out = [V + B @ np.diag(np.array(s, float)) @ C for V in self.A[mode]
                   for s in itertools.product((-1.0, 1.0), repeat=B.shape[1])]
        return out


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


# ------------------------------------------------------------------------- LMI blocks


def _he(X):
    return X + X.T


def _lyapunov_block(A: np.ndarray, P, unc, lam, beta: float, Pdot=None, bmat=np.block):
    """He(P A) + 2 beta P (+ Pdot), with the S-procedure block for the uncertainty (B, C)."""
    top = A.T @ P + P @ A + 2 * beta * P
    if Pdot is not None:
        top = top + Pdot
    if unc is None:
        return top
    B, C = unc
    L = np.diag(lam) if isinstance(lam, np.ndarray) else cp.diag(lam)
    return bmat([[top + C.T @ L @ C, P @ B], [B.T @ P, -L]])


def _dwell_matrix(system: SwitchedSystem, i: str, T: float) -> np.ndarray:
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
    for f in _flow_conditions(system, system.modes, P, decay_rate, dwell, P_nodes, mult):
        blocks[f.name] = _lyapunov_block(f.A, f.P, f.unc, f.lam, f.beta, f.Pdot)
    for m in system.modes:
        for k, Pk in enumerate(P_nodes[m] if P_nodes else (P[m],)):
            blocks[f"P[{m}]{'' if not P_nodes else f'[{k}]'} > 0"] = -Pk
    for (i, j), G in system.resets.items():
        if P_nodes is not None:
            blocks[f"jump[{i}->{j}]"] = G.T @ P_nodes[j][0] @ G - P_nodes[i][-1]
        elif dwell is None:
            blocks[f"reset[{i}->{j}]"] = G.T @ P[j] @ G - P[i]
        else:
            GE = G @ _dwell_matrix(system, i, dwell[i])
            blocks[f"dwell[{i}->{j}]"] = GE.T @ P[j] @ GE - P[i]
    return blocks


@dataclass(frozen=True)
class _Flow:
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


def _flow_conditions(system: SwitchedSystem, modes, P, decay_rate: float, dwell, P_nodes, mult):
    """Every flow condition of ``modes`` (a :class:`_Flow` each), for a fixed P or for the nodes
    of piecewise-linear P_i(t)."""
    for m in modes:
        unc = system.uncertainty.get(m)
        for v, A in enumerate(system.A[m]):
            if P_nodes is None:
                name = f"lyapunov[{m}][{v}]"
                yield _Flow(name, m, A, P[m], unc, mult.get(name), None, decay_rate)
                continue
            nodes = P_nodes[m]
            K = len(nodes) - 1
            for k in range(K):
                Pdot = (nodes[k + 1] - nodes[k]) * (K / dwell[m])
                for end in (k, k + 1):
                    name = f"flow[{m}][{v}][{k}][{end - k}]"
                    yield _Flow(name, m, A, nodes[end], unc, mult.get(name), Pdot, 0.0, (k, K))
            name = f"lyapunov[{m}][{v}]"
            yield _Flow(name, m, A, nodes[-1], unc, mult.get(name), None, 0.0)


def _float_margins(blocks: dict[str, np.ndarray]) -> dict[str, float]:
    return {k: float(np.linalg.eigvalsh((B + B.T) / 2).max()) for k, B in blocks.items()}


# ---------------------------------------------------------------------- exact checks


def _fmpq_mat(A: np.ndarray) -> flint.fmpq_mat:
    A = np.atleast_2d(np.asarray(A, float))
    return flint.fmpq_mat([[to_fmpq(x) for x in row] for row in A])


def _arb_mat(A: np.ndarray) -> flint.arb_mat:
    return flint.arb_mat([[flint.arb(float(x)) for x in row] for row in np.atleast_2d(np.asarray(A, float))])


def _fmpq_negative(B: flint.fmpq_mat, strict: bool) -> bool:
    """Exactly: is sym(B) negative definite (strict) or semidefinite? LDL^T of -sym(B) in
    rationals; for semidefinite, a zero pivot needs its whole remaining row to vanish."""
    n = B.nrows()
    half = flint.fmpq(1, 2)
    W = [[-(B[i, j] + B[j, i]) * half for j in range(n)] for i in range(n)]
    active = list(range(n))
    while active:
        k = active[0]
        d = W[k][k]
        if d < 0 or (strict and d == 0):
            return False
        rest = active[1:]
        if d == 0:
            if any(W[k][j] != 0 for j in rest):
                return False
            active = rest
            continue
        row_k = W[k]
        for i in rest:
            if W[i][k] == 0:
                continue
            f = W[i][k] / d
            row_i = W[i]
            for j in rest:
                row_i[j] -= f * row_k[j]
        active = rest
    return True


def _arb_negative_definite(B: flint.arb_mat) -> bool:
    """Rigorous: LDL^T of -sym(B) in ball arithmetic, every pivot's ball strictly positive."""
    n = B.nrows()
    W = [[-(B[i, j] + B[j, i]) / 2 for j in range(n)] for i in range(n)]
    for k in range(n):
        d = W[k][k]
        if not d > 0:
            return False
        for i in range(k + 1, n):
            f = W[i][k] / d
            for j in range(k + 1, n):
                W[i][j] -= f * W[k][j]
    return True


def _exact_block(A, P, unc, lam, beta: float, Pdot) -> flint.fmpq_mat:
    """The Lyapunov / S-procedure block in exact rationals (same formula as the float one)."""
    Aq, Pq = _fmpq_mat(A), _fmpq_mat(P)
    top = Aq.transpose() * Pq + Pq * Aq + _fmpq_mat(np.eye(len(P))) * to_fmpq(2 * beta) * Pq
    if Pdot is not None:
        top = top + Pdot
    if unc is None:
        return top
    Bq, Cq = _fmpq_mat(unc[0]), _fmpq_mat(unc[1])
    Lq = _fmpq_mat(np.diag(lam))
    k = len(lam)
    n = len(P)
    TL = top + Cq.transpose() * Lq * Cq
    TR = Pq * Bq
    rows = [[TL[i, j] for j in range(n)] + [TR[i, j] for j in range(k)] for i in range(n)]
    rows += [[TR[j, i] for j in range(n)] + [-Lq[i, j] for j in range(k)] for i in range(k)]
    return flint.fmpq_mat(rows)


def _exact_check(system: SwitchedSystem, P, decay_rate: float, dwell, P_nodes, mult) -> tuple[bool, str]:
    """Exact rational checks of every block; arb enclosures (ARB_PREC bits) for exp(A T)."""
    for m in system.modes:
        for k, Pk in enumerate(P_nodes[m] if P_nodes else (P[m],)):
            if not _fmpq_negative(-_fmpq_mat(Pk), strict=True):
                return False, f"P[{m}][{k}] > 0"
    node_q = {m: [_fmpq_mat(X) for X in nodes] for m, nodes in (P_nodes or {}).items()}
    for f in _flow_conditions(system, system.modes, P, decay_rate, dwell, P_nodes, mult):
        Pdot_q = None
        if f.segment is not None:  # (P_{k+1} - P_k) K / T exactly, from the stored nodes and T
            k, K = f.segment
            Pdot_q = (node_q[f.mode][k + 1] - node_q[f.mode][k]) * (to_fmpq(K) / to_fmpq(dwell[f.mode]))
        if not _fmpq_negative(_exact_block(f.A, f.P, f.unc, f.lam, f.beta, Pdot_q), strict=True):
            return False, f.name
    old = flint.ctx.prec
    flint.ctx.prec = ARB_PREC
    try:
        for (i, j), G in system.resets.items():
            if P_nodes is not None or dwell is None:
                Pj = P_nodes[j][0] if P_nodes is not None else P[j]
                Pi = P_nodes[i][-1] if P_nodes is not None else P[i]
                Gq = _fmpq_mat(G)
                B = Gq.transpose() * _fmpq_mat(Pj) * Gq - _fmpq_mat(Pi)
                if not _fmpq_negative(B, strict=P_nodes is not None):
                    return False, f"reset {i}->{j}"
            else:
                E = (_arb_mat(system.A[i][0]) * flint.arb(dwell[i])).exp()
                GE = _arb_mat(G) * E
                B = GE.transpose() * _arb_mat(P[j]) * GE - _arb_mat(P[i])
                if not _arb_negative_definite(B):
                    return False, f"dwell {i}->{j}"
    finally:
        flint.ctx.prec = old
    return True, ""


def verify(system: SwitchedSystem, P: dict[str, np.ndarray], *, decay_rate: float = 0.0,
           dwell: dict[str, float] | None = None, P_nodes: dict[str, tuple[np.ndarray, ...]] | None = None,
           multipliers: dict[str, np.ndarray] | None = None, margin: float = 1e-11, exact: bool = False
           ) -> tuple[bool, dict[str, float], bool | None, str]:
    """Re-check a certificate independently of the solver.

    Float check: every block's largest eigenvalue below -margin * ||block|| (the default margin is
    ~1e3 times the rounding error of a symmetric eigensolver, n eps ||block||; ``reset[...]``
    blocks of a common function may be singular and need only <= 1e-12 ||block||). Multipliers
    must be >= 0. Exact check (optional): rational LDL^T, arb enclosures of exp. Returns
    (ok, margins, exact_ok, message).
    """
    mult = multipliers or {}
    absent = [m for m in system.modes if (P_nodes is None and m not in P) or (P_nodes is not None and m not in P_nodes)]
    if absent:
        return False, {}, None, f"no Lyapunov matrix for mode {absent[0]}"
    missing = [f.name for f in _flow_conditions(system, system.modes, P, decay_rate, dwell, P_nodes, mult)
               if f.unc is not None and (f.lam is None or np.any(np.asarray(f.lam) < 0))]
    if missing:
        return False, {}, None, f"multipliers missing or negative for {missing[0]}"
    blocks = lmi_blocks(system, P, decay_rate=decay_rate, dwell=dwell, P_nodes=P_nodes, multipliers=mult)
    margins = _float_margins(blocks)
    bad = []
    for k, lam in margins.items():
        scale = max(np.linalg.norm(blocks[k], 2), 1e-300)
        semidefinite = k.startswith("reset")
        limit = 1e-12 * scale if semidefinite else -margin * scale
        if not lam < limit:
            bad.append(f"{k}: largest eigenvalue {lam:.3g}")
    if bad:
        return False, margins, None, "float check failed: " + "; ".join(bad[:3])
    if not exact:
        return True, margins, None, "float check passed"
    ok, where = _exact_check(system, P, decay_rate, dwell, P_nodes, mult)
    return ok, margins, ok, "float and exact checks passed" if ok else f"exact check failed at {where}"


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
        blk = _lyapunov_block(f.A, f.P, f.unc, lam, f.beta, f.Pdot, bmat=cp.bmat)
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


def common_lyapunov(system: SwitchedSystem, *, beta_tol: float = 1e-3, exact: bool = False,
                    progress: Progress = None) -> LmiResult:
    """The common quadratic Lyapunov function with the largest decay rate (module docstring).

    >>> a = np.array([[-1.0, 1.0], [-1.0, -1.0]])          # sym part -I: P = I, decay rate 1
    >>> r = common_lyapunov(SwitchedSystem({"a": (a,), "b": (a.T,)}, {}), beta_tol=1e-2)
    >>> r.verdict, round(r.decay_rate, 1)
    ('certified', 1.0)
    """
    if system.embeddings is None and len({system.dim(m) for m in system.modes}) != 1:
        raise ValueError("a common Lyapunov function needs all modes in one state space (or embeddings)")
    scales, common = _scales(system)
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


def dwell_time(system: SwitchedSystem, *, T_max: float = 10.0, tol: float = 1e-2, eps: float = 1e-7,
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
              tol: float = 1e-2, eps: float = 1e-7, exact: bool = False, progress: Progress = None) -> LmiResult:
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


def robust_dwell(system: SwitchedSystem, dwell: dict[str, float], *, segments: int = 4, eps: float = 1e-7,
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
    ex = None
    if exact and ok:
        Aq, Bq, Qq = _fmpq_mat(A), _fmpq_mat(B), _fmpq_mat(Qu)
        top = Qq * Aq.transpose() + Aq * Qq + Qq * to_fmpq(a)
        rows = [[top[i, j] for j in range(n)] + [Bq[i, j] for j in range(k)] for i in range(n)]
        rows += [[Bq[j, i] for j in range(n)] + [(-to_fmpq(m[i]) if i == j else flint.fmpq(0)) for j in range(k)]
                 for i in range(k)]
        ex = _fmpq_negative(-Qq, strict=True) and _fmpq_negative(flint.fmpq_mat(rows), strict=False)
        ok = ok and ex
    bound = np.sqrt(np.diag(Qu)[:coordinates] * m.sum() / a)
    msg = ("float" + (" and exact" if ex else "") + " checks passed") if ok else \
        f"check failed (largest eigenvalue {lam:.3g}, Q > 0: {pd}, exact: {ex})"
    return RateEllipsoid(Qu, a, m, bound, rel, ok, ex, status, msg)


def dwell_certificate(system: SwitchedSystem, dwell: dict[str, float], *, eps: float = 1e-7,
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
