"""hybridwalk.tube.closed_loop: COMAN's mode closed loop on floats (against the generated functions
and finite differences) and on boxes (against samples)."""

import casadi as ca
import numpy as np
import pytest

from hybridwalk.bounds.interval import Interval
from hybridwalk.model.gains import load_gains
from hybridwalk.bounds.linear import solve_enclosure
from hybridwalk.tube.closed_loop import ModeLoop, from_deflections, to_deflections

MODE = "rss"


@pytest.fixture(scope="module")
def setup(coman, coman_artifacts):
    gains = load_gains(None, coman).mode(MODE)
    loop = ModeLoop(coman_artifacts, coman.mode(MODE), gains)
    x, qd = ca.SX.sym("x", 24), ca.SX.sym("qd", 6)
    u = coman_artifacts.function(MODE, "control")(qd, x[0:6], x[6:12], x[12:18], x[18:24], gains.K1, gains.K2, gains.K3)
    fx = coman_artifacts.function(MODE, "forward_dynamics")(x, u)
    generated = ca.Function("F", [x, qd], [fx, ca.jacobian(fx, x), ca.jacobian(fx, qd)])
    rng = np.random.default_rng(3)
    q = np.array([0.05, -0.75, 0.45, -0.3, 0.9, -0.35])          # a right-support posture of the walk's range
    x0 = np.concatenate([q, q + 0.01 * rng.normal(size=6), rng.normal(size=6), rng.normal(size=6)])
    return loop, generated, x0, q + 0.03


def _to_x(y):
    """x = (q, q + delta, q', q' + delta') (S = I in single support)."""
    return np.concatenate([y[:6], y[:6] + y[6:12], y[12:18], y[12:18] + y[18:]])


def test_the_float_closed_loop_is_the_generated_one_in_deflection_coordinates(setup):
    loop, generated, x0, qd = setup
    y0 = to_deflections(x0, np.eye(6))
    np.testing.assert_allclose(_to_x(y0), x0, atol=1e-15)
    fx, Jx, Jq = (np.array(v) for v in generated(x0, qd))
    Tx = np.block([[np.eye(6), np.zeros((6, 18))], [np.eye(6), np.eye(6), np.zeros((6, 12))],
                   [np.zeros((6, 12)), np.eye(6), np.zeros((6, 6))], [np.zeros((6, 12)), np.eye(6), np.eye(6)]])
    Ty = np.linalg.inv(Tx)                                          # y = Ty x
    f = loop.rhs(y0, qd)
    np.testing.assert_allclose(f, Ty @ fx.ravel(), rtol=1e-12, atol=1e-9 * np.abs(fx).max())
    J = loop.jacobian_float(y0[:, None])[0]
    np.testing.assert_allclose(J, Ty @ Jx @ Tx, atol=1e-9 * np.abs(Jx).max())
    np.testing.assert_allclose(loop.dfdqd(qd[:, None])[0], Ty @ Jq, atol=1e-9 * np.abs(Jq).max())


@pytest.mark.parametrize("radius", [1e-4, 1e-3])
def test_box_enclosures_contain_the_sampled_values(setup, radius):
    loop, _, x0, qd = setup
    y0 = to_deflections(x0, np.eye(6))
    rad = np.concatenate([np.full(12, radius), np.full(12, 50 * radius)])
    Y = Interval.of((y0 - rad)[:, None], (y0 + rad)[:, None])
    QD = Interval.of((qd - radius)[:, None], (qd + radius)[:, None])
    f, (J, D) = loop.rhs(Y, QD), loop.jacobian_and_second(Y)
    rng = np.random.default_rng(0)
    for _ in range(40):
        y, q = y0 + rad * rng.uniform(-1, 1, 24), qd + radius * rng.uniform(-1, 1, 6)
        assert np.all(f.lo[:, 0] <= loop.rhs(y, q)) and np.all(loop.rhs(y, q) <= f.hi[:, 0])
        Jy = loop.jacobian_float(y[:, None])[0]
        assert np.all(J.lo[0] <= Jy) and np.all(Jy <= J.hi[0])
    # the second derivatives at the centre, by central differences of the float Jacobian
    h = 1e-6
    for j in (0, 4, 7, 15):
        e = np.zeros(24)
        e[j] = h
        fd = (loop.jacobian_float((y0 + e)[:, None])[0] - loop.jacobian_float((y0 - e)[:, None])[0]) / (2 * h)
        slack = 1e-5 * np.abs(fd).max() + 1e-6
        assert np.all(D.lo[0, j] - slack <= fd) and np.all(fd <= D.hi[0, j] + slack)


