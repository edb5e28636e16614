"""Symbolic mechanics of a planar chain with sympy: U_g, tau_g, d tau_g/dq, M(q), C(q, dq).

For link ``m`` with absolute angle ``phi_m = axis_m + q_1 + ... + q_m`` the unit vectors along and
across the link are (x forward, z up)::

    e_a(phi) = (sin phi, cos phi),      e_c(phi) = d e_a / d phi = (cos phi, -sin phi)

and every point of the chain is a sum of such vectors with constant coefficients. Hence

* U_g(q) = g sum_m m_m z(c_m)  and  tau_g = -(dU_g/dq)^T  (paper eq. (1), (6)), by sympy ``diff``;
* d tau_g/dq = jacobian of tau_g (= -Hess U_g, symmetric);
* M(q) = sum_m m_m J_m^T J_m + I_m w_m^T w_m  (J_m the COM Jacobian, w_m = [1 .. 1 0 .. 0]),
  whose entries are formed with e_a(a).e_a(b) = e_c(a).e_c(b) = cos(a - b) and
  e_a(a).e_c(b) = sin(a - b), so no trigonometric simplification is ever needed;
* C(q, dq) from the Christoffel symbols of M:
  C_ij = sum_k 1/2 (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) dq_k  (so dM/dt - 2C is skew).

LSS is not derived: :func:`mirror` re-labels the RSS derivation with the LSS map to the physical
joints (docs/design.md §2). No string is ever sympified; model numbers enter as ``sympy.Float``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import sympy as sp

from hybridwalk.errors import ModelError
from hybridwalk.model.chain import Mode, Model

__all__ = ["Derivation", "derive", "derive_all", "mirror", "gravity_torque"]


@dataclass(frozen=True)
class Derivation:
    """The symbolic model of one mode. Matrices are ``sympy.ImmutableMatrix``.

    q, dq       : joint coordinates and rates (sympy symbols, in the mode's order)
    potential   : U_g(q), gravity potential energy
    tau_g       : n x 1, tau_g(q) = -(dU_g/dq)^T                          (paper eq. (1))
    dtau_g_dq   : n x n, d tau_g/dq, symmetric                            (paper eq. (6))
    mass_matrix : n x n, M(q)                                             (paper eq. (1))
    coriolis    : n x n, C(q, dq) from Christoffel symbols                (paper eq. (1))
    com         : 2 x 1, (x, z) of the chain's centre of mass, base joint at the origin
    joints      : 2 x (n + 1), (x, z) of each joint and of the chain's end point
    angles      : n x 1, absolute link angles phi_m(q)
    moments     : (n, 2) floats (A_m, B_m) with U_g = g sum_m A_m cos phi_m - B_m sin phi_m
    """

    model_name: str
    mode: Mode
    gravity: float
    q: tuple[sp.Symbol, ...]
    dq: tuple[sp.Symbol, ...]
    potential: sp.Expr
    tau_g: sp.ImmutableMatrix
    dtau_g_dq: sp.ImmutableMatrix
    mass_matrix: sp.ImmutableMatrix
    coriolis: sp.ImmutableMatrix
    com: sp.ImmutableMatrix
    joints: sp.ImmutableMatrix
    angles: sp.ImmutableMatrix
    moments: np.ndarray
    mirrored_from: str | None = None

    @property
    def n(self) -> int:
        return len(self.q)


def _num(x: float) -> sp.Expr:
    """A model number as sympy: exact multiples of pi/2 (link axes) stay exact, others Float."""
    k = round(x / (math.pi / 2))
    if x == k * (math.pi / 2):
        return sp.Integer(k) * sp.pi / 2
    return sp.Integer(int(x)) if x == int(x) else sp.Float(x)


# A planar vector is a list of terms (coefficient, link index, kind), kind "a" (along) or "c".
_Term = tuple[sp.Expr, int, str]


def _xz(terms: list[_Term], phi: list[sp.Expr]) -> tuple[sp.Expr, sp.Expr]:
    x = sum((c * (sp.sin(phi[m]) if k == "a" else sp.cos(phi[m])) for c, m, k in terms), sp.Integer(0))
    z = sum((c * (sp.cos(phi[m]) if k == "a" else -sp.sin(phi[m])) for c, m, k in terms), sp.Integer(0))
    return x, z


def _column(terms: list[_Term], j: int) -> list[_Term]:
    """d/dq_j of a point: q_j turns every link m >= j, e_a -> e_c and e_c -> -e_a."""
    return [(c, m, "c") if k == "a" else (-c, m, "a") for c, m, k in terms if m >= j]


# A trigonometric polynomial in relative link angles psi_ab = phi_a - phi_b (a >= b):
# {("cos" | "sin", a, b): coefficient}. Products of along/across vectors land here exactly.
_Trig = dict[tuple[str, int, int], float]


def _dot(u: list[_Term], v: list[_Term], into: _Trig, scale: float) -> None:
    """Add scale * (u . v) to ``into``, with e_a(a).e_a(b) = e_c(a).e_c(b) = cos(phi_a - phi_b)
    and e_a(a).e_c(b) = sin(phi_a - phi_b)."""
    for cu, mu, ku in u:
        for cv, mv, kv in v:
            c = scale * float(cu) * float(cv)
            if ku == kv:
                key, sign = ("cos", max(mu, mv), min(mu, mv)), 1.0
            else:
                sign = 1.0 if ku == "a" else -1.0  # e_c(a).e_a(b) = sin(phi_b - phi_a)
                if mu < mv:
                    sign = -sign
                key = ("sin", max(mu, mv), min(mu, mv))
                if mu == mv:
                    continue  # sin(0)
            into[key] = into.get(key, 0.0) + sign * c


def _trig_expr(poly: _Trig, constant: float, trig) -> sp.Expr:
    """A trig polynomial as a sympy expression; keys with a == b are cos(0) = 1."""
    constant += sum(c for (_, a, b), c in poly.items() if a == b)
    terms = [sp.Float(c) * trig(f, a, b) for (f, a, b), c in poly.items() if a != b and c != 0.0]
    if constant:
        terms.append(sp.Float(constant))
    return sp.Add(*terms)


def _trig_derivative(poly: _Trig, k: int) -> _Trig:
    """d/dq_k of a trig polynomial: psi_ab = axis_a - axis_b + q_(b+1) + ... + q_a."""
    out: _Trig = {}
    for (f, a, b), c in poly.items():
        if b < k <= a:
            key = ("sin", a, b) if f == "cos" else ("cos", a, b)
            out[key] = out.get(key, 0.0) + (-c if f == "cos" else c)
    return out


def _derive_chain(model: Model, mode: Mode) -> Derivation:
    n = mode.n_joints
    q = sp.symbols(f"q1:{n + 1}", real=True)
    dq = sp.symbols(f"dq1:{n + 1}", real=True)
    links = mode.links
    phi = []
    for m, link in enumerate(links):
        phi.append(_num(link.axis) + sum(q[: m + 1], sp.Integer(0)))

    # Points as term lists: joint m sits at sum_{i<m} l_i e_a(phi_i).
    joint_terms: list[list[_Term]] = [[]]
    for m, link in enumerate(links):
        joint_terms.append(joint_terms[-1] + ([(_num(link.length), m, "a")] if link.length else []))
    com_terms = []
    for m, link in enumerate(links):
        t = list(joint_terms[m]) + [(_num(link.com_along), m, "a")]
        if link.com_across:
            t.append((_num(link.com_across), m, "c"))
        com_terms.append(t)

    g = _num(model.gravity)
    masses = [_num(link.mass) for link in links]
    coms = [_xz(t, phi) for t in com_terms]
    potential = g * sum((mm * z for mm, (_, z) in zip(masses, coms)), sp.Integer(0))
    tau_g = sp.Matrix([-sp.diff(potential, qi) for qi in q])
    dtau = tau_g.jacobian(q)

    # M_jk = sum_m m_m J_m[:, j] . J_m[:, k] + I_m for j, k <= m (planar: w_m = [1 .. 1 0 .. 0]).
    M_poly: list[list[_Trig]] = [[{} for _ in range(n)] for _ in range(n)]
    const = np.zeros((n, n))
    for m, link in enumerate(links):
        cols = [_column(com_terms[m], j) for j in range(m + 1)]
        for j in range(m + 1):
            for k in range(j, m + 1):
                _dot(cols[j], cols[k], M_poly[j][k], link.mass)
                const[j, k] += link.inertia
    for j in range(n):
        for k in range(j):
            M_poly[j][k], const[j, k] = M_poly[k][j], const[k, j]
    psi: dict[tuple[int, int], sp.Expr] = {}

    def trig(f: str, a: int, b: int) -> sp.Expr:
        if (a, b) not in psi:
            psi[(a, b)] = phi[a] - phi[b]
        return sp.cos(psi[(a, b)]) if f == "cos" else sp.sin(psi[(a, b)])

    M = sp.Matrix(n, n, lambda j, k: _trig_expr(M_poly[j][k], const[j, k], trig))

    # Christoffel symbols: C_ij = sum_k 1/2 (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) dq_k.
    dM = [[[_trig_derivative(M_poly[i][j], k) for k in range(n)] for j in range(n)] for i in range(n)]
    C = sp.zeros(n, n)
    for i in range(n):
        for j in range(n):
            rates: dict[tuple[str, int, int], dict[int, float]] = {}
            for k in range(n):
                for poly, w in ((dM[i][j][k], 0.5), (dM[i][k][j], 0.5), (dM[j][k][i], -0.5)):
                    for key, c in poly.items():
                        per_k = rates.setdefault(key, {})
                        per_k[k] = per_k.get(k, 0.0) + w * c
            C[i, j] = sp.Add(*[
                trig(f, a, b) * sp.Add(*[sp.Float(c) * dq[k] for k, c in per_k.items() if c != 0.0])
                for (f, a, b), per_k in rates.items() if any(c != 0.0 for c in per_k.values())
            ])

    total_mass = sum(masses, sp.Integer(0))
    com_x = sum((mm * x for mm, (x, _) in zip(masses, coms)), sp.Integer(0)) / total_mass
    com_z = sum((mm * z for mm, (_, z) in zip(masses, coms)), sp.Integer(0)) / total_mass
    joints = sp.Matrix([list(_xz(t, phi)) for t in joint_terms]).T

    moments = np.zeros((n, 2))
    for m, link in enumerate(links):
        outboard = sum(lk.mass for lk in links[m + 1:])
        moments[m] = (link.mass * link.com_along + outboard * link.length, link.mass * link.com_across)

    return Derivation(
        model_name=model.name, mode=mode, gravity=model.gravity, q=q, dq=dq, potential=potential,
        tau_g=sp.ImmutableMatrix(tau_g), dtau_g_dq=sp.ImmutableMatrix(dtau),
        mass_matrix=sp.ImmutableMatrix(M), coriolis=sp.ImmutableMatrix(C),
        com=sp.ImmutableMatrix([com_x, com_z]), joints=sp.ImmutableMatrix(joints),
        angles=sp.ImmutableMatrix(phi), moments=moments,
    )


def mirror(source: Derivation, mode: Mode) -> Derivation:
    """The derivation of a mirrored mode (LSS from RSS), without deriving it again.

    A mirror mode is the same chain with the legs exchanged (docs/design.md §2). In physical coordinates
    the two are related by the signed permutation W = E_src E_mirror^T of the physical joints,
    tau_phys_mirror(q) = W^T tau_phys_src(W q); in the mirror's own chain coordinates the
    expressions are therefore those of the source, and only the map to the physical joints
    (``mode.link_physical``) differs.
    """
    if mode.mirror_of != source.mode.name:
        raise ModelError(f"mode {mode.name!r} is not a mirror of {source.mode.name!r}")
    return replace(source, mode=mode, mirrored_from=source.mode.name)


def derive(model: Model, mode: str) -> Derivation:
    """Derive the symbolic model of one mode (a mirror mode from its source).

    >>> from hybridwalk.model.chain import load_model
    >>> d = derive(load_model("pendulum1"), mode="ss")
    >>> d.tau_g[0]
    4.905*sin(q1)
    """
    m = model.mode(mode)
    if m.mirror_of is not None:
        return mirror(_derive_chain(model, model.mode(m.mirror_of)), m)
    return _derive_chain(model, m)


def derive_all(model: Model) -> dict[str, Derivation]:
    """Derive every mode of a model; each chain is derived once, mirrors re-use their source."""
    chains = {m.name: _derive_chain(model, m) for m in model.modes if m.mirror_of is None}
    return {
        m.name: chains[m.name] if m.mirror_of is None else mirror(chains[m.mirror_of], m)
        for m in model.modes
    }


def gravity_torque(d: Derivation, q) -> np.ndarray:
    """tau_g(q) evaluated numerically from the symbolic expression (for checks and examples).

    >>> from hybridwalk.model.chain import load_model
    >>> d = derive(load_model("pendulum1"), mode="ss")
    >>> gravity_torque(d, [np.pi / 2])
    array([4.905])
    """
    f = sp.lambdify([d.q], d.tau_g, "numpy")
    return np.asarray(f(np.asarray(q, dtype=float)), dtype=float).reshape(-1)
