"""One mode's closed loop along a reference, on floats and rigorously on boxes (issue 14).

The model is the paper's compliant dynamics, eqs. (1)-(4), in one contact mode (the support foot
held: the chain of :mod:`hybridwalk.model.modes`), in closed loop with the PDD law with gravity
compensation at the reference, eqs. (7)-(8) and (11)-(12) (q* = q_d), **without** voltage
saturation (the caller encloses u over its boxes, :meth:`ModeLoop.voltage`):

    y = (q, delta, q', delta'),  delta = theta - S q (the spring deflections),  q'' = M(q)^-1 b(y),
    b(y)    = tau_g(q) - N q' - C(q, q') q' + S^T P delta,
    theta'' = (V u - D theta' - P delta) / J,     delta'' = theta'' - S q'',
    u       = K1 (S q_d - theta) - K2 theta' - K3 S q' + u_gc(q_d),  theta = S q + delta.

The state is y, not the generated functions' x = (q, theta, q', theta') = (q, S q + delta, ...)
(:func:`to_deflections`): on a box the spring torque P delta is then the deflection's own
interval, where P (S q - theta) from independent intervals of q and theta would be wider by the
ratio of the angle's width to the deflection's (about 80 on COMAN, and the second derivatives a
thousand times wider than their variation).

M, C, tau_g and u are the generated CasADi functions of the derivation (one source for every
stage); b, u and theta'' are assembled from them as SX expressions, and their derivatives come
from CasADi's algorithmic differentiation. Only q'' needs a linear solve, and it is never formed
symbolically (a symbolic solve replayed on intervals loses everything to dependency: the
generated ``forward_dynamics`` encloses at width 21 over a box of 1e-8). Instead, with the
residual r(x, a) = b(x) - M(q) a (q'' is the a with r = 0):

    dq''/dx   = M^-1 G,        G = dr/dx (at a = q''),
    d2q''/dx_j dx = M^-1 T_j,  T_j = dG/dx_j + (dG/da) Y e_j - (dM/dx_j) Y,  Y = dq''/dx,

(differentiate M Y = G along x_j). On floats the solves are numpy's; on boxes each is the
preconditioned enclosure :func:`hybridwalk.bounds.linear.solve_enclosure` (Krawczyk's operator in norm form), and the
SX programs are replayed on intervals (:class:`hybridwalk.bounds.casadi_interval.IntervalFunction`).
Everything on boxes contains the exact value for every point of the box.

The ground's reaction on the held foot and its centre of pressure
(:meth:`ModeLoop.support_reaction`: Newton for the chain, the ankle torque of eq. (1) and the
foot's moment balance; its docstring states the model's assumptions) are enclosed over boxes the
same way, in centred form.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from hybridwalk.bounds.casadi_interval import IntervalFunction
from hybridwalk.bounds.interval import Interval, down, up
from hybridwalk.bounds.linear import solve_enclosure
from hybridwalk.bounds.spectral import matmul
from hybridwalk.model.feet import foot_geometry, foot_path
from hybridwalk.tube.nominal import HermiteNominal
from hybridwalk.walk.controller import mode_feedforward
from hybridwalk.walk.plant import swing_sole_points

__all__ = ["ModeLoop", "centre_of_pressure", "lead", "trail", "transposed", "to_deflections", "from_deflections"]


def to_deflections(x: np.ndarray, S: np.ndarray) -> np.ndarray:
    """y = (q, theta - S q, q', theta' - S q') of states x = (q, theta, q', theta') (..., dim)."""
    n, m = S.shape[1], S.shape[0]
    q, theta, dq, dtheta = x[..., :n], x[..., n:n + m], x[..., n + m:2 * n + m], x[..., 2 * n + m:]
    return np.concatenate([q, theta - q @ S.T, dq, dtheta - dq @ S.T], axis=-1)


def from_deflections(y: np.ndarray, S: np.ndarray) -> np.ndarray:
    """x = (q, S q + delta, q', S q' + delta') of states y (..., dim): :func:`to_deflections` undone."""
    n, m = S.shape[1], S.shape[0]
    q, delta, dq, ddelta = y[..., :n], y[..., n:n + m], y[..., n + m:2 * n + m], y[..., 2 * n + m:]
    return np.concatenate([q, delta + q @ S.T, dq, ddelta + dq @ S.T], axis=-1)


def lead(X: Interval) -> Interval:
    """The trailing batch axis of an :class:`IntervalFunction` output (rows, cols, N) moved to the
    front, (N, rows, cols), for batched matrix products."""
    return Interval(np.moveaxis(X.lo, -1, 0), np.moveaxis(X.hi, -1, 0))


def trail(X: Interval) -> Interval:
    """The inverse of :func:`lead` for vectors: (N, n) -> (n, N)."""
    return Interval(np.moveaxis(X.lo, 0, -1), np.moveaxis(X.hi, 0, -1))


def transposed(X: Interval) -> Interval:
    """X^T for a batch of interval matrices (N, r, c) -> (N, c, r)."""
    return Interval(np.swapaxes(X.lo, 1, 2), np.swapaxes(X.hi, 1, 2))


class ModeLoop:
    """The closed loop of one mode (module docstring) with the gains ``K1, K2, K3`` of the mode.

    ``artifacts``: the generated functions (:func:`hybridwalk.walk.artifacts.open_artifacts`);
    ``mode``: a :class:`hybridwalk.model.chain.Mode` (P, J, D, V, N, S); ``reference``: q_d(t) in
    the mode's coordinates, a :class:`hybridwalk.tube.nominal.HermiteNominal` (the float
    :meth:`f` only; the box methods take q_d enclosures directly); ``feedforward``: the law's
    reference-rate feedforward (:func:`hybridwalk.walk.controller.mode_feedforward`; "none": the
    paper's law), a term u_ff(q_d, q_d') of the reference alone that :meth:`voltage` adds: the
    sampled law's only (the continuous law's :meth:`rhs` is the paper's, and refuses one)."""

    def __init__(self, artifacts, mode, gains, reference: HermiteNominal | None = None,
                 feedforward: str = "none") -> None:
        name = mode.name
        self._made_of = (artifacts.model, artifacts.directory, mode, gains, reference, feedforward)
        self.feedforward = feedforward
        self._ff = mode_feedforward(artifacts, mode, gains, feedforward)
        n, m = len(mode.links), mode.n_drives
        self.n, self.m, self.dim = n, m, 2 * (n + m)
        self.reference = reference
        self.S = np.asarray(mode.S, float)
        P, J, D, V, N, S = (np.asarray(v, float) for v in (mode.P, mode.J, mode.D, mode.V, mode.N, mode.S))
        x, a, qd = ca.SX.sym("y", self.dim), ca.SX.sym("a", n), ca.SX.sym("q_d", n)
        Yv, Rv = ca.SX.sym("Y", n * self.dim), ca.SX.sym("R", n * n)     # column-major
        Y, R = ca.reshape(Yv, n, self.dim), ca.reshape(Rv, n, n)
        q, delta, dq, ddelta = x[:n], x[n:n + m], x[n + m:2 * n + m], x[2 * n + m:]
        theta, dtheta = ca.mtimes(ca.DM(S), q) + delta, ca.mtimes(ca.DM(S), dq) + ddelta
        MR = ca.mtimes(artifacts.function(name, "mass_matrix")(q), R)
        b = (artifacts.function(name, "tau_g")(q) - ca.DM(N) * dq
             - ca.mtimes(artifacts.function(name, "coriolis")(q, dq), dq) + ca.mtimes(ca.DM(S).T, ca.DM(P) * delta))
        u = artifacts.function(name, "control")(qd, q, theta, dq, dtheta, gains.K1, gains.K2, gains.K3)
        ddtheta = (ca.DM(V) * u - ca.DM(D) * dtheta - ca.DM(P) * delta) / ca.DM(J)
        G = ca.jacobian(b - ca.mtimes(MR, a), x)
        T = (ca.jacobian(ca.vec(G), x) + ca.mtimes(ca.jacobian(ca.vec(G), a), Y)
             - ca.jacobian(ca.vec(ca.mtimes(MR, Y)), x))
        self._mb = ca.Function("mb", [x, Rv], [MR, b])
        self._motor = ca.Function("motor", [x, qd], [ddtheta, ca.jacobian(ddtheta, x), ca.jacobian(ddtheta, qd)])
        v = ca.SX.sym("v", n)                                           # d2 theta''/dq_d2 [v, v]
        self._motor2 = ca.Function("motor2", [x, qd, v],
                                   [ca.mtimes(ca.jacobian(ca.mtimes(ca.jacobian(ddtheta, qd), v), qd), v)])
        self._G = ca.Function("G", [x, a, Rv], [G])
        self._T = ca.Function("T", [x, a, Yv, Rv], [T])
        self._u = ca.Function("u", [x, qd], [u])
        # the sampled law between samples: theta'' under a held voltage, and u = L y + u(0, q_d)
        # affine in y (eqs. (7), (11)), so that u(y) - u(y_nom) = L (y - y_nom) exactly
        uh = ca.SX.sym("u", m)
        self._held = ca.Function("held", [x, uh], [(ca.DM(V) * uh - ca.DM(D) * dtheta - ca.DM(P) * delta) / ca.DM(J)])
        du = ca.jacobian(u, x)
        if ca.depends_on(du, ca.vertcat(x, qd)):
            raise ValueError(f"ModeLoop: the control law of mode {name} is not affine in the state")
        self.L = np.array(ca.Function("L", [x, qd], [du])(np.zeros(self.dim), np.zeros(n)))   # (m, dim)
        self.B = np.zeros((self.dim, m))                                 # d f / d u: the delta'' rows, V / J
        self.B[2 * n + m:] = np.diag(V / J)
        Bi = Interval.of(V) / Interval.of(J)                            # the exact V / J, enclosed
        self.B_box = Interval(np.zeros((self.dim, m)), np.zeros((self.dim, m)))
        self.B_box.lo[2 * n + m:], self.B_box.hi[2 * n + m:] = np.diag(Bi.lo), np.diag(Bi.hi)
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
        self.foot = foot_geometry(artifacts.model) if foot_path(artifacts.model) is not None else None
        sole = 0.0 if self.foot is None else self.foot.sole_height
        ankle = ca.mtimes(ca.DM(S).T, ca.DM(P) * delta)[0] - float(N[0]) * dq[0]
        moment = m_foot * g * float(-mode.links[-1].com_across) - ankle - sole * force[0]
        reaction = ca.vertcat(force, moment)
        self._force = ca.Function("force", [x, a, Rv], [reaction])
        # its y-derivative with q'' = R a~, dq''/dy = R Y~: d/dy = d/dx + (d/da~) Y~ (the centred form)
        self._force_jac = ca.Function("force_jac", [x, a, Yv, Rv],
                                      [ca.jacobian(reaction, x) + ca.mtimes(ca.jacobian(reaction, a), Y)])
        # the swing foot's ankle and its heel and toe heights above the floor (:meth:`swing_height`)
        ankle_s, _, soles = (None, None, []) if self.foot is None else swing_sole_points(artifacts, mode, self.foot, q)
        self._sole = ca.Function("sole", [x], [ca.vertcat(*[p[1] for p in soles]) if soles else ca.DM.zeros(0)])
        # the lever rule's inputs (:meth:`lever_share`): the swing ankle's x, the robot's centre of mass as the plant's
        self.mass = m_total = m_chain + m_foot
        self.weight = m_total * g
        robot = ((m_chain * artifacts.function(name, "com_position")(q)
                  + m_foot * ca.DM([-mode.links[-1].com_across, -mode.links[-1].com_along])) / m_total)
        swing = [] if self.foot is None else [ankle_s[0], robot[0], robot[1]]
        self._swing = ca.Function("swing", [x], [ca.vertcat(*swing) if swing else ca.DM.zeros(0)])
        # the x-Jacobians of M R, b and G for their centred forms (:meth:`_centred`)
        mb_dx = ca.Function("mb_dx", [x, Rv], [ca.jacobian(ca.vec(MR), x), ca.jacobian(b, x)])
        G_dx = ca.Function("G_dx", [x, a, Rv], [ca.jacobian(ca.vec(G), x)])
        self._boxes = {k: IntervalFunction(f) for k, f in
                       (("mb", self._mb), ("motor", self._motor), ("motor2", self._motor2), ("held", self._held), ("G", self._G), ("T", self._T), ("u", self._u),
                        ("force", self._force), ("force_jac", self._force_jac), ("mb_dx", mb_dx), ("G_dx", G_dx),
                        ("ff", self._ff), ("sole", self._sole), ("swing", self._swing))}
        self._eye = np.eye(n).reshape(-1, 1, order="F")

    def __reduce__(self):
        """Pickled as what it is made of (the CasADi programs are rebuilt from the generated files,
        re-checked against their manifest), for worker processes."""
        return (_rebuilt_loop, self._made_of)

    # -- floats -------------------------------------------------------------------------------
    def _ones(self, x: np.ndarray) -> np.ndarray:
        """R = I (the float paths solve with M itself) for N columns."""
        return np.repeat(self._eye, x.shape[1], axis=1)

    def _float(self, key: str, *args: np.ndarray) -> list[np.ndarray]:
        """The SX function ``key`` on float columns (rows, N): each output as (N, rows, cols)."""
        N = args[0].shape[1]
        outs = getattr(self, "_" + key).map(N)(*args)
        outs = outs if isinstance(outs, (list, tuple)) else [outs]
        return [np.stack(np.split(np.array(o), N, axis=1)) for o in outs]

    def _qdd_float(self, x: np.ndarray) -> np.ndarray:
        M, b = self._float("mb", x, self._ones(x))
        return np.linalg.solve(M, b)[..., 0]                      # (N, n)

    def rhs(self, x, qd):
        """x' at states x and references q_d under the continuous law (the paper's: no
        feedforward): floats (dim,) / (dim, N), or boxes (Interval, (dim, N))."""
        if self.feedforward != "none":
            raise ValueError("ModeLoop.rhs: the continuous law is the paper's; a feedforward is the sampled law's")
        return self._rhs(x, qd, "motor")

    def rhs_held(self, x, u):
        """x' at states x under held voltages u (m,) / (m, N) (the sampled law between two
        samples): floats, or boxes (Interval)."""
        return self._rhs(x, u, "held")

    def _rhs(self, x, v, key: str):
        """x' with theta'' from the program ``key`` of (x, v): "motor" (v = q_d) or "held" (v = u)."""
        n, m = self.n, self.m
        if isinstance(x, Interval) or isinstance(v, Interval):
            X, V = (a if isinstance(a, Interval) else Interval.of(a) for a in (x, v))
            R, _, _, a = self._accelerations(X)
            qdd = matmul(R, a[..., None])[..., 0]
            ddtheta = self._boxes[key](X, V)[0][:, 0]
            return _stack([X[n + m:], trail(qdd), ddtheta - trail(matmul(self.S, qdd[..., None])[..., 0])])
        x2 = np.atleast_2d(np.asarray(x, float).T).T
        v2 = np.atleast_2d(np.asarray(v, float).T).T
        v2 = np.ascontiguousarray(np.broadcast_to(v2, (v2.shape[0], x2.shape[1])))
        ddq = self._qdd_float(x2).T
        ddtheta = self._float(key, x2, v2)[0][..., 0].T
        out = np.concatenate([x2[n + m:], ddq, ddtheta - self.S @ ddq])
        return out if np.ndim(x) == 2 else out[:, 0]

    def f(self, t, x):
        """x' = f(t, x) on floats along the reference (for the nominal trajectory)."""
        qd = self.reference(np.atleast_1d(t)).T
        return self.rhs(x, qd if np.ndim(x) == 2 else qd[:, 0])

    def jacobian_float(self, x: np.ndarray) -> np.ndarray:
        """df/dx at float states x (dim, N): (N, dim, dim)."""
        n, m = self.n, self.m
        qdd = self._qdd_float(x)
        M, _ = self._float("mb", x, self._ones(x))
        G = self._float("G", x, np.ascontiguousarray(qdd.T), self._ones(x))[0]
        out = np.zeros((x.shape[1], self.dim, self.dim))
        out[:, :n + m, n + m:] = np.eye(n + m)
        Y = np.linalg.solve(M, G)
        out[:, n + m:2 * n + m] = Y
        out[:, 2 * n + m:] = self._float("motor", x, np.zeros((n, x.shape[1])))[1] - self.S @ Y
        return out

    # -- boxes ---------------------------------------------------------------------------------
    def _accelerations(self, X: Interval) -> tuple[np.ndarray, Interval, Interval, Interval]:
        """(R, R as the programs' input, [M R], a~) over the boxes X (dim, N): R = M(mid X)^-1
        (floats, (N, n, n)) and q'' = R a~ with a~ solving (M R) a~ = b. M R is near the identity
        over a narrow box, so a~ is enclosed about as tightly as b, while q'' as a box of its own
        would lose the correlation of its components (the spring-mass modes) in every later
        product."""
        mid = X.mid_rad()[0]
        R = np.linalg.inv(self._float("mb", mid, self._ones(mid))[0])
        Rv = Interval.of(np.moveaxis(np.swapaxes(R, 1, 2).reshape(R.shape[0], -1), 0, -1))
        MR, b = self._centred("mb", X, Rv)
        MR = lead(MR)
        return R, Rv, MR, solve_enclosure(MR, lead(b))[..., 0]

    def _centred(self, key: str, X: Interval, *rest: Interval) -> tuple[Interval, ...]:
        """The outputs of the program ``key`` over the boxes X (dim, N) (its other inputs ``rest``
        as given), each the intersection of the program replayed on X and its centred (mean value)
        form F(c) + (dF/dx over X) (X - c), c the float midpoints (row by row, the mean value
        theorem puts the Jacobian's argument on the segment [c, x] in X). The replay forgets that
        the entries of M R move together (over a box of 1e-4 its width is ten times the variation);
        the centred form keeps the first-order correlation and loses only second order. The
        Jacobians are the programs ``key + "_dx"`` (outputs (rows * cols, dim, N), column-major)."""
        if np.array_equal(X.lo, X.hi):                                           # a point: nothing to centre
            return self._boxes[key](X, *rest)
        mid, step = _offsets(X)
        c = Interval.of(mid)
        out = []
        for naive, at_c, J in zip(self._boxes[key](X, *rest), self._boxes[key](c, *rest),
                                  self._boxes[key + "_dx"](X, *rest)):
            rows, cols, N = naive.shape
            move = matmul(lead(J), step)[..., 0]                                # (N, rows * cols)
            move = Interval(*(np.moveaxis(v, 0, -1).reshape(rows, cols, N, order="F") for v in (move.lo, move.hi)))
            centred = at_c + move
            out.append(_meet(naive, centred))
        return tuple(out)

    def preconditioned(self, X: Interval) -> tuple[np.ndarray, Interval, Interval, Interval, Interval]:
        """(R, R as the programs' input, [M R], a~, Y~) over the boxes X: :meth:`_accelerations`
        and dq''/dy = R Y~ with (M R) Y~ = G~ (G~ the y-Jacobian of b - (M R) a~), enclosed as
        tightly as G~. One evaluation serves :meth:`second_factored` and :meth:`support_reaction`
        over the same boxes (``pre=``)."""
        R, Rv, MR, a = self._accelerations(X)
        G = lead(self._centred("G", X, trail(a), Rv)[0])
        return R, Rv, MR, a, solve_enclosure(MR, G)

    def jacobian(self, X: Interval, pre: tuple | None = None) -> Interval:
        """df/dy over the boxes X (dim, N): (N, dim, dim). It depends on y only (q_d enters f
        through u alone, :meth:`dfdqd`); ``pre``: :meth:`preconditioned` of the same boxes."""
        R, _, _, _, Yt = self.preconditioned(X) if pre is None else pre
        return self._assemble(X, matmul(R, Yt))

    def held_jacobian(self, X: Interval, pre: tuple | None = None) -> Interval:
        """df/dy under a held voltage (the sampled law between samples) over the boxes X:
        :meth:`jacobian` minus B L, the law's own part (N, dim, dim)."""
        return self.jacobian(X, pre) - matmul(self.B_box, self.L)

    def _assemble(self, X: Interval, Y: Interval) -> Interval:
        n, m = self.n, self.m
        N = Y.shape[0]
        lo, hi = np.zeros((N, self.dim, self.dim)), np.zeros((N, self.dim, self.dim))
        lo[:, :n + m, n + m:] = hi[:, :n + m, n + m:] = np.eye(n + m)
        lo[:, n + m:2 * n + m], hi[:, n + m:2 * n + m] = Y.lo, Y.hi
        motor = lead(self._boxes["motor"](X, Interval.of(np.zeros((n, N))))[1]) - matmul(self.S, Y)
        lo[:, 2 * n + m:], hi[:, 2 * n + m:] = motor.lo, motor.hi
        return Interval(lo, hi)

    def dfdqd(self, QD):
        """df/dq_d over boxes of q_d (Interval (n, N)) or at float q_d (n, N): (N, dim, n). Only
        the theta'' rows are nonzero (u sees q_d through K1 S q_d and u_gc(q_d))."""
        box = isinstance(QD, Interval)
        N = QD.shape[1]
        x0 = np.zeros((self.dim, N))
        part = lead(self._boxes["motor"](Interval.of(x0), QD)[2]) if box else self._float("motor", x0, QD)[2]
        lo = np.zeros((N, self.dim, self.n))
        hi = lo.copy()
        r = slice(2 * self.n + self.m, None)
        lo[:, r], hi[:, r] = (part.lo, part.hi) if box else (part, part)
        return Interval(lo, hi) if box else lo

    def dfdqd2(self, QD: Interval, V: Interval) -> Interval:
        """(d2 f/dq_d2)[v, v] over boxes of q_d and v (Interval (n, N)): (dim, N), nonzero in the
        theta'' rows only (u_gc(q_d) is the one term of f nonlinear in q_d)."""
        N = QD.shape[1]
        part = self._boxes["motor2"](Interval.of(np.zeros((self.dim, N))), QD, V)[0][:, 0]
        zero = np.zeros((2 * self.n + self.m, N))
        return _stack([Interval.of(zero), part])

    def second_factored(self, X: Interval, pre: tuple | None = None) -> tuple[np.ndarray, Interval]:
        """(R, Z~) over the boxes X (dim, N): the second derivatives d(df/dy)/dy_j have q'' rows
        R Z~_j and delta'' rows -S R Z~_j (the other rows of f are affine in y), with R (N, n, n)
        floats and Z~ (N, dim_j, n, dim) solving (M R) Z~_j = T~_j (module docstring, with q'' =
        R a~, dq''/dy = R Y~: T~_j = dG~/dy_j + (dG~/da~) Y~ e_j - (d(M R)/dy_j) Y~); ``pre``:
        :meth:`preconditioned` of the same boxes, when already at hand."""
        n, d = self.n, self.dim
        R, Rv, MR, a, Yt = self.preconditioned(X) if pre is None else pre
        N = Yt.shape[0]
        vec = lambda A: np.moveaxis(np.swapaxes(A, 1, 2).reshape(N, -1), 0, -1)  # noqa: E731  column-major
        T = lead(self._boxes["T"](X, trail(a), Interval(vec(Yt.lo), vec(Yt.hi)), Rv)[0])   # (N, d*n, d_j)
        order = lambda A: A.reshape(N, d, n, d).transpose(0, 2, 3, 1).reshape(N, n, d * d)  # noqa: E731
        Z = solve_enclosure(MR, Interval(order(T.lo), order(T.hi)))                         # (N, n, d_j*d)
        back = lambda A: A.reshape(N, n, d, d).transpose(0, 2, 1, 3)  # noqa: E731        (N, j, i, l)
        return R, Interval(back(Z.lo), back(Z.hi))

    def jacobian_and_second(self, X: Interval) -> tuple[Interval, Interval]:
        """(df/dy (N, dim, dim), d(df/dy)/dy_j (N, dim_j, dim, dim)) over the boxes X, assembled
        from :meth:`second_factored` (for tests and small uses; the funnel keeps the factors)."""
        n, m, d = self.n, self.m, self.dim
        pre = self.preconditioned(X)
        R, Z = self.second_factored(X, pre)
        RZ = matmul(R[:, None], Z)
        SRZ = matmul(self.S, RZ)
        N = R.shape[0]
        lo, hi = np.zeros((N, d, d, d)), np.zeros((N, d, d, d))
        lo[:, :, n + m:2 * n + m], hi[:, :, n + m:2 * n + m] = RZ.lo, RZ.hi
        lo[:, :, 2 * n + m:], hi[:, :, 2 * n + m:] = -SRZ.hi, -SRZ.lo
        return self._assemble(X, matmul(R, pre[4])), Interval(lo, hi)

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
        mid, dy = _offsets(X)                                                                   # dy: (N, dim, 1)
        _, Rc, _, ac = self._accelerations(Interval.of(mid))
        at_mid = self._boxes["force"](Interval.of(mid), trail(ac), Rc)[0][:, 0]                # (3, N)
        vec = lambda A: np.moveaxis(np.swapaxes(A, 1, 2).reshape(N, -1), 0, -1)  # noqa: E731  column-major
        J = lead(self._boxes["force_jac"](X, trail(a), Interval(vec(Yt.lo), vec(Yt.hi)), Rv)[0])  # (N, 3, dim)
        step = matmul(J, dy)[..., 0]                                                            # (N, 3)
        reaction = _meet(self._boxes["force"](X, trail(a), Rv)[0][:, 0], at_mid + trail(step))
        p = centre_of_pressure(reaction)
        proved = reaction.lo[1] > 0
        if not np.any(proved):
            return reaction, p
        where = lambda v, other: Interval(np.where(proved, v.lo, other), np.where(proved, v.hi, other))  # noqa: E731
        grad = (J[:, 2] - J[:, 1] * where(p, 0.0)[:, None]) / where(reaction[1], 1.0)[:, None]      # (N, dim)
        step = matmul(grad[:, None, :], dy)[:, 0, 0]
        centred = where(centre_of_pressure(at_mid), 0.0) + step
        return reaction, _meet(p, Interval(np.where(proved, centred.lo, -np.inf), np.where(proved, centred.hi, np.inf)))

    def support_force(self, X: Interval, pre: tuple | None = None) -> Interval:
        """(F_x, F_z) of :meth:`support_reaction` over the boxes X: shape (2, N)."""
        return self.support_reaction(X, pre)[0][:2]

    def swing_height(self, X: Interval) -> Interval:
        """The swing foot's lowest point (the lower of heel and toe: the chain plant's swing sole
        height) above the floor over boxes X (dim, N) (m, outward rounded;
        :func:`hybridwalk.walk.plant.swing_sole_points`): (N,); (-inf, inf) without a foot table."""
        if self.foot is None:
            return Interval(np.full(X.shape[1], -np.inf), np.full(X.shape[1], np.inf))
        h = self._boxes["sole"](X)[0][:, 0]
        return Interval(h.lo.min(axis=0), h.hi.min(axis=0))

    def lever_share(self, X: Interval, reaction: Interval) -> Interval:
        """The chain plant's lever-rule share of the swing foot (:mod:`hybridwalk.walk.plant`),
        clip((x_zmp - x_a) / (x_s - x_a), 0, 1) with x_a the support ankle, x_s the swing ankle and
        x_zmp - x_a = G_x - (h + G_z) F_x / F_z (G the robot's centre of mass relative to the support
        ankle, h the sole height, (F_x, F_z) of :meth:`support_reaction`, ``reaction``), over boxes X
        (dim, N): (N,), [0, 1] where F_z > 1e-6 m g or |x_s - x_a| > 1e-6 m is not proved (the
        plant's ZMP is then G_x, or it shares half) or without a foot table."""
        N = X.shape[1]
        if self.foot is None:
            return Interval(np.zeros(N), np.ones(N))
        g = self._boxes["swing"](X)[0][:, 0]                                     # (3, N): x_s, G_x, G_z
        span, Fx, Fz = g[0], reaction[0], reaction[1]
        ok = (Fz.lo > 1e-6 * self.mass) & ((span.lo > 1e-6) | (span.hi < -1e-6))
        safe = lambda v: Interval(np.where(ok, v.lo, 1.0), np.where(ok, v.hi, 1.0))  # noqa: E731
        r = (g[1] - (g[2] + self.foot.sole_height) * Fx / safe(Fz)) / safe(span)
        return Interval(np.where(ok, np.clip(r.lo, 0.0, 1.0), 0.0), np.where(ok, np.clip(r.hi, 0.0, 1.0), 1.0))

    def voltage(self, X, QD, DQD=None):
        """u (eqs. (7), (11)) over boxes (Interval (m, N)) or at float states, plus the feedforward
        u_ff(q_d, q_d') at the reference rates ``DQD`` (required with a feedforward)."""
        if self.feedforward != "none" and DQD is None:
            raise ValueError(f"ModeLoop.voltage: the {self.feedforward!r} feedforward needs the reference rates")
        if isinstance(X, Interval) or isinstance(QD, Interval) or isinstance(DQD, Interval):
            u = self._boxes["u"](X, QD)[0][:, 0]
            return u if self.feedforward == "none" else u + self._boxes["ff"](QD, DQD)[0][:, 0]
        cols = [np.atleast_2d(np.asarray(v, float).T).T for v in (X, QD)]
        u = self._float("u", *cols)[0][..., 0].T
        if self.feedforward != "none":
            u = u + self._float("ff", cols[1], np.atleast_2d(np.asarray(DQD, float).T).T)[0][..., 0].T
        return u


def _offsets(X: Interval) -> tuple[np.ndarray, Interval]:
    """(c, X - c) of the boxes X (dim, N) for a centred form: c the float midpoints (dim, N), the
    offsets outward rounded as columns (N, dim, 1)."""
    mid = X.mid_rad()[0]
    return mid, Interval(down(X.lo - mid).T[..., None], up(X.hi - mid).T[..., None])


def _meet(A: Interval, B: Interval) -> Interval:
    """The intersection of two enclosures of the same values."""
    return Interval(np.maximum(A.lo, B.lo), np.minimum(A.hi, B.hi))


def centre_of_pressure(reaction: Interval) -> Interval:
    """The centre of pressure's x relative to the support ankle, p = (F_z p) / F_z, of
    :meth:`ModeLoop.support_reaction` over boxes (outward rounded; (-inf, inf) where F_z is not
    proved positive): shape (N,)."""
    Fz, moment = reaction[1], reaction[2]
    proved = Fz.lo > 0
    safe = Interval(np.where(proved, Fz.lo, 1.0), np.where(proved, Fz.hi, 1.0))
    p = moment / safe
    return Interval(np.where(proved, p.lo, -np.inf), np.where(proved, p.hi, np.inf))


def _rebuilt_loop(model, directory, mode, gains, reference, feedforward) -> ModeLoop:
    from hybridwalk.walk.artifacts import open_artifacts
    return ModeLoop(open_artifacts(model, directory), mode, gains, reference, feedforward)


def _stack(parts: list[Interval]) -> Interval:
    return Interval(np.concatenate([p.lo for p in parts]), np.concatenate([p.hi for p in parts]))
