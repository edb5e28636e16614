"""The rigid-body dynamics of the floating-base sagittal biped, derived with sympy.

The tree is :class:`hybridwalk.model.biped.PlanarBiped` (q = [x, z, pitch, q_phys], 9
coordinates); its kinematics is :func:`hybridwalk.model.biped.frames` evaluated over sympy's
sin/cos, so this module differentiates the very forward kinematics the tests evaluate. With
p_b(q) the world position of body b's centre of mass and phi_b(q) its absolute angle (rotation
about +y), the Jacobians Jv_b = dp_b/dq (2 x 9) and Jw_b = dphi_b/dq (1 x 9, constant: the angles
are sums of coordinates) give, by d'Alembert's principle (Kane's equations),

    M(q)    = sum_b  m_b Jv_b^T Jv_b + I_b Jw_b^T Jw_b                       (9 x 9)
    h(q,q') = sum_b  m_b Jv_b^T (Jv_b' q') + g(q),   g(q) = dV/dq,  V = sum_b m_b g_0 z_b

so that M q'' + h = tau (tau the generalised forces: joint torques on q_phys, contact forces through
J^T lambda). Planar rotation has no gyroscopic term (Jw_b' = 0). h = C(q, q') q' + g(q) is the
same bias Pinocchio's ``rnea(q, v, 0)`` returns (tests/test_derivation_floating.py).

**Sites** are the places the ground can hold, per foot (left, then right), seven coordinates:
:data:`hybridwalk.model.biped.SITE_NAMES` = ankle x, ankle z, foot angle (the foot frame), heel x, heel z, toe x, toe z (the
sole's contact points of :class:`hybridwalk.model.biped.FootGeometry`). A contact set is a choice
of rows: a flat foot holds its frame (3 rows), a heel or toe contact that point (2 rows). For the
14 sites s(q) the module gives J_s = ds/dq and the bias J_s' q' (so s'' = J_s q'' + J_s' q').

The expressions are not simplified (a simplification costs seconds and gains nothing after
CasADi's common-subexpression sharing); :func:`floating_functions` translates them with
:func:`hybridwalk.derivation.codegen.to_casadi` and caches the CasADi functions per biped for the
process (they are not written to the derivations folder).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import sympy as sp

from hybridwalk.derivation.codegen import to_casadi
from hybridwalk.model.biped import SIDES, SITE_NAMES, PlanarBiped, frames, world_point

__all__ = ["FloatingDerivation", "FloatingFunctions", "derive_floating", "floating_functions"]


@dataclass(frozen=True)
class FloatingDerivation:
    """The sympy expressions of the biped's dynamics (see the module docstring)."""

    biped: PlanarBiped
    q: tuple[sp.Symbol, ...]
    dq: tuple[sp.Symbol, ...]
    mass_matrix: sp.Matrix      # M(q), 9 x 9
    bias: sp.Matrix             # h(q, q') = C q' + g, 9 x 1
    gravity: sp.Matrix          # g(q) = dV/dq, 9 x 1
    potential: sp.Expr          # V(q)
    com: sp.Matrix              # whole-body centre of mass (x, z), 2 x 1
    sites: sp.Matrix            # s(q), 14 x 1
    site_jacobian: sp.Matrix    # J_s = ds/dq, 14 x 9
    site_bias: sp.Matrix        # J_s' q', 14 x 1
    seconds: float              # wall time of the derivation


@dataclass(frozen=True)
class FloatingFunctions:
    """CasADi functions of a :class:`FloatingDerivation`, inputs q (9) and dq (9):

    ``dynamics(q, dq) -> (M, h, g)``, ``sites(q, dq) -> (s, J_s, J_s' q')``,
    ``energy(q, dq) -> (T, V, com)`` (kinetic and potential energy, centre of mass)."""

    biped: PlanarBiped
    dynamics: ca.Function
    sites: ca.Function
    energy: ca.Function
    derivation_seconds: float
    translation_seconds: float


def _rate(expr_vector: sp.Matrix, q: sp.Matrix, dq: sp.Matrix) -> sp.Matrix:
    """d/dt of expressions of q: jacobian(e, q) q'."""
    return expr_vector.jacobian(q) * dq


