"""Lyapunov certificates for switched linear systems with resets, by LMIs (cvxpy + Clarabel).

A switched system here is a set of modes i, each with state dimension n_i and one or more
vertex matrices A_i^(v) (x' = A x for every A in their convex hull), and resets
x_j(t+) = G_ij x_i(t-) for the allowed transitions i -> j (DESIGN §7). Two searches:

* :func:`common_lyapunov`: one P > 0 with A^T P + P A <= -2 beta P for every vertex of every mode
  and G^T P G <= P for every reset (all modes of the same dimension): stability under arbitrary
  switching, with the largest decay rate beta found by bisection. Affine in A, so the vertex
  conditions cover the whole polytope.
* :func:`dwell_time`: Geromel and Colaneri (2006), with resets: P_i > 0,
  A_i^T P_i + P_i A_i < 0 and exp(A_i^T T_i) G_ij^T P_j G_ij exp(A_i T_i) - P_i < 0 for every
  transition; then every switching signal that stays at least T_i in mode i is asymptotically
  stable. Uniform T* by bisection, then mode-dependent T_i by bisection mode by mode. Needs
  one matrix per mode (exp is not convex in A).

The solver only proposes: every returned certificate is re-checked by :func:`verify`, in floating
point with explicit margins (largest eigenvalue of each LMI block) and, on request, exactly
(rational LDL^T of -block, with exp(A T) enclosed in arb ball arithmetic by python-flint). A
solver status of "optimal_inaccurate" is never a certificate by itself; when the check fails,
the search is retried with the fallback solver (SCS), and a certificate that still fails its
check is reported as not found, with the reason. States are balanced (x = D z, D diagonal)
before the LMIs, and the certificate is returned in the original coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cvxpy as cp
import flint
import numpy as np
import scipy.linalg

from .exact import is_positive_definite, to_fmpq

__all__ = ["SwitchedSystem", "LmiResult", "common_lyapunov", "dwell_time", "verify", "lmi_blocks"]

_FROM_CVXPY = {"optimal": "solved", "optimal_inaccurate": "inaccurate", "infeasible": "infeasible",
               "infeasible_inaccurate": "infeasible", "unbounded": "solver_error"}
SOLVERS = ("CLARABEL", "SCS")


@dataclass(frozen=True)
class SwitchedSystem:
    """Modes with vertex matrices and resets. ``transitions`` lists the allowed (i, j)."""

    A: dict[str, tuple[np.ndarray, ...]]
    resets: dict[tuple[str, str], np.ndarray]

    @property
    def modes(self) -> tuple[str, ...]:
        return tuple(self.A)

    def dim(self, mode: str) -> int:
        return self.A[mode][0].shape[0]


@dataclass(frozen=True)
class LmiResult:
    """A certificate (verdict "certified") or an honest "not_found" with the reason.

    P           : mode -> Lyapunov matrix (the same matrix for every mode of a common one)
    decay_rate  : beta of a common function (V' <= -2 beta V), else None
    dwell       : mode -> dwell time T_i (dwell-time certificates), else None
    margins     : name of each LMI block -> its largest eigenvalue (must be < 0), float check
    exact       : True/False when the exact check ran, None when not requested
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


# ------------------------------------------------------------------------------- balancing


def _balance(system: SwitchedSystem) -> dict[str, np.ndarray]:
    """Diagonal scalings D_i (x_i = D_i z_i) that balance the rows and columns of the modes'
    matrices (scipy's matrix_balance on the sum of |A|), as powers of 2, so rounding is exact."""
    scales = {}
    for m, vertices in system.A.items():
        total = sum(np.abs(A) for A in vertices)
        _, (s, _) = scipy.linalg.matrix_balance(total + 1e-300, permute=False, separate=True)
        scales[m] = np.asarray(s, float)
    return scales


def _scaled(system: SwitchedSystem, scales: dict[str, np.ndarray]) -> SwitchedSystem:
    A = {m: tuple(np.diag(1 / scales[m]) @ V @ np.diag(scales[m]) for V in vs) for m, vs in system.A.items()}
    G = {(i, j): np.diag(1 / scales[j]) @ Gm @ np.diag(scales[i]) for (i, j), Gm in system.resets.items()}
    return SwitchedSystem(A, G)


# --------------------------------------------------------------------------- LMI blocks


def lmi_blocks(system: SwitchedSystem, P: dict[str, np.ndarray], *, decay_rate: float = 0.0,
               dwell: dict[str, float] | None = None) -> dict[str, np.ndarray]:
    """The matrices that must be negative definite, by name (floating point)."""
    blocks = {}
    for m in system.modes:
        blocks[f"P[{m}] > 0"] = -P[m]
        for v, A in enumerate(system.A[m]):
            blocks[f"lyapunov[{m}][{v}]"] = A.T @ P[m] + P[m] @ A + 2 * decay_rate * P[m]
    for (i, j), G in system.resets.items():
        if dwell is None:
            blocks[f"reset[{i}->{j}]"] = G.T @ P[j] @ G - P[i]
        else:
            E = scipy.linalg.expm(system.A[i][0] * dwell[i])
            blocks[f"dwell[{i}->{j}]"] = E.T @ G.T @ P[j] @ G @ E - P[i]
    return blocks


def _float_margins(blocks: dict[str, np.ndarray]) -> dict[str, float]:
    return {k: float(np.linalg.eigvalsh((B + B.T) / 2).max()) for k, B in blocks.items()}


def _arb_mat(A: np.ndarray) -> flint.arb_mat:
    return flint.arb_mat([[flint.arb(float(x)) for x in row] for row in np.asarray(A, float)])


def _arb_negative_definite(B: flint.arb_mat) -> bool:
    """Rigorous: LDL^T of -B in ball arithmetic, every pivot's ball strictly positive."""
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


def _exact_check(system: SwitchedSystem, P: dict[str, np.ndarray], decay_rate: float,
                 dwell: dict[str, float] | None) -> bool:
    """Exact rational checks of the Lyapunov and reset blocks; arb enclosures for exp(A T)."""
    for m in system.modes:
        if not is_positive_definite(P[m]):
            return False
        Pq = [[to_fmpq(x) for x in row] for row in P[m]]
        beta2 = to_fmpq(2 * decay_rate)
        for A in system.A[m]:
            n = A.shape[0]
            Aq = [[to_fmpq(x) for x in row] for row in A]
            # -(A^T P + P A + 2 beta P), exactly in rationals, then an exact LDL^T test
            neg = [[-(sum((Aq[k][i] * Pq[k][j] + Pq[i][k] * Aq[k][j]) for k in range(n)) + beta2 * Pq[i][j])
                    for j in range(n)] for i in range(n)]
            if not _fmpq_positive_definite(neg):
                return False
    for (i, j), G in system.resets.items():
        if dwell is None:
            n = G.shape[1]
            Gq = [[to_fmpq(x) for x in row] for row in G]
            Pj = [[to_fmpq(x) for x in row] for row in P[j]]
            Pi = [[to_fmpq(x) for x in row] for row in P[i]]
            PG = [[sum(Pj[a][b] * Gq[b][c] for b in range(len(Pj))) for c in range(n)] for a in range(len(Pj))]
            neg = [[Pi[r][c] - sum(Gq[a][r] * PG[a][c] for a in range(len(Pj))) for c in range(n)] for r in range(n)]
            if not _fmpq_positive_definite(neg, strict=False):
                return False
        else:
            E = (_arb_mat(system.A[i][0]) * flint.arb(dwell[i])).exp()
            Ga, Pj, Pi = _arb_mat(G), _arb_mat(P[j]), _arb_mat(P[i])
            B = E.transpose() * Ga.transpose() * Pj * Ga * E - Pi
            if not _arb_negative_definite(B):
                return False
    return True


def _fmpq_positive_definite(W: list[list], strict: bool = True) -> bool:
    """Exact LDL^T test of a rational symmetric matrix (strict: > 0; else >= 0 via a tiny
    positive shift is NOT used: a reset block may be singular, so >= 0 is tested by pivoting
    out exact zero rows)."""
    n = len(W)
    W = [list(r) for r in W]
    active = list(range(n))
    while active:
        k = active[0]
        d = W[k][k]
        if d < 0 or (strict and d == 0):
            return False
        if d == 0:  # positive semidefinite needs the whole row to vanish
            if any(W[k][j] != 0 for j in active):
                return False
            active.pop(0)
            continue
        rest = active[1:]
        for i in rest:
            if W[i][k] == 0:
                continue
            f = W[i][k] / d
            for j in rest:
                W[i][j] -= f * W[k][j]
        active = rest
    return True


def verify(system: SwitchedSystem, P: dict[str, np.ndarray], *, decay_rate: float = 0.0,
           dwell: dict[str, float] | None = None, margin: float = 1e-9, exact: bool = False
           ) -> tuple[bool, dict[str, float], bool | None, str]:
    """Re-check a certificate independently of the solver.

    Float check: every block's largest eigenvalue below -margin * scale (scale = the block's
    norm; reset blocks G^T P G - P may be singular and need only <= 0). Exact check (optional):
    rational LDL^T, arb enclosures of exp. Returns (ok, margins, exact_ok, message).
    """
    blocks = lmi_blocks(system, P, decay_rate=decay_rate, dwell=dwell)
    margins = _float_margins(blocks)
    bad = []
    for k, lam in margins.items():
        scale = max(np.linalg.norm(blocks[k], 2), 1e-300)
        limit = margin * scale if not k.startswith("reset") else 1e-12 * scale
        if not lam < (-limit if not k.startswith("reset") else limit):
            bad.append(f"{k}: largest eigenvalue {lam:.3g}")
    if bad:
        return False, margins, None, "float check failed: " + "; ".join(bad[:3])
    if not exact:
        return True, margins, None, "float check passed"
    ok = _exact_check(system, P, decay_rate, dwell)
    return ok, margins, ok, "float and exact checks passed" if ok else "exact check failed"


# ----------------------------------------------------------------------------- searches


def _solve(problem: cp.Problem, solver: str) -> str:
    try:
        if solver == "SCS":
            problem.solve(solver=cp.SCS, eps=1e-9, max_iters=200_000)
        else:
            problem.solve(solver=cp.CLARABEL)
    except cp.error.SolverError:
        return "solver_error"
    return _FROM_CVXPY.get(problem.status, "solver_error")


def _feasible_common(sys_s: SwitchedSystem, beta: float, eps: float, solver: str):
    n = sys_s.dim(sys_s.modes[0])
    P = cp.Variable((n, n), symmetric=True)
    cons = [P >> np.eye(n)]
    for m in sys_s.modes:
        for A in sys_s.A[m]:
            cons.append(A.T @ P + P @ A + 2 * beta * P << -eps * np.eye(n))
    for G in sys_s.resets.values():
        cons.append(G.T @ P @ G - P << 0)
    prob = cp.Problem(cp.Minimize(cp.lambda_max(P)), cons)
    status = _solve(prob, solver)
    return status, (None if P.value is None else (P.value + P.value.T) / 2)


def common_lyapunov(system: SwitchedSystem, *, eps: float = 1e-6, beta_tol: float = 1e-3,
                    exact: bool = False, progress=None) -> LmiResult:
    """The common quadratic Lyapunov function with the largest decay rate (see module doc)."""
    dims = {system.dim(m) for m in system.modes}
    if len(dims) != 1:
        raise ValueError("a common Lyapunov function needs all modes in one state space")
    scales = _balance(system)
    sys_s = _scaled(system, scales)
    D = scales[system.modes[0]]
    last_status = None
    for solver in SOLVERS:
        status, Ps = _feasible_common(sys_s, 0.0, eps, solver)
        last_status = status
        if Ps is None:
            if status == "infeasible":
                return LmiResult("common", "not_found", solver, status, {}, None, None, {}, None,
                                 f"no common quadratic Lyapunov function: {solver} reports {status}")
            continue
        P = np.diag(1 / D) @ Ps @ np.diag(1 / D)
        ok, margins, ex, msg = verify(system, {m: P for m in system.modes}, exact=exact)
        if not ok:
            continue
        # bisection on the decay rate, keeping the best verified certificate
        lo, hi = 0.0, max(float(max(np.abs(np.linalg.eigvals(A)).max() for vs in sys_s.A.values() for A in vs)), 1.0)
        best = (0.0, P, margins, ex, msg)
        while hi - lo > beta_tol * max(hi, 1.0):
            mid = (lo + hi) / 2
            if progress:
                progress(f"common decay rate {mid:.4g}")
            st, Pm = _feasible_common(sys_s, mid, eps, solver)
            if Pm is None:
                hi = mid
                continue
            Pm = np.diag(1 / D) @ Pm @ np.diag(1 / D)
            okm, mm, exm, msgm = verify(system, {m: Pm for m in system.modes}, decay_rate=mid, exact=exact)
            if okm:
                lo, best = mid, (mid, Pm, mm, exm, msgm)
            else:
                hi = mid
        beta, P, margins, ex, msg = best
        return LmiResult("common", "certified", solver, status, {m: P for m in system.modes}, beta, None, margins,
                         ex, msg)
    return LmiResult("common", "not_found" if last_status == "infeasible" else "check_failed", SOLVERS[-1],
                     last_status, {}, None, None, {}, None,
                     f"no verified common Lyapunov function (last solver status {last_status})")


def _feasible_dwell(sys_s: SwitchedSystem, dwell: dict[str, float], eps: float, solver: str):
    P = {m: cp.Variable((sys_s.dim(m), sys_s.dim(m)), symmetric=True) for m in sys_s.modes}
    cons = []
    for m in sys_s.modes:
        n = sys_s.dim(m)
        cons.append(P[m] >> np.eye(n))
        A = sys_s.A[m][0]
        cons.append(A.T @ P[m] + P[m] @ A << -eps * np.eye(n))
    for (i, j), G in sys_s.resets.items():
        E = scipy.linalg.expm(sys_s.A[i][0] * dwell[i])
        GE = G @ E
        cons.append(GE.T @ P[j] @ GE - P[i] << -eps * np.eye(sys_s.dim(i)))
    prob = cp.Problem(cp.Minimize(sum(cp.lambda_max(P[m]) for m in sys_s.modes)), cons)
    status = _solve(prob, solver)
    if any(P[m].value is None for m in sys_s.modes):
        return status, None
    return status, {m: (P[m].value + P[m].value.T) / 2 for m in sys_s.modes}


def _try_dwell(system, sys_s, scales, dwell, eps, exact, solver):
    status, Ps = _feasible_dwell(sys_s, dwell, eps, solver)
    if Ps is None:
        return status, None
    P = {m: np.diag(1 / scales[m]) @ Ps[m] @ np.diag(1 / scales[m]) for m in system.modes}
    ok, margins, ex, msg = verify(system, P, dwell=dwell, exact=exact)
    return status, ((P, margins, ex, msg) if ok else None)


def dwell_time(system: SwitchedSystem, *, T_max: float = 10.0, tol: float = 1e-2, eps: float = 1e-6,
               mode_dependent: bool = True, exact: bool = False, progress=None) -> LmiResult:
    """The smallest certified (uniform, then mode-dependent) dwell time, by bisection."""
    if any(len(v) != 1 for v in system.A.values()):
        raise ValueError("dwell-time conditions need one matrix per mode")
    scales = _balance(system)
    sys_s = _scaled(system, scales)
    modes = system.modes
    for solver in SOLVERS:
        status, found = _try_dwell(system, sys_s, scales, {m: T_max for m in modes}, eps, exact, solver)
        if found is None:
            continue
        lo, hi, best = 0.0, T_max, (dict.fromkeys(modes, T_max), found, status)
        while hi - lo > tol * max(hi, 1e-3):
            mid = (lo + hi) / 2
            if progress:
                progress(f"uniform dwell time {mid:.4g} s")
            st, f = _try_dwell(system, sys_s, scales, dict.fromkeys(modes, mid), eps, exact, solver)
            if f is None:
                lo = mid
            else:
                hi, best = mid, (dict.fromkeys(modes, mid), f, st)
        dwell, found, status = best
        if mode_dependent:
            for m in modes:
                lo, hi = 0.0, dwell[m]
                while hi - lo > tol * max(hi, 1e-3):
                    mid = (lo + hi) / 2
                    trial = dwell | {m: mid}
                    if progress:
                        progress(f"dwell time of {m} {mid:.4g} s")
                    st, f = _try_dwell(system, sys_s, scales, trial, eps, exact, solver)
                    if f is None:
                        lo = mid
                    else:
                        hi, dwell, found, status = mid, trial, f, st
        P, margins, ex, msg = found
        return LmiResult("dwell_time", "certified", solver, status, P, None, dwell, margins, ex, msg)
    return LmiResult("dwell_time", "not_found", SOLVERS[-1], status, {}, None, None, {}, None,
                     f"no verified dwell-time certificate with T <= {T_max} s (last solver status {status})")
