"""Double support in the funnel (issue 14): the legs' closure in closed form against the chain
plant's Newton steps, COMAN's DS closed loop against the chain plant's own DS step (CasADi RK4 of
the generated forward dynamics) and finite differences, its enclosures over boxes against
samples, and a certified DS funnel re-checked, tampered with and simulated."""

import casadi as ca
import numpy as np
import pytest

from hybridwalk.bounds.interval import Interval
from hybridwalk.model.gains import load_gains
from hybridwalk.model.modes import embedding
from hybridwalk.tube.closed_loop import ModeLoop, from_deflections, to_deflections
from hybridwalk.tube.nominal import rk4_step
from hybridwalk.tubes import FunnelOptions, feet_span, funnel_along_walk, recheck_funnel, simulate_in_funnel
from hybridwalk.walk.gait import default_walk
from hybridwalk.walk.plant import Plant
from hybridwalk.walk.sim import simulate


@pytest.fixture(scope="module")
def ds(coman, coman_artifacts):
    """The chain walk, a DS sample of it (its mode state y, held voltage, feet) and the DS loop."""
    gains = load_gains(None, coman)
    walk = default_walk(coman_artifacts)
    sim = simulate(coman_artifacts, gains, walk)
    k = int(np.searchsorted(sim.t, 6.45 - 1e-9))                  # inside the DS phase 6.400-6.562 s
    assert sim.mode[k] == 0
    loop = ModeLoop(coman_artifacts, coman.mode("ds"), gains.mode("ds"), span=feet_span(sim, k))
    x_ds = sim.x[k] @ np.linalg.pinv(embedding(coman, "ds")).T
    return sim, k, loop, to_deflections(x_ds, loop.S), walk.reference("ds")[k], gains


def test_the_closed_form_closure_solves_the_plants_closure_equations(coman_artifacts):
    plant = Plant(coman_artifacts)
    q, span = ca.SX.sym("q", 3), ca.SX.sym("span")
    closed = ca.Function("z", [q, span], [plant.kin.ds_leg_difference(q, span)])
    rng = np.random.default_rng(4)
    for _ in range(20):
        qq, s = np.array([0.2, -0.5, 0.3]) + 0.1 * rng.normal(size=3), rng.uniform(-0.25, 0.25)
        _, _, z_newton, residual = (np.asarray(v).ravel() for v in plant.ds_legs(qq, np.zeros(3), np.zeros(2), s))
        assert np.abs(residual).max() < 1e-9                       # Newton converged: the same equations
        np.testing.assert_allclose(np.asarray(closed(qq, s)).ravel(), z_newton, atol=1e-9)


def test_the_ds_loop_is_the_chain_plants_ds_step(ds, coman, coman_artifacts):
    sim, k, loop, y, _, _ = ds
    x_ds = from_deflections(y, loop.S)
    feet = np.array([sim.ankle_left[k, 0], sim.ankle_right[k, 0]])
    plant = Plant(coman_artifacts)
    x_next = np.asarray(plant.step["ds"](x_ds, sim.u[k], plant.legs_difference(sim.x[k, :6]), feet)[0]).ravel()
    u = sim.u[k] @ np.linalg.pinv(coman.motor_embedding("ds")).T
    for _ in range(20):                                            # RK4, 0.05 ms steps (the plant: 1 ms)
        y = rk4_step(lambda t, v: loop.rhs_held(v, u), 0.0, y, 5e-5)
    moved = np.abs(x_next - x_ds).max()
    assert moved > 1e-2
    assert np.abs(from_deflections(y, loop.S) - x_next).max() < 1e-5 * moved