def derive_floating(biped: PlanarBiped) -> FloatingDerivation:
    """M, h, g, V, the centre of mass and the foot sites of ``biped`` (module docstring)."""
    start = time.perf_counter()
    n = biped.n_q
    q = sp.Matrix(sp.symbols(f"q0:{n}", real=True))
    dq = sp.Matrix(sp.symbols(f"dq0:{n}", real=True))
    f = frames(biped, list(q), sp.sin, sp.cos)
    g0 = sp.Float(biped.gravity)
    M = sp.zeros(n, n)
    coriolis = sp.zeros(n, 1)
    V = sp.Integer(0)
    com = sp.zeros(2, 1)
    for b in biped.bodies:
        p = sp.Matrix(world_point(f[b.name], b.com, sp.sin, sp.cos))
        Jv = p.jacobian(q)
        Jw = sp.Matrix([f[b.name][2]]).jacobian(q)
        m, inertia = sp.Float(b.mass), sp.Float(b.inertia)
        M += m * (Jv.T * Jv) + inertia * (Jw.T * Jw)
        coriolis += m * (Jv.T * _rate(Jv * dq, q, dq))
        V += m * g0 * p[1]
        com += m * p
    com /= sp.Float(biped.mass)
    gravity = sp.Matrix([V]).jacobian(q).T
    site_list = []
    for side in SIDES:  # in SITE_NAMES order: the frame, the heel, the toe
        frame = f[biped.foot_body(side)]
        site_list += list(frame)
        for point in biped.foot.contact_points:
            site_list += list(world_point(frame, point, sp.sin, sp.cos))
    assert len(site_list) == len(SIDES) * len(SITE_NAMES)
    sites = sp.Matrix(site_list)
    Js = sites.jacobian(q)
    site_bias = _rate(Js * dq, q, dq)
    return FloatingDerivation(biped, tuple(q), tuple(dq), M, coriolis + gravity, gravity, V, com, sites, Js,
                              site_bias, time.perf_counter() - start)


def _blocks_sx(d: FloatingDerivation, blocks: list[sp.Matrix], q: ca.SX, dq: ca.SX) -> list[ca.SX]:
    symbols = {s: q[i] for i, s in enumerate(d.q)} | {s: dq[i] for i, s in enumerate(d.dq)}
    flat = [e for b in blocks for e in b]  # row-major
    sx = to_casadi(flat, symbols)
    out, at = [], 0
    for b in blocks:
        rows, cols = b.shape
        vals = sx[at:at + rows * cols]
        out.append(ca.vertcat(*[ca.horzcat(*vals[r * cols:(r + 1) * cols]) for r in range(rows)]))
        at += rows * cols
    return out


@lru_cache(maxsize=8)
def floating_functions(biped: PlanarBiped) -> FloatingFunctions:
    """The CasADi functions of :func:`derive_floating` (cached per biped for the process)."""
    d = derive_floating(biped)
    start = time.perf_counter()
    n = biped.n_q
    q, dq = ca.SX.sym("q", n), ca.SX.sym("dq", n)
    M, h, g, V, com, s, Js, sb = _blocks_sx(d, [d.mass_matrix, d.bias, d.gravity, sp.Matrix([d.potential]), d.com,
                                                d.sites, d.site_jacobian, d.site_bias], q, dq)
    T = 0.5 * ca.dot(dq, ca.mtimes(M, dq))
    out = FloatingFunctions(
        biped,
        ca.Function("floating_dynamics", [q, dq], [M, h, g], ["q", "dq"], ["M", "h", "g"]),
        ca.Function("floating_sites", [q, dq], [s, Js, sb], ["q", "dq"], ["s", "J", "Jdot_dq"]),
        ca.Function("floating_energy", [q, dq], [T, V, com], ["q", "dq"], ["T", "V", "com"]),
        d.seconds, 0.0)
    return FloatingFunctions(out.biped, out.dynamics, out.sites, out.energy, d.seconds,
                             time.perf_counter() - start)
