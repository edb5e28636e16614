"""Constrained dynamics, reactions and impacts of the floating biped against independent
computations: pinocchio.forwardDynamics and impulseDynamics, and a KKT system solved with numpy on
Pinocchio's M, h and contact Jacobians, and with sliding feet the non-symmetric KKT system on the
same; a static stance whose reactions must carry the weight with
the centre of pressure under the centre of mass; the impact map's sticking and momentum balance
(angular momentum about a single impact point from Pinocchio's centroidal momentum)."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from hybridwalk.derivation.floating import floating_functions
from hybridwalk.errors import OptionError
from hybridwalk.model.biped import SIDES, frames, planar_biped, site_index, world_point
from hybridwalk.walk.contact import Baumgarte, ContactDynamics, constraint_rows, tangential_rows, violations
from hybridwalk.walk.physical import FootContact

from pinocchio_biped import pinocchio_biped, pinocchio_sites

#: rows of pinocchio_sites per contact state (SITE_NAMES order, counted here independently)
ROWS = {"flat": (0, 1, 2), "heel": (3, 4), "toe": (5, 6), "air": ()}


@pytest.fixture(scope="module")
def biped(coman):
    return planar_biped(coman)


@pytest.fixture(scope="module")
def dyn(biped):
    return ContactDynamics(floating_functions(biped))


@pytest.fixture(scope="module")
def pino(biped):
    return pinocchio_biped(biped)


def _drives(biped):
    P = np.array([d.P for d in biped.drives])
    N = np.array([biped.bodies[[b.joint for b in biped.bodies].index(j)].N for j in biped.joints])
    return P, N


def _pinocchio_kkt(biped, pino, contacts, x):
    """q'' and lambda from Pinocchio's M, h and Jacobians (our coordinate order)."""
    model, data, perm, fr = pino
    q, theta, dq = x[:9], x[9:15], x[15:24]
    P, N = _drives(biped)
    tau = np.concatenate([np.zeros(3), P * (theta - q[3:]) - N * dq[3:]])
    qp, vp = q[perm], dq[perm]
    M = pin.crba(model, data, qp)
    M = np.triu(M) + np.triu(M, 1).T
    h = pin.rnea(model, data, qp, vp, np.zeros(9))
    _, J, b = pinocchio_sites(model, data, fr, qp, vp)
    rows = [7 * SIDES.index(side) + r for side, st in zip(SIDES, contacts) for r in ROWS[st]]
    Jc, bc = J[rows], b[rows]
    k = len(rows)
    K = np.block([[M, Jc.T], [Jc, np.zeros((k, k))]])
    sol = np.linalg.solve(K, np.concatenate([tau[perm] - h, -bc]))
    ddq = np.empty(9)
    ddq[perm] = sol[:9]
    return ddq, -sol[9:]


def _pinocchio_contact(pino, contacts, q, dq):
    """Pinocchio's contact Jacobian and drift J' q' of a contact set (our coordinate order)."""
    model, data, perm, fr = pino
    _, J, b = pinocchio_sites(model, data, fr, q[perm], dq[perm])
    rows = [7 * SIDES.index(side) + r for side, st in zip(SIDES, contacts) for r in ROWS[st]]
    return J[rows], b[rows]


@pytest.mark.parametrize("contacts", [("flat", "flat"), ("heel", "air"), ("toe", "flat")])
def test_constrained_dynamics_and_impacts_equal_pinocchios_own(biped, dyn, pino, contacts):
    """pinocchio.forwardDynamics (constrained) and pinocchio.impulseDynamics on its own M, h."""
    model, data, perm, _ = pino
    P, N = _drives(biped)
    rng = np.random.default_rng(len(contacts[0]) + 3 * len(contacts[1]))
    for _ in range(3):
        x = np.concatenate([rng.uniform(-0.8, 0.8, 15), rng.uniform(-2, 2, 15)])
        q, theta, dq = x[:9], x[9:15], x[15:24]
        tau = np.concatenate([np.zeros(3), P * (theta - q[3:]) - N * dq[3:]])
        J, drift = _pinocchio_contact(pino, contacts, q, dq)
        ddq_p = pin.forwardDynamics(model, data, q[perm], dq[perm], tau[perm], J, drift)
        lam_p = data.lambda_c.copy()
        xdot, lam = dyn.solve(contacts, x, np.zeros(6))
        np.testing.assert_allclose(xdot[15:24][perm], ddq_p, atol=1e-9 * max(1, np.abs(ddq_p).max()), rtol=0)
        np.testing.assert_allclose(lam, lam_p, atol=1e-9 * max(1, np.abs(lam_p).max()), rtol=0)
        v_p = pin.impulseDynamics(model, data, q[perm], dq[perm], J, 0.0, 0.0)
        dq_plus, Lam = dyn.impact(contacts, q, dq)
        np.testing.assert_allclose(dq_plus[perm], v_p, atol=1e-10, rtol=0)
        np.testing.assert_allclose(Lam, data.impulse_c, atol=1e-9, rtol=0)


