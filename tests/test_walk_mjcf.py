"""The MJCF of the physical biped: MuJoCo's mass matrix, gravity and drive coupling against an
independent computation from :func:`hybridwalk.model.biped.frames` (differentiated with sympy)."""

import numpy as np
import pytest
import sympy as sp

from hybridwalk.errors import OptionError
from hybridwalk.model.biped import frames, planar_biped, world_point
from hybridwalk.model.chain import load_model
from hybridwalk.walk.mjcf import MjcfOptions, biped_mjcf, rotor_name, spring_name

mujoco = pytest.importorskip("mujoco")


@pytest.fixture(scope="module")
def biped():
    return planar_biped(load_model("coman"))


@pytest.fixture(scope="module")
def mj(biped):
    m = mujoco.MjModel.from_xml_string(biped_mjcf(biped))
    link = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in biped.coordinate_names]
    rotor = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, rotor_name(j)) for j in biped.joints]
    return m, np.array([m.jnt_dofadr[i] for i in link]), np.array([m.jnt_dofadr[i] for i in rotor])


@pytest.fixture(scope="module")
def lagrangian_terms(biped):
    """M(q) = sum_b m_b Jv_b^T Jv_b + I_b Jw_b^T Jw_b and g(q) = dV/dq, V = sum_b m_b g z_b, with
    the COM Jacobians of frames() + world_point() differentiated exactly by sympy."""
    q = sp.symbols(f"q0:{biped.n_q}")
    f = frames(biped, q, sp.sin, sp.cos)
    M = sp.zeros(biped.n_q, biped.n_q)
    V = 0
    for b in biped.bodies:
        x, z = world_point(f[b.name], b.com, sp.sin, sp.cos)
        Jv = sp.Matrix([x, z]).jacobian(q)
        Jw = sp.Matrix([f[b.name][2]]).jacobian(q)
        M += b.mass * Jv.T * Jv + b.inertia * Jw.T * Jw
        V += b.mass * biped.gravity * z
    g = sp.Matrix([V]).jacobian(q).T
    return sp.lambdify([q], M, "numpy"), sp.lambdify([q], g, "numpy")


def _state(m, link, rotor, q, theta=None):
    d = mujoco.MjData(m)
    qadr = np.array(m.jnt_qposadr)[[int(np.flatnonzero(m.jnt_dofadr == v)[0]) for v in link]]
    radr = np.array(m.jnt_qposadr)[[int(np.flatnonzero(m.jnt_dofadr == v)[0]) for v in rotor]]
    d.qpos[qadr] = q
    d.qpos[radr] = q[3:] if theta is None else theta
    mujoco.mj_forward(m, d)
    return d


def test_mass_matrix_and_gravity_equal_the_lagrangian_of_frames(biped, mj, lagrangian_terms):
    m, link, rotor = mj
    M_of, g_of = lagrangian_terms
    rng = np.random.default_rng(13)
    for _ in range(20):
        q = np.concatenate([rng.uniform(-1, 1, 2), rng.uniform(-np.pi, np.pi, biped.n_q - 2)])
        d = _state(m, link, rotor, q)
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M)
        np.testing.assert_allclose(M[np.ix_(link, link)], M_of(q), rtol=0, atol=1e-8)
        np.testing.assert_allclose(d.qfrc_bias[link], np.ravel(g_of(q)), rtol=0, atol=1e-8)
        # the rotors: armature J on their own diagonal, no coupling to the links (token body mass only)
        np.testing.assert_allclose(M[np.ix_(rotor, rotor)], np.diag([dr.J for dr in biped.drives]), rtol=0, atol=1e-10)
        assert np.abs(M[np.ix_(rotor, link)]).max() < 1e-10
        assert np.abs(d.qfrc_bias[rotor]).max() < 1e-10


