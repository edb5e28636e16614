"""The control laws and the compliant dynamics of the paper, as CasADi expressions.

One place for eqs. (1)-(4), (7)-(8), (10)-(12), (14): :mod:`hybridwalk.derivation.codegen` turns these into
the generated functions, and everything downstream (controller runtime, simulation, stability
checks) calls those functions. Diagonal matrices (P, J, D, V, N, gains K1, K2, K3) are vectors;
S is the n_drives x n_joints selection matrix of eq. (5) (the identity in single support).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from hybridwalk.model.gains import FEEDFORWARDS

__all__ = ["gravity_split", "gravity_compensation", "motor_equilibrium", "motor_equilibrium_rate", "pdd_control",
           "rate_feedforward", "FEEDFORWARDS", "compliant_dynamics"]


def gravity_split(S: np.ndarray) -> np.ndarray:
    """(S^T)^+ = S (S^T S)^-1: splits each joint's gravity torque equally over its drives."""
    return S @ np.linalg.inv(S.T @ S)


def gravity_compensation(tau_g_star: ca.SX, K1: ca.SX, P: np.ndarray, V: np.ndarray, S: np.ndarray) -> ca.SX:
    """u_gc = -V^-1 (V K1 P^-1 + I) (S^T)^+ tau_g(q*), eqs. (8) and (12).

    With diagonal V, K1, P this is -(K1 / P + 1 / V) * ((S^T)^+ tau_g(q*)), elementwise.
    """
    return -(K1 / ca.DM(P) + ca.DM(1.0 / V)) * ca.mtimes(ca.DM(gravity_split(S)), tau_g_star)


def motor_equilibrium(q_d: ca.SX, tau_g_d: ca.SX, P: np.ndarray, S: np.ndarray) -> ca.SX:
    """theta_d = S q_d - P^-1 (S^T)^+ tau_g(q_d), eqs. (10) and (14)."""
    return ca.mtimes(ca.DM(S), q_d) - ca.mtimes(ca.DM(gravity_split(S)), tau_g_d) / ca.DM(P)


def motor_equilibrium_rate(dq_d, dtau_g_dq_d, P: np.ndarray, S: np.ndarray):
    """theta_d' = S q_d' - P^-1 (S^T)^+ (d tau_g / d q)(q_d) q_d', the time derivative of
    :func:`motor_equilibrium` along a moving reference (``dtau_g_dq_d`` the gravity Jacobian at q_d)."""
    return ca.mtimes(ca.DM(S), dq_d) - ca.mtimes(ca.DM(gravity_split(S)), ca.mtimes(dtau_g_dq_d, dq_d)) / ca.DM(P)


def rate_feedforward(kind: str, dtheta_d, dq_d, K2, K3, S: np.ndarray):
    """The voltage added to law (7) / (11) by a reference-rate feedforward (beyond the paper):

        "none"  : 0 (the paper's law);
        "motor" : K2 theta_d', so that the motor-rate term becomes -K2 (theta' - theta_d');
        "rates" : K2 theta_d' + K3 S q_d', so that both rate terms act on the errors,
                  -K2 (theta' - theta_d') - K3 S (q' - q_d').

    Along a still reference (q_d' = 0) it is zero, so the equilibria, the per-mode theorems and the
    switched certificates (about constant references) are the same for every kind."""
    if kind not in FEEDFORWARDS:
        raise ValueError(f"feedforward must be one of {', '.join(FEEDFORWARDS)}, got {kind!r}")
    if kind == "none":
        return ca.DM.zeros(np.asarray(S).shape[0])
    out = K2 * dtheta_d
    return out + K3 * ca.mtimes(ca.DM(S), dq_d) if kind == "rates" else out


def pdd_control(q_d, q, theta, dq, dtheta, K1, K2, K3, u_gc, S: np.ndarray):
    """u = K1 (S q_d - theta) - K2 theta' - K3 S q' + u_gc, eqs. (7) and (11).

    In double support each drive feeds back the rate of its own link (K3 S q'; docs/design.md §3).
    The argument ``q`` is unused by the law itself (it enters through u_gc when q* = q).
    """
    Sd = ca.DM(S)
    return K1 * (ca.mtimes(Sd, q_d) - theta) - K2 * dtheta - K3 * ca.mtimes(Sd, dq) + u_gc


def compliant_dynamics(q, theta, dq, dtheta, u, M, C, tau_g, N, P, J, D, V, S):
    """(q'', theta'') of the link-plus-motor dynamics, eqs. (1)-(4):

        M(q) q'' + N q' + C(q, q') q' + S^T P (S q - theta) = tau_g(q)
        J theta'' + D theta' + P (theta - S q)               = V u
    """
    Sd = ca.DM(S)
    spring = ca.DM(P) * (ca.mtimes(Sd, q) - theta)
    link_rhs = tau_g - ca.DM(N) * dq - ca.mtimes(C, dq) - ca.mtimes(Sd.T, spring)
    ddq = ca.solve(M, link_rhs)
    ddtheta = (ca.DM(V) * u - ca.DM(D) * dtheta + spring) / ca.DM(J)
    return ddq, ddtheta