def test_the_ds_jacobian_and_curvature_against_finite_differences_and_boxes(ds):
    _, _, loop, y, qd, _ = ds
    J = loop.jacobian_float(y[:, None])[0]
    eps = 1e-6
    fd = np.stack([(loop.rhs(y + eps * e, qd) - loop.rhs(y - eps * e, qd)) / (2 * eps) for e in np.eye(len(y))], axis=1)
    np.testing.assert_allclose(J, fd, atol=1e-5 * np.abs(J).max())
    X = Interval(y[:, None] - 1e-5, y[:, None] + 1e-5)
    Jb, Hb = loop.jacobian_and_second(X)
    H = np.stack([(loop.jacobian_float((y + eps * e)[:, None])[0] - loop.jacobian_float((y - eps * e)[:, None])[0])
                  / (2 * eps) for e in np.eye(len(y))])
    slack = 1e-6 * np.abs(H).max()
    assert np.all(Jb.lo[0] <= J) and np.all(J <= Jb.hi[0])
    assert np.all(Hb.lo[0] - slack <= H) and np.all(H <= Hb.hi[0] + slack)
    Hm = loop.motor_second(X)                                      # the spring shift's own curvature is there
    assert Hm.mag().max() > 1.0
    rows = slice(2 * loop.n + loop.m, None)
    assert np.abs(H[:, rows]).max() > 1.0                          # ... and in the finite differences
    rng = np.random.default_rng(5)
    pts = y[:, None] + rng.uniform(-1e-5, 1e-5, size=(len(y), 20))
    f = loop.rhs(pts, np.repeat(qd[:, None], 20, axis=1))
    fb = loop.rhs(X, Interval.of(qd[:, None]))
    assert np.all(fb.lo <= f) and np.all(f <= fb.hi)


def test_the_ds_reaction_is_the_chain_plants_force_model(ds, coman_artifacts):
    sim, k, loop, y, _, _ = ds
    reaction, p = loop.support_reaction(y[:, None])
    assert reaction[1, 0] == pytest.approx(sim.F_z[k], rel=1e-9)
    middle = 0.5 * (sim.ankle_left[k, 0] + sim.ankle_right[k, 0])
    assert p[0] == pytest.approx(sim.zmp[k] - middle, abs=1e-9)
    X = Interval(y[:, None] - 1e-6, y[:, None] + 1e-6)
    box, pb = loop.support_reaction(X)
    assert box.lo[1, 0] <= reaction[1, 0] <= box.hi[1, 0] and pb.lo[0] <= p[0] <= pb.hi[0]
    heel, toe = loop.cop_limits()
    assert heel == pytest.approx(loop.foot.heel + 0.5 * abs(loop.span)) and toe > loop.foot.toe
    assert loop.swing_height(X).lo[0] == -np.inf                    # no swing foot in DS
    share = loop.lever_share(X, box, pb)                              # the left foot's, the FSM's F_L / F_z
    assert share.lo[0] <= sim.F_L[k] / sim.F_z[k] <= share.hi[0] and share.hi[0] - share.lo[0] < 1e-3
    assert 0.0 < share.lo[0] and share.hi[0] < 1.0


def test_a_ds_loop_needs_the_feet_span(coman, coman_artifacts):
    with pytest.raises(ValueError, match="span"):
        ModeLoop(coman_artifacts, coman.mode("ds"), load_gains(None, coman).mode("ds"))


@pytest.fixture(scope="module")
def ds_funnel(coman, coman_artifacts):
    gains = load_gains(None, coman)
    return gains, funnel_along_walk(coman, gains, coman_artifacts, FunnelOptions(mode="ds", at=0.03, duration=0.005))


def test_a_ds_funnel_is_certified_rechecked_and_simulated_inside(ds_funnel, coman, coman_artifacts):
    gains, run = ds_funnel
    r = run.record
    assert r["verdict"] == "certified" and r["fsm"] is None and r["mode"] == "ds"
    assert 0.05 < abs(r["span"]) < 0.3
    assert "assumed, not proved" in r["claim"] and "welded" in r["claim"]
    assert r["normal_force_min"] > 0 and min(r["cop_margin_min"]) > 0
    assert recheck_funnel(r, coman, gains.mode("ds"), coman_artifacts) == ""
    worst = simulate_in_funnel(r, coman, gains.mode("ds"), coman_artifacts, count=20)
    assert np.all(worst < 1.0) and np.all(worst > 0.05)


def test_a_tampered_ds_record_fails_its_recheck(ds_funnel, coman, coman_artifacts):
    gains, run = ds_funnel
    moved = dict(run.record, span=run.record["span"] + 0.01)          # other feet: other dynamics
    assert recheck_funnel(moved, coman, gains.mode("ds"), coman_artifacts) != ""
    broken = dict(run.record, span="0.1")
    assert "malformed" in recheck_funnel(broken, coman, gains.mode("ds"), coman_artifacts)


