"""Error dynamics of the switched closed loop DS / LSS / RSS as linear systems (docs/design.md §2, §6, §7).

Per mode m (coordinates x_m = [q; theta; q'; theta'], SS 24, DS 18), around the equilibrium
x_eq = (q_d, theta_d(q_d), 0, 0) of Theorems 1/2 at the nominal walking posture q_d (the crouch of
:func:`hybridwalk.model.postures.nominal_postures`), with the shipped gains and desired gravity
compensation (q* = q_d), the error e = x - x_eq obeys

    blkdiag(M(q), J) e'' + R e' + (T - blkdiag(Hbar, 0)) e = -[C(q, q') q'; 0]          (*)

T, R as in docs/design.md §4, Hbar = int_0^1 d tau_g/dq (q_d + s (q - q_d)) ds (mean value: tau_g(q) -
tau_g(q_d) = Hbar (q - q_d) exactly). Two linear descriptions are built:

1. **Linearisation at the posture** (``A``): the closed-loop Jacobian of
   :func:`hybridwalk.per_mode.regulation.closed_loop` at x_eq (CasADi, exact derivatives); (*) with
   M(q) -> M(q_d), Hbar -> H(q_d), C q' -> 0 (it is quadratic in the rates).
2. **Gravity LDI over the joint box** (``A_center``, ``B``, ``C``): for a planar chain
   d tau_g/dq = sum_k w_k(q) v_k v_k^T (docs/design.md §5, :class:`hybridwalk.bounds.enclosure.ChainHessian`), so
   Hbar = sum_k wbar_k v_k v_k^T with wbar_k in the rigorous (outward-rounded) enclosure
   [w_lo, w_hi] of w_k over the joint box whenever q and q_d lie in the box (the box is convex and
   wbar_k is an average of w_k along the segment). Writing wbar = w_c + diag(rho) delta,
   |delta_k| <= 1 (time-varying), (*) becomes x' = (A_center + B diag(delta) C) x with
   C = [V^T 0 0 0], B = [0; blkdiag(M, J)^-1 [V diag(rho); 0]]: a polytope of 2^j vertices
   (64 in SS, 8 in DS), handled without enumeration by the S-procedure (:mod:`hybridwalk.switched.blocks`).
   The inertia is *frozen* at M(q_d) and the Coriolis term dropped. Why not also the inertia:
   as an arbitrarily time-varying parameter, M(q)^-1 in a lightly damped link-spring-motor
   chain admits parametric excitation; in a prototype, norm-bounded inertia uncertainty
   (S-procedure, with an optimistic sampled bound) gave no certificate even for +-0.05 rad
   around the crouch, where M varies by about 17 % in SS. The paper's energy function handles
   M(q) through the skew-symmetry of M' - 2C, which no q-independent quadratic form can. So this LDI certifies robustness to the gravity
   nonlinearity over the whole joint box (which is exactly what differs between the modes and
   moves with the posture), with the inertia of the walking posture; (M(q) - M(q_d)) e'' and
   C q' are of second order in (e, e') and are not covered.

The matrices are computed in binary64 from the model (the enclosure of w is rigorous; the rest
carries rounding errors of order 1e-15 relative, far inside the verified margins); every claim
of a certificate is about these stored matrices, which certificate.json carries.

Resets (docs/design.md §2): the physical 24-dimensional state X = [q_phys; theta_phys; q'_phys;
theta'_phys] is continuous across a switch, and each mode's coordinates are X = Phi_m x_m with
Phi_m = blkdiag(E, E_m, E, E_m) (``Model.embedding``, ``Model.motor_embedding``). Hence
G_ij = Phi_j^+ Phi_i: DS -> SS is exact (a DS state is an SS state with equal legs); SS -> DS
averages the legs (the DS model's assumption), a projection that discards the legs' difference.
The equilibrium jumps too: Delta_ij = G_ij x_eq,i - x_eq,j, since theta_d depends on the mode's
gravity split and, for DS -> SS, the averaged reference loses its asymmetry; it is bounded over
a box of physical references around the crouch (:func:`jump_enclosure`) and treated as a
disturbance by :mod:`hybridwalk.switched.tracking`.

Symmetry: LSS is RSS with the legs exchanged; in mode coordinates A_LSS = A_RSS, and the leg
swap acts on DS by a permutation of its motors. :func:`mirror_symmetry` builds it (checked by
:class:`hybridwalk.switched.systems.SwitchedSystem`), so the LMIs look for mirror-invariant certificates only
(no loss) and are half the size (when the LDI boxes differ between the legs, as the walk's
envelope does, the symmetry does not hold exactly and is not used).

The walk (:class:`GaitTiming`): the certificates are read against the stays of the default walk,
planned by :mod:`hybridwalk.walk.trajectory` (:func:`planned_gait`) and simulated by :mod:`hybridwalk.walk.sim`
(:func:`walk_gait`, which also records the envelope of q and q_d per mode for a second, tighter
LDI box).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import sympy as sp

from hybridwalk.bounds.enclosure import ChainHessian
from hybridwalk.model.gains import Gains
from hybridwalk.model.modes import embedding, pseudo_inverse, reset_maps
from hybridwalk.bounds.interval import Interval, tree_evaluator
from hybridwalk.derivation.laws import gravity_split
from hybridwalk.switched.sdp import SOLVERS
from hybridwalk.switched.systems import SwitchedSystem, Symmetry
from hybridwalk.model.chain import Model
from hybridwalk.per_mode.regulation import ClosedLoop, equilibrium
from hybridwalk.per_mode.theorems import dissipation_matrix, stiffness_matrix
from hybridwalk.derivation.symbolic import Derivation
from hybridwalk.model.postures import WALKING_POSTURE, nominal_postures

__all__ = ["SwitchedOptions", "ModeErrorDynamics", "error_dynamics", "mirror_symmetry", "nominal_system",
           "gravity_ldi", "JumpEnclosure", "jump_enclosure"]

@dataclass(frozen=True)
class SwitchedOptions:
    """Options of the switched-system certificate (all written into certificate.json).

    T_max, dwell_tol   : bisection range (s) and relative tolerance of the dwell times
    beta_tol           : relative tolerance of the common decay-rate bisection
    reference_rate     : r, the bound on |q_d,k'| (rad/s) of the tracking bound
    reference_radius   : half-width (rad) of the box of physical references around the crouch
                         over which the equilibrium jumps are enclosed (with a simulated walk,
                         hulled with the walk's reference range: :mod:`hybridwalk.switched.error_bounds`)
    robust_segments    : segments of the piecewise-linear robust dwell checks (0: not run; each
                         trial is one large SDP, 20-60 s for COMAN)
    robust_tol         : relative tolerance of the robust DS dwell bisection
    envelope_margin    : margin (rad) around the simulated walk's envelope for the second LDI box
                         (None: only the joint-limit box)
    exact              : run the exact (rational / arb) checks
    solvers            : the SDP solvers in the order they are tried (:mod:`hybridwalk.switched.sdp`)
    workers            : processes for the independent robust dwell searches (the boxes, the
                         compared gains); 1: in this process. The results do not depend on it
                         (not written into certificate.json)
    """

    T_max: float = 2.0
    dwell_tol: float = 0.03
    beta_tol: float = 1e-2
    reference_rate: float = 1.0
    reference_radius: float = 0.15
    robust_segments: int = 0
    robust_tol: float = 0.1
    envelope_margin: float | None = 0.05
    exact: bool = True
    solvers: tuple[str, ...] = SOLVERS
    workers: int = 2


@dataclass(frozen=True)
class ModeErrorDynamics:
    """One mode's error dynamics (module docstring), in the mode's coordinates.

    q_d, x_eq   : posture and equilibrium (q_d, theta_d, 0, 0)
    A           : closed-loop Jacobian at x_eq (the linearisation)
    embedding   : Phi_m (24 x n_x), X_phys = Phi_m x_m
    M, K, R     : M(q_d); K = T - blkdiag(H(q_d), 0) and R of blkdiag(M, J) e'' + R e' + K e = 0
    box         : (j, 2) joint box of the LDI; w_box its (j, 2) enclosure of the w_k
    A_center, B, C : the gravity LDI x' = (A_center + B diag(delta) C) x, |delta_k| <= 1
    rate_input  : B_r = -d x_eq / d q_d, so e' = A e + B_r q_d' for a moving reference
    """

    mode: str
    q_d: np.ndarray
    x_eq: np.ndarray
    A: np.ndarray
    embedding: np.ndarray
    M: np.ndarray
    K: np.ndarray
    R: np.ndarray
    box: np.ndarray
    w_box: np.ndarray
    A_center: np.ndarray
    B: np.ndarray
    C: np.ndarray
    rate_input: np.ndarray

    @property
    def n(self) -> int:
        return self.A.shape[0]


def _chain_vectors(j: int) -> np.ndarray:
    """V = [v_1 .. v_j], v_k = (1, .., 1, 0, .., 0) with k ones (ChainHessian's rank-one terms)."""
    return np.triu(np.ones((j, j)))


_MASS_FUNCTIONS: dict[tuple, Any] = {}


def _mass_function(d: Derivation):
    """M(q) of a derivation as a numpy function, lambdified once per mass matrix: keyed by the
    coordinates and the (immutable) expression itself, so a mirror mode, whose derivation is its
    source's chain with the same M(q), shares its source's function (each mode's error dynamics
    are built for several gains and boxes; lambdify is a function of the two alone)."""
    key = (tuple(d.q), sp.ImmutableMatrix(d.mass_matrix))
    f = _MASS_FUNCTIONS.get(key)
    if f is None:
        if len(_MASS_FUNCTIONS) >= 64:
            _MASS_FUNCTIONS.clear()
        f = _MASS_FUNCTIONS[key] = sp.lambdify(d.q, d.mass_matrix, "numpy")
    return f


def error_dynamics(model: Model, d: Derivation, loop: ClosedLoop, gains: Gains, *, q_d: np.ndarray | None = None,
                   box: np.ndarray | None = None) -> ModeErrorDynamics:
    """The linearisation and the gravity LDI of one mode (module docstring) over ``box`` ((j, 2)
    in the mode's coordinates; default the joint-limit box; it must contain q_d)."""
    mode = d.mode
    name = mode.name
    j, n = mode.n_joints, mode.n_drives
    g = gains.mode(name)
    q_d = np.asarray(nominal_postures(model, name)[WALKING_POSTURE] if q_d is None else q_d, float)
    x_eq = equilibrium(loop, q_d)
    A = np.asarray(loop.jacobian(x_eq, q_d, g.K1, g.K2, g.K3), float)
    M = np.array(_mass_function(d)(*q_d), float)
    hess = ChainHessian(d)
    H = hess.hessians(q_d[None])[0]
    T = stiffness_matrix(mode, g.K1)
    R = dissipation_matrix(mode, g.K2, g.K3)
    K = T.copy()
    K[:j, :j] -= H
    box = np.asarray(mode.limits if box is None else box, float)
    if box.shape != (j, 2) or np.any(box[:, 0] > q_d) or np.any(q_d > box[:, 1]):
        raise ValueError(f"{name}: the LDI box must be ({j}, 2) and contain the posture q_d")
    w = hess.w_box(box[None, :, 0], box[None, :, 1])
    w_iv = Interval(w.lo[0], w.hi[0])
    w_c, rho = w_iv.mid_rad()
    V = _chain_vectors(j)
    Wb = np.zeros((j + n, j + n))
    Wb[:j, :j] = np.linalg.inv(M)
    Wb[j:, j:] = np.diag(1.0 / mode.J)
    K_c = T.copy()
    K_c[:j, :j] -= V @ np.diag(w_c) @ V.T
    nx = 2 * (j + n)

    def first_order(Kmat):
        out = np.zeros((nx, nx))
        out[:j + n, j + n:] = np.eye(j + n)
        out[j + n:, :j + n] = -Wb @ Kmat
        out[j + n:, j + n:] = -Wb @ R
        return out

    B = np.zeros((nx, j))
    B[j + n:, :] = Wb @ np.vstack([V @ np.diag(rho), np.zeros((n, j))])
    C = np.zeros((j, nx))
    C[:, :j] = V.T
    dtheta = mode.S - gravity_split(mode.S) @ H / mode.P[:, None]     # d theta_d / d q_d, from (10)/(14)
    B_r = np.zeros((nx, j))
    B_r[:j] = -np.eye(j)
    B_r[j:j + n] = -dtheta
    return ModeErrorDynamics(name, q_d, x_eq, A, embedding(model, name), M, K, R, box,
                             np.column_stack([w_iv.lo, w_iv.hi]), first_order(K_c), B, C, B_r)


def mirror_symmetry(model: Model) -> Symmetry | None:
    """The leg swap: modes with ``mirror_of`` exchanged with their source, DS mapped to itself by
    S_ds = Phi_ds^+ S_phys Phi_ds (S_phys = Phi_lss Phi_rss^T). None without a mirrored mode."""
    pairs = {m.name: m.mirror_of for m in model.modes if m.mirror_of}
    if not pairs:
        return None
    (a, b), = pairs.items()
    Phi = {m: embedding(model, m) for m in model.mode_names}
    S_phys = Phi[a] @ Phi[b].T
    maps, modes = {}, {}
    for m in model.mode_names:
        if m in (a, b):
            modes[m] = b if m == a else a
            maps[m] = np.eye(Phi[m].shape[1])
        else:
            modes[m] = m
            maps[m] = pseudo_inverse(Phi[m]) @ S_phys @ Phi[m]
    return Symmetry(modes, maps, S_phys)


def _with_symmetry(build, model: Model) -> SwitchedSystem:
    """The system with the mirror symmetry when it holds exactly (e.g. gains equal on both legs),
    without it otherwise."""
    sym = mirror_symmetry(model)
    if sym is not None:
        try:
            return build(sym)
        except ValueError:
            pass
    return build(None)


def nominal_system(model: Model, dyn: dict[str, ModeErrorDynamics]) -> SwitchedSystem:
    """The linearisations at the posture, with resets and the physical embeddings."""
    G = reset_maps(model)
    return _with_symmetry(lambda s: SwitchedSystem({m: (e.A,) for m, e in dyn.items()}, G, {},
                                                   {m: e.embedding for m, e in dyn.items()}, s), model)


def gravity_ldi(model: Model, dyn: dict[str, ModeErrorDynamics]) -> SwitchedSystem:
    """The gravity LDIs over the joint box, with resets and the physical embeddings."""
    G = reset_maps(model)
    return _with_symmetry(lambda s: SwitchedSystem({m: (e.A_center,) for m, e in dyn.items()}, G,
                                                   {m: (e.B, e.C) for m, e in dyn.items()},
                                                   {m: e.embedding for m, e in dyn.items()}, s), model)


# -------------------------------------------------------------------------- equilibrium jumps


@dataclass(frozen=True)
class JumpEnclosure:
    """Boxes (in mode-j coordinates) containing Delta_ij = G_ij x_eq,i(q_phys) - x_eq,j(q_phys)
    for every physical reference q_phys in ``reference_box``; one box per sub-box of it.

    lo, hi : (sub-boxes, n_j) ends (velocities are zero: equilibria are at rest)
    """

    transition: tuple[str, str]
    reference_box: np.ndarray
    lo: np.ndarray
    hi: np.ndarray

    def hull(self) -> tuple[np.ndarray, np.ndarray]:
        return self.lo.min(axis=0), self.hi.max(axis=0)

    def bound(self, P: np.ndarray) -> float:
        """An upper bound of max ||Delta||_P over the boxes: a convex function's maximum over a
        box is at a vertex (enumerated over the nonzero components). Rigorous for the given float
        P: each vertex value v^T P v is computed in floats, and the rounding error of that
        computation is bounded a priori by gamma_k |v|^T |P| |v| <= gamma_k m^T |P| m (k = 2 nz + 2
        operations per value, gamma_k = k u / (1 - k u), m = max(|lo|, |hi|), doubled for the
        rounding of the bound itself); the square root is rounded up.

        Boxes are enumerated in the order of a cheap upper bound of their term, c^T P c +
        2 |P c|^T r + r^T |P| r (c, r the box's centre and half-widths) plus 1e-9 m^T |P| m (more
        than every rounding error of both, which are below 8 gamma_k m^T |P| m); once that bound
        is below the best term so far, no later box can raise it and the rest are skipped. The
        result is the same float as enumerating every box (a maximum of the same terms)."""
        best = 0.0
        nz = np.flatnonzero((np.abs(self.lo) + np.abs(self.hi)).max(axis=0) > 0)
        if len(nz) > 16:
            raise ValueError(f"jump of {self.transition}: {len(nz)} nonzero components, too many vertices")
        upper = np.array(np.meshgrid(*[[0, 1]] * len(nz), indexing="ij")).reshape(len(nz), -1).T == 1
        Pz = P[np.ix_(nz, nz)]
        absP = np.abs(Pz)
        k = 2 * len(nz) + 2
        gamma = k * 2.0 ** -53 / (1 - k * 2.0 ** -53)
        lo_all, hi_all = self.lo[:, nz], self.hi[:, nz]
        c, r = (lo_all + hi_all) / 2, (hi_all - lo_all) / 2
        m_all = np.maximum(np.abs(lo_all), np.abs(hi_all))
        cap = (np.einsum("bi,ij,bj->b", c, Pz, c) + 2 * np.einsum("bi,bi->b", np.abs(c @ Pz), r)
               + np.einsum("bi,ij,bj->b", r, absP, r) + 1e-9 * np.einsum("bi,ij,bj->b", m_all, absP, m_all))
        for b in np.argsort(-cap, kind="stable"):
            if cap[b] < best:
                break
            lo, hi = lo_all[b], hi_all[b]
            V = np.where(upper, hi, lo)
            m = np.maximum(np.abs(lo), np.abs(hi))
            best = max(best, float(((V @ Pz) * V).sum(axis=1).max()) + 2 * gamma * float(m @ absP @ m))
        return float(np.nextafter(np.sqrt(best), np.inf))


def _lin(L: np.ndarray, x: list[Interval]) -> list[Interval]:
    """y = L x for a float matrix L and an interval vector x (outward rounding)."""
    out = []
    for row in L:
        acc = Interval.of(np.zeros(x[0].shape))
        for c, xi in zip(row, x):
            if c != 0:
                acc = acc + xi * float(c)
        out.append(acc)
    return out


def jump_enclosure(model: Model, derivations: dict[str, Derivation], transition: tuple[str, str],
                   reference_box: np.ndarray, *, splits: int = 2) -> JumpEnclosure:
    """Rigorous boxes for the equilibrium jump of a transition over a box of physical references.

    With q_m = E_m^+ q_phys and theta_d,m(q) = S q - P^-1 (S^T)^+ tau_g,m(q) (eqs. (10), (14)), the
    position part of Delta_ij = G_ij x_eq,i - x_eq,j is L q_phys (L composed exactly: entries 0,
    +-1/2, +-1) plus gravity terms. On each of ``splits``^6 sub-boxes with centre c, tau_g,m is
    enclosed in centred form, tau_g,m(c_m) + Hbar (q_m - c_m) with Hbar in the interval Hessian of
    the sub-box (mean value theorem, :class:`hybridwalk.bounds.enclosure.ChainHessian`), tau_g,m(c_m)
    by interval evaluation of its sympy expressions; everything with outward rounding.
    """
    i, j = transition
    lo, hi = np.asarray(reference_box, float).T
    n_phys = len(lo)
    edges = [np.linspace(lo[k], hi[k], splits + 1) for k in range(n_phys)]
    idx = np.array(np.meshgrid(*[np.arange(splits)] * n_phys, indexing="ij")).reshape(n_phys, -1)
    sub_lo = np.array([edges[k][idx[k]] for k in range(n_phys)])        # (n_phys, boxes)
    sub_hi = np.array([edges[k][idx[k] + 1] for k in range(n_phys)])
    centre = 0.5 * sub_lo + 0.5 * sub_hi
    q_box = [Interval(sub_lo[k], sub_hi[k]) for k in range(n_phys)]
    dq_box = [Interval(sub_lo[k], sub_hi[k]) - Interval.of(centre[k]) for k in range(n_phys)]
    G = reset_maps(model)[(i, j)]
    ni, nj = model.mode(i), model.mode(j)
    hi_, hj = ni.n_joints + ni.n_drives, nj.n_joints + nj.n_drives
    if np.any(G[:hj, hi_:]) or np.any(G[hj:, :hi_]):
        raise ValueError(f"reset {i}->{j} mixes positions and rates")
    Gp = G[:hj, :hi_]

    def linear(m: str) -> np.ndarray:      # positions of x_eq,m without gravity, from q_phys
        mode = model.mode(m)
        Ep = pseudo_inverse(model.embedding(m))
        return np.vstack([Ep, mode.S @ Ep])

    L = Gp @ linear(i) - linear(j)         # exact: products of 0, +-1/2, +-1
    delta = _lin(L, q_box)

    def gravity(m: str) -> list[Interval]:  # P^-1 (S^T)^+ tau_g,m(q_m), as an interval vector
        mode, d = model.mode(m), derivations[m]
        Ep = pseudo_inverse(model.embedding(m))
        qc = [Interval.of(v) for v in Ep @ centre]
        tau_c = tree_evaluator(list(d.tau_g), d.q)(qc)
        H = ChainHessian(d).interval_hessians(*_mode_box(Ep, sub_lo, sub_hi))   # (boxes, j, j)
        dqm = _lin(Ep, dq_box)
        tau = [tau_c[r] + _dot([H[:, r, c] for c in range(mode.n_joints)], dqm) for r in range(mode.n_joints)]
        g = _lin(gravity_split(mode.S), tau)
        return [Interval.of(np.zeros(centre.shape[1]))] * mode.n_joints + [gk / float(p) for gk, p in zip(g, mode.P)]

    gi, gj = gravity(i), gravity(j)
    mapped = _lin(Gp, gi)
    delta = [d - a + b for d, a, b in zip(delta, mapped, gj)]
    boxes = centre.shape[1]
    lo_, hi2 = np.zeros((boxes, 2 * hj)), np.zeros((boxes, 2 * hj))
    lo_[:, :hj] = np.array([d.lo for d in delta]).T
    hi2[:, :hj] = np.array([d.hi for d in delta]).T
    return JumpEnclosure(transition, np.asarray(reference_box, float), lo_, hi2)


def _mode_box(Ep: np.ndarray, sub_lo: np.ndarray, sub_hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ends (boxes, j) of the image E^+ [sub_lo, sub_hi] (a linear map of a box, rounded out)."""
    img = _lin(Ep, [Interval(a, b) for a, b in zip(sub_lo, sub_hi)])
    return np.array([v.lo for v in img]).T, np.array([v.hi for v in img]).T


def _dot(coeffs: list[Interval], x: list[Interval]) -> Interval:
    acc = coeffs[0] * x[0]
    for c, v in zip(coeffs[1:], x[1:]):
        acc = acc + c * v
    return acc
