"""Constrained forward dynamics of the floating biped on rigid ground, its reactions and impacts.

State x = [q (9), theta (6), q' (9), theta' (6)] (30): the biped's coordinates
(:mod:`hybridwalk.model.biped`) and the six motor angles, physical joint order. The drives act on
the links through their springs and the link dampers (eqs. (1)-(2) on the physical tree):

    tau = [0, 0, 0, P (theta - q_phys) - N q_phys']            (generalised forces on q)
    J theta'' + D theta' + P (theta - q_phys) = V u             (motors)

**Contact set.** Each foot is ``flat`` (its frame held: ankle x, ankle z, foot angle; 3 holonomic
constraints), on its ``heel`` or ``toe`` edge (that sole point's x and z held; the foot turns about
the edge; 2 constraints) or in the ``air``. The held rows of the 14 sites of
:mod:`hybridwalk.derivation.floating` form J (and J' q'); the Lagrange multipliers lambda are the
generalised reactions, solved from the KKT system

    [ M  J^T ] [  q''    ]   [ tau - h          ]
    [ J   0  ] [ -lambda ] = [ -J' q' - b(q,q') ]

so M q'' + h = tau + J^T lambda (solved by its Schur complement with unrolled Cholesky
factorisations of M and J M^-1 J^T, :func:`cholesky_solve`). ``b`` is optional Baumgarte
stabilisation (:class:`Baumgarte`), b = 2 alpha J q' + beta^2 (s(q) - s*), which pulls the held sites back to their anchors s*
(the ground: z = 0 at a sole point, the sole height at the ankle, angle 0; x where the contact was
made); alpha = beta = 0 (the default) is the exact index-3 constraint J q'' = -J' q'.

**Sliding** (Coulomb): a sliding foot (``slide`` c = mu sign(v) != 0, v its tangential row's rate)
has its tangential row (ankle x, or the edge's x) released and the friction force F_x = -c F_z
acting through that row: M q'' + h = tau + W lambda_n with W = J_n^T - J_t^T C (C picks each
sliding foot's F_z, times c), J_n q'' = -J_n' q' - b_n: a non-symmetric KKT system. It is solved
as a correction of the sticking one: with lambda_0 the sticking multipliers and
B = (J M^-1 J^T)^-1 E_t (E_t the tangential rows' unit vectors, the same Cholesky factors),
lambda = lambda_0 + B eps solves every kept row exactly for any eps (the released rows' residual),
and eps is fixed by lambda_t + c lambda_z = 0 for the sliding feet, eps = 0 for the sticking ones
(a system of at most 2 x 2, by Cramer's rule; a foot sticking contributes exactly 0, so with no
foot sliding the result is the sticking one to the last bit); then lambda_t = -c lambda_z.

**Reactions** (world frame, on the robot): for a flat foot lambda = (F_x, F_z, M_y) at the ankle
(M_y about +y, the foot angle's generalised force), and the centre of pressure on the ground
z = 0 is x_a - (M_y + z_a F_x) / F_z (the force at (cop, 0) has that moment about the ankle
(x_a, z_a)); for an edge contact lambda = (F_x, F_z) at the edge, which is the centre of pressure.
**Viability** (:func:`violations`): F_z >= 0 (``"pull"``), heel <= cop <= toe for a flat foot
(``"cop"``), |F_x| <= mu F_z (``"friction"``).

**Impact** (:meth:`ContactDynamics.impact`): at touchdown the new contact set's constraints act
impulsively on the links, [M J^T; J 0] [q'+; -Lambda] = [M q'-; 0]: J q'+ = 0 (no velocity into
the ground, nor along it: a rigid, plastic, sticking impact) and M (q'+ - q'-) = J^T Lambda
(momentum balance); the motors are behind springs, which carry no impulse: theta' is unchanged.
With sliding feet, their tangential rows J_t q'+ = 0 are replaced by Lambda_t + c Lambda_z = 0
(the sliding impulse; solved as the non-symmetric system it is).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from hybridwalk.errors import OptionError
from hybridwalk.model.biped import SIDES, site_index
from hybridwalk.walk.jit import BufferedFunction
from hybridwalk.walk.physical import CONTACT_STATES, FootContact

if TYPE_CHECKING:  # the functions come from the derivation stage; the runtime never imports sympy
    from hybridwalk.derivation.floating import FloatingFunctions

__all__ = ["CONTACT_SITES", "Baumgarte", "ContactDynamics", "cholesky_solve", "constraint_rows", "feet_contacts",
           "tangential_rows", "violations"]

#: The sites a contact state holds.
CONTACT_SITES = {"flat": ("ankle_x", "ankle_z", "foot_angle"), "heel": ("heel_x", "heel_z"),
                 "toe": ("toe_x", "toe_z"), "air": ()}


def constraint_rows(contacts: tuple[str, str]) -> tuple[int, ...]:
    """The held site rows of a contact set (left state, right state), in order."""
    for state in contacts:
        if state not in CONTACT_STATES:
            raise OptionError(f"contact state must be one of {CONTACT_STATES}, got {state!r}")
    return tuple(site_index(side, s) for side, state in zip(SIDES, contacts) for s in CONTACT_SITES[state])


@dataclass(frozen=True)
class Baumgarte:
    """Constraint stabilisation J q'' = -J' q' - 2 alpha J q' - beta^2 (s - s*) (1/s, >= 0)."""

    alpha: float = 0.0
    beta: float = 0.0

    def __post_init__(self):
        for name in ("alpha", "beta"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise OptionError(f"Baumgarte.{name} must be a finite number >= 0, got {v!r}")


def cholesky_solve(A: ca.SX, B: ca.SX) -> ca.SX:
    """A^-1 B for a symmetric positive definite A, by an unrolled Cholesky factorisation A = L L^T
    (a few hundred SX operations for 9 x 9, against thousands for CasADi's symbolic QR)."""
    n = A.shape[0]
    L = [[None] * n for _ in range(n)]
    for i in range(n):
        for j in range(i + 1):
            acc = A[i, j] - sum((L[i][k] * L[j][k] for k in range(j)), ca.SX(0))
            L[i][j] = ca.sqrt(acc) if i == j else acc / L[j][j]
    cols = []
    for c in range(B.shape[1]):
        y = [None] * n
        for i in range(n):  # L y = b
            y[i] = (B[i, c] - sum((L[i][k] * y[k] for k in range(i)), ca.SX(0))) / L[i][i]
        x = [None] * n
        for i in reversed(range(n)):  # L^T x = y
            x[i] = (y[i] - sum((L[k][i] * x[k] for k in range(i + 1, n)), ca.SX(0))) / L[i][i]
        cols.append(ca.vertcat(*x))
    return ca.horzcat(*cols)


def tangential_rows(contacts: tuple[str, str]) -> list[tuple[int, int]]:
    """(foot, row) of each held foot's tangential constraint (ankle x of a flat foot, the edge's x)
    among :func:`constraint_rows`; its normal constraint (ankle z, the edge's z) is the next row."""
    out, at = [], 0
    for i, state in enumerate(contacts):
        if state != "air":
            out.append((i, at))
        at += len(CONTACT_SITES[state])
    return out


def feet_contacts(contacts: tuple[str, str], feet: np.ndarray) -> dict[str, FootContact]:
    """The FootContact of each foot from a ``feet`` vector (F_x, F_z, cop per foot)."""
    return {side: FootContact(state, float(feet[3 * i]), float(feet[3 * i + 1]),
                              float(feet[3 * i + 2]) if state != "air" else math.nan)
            for i, (side, state) in enumerate(zip(SIDES, contacts))}


def violations(contact: FootContact, heel_x: float, toe_x: float, mu: float, tol: float = 0.0) -> tuple[str, ...]:
    """The viability conditions a foot's reaction breaks ("pull": F_z < -tol; "cop": outside
    [heel_x, toe_x] (world x of the foot's sole points) for a flat foot carrying |F_z| > tol;
    "friction": |F_x| > mu F_z + tol)."""
    if contact.state == "air":
        return ()
    if contact.F_z < -tol:
        return ("pull",)
    out = []
    lo, hi = min(heel_x, toe_x), max(heel_x, toe_x)
    if contact.state == "flat" and abs(contact.F_z) > tol and not (lo - 1e-12 <= contact.cop <= hi + 1e-12):
        out.append("cop")
    if abs(contact.F_x) > mu * contact.F_z + tol:
        out.append("friction")
    return tuple(out)


class ContactDynamics:
    """The constrained dynamics of one biped (module docstring), from its derived functions."""

    def __init__(self, functions: "FloatingFunctions", baumgarte: Baumgarte = Baumgarte()):
        self.functions = functions
        self.biped = functions.biped
        self.baumgarte = baumgarte
        b = self.biped
        self.P = np.array([d.P for d in b.drives])
        self.J = np.array([d.J for d in b.drives])
        self.D = np.array([d.D for d in b.drives])
        self.V = np.array([d.V for d in b.drives])
        index = {j: k for k, j in enumerate(b.joints)}
        self.N = np.zeros(len(b.joints))
        for body in b.bodies:
            if body.joint is not None:
                self.N[index[body.joint]] = body.N
        self._functions: dict[tuple[str, ...], ca.Function | BufferedFunction] = {}
        self._site_function = BufferedFunction(functions.sites)
        self._dynamics_function = BufferedFunction(functions.dynamics)

    # ---------------------------------------------------------------- symbolic (CasADi SX)
    def xdot_sx(self, contacts: tuple[str, str], x: ca.SX, u: ca.SX, s_star: ca.SX,
                slide: ca.SX | None = None) -> tuple[ca.SX, ca.SX, ca.SX]:
        """(x', lambda, feet) for the contact set, in SX (module docstring); feet = (F_x, F_z, cop)
        of the left foot, then the right (zeros and cop = nan for a foot in the air). ``slide`` (2):
        per foot, 0 for a sticking foot, else mu sign(v) of a sliding one (module docstring)."""
        n, m = self.biped.n_q, len(self.biped.joints)
        q, theta, dq, dtheta = x[:n], x[n:n + m], x[n + m:2 * n + m], x[2 * n + m:]
        M, h, _ = self.functions.dynamics(q, dq)
        spring = ca.DM(self.P) * (theta - q[3:])
        tau = ca.vertcat(ca.SX.zeros(3), spring - ca.DM(self.N) * dq[3:])
        ddtheta = (ca.DM(self.V) * u - ca.DM(self.D) * dtheta - spring) / ca.DM(self.J)
        rows = list(constraint_rows(contacts))
        if not rows:
            feet = ca.DM([0.0, 0.0, math.nan] * len(SIDES))
            return ca.vertcat(dq, dtheta, cholesky_solve(M, tau - h), ddtheta), ca.SX.zeros(0), feet
        s, Js, sb = self.functions.sites(q, dq)
        Jc, rhs = Js[rows, :], -sb[rows]
        a, bt = self.baumgarte.alpha, self.baumgarte.beta
        if a:
            rhs = rhs - 2 * a * ca.mtimes(Jc, dq)
        if bt:
            rhs = rhs - bt ** 2 * (s[rows] - s_star[rows])
        # the KKT system by its Schur complement: Y = M^-1 [tau - h, J^T], (J M^-1 J^T) lambda = rhs - J Y_0
        Y = cholesky_solve(M, ca.horzcat(tau - h, Jc.T))
        held = tangential_rows(contacts)
        tangents = ca.DM.zeros(len(rows), len(held))
        for c, (_, t) in enumerate(held):
            tangents[t, c] = 1.0
        Z = cholesky_solve(ca.mtimes(Jc, Y[:, 1:]), ca.horzcat(rhs - ca.mtimes(Jc, Y[:, 0]), tangents))
        lam = Z[:, 0] if slide is None else self._sliding_sx(held, Z[:, 0], Z[:, 1:], slide)
        ddq = Y[:, 0] + ca.mtimes(Y[:, 1:], lam)
        return ca.vertcat(dq, dtheta, ddq, ddtheta), lam, self._feet_sx(contacts, s, lam)

    def site_rates_sx(self, x: ca.SX, ddq: ca.SX, rows: list[int]) -> tuple[ca.SX, ca.SX, ca.SX]:
        """(s, s', s'') in SX at a state x with accelerations q'': the 14 sites, and the rates
        J_s q' and accelerations J_s q'' + J_s' q' of the site rows ``rows``."""
        n, m = self.biped.n_q, len(self.biped.joints)
        dq = x[n + m:2 * n + m]
        s, Js, Jdq = self.functions.sites(x[:n], dq)
        return s, ca.mtimes(Js[rows, :], dq), ca.mtimes(Js[rows, :], ddq) + Jdq[rows]

    @staticmethod
    def _sliding_sx(held: list[tuple[int, int]], lam0: ca.SX, B: ca.SX, slide: ca.SX) -> ca.SX:
        """The multipliers with the sliding feet's tangential rows released (module docstring):
        lambda = lambda_0 + B eps, B = (J M^-1 J^T)^-1 E_t, with eps_i = 0 for a sticking foot (its
        row kept: then lambda = lambda_0 to the last bit) and lambda_t + c lambda_z = 0 for a sliding
        one (c = slide_i), solved by Cramer's rule (at most 2 x 2); then lambda_t = -c lambda_z."""
        on = [slide[i] != 0 for i, _ in held]
        G = [[ca.if_else(on[a], B[t, b] + slide[i] * B[t + 1, b], 1.0 if a == b else 0.0) for b in range(len(held))]
             for a, (i, t) in enumerate(held)]
        g = [ca.if_else(on[a], -(lam0[t] + slide[i] * lam0[t + 1]), 0.0) for a, (i, t) in enumerate(held)]
        if len(held) == 1:
            eps = [g[0] / G[0][0]]
        else:
            det = G[0][0] * G[1][1] - G[0][1] * G[1][0]
            eps = [(g[0] * G[1][1] - G[0][1] * g[1]) / det, (G[0][0] * g[1] - G[1][0] * g[0]) / det]
        lam = lam0 + ca.mtimes(B, ca.vertcat(*eps))
        out = [lam[r] for r in range(lam.numel())]
        for a, (i, t) in enumerate(held):
            out[t] = ca.if_else(on[a], -slide[i] * lam[t + 1], lam[t])
        return ca.vertcat(*out)

    @staticmethod
    def _feet_sx(contacts: tuple[str, str], s: ca.SX, lam: ca.SX) -> ca.SX:
        """(F_x, F_z, cop) per foot from the multipliers (module docstring)."""
        out, at = [], 0
        for side, state in zip(SIDES, contacts):
            if state == "air":
                out += [ca.SX(0.0), ca.SX(0.0), ca.SX(math.nan)]
                continue
            Fx, Fz = lam[at], lam[at + 1]
            if state == "flat":
                ax, az = s[site_index(side, "ankle_x")], s[site_index(side, "ankle_z")]
                cop = ax - (lam[at + 2] + az * Fx) / Fz
            else:
                cop = s[site_index(side, f"{state}_x")]
            out += [Fx, Fz, cop]
            at += len(CONTACT_SITES[state])
        return ca.vertcat(*out)

    def function(self, contacts: tuple[str, str]) -> ca.Function:
        """``f(x, u, s_star, slide) -> (xdot, lambda, feet)`` for the contact set (cached)."""
        contacts = tuple(contacts)
        if contacts not in self._functions:
            n = 2 * (self.biped.n_q + len(self.biped.joints))
            x, u, s_star = ca.SX.sym("x", n), ca.SX.sym("u", len(self.biped.joints)), ca.SX.sym("s_star", 14)
            slide = ca.SX.sym("slide", len(SIDES))
            xdot, lam, feet = self.xdot_sx(contacts, x, u, s_star, slide)
            self._functions[contacts] = ca.Function(f"contact_{'_'.join(contacts)}", [x, u, s_star, slide],
                                                    [xdot, lam, feet], ["x", "u", "s_star", "slide"],
                                                    ["xdot", "lambda", "feet"])
        return self._functions[contacts]

    # ---------------------------------------------------------------- numeric
    def solve(self, contacts: tuple[str, str], x: np.ndarray, u: np.ndarray, s_star: np.ndarray | None = None,
              slide: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(x', lambda) at a state (numbers); s_star defaults to the current sites, slide (mu
        sign(v) per sliding foot, 0 sticking) to every foot sticking."""
        if s_star is None:
            s_star = self.sites(x[:self.biped.n_q])
        xdot, lam, _ = self.function(contacts)(x, u, s_star, np.zeros(len(SIDES)) if slide is None else slide)
        return np.array(xdot).ravel(), np.array(lam).ravel()

    def sites(self, q: np.ndarray) -> np.ndarray:
        """The 14 site values at q."""
        return self.site_values(q, np.zeros(self.biped.n_q))[0]

    def site_values(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(s, J_s, J_s' q') at a state (fresh arrays)."""
        s, J, b = self._site_function(q, dq)
        return s.ravel(), J, b.ravel()

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M(q)."""
        return self._dynamics_function(q, np.zeros(self.biped.n_q))[0]

    def reactions(self, contacts: tuple[str, str], x: np.ndarray,
                  slide: np.ndarray | None = None) -> dict[str, FootContact]:
        """Each foot's ground reaction (F_x, F_z, centre of pressure) at a state (they do not
        depend on the voltages, nor, without Baumgarte's position term, on the anchors); slide as
        in :meth:`solve`."""
        n = self.biped.n_q
        _, _, feet = self.function(contacts)(x, np.zeros(len(self.biped.joints)), self.sites(x[:n]),
                                             np.zeros(len(SIDES)) if slide is None else slide)
        return feet_contacts(contacts, np.array(feet).ravel())

    def feet(self, contacts: tuple[str, str], q: np.ndarray, lam: np.ndarray) -> np.ndarray:
        """(F_x, F_z, cop) per foot of multipliers lam at q (forces, or impulses with the impulse's
        centre of pressure), by the formula of the module docstring."""
        return self.feet_function(contacts)(q, lam)[0].ravel()

    def feet_function(self, contacts: tuple[str, str]) -> BufferedFunction:
        """``(q, lambda) -> feet`` of :meth:`feet` (built once)."""
        key = ("feet", *contacts)
        if key not in self._functions:
            qs, ls = ca.SX.sym("q", self.biped.n_q), ca.SX.sym("lam", len(constraint_rows(contacts)))
            s = self.functions.sites(qs, ca.SX.zeros(self.biped.n_q))[0]
            self._functions[key] = BufferedFunction(ca.Function(f"feet_{'_'.join(contacts)}", [qs, ls],
                                                                [self._feet_sx(contacts, s, ls)]))
        return self._functions[key]

    def impact(self, contacts: tuple[str, str], q: np.ndarray, dq_minus: np.ndarray, M: np.ndarray | None = None,
               Js: np.ndarray | None = None, slide: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(q'+, Lambda): the rigid impact map onto a contact set (module docstring); M(q) and the
        sites' Jacobian J_s(q) may be passed when known; ``slide`` (per foot mu sign(v), 0: sticking)
        releases the sliding feet's tangential rows for the sliding impulse Lambda_t = -c Lambda_z
        (the non-symmetric system of the module docstring)."""
        n = self.biped.n_q
        M = self.mass_matrix(q) if M is None else M
        Js = self.site_values(q, dq_minus)[1] if Js is None else Js
        Jc = Js[list(constraint_rows(contacts)), :]
        k = Jc.shape[0]
        K, rhs = np.zeros((n + k, n + k)), np.zeros(n + k)
        K[:n, :n], rhs[:n] = M, M @ dq_minus
        if slide is None or not np.any(slide):
            K[:n, n:], K[n:, :n] = Jc.T, Jc
            sol = np.linalg.solve(K, rhs)
            return sol[:n], -sol[n:]
        K[:n, n:], K[n:, :n] = -Jc.T, Jc
        for i, t in tangential_rows(contacts):
            if slide[i]:
                K[n + t, :n], K[n + t, n + t], K[n + t, n + t + 1] = 0.0, 1.0, slide[i]
        sol = np.linalg.solve(K, rhs)
        return sol[:n], sol[n:]

    def friction_impact(self, contacts: tuple[str, str], q: np.ndarray, dq_minus: np.ndarray, mu: float,
                        M: np.ndarray | None = None,
                        Js: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q'+, Lambda, slide) of an impact with Coulomb friction: the rigid (sticking) map, and for
        a foot whose sticking impulse leaves the cone (|Lambda_x| > mu Lambda_z: also a pull) the
        sliding impulse Lambda_x = -mu sign(v-) Lambda_z against its tangential velocity before the
        impact (slide: mu sign(v-) for it, the foot then sliding), unless that impulse would reverse
        the velocity (sign(v+) != sign(v-): the foot stops within the impact, the sticking impulse
        is kept); one foot at a time."""
        M = self.mass_matrix(q) if M is None else M
        Js = self.site_values(q, dq_minus)[1] if Js is None else Js
        slide, tried = np.zeros(len(SIDES)), set()
        dq_plus, lam = self.impact(contacts, q, dq_minus, M, Js)
        for _ in range(len(SIDES)):
            over = [(i, t) for i, t in tangential_rows(contacts) if i not in tried and abs(lam[t]) > mu * lam[t + 1]]
            if not over:
                break
            i, t = over[0]
            tried.add(i)
            row = Js[site_index(SIDES[i], CONTACT_SITES[contacts[i]][0])]
            v = row @ dq_minus
            trial = slide.copy()
            trial[i] = mu * (math.copysign(1.0, v) if v != 0.0 else -math.copysign(1.0, lam[t]))
            dq_slide, lam_slide = self.impact(contacts, q, dq_minus, M, Js, trial)
            if trial[i] * (row @ dq_slide) > 0.0:
                slide, dq_plus, lam = trial, dq_slide, lam_slide
        return dq_plus, lam, slide
