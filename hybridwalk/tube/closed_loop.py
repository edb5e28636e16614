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
from hybridwalk.bounds.interval import Interval
from hybridwalk.bounds.linear import solve_enclosure
from hybridwalk.bounds.spectral import matmul
from hybridwalk.tube.batches import lead, meet, offsets, stacked, trail, transposed
from hybridwalk.tube.nominal import HermiteNominal
from hybridwalk.tube.reactions import GroundReactions, centre_of_pressure
from hybridwalk.walk.controller import mode_feedforward
from hybridwalk.walk.kinematics import WorldKinematics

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





class ModeLoop(GroundReactions):
    """The closed loop of one mode (module docstring) with the gains ``K1, K2, K3`` of the mode.

    ``artifacts``: the generated functions (:func:`hybridwalk.walk.artifacts.open_artifacts`);
    ``mode``: a :class:`hybridwalk.model.chain.Mode` (P, J, D, V, N, S); ``reference``: q_d(t) in
    the mode's coordinates, a :class:`hybridwalk.tube.nominal.HermiteNominal` (the float
    :meth:`f` only; the box methods take q_d enclosures directly); ``feedforward``: the law's
    reference-rate feedforward (:func:`hybridwalk.walk.controller.mode_feedforward`; "none": the
    paper's law), a term u_ff(q_d, q_d') of the reference alone that :meth:`voltage` adds: the
    sampled law's only (the continuous law's :meth:`rhs` is the paper's, and refuses one).

    In double support (two drives per joint) the model is the chain plant's (:mod:`hybridwalk.walk.plant`):
    the DS model, eqs. (3)-(4), with each motor's spring on its own leg, theta'' gaining
    (P / J) E_m^+ d(q) (the legs' difference d about their average q for both feet flat and
    ``span`` = x_L - x_R apart, :meth:`hybridwalk.walk.kinematics.WorldKinematics.ds_spring_shift`;
    a pair (lo, hi) for every span between: the box methods hold for all of them, the float ones
    are at the midpoint,
    continuous in time where the plant holds it over each 1 ms step); the spring torque on the
    joints, S^T P E_m^+ d, is zero, so eq. (3) keeps its form. That term is the one part of theta''
    that is not affine in y (:meth:`motor_second`). With ``span_in_state`` the span is instead the
    state's last coordinate, constant in time (y' = 0 there): solutions with different spans (the
    swing foot welded where each one switched) are then one funnel's, the span's spread a part of
    its ellipsoid, where an interval ``span`` would act on every solution as an unknown forcing;
    ``span`` is then the range it may take (the support polygon's, :meth:`cop_limits`)."""

    def __init__(self, artifacts, mode, gains, reference: HermiteNominal | None = None,
                 feedforward: str = "none", span: float | tuple[float, float] | None = None,
                 span_in_state: bool = False) -> None:
        name = mode.name
        self._made_of = (artifacts.model, artifacts.directory, mode, gains, reference, feedforward, span, span_in_state)
        lo, hi = (None, None) if span is None else (span, span) if np.ndim(span) == 0 else span
        self.span_box = None if span is None else Interval.of(np.array([float(lo)]), np.array([float(hi)]))
        self.span = None if span is None else float(0.5 * (float(lo) + float(hi)))
        self.feedforward = feedforward
        self._ff = mode_feedforward(artifacts, mode, gains, feedforward)
        n, m = len(mode.links), mode.n_drives
        self.n_const = 1 if span_in_state else 0                        # constant coordinates after delta'
        self.core = core = 2 * (n + m)
        self.n, self.m, self.dim = n, m, core + self.n_const
        self.reference = reference
        self.S = np.asarray(mode.S, float)
        P, J, D, V, N, S = (np.asarray(v, float) for v in (mode.P, mode.J, mode.D, mode.V, mode.N, mode.S))
        x, a, qd = ca.SX.sym("y", self.dim), ca.SX.sym("a", n), ca.SX.sym("q_d", n)
        Yv, Rv = ca.SX.sym("Y", n * self.dim), ca.SX.sym("R", n * n)     # column-major
        Y, R = ca.reshape(Yv, n, self.dim), ca.reshape(Rv, n, n)
        q, delta, dq, ddelta = x[:n], x[n:n + m], x[n + m:2 * n + m], x[2 * n + m:core]
        theta, dtheta = ca.mtimes(ca.DM(S), q) + delta, ca.mtimes(ca.DM(S), dq) + ddelta
        MR = ca.mtimes(artifacts.function(name, "mass_matrix")(q), R)
        b = (artifacts.function(name, "tau_g")(q) - ca.DM(N) * dq
             - ca.mtimes(artifacts.function(name, "coriolis")(q, dq), dq) + ca.mtimes(ca.DM(S).T, ca.DM(P) * delta))
        u = artifacts.function(name, "control")(qd, q, theta, dq, dtheta, gains.K1, gains.K2, gains.K3)
        ddtheta = (ca.DM(V) * u - ca.DM(D) * dtheta - ca.DM(P) * delta) / ca.DM(J)
        self._shift = None                                              # theta'' += (P / J) E_m^+ d(q) in DS
        if m != n:
            if self.span is None or not np.isfinite(self.span) or not self.span_box.lo[0] <= self.span_box.hi[0]:
                raise ValueError(f"ModeLoop: the double-support mode {name} needs the feet's span (m)")
            sp = ca.SX.sym("span")                                      # (unused with span_in_state)
            shift = ca.DM(P / J) * WorldKinematics(artifacts).ds_spring_shift(q, x[core] if span_in_state else sp)
            self._shift = ca.Function("shift", [x, sp], [shift, ca.jacobian(shift, x),
                                                     ca.jacobian(ca.vec(ca.jacobian(shift, x)), x)])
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
        self.B[2 * n + m:core] = np.diag(V / J)
        Bi = Interval.of(V) / Interval.of(J)                            # the exact V / J, enclosed
        self.B_box = Interval(np.zeros((self.dim, m)), np.zeros((self.dim, m)))
        self.B_box.lo[2 * n + m:core], self.B_box.hi[2 * n + m:core] = np.diag(Bi.lo), np.diag(Bi.hi)
        programs = self._ground_programs(artifacts, mode, x, a, Yv, Rv, R, Y)
        # the x-Jacobians of M R, b and G for their centred forms (:meth:`_centred`)
        mb_dx = ca.Function("mb_dx", [x, Rv], [ca.jacobian(ca.vec(MR), x), ca.jacobian(b, x)])
        G_dx = ca.Function("G_dx", [x, a, Rv], [ca.jacobian(ca.vec(G), x)])
        self._boxes = {k: IntervalFunction(f) for k, f in
                       (("mb", self._mb), ("motor", self._motor), ("motor2", self._motor2), ("held", self._held), ("G", self._G), ("T", self._T), ("u", self._u),
                        ("mb_dx", mb_dx), ("G_dx", G_dx),
                        ("ff", self._ff), *programs.items())}
        if self._shift is not None:
            self._boxes["shift"] = IntervalFunction(self._shift)
        self._eye = np.eye(n).reshape(-1, 1, order="F")

    def __reduce__(self):
        """Pickled as what it is made of (the CasADi programs are rebuilt from the generated files,
        re-checked against their manifest), for worker processes."""
        return (_rebuilt_loop, self._made_of)

    # -- floats -------------------------------------------------------------------------------
    def _ones(self, x: np.ndarray) -> np.ndarray:
        """R = I (the float paths solve with M itself) for N columns."""
        return np.repeat(self._eye, x.shape[1], axis=1)

    def _spans(self, x: np.ndarray) -> np.ndarray:
        """The midpoint span (1, N) for N float columns."""
        return np.full((1, x.shape[1]), self.span)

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
            if self._shift is not None:
                ddtheta = ddtheta + self._boxes["shift"](X, self.span_box)[0][:, 0]
            return stacked([X[n + m:self.core], trail(qdd), ddtheta - trail(matmul(self.S, qdd[..., None])[..., 0]),
                            Interval.of(np.zeros((self.n_const, X.shape[1])))])
        x2 = np.atleast_2d(np.asarray(x, float).T).T
        v2 = np.atleast_2d(np.asarray(v, float).T).T
        v2 = np.ascontiguousarray(np.broadcast_to(v2, (v2.shape[0], x2.shape[1])))
        ddq = self._qdd_float(x2).T
        ddtheta = self._float(key, x2, v2)[0][..., 0].T
        if self._shift is not None:
            ddtheta = ddtheta + self._float("shift", x2, self._spans(x2))[0][..., 0].T
        out = np.concatenate([x2[n + m:self.core], ddq, ddtheta - self.S @ ddq, np.zeros((self.n_const, x2.shape[1]))])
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
        c = self.core
        out[:, :n + m, n + m:c] = np.eye(n + m)
        Y = np.linalg.solve(M, G)
        out[:, n + m:2 * n + m] = Y
        out[:, 2 * n + m:c] = self._float("motor", x, np.zeros((n, x.shape[1])))[1] - self.S @ Y
        if self._shift is not None:
            out[:, 2 * n + m:c] += self._float("shift", x, self._spans(x))[1]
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
        mid, step = offsets(X)
        c = Interval.of(mid)
        out = []
        for naive, at_c, J in zip(self._boxes[key](X, *rest), self._boxes[key](c, *rest),
                                  self._boxes[key + "_dx"](X, *rest)):
            rows, cols, N = naive.shape
            move = matmul(lead(J), step)[..., 0]                                # (N, rows * cols)
            move = Interval(*(np.moveaxis(v, 0, -1).reshape(rows, cols, N, order="F") for v in (move.lo, move.hi)))
            centred = at_c + move
            out.append(meet(naive, centred))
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
        c = self.core
        lo[:, :n + m, n + m:c] = hi[:, :n + m, n + m:c] = np.eye(n + m)
        lo[:, n + m:2 * n + m], hi[:, n + m:2 * n + m] = Y.lo, Y.hi
        motor = lead(self._boxes["motor"](X, Interval.of(np.zeros((n, N))))[1]) - matmul(self.S, Y)
        if self._shift is not None:
            motor = motor + lead(self._boxes["shift"](X, self.span_box)[1])
        lo[:, 2 * n + m:c], hi[:, 2 * n + m:c] = motor.lo, motor.hi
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
        r = slice(2 * self.n + self.m, self.core)
        lo[:, r], hi[:, r] = (part.lo, part.hi) if box else (part, part)
        return Interval(lo, hi) if box else lo

    def dfdqd2(self, QD: Interval, V: Interval) -> Interval:
        """(d2 f/dq_d2)[v, v] over boxes of q_d and v (Interval (n, N)): (dim, N), nonzero in the
        theta'' rows only (u_gc(q_d) is the one term of f nonlinear in q_d)."""
        N = QD.shape[1]
        part = self._boxes["motor2"](Interval.of(np.zeros((self.dim, N))), QD, V)[0][:, 0]
        zero = np.zeros((2 * self.n + self.m, N))
        return stacked([Interval.of(zero), part, Interval.of(np.zeros((self.n_const, N)))])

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
        motor = -SRZ if self._shift is None else self.motor_second(X) - SRZ
        lo[:, :, 2 * n + m:self.core], hi[:, :, 2 * n + m:self.core] = motor.lo, motor.hi
        return self._assemble(X, matmul(R, pre[4])), Interval(lo, hi)

    def motor_second(self, X: Interval) -> Interval | None:
        """d(d theta''/dy)/dy_j over the boxes X (dim, N): (N, dim_j, m, dim), the theta'' rows'
        own second derivatives (beside the -S q'' part of :meth:`second_factored`): those of the
        double-support spring shift (class docstring); None where theta'' is affine in y (single
        support: the law and the drives are)."""
        if self._shift is None:
            return None
        H = lead(self._boxes["shift"](X, self.span_box)[2])                       # (N, m * dim, dim_j), column-major rows
        N, d, m = H.shape[0], self.dim, self.m
        order = lambda A: A.reshape(N, d, m, d).transpose(0, 3, 2, 1)  # noqa: E731  [N, c, r, j] -> [N, j, r, c]
        return Interval(order(H.lo), order(H.hi))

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




def _rebuilt_loop(model, directory, mode, gains, reference, feedforward, span, span_in_state) -> ModeLoop:
    from hybridwalk.walk.artifacts import open_artifacts
    return ModeLoop(open_artifacts(model, directory), mode, gains, reference, feedforward, span, span_in_state)