@pytest.mark.parametrize("contacts", [("flat", "flat"), ("heel", "air"), ("air", "toe"), ("toe", "flat"),
                                      ("air", "air"), ("flat", "heel")])
def test_constrained_dynamics_equal_a_kkt_on_pinocchio(biped, dyn, pino, contacts):
    rng = np.random.default_rng(sum(map(len, contacts)) + len(contacts[0]))
    for _ in range(4):
        x = np.concatenate([rng.uniform(-0.8, 0.8, 9), rng.uniform(-0.8, 0.8, 6), rng.uniform(-2, 2, 9),
                            rng.uniform(-2, 2, 6)])
        u = rng.uniform(-5, 5, 6)
        xdot, lam = dyn.solve(contacts, x, u)
        ddq, lam_p = _pinocchio_kkt(biped, pino, contacts, x)
        np.testing.assert_allclose(xdot[:15], x[15:], atol=0)
        np.testing.assert_allclose(xdot[15:24], ddq, atol=1e-9 * max(1, np.abs(ddq).max()), rtol=0)
        np.testing.assert_allclose(lam, lam_p, atol=1e-9 * max(1, np.abs(lam_p).max(initial=0)), rtol=0)
        P, N = _drives(biped)
        J = np.array([d.J for d in biped.drives])
        D = np.array([d.D for d in biped.drives])
        V = np.array([d.V for d in biped.drives])
        np.testing.assert_allclose(xdot[24:], (V * u - D * x[24:] - P * (x[9:15] - x[3:9])) / J, rtol=1e-12)


def _sliding_system(biped, pino, contacts, x, slide):
    """(K, rows kept, the sliding feet's (tangential, normal) rows) of the non-symmetric KKT system
    of sliding feet, built from Pinocchio's M, h and Jacobians (our coordinate order): unknowns q''
    and the multipliers of the kept rows; a sliding foot's tangential force -c F_z acts through its
    tangential row, so the generalised reaction is W lambda_kept, W = J_kept^T - J_t^T C."""
    model, data, perm, fr = pino
    q, dq = x[:9], x[15:24]
    inv = np.argsort(perm)
    M = pin.crba(model, data, q[perm])
    M = (np.triu(M) + np.triu(M, 1).T)[np.ix_(inv, inv)]
    h = pin.rnea(model, data, q[perm], dq[perm], np.zeros(9))[inv]
    _, J, b = pinocchio_sites(model, data, fr, q[perm], dq[perm])
    J = J[:, inv]
    rows = [7 * SIDES.index(side) + r for side, st in zip(SIDES, contacts) for r in ROWS[st]]
    sliding = {}
    at = 0
    for side, st in zip(SIDES, contacts):  # counted here: tangential then normal row of each held foot
        if st != "air" and slide[SIDES.index(side)]:
            sliding[rows[at]] = (rows[at + 1], slide[SIDES.index(side)])
        at += len(ROWS[st])
    kept = [r for r in rows if r not in sliding]
    W = J[kept].T.copy()
    for t, (z, c) in sliding.items():
        W[:, kept.index(z)] -= c * J[t]
    K = np.block([[M, -W], [J[kept], np.zeros((len(kept), len(kept)))]])
    return K, M, h, b, rows, kept, sliding


@pytest.mark.parametrize("contacts, slide", [(("flat", "flat"), (0.5, 0.0)), (("flat", "flat"), (0.3, -0.6)),
                                             (("toe", "heel"), (0.0, -0.7)), (("heel", "air"), (0.4, 0.0)),
                                             (("flat", "toe"), (-0.2, 0.8))])
