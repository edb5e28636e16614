"""Theorems 1 and 2 for every parameter in a box (issue 15 item 3): conditions (a), (a'), (b).

A mode's parameter box (:class:`hybridwalk.model.parameter_box.ModeBox`) holds intervals of its
links' masses, COMs, lengths, inertias and N and of its drives' P, J, D, V; the gains are fixed.
Each condition is reduced to one point of the box (a *corner*), by the monotonicity below, or to
the relaxation of :mod:`hybridwalk.bounds.parametric`:

**T is Loewner-increasing in every P_k and V_k** (K1 >= 0). With u_k = e_{j(k)} - e_{n+k}
(j(k) the joint of drive k, e_{n+k} its motor coordinate) and f_k = e_{n+k},

    T = [[S^T P S, -S^T P], [-P S, V K1 + P]] = sum_k P_k u_k u_k^T + sum_k V_k K1_k f_k f_k^T,

a sum of positive semidefinite rank-one terms with coefficients P_k, V_k K1_k >= 0. Raising P_k
or V_k adds a positive semidefinite matrix, so for every p in the box T(p) >= T_lo := T(P_lo,
V_lo) (Loewner), and by Weyl's inequality lambda_min(T(p)) >= lambda_min(T_lo) and
T(p) - blkdiag(H, 0) >= T_lo - blkdiag(H, 0) for any H.

* (a) over the box: lambda_min(T(p)) > alpha(p) for all p holds when lambda_min(T_lo) (certified
  lower bound, exact rational LDL^T) > the certified alpha over joint box x parameter box
  (:func:`hybridwalk.bounds.parametric.alpha_over_box`); P, V and the masses are separate
  parameters, so (P_lo, V_lo, p_mass) is a point of the box for the sampled mass point p_mass
  where ||d tau_g/dq|| reaches ``sampled_lower``: T_lo - sampled_lower I not positive definite
  (exactly) refutes (a) at that point.
* (a') over the box: T_lo - blkdiag(H(w), 0) > 0 for every w of the relaxation at every q,
  certified by :func:`hybridwalk.bounds.alpha.certify_min_eigenvalue` on
  :class:`hybridwalk.bounds.parametric.BoxChainHessian` (whose float side gives the
  Loewner-largest H(w_hi(q)); H is Loewner-increasing in w). Refuted when x^T (T_lo - H) x < 0
  for every matrix of the relaxation at the witness, which includes the nominal masses; when the
  box's search does not certify, (a') is also checked with the masses, COMs and lengths fixed at
  the point where alpha's ``sampled_lower`` was attained (``over = "sampled_point"``), whose
  refutation is one at (P_lo, V_lo, that point).

**gamma_0 is increasing in N and D and decreasing in V** (K2, K3 >= 0). Per joint i,

    gamma_0,i = N0_i - 1/4 sum_{k on i} f(V_k, D_k),   f(V, D) = (V K3)^2 / (D + V K2),

df/dD = -(V K3)^2 / (D + V K2)^2 <= 0 and df/dV = V K3^2 (2 D + V K2) / (D + V K2)^2 >= 0. So every
gamma_0,i is smallest at the corner (N_lo, D_lo, V_hi), and since sym(R) > 0 <=> gamma_0 > 0
(the Schur complement, :mod:`hybridwalk.per_mode.theorems`, D + V K2 > 0),

* (b) over the box is certified when gamma_0 > 0 at that corner and refuted (at that point of the
  box) when it is not, both decided in exact rational arithmetic.

The theorem over the box is certified when (b) and (a) or (a') are (:func:`theorem`).
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import numpy as np

from hybridwalk.bounds.alpha import EigenCertificate, certify_min_eigenvalue
from hybridwalk.bounds.exact import certified_min_eigenvalue, is_positive_definite
from hybridwalk.bounds.parametric import BoxChainHessian, ParametricAlpha, alpha_over_box
from hybridwalk.derivation.symbolic import Derivation
from hybridwalk.model.chain import Mode
from hybridwalk.model.gains import ModeGains
from hybridwalk.model.parameter_box import ModeBox
from hybridwalk.per_mode.modes import BOXES, CertifyOptions, Theorem, theorem
from hybridwalk.per_mode.theorems import dissipation_matrix, gamma_exact, stiffness_matrix
from hybridwalk.verdicts import Verdict

__all__ = ["gamma_0_exact", "T_CORNER", "GAMMA_CORNER", "RobustConditionA", "RobustConditionB", "RobustBox", "RobustMode",
           "robust_condition_a", "robust_condition_b", "robust_alpha", "certify_mode_over_box"]

#: The corner of the box where lambda_min(T) and T - blkdiag(H, 0) are smallest (module docstring).
T_CORNER = {"P": "lo", "V": "lo"}
#: The corner where every gamma_0,i, hence the margin of (b), is smallest.
GAMMA_CORNER = {"N": "lo", "D": "lo", "V": "hi"}


@dataclass(frozen=True)
class RobustConditionA:
    """(a) over the box: lambda_min(T_lo) against alpha over joint box x parameter box.

    verdict : "certified" (lambda_min_T > alpha_upper), "refuted" (T_lo - alpha_sampled I is not
              positive definite, exactly: (a) fails at a point of the box), else "not_found"
    """

    verdict: Verdict
    lambda_min_T: float
    alpha_upper: float
    alpha_sampled: float
    margin: float
    relative_margin: float

    def to_record(self) -> dict[str, Any]:
        return {"verdict": self.verdict, "corner": dict(T_CORNER), "lambda_min_T": self.lambda_min_T,
                "alpha_upper": self.alpha_upper, "alpha_sampled": self.alpha_sampled, "margin": self.margin,
                "relative_margin": self.relative_margin}


@dataclass(frozen=True)
class RobustConditionB:
    """(b) over the box, decided exactly at the corner (N_lo, D_lo, V_hi) (module docstring).

    gamma_0         : gamma_0,i at that corner per joint (floats of the exact values)
    lambda_min_sym_R: certified lower bound of lambda_min(sym R) at that corner
    gamma           : the paper's (15), N (D + V K2) - (V K3)^2 / 4, at that corner (single support)
    """

    verdict: Verdict
    gamma_0: tuple[float, ...]
    gamma: tuple[float, ...] | None
    lambda_min_sym_R: float

    def to_record(self) -> dict[str, Any]:
        return {"verdict": self.verdict, "corner": dict(GAMMA_CORNER), "gamma_0": list(self.gamma_0),
                "gamma": None if self.gamma is None else list(self.gamma),
                "lambda_min_sym_R": self.lambda_min_sym_R, "method": "exact rational gamma_0 at the corner"}


@dataclass(frozen=True, eq=False)
class RobustBox:
    """One mode on one joint box, over the parameter box: alpha, (a), (a') and the theorem."""

    box: str
    alpha: ParametricAlpha
    condition_a: RobustConditionA
    condition_a_prime: EigenCertificate
    theorem: Theorem
    a_prime_over: str = "box"   # "box", or "sampled_point": refuted at alpha's sampled point

    def to_record(self) -> dict[str, Any]:
        where = {"over": self.a_prime_over, "corner": dict(T_CORNER)} | (
            {"point": self.alpha.point_values()} if self.a_prime_over == "sampled_point" else {})
        return {"alpha": self.alpha.to_record(), "condition_a": self.condition_a.to_record(),
                "condition_a_prime": self.condition_a_prime.to_record() | where,
                "theorem": self.theorem.to_record()}


@dataclass(frozen=True, eq=False)
class RobustMode:
    """Everything certified about one mode and its gains over its parameter box."""

    mode: str
    gains: ModeGains
    parameters: dict[str, Any]
    condition_b: RobustConditionB
    boxes: dict[str, RobustBox]

    def to_record(self) -> dict[str, Any]:
        g = self.gains
        return {"gains": {"K1": g.K1.tolist(), "K2": g.K2.tolist(), "K3": g.K3.tolist()},
                "parameters": self.parameters, "condition_b": self.condition_b.to_record(),
                "boxes": {k: b.to_record() for k, b in self.boxes.items()}}


def robust_condition_a(box: ModeBox, K1: np.ndarray, alpha: ParametricAlpha) -> RobustConditionA:
    """(a) over the box (module docstring)."""
    T_lo = stiffness_matrix(box.corner(**T_CORNER), K1)
    lam = certified_min_eigenvalue(T_lo)
    verdict: Verdict = ("certified" if lam > alpha.upper else
                        "refuted" if not is_positive_definite(T_lo, alpha.sampled_lower) else "not_found")
    return RobustConditionA(verdict, lam, alpha.upper, alpha.sampled_lower, lam - alpha.upper,
                            lam / alpha.upper - 1)


def gamma_0_exact(mode: Mode, K2: np.ndarray, K3: np.ndarray) -> list[Fraction]:
    """gamma_0,i = N0_i - 1/4 sum_{k on i} (V_k K3_k)^2 / (D_k + V_k K2_k), in rationals."""
    out = [Fraction(link.N) for link in mode.links]
    for k, d in enumerate(mode.drives):
        v3, z = Fraction(d.V) * Fraction(float(K3[k])), Fraction(d.D) + Fraction(d.V) * Fraction(float(K2[k]))
        out[d.joint] -= v3 * v3 / (4 * z)
    return out


def robust_condition_b(box: ModeBox, K2: np.ndarray, K3: np.ndarray) -> RobustConditionB:
    """(b) over the box (module docstring), exactly at the corner (N_lo, D_lo, V_hi)."""
    worst = box.corner(**GAMMA_CORNER)
    g0 = gamma_0_exact(worst, K2, K3)
    assert np.allclose([float(x) for x in g0], np.diag(gamma_exact(worst, K2, K3)), rtol=1e-9, atol=1e-12)
    square = worst.n_drives == worst.n_joints and np.array_equal(worst.S, np.eye(worst.n_joints))
    gamma = (tuple(float(x) for x in worst.N * (worst.D + worst.V * K2) - (worst.V * K3) ** 2 / 4)
             if square else None)
    return RobustConditionB("certified" if min(g0) > 0 else "refuted", tuple(float(x) for x in g0), gamma,
                            certified_min_eigenvalue(dissipation_matrix(worst, K2, K3)))


def _a_prime(d: Derivation, T: np.ndarray, joints: str, options: CertifyOptions, enc: BoxChainHessian
             ) -> EigenCertificate:
    return certify_min_eigenvalue(d, T, c=0.0, box=joints, tol=options.eig_tol, max_boxes=options.max_boxes,
                                  max_seconds=options.max_seconds, seed=options.seed, enclosure=enc)


def robust_alpha(d: Derivation, box: ModeBox, joints: str, options: CertifyOptions) -> ParametricAlpha:
    """alpha over ``joints`` x the parameter box with the options' tolerance and budgets."""
    return alpha_over_box(d, box, joints, tol=options.tol, max_boxes=options.max_boxes,
                          max_seconds=options.max_seconds, seed=options.seed)


def certify_mode_over_box(d: Derivation, box: ModeBox, gains: ModeGains, options: CertifyOptions = CertifyOptions(),
                          *, alphas: dict[str, ParametricAlpha] | None = None) -> RobustMode:
    """(a), (a'), (b) and the theorem on every joint box of :data:`BOXES` for every parameter in
    ``box``. ``alphas`` (joint box -> result) reuses alpha bounds already computed for this chain
    (a mirror's are its source's; they do not depend on the gains)."""
    K1, K2, K3 = (np.asarray(getattr(gains, k), float) for k in ("K1", "K2", "K3"))
    b = robust_condition_b(box, K2, K3)
    T_lo = stiffness_matrix(box.corner(**T_CORNER), K1)
    enc = BoxChainHessian(d, box)
    boxes = {}
    for joints in BOXES:
        alpha = (alphas or {}).get(joints) or robust_alpha(d, box, joints, options)
        a = robust_condition_a(box, K1, alpha)
        ap = _a_prime(d, T_lo, joints, options, enc)
        at = "box"
        if ap.verdict != "certified":        # try to refute at the point where alpha was attained
            point = alpha.sampled_point
            at_point = _a_prime(d, T_lo, joints, options, BoxChainHessian(d, ModeBox(point, point, point, ())))
            if at_point.verdict == "refuted":
                ap, at = at_point, "sampled_point"
        boxes[joints] = RobustBox(joints, alpha, a, ap, theorem(a, ap, b.verdict), at)
    return RobustMode(d.mode.name, gains, box.to_record(), b, boxes)