def test_the_enclosures_are_first_order_and_tight_at_a_point(setup):
    """Widths grow linearly with the box (10x the radius: 5-20x the width), and a point box gives
    the Jacobian to rounding (the funnel's centre matrices)."""
    loop, _, x0, _ = setup
    y0 = to_deflections(x0, np.eye(6))
    widths = []
    for r in (1e-5, 1e-4):
        rad = np.concatenate([np.full(12, r), np.full(12, 50 * r)])
        J = loop.jacobian(Interval.of((y0 - rad)[:, None], (y0 + rad)[:, None]))
        widths.append(np.abs(J.hi - J.lo)[0].sum(axis=1).max())
    assert 5 < widths[1] / widths[0] < 20
    J0 = loop.jacobian(Interval.of(y0[:, None]))
    assert np.max(J0.hi - J0.lo) < 1e-9 * np.abs(J0.lo).max()


def test_the_centred_mass_matrix_is_as_wide_as_its_variation_where_the_replay_is_ten_times_wider(setup):
    """M(q) R over a box: the centred form's width is within 1.5x of the linearised variation
    sum_l |d(M R)/dq_l| r (finite differences), the plain replay of the program is over 5x wider;
    both contain M(q) R at sampled q (the intersection is what the loop uses)."""
    loop, _, x0, _ = setup
    y0 = to_deflections(x0, np.eye(6))
    r = 1e-4
    Y = Interval.of((y0 - r)[:, None], (y0 + r)[:, None])
    mid = Y.mid_rad()[0]
    M0 = loop._float("mb", mid, loop._ones(mid))[0][0]
    R = np.linalg.inv(M0)
    Rv = Interval.of(R.T.reshape(-1, 1))                           # column-major, as the programs take it
    centred, naive = loop._centred("mb", Y, Rv)[0], loop._boxes["mb"](Y, Rv)[0]
    variation = np.zeros((6, 6))
    for j in range(6):
        step = np.zeros(24)
        step[j] = 1e-6
        Mj = loop._float("mb", (y0 + step)[:, None], loop._ones(mid))[0][0]
        variation += np.abs(R @ (Mj - M0) / 1e-6) * r
    width_c, width_n = (np.sum(v.hi - v.lo) / 2 for v in (centred, naive))
    assert width_c < 1.5 * variation.sum() and width_n > 5 * width_c
    rng = np.random.default_rng(5)
    for _ in range(20):
        y = y0 + r * rng.uniform(-1, 1, 24)
        MRy = loop._float("mb", y[:, None], loop._ones(mid))[0][0] @ R
        assert np.all(centred.lo[..., 0] <= MRy) and np.all(MRy <= centred.hi[..., 0])


def test_the_reference_second_derivative_is_finite_differences_of_dfdqd_and_encloses_samples(setup):
    """(d2f/dq_d2)[v, v] (the defect's w'' term of the gravity compensation u_gc(q_d)) against
    central differences of the float df/dq_d along v, at a point and over a box."""
    loop, _, _, qd = setup
    rng = np.random.default_rng(5)
    v = rng.normal(size=6)
    h = 1e-5
    fd = (loop.dfdqd((qd + h * v)[:, None])[0] - loop.dfdqd((qd - h * v)[:, None])[0]) / (2 * h) @ v
    at = loop.dfdqd2(Interval.of(qd[:, None]), Interval.of(v[:, None]))
    assert np.abs(fd).max() > 1.0                                    # gravity compensation is not linear in q_d
    np.testing.assert_allclose(at.lo[:, 0], fd, atol=1e-6 * np.abs(fd).max())
    np.testing.assert_allclose(at.hi[:, 0], fd, atol=1e-6 * np.abs(fd).max())
    r = 1e-3
    box = loop.dfdqd2(Interval.of((qd - r)[:, None], (qd + r)[:, None]), Interval.of((v - r)[:, None], (v + r)[:, None]))
    for _ in range(20):
        q, w = qd + r * rng.uniform(-1, 1, 6), v + r * rng.uniform(-1, 1, 6)
        val = (loop.dfdqd((q + h * w)[:, None])[0] - loop.dfdqd((q - h * w)[:, None])[0]) / (2 * h) @ w
        slack = 1e-6 * np.abs(val).max()
        assert np.all(box.lo[:, 0] - slack <= val) and np.all(val <= box.hi[:, 0] + slack)