def test_sliding_dynamics_and_impacts_equal_a_nonsymmetric_kkt_on_pinocchio(biped, dyn, pino, contacts, slide):
    """A sliding foot's tangential row released, F_x = -c F_z (c = mu sign(v)) through it: q'',
    lambda against np.linalg.solve of the non-symmetric KKT system on Pinocchio's M, h and
    Jacobians; the sliding impact against the same system with the impulses (J_kept q'+ = 0)."""
    slide = np.array(slide)
    P, N = _drives(biped)
    rng = np.random.default_rng(int(10 * abs(slide).sum()) + len(contacts[0]))
    for _ in range(3):
        x = np.concatenate([rng.uniform(-0.8, 0.8, 15), rng.uniform(-2, 2, 15)])
        q, theta, dq = x[:9], x[9:15], x[15:24]
        K, M, h, b, rows, kept, sliding = _sliding_system(biped, pino, contacts, x, slide)
        tau = np.concatenate([np.zeros(3), P * (theta - q[3:]) - N * dq[3:]])
        sol = np.linalg.solve(K, np.concatenate([tau - h, -b[kept]]))
        lam_p = {r: sol[9 + kept.index(r)] for r in kept}
        lam_p.update({t: -c * lam_p[z] for t, (z, c) in sliding.items()})
        xdot, lam = dyn.solve(contacts, x, np.zeros(6), slide=slide)
        np.testing.assert_allclose(xdot[15:24], sol[:9], atol=1e-9 * max(1, np.abs(sol[:9]).max()), rtol=0)
        want = np.array([lam_p[r] for r in rows])
        np.testing.assert_allclose(lam, want, atol=1e-9 * max(1, np.abs(want).max()), rtol=0)
        for i, t in tangential_rows(contacts):  # the sliding force is on the cone, exactly
            if slide[i]:
                assert lam[t] == -slide[i] * lam[t + 1]
        sol = np.linalg.solve(K, np.concatenate([M @ dq, np.zeros(len(kept))]))
        dq_plus, Lam = dyn.impact(contacts, q, dq, slide=slide)
        np.testing.assert_allclose(dq_plus, sol[:9], atol=1e-10 * max(1, np.abs(sol[:9]).max()), rtol=0)
        Lam_p = {r: sol[9 + kept.index(r)] for r in kept}
        Lam_p.update({t: -c * Lam_p[z] for t, (z, c) in sliding.items()})
        np.testing.assert_allclose(Lam, [Lam_p[r] for r in rows], atol=1e-9, rtol=0)


def _standing(biped, hip_l=-0.3, knee_l=0.5, hip_r=0.2):
    """Both feet flat on the ground (sole at z = 0), trunk upright, the legs unequal."""
    L1 = -biped.body("l_shank").origin[1]
    L2 = -biped.body("l_foot").origin[1]
    drop = L1 * math.cos(hip_l) + L2 * math.cos(hip_l + knee_l)
    knee_r = math.acos((drop - L1 * math.cos(hip_r)) / L2) - hip_r
    angles = {"l_hip": hip_l, "l_knee": knee_l, "l_ankle": -(hip_l + knee_l),
              "r_hip": hip_r, "r_knee": knee_r, "r_ankle": -(hip_r + knee_r)}
    q = np.array([0.1, 0.0, 0.0] + [angles[j] for j in biped.joints])
    f = frames(biped, q)
    q[1] = biped.foot.sole_height - f["l_foot"][1]
    return q


def test_static_stance_carries_the_weight_with_the_cop_under_the_com(biped, dyn):
    q = _standing(biped)
    f = frames(biped, q)
    for side in SIDES:  # both soles on the ground, flat
        for p in biped.foot.contact_points:
            assert abs(world_point(f[biped.foot_body(side)], p)[1]) < 1e-12
    # joint torques that hold gravity with the feet held: [S^T J^T] [tau; lambda] = g (min norm)
    fun = floating_functions(biped)
    g = np.array(fun.dynamics(q, np.zeros(9))[2]).ravel()
    Js = np.array(fun.sites(q, np.zeros(9))[1])
    Jc = Js[list(constraint_rows(("flat", "flat")))]
    S_T = np.vstack([np.zeros((3, 6)), np.eye(6)])
    sol = np.linalg.lstsq(np.hstack([S_T, Jc.T]), g, rcond=None)[0]
    P, _ = _drives(biped)
    theta = q[3:] + sol[:6] / P
    x = np.concatenate([q, theta, np.zeros(15)])
    xdot, lam = dyn.solve(("flat", "flat"), x, np.zeros(6))
    assert np.abs(xdot[15:24]).max() < 1e-9
    r = dyn.reactions(("flat", "flat"), x)
    mg = biped.mass * biped.gravity
    assert r["left"].F_z + r["right"].F_z == pytest.approx(mg, abs=1e-9)
    assert r["left"].F_x + r["right"].F_x == pytest.approx(0.0, abs=1e-9)
    com_x = sum(b.mass * world_point(f[b.name], b.com)[0] for b in biped.bodies) / biped.mass
    cop = (r["left"].F_z * r["left"].cop + r["right"].F_z * r["right"].cop) / mg
    assert cop == pytest.approx(com_x, abs=1e-9)
    # the reported cop of each foot reproduces the moment the multipliers put on the foot
    for k, side in enumerate(SIDES):
        ax, az, _ = f[biped.foot_body(side)]
        Fx, Fz, My = lam[3 * k:3 * k + 3]
        assert (0 - az) * Fx - (r[side].cop - ax) * Fz == pytest.approx(My, abs=1e-9)


