"""The simulated robot: the active mode's compliant dynamics and the foot forces it produces.

**Single support.** The plant is the mode's link-plus-motor model, eqs. (1)-(2), the generated
``forward_dynamics`` (support foot welded to the ground). The swing foot also meets the ground
through a compliant unilateral contact at its heel and toe (spring-damper normal force while the
point is below the ground, viscous friction limited by a Coulomb cone), entering the dynamics as
q'' += M(q)^-1 J^T f with the generated ``mass_matrix`` and ``joint_positions``: the swing foot
cannot sink into the ground, and just after a DS -> SS switch the rear foot, still loaded,
pushes on the ground instead of through it. The state is physical, x_phys = [q; theta; q';
theta'] (24); a step projects it on the mode (E^T, a signed permutation), integrates and embeds.

**Drives.** With drive limits (:mod:`hybridwalk.model.drives`) the held voltage u of every
drive passes the saturation of :mod:`hybridwalk.walk.saturation` at the instantaneous motor rate
in every Runge-Kutta stage: the supply |u| <= u_max and the current limit
|V u - D theta'| <= tau_max (a band around the back-EMF), as the drive's own current loop would.

**Double support.** The plant is the DS model, eqs. (3)-(4) (the generated ``forward_dynamics``;
both feet welded), whose state x_ds = [q; theta; q'; theta'] (3 + 6 + 3 + 6) describes the two
legs' *average*. The physical legs are reconstructed around it: left = E q_ds + delta, right =
E q_ds - delta, with the difference delta chosen so that both (welded) feet stay flat at their
ground positions (the closed chain; :meth:`Plant._ds_legs`, a few Newton steps per sample).
So E^+ q_phys = q_ds exactly and the controller, which averages the legs, sees the DS state.
Each motor's spring acts on its own leg, P (theta - S q - E_m^+ d) with d = q_phys - E q_ds
(the extra term cancels in the joint equation, S^T P E_m^+ d = 0, so eq. (3) is unchanged; only
eq. (4) sees which leg a motor drives), with d(q_ds) in closed form at every Runge-Kutta stage
(:meth:`hybridwalk.walk.kinematics.WorldKinematics.ds_spring_shift`; the funnels' model,
:class:`hybridwalk.tube.closed_loop.ModeLoop`, is the same). ``ds_configuration="average"`` instead makes the legs
equal (d = 0), the strict reading of the paper's DS model.

**Resets.** SS -> DS: x_ds = reset map of :func:`hybridwalk.model.modes.reset_map` (the average of
the legs, E^+), then the legs are re-solved about that average for both feet flat: the physical
jump is reported; the legs' differential rates are lost (the touchdown impact). DS -> SS and
SS -> SS keep the physical state. Integration: classical Runge-Kutta 4 over each control period
with the voltages held (zero-order hold), ``substeps`` steps, in CasADi SX (optionally compiled).

**Foot forces** (what the FSM sees):

* the total normal force, from Newton's law for the whole robot: F_z = m g + m_chain z''_chain
  (the welded feet do not accelerate; z''_chain = J_c q'' + (d/dt J_c) q' from the dynamics);
* the ZMP of the cart-table model, x_p = x_G - z_G x''_G / (g + z''_G) (the trajectory's model);
* DS: the lever rule between the two (welded) ankles, share_R = clip((x_p - x_L) / (x_R - x_L), 0, 1);
* SS: the swing foot carries its contact force f_z, or, while it touches the ground, at least its
  lever-rule share (``lever_rule_in_ss``): with the support foot welded the model cannot tip
  onto the front foot, and the share is what a flat-footed robot would put on it; the share is
  weighted by w = clip(1 - h_sole / band, 0, 1) (h_sole its lowest heel/toe point). The support
  foot carries the rest, F_z - F_swing.
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import casadi as ca
import numpy as np

from hybridwalk.walk.artifacts import Artifacts
from hybridwalk.errors import OptionError
from hybridwalk.model.drives import DriveLimits
from hybridwalk.model.modes import MODES
from hybridwalk.walk.jit import compile_function
from hybridwalk.walk.kinematics import SS_MODE, FootGeometry, WorldKinematics
from hybridwalk.walk.saturation import mode_saturation

__all__ = ["PlantOptions", "Plant", "foot_forces", "swing_sole_points", "SUPPORT_SIDE"]

SUPPORT_SIDE = {mode: side for side, mode in SS_MODE.items()}


@dataclass(frozen=True)
class PlantOptions:
    """Integration and contact options of the simulated robot."""

    dt: float = 0.001                  # s, control period = integration interval (zero-order hold)
    substeps: int = 1                  # RK4 steps per control period
    ds_configuration: str = "contacts"  # DS legs: "contacts" (closed chain) or "average" (equal)
    newton_iterations: int = 3         # per step, for the legs' difference in DS ("contacts")
    contact_band: float = 0.005        # m, sole height below which the swing foot shares the load
    contact_stiffness: float = 2.0e4   # N/m, per sole point (heel, toe) of the swing foot
    contact_damping: float = 300.0     # N s/m, per sole point, while in contact
    friction_damping: float = 600.0    # N s/m, tangential, per sole point, while in contact
    friction_coefficient: float = 0.8  # Coulomb limit of the tangential force
    lever_rule_in_ss: bool = True      # SS: swing foot force at least its lever-rule share
    compile: bool = False              # compile the step functions to C (hybridwalk.walk.jit; needs gcc)

    def __post_init__(self):
        if not (isinstance(self.dt, (int, float)) and math.isfinite(self.dt) and self.dt > 0):
            raise OptionError(f"PlantOptions.dt must be > 0, got {self.dt!r}")
        if not isinstance(self.substeps, int) or isinstance(self.substeps, bool) or self.substeps < 1:
            raise OptionError(f"PlantOptions.substeps must be an integer >= 1, got {self.substeps!r}")
        if self.ds_configuration not in ("contacts", "average"):
            raise OptionError(f"PlantOptions.ds_configuration must be 'contacts' or 'average', got {self.ds_configuration!r}")
        if not isinstance(self.newton_iterations, int) or self.newton_iterations < 1:
            raise OptionError(f"PlantOptions.newton_iterations must be an integer >= 1, got {self.newton_iterations!r}")
        for name in ("contact_band", "contact_stiffness", "contact_damping", "friction_damping",
                     "friction_coefficient"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise OptionError(f"PlantOptions.{name} must be a finite number > 0, got {v!r}")


def foot_forces(F_z: float, x_zmp: float, x_left: float, x_right: float) -> tuple[float, float]:
    """(F_L, F_R): the lever-rule split of F_z >= 0 at the ZMP between the two ankles.

    >>> foot_forces(100.0, 0.03, 0.0, 0.12)      # ZMP a quarter of the way from L to R
    (75.0, 25.0)
    >>> foot_forces(100.0, -0.05, 0.0, 0.12)     # behind the left ankle: all on the left foot
    (100.0, 0.0)
    """
    F_z = max(F_z, 0.0)
    span = x_right - x_left
    share_r = 0.5 if abs(span) < 1e-6 else min(max((x_zmp - x_left) / span, 0.0), 1.0)
    F_r = share_r * F_z
    return F_z - F_r, F_r


def swing_sole_points(artifacts: Artifacts, mode, foot: FootGeometry, q: ca.SX) -> tuple[ca.SX, ca.SX, list[ca.SX]]:
    """The swing foot of a single-support chain (``mode`` a :class:`hybridwalk.model.chain.Mode`)
    at link angles q (SX): its ankle in the chain's frame (the support ankle at the origin), its
    pitch, and its heel and toe as (x, z above the floor), the support foot flat on the floor
    (its ankle ``foot.sole_height`` above it). The chain plant's swing contact and the funnels'
    swing clearance (:meth:`hybridwalk.tube.closed_loop.ModeLoop.swing_clearance`) use it."""
    ankle = artifacts.function(mode.name, "joint_positions")(q)[:, len(mode.links) - 1]
    pitch = mode.links[-1].axis + ca.sum1(q) - np.pi
    c, s = ca.cos(pitch), ca.sin(pitch)
    return ankle, pitch, [ca.vertcat(ankle[0] + c * ahead - s * foot.sole_height,
                                     ankle[1] - s * ahead - c * foot.sole_height + foot.sole_height)
                          for ahead in (-foot.heel, foot.toe)]


class Plant:
    """The per-mode step functions (CasADi, from the generated functions) of the simulated robot.

    SS modes: ``step[m]``: (x_phys (24), u_phys (6), feet (2)) -> (x_phys next, y, f) and
    ``sense[m]``: (x_phys, feet) -> (y, f). DS: ``step["ds"]``: (x_ds (18), u_phys, z (2), feet)
    -> (x_ds next, x_phys next, y, z next, f) and ``sense["ds"]``: (x_ds, z, feet) -> (y, f), with
    z the legs' half difference (knee, hip) of :meth:`_ds_legs` and feet = [x_L, x_R] the welded
    ankles' world x (in SS only the support's is used). y and f are at the (new) state:
    f = [F_L, F_R, F_z, x_zmp, x_G, z_G] (:meth:`_forces`), and the sensor vector y is in world
    axes, relative to the chain's base ankle (the support ankle in SS, the mid-ankle in DS):

        y = [a_G (2), G (2), swing ankle (2), swing foot pitch, swing sole height, swing contact f_z]

    a_G and G the whole robot's CoM acceleration and position (base feet included); the swing
    entries are the other foot's ankle, pitch (toe down > 0), lowest heel/toe point above the
    ground and total normal contact force (SS; zeros in DS).
    """

    def __init__(self, artifacts: Artifacts, options: PlantOptions = PlantOptions(), foot: FootGeometry | None = None,
                 limits: DriveLimits | None = None):
        """``foot``: the model's own (:func:`hybridwalk.model.feet.foot_geometry`) by default;
        ``limits``: the drives' saturation, applied to the held voltages inside every
        Runge-Kutta stage (:mod:`hybridwalk.walk.saturation`); None: the voltages act as given."""
        self.artifacts, self.options = artifacts, options
        self.model = artifacts.model
        if limits is not None:
            limits.check(self.model)
        self.limits = limits
        self.kin = WorldKinematics(artifacts, foot)
        self.foot = self.kin.foot
        self.n_phys = len(self.model.physical_joints)
        self.masses: dict[str, tuple[float, float]] = {}
        self.sense, self.step = {}, {}
        self.ds_legs = self._ds_legs()
        for mode in MODES:
            self.sense[mode], self.step[mode] = self._functions(mode)
        if options.compile:
            with ThreadPoolExecutor(max_workers=len(MODES)) as pool:
                compiled = dict(zip(MODES, pool.map(compile_function, (self.step[m] for m in MODES))))
            self.step = compiled

    def _contact(self, mode: str) -> ca.Function:
        """(q, dq) -> (M^-1 J^T f, total f_z, lowest sole height, swing ankle, swing pitch), SS."""
        m, o, f = self.model.mode(mode), self.options, self.foot
        nq = m.n_joints
        q, dq = ca.SX.sym("q", nq), ca.SX.sym("dq", nq)
        ankle, pitch, points = swing_sole_points(self.artifacts, m, f, q)
        tau, F_z, heights = ca.DM.zeros(nq), 0, []
        for p in points:
            J = ca.jacobian(p, q)
            v = ca.mtimes(J, dq)
            depth = -p[1]
            fz = ca.if_else(depth > 0, ca.fmax(o.contact_stiffness * depth - o.contact_damping * v[1], 0), 0)
            limit = o.friction_coefficient * fz
            fx = ca.fmax(ca.fmin(-o.friction_damping * v[0], limit), -limit)
            tau = tau + ca.mtimes(J.T, ca.vertcat(fx, fz))
            F_z = F_z + fz
            heights.append(p[1])
        M = self.artifacts.function(mode, "mass_matrix")(q)
        return ca.Function(f"{mode}_contact", [q, dq], [ca.solve(M, tau), F_z, ca.fmin(*heights), ankle, pitch])

    def _sensor(self, mode: str) -> ca.Function:
        """(q, dq, ddq, swing (5)) -> y: the CoM part from ``com_position`` and the rates."""
        m = self.model.mode(mode)
        nq = m.n_joints
        m_chain = float(sum(link.mass for link in m.links))
        n_feet = 2 if mode == "ds" else 1
        m_total = m_chain + n_feet * self.kin.m_foot
        self.masses[mode] = (m_chain, m_total)
        com = self.artifacts.function(mode, "com_position")
        q, dq, ddq, swing = ca.SX.sym("q", nq), ca.SX.sym("dq", nq), ca.SX.sym("ddq", nq), ca.SX.sym("swing", 5)
        c = com(q)
        Jc = ca.jacobian(c, q)
        a_chain = ca.mtimes(Jc, ddq) + ca.mtimes(ca.jacobian(ca.mtimes(Jc, dq), q), dq)
        a_G = m_chain / m_total * a_chain  # the welded feet do not accelerate
        G = (m_chain * c + n_feet * self.kin.m_foot * ca.DM(self.kin.foot_com)) / m_total
        return ca.Function(f"{mode}_sensor", [q, dq, ddq, swing], [ca.vertcat(a_G, G, swing)])

    def _ds_legs(self) -> ca.Function:
        """The physical legs in DS, (q_ds, dq_ds, z, span) -> (q_phys, dq_phys, z, residual).

        Left = E q_ds + delta, right = E q_ds - delta per leg (a, k, h) in physical coordinates,
        so the legs' average is exactly the DS state; delta = (-(dk + dh), dk, dh) keeps both feet
        flat (a + k + h equal on both legs) and z = (dk, dh) solves, by ``newton_iterations``
        Newton steps from the given z, ankle_L - ankle_R = (span, 0) with span = x_L - x_R (the
        welded feet). Leg kinematics: ankle - hip = thigh u(phi + h) + shank u(phi + h + k),
        u(a) = -(sin a, cos a), phi = sum(q_ds) the trunk pitch."""
        E = self.model.embedding("ds")
        legs = self.kin.legs
        th, sh = self.kin.thigh, self.kin.shank
        q, dq, z0, span = ca.SX.sym("q_ds", 3), ca.SX.sym("dq_ds", 3), ca.SX.sym("z", 2), ca.SX.sym("span")
        avg = ca.mtimes(ca.DM(E), q)  # both legs' average, physical order
        _, lk, lh = legs["left"]
        phi = ca.sum1(q)

        def ankle(h, k):
            return -th * ca.vertcat(ca.sin(phi + h), ca.cos(phi + h)) - sh * ca.vertcat(ca.sin(phi + h + k), ca.cos(phi + h + k))

        zs = ca.SX.sym("zs", 2)
        h0, k0 = avg[lh], avg[lk]
        resid = ankle(h0 + zs[1], k0 + zs[0]) - ankle(h0 - zs[1], k0 - zs[0]) - ca.vertcat(span, 0)
        c = ca.Function("ds_closure", [q, zs, span], [resid])
        Jz = ca.Function("ds_closure_jz", [q, zs, span], [ca.jacobian(resid, zs)])
        Jq = ca.Function("ds_closure_jq", [q, zs, span], [ca.jacobian(resid, q)])
        z = z0
        for _ in range(self.options.newton_iterations):
            z = z - ca.solve(Jz(q, z, span), c(q, z, span))
        delta = ca.vertcat(-(z[0] + z[1]), z[0], z[1])  # (a, k, h) of the left leg minus the average
        dz = -ca.solve(Jz(q, z, span), ca.mtimes(Jq(q, z, span), dq))
        ddelta = ca.vertcat(-(dz[0] + dz[1]), dz[0], dz[1])
        sel_l, sel_r = np.zeros((6, 3)), np.zeros((6, 3))
        for i, j in enumerate(legs["left"]):
            sel_l[j, i] = 1.0
        for i, j in enumerate(legs["right"]):
            sel_r[j, i] = 1.0
        D = ca.DM(sel_l - sel_r)
        q_phys = avg + ca.mtimes(D, delta)
        dq_phys = ca.mtimes(ca.DM(E), dq) + ca.mtimes(D, ddelta)
        return ca.Function("ds_legs", [q, dq, z0, span], [q_phys, dq_phys, z, c(q, z, span)],
                           ["q_ds", "dq_ds", "z", "span"], ["q_phys", "dq_phys", "z_next", "residual"])

    def _forces(self, mode: str, y: ca.SX, feet: ca.SX) -> ca.SX:
        """f = [F_L, F_R, F_z, x_zmp, x_G, z_G] from the sensor vector y and the welded ankles'
        world x, feet = [x_L, x_R] (the module doc's force model; :func:`foot_forces` is the lever
        rule in numpy)."""
        g, o = self.model.gravity, self.options
        a_x, a_z = y[0], y[1]
        F_z = ca.fmax(self.masses[mode][1] * (g + a_z), 0)
        support = SUPPORT_SIDE.get(mode)
        base = 0.5 * (feet[0] + feet[1]) if mode == "ds" else feet[0 if support == "left" else 1]
        x_G, z_G = base + y[2], self.foot.sole_height + y[3]
        x_zmp = ca.if_else(g + a_z > 1e-6, x_G - z_G * a_x / (g + a_z), x_G)

        def right_share(x_l, x_r):
            span = x_r - x_l
            return ca.if_else(ca.fabs(span) < 1e-6, 0.5, ca.fmin(ca.fmax((x_zmp - x_l) / span, 0), 1))

        if mode == "ds":
            F_R = right_share(feet[0], feet[1]) * F_z
            F_L = F_z - F_R
        else:
            x_swing = base + y[4]
            if support == "left":
                share = right_share(base, x_swing)
            else:
                share = 1 - right_share(x_swing, base)
            F_swing = ca.fmax(y[8], 0)
            if o.lever_rule_in_ss:
                w = ca.fmin(ca.fmax(1 - y[7] / o.contact_band, 0), 1)
                F_swing = ca.fmax(F_swing, w * share * F_z)
            F_swing = ca.fmin(F_swing, F_z)
            F_L, F_R = (F_z - F_swing, F_swing) if support == "left" else (F_swing, F_z - F_swing)
        return ca.vertcat(F_L, F_R, F_z, x_zmp, x_G, z_G)

    def _functions(self, mode: str) -> tuple[ca.Function, ca.Function]:
        """SS: sense(x_phys, feet) -> (y, f), step(x_phys, u_phys, feet) -> (x_phys, y, f).
        DS: sense(x_ds, z, feet) -> (y, f), step(x_ds, u_phys, z, feet) -> (x_ds, x_phys, y, z, f)."""
        model, o, n = self.model, self.options, self.n_phys
        E, Em = model.embedding(mode), model.motor_embedding(mode)
        Ep, Emp = np.linalg.pinv(E), np.linalg.pinv(Em)
        m = model.mode(mode)
        nq, nm = m.n_joints, m.n_drives
        fd = self.artifacts.function(mode, "forward_dynamics")
        sensor = self._sensor(mode)
        contact = self._contact(mode) if mode != "ds" else None
        feet = ca.SX.sym("feet", 2)
        shifted = mode == "ds" and o.ds_configuration == "contacts"
        saturate = None if self.limits is None else mode_saturation(self.limits, model, mode)

        def f(xb, ub):
            """x' of the mode's model; in SS plus the swing foot's ground contact, in DS with each
            motor's spring on its own leg, P (theta - S q - E_m^+ d) (d the legs' difference);
            the voltages through the drives' saturation at the motor rates of xb (if limited)."""
            if saturate is not None:
                ub = saturate(ub, xb[2 * nq + nm:])
            xdot = fd(xb, ub)
            if contact is not None:
                acc = contact(xb[:nq], xb[nq + nm:2 * nq + nm])[0]
                return ca.vertcat(xdot[:nq + nm], xdot[nq + nm:2 * nq + nm] + acc, xdot[2 * nq + nm:])
            if shifted:
                shift = self.kin.ds_spring_shift(xb[:nq], feet[0] - feet[1])
                return ca.vertcat(xdot[:2 * nq + nm], xdot[2 * nq + nm:] + ca.DM(m.P / m.J) * shift)
            return xdot

        def y_of(xb):
            qb, dqb = xb[:nq], xb[nq + nm:2 * nq + nm]
            ddq = f(xb, ca.DM.zeros(nm))[nq + nm:2 * nq + nm]  # link accelerations do not depend on u
            if contact is None:
                swing = ca.DM.zeros(5)
            else:
                _, F_c, sole, ankle, pitch = contact(qb, dqb)
                swing = ca.vertcat(ankle, pitch, sole, F_c)
            y = sensor(qb, dqb, ddq, swing)
            return y, self._forces(mode, y, feet)

        def rk4(xb, ub):
            h = o.dt / o.substeps
            x = xb
            for _ in range(o.substeps):
                k1 = f(x, ub)
                k2 = f(x + h / 2 * k1, ub)
                k3 = f(x + h / 2 * k2, ub)
                k4 = f(x + h * k3, ub)
                x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            return x

        u_phys = ca.SX.sym("u_phys", n)
        ub = ca.mtimes(ca.DM(Emp), u_phys)
        if mode == "ds":
            x_ds, z = ca.SX.sym("x_ds", 2 * nq + 2 * nm), ca.SX.sym("z", 2)
            span = feet[0] - feet[1]
            y0, f0 = y_of(x_ds)
            sense = ca.Function("ds_sense", [x_ds, z, feet], [y0, f0], ["x_ds", "z", "feet"], ["y", "f"])
            x = rk4(x_ds, ub)
            thb, dthb = x[nq:nq + nm], x[2 * nq + nm:]
            if o.ds_configuration == "contacts":
                q_phys, dq_phys, z_next, _ = self.ds_legs(x[:nq], x[nq + nm:2 * nq + nm], z, span)
            else:
                q_phys, dq_phys, z_next = ca.mtimes(ca.DM(E), x[:nq]), ca.mtimes(ca.DM(E), x[nq + nm:2 * nq + nm]), z
            x_phys = ca.vertcat(q_phys, ca.mtimes(ca.DM(Em), thb), dq_phys, ca.mtimes(ca.DM(Em), dthb))
            y1, f1 = y_of(x)
            step = ca.Function("ds_step", [x_ds, u_phys, z, feet], [x, x_phys, y1, z_next, f1],
                               ["x_ds", "u_phys", "z", "feet"], ["x_ds_next", "x_phys", "y", "z_next", "f"])
            return sense, step
        x_phys = ca.SX.sym("x_phys", 4 * n)
        q, th, dq, dth = (x_phys[i * n:(i + 1) * n] for i in range(4))
        xb = ca.vertcat(ca.mtimes(ca.DM(Ep), q), ca.mtimes(ca.DM(Emp), th),
                        ca.mtimes(ca.DM(Ep), dq), ca.mtimes(ca.DM(Emp), dth))
        sense = ca.Function(f"{mode}_sense", [x_phys, feet], list(y_of(xb)), ["x_phys", "feet"], ["y", "f"])
        x = rk4(xb, ub)
        qb, thb, dqb, dthb = x[:nq], x[nq:nq + nm], x[nq + nm:2 * nq + nm], x[2 * nq + nm:]
        x_next = ca.vertcat(ca.mtimes(ca.DM(E), qb), ca.mtimes(ca.DM(Em), thb),
                            ca.mtimes(ca.DM(E), dqb), ca.mtimes(ca.DM(Em), dthb))
        step = ca.Function(f"{mode}_step", [x_phys, u_phys, feet], [x_next, *y_of(x)], ["x_phys", "u_phys", "feet"],
                           ["x_next", "y", "f"])
        return sense, step

    def ds_physical(self, x_ds: np.ndarray, z: np.ndarray, span: float) -> tuple[np.ndarray, np.ndarray]:
        """The physical state of a DS model state (see :meth:`_ds_legs`): (x_phys, z)."""
        E, Em = self.model.embedding("ds"), self.model.motor_embedding("ds")
        nq, nm = E.shape[1], Em.shape[1]
        x_ds = np.asarray(x_ds, dtype=float)
        q, th, dq, dth = np.split(x_ds, np.cumsum([nq, nm, nq]))
        if self.options.ds_configuration == "contacts":
            qp, dqp, z, _ = (np.asarray(v).ravel() for v in self.ds_legs(q, dq, z, span))
        else:
            qp, dqp = E @ q, E @ dq
        return np.concatenate([qp, Em @ th, dqp, Em @ dth]), np.asarray(z, dtype=float).ravel()

    def legs_difference(self, q_phys: np.ndarray) -> np.ndarray:
        """z = (dk, dh): half the left-minus-right knee and hip angles (the DS Newton's start)."""
        legs = self.kin.legs
        q = np.asarray(q_phys, dtype=float)
        return 0.5 * np.array([q[legs["left"][1]] - q[legs["right"][1]], q[legs["left"][2]] - q[legs["right"][2]]])

    def equilibrium(self, mode: str, q_d_phys: np.ndarray, K1: np.ndarray | None = None,
                    ds_reference: str = "average") -> np.ndarray:
        """The closed loop's equilibrium in the mode's coordinates, (q_d, theta_eq, 0, 0) with
        q_d = E^+ q_d,phys and theta_d of eqs. (10)/(14) from the generated ``theta_d``.

        In DS with ``ds_configuration="contacts"`` each motor's spring acts on its own leg, so
        the motors also carry the legs' difference d = q_d,phys - E q_d (gains K1 needed):
        theta_eq = theta_d + gamma E_m^+ d, gamma = 1 for the per-leg reference and
        P / (P + V K1) for the averaged one (the springs then hold the rest of d)."""
        E = self.model.embedding(mode)
        q_d_phys = np.asarray(q_d_phys, dtype=float)
        q_d = np.linalg.pinv(E) @ q_d_phys
        theta = np.asarray(self.artifacts.function(mode, "theta_d")(q_d)).ravel()
        if mode == "ds" and self.options.ds_configuration == "contacts":
            m = self.model.mode(mode)
            if K1 is None:
                raise OptionError("Plant.equilibrium: DS with the legs' difference needs the gains K1")
            rho = 1.0 if ds_reference == "per_leg" else 0.0
            gamma = (m.P + m.V * K1 * rho) / (m.P + m.V * K1)
            d = q_d_phys - E @ q_d
            theta = theta + gamma * (np.linalg.pinv(self.model.motor_embedding(mode)) @ d)
        return np.concatenate([q_d, theta, np.zeros(len(q_d)), np.zeros(len(theta))])