def test_the_held_voltage_loop_is_the_closed_loop_at_the_law_and_its_jacobian_lacks_b_l(setup):
    """Under the voltage the law gives at y, the held-voltage right-hand side is the closed loop's;
    u is affine in y with the constant L (finite differences), and df/dy = J0 + B L (the sampled
    law's split, hybridwalk.tube.sampled)."""
    loop, _, x0, qd = setup
    y0 = to_deflections(x0, np.eye(6))
    u = np.ravel(loop.voltage(y0, qd))
    np.testing.assert_allclose(loop.rhs_held(y0, u), loop.rhs(y0, qd), rtol=1e-13, atol=1e-9)
    h, rng = 1e-3, np.random.default_rng(4)
    for _ in range(3):
        d = rng.normal(size=24)
        du = (np.ravel(loop.voltage(y0 + h * d, qd)) - np.ravel(loop.voltage(y0 - h * d, qd))) / (2 * h)
        np.testing.assert_allclose(du, loop.L @ d, rtol=1e-9, atol=1e-9)
    J = loop.jacobian_float(y0[:, None])[0]
    J0 = loop.held_jacobian(Interval.of(y0[:, None]))
    slack = 1e-9 * np.abs(J).max()
    assert np.all(J0.lo[0] - slack <= J - loop.B @ loop.L) and np.all(J - loop.B @ loop.L <= J0.hi[0] + slack)
    box = loop.rhs_held(Interval.of(y0[:, None]), Interval.of(u[:, None]))
    assert np.all(box.lo[:, 0] <= loop.rhs_held(y0, u) + slack) and np.all(loop.rhs_held(y0, u) - slack <= box.hi[:, 0])


def test_solve_enclosure_contains_solutions_and_refuses_wide_boxes():
    rng = np.random.default_rng(2)
    A = rng.normal(size=(3, 4, 4)) + 4 * np.eye(4)
    M = Interval.of(A - 0.01, A + 0.01)
    B = Interval.of(rng.normal(size=(3, 4, 2)))
    X = solve_enclosure(M, B)
    for _ in range(20):
        Ak = A + rng.uniform(-0.01, 0.01, A.shape)
        sol = np.linalg.solve(Ak, B.lo)
        assert np.all(X.lo <= sol) and np.all(sol <= X.hi)
    with pytest.raises(ValueError, match="too wide"):
        solve_enclosure(Interval.of(A - 3.0, A + 3.0), B)


def test_the_support_force_is_newtons_law_by_finite_differences_and_encloses_samples(setup, coman, coman_artifacts):
    loop, _, x0, qd = setup
    y0 = to_deflections(x0, np.eye(6))
    com = coman_artifacts.function(MODE, "com_position")
    f = lambda y: loop.rhs(y, qd)  # noqa: E731
    h = 1e-4

    def step(y, dt):                                   # RK4, the reference frozen (q_d does not enter q'')
        k1 = f(y)
        k2 = f(y + dt / 2 * k1)
        k3 = f(y + dt / 2 * k2)
        return y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + f(y + dt * k3))

    c = [np.array(com(y[:6])).ravel() for y in (step(y0, -h), y0, step(y0, h))]
    acc = (c[2] - 2 * c[1] + c[0]) / h ** 2
    links = coman.mode(MODE).links
    m_chain = sum(link.mass for link in links)
    expected = m_chain * acc + np.array([0.0, (m_chain + links[-1].mass) * coman.gravity])
    F = loop.support_force(Interval.of(y0[:, None]))
    np.testing.assert_allclose(0.5 * (F.lo + F.hi)[:, 0], expected, rtol=1e-4, atol=1e-3)
    rad = np.concatenate([np.full(12, 1e-4), np.full(12, 5e-3)])
    box = loop.support_force(Interval.of((y0 - rad)[:, None], (y0 + rad)[:, None]))
    rng = np.random.default_rng(4)
    for _ in range(20):
        y = y0 + rad * rng.uniform(-1, 1, 24)
        Fy = loop.support_force(Interval.of(y[:, None]))
        assert np.all(box.lo <= Fy.lo) and np.all(Fy.hi <= box.hi)


def _floating_state(dyn, coman, y):
    """The floating biped's state [q; theta; q'; theta'] (hybridwalk.walk.contact) that matches the
    chain state y of the right support (hybridwalk.tube_plants.floating_state: the right foot flat
    with its ankle at (0, sole height) and at rest)."""
    from hybridwalk.tube_plants import floating_state
    q, dq, theta, dtheta = floating_state(dyn, coman, MODE, y)
    return np.concatenate([q, theta, dq, dtheta])


