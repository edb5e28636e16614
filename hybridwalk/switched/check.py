"""The independent re-check of switched-system certificates (numpy and python-flint; no cvxpy).

A switched system (:class:`SwitchedSystem`, defined here so that checking needs nothing from the
solver side) and the matrix inequalities its certificates must satisfy (:func:`lmi_blocks`):
Lyapunov blocks He(P A) + 2 beta P (with the S-procedure block when a mode carries structured
uncertainty), resets G^T P_j G - P_i, Geromel-Colaneri dwell blocks exp(A_i T_i)^T G^T P_j G
exp(A_i T_i) - P_i, and the piecewise-linear flow blocks of a robust dwell certificate.

:func:`verify` checks them in floating point, with a margin relative to each block's norm, and on
request exactly: every float of a certificate is a rational number, so the blocks are formed in
exact rational arithmetic (python-flint ``fmpq_mat``) and tested by LDL^T with every pivot
positive (Sylvester); the matrix exponentials of the dwell conditions are enclosed in ball
arithmetic (``arb_mat.exp`` at :data:`ARB_PREC` bits) and the LDL^T runs on balls, every pivot's
ball strictly positive. The searches of :mod:`hybridwalk.switched.lmi` only propose; this module decides.

Certificates of infeasibility (:func:`verify_infeasibility`, the theorem of alternatives for a
common quadratic Lyapunov function). Write P_i = Phi_i^T P Phi_i (Phi_i = I without embeddings),
F_iv(P) = He(P_i A_i^(v)) for every mode i and vertex v (:meth:`SwitchedSystem.vertices`) and
R_ij(P) = G_ij^T P_j G_ij - P_i for every reset. With <X, Y> = tr(X Y), their adjoints are

    <F_iv(P), Z> = <P, Phi_i (A Z + Z A^T) Phi_i^T>,
    <R_ij(P), W> = <P, Phi_j G W G^T Phi_j^T - Phi_i W Phi_i^T>,

so for dual matrices Z_iv >= 0 (n_i x n_i), W_ij >= 0 (n_i x n_i) and the adjoint matrix

    M = sum_iv Phi_i (A_i^(v) Z_iv + Z_iv A_i^(v)T) Phi_i^T
        + sum_ij (Phi_j G_ij W_ij G_ij^T Phi_j^T - Phi_i W_ij Phi_i^T)                  (:func:`adjoint`)

every symmetric P satisfies  <P, M> = sum_iv <F_iv(P), Z_iv> + sum_ij <R_ij(P), W_ij>.

* Strong form (M positive definite, M - mu I > 0 with mu > 0): take any P >= 0, P != 0, with
  R_ij(P) <= 0. The reset terms are <= 0 (R <= 0, W >= 0), so sum_iv <F_iv(P), Z_iv> >= <P, M>
  >= mu tr P > 0, and <F, Z> <= lambda_max(F) tr Z gives
  max_iv lambda_max(He(P_i A_i^(v))) >= mu tr(P) / sum_iv tr(Z_iv) > 0:
  **no P >= 0, P != 0, with He(P_i A_i^(v)) <= 0 for every vertex and G^T P_j G <= P_i for every
  reset** (non-strict; a fortiori no P > 0 with strict flow inequalities, at any decay rate, and
  no P >= I with He(P_i A) <= -eps I for any eps >= 0).
* Weak form (M only semidefinite, sum tr Z_iv > 0): a P > 0 with He(P_i A_i^(v)) < 0 for every
  vertex and R_ij(P) <= 0 would give 0 <= <P, M> = sum <F, Z> + sum <R, W> < 0, since some
  Z_iv != 0: **no P > 0 with strict flow inequalities and G^T P_j G <= P_i**.

The check: every Z, W exactly symmetric, PSD exactly (rational LDL^T), M formed exactly from the
stored rationals and positive definite (or semidefinite) by rational LDL^T, with a certified
lower bound mu of lambda_min(M); the float check reports Jacobi-scaled smallest eigenvalues
(diag(X)^-1/2 X diag(X)^-1/2, invariant under the diagonal state scalings).
"""

from __future__ import annotations

import contextlib
import itertools
import operator
from dataclasses import dataclass, field
from typing import Callable

import flint
import numpy as np
import scipy.linalg

from hybridwalk.bounds.exact import certified_lower_bound, to_fmpq

