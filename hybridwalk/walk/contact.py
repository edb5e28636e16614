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

so M q'' + h = tau + J^T lambda. ``b`` is optional Baumgarte stabilisation (:class:`Baumgarte`),
b = 2 alpha J q' + beta^2 (s(q) - s*), which pulls the held sites back to their anchors s*
(the ground: z = 0 at a sole point, the sole height at the ankle, angle 0; x where the contact was
made); alpha = beta = 0 (the default) is the exact index-3 constraint J q'' = -J' q'.

**Reactions** (world frame, on the robot): for a flat foot lambda = (F_x, F_z, M_y) at the ankle
(M_y about +y, the foot angle's generalised force), and the centre of pressure on the ground
z = 0 is x_a - (M_y + z_a F_x) / F_z (the force at (cop, 0) has that moment about the ankle
(x_a, z_a)); for an edge contact lambda = (F_x, F_z) at the edge, which is the centre of pressure.
**Viability** (:func:`violations`): F_z > 0 (``"pull"``), heel <= cop <= toe (``"cop"``),
|F_x| <= mu F_z (``"friction"``).

**Impact** (:meth:`ContactDynamics.impact`): at touchdown the new contact set's constraints act
impulsively on the links, [M J^T; J 0] [q'+; -Lambda] = [M q'-; 0]: J q'+ = 0 (no velocity into
the ground, nor along it: a rigid, plastic, sticking impact) and M (q'+ - q'-) = J^T Lambda
(momentum balance); the motors are behind springs, which carry no impulse: theta' is unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from hybridwalk.errors import OptionError
from hybridwalk.model.biped import SIDES, site_index
from hybridwalk.walk.physical import CONTACT_STATES, FootContact

if TYPE_CHECKING:  # the functions come from the derivation stage; the runtime never imports sympy
    from hybridwalk.derivation.floating import FloatingFunctions

__all__ = ["CONTACT_SITES", "Baumgarte", "ContactDynamics", "constraint_rows", "violations"]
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