@pytest.fixture(scope="module")
def standing(setup, coman):
    """A right-support state with the foot loaded (rates and deflections of the walk's size), the
    rigid plant's constrained dynamics, and the model (the map to its coordinates)."""
    from hybridwalk.derivation.floating import floating_functions
    from hybridwalk.model.biped import planar_biped
    from hybridwalk.walk.contact import ContactDynamics
    loop, _, x0, _ = setup
    rng = np.random.default_rng(7)
    y0 = to_deflections(x0, np.eye(6))
    y0 = np.concatenate([y0[:6], 0.005 * rng.normal(size=6), 0.3 * rng.normal(size=6), 0.3 * rng.normal(size=6)])
    return loop, y0, ContactDynamics(floating_functions(planar_biped(coman))), coman


def test_the_centre_of_pressure_is_the_rigid_plants_at_the_matching_state(standing):
    """The held foot's reaction and centre of pressure (support_reaction: the chain's Newton and
    ankle torque with the foot's moment balance) against the rigid plant's own, from the floating
    biped's constrained dynamics (another derivation, other coordinates) with the right foot flat
    and at rest at the same joint state."""
    loop, y0, dyn, coman = standing
    rng = np.random.default_rng(8)
    for y in [y0] + [y0 + np.concatenate([0.01 * rng.normal(size=12), rng.normal(size=12)]) for _ in range(3)]:
        rigid = dyn.reactions(("air", "flat"), _floating_state(dyn, coman, y))["right"]
        (F_x, F_z, _), p = (v[..., 0] for v in loop.support_reaction(y[:, None]))
        np.testing.assert_allclose([F_x, F_z], [rigid.F_x, rigid.F_z], rtol=1e-7, atol=1e-7)
        assert abs(p - rigid.cop) < 1e-8                               # m, relative to the ankle at x = 0


def test_at_rest_the_centre_of_pressure_is_under_the_robots_centre_of_mass(setup, coman, coman_artifacts):
    """q' = 0 and the springs holding gravity (S^T P delta = -tau_g: q'' = 0): F = (0, m g) and the
    centre of pressure is the x of the whole robot's centre of mass (the chain's and the held
    foot's, from the link table)."""
    loop, _, x0, _ = setup
    q = x0[:6]
    delta = -np.array(coman_artifacts.function(MODE, "tau_g")(q)).ravel() / np.array([d.P for d in coman.mode(MODE).drives])
    y = np.concatenate([q, delta, np.zeros(12)])
    (F_x, F_z, _), p = (v[..., 0] for v in loop.support_reaction(y[:, None]))
    links = coman.mode(MODE).links
    m_chain, foot = sum(link.mass for link in links), links[-1]
    c = np.array(coman_artifacts.function(MODE, "com_position")(q)).ravel()
    np.testing.assert_allclose([F_x, F_z], [0.0, (m_chain + foot.mass) * coman.gravity], atol=1e-9)
    assert abs(p - (m_chain * c[0] - foot.mass * foot.com_across) / (m_chain + foot.mass)) < 1e-12


@pytest.mark.parametrize("radius", [1e-5, 1e-4])
def test_the_centre_of_pressure_enclosure_contains_the_rigid_plants_over_the_box(standing, radius):
    """Over a box of states (rates 20x wider) the enclosures of the reaction and of the centre of
    pressure contain the rigid plant's at sampled states, vertices included, and are within a few
    times of their spread at the extreme vertices of the linearisation (the centred form)."""
    loop, y0, dyn, coman = standing
    rad = np.concatenate([np.full(12, radius), np.full(12, 20 * radius)])
    Y = Interval.of((y0 - rad)[:, None], (y0 + rad)[:, None])
    reaction, p = loop.support_reaction(Y)
    assert reaction.lo[1, 0] > 0 and np.isfinite(p.lo[0]) and np.isfinite(p.hi[0])
    rng = np.random.default_rng(9)
    for k in range(24):
        y = y0 + rad * (rng.choice([-1.0, 1.0], 24) if k % 2 else rng.uniform(-1, 1, 24))
        rigid = dyn.reactions(("air", "flat"), _floating_state(dyn, coman, y))["right"]
        slack = 1e-9                                  # the two derivations agree to ~1e-10 (the test above)
        assert reaction.lo[0, 0] - slack <= rigid.F_x <= reaction.hi[0, 0] + slack
        assert reaction.lo[1, 0] - slack <= rigid.F_z <= reaction.hi[1, 0] + slack
        assert p.lo[0] - slack <= rigid.cop <= p.hi[0] + slack
        r, pf = loop.support_reaction(y[:, None])               # the model's own: no slack
        assert np.all(reaction.lo[:, 0] <= r[:, 0]) and np.all(r[:, 0] <= reaction.hi[:, 0])
        assert p.lo[0] <= pf[0] <= p.hi[0]
    eps = 1e-7
    grad = np.array([(loop.support_reaction((y0 + eps * e)[:, None])[1] - loop.support_reaction((y0 - eps * e)[:, None])[1])[0]
                     for e in np.eye(24)]) / (2 * eps)
    ends = [loop.support_reaction((y0 + s * rad * np.sign(grad))[:, None])[1][0] for s in (-1.0, 1.0)]
    assert p.lo[0] <= ends[0] < ends[1] <= p.hi[0]
    assert p.hi[0] - p.lo[0] < 4 * (ends[1] - ends[0])