def _angular_momentum_about(pino, q, dq, point):
    """L_y about a world point (x, z), from Pinocchio's centroidal momentum."""
    model, data, perm, _ = pino
    hg = pin.computeCentroidalMomentum(model, data, q[perm], dq[perm])
    c = data.com[0]
    p = hg.linear  # m v_G
    r = np.array([c[0] - point[0], c[2] - point[1]])
    return hg.angular[1] + (r[1] * p[0] - r[0] * p[2])


def test_impact_on_one_point_sticks_and_keeps_the_angular_momentum_about_it(biped, dyn, pino):
    rng = np.random.default_rng(7)
    fun = floating_functions(biped)
    for contacts, point in ((("heel", "air"), ("left", "heel")), (("air", "toe"), ("right", "toe"))):
        q = rng.uniform(-0.5, 0.5, 9)
        dq = rng.uniform(-1.5, 1.5, 9)
        s = dyn.sites(q)
        p = (s[site_index(point[0], f"{point[1]}_x")], s[site_index(point[0], f"{point[1]}_z")])
        dq_plus, Lam = dyn.impact(contacts, q, dq)
        Jc = np.array(fun.sites(q, dq)[1])[list(constraint_rows(contacts))]
        assert np.abs(Jc @ dq_plus).max() < 1e-12
        assert abs(np.linalg.norm(Jc @ dq)) > 1e-2  # the test is not vacuous: the point was moving
        L0 = _angular_momentum_about(pino, q, dq, p)
        L1 = _angular_momentum_about(pino, q, dq_plus, p)
        assert L1 == pytest.approx(L0, abs=1e-10)
        # plastic: the impact takes energy
        T0, T1 = (float(np.array(fun.energy(q, v)[0]).item()) for v in (dq, dq_plus))
        assert T1 < T0
        # and the impulse is the momentum change: M (q'+ - q'-) = J^T Lambda
        M = np.array(fun.dynamics(q, dq)[0])
        np.testing.assert_allclose(M @ (dq_plus - dq), Jc.T @ Lam, atol=1e-10)


def test_flat_impact_leaves_no_velocity_into_the_ground(biped, dyn):
    q = _standing(biped)
    dq = np.random.default_rng(8).uniform(-1, 1, 9)
    dq_plus, _ = dyn.impact(("flat", "flat"), q, dq)
    fun = floating_functions(biped)
    Js = np.array(fun.sites(q, dq)[1])
    for side in SIDES:  # every sole point of both feet at rest
        for name in ("heel", "toe"):
            for ax in ("x", "z"):
                assert abs(Js[site_index(side, f"{name}_{ax}")] @ dq_plus) < 1e-12


def test_site_rates_are_the_sites_time_derivatives(biped, dyn):
    """site_rates_sx: s' and s'' of the chosen rows are the first and second time derivatives of
    s(q(t)) along q(t) = q + t q' + t^2/2 q'' (central differences of the site values)."""
    rng = np.random.default_rng(11)
    x = np.concatenate([_standing(biped), rng.uniform(-0.5, 0.5, 6), rng.uniform(-1, 1, 15)])
    ddq, rows = rng.uniform(-5, 5, 9), [site_index("left", "heel_x"), site_index("right", "ankle_x")]
    xs, a = ca.SX.sym("x", 30), ca.SX.sym("a", 9)
    out = ca.Function("rates", [xs, a], list(dyn.site_rates_sx(xs, a, rows)))(x, ddq)
    s, rate, acc = (np.array(v).ravel() for v in out)
    q, dq, eps = x[:9], x[15:24], 1e-4
    at = {t: dyn.sites(q + t * dq + t * t / 2 * ddq) for t in (-eps, 0.0, eps)}
    np.testing.assert_allclose(s, at[0.0], atol=1e-14)
    np.testing.assert_allclose(rate, ((at[eps] - at[-eps]) / (2 * eps))[rows], atol=1e-7)
    np.testing.assert_allclose(acc, ((at[eps] - 2 * at[0.0] + at[-eps]) / eps ** 2)[rows], atol=1e-5)


