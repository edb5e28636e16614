"""Per-mode stability of the PDD + desired gravity compensation controllers (paper §III.B).

Matrices (docs/design.md §4; diagonal P, J, D, V, N and gains K1, K2, K3 are vectors over the drives,
S the selection matrix of eq. (5), the identity in single support):

    T   = [[S^T P S, -S^T P], [-P S, V K1 + P]]              T_S (9), T_D (13)
    R   = [[N, 0], [V K3 S, D + V K2]]                        dissipation matrix of (23)
    gamma   = N (D + V K2) - (V K3)^2 / 4                     (15), single support only
    gamma_0 = N0 - 1/4 S^T (V K3)^2 (D + V K2)^-1 S           exact DS condition (docs/design.md §4)

Theorems 1 and 2: the equilibrium (q_d, theta_d, 0, 0) is unique and globally asymptotically
stable if (a) lambda_min(T) > alpha >= ||d tau_g/dq|| and (b) sym(R) > 0. Weaker than (a) and
enough for the same proof: (a') T - blkdiag(d tau_g/dq(q), 0) > 0 for all q, which makes the
auxiliary function W of (19) strictly convex. The paper's gamma_0 (16) multiplies a j x j by an
n x n matrix and is undefined for j != n; (b) reduces exactly to gamma_0 > 0 through the Schur
complement of sym(R) (its lower-right block D + V K2 is diagonal positive), and in single support
to gamma / (D + V K2) > 0, i.e. the paper's (15).

Every lambda_min reported here is a *certified* lower bound (exact rational LDL^T, see
:mod:`hybridwalk.bounds.exact`), never a bare floating-point eigenvalue.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import brentq

from hybridwalk.bounds.exact import certified_min_eigenvalue
from hybridwalk.model.chain import Mode
from hybridwalk.verdicts import Verdict

__all__ = [
    "stiffness_matrix", "dissipation_matrix", "gamma_paper", "gamma_exact", "uniform_K1_for_lambda",
    "Margins", "theorem_margins",
]


def stiffness_matrix(mode: Mode, K1: np.ndarray) -> np.ndarray:
    """T_S (9) or T_D (13): [[S^T P S, -S^T P], [-P S, V K1 + P]], size (j + n)."""
    S, P = mode.S, np.diag(mode.P)
    top = np.hstack([S.T @ P @ S, -S.T @ P])
    bottom = np.hstack([-P @ S, np.diag(mode.V * np.asarray(K1, float)) + P])
    return np.vstack([top, bottom])


def dissipation_matrix(mode: Mode, K2: np.ndarray, K3: np.ndarray) -> np.ndarray:
    """R = [[N, 0], [V K3 S, D + V K2]] of (23) (DS: K3 acts on each drive's own link rate)."""
    S = mode.S
    top = np.hstack([np.diag(mode.N), np.zeros((mode.n_joints, mode.n_drives))])
    bottom = np.hstack([np.diag(mode.V * np.asarray(K3, float)) @ S, np.diag(mode.D + mode.V * np.asarray(K2, float))])
    return np.vstack([top, bottom])


def gamma_paper(mode: Mode, K2: np.ndarray, K3: np.ndarray) -> np.ndarray | None:
    """The paper's gamma (15), N (D + V K2) - (V K3)^2 / 4 per joint; None where its dimensions
    do not agree (over-actuated modes, where the paper's (16) is undefined)."""
    if mode.n_drives != mode.n_joints or not np.array_equal(mode.S, np.eye(mode.n_joints)):
        return None
    VK3 = mode.V * np.asarray(K3, float)
    return mode.N * (mode.D + mode.V * np.asarray(K2, float)) - VK3 ** 2 / 4


def gamma_exact(mode: Mode, K2: np.ndarray, K3: np.ndarray) -> np.ndarray:
    """gamma_0 = N0 - 1/4 S^T (V K3)^2 (D + V K2)^-1 S, the Schur complement of sym(R) (j x j).

    Per joint i: N0_ii - 1/4 sum over its drives k of (V_k K3_k)^2 / (D_k + V_k K2_k); diagonal
    because each drive acts on one joint. In single support it equals gamma / (D + V K2).
    """
    VK3 = mode.V * np.asarray(K3, float)
    Z = mode.D + mode.V * np.asarray(K2, float)
    S = mode.S
    return np.diag(mode.N) - 0.25 * S.T @ np.diag(VK3 ** 2 / Z) @ S


def uniform_K1_for_lambda(mode: Mode, lam: float, *, K1_max: float = 1e6) -> float:
    """The uniform gain K1 (same for every drive) with lambda_min(T(K1)) = lam.

    lambda_min(T) rises monotonically with K1 towards lambda_min of [[S^T P S, -S^T P],
    [-P S, P]] + the limit of the Schur complement, so a bracketing root finder is exact enough;
    used to recover the gains behind the paper's Table II.
    """
    def f(k: float) -> float:
        return float(np.linalg.eigvalsh(stiffness_matrix(mode, np.full(mode.n_drives, k))).min()) - lam

    if f(0.0) >= 0:
        return 0.0
    if f(K1_max) <= 0:
        raise ValueError(f"lambda_min(T) = {lam} is not reachable with K1 <= {K1_max} (limit {f(K1_max) + lam:.4f})")
    return float(brentq(f, 0.0, K1_max, xtol=1e-12, rtol=1e-14))


@dataclass(frozen=True, eq=False)
class Margins:
    """Certified quantities of Theorems 1/2 for one mode and gain set (alpha not included).

    lambda_min_T      : certified lower bound of lambda_min(T)
    lambda_min_sym_R  : certified lower bound of lambda_min((R + R^T) / 2)
    gamma             : the paper's gamma (15) per joint, or None (DS)
    gamma_0           : the exact Schur form per joint (certified lower bound of its minimum in
                        ``lambda_min_gamma_0``)
    condition_b       : the verdict of (b), sym(R) > 0: "certified" when lambda_min_sym_R > 0;
                        else "not_found" (a lower bound <= 0 does not prove sym(R) indefinite)
    """

    lambda_min_T: float
    lambda_min_sym_R: float
    gamma: np.ndarray | None
    lambda_min_gamma: float | None
    gamma_0: np.ndarray
    lambda_min_gamma_0: float
    condition_b: Verdict

    def to_record(self) -> dict[str, Any]:
        """The ``margins`` record of certificate.json: each value with its method or form."""
        return {
            "lambda_min_T": {"value": self.lambda_min_T, "method": "exact rational LDL^T of T - c I"},
            "lambda_min_sym_R": {"value": self.lambda_min_sym_R, "method": "exact rational LDL^T"},
            "gamma": None if self.gamma is None else {
                "values": np.asarray(self.gamma, float).tolist(), "lambda_min": self.lambda_min_gamma,
                "form": "paper (15): N (D + V K2) - (V K3)^2 / 4"},
            "gamma_0": {"values": np.asarray(self.gamma_0, float).tolist(), "lambda_min": self.lambda_min_gamma_0,
                        "form": "exact Schur complement: N0 - 1/4 S^T (V K3)^2 (D + V K2)^-1 S"},
            "condition_b": self.condition_b,
        }


def theorem_margins(mode: Mode, K1: np.ndarray, K2: np.ndarray, K3: np.ndarray) -> Margins:
    """lambda_min(T), lambda_min(sym R), gamma (15) and gamma_0, each certified exactly.

    >>> from hybridwalk.model.chain import load_model
    >>> mode = load_model("pendulum1").mode("ss")                   # P = 400, V = 6, N = 0.2
    >>> m = theorem_margins(mode, [10.0], [1.0], [0.0])
    >>> exact = (2 * 400 + 60 - (4 * 400 ** 2 + 60 ** 2) ** 0.5) / 2  # lambda_min [[P, -P], [-P, V K1 + P]]
    >>> bool(exact - 1e-6 <= m.lambda_min_T <= exact), round(m.lambda_min_sym_R, 6), m.gamma   # K3 = 0: N
    (True, 0.2, array([6.2]))
    """
    T = stiffness_matrix(mode, K1)
    R = dissipation_matrix(mode, K2, K3)
    g = gamma_paper(mode, K2, K3)
    g0 = gamma_exact(mode, K2, K3)
    lam_R = certified_min_eigenvalue(R)
    return Margins(
        lambda_min_T=certified_min_eigenvalue(T),
        lambda_min_sym_R=lam_R,
        gamma=g,
        lambda_min_gamma=None if g is None else certified_min_eigenvalue(np.diag(g)),
        gamma_0=np.diag(g0).copy(),
        lambda_min_gamma_0=certified_min_eigenvalue(g0),
        condition_b="certified" if lam_R > 0 else "not_found",
    )