def test_without_a_proved_normal_force_the_centre_of_pressure_is_unbounded():
    from hybridwalk.tube.closed_loop import centre_of_pressure
    p = centre_of_pressure(Interval.of(np.array([[0.0, 0.0], [-1.0, 100.0], [2.0, 2.0]]),
                                       np.array([[0.0, 0.0], [5.0, 200.0], [3.0, 3.0]])))
    assert p.lo[0] == -np.inf and p.hi[0] == np.inf
    assert p.lo[1] <= 0.01 and 0.03 <= p.hi[1] < 0.0301


@pytest.mark.parametrize("feedforward", ["motor", "rates"])
def test_the_feedforward_voltage_is_the_reference_rate_terms_by_finite_differences(setup, coman, coman_artifacts,
                                                                                    feedforward):
    """u with a feedforward minus the paper's u is K2 theta_d' (+ K3 q_d'), theta_d' the central
    difference of the generated theta_d along q_d'; over boxes it encloses sampled values; the
    continuous law and a voltage without the rates are refused."""
    loop, _, x0, qd = setup
    gains = load_gains(None, coman).mode(MODE)
    ff = ModeLoop(coman_artifacts, coman.mode(MODE), gains, feedforward=feedforward)
    y0 = to_deflections(x0, np.eye(6))
    dqd = np.array([0.4, -1.3, 0.9, 2.1, -0.7, 0.2])
    theta_d = coman_artifacts.function(MODE, "theta_d")
    h = 1e-6
    rate = (np.array(theta_d(qd + h * dqd)) - np.array(theta_d(qd - h * dqd))).ravel() / (2 * h)
    expected = gains.K2 * rate + (gains.K3 * dqd if feedforward == "rates" else 0.0)
    added = ff.voltage(y0, qd, dqd).ravel() - loop.voltage(y0, qd).ravel()
    np.testing.assert_allclose(added, expected, rtol=1e-7, atol=1e-9)
    assert np.abs(added).max() > 1.0                                  # not a vanishing term
    QD, DQD = (Interval.of((v - 1e-3)[:, None], (v + 1e-3)[:, None]) for v in (qd, dqd))
    U = ff.voltage(Interval.of(y0[:, None]), QD, DQD)
    rng = np.random.default_rng(1)
    for _ in range(20):
        q, dq = qd + 1e-3 * rng.uniform(-1, 1, 6), dqd + 1e-3 * rng.uniform(-1, 1, 6)
        u = ff.voltage(y0, q, dq).ravel()
        assert np.all(U.lo[:, 0] <= u) and np.all(u <= U.hi[:, 0])
    with pytest.raises(ValueError, match="needs the reference rates"):
        ff.voltage(y0, qd)
    with pytest.raises(ValueError, match="continuous law is the paper's"):
        ff.rhs(y0, qd)


def test_from_deflections_undoes_to_deflections_for_square_and_tall_S():
    """theta = S q + delta back from y, for a single support's square S and the DS chain's 6 x 3."""
    rng = np.random.default_rng(7)
    for S in (rng.normal(size=(6, 6)), rng.normal(size=(6, 3))):
        n, m = S.shape[1], S.shape[0]
        x = rng.normal(size=(5, 2 * (n + m)))
        y = to_deflections(x, S)
        np.testing.assert_allclose(y[:, n:n + m], x[:, n:n + m] - x[:, :n] @ S.T)
        np.testing.assert_allclose(from_deflections(y, S), x, rtol=0, atol=1e-14)