def test_a_spring_deflection_is_the_torque_P_times_theta_minus_q_at_its_joint(biped, mj):
    m, link, rotor = mj
    q = np.array([0.1, 0.8, 0.05, 0.2, 0.4, -0.3, -0.1, 0.5, 0.2])
    delta = np.array([0.01, -0.02, 0.03, -0.04, 0.05, -0.06])
    d = _state(m, link, rotor, q, q[3:] + delta)
    P = np.array([dr.P for dr in biped.drives])
    np.testing.assert_allclose(d.qfrc_passive[link[3:]], P * delta, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(d.qfrc_passive[rotor], -P * delta, rtol=1e-12, atol=1e-12)
    assert np.abs(d.qfrc_passive[link[:3]]).max() == 0.0
    for j, dl in zip(biped.joints, delta):  # the tendon measures theta - q
        assert d.ten_length[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TENDON, spring_name(j))] == pytest.approx(dl)


def test_voltage_is_V_u_on_the_rotor_and_damping_D_and_N(biped, mj):
    m, link, rotor = mj
    d = _state(m, link, rotor, np.zeros(biped.n_q))
    u = np.linspace(-3.0, 2.0, 6)
    d.ctrl[:] = u
    d.qvel[rotor] = 0.5
    d.qvel[link[3:]] = -0.25
    mujoco.mj_forward(m, d)
    V = np.array([dr.V for dr in biped.drives])
    np.testing.assert_allclose(d.qfrc_actuator[rotor], V * u, rtol=1e-12)
    assert np.abs(d.qfrc_actuator[link]).max() == 0.0
    # damping is part of qfrc_passive (no deflection here): -D theta' on rotors, -N q' on links
    np.testing.assert_allclose(d.qfrc_passive[rotor], [-dr.D * 0.5 for dr in biped.drives], rtol=1e-12)
    np.testing.assert_allclose(d.qfrc_passive[link[3:]], [biped.body(b).N * 0.25 for b in
                                                          ("l_foot", "l_shank", "l_thigh", "r_foot", "r_shank", "r_thigh")],
                               rtol=1e-12)


def test_the_soles_rest_on_the_floor_when_the_feet_are_flat_at_sole_height(biped, mj):
    m, link, rotor = mj
    q = np.zeros(biped.n_q)
    q[1] = biped.body("l_shank").origin[1] * -1 + biped.body("l_foot").origin[1] * -1 + biped.foot.sole_height
    d = _state(m, link, rotor, q)
    for name in ("l_foot_heel", "l_foot_toe", "r_foot_heel", "r_foot_toe"):
        gid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)
        assert d.geom_xpos[gid][2] - m.geom_size[gid][0] == pytest.approx(0.0, abs=1e-12)


def test_options_are_checked():
    with pytest.raises(OptionError, match="two timesteps"):
        MjcfOptions(timestep=0.01)
    with pytest.raises(OptionError, match="integrator"):
        MjcfOptions(integrator="leapfrog")
    with pytest.raises(OptionError, match="floor_timeconst .* two timesteps"):
        MjcfOptions(floor_timeconst=0.001)
    with pytest.raises(OptionError, match="floor_timeconst must be a finite number"):
        MjcfOptions(floor_timeconst=float("nan"))


def test_the_floors_solref_is_mujocos_default_unless_given(biped):
    from hybridwalk.walk.mjcf import FLOOR
    for options, expected in ((MjcfOptions(), (0.02, 1.0)), (MjcfOptions(timestep=1e-4, floor_timeconst=1e-3), (1e-3, 1.0))):
        m = mujoco.MjModel.from_xml_string(biped_mjcf(biped, options))
        gid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, FLOOR)
        np.testing.assert_allclose(m.geom_solref[gid], expected)


