"""The independent re-check of a certificate that no common quadratic Lyapunov function exists.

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

import operator
from dataclasses import dataclass
from typing import Callable

import numpy as np

from hybridwalk.bounds.exact import certified_lower_bound, fmpq_matrix, fmpq_positive, to_fmpq
from hybridwalk.switched.check import FLOAT_MARGIN, SEMIDEFINITE_TOL
from hybridwalk.switched.systems import SwitchedSystem

__all__ = ["STRONG_STATEMENT", "WEAK_STATEMENT", "MatrixArithmetic", "FLOAT", "EXACT", "flow_vertices", "adjoint",
           "DualCheck", "verify_infeasibility"]

#: The primal problem a verified dual certificate proves infeasible (module docstring).
STRONG_STATEMENT = ("no P >= 0, P != 0, with He(P_i A_i^(v)) <= 0 for every mode i and vertex v and "
                    "G_ij^T P_j G_ij <= P_i for every reset (P_i = Phi_i^T P Phi_i); quantitatively, every P >= 0 "
                    "with the reset inequalities has max_iv lambda_max(He(P_i A_i^(v))) >= (mu / trace_Z) tr P")
WEAK_STATEMENT = ("no P > 0 with He(P_i A_i^(v)) < 0 for every mode i and vertex v and G_ij^T P_j G_ij <= P_i "
                  "for every reset (P_i = Phi_i^T P Phi_i)")


@dataclass(frozen=True)
class MatrixArithmetic:
    """The matrix arithmetic of :func:`adjoint`: data -> matrix, product, transpose."""

    const: Callable
    mul: Callable
    T: Callable


#: numpy (and cvxpy expressions: ``@`` and ``.T``), and exact rationals (python-flint fmpq_mat).
FLOAT = MatrixArithmetic(np.asarray, operator.matmul, lambda X: X.T)
EXACT = MatrixArithmetic(fmpq_matrix, operator.mul, lambda X: X.transpose())


def flow_vertices(system: SwitchedSystem) -> list[tuple[str, str, np.ndarray]]:
    """(name, mode, A) for every flow inequality He(P_i A) < 0 of a common function: one per
    vertex of :meth:`SwitchedSystem.vertices` (2^k sign patterns per vertex of an uncertain mode),
    named ``lyapunov[mode][v]`` with v the index in that list."""
    return [(f"lyapunov[{m}][{v}]", m, A) for m in system.modes for v, A in enumerate(system.vertices(m))]


def adjoint(system: SwitchedSystem, Z: dict, W: dict, arith: MatrixArithmetic = FLOAT):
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
    Zq = {k: fmpq_matrix(X) for k, X in Z.items()}
    Wq = {k: fmpq_matrix(X) for k, X in W.items()}
    for what, X in [(f"Z {k}", X) for k, X in Zq.items()] + [(f"W {i}->{j}", X) for (i, j), X in Wq.items()]:
        if not fmpq_positive(X, semidefinite=True):
            return DualCheck(False, False, margins, False, None, trace, f"exact check failed: {what} is not PSD")
    if not any(X[d, d] > 0 for X in Zq.values() for d in range(X.nrows())):
        return DualCheck(False, False, margins, False, None, trace, "exact check failed: every Z is zero")
    Mq = adjoint(system, Zq, Wq, EXACT)
    if fmpq_positive(Mq):
        eye = fmpq_matrix(np.eye(Mq.nrows()))
        lam = float(np.linalg.eigvalsh((M + M.T) / 2).min())
        step = max(1e-6 * abs(lam), 1e-14 * float(np.abs(M).max()))
        mu = certified_lower_bound(lam, lambda c: fmpq_positive(Mq - eye * to_fmpq(c)), step)
        return DualCheck(True, True, margins, True, mu, trace,
                         f"float and exact checks passed: M positive definite, lambda_min(M) > {mu:.6g}, "
                         f"sum tr Z = {trace:.6g}")
    if fmpq_positive(Mq, semidefinite=True):
        return DualCheck(True, False, margins, True, None, trace,
                         "float and exact checks passed: M positive semidefinite (weak form), sum tr Z > 0")
    return DualCheck(False, False, margins, False, None, trace, "exact check failed: M is not PSD")
