"""The ground's reaction and the swing foot over boxes of the closed loop's state (issue 14):
the support foot's force and centre of pressure (or, in double support, both feet's force and the
zero-moment point), the swing sole's height and the lever rule's share, for the funnel's contact
viability and the FSM's guards (:mod:`hybridwalk.tube.guards`). A mixin of
:class:`hybridwalk.tube.closed_loop.ModeLoop`: its methods use the loop's programs and
preconditioned accelerations (q'' = R a~)."""

from __future__ import annotations

import casadi as ca
import numpy as np

from hybridwalk.bounds.interval import Interval, down
from hybridwalk.bounds.spectral import matmul
from hybridwalk.model.feet import foot_geometry, foot_path
from hybridwalk.tube.batches import lead, meet, offsets, trail
from hybridwalk.walk.kinematics import WorldKinematics
from hybridwalk.walk.plant import swing_sole_points

__all__ = ["GroundReactions", "centre_of_pressure"]


class GroundReactions:
    """The ground-reaction methods of :class:`hybridwalk.tube.closed_loop.ModeLoop` (module docstring)."""

    def _ground_programs(self, artifacts, mode, x, a, Yv, Rv, R, Y) -> dict[str, ca.Function]:
        """The CasADi programs of the ground's reaction, the swing foot's sole and the lever rule's
        inputs over the symbols of the closed loop (``x`` the state, ``a`` = a~, ``Yv``, ``Rv`` the
        vectorised Y~ and R, ``R``, ``Y`` their matrices), for :meth:`support_reaction`,
        :meth:`swing_height` and :meth:`lever_share`; sets :attr:`foot`, :attr:`mass` and
        :attr:`weight`."""
        name, n, m = mode.name, len(mode.links), mode.n_drives
        P, N, S = (np.asarray(v, float) for v in (mode.P, mode.N, mode.S))
        q, delta, dq = x[:n], x[n:n + m], x[n + m:2 * n + m]
        self.double_support = m != n
        self.foot = foot_geometry(artifacts.model) if foot_path(artifacts.model) is not None else None
        if self.double_support:
            return self._double_support_programs(artifacts, mode, x, a, Yv, Rv, R, Y)
        # the support foot's reaction in single support (Newton for the whole robot, the held foot
        # at rest: F = m_chain c'' - m_total g, as the chain plant's force model,
        # hybridwalk.walk.plant), with q'' = R a~ kept in the preconditioned form
        Jc = ca.jacobian(artifacts.function(name, "com_position")(q), q)
        acc = ca.mtimes(ca.mtimes(Jc, R), a) + ca.mtimes(ca.jacobian(ca.mtimes(Jc, dq), q), dq)
        m_chain, g = float(sum(link.mass for link in mode.links)), float(artifacts.model.gravity)
        m_foot = float(mode.links[-1].mass)                            # the held foot: the same body as the swing one
        force = ca.vertcat(m_chain * acc[0], m_chain * acc[1] + (m_chain + m_foot) * g)
        # F_z p of the held foot's moment balance (support_reaction): the ankle torque on the chain
        # is the generalised force of q_1, (S^T P delta)_1 - N_1 q_1'; the foot's COM when flat is
        # at x_f = -com_across of the hanging foot link (hybridwalk.walk.kinematics.WorldKinematics)
        sole = 0.0 if self.foot is None else self.foot.sole_height
        ankle = ca.mtimes(ca.DM(S).T, ca.DM(P) * delta)[0] - float(N[0]) * dq[0]
        moment = m_foot * g * float(-mode.links[-1].com_across) - ankle - sole * force[0]
        reaction = ca.vertcat(force, moment)
        force_f = ca.Function("force", [x, a, Rv], [reaction])
        # its y-derivative with q'' = R a~, dq''/dy = R Y~: d/dy = d/dx + (d/da~) Y~ (the centred form)
        force_jac = ca.Function("force_jac", [x, a, Yv, Rv],
                                      [ca.jacobian(reaction, x) + ca.mtimes(ca.jacobian(reaction, a), Y)])
        # the swing foot's ankle and its heel and toe heights above the floor (:meth:`swing_height`)
        ankle_s, _, soles = (None, None, []) if self.foot is None else swing_sole_points(artifacts, mode, self.foot, q)
        sole_h = ca.Function("sole", [x], [ca.vertcat(*[p[1] for p in soles]) if soles else ca.DM.zeros(0)])
        # the lever rule's inputs (:meth:`lever_share`): the swing ankle's x, the robot's centre of mass as the plant's
        self.mass = m_total = m_chain + m_foot
        self.weight = m_total * g
        robot = ((m_chain * artifacts.function(name, "com_position")(q)
                  + m_foot * ca.DM([-mode.links[-1].com_across, -mode.links[-1].com_along])) / m_total)
        swing = [] if self.foot is None else [ankle_s[0], robot[0], robot[1]]
        swing_f = ca.Function("swing", [x], [ca.vertcat(*swing) if swing else ca.DM.zeros(0)])
        swing_dx = ca.Function("swing_dx", [x], [ca.jacobian(ankle_s[0], x) if swing else ca.DM.zeros(1, x.numel())])
        self._force = force_f
        return {"force": force_f, "force_jac": force_jac, "sole": sole_h, "swing": swing_f, "swing_dx": swing_dx}

    def _double_support_programs(self, artifacts, mode, x, a, Yv, Rv, R, Y) -> dict[str, ca.Function]:
        """:meth:`_ground_programs` in double support (:meth:`support_reaction`'s DS paragraph):
        the feet's reaction and the chain plant's zero-moment point; no swing foot."""
        name, n = mode.name, len(mode.links)
        q, dq = x[:n], x[n + mode.n_drives:2 * n + mode.n_drives]
        kin = WorldKinematics(artifacts, self.foot)
        com = artifacts.function(name, "com_position")(q)
        Jc = ca.jacobian(com, q)
        acc = ca.mtimes(ca.mtimes(Jc, R), a) + ca.mtimes(ca.jacobian(ca.mtimes(Jc, dq), q), dq)
        m_chain, g = float(sum(link.mass for link in mode.links)), float(artifacts.model.gravity)
        self.mass = m_total = m_chain + 2 * kin.m_foot
        self.weight = m_total * g
        force = ca.vertcat(m_chain * acc[0], m_chain * acc[1] + m_total * g)
        G = (m_chain * com + 2 * kin.m_foot * ca.DM(kin.foot_com)) / m_total
        sole = 0.0 if self.foot is None else self.foot.sole_height
        reaction = ca.vertcat(force, force[1] * G[0] - (sole + G[1]) * force[0])
        self._force = ca.Function("force", [x, a, Rv], [reaction])
        force_jac = ca.Function("force_jac", [x, a, Yv, Rv],
                                [ca.jacobian(reaction, x) + ca.mtimes(ca.jacobian(reaction, a), Y)])
        empty = ca.Function("empty", [x], [ca.DM.zeros(0)])
        return {"force": self._force, "force_jac": force_jac, "sole": empty, "swing": empty, "swing_dx": empty}

    def cop_limits(self) -> tuple[float, float]:
        """How far behind and ahead of the reaction's reference point (:meth:`support_reaction`'s
        p = 0) the centre of pressure may lie (m): the sole's heel and toe in single support; in
        double support the support polygon's, from the rear heel to the front toe, the two ankles
        |span| / 2 either side of their middle (the shortest span of :attr:`span_box`). (inf, inf) without a foot table."""
        if self.foot is None:
            return np.inf, np.inf
        if not self.double_support:
            return self.foot.heel, self.foot.toe
        lo, hi = float(self.span_box.lo[0]), float(self.span_box.hi[0])
        half = 0.5 * min(abs(lo), abs(hi)) if lo * hi > 0 else 0.0        # the shortest span
        return float(down(self.foot.heel + half)), float(down(self.foot.toe + half))   # rounded inwards

    def support_reaction(self, X, pre: tuple | None = None):
        """((F_x, F_z, F_z p) (3, N), p (N,)) of the ground on the held foot, single support, over
        the boxes X (Interval (dim, N)) or at float states (dim, N); p is the centre of pressure's x
        relative to the support ankle. ``pre``: :meth:`preconditioned` of the same boxes, when at
        hand.

        The model (its assumptions): the chain's base joint is the support ankle, at the origin;
        the held foot is not in the chain but a rigid body at rest, flat, with the inertial data of
        the chain's last link (a foot is the same body on either leg, as in
        :mod:`hybridwalk.walk.kinematics` and the chain plant), its COM at (x_f, z_f) = (-com_across,
        -com_along) of that link hanging; the ground acts on its sole, ``sole_height`` = h below the
        ankle axis (:func:`hybridwalk.model.feet.foot_geometry`), by a force (F_x, F_z) at the
        centre of pressure (p, -h) and no other moment. The chain pulls on the foot at the ankle
        with minus the force and moment the foot exerts on the chain: Newton for the chain,
        F_ankle = m_chain (c'' + g e_z) (c the chain's centre of mass, ``com_position``,
        c'' = J_c q'' + (dJ_c/dt) q'), and the moment tau_1 = (S^T P delta)_1 - N_1 q_1', the
        generalised force of q_1 in eq. (1) (q_1 turns the whole chain about the ankle, so the
        other joints' torques cancel in it; the rotors' own momentum is not in eqs. (1)-(2)). The
        foot at rest balances (moments about +y, (r x F)_y = r_z F_x - r_x F_z, positive turning z
        towards x: the sign of the link angles and of the rigid plant's M_y):

            F = m_chain c'' + (0, (m_chain + m_foot) g),
            -h F_x - p F_z + m_foot g x_f - tau_1 = 0,  so  F_z p = m_foot g x_f - tau_1 - h F_x,

        the rigid plant's cop = x_a - (M_y + z_a F_x) / F_z (:mod:`hybridwalk.walk.contact`) with
        M_y = tau_1 - m_foot g x_f the ground's moment about the ankle (x_a, z_a) = (0, h). Without
        a foot table for the model, h = 0 and :attr:`foot` is None (p is then not the foot's).

        **Double support** (a mode with two drives per joint, :attr:`double_support`): the
        reaction of the ground on both (welded) feet together, F = m_chain c'' + (0, m_total g)
        with m_total = m_chain + 2 m_foot (Newton, as above: the feet do not move), and p the
        chain plant's zero-moment point, the cart-table model's x_G - (h + z_G) F_x / F_z
        (:mod:`hybridwalk.walk.plant`; G the robot's centre of mass relative to the chain's base,
        the middle of the two ankles, both feet's COM at the foot's offset from it, as in the
        plant's sensor): the DS model (the legs' average) has no moment balance per foot; how the
        ground shares F between the feet is the lever rule's (the FSM's force model), not a
        consequence of the model. :meth:`cop_limits` is then the support polygon's.

        On boxes, each of the three is the intersection of its direct interval evaluation and its
        centred (mean value) form about the box's midpoint y_c, g(y) in g(y_c) + [dg/dy] (y - y_c),
        [dg/dy] over the box from q'' = R a~ and dq''/dy = R Y~ (:meth:`preconditioned`); p the
        intersection of (F_z p) / F_z and its centred form with dp/dy = (d(F_z p)/dy - p dF_z/dy)
        / F_z (p and F_z over the box). The direct forms, with a~ as a box of its own, lose the
        correlation of the components of q'' and were about ten times wider than the variation over
        a window's box on COMAN (the centred ones 2.3-3x). p is (-inf, inf) where F_z is not proved
        positive."""
        if not isinstance(X, Interval):
            x = np.atleast_2d(np.asarray(X, float).T).T
            r = self._float("force", x, np.ascontiguousarray(self._qdd_float(x).T), self._ones(x))[0][..., 0].T
            return r, r[2] / r[1]
        _, Rv, _, a, Yt = self.preconditioned(X) if pre is None or len(pre) < 5 else pre
        N = Yt.shape[0]
        mid, dy = offsets(X)                                                                   # dy: (N, dim, 1)
        _, Rc, _, ac = self._accelerations(Interval.of(mid))
        at_mid = self._boxes["force"](Interval.of(mid), trail(ac), Rc)[0][:, 0]                # (3, N)
        vec = lambda A: np.moveaxis(np.swapaxes(A, 1, 2).reshape(N, -1), 0, -1)  # noqa: E731  column-major
        J = lead(self._boxes["force_jac"](X, trail(a), Interval(vec(Yt.lo), vec(Yt.hi)), Rv)[0])  # (N, 3, dim)
        step = matmul(J, dy)[..., 0]                                                            # (N, 3)
        reaction = meet(self._boxes["force"](X, trail(a), Rv)[0][:, 0], at_mid + trail(step))
        p = centre_of_pressure(reaction)
        proved = reaction.lo[1] > 0
        if not np.any(proved):
            return reaction, p
        where = lambda v, other: Interval(np.where(proved, v.lo, other), np.where(proved, v.hi, other))  # noqa: E731
        grad = (J[:, 2] - J[:, 1] * where(p, 0.0)[:, None]) / where(reaction[1], 1.0)[:, None]      # (N, dim)
        step = matmul(grad[:, None, :], dy)[:, 0, 0]
        centred = where(centre_of_pressure(at_mid), 0.0) + step
        return reaction, meet(p, Interval(np.where(proved, centred.lo, -np.inf), np.where(proved, centred.hi, np.inf)))

    def support_force(self, X: Interval, pre: tuple | None = None) -> Interval:
        """(F_x, F_z) of :meth:`support_reaction` over the boxes X: shape (2, N)."""
        return self.support_reaction(X, pre)[0][:2]

    def swing_height(self, X: Interval) -> Interval:
        """The swing foot's lowest point (the lower of heel and toe: the chain plant's swing sole
        height) above the floor over boxes X (dim, N) (m, outward rounded;
        :func:`hybridwalk.walk.plant.swing_sole_points`): (N,); (-inf, inf) without a foot table."""
        if self.foot is None or self.double_support:
            return Interval(np.full(X.shape[1], -np.inf), np.full(X.shape[1], np.inf))
        h = self._boxes["sole"](X)[0][:, 0]
        return Interval(h.lo.min(axis=0), h.hi.min(axis=0))

    def swing_ankle(self, X: Interval) -> Interval:
        """The swing ankle's x relative to the support ankle over boxes X (dim, N) (m, outward
        rounded; the lever rule's x_s - x_a, :meth:`lever_share`): (N,). ValueError without a swing
        foot (no foot table, or double support)."""
        self._require_swing()
        return self._boxes["swing"](X)[0][0, 0]

    def _require_swing(self) -> None:
        if self.foot is None or self.double_support:
            raise ValueError("swing_ankle: the mode has no swing foot (or the model no foot table)")

    def swing_ankle_jacobian(self, X: Interval) -> Interval:
        """d(swing ankle x)/dy over boxes X (dim, N): (N, dim), for the mean-value form of a map
        through it (the DS span a switch welds, :mod:`hybridwalk.tube_switch`)."""
        self._require_swing()
        J = self._boxes["swing_dx"](X)[0]                                  # (1, dim, N)
        return Interval(J.lo[0].T, J.hi[0].T)

    def lever_share(self, X: Interval, reaction: Interval, cop: Interval | None = None) -> Interval:
        """The chain plant's lever-rule share (:mod:`hybridwalk.walk.plant`) over boxes X (dim, N):
        (N,), [0, 1] where F_z > 1e-6 m g or |span| > 1e-6 m is not proved (the plant's ZMP is then
        G_x, or it shares half), and without a foot table.

        Single support: the swing foot's, clip((x_zmp - x_a) / (x_s - x_a), 0, 1) with x_a the
        support ankle, x_s the swing ankle and x_zmp - x_a = G_x - (h + G_z) F_x / F_z (G the
        robot's centre of mass relative to the support ankle, h the sole height, (F_x, F_z) of
        :meth:`support_reaction`, ``reaction``). Double support: the left foot's, F_L / F_z =
        1 - clip((x_zmp - x_L) / (x_R - x_L), 0, 1) = clip(1/2 + p / span, 0, 1) with p the
        zero-moment point relative to the ankles' middle (``cop``, :meth:`support_reaction`'s; the
        direct form of ``reaction`` without it) and span = x_L - x_R (:attr:`span_box`, or the
        state's constant coordinate with ``span_in_state``)."""
        N = X.shape[1]
        if self.foot is None:
            return Interval(np.zeros(N), np.ones(N))
        Fz = reaction[1]
        ok = Fz.lo > 1e-6 * self.mass
        safe = lambda v: Interval(np.where(ok, v.lo, 1.0), np.where(ok, v.hi, 1.0))  # noqa: E731
        if self.double_support:                                                  # ahead: p, of the ankles' middle
            span = (Interval(X.lo[self.core], X.hi[self.core]) if self.n_const else
                    Interval(np.full(N, self.span_box.lo[0]), np.full(N, self.span_box.hi[0])))
            ahead = centre_of_pressure(reaction) if cop is None else cop
            ok &= np.isfinite(ahead.lo) & np.isfinite(ahead.hi)
        else:                                                                    # ahead: x_zmp - x_a
            g = self._boxes["swing"](X)[0][:, 0]                                 # (3, N): x_s, G_x, G_z
            span, ahead = g[0], g[1] - (g[2] + self.foot.sole_height) * reaction[0] / safe(Fz)
        ok &= (span.lo > 1e-6) | (span.hi < -1e-6)
        r = safe(ahead) / safe(span)
        if self.double_support:
            r = r + 0.5
        return Interval(np.where(ok, np.clip(r.lo, 0.0, 1.0), 0.0), np.where(ok, np.clip(r.hi, 0.0, 1.0), 1.0))


def centre_of_pressure(reaction: Interval) -> Interval:
    """The centre of pressure's x relative to the support ankle, p = (F_z p) / F_z, of
    :meth:`GroundReactions.support_reaction` over boxes (outward rounded; (-inf, inf) where F_z is not
    proved positive): shape (N,)."""
    Fz, moment = reaction[1], reaction[2]
    proved = Fz.lo > 0
    safe = Interval(np.where(proved, Fz.lo, 1.0), np.where(proved, Fz.hi, 1.0))
    p = moment / safe
    return Interval(np.where(proved, p.lo, -np.inf), np.where(proved, p.hi, np.inf))