def test_baumgarte_term_is_the_documented_one(biped):
    stab = ContactDynamics(floating_functions(biped), Baumgarte(alpha=10.0, beta=15.0))
    rng = np.random.default_rng(9)
    x = np.concatenate([rng.uniform(-0.5, 0.5, 15), rng.uniform(-1, 1, 15)])
    s_star = stab.sites(x[:9]) + rng.uniform(-0.01, 0.01, 14)
    contacts = ("toe", "flat")
    xdot, _ = stab.solve(contacts, x, np.zeros(6), s_star)
    fun = floating_functions(biped)
    s, Js, b = (np.array(a) for a in fun.sites(x[:9], x[15:24]))
    rows = list(constraint_rows(contacts))
    lhs = Js[rows] @ xdot[15:24] + b.ravel()[rows]
    expect = -2 * 10.0 * Js[rows] @ x[15:24] - 15.0 ** 2 * (s.ravel()[rows] - s_star[rows])
    np.testing.assert_allclose(lhs, expect, atol=1e-8)
    with pytest.raises(OptionError):
        Baumgarte(alpha=-1.0)


def test_violations_name_each_broken_condition():
    assert violations(FootContact("flat", 0.0, 100.0, 0.0), -0.07, 0.13, 0.8) == ()
    assert violations(FootContact("flat", 0.0, -1.0, 0.0), -0.07, 0.13, 0.8) == ("pull",)
    assert violations(FootContact("flat", 0.0, 100.0, 0.2), -0.07, 0.13, 0.8) == ("cop",)
    assert violations(FootContact("flat", 90.0, 100.0, 0.2), -0.07, 0.13, 0.8) == ("cop", "friction")
    assert violations(FootContact("toe", -81.0, 100.0, 0.13), -0.07, 0.13, 0.8) == ("friction",)
    assert violations(FootContact("air", 0.0, 0.0, math.nan), -0.07, 0.13, 0.8) == ()
    with pytest.raises(OptionError):
        constraint_rows(("flat", "knee"))


def test_friction_impact_sticks_inside_the_cone_and_slides_outside(biped, dyn):
    """A heel landing steeply sticks (the rigid map: the heel at rest); landing grazing (the same
    downward speed, a fast backward one), its sticking impulse would leave the cone (|Lambda_x| /
    Lambda_z 0.76 > mu = 0.7, against 0.65 steeply): it gets the sliding impulse
    Lambda_x = -mu sign(v-) Lambda_z and slides on the same way, slower."""
    mu = 0.7
    q = _standing(biped)
    q[2] = -0.1  # pitched back: the heels lowest
    row = {a: site_index("left", f"heel_{a}") for a in "xz"}
    Js = dyn.site_values(q, np.zeros(9))[1]
    for v_x, sliding in ((-0.05, False), (-2.0, True)):
        # the base's rates that give the left heel (v_x, -0.3) with the rest of the robot rigid
        dq = np.zeros(9)
        dq[:2] = np.linalg.solve(Js[[row["x"], row["z"]]][:, :2], [v_x, -0.3])
        dq_plus, Lam, slide = dyn.friction_impact(("heel", "air"), q, dq, mu)
        assert (slide[0] != 0.0) == sliding and slide[1] == 0.0
        v_plus = Js[row["x"]] @ dq_plus
        assert abs(dyn.site_values(q, dq_plus)[1][row["z"]] @ dq_plus) < 1e-12
        if sliding:
            assert slide[0] == -mu and Lam[0] == pytest.approx(mu * Lam[1], rel=1e-12) and Lam[1] > 0
            assert v_x < v_plus < 0.0
        else:
            assert abs(v_plus) < 1e-12 and abs(Lam[0]) <= mu * Lam[1]