__all__ = ["SwitchedSystem", "Symmetry", "lmi_blocks", "verify", "arb_matrix", "arb_precision", "ARB_PREC",
           "FLOAT_MARGIN", "SEMIDEFINITE_TOL", "flow_vertices", "adjoint", "DualCheck", "verify_infeasibility",
           "STRONG_STATEMENT", "WEAK_STATEMENT"]

#: Ball-arithmetic precision (bits) of the exact checks of exp(A T).
ARB_PREC = 128
#: Float check: every block's largest eigenvalue must be below -FLOAT_MARGIN * ||block||.
FLOAT_MARGIN = 1e-11
#: Float check of a semidefinite block: largest eigenvalue <= SEMIDEFINITE_TOL * ||block||.
SEMIDEFINITE_TOL = 1e-12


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


# ------------------------------------------------------------------------- LMI blocks


def _lyapunov_block(A: np.ndarray, P, unc, lam, beta: float, Pdot=None, bmat=np.block, diag=np.diag):
    """He(P A) + 2 beta P (+ Pdot), with the S-procedure block for the uncertainty (B, C)."""
    top = A.T @ P + P @ A + 2 * beta * P
    if Pdot is not None:
        top = top + Pdot
    if unc is None:
        return top
    B, C = unc
    L = diag(lam)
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


def arb_matrix(A: np.ndarray) -> flint.arb_mat:
    """A float matrix as an arb_mat of exact balls (every binary64 number is a dyadic rational)."""
    return flint.arb_mat(np.atleast_2d(np.asarray(A, float)).tolist())


@contextlib.contextmanager
def arb_precision(bits: int = ARB_PREC):
    """Run a block with python-flint's working precision at ``bits`` (restored afterwards)."""
    old = flint.ctx.prec
    flint.ctx.prec = bits
    try:
        yield
    finally:
        flint.ctx.prec = old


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
    with arb_precision(ARB_PREC):
        for (i, j), G in system.resets.items():
            if P_nodes is not None or dwell is None:
                Pj = P_nodes[j][0] if P_nodes is not None else P[j]
                Pi = P_nodes[i][-1] if P_nodes is not None else P[i]
                Gq = _fmpq_mat(G)
                B = Gq.transpose() * _fmpq_mat(Pj) * Gq - _fmpq_mat(Pi)
                if not _fmpq_negative(B, strict=P_nodes is not None):
                    return False, f"reset {i}->{j}"
            else:
                E = (arb_matrix(system.A[i][0]) * flint.arb(dwell[i])).exp()
                GE = arb_matrix(G) * E
                B = GE.transpose() * arb_matrix(P[j]) * GE - arb_matrix(P[i])
                if not _arb_negative_definite(B):
                    return False, f"dwell {i}->{j}"
    return True, ""