def violations(contact: FootContact, heel_x: float, toe_x: float, mu: float) -> tuple[str, ...]:
    """The viability conditions a foot's reaction breaks ("pull", "cop", "friction"); heel_x and
    toe_x are the world x of the foot's sole points (the cop must lie between them)."""
    if contact.state == "air":
        return ()
    out = []
    if not contact.F_z > 0:
        return ("pull",)
    lo, hi = min(heel_x, toe_x), max(heel_x, toe_x)
    tol = 1e-9 * max(1.0, hi - lo)
    if contact.state == "flat" and not (lo - tol <= contact.cop <= hi + tol):
        out.append("cop")
    if abs(contact.F_x) > mu * contact.F_z:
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
        self._functions: dict[tuple[str, str], ca.Function] = {}

    # ---------------------------------------------------------------- symbolic (CasADi SX)
    def xdot_sx(self, contacts: tuple[str, str], x: ca.SX, u: ca.SX, s_star: ca.SX) -> tuple[ca.SX, ca.SX]:
        """(x', lambda) for the contact set, in SX (module docstring)."""
        n, m = self.biped.n_q, len(self.biped.joints)
        q, theta, dq, dtheta = x[:n], x[n:n + m], x[n + m:2 * n + m], x[2 * n + m:]
        M, h, _ = self.functions.dynamics(q, dq)
        spring = ca.DM(self.P) * (theta - q[3:])
        tau = ca.vertcat(ca.SX.zeros(3), spring - ca.DM(self.N) * dq[3:])
        ddtheta = (ca.DM(self.V) * u - ca.DM(self.D) * dtheta - spring) / ca.DM(self.J)
        rows = list(constraint_rows(contacts))
        if not rows:
            return ca.vertcat(dq, dtheta, ca.solve(M, tau - h), ddtheta), ca.SX.zeros(0)
        s, Js, sb = self.functions.sites(q, dq)
        Jc, rhs = Js[rows, :], -sb[rows]
        a, bt = self.baumgarte.alpha, self.baumgarte.beta
        if a:
            rhs = rhs - 2 * a * ca.mtimes(Jc, dq)
        if bt:
            rhs = rhs - bt ** 2 * (s[rows] - s_star[rows])
        k = len(rows)
        K = ca.vertcat(ca.horzcat(M, Jc.T), ca.horzcat(Jc, ca.SX.zeros(k, k)))
        sol = ca.solve(K, ca.vertcat(tau - h, rhs))
        return ca.vertcat(dq, dtheta, sol[:n], ddtheta), -sol[n:]

    def function(self, contacts: tuple[str, str]) -> ca.Function:
        """``f(x, u, s_star) -> (xdot, lambda)`` for the contact set (cached)."""
        contacts = tuple(contacts)
        if contacts not in self._functions:
            n = 2 * (self.biped.n_q + len(self.biped.joints))
            x, u, s_star = ca.SX.sym("x", n), ca.SX.sym("u", len(self.biped.joints)), ca.SX.sym("s_star", 14)
            xdot, lam = self.xdot_sx(contacts, x, u, s_star)
            self._functions[contacts] = ca.Function(f"contact_{'_'.join(contacts)}", [x, u, s_star], [xdot, lam],
                                                    ["x", "u", "s_star"], ["xdot", "lambda"])
        return self._functions[contacts]

    # ---------------------------------------------------------------- numeric
    def solve(self, contacts: tuple[str, str], x: np.ndarray, u: np.ndarray,
              s_star: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(x', lambda) at a state (numbers); s_star defaults to the current sites."""
        if s_star is None:
            s_star = self.sites(x[:self.biped.n_q])
        xdot, lam = self.function(contacts)(x, u, s_star)
        return np.array(xdot).ravel(), np.array(lam).ravel()

    def sites(self, q: np.ndarray) -> np.ndarray:
        """The 14 site values at q."""
        return np.array(self.functions.sites(q, np.zeros(self.biped.n_q))[0]).ravel()

    def reactions(self, contacts: tuple[str, str], q: np.ndarray, lam: np.ndarray) -> dict[str, FootContact]:
        """Each foot's ground reaction (F_x, F_z, centre of pressure) from the multipliers."""
        s = self.sites(q)
        out, at = {}, 0
        for side, state in zip(SIDES, contacts):
            k = len(CONTACT_SITES[state])
            part = lam[at:at + k]
            at += k
            if state == "air":
                out[side] = FootContact("air", 0.0, 0.0, math.nan)
                continue
            Fx, Fz = float(part[0]), float(part[1])
            if state == "flat":
                ax, az = s[site_index(side, "ankle_x")], s[site_index(side, "ankle_z")]
                cop = ax - (float(part[2]) + az * Fx) / Fz if Fz != 0 else math.nan
            else:
                cop = float(s[site_index(side, f"{state}_x")])
            out[side] = FootContact(state, Fx, Fz, float(cop))
        return out

    def foot_violations(self, reactions: dict[str, FootContact], q: np.ndarray, mu: float) -> dict[str, tuple[str, ...]]:
        """:func:`violations` of each foot at q."""
        s = self.sites(q)
        return {side: violations(c, s[site_index(side, "heel_x")], s[site_index(side, "toe_x")], mu)
                for side, c in reactions.items()}

    def impact(self, contacts: tuple[str, str], q: np.ndarray, dq_minus: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(q'+, Lambda): the rigid impact map onto a contact set (module docstring)."""
        n = self.biped.n_q
        M = np.array(self.functions.dynamics(q, dq_minus)[0])
        Jc = np.array(self.functions.sites(q, dq_minus)[1])[list(constraint_rows(contacts)), :]
        k = Jc.shape[0]
        K = np.block([[M, Jc.T], [Jc, np.zeros((k, k))]])
        sol = np.linalg.solve(K, np.concatenate([M @ dq_minus, np.zeros(k)]))
        return sol[:n], -sol[n:]
