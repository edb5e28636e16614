"""The reference walk: preview control against the Riccati equation and the cart-table ZMP, the
inverse kinematics against the generated forward kinematics, and the walk's timing."""

from __future__ import annotations

import numpy as np
import pytest

from hybridwalk.errors import OptionError
from hybridwalk.walk.trajectory import WalkOptions, leg_ik, plan_walk, preview_control, preview_gains

G = 9.81


@pytest.fixture(scope="module")
def walk(coman_artifacts):
    return plan_walk(coman_artifacts, WalkOptions(n_steps=3))


def test_preview_gains_solve_the_riccati_equation():
    pg = preview_gains(0.005, 0.36, G, 1.6)
    C, A, B = pg.C, pg.A, pg.B
    At = np.block([[np.eye(1), C @ A], [np.zeros((3, 1)), A]])
    Bt = np.vstack([C @ B, B])
    Q = np.diag([1.0, 0, 0, 0])
    P = pg.P
    rhs = At.T @ P @ At - At.T @ P @ Bt @ np.linalg.solve(1e-6 + Bt.T @ P @ Bt, Bt.T @ P @ At) + Q
    np.testing.assert_allclose(P, rhs, rtol=1e-8, atol=1e-8 * np.abs(P).max())
    closed = At - Bt @ np.linalg.solve(1e-6 + Bt.T @ P @ Bt, Bt.T @ P @ At)
    assert np.abs(np.linalg.eigvals(closed)).max() < 1.0  # the stabilising solution


def test_zmp_of_the_cart_table_tracks_the_reference():
    """The ZMP recomputed from the CoM alone (p = x - z_c x'' / g, x'' by finite differences of
    the positions, not the servo's state) follows a step-and-ramp reference."""
    dt, z_c = 0.005, 0.36
    pg = preview_gains(dt, z_c, G, 1.6)
    t = np.arange(0, 6, dt)
    p_ref = np.interp(t, [0, 1.6, 1.85, 3.1, 3.35, 6], [0.0, 0.0, 0.12, 0.12, 0.24, 0.24])
    X, _ = preview_control(pg, p_ref, 0.0)
    x = X[:, 0]
    acc = (x[2:] - 2 * x[1:-1] + x[:-2]) / dt ** 2
    p = x[1:-1] - z_c / G * acc
    err = np.abs(p - p_ref[1:-1])
    assert err.max() < 0.01          # 1 cm, at the corners of the ramps
    assert np.sqrt(np.mean(err ** 2)) < 0.003
    assert err[-50:].max() < 1e-4    # settled on the final value


def test_walk_zmp_and_com(walk):
    o = walk.options
    x = walk.com[:, 0]
    acc = (x[2:] - 2 * x[1:-1] + x[:-2]) / o.dt ** 2
    p = x[1:-1] - walk.com[0, 1] / G * acc
    assert np.abs(p - walk.zmp_ref[1:-1]).max() < 0.01
    np.testing.assert_allclose(walk.com_model, walk.com, atol=1e-8)  # the model's CoM is the plan's


def test_inverse_kinematics_against_the_generated_chain(coman, coman_artifacts, walk):
    """Through the generated RSS joint_positions (support: right foot, flat), the planned left
    ankle is where the plan puts it, the trunk is upright and the left foot flat."""
    E = coman.embedding("rss")
    f = coman_artifacts.function("rss", "joint_positions").map(len(walk.t))
    q = walk.q @ E  # E^T q_phys
    joints = np.asarray(f(q.T)).reshape(2, 7, -1, order="F")
    np.testing.assert_allclose(walk.ankle_right[:, 0] + joints[0, 5], walk.ankle_left[:, 0], atol=1e-9)
    np.testing.assert_allclose(walk.ankle_right[:, 1] + joints[1, 5], walk.ankle_left[:, 1], atol=1e-9)
    np.testing.assert_allclose(q[:, :3].sum(axis=1), 0.0, atol=1e-12)   # trunk upright
    np.testing.assert_allclose(q.sum(axis=1), 0.0, atol=1e-12)          # swing foot flat


def test_leg_ik_closed_form():
    hip, ankle = np.array([[0.02, 0.45]]), np.array([[0.1, 0.09]])
    a, k, h = leg_ik(hip, ankle, 0.2258, 0.201)[0]
    u = lambda phi: -np.array([np.sin(phi), np.cos(phi)])
    np.testing.assert_allclose(hip[0] + 0.2258 * u(h) + 0.201 * u(h + k), ankle[0], atol=1e-14)
    assert a + k + h == pytest.approx(0.0, abs=1e-15) and k > 0


def test_ds_reference_is_the_average_of_the_legs(coman, walk):
    names = coman.physical_joints
    for i, j in enumerate(("ankle", "knee", "hip")):
        l, r = walk.q[:, names.index(f"l_{j}")], walk.q[:, names.index(f"r_{j}")]
        np.testing.assert_allclose(walk.reference("ds")[:, i], -(l + r) / 2, atol=1e-14)
    np.testing.assert_allclose(walk.reference("rss"), walk.q @ coman.embedding("rss"), atol=1e-14)


def test_timing_footsteps_and_swing(walk):
    o = walk.options
    assert (o.step_length, o.step_frequency) == (0.12, 0.8)
    assert o.t_ss == pytest.approx(1.0) and o.t_ds == pytest.approx(0.25)
    xs = [x for _, x in walk.footsteps]
    np.testing.assert_allclose(np.diff(xs)[:-1], 0.12, atol=1e-12)   # the last step closes to L/2
    assert np.diff(xs)[-1] == pytest.approx(0.06)
    assert [m for m, _, _ in walk.phases] == ["ds", "lss", "ds", "rss", "ds", "lss", "ds"]
    # swing: peak clearance, lands at rest
    mode, t0, t1 = walk.phases[1]
    sel = (walk.t >= t0) & (walk.t <= t1)
    z = walk.ankle_right[sel, 1] - o.foot.sole_height
    assert z.max() == pytest.approx(o.swing_height, rel=1e-3)
    v = np.diff(walk.ankle_right[:, 0]) / o.dt
    assert abs(v[np.searchsorted(walk.t, t1) - 1]) < 1e-3


def test_for_duration():
    o = WalkOptions.for_duration(10.0)
    assert o.n_steps == 6 and o.duration == pytest.approx(10.0)
    with pytest.raises(OptionError, match="duration must be at least"):
        WalkOptions.for_duration(0.5)


def test_bad_options_name_the_field(coman_artifacts):
    with pytest.raises(OptionError, match="ds_fraction must be in"):
        WalkOptions(ds_fraction=1.5)
    with pytest.raises(OptionError, match="n_steps must be an integer"):
        WalkOptions(n_steps=-1)
    with pytest.raises(OptionError, match="out of reach"):
        plan_walk(coman_artifacts, WalkOptions(n_steps=2, step_length=0.3))