def verify(system: SwitchedSystem, P: dict[str, np.ndarray], *, decay_rate: float = 0.0,
           dwell: dict[str, float] | None = None, P_nodes: dict[str, tuple[np.ndarray, ...]] | None = None,
           multipliers: dict[str, np.ndarray] | None = None, margin: float = FLOAT_MARGIN, exact: bool = False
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
        limit = SEMIDEFINITE_TOL * scale if semidefinite else -margin * scale
        if not lam < limit:
            bad.append(f"{k}: largest eigenvalue {lam:.3g}")
    if bad:
        return False, margins, None, "float check failed: " + "; ".join(bad[:3])
    if not exact:
        return True, margins, None, "float check passed"
    ok, where = _exact_check(system, P, decay_rate, dwell, P_nodes, mult)
    return ok, margins, ok, "float and exact checks passed" if ok else f"exact check failed at {where}"


# ------------------------------------------------------- certificates of infeasibility (dual)

#: The primal problem a verified dual certificate proves infeasible (module docstring).
STRONG_STATEMENT = ("no P >= 0, P != 0, with He(P_i A_i^(v)) <= 0 for every mode i and vertex v and "
                    "G_ij^T P_j G_ij <= P_i for every reset (P_i = Phi_i^T P Phi_i); quantitatively, every P >= 0 "
                    "with the reset inequalities has max_iv lambda_max(He(P_i A_i^(v))) >= (mu / trace_Z) tr P")
WEAK_STATEMENT = ("no P > 0 with He(P_i A_i^(v)) < 0 for every mode i and vertex v and G_ij^T P_j G_ij <= P_i "
                  "for every reset (P_i = Phi_i^T P Phi_i)")


@dataclass(frozen=True)
class _Arith:
    """The matrix arithmetic of :func:`adjoint`: data -> matrix, product, transpose."""

    const: Callable
    mul: Callable
    T: Callable


#: numpy (and cvxpy expressions: ``@`` and ``.T``), and exact rationals (python-flint fmpq_mat).
FLOAT = _Arith(np.asarray, operator.matmul, lambda X: X.T)
EXACT = _Arith(_fmpq_mat, operator.mul, lambda X: X.transpose())


def flow_vertices(system: SwitchedSystem) -> list[tuple[str, str, np.ndarray]]:
    """(name, mode, A) for every flow inequality He(P_i A) < 0 of a common function: one per
    vertex of :meth:`SwitchedSystem.vertices` (2^k sign patterns per vertex of an uncertain mode),
    named ``lyapunov[mode][v]`` with v the index in that list."""
    return [(f"lyapunov[{m}][{v}]", m, A) for m in system.modes for v, A in enumerate(system.vertices(m))]


def adjoint(system: SwitchedSystem, Z: dict, W: dict, arith: _Arith = FLOAT):
    """The adjoint matrix of the dual (module docstring), on the common space:

        M = sum_iv Phi_i (A Z_iv + Z_iv A^T) Phi_i^T + sum_ij (Phi_j G W_ij G^T Phi_j^T - Phi_i W_ij Phi_i^T),

    so that <P, M> = sum_iv <He(P_i A), Z_iv> + sum_ij <G^T P_j G - P_i, W_ij> for every symmetric P.
    ``Z`` by flow name (:func:`flow_vertices`), ``W`` by transition (i, j); in the arithmetic
    ``arith`` (``FLOAT`` for numpy or cvxpy unknowns, ``EXACT`` for fmpq_mat)."""
    c, mul, T = arith.const, arith.mul, arith.T

    def embed(X, m):
        if system.embeddings is None:
            return X
        Phi = c(system.embeddings[m])
        return mul(mul(Phi, X), T(Phi))

    total = None
    for name, m, A in flow_vertices(system):
        Aq, X = c(A), Z[name]
        term = embed(mul(Aq, X) + mul(X, T(Aq)), m)
        total = term if total is None else total + term
    for (i, j), G in system.resets.items():
        Gq, X = c(G), W[(i, j)]
        total = total + embed(mul(mul(Gq, X), T(Gq)), j) - embed(X, i)
    return total


def _scaled_min_eigenvalue(X: np.ndarray) -> float:
    """lambda_min(D^-1/2 X D^-1/2), D = diag(X), over the rows with a positive diagonal (invariant
    under diagonal scalings of the state), and at most 0 when a row is zero (an eigenvalue 0);
    -inf when X cannot be PSD (a negative diagonal entry, or a zero one with a nonzero row)."""
    d = np.diag(X)
    keep = d > 0
    if np.any(d < 0) or np.any(X[~keep] != 0):
        return -np.inf
    s = 1 / np.sqrt(d[keep])
    lam = float(np.linalg.eigvalsh(X[np.ix_(keep, keep)] * s[:, None] * s[None, :]).min()) if keep.any() else 0.0
    return lam if keep.all() else min(lam, 0.0)


@dataclass(frozen=True)
class DualCheck:
    """The re-check of a dual certificate (module docstring).

    ok             : the certificate proves :attr:`statement`
    strong         : M positive definite (strong form), else semidefinite (weak form)
    margins        : "Z:<flow>", "W:<i->j>", "adjoint" -> Jacobi-scaled smallest eigenvalue (float)
    exact          : True/False when the exact check ran, None when not requested
    min_eigenvalue : mu with lambda_min(M) > mu proven exactly (strong form, exact check), else None
    trace          : sum_iv tr Z_iv
    """

    ok: bool
    strong: bool
    margins: dict[str, float]
    exact: bool | None
    min_eigenvalue: float | None
    trace: float
    message: str

    @property
    def statement(self) -> str:
        return "" if not self.ok else STRONG_STATEMENT if self.strong else WEAK_STATEMENT


def _dual_shape_error(system: SwitchedSystem, Z: dict, W: dict) -> str:
    need = [(f"Z {name}", Z.get(name), system.dim(m)) for name, m, _ in flow_vertices(system)]
    need += [(f"W {i}->{j}", W.get((i, j)), system.dim(i)) for i, j in system.resets]
    for what, X, n in need:
        if X is None:
            return f"{what} missing"
        X = np.asarray(X)
        if X.shape != (n, n) or not np.all(np.isfinite(X)) or not np.array_equal(X, X.T):
            return f"{what} must be a finite, exactly symmetric {n} x {n} matrix"
    return ""


def verify_infeasibility(system: SwitchedSystem, Z: dict[str, np.ndarray], W: dict[tuple[str, str], np.ndarray], *,
                         margin: float = FLOAT_MARGIN, exact: bool = True) -> DualCheck:
    """Re-check a certificate that no common quadratic Lyapunov function exists (module docstring).

    Float: every Z, W with Jacobi-scaled smallest eigenvalue >= -SEMIDEFINITE_TOL, sum tr Z > 0,
    and M's > ``margin`` (strong form) or >= -SEMIDEFINITE_TOL (weak form). Exact (``exact``):
    Z, W PSD and M positive definite (or semidefinite) by rational LDL^T of the stored values, and
    a certified lower bound of lambda_min(M). Uncertain modes are taken by their vertices."""
    error = _dual_shape_error(system, Z, W)
    if error:
        return DualCheck(False, False, {}, None, None, 0.0, error)
    Z = {k: np.asarray(v, float) for k, v in Z.items()}
    W = {k: np.asarray(v, float) for k, v in W.items()}
    M = adjoint(system, Z, W)
    margins = ({f"Z:{name}": _scaled_min_eigenvalue(Z[name]) for name, _, _ in flow_vertices(system)}
               | {f"W:{i}->{j}": _scaled_min_eigenvalue(W[(i, j)]) for i, j in system.resets}
               | {"adjoint": _scaled_min_eigenvalue((M + M.T) / 2)})
    trace = float(sum(np.trace(Z[name]) for name, _, _ in flow_vertices(system)))
    bad = [f"{k} (scaled smallest eigenvalue {v:.3g})" for k, v in margins.items()
           if k != "adjoint" and not v >= -SEMIDEFINITE_TOL]
    strong = margins["adjoint"] > margin
    if not strong and not margins["adjoint"] >= -SEMIDEFINITE_TOL:
        bad.append(f"adjoint matrix M not PSD (scaled smallest eigenvalue {margins['adjoint']:.3g})")
    if not trace > 0:
        bad.append("every Z is zero")
    if bad:
        return DualCheck(False, False, margins, None, None, trace, "float check failed: " + "; ".join(bad[:3]))
    if not exact:
        return DualCheck(True, strong, margins, None, None, trace, "float check passed (exact check not run)")
    return _exact_dual(system, Z, W, M, margins, trace)


def _exact_dual(system: SwitchedSystem, Z, W, M: np.ndarray, margins: dict[str, float], trace: float) -> DualCheck:
    """The exact half of :func:`verify_infeasibility`: rational LDL^T of every Z, W and of M."""
    Zq = {k: _fmpq_mat(X) for k, X in Z.items()}
    Wq = {k: _fmpq_mat(X) for k, X in W.items()}
    for what, X in [(f"Z {k}", X) for k, X in Zq.items()] + [(f"W {i}->{j}", X) for (i, j), X in Wq.items()]:
        if not _fmpq_negative(-X, strict=False):
            return DualCheck(False, False, margins, False, None, trace, f"exact check failed: {what} is not PSD")
    if not any(X[d, d] > 0 for X in Zq.values() for d in range(X.nrows())):
        return DualCheck(False, False, margins, False, None, trace, "exact check failed: every Z is zero")
    Mq = adjoint(system, Zq, Wq, EXACT)
    if _fmpq_negative(-Mq, strict=True):
        eye = _fmpq_mat(np.eye(Mq.nrows()))
        lam = float(np.linalg.eigvalsh((M + M.T) / 2).min())
        step = max(1e-6 * abs(lam), 1e-14 * float(np.abs(M).max()))
        mu = certified_lower_bound(lam, lambda c: _fmpq_negative(eye * to_fmpq(c) - Mq, strict=True), step)
        return DualCheck(True, True, margins, True, mu, trace,
                         f"float and exact checks passed: M positive definite, lambda_min(M) > {mu:.6g}, "
                         f"sum tr Z = {trace:.6g}")
    if _fmpq_negative(-Mq, strict=False):
        return DualCheck(True, False, margins, True, None, trace,
                         "float and exact checks passed: M positive semidefinite (weak form), sum tr Z > 0")
    return DualCheck(False, False, margins, False, None, trace, "exact check failed: M is not PSD")