def test_the_report_refuses_a_double_support_tube_in_one_line(ds_funnel, coman, tmp_path):
    from hybridwalk.errors import ArtifactError
    from hybridwalk.tube_plants import report_tube_record
    from hybridwalk.tubes import TUBE_FILE, tube_bytes
    (tmp_path / TUBE_FILE).write_bytes(tube_bytes(ds_funnel[1].record))
    with pytest.raises(ArtifactError, match="double-support funnel"):
        report_tube_record(tmp_path, coman, {"modes": {"ds": {}, "lss": {}, "rss": {}}})


def test_the_span_as_a_state_is_the_span_as_a_parameter(ds, coman, coman_artifacts):
    """A DS loop with the span in its state (constant) moves as the loop with that span given,
    and its Jacobian's span column is the finite difference of the span."""
    _, _, loop, y, qd, gains = ds
    stated = ModeLoop(coman_artifacts, coman.mode("ds"), gains.mode("ds"), span=(loop.span - 1e-3, loop.span + 1e-3),
                      span_in_state=True)
    assert stated.dim == loop.dim + 1 and stated.n_const == 1
    ys = np.append(y, loop.span)
    f = stated.rhs(ys, qd)
    np.testing.assert_allclose(f[:-1], loop.rhs(y, qd), rtol=1e-12, atol=1e-9)
    assert f[-1] == 0.0
    J = stated.jacobian_float(ys[:, None])[0]
    eps = 1e-7
    e = np.zeros(len(ys))
    e[-1] = eps
    np.testing.assert_allclose(J[:, -1], (stated.rhs(ys + e, qd) - stated.rhs(ys - e, qd)) / (2 * eps),
                               atol=1e-5 * np.abs(J[:, -1]).max())
    assert np.abs(J[:, -1]).max() > 1.0                           # the span moves the motors
    X = Interval(ys[:, None] - 1e-6, ys[:, None] + 1e-6)
    Jb = stated.jacobian(X)
    assert np.all(Jb.lo[0] <= J) and np.all(J <= Jb.hi[0])
    # the lever rule's share reads the span from the state: the same share as with the span given
    s1, s0 = stated.lever_share(X, *stated.support_reaction(X)), loop.lever_share(X[:-1], *loop.support_reaction(X[:-1]))
    assert s1.lo[0] <= s0.hi[0] and s0.lo[0] <= s1.hi[0] and abs(s1.hi[0] - s0.hi[0]) < 1e-4


def test_the_swing_ankle_and_its_jacobian_over_boxes(coman, coman_artifacts, rng):
    gains = load_gains(None, coman)
    loop = ModeLoop(coman_artifacts, coman.mode("rss"), gains.mode("rss"))
    q = np.array([0.05, -0.75, 0.45, -0.3, 0.9, -0.35])
    y = np.concatenate([q, 0.01 * rng.normal(size=6), rng.normal(size=6), rng.normal(size=6)])
    X = Interval(y[:, None] - 1e-4, y[:, None] + 1e-4)
    x0 = float(loop.swing_ankle(Interval.of(y[:, None])).lo[0])
    J = loop.swing_ankle_jacobian(X)
    eps = 1e-7
    fd = [(float(loop.swing_ankle(Interval.of((y + eps * e)[:, None])).lo[0])
           - float(loop.swing_ankle(Interval.of((y - eps * e)[:, None])).lo[0])) / (2 * eps) for e in np.eye(len(y))]
    assert np.all(J.lo[0] - 1e-6 <= fd) and np.all(fd <= J.hi[0] + 1e-6) and np.abs(fd[:6]).max() > 0.1
    box = loop.swing_ankle(X)
    inside = loop.swing_ankle(Interval.of(y[:, None] + rng.uniform(-1e-4, 1e-4, size=(len(y), 10))))
    assert np.all(box.lo[0] <= inside.lo) and np.all(inside.hi <= box.hi[0])
    assert box.lo[0] <= x0 <= box.hi[0]
    ds_loop = ModeLoop(coman_artifacts, coman.mode("ds"), gains.mode("ds"), span=0.1)
    with pytest.raises(ValueError, match="no swing foot"):
        ds_loop.swing_ankle(Interval.of(np.zeros((ds_loop.dim, 1))))