def test_mujoco_equals_hybridwalks_floating_dynamics_with_velocities(biped, mj):
    """MuJoCo's M(q) and bias C(q, q') q' + g(q) at random states (rates included) equal the
    rigid plant's, hybridwalk.derivation.floating (Kane's equations over the same bodies), to 1e-8."""
    from hybridwalk.derivation.floating import floating_functions

    m, link, rotor = mj
    dynamics = floating_functions(biped).dynamics
    rng = np.random.default_rng(29)
    for _ in range(20):
        q = np.concatenate([rng.uniform(-1, 1, 2), rng.uniform(-np.pi, np.pi, biped.n_q - 2)])
        dq = rng.uniform(-3, 3, biped.n_q)
        d = mujoco.MjData(m)
        qadr = np.array(m.jnt_qposadr)[[int(np.flatnonzero(m.jnt_dofadr == v)[0]) for v in link]]
        radr = np.array(m.jnt_qposadr)[[int(np.flatnonzero(m.jnt_dofadr == v)[0]) for v in rotor]]
        d.qpos[qadr], d.qpos[radr] = q, q[3:]
        d.qvel[link] = dq
        mujoco.mj_forward(m, d)
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M)
        M_hw, h_hw, _ = (np.asarray(v) for v in dynamics(q, dq))
        np.testing.assert_allclose(M[np.ix_(link, link)], M_hw, rtol=0, atol=1e-8)
        np.testing.assert_allclose(d.qfrc_bias[link], h_hw.ravel(), rtol=0, atol=1e-8)


def test_the_link_hinges_carry_the_models_joint_ranges_and_the_rest_is_unlimited(biped, mj):
    m, link, rotor = mj
    by_joint = {b.joint: b.limits for b in biped.bodies if b.joint is not None}
    assert by_joint["l_knee"] == (-0.1745, 1.9199)   # COMAN's URDF LKneeSag limit
    for name in biped.coordinate_names:
        j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
        if name in by_joint:
            assert m.jnt_limited[j] == 1
            np.testing.assert_array_equal(m.jnt_range[j], by_joint[name])
            np.testing.assert_allclose(m.jnt_solref[j], [MjcfOptions().limit_timeconst, 1.0])
        else:
            assert m.jnt_limited[j] == 0
    for joint in biped.joints:
        assert m.jnt_limited[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, rotor_name(joint))] == 0
    with pytest.raises(OptionError, match="limit_timeconst"):
        MjcfOptions(limit_timeconst=0.001)


def _knee_into_its_stop(biped, sign, limited=True):
    """The robot in the air, the left knee's motor at sign 24 V for 1 s: (knee - its range end) *
    sign, and the motor's (per sample), and the spring torque at the end."""
    from hybridwalk.walk.mujoco_plant import MujocoPlant

    plant = MujocoPlant(biped)
    if not limited:
        plant.model.jnt_limited[mujoco.mj_name2id(plant.model, mujoco.mjtObj.mjOBJ_JOINT, "l_knee")] = 0
    k = biped.joints.index("l_knee")
    lo, hi = next(b.limits for b in biped.bodies if b.joint == "l_knee")
    end = hi if sign > 0 else lo
    q = np.zeros(biped.n_q)
    q[1], q[3 + k] = 5.0, 0.5 * (lo + hi)
    plant.reset(q, np.zeros(biped.n_q), q[3:], np.zeros(6))
    u = np.zeros(6)
    u[k] = sign * 24.0
    knee, motor = [], []
    for _ in range(1000):
        plant.step(u, 0.001)
        s = plant.sample()
        knee.append(s.q[3 + k])
        motor.append(s.theta[k])
    return sign * (np.array(knee) - end), sign * (np.array(motor) - end), biped.drives[k].P * (motor[-1] - knee[-1])


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_a_knee_driven_past_its_range_is_stopped_at_the_end(biped, sign):
    """The spring pulls the knee (about 140 N m, three times the drive's torque limit) into its end
    stop: the knee passes the end by < 0.03 rad and rests within 0.01 rad of it while the motor
    is far beyond; with the limit switched off in MuJoCo the same run takes the knee > 0.3 rad past."""
    past, motor, torque = _knee_into_its_stop(biped, sign)
    assert past.max() < 0.03 and abs(past[-1]) < 0.01
    assert motor[-1] > 0.3 and abs(torque) > 100.0
    free, _, _ = _knee_into_its_stop(biped, sign, limited=False)
    assert free.max() > 0.3
