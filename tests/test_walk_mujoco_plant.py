"""MuJoCo as a physical plant: state round trip, ground reactions and contact states."""

import math

import numpy as np
import pytest

from hybridwalk.errors import OptionError
from hybridwalk.model.biped import frames, planar_biped, world_point
from hybridwalk.model.chain import load_model
from hybridwalk.walk.closed_loop import static_split
from hybridwalk.walk.mjcf import MjcfOptions
from hybridwalk.walk.physical import PhysicalPlant

pytest.importorskip("mujoco")
from hybridwalk.walk.mujoco_plant import MujocoPlant  # noqa: E402


@pytest.fixture(scope="module")
def biped():
    return planar_biped(load_model("coman"))


def _standing(biped, ankle_gap=0.12, knee=0.5):
    """q of the robot standing with both feet flat on the ground, the left foot ankle_gap ahead,
    trunk upright (legs bent by the knee angle), and the left ankle at x = ankle_gap."""
    from hybridwalk.walk.trajectory import leg_ik
    thigh, shank = -biped.body("l_shank").origin[1], -biped.body("l_foot").origin[1]
    hip_z = biped.foot.sole_height + (thigh + shank) * math.cos(knee / 2)
    hip = np.array([ankle_gap / 2, hip_z])
    q = np.zeros(biped.n_q)
    q[0], q[1] = hip
    index = {j: 3 + k for k, j in enumerate(biped.joints)}
    for side, x in (("l", ankle_gap), ("r", 0.0)):
        ankle, kn, hp = leg_ik(hip, np.array([x, biped.foot.sole_height]), thigh, shank)
        q[index[f"{side}_ankle"]], q[index[f"{side}_knee"]], q[index[f"{side}_hip"]] = ankle, kn, hp
    f = frames(biped, q)
    for foot in ("l_foot", "r_foot"):
        assert f[foot][1] == pytest.approx(biped.foot.sole_height, abs=1e-9) and f[foot][2] == pytest.approx(0, abs=1e-9)
    return q


def test_it_is_a_physical_plant_and_reset_round_trips(biped):
    plant = MujocoPlant(biped)
    for name in PhysicalPlant.__dict__.get("__protocol_attrs__", ("biped", "reset", "step", "sample")):
        assert hasattr(plant, name)
    rng = np.random.default_rng(3)
    q, dq = rng.uniform(-0.3, 0.3, 9) + [0, 1.0, 0, 0, 0, 0, 0, 0, 0], rng.normal(size=9)
    th, dth = rng.normal(size=6), rng.normal(size=6)
    plant.reset(q, dq, th, dth, t=2.5)
    s = plant.sample()
    assert s.t == 2.5
    np.testing.assert_array_equal(s.q, q)
    np.testing.assert_array_equal(s.dq, dq)
    np.testing.assert_array_equal(s.theta, th)
    np.testing.assert_array_equal(s.dtheta, dth)
    assert s.left.state == s.right.state == "air" and s.left.F_z == 0.0 and math.isnan(s.left.cop)
    plant.step(np.zeros(6), 0.002)
    assert plant.sample().t == pytest.approx(2.502)
    with pytest.raises(OptionError, match="multiple of MuJoCo's timestep"):
        plant.step(np.zeros(6), 0.0015)
    with pytest.raises(OptionError, match="theta must be 6"):
        plant.reset(q, dq, th[:5], dth)


def test_standing_still_the_feet_carry_the_weight_at_the_com(biped):
    """Both feet flat, the springs deflected by the static split and the motors holding them
    (u = P (theta - q) / V): after 0.4 s (the soft contacts and the springs settle) the ground carries m g, the centre of pressure is under the
    CoM, the friction forces cancel, both feet flat and not slipping."""
    q = _standing(biped)
    tau, wrench = static_split(biped, q)
    P = np.array([d.P for d in biped.drives])
    V = np.array([d.V for d in biped.drives])
    assert wrench[:, 1].sum() == pytest.approx(biped.mass * biped.gravity, rel=1e-6)
    plant = MujocoPlant(biped, MjcfOptions(timestep=0.0005))
    plant.reset(q, np.zeros(9), q[3:] + tau / P, np.zeros(6))
    plant.step(tau / V, 0.4)
    s = plant.sample()
    weight = biped.mass * biped.gravity
    assert s.left.state == s.right.state == "flat" and not (s.left.slipping or s.right.slipping)
    assert s.left.F_z + s.right.F_z == pytest.approx(weight, rel=2e-3)
    assert abs(s.left.F_x + s.right.F_x) < 5e-3 * weight
    f = frames(biped, s.q)
    com_x = sum(b.mass * world_point(f[b.name], b.com)[0] for b in biped.bodies) / biped.mass
    cop = (s.left.F_z * s.left.cop + s.right.F_z * s.right.cop) / (s.left.F_z + s.right.F_z)
    assert cop == pytest.approx(com_x, abs=2e-3)
    assert np.abs(s.q - q).max() < 2e-3   # it stood still (soft contacts: sub-millimetre sinking)


def _lowest(biped, q, foot):
    f = frames(biped, q)[foot]
    return min(world_point(f, p)[1] for p in biped.foot.contact_points)


def test_contact_states_follow_the_sole_points_that_touch(biped):
    plant = MujocoPlant(biped)
    q = _standing(biped)
    index = {j: 3 + k for k, j in enumerate(biped.joints)}
    q[index["l_ankle"]] -= 0.2    # the left foot toe-up: its heel is lowest
    q[index["r_knee"]] += 0.6     # the right foot pulled up
    q[1] -= _lowest(biped, q, "l_foot") + 1e-4   # the left heel 0.1 mm into the floor
    assert _lowest(biped, q, "r_foot") > 0.01
    plant.reset(q, np.zeros(9), q[3:], np.zeros(6))
    s = plant.sample()
    assert (s.left.state, s.right.state) == ("heel", "air")
    heel = world_point(frames(biped, q)["l_foot"], biped.foot.contact_points[0])[0]
    assert s.left.F_z > 0 and s.left.cop == pytest.approx(heel, abs=2 * plant.options.sole_radius)
    assert s.right.F_z == 0.0 and math.isnan(s.right.cop)
    q[index["l_ankle"]] += 0.4    # toe down
    q[1] -= _lowest(biped, q, "l_foot") + 1e-4
    plant.reset(q, np.zeros(9), q[3:], np.zeros(6))
    s = plant.sample()
    assert s.left.state == "toe" and s.left.F_z > 0
    toe = world_point(frames(biped, q)["l_foot"], biped.foot.contact_points[1])[0]
    assert s.left.cop == pytest.approx(toe, abs=2 * plant.options.sole_radius)


def _per_contact_reference(plant):
    """The ground reactions as MujocoPlant.sample() computed them before the contact sensors: a
    pass over MuJoCo's contact list (mj_contactForce, or the elliptic cone's efc_force), each
    contact's force rotated to the world with its frame and signed onto the robot's geom."""
    mj, m, d = plant._mj, plant.model, plant.data
    sole = {mj.mj_name2id(m, mj.mjtObj.mjOBJ_GEOM, f"{biped_foot}_{point}"): (k, p)
            for k, biped_foot in enumerate((plant.biped.foot_body("left"), plant.biped.foot_body("right")))
            for p, point in enumerate(("heel", "toe"))}
    acc = [[0.0, 0.0, 0.0, 0.0, False, False, False], [0.0, 0.0, 0.0, 0.0, False, False, False]]
    f = np.zeros(6)
    for i in range(d.ncon):
        c = d.contact[i]
        g1, g2 = int(c.geom[0]), int(c.geom[1])
        sign = -1.0
        where = sole.get(g1)
        if where is None:
            where, sign = sole.get(g2), 1.0
            if where is None:
                continue
        if plant.options.cone == "elliptic":
            fn, ft1, ft2 = d.efc_force[c.efc_address:c.efc_address + 3].tolist()
        else:
            mj.mj_contactForce(m, d, i, f)
            fn, ft1, ft2 = f[:3].tolist()
        r = c.frame.tolist()
        a = acc[where[0]]
        a[0] += sign * (fn * r[0] + ft1 * r[3] + ft2 * r[6])
        a[1] += sign * (fn * r[2] + ft1 * r[5] + ft2 * r[8])
        if fn > 1e-6:
            a[2] += fn
            a[3] += fn * c.pos[0]
            a[4 + where[1]] = True
            if math.hypot(ft1, ft2) >= (1.0 - 1e-6) * c.friction[0] * fn:
                a[6] = True
    out = []
    for F_x, F_z, w, wx, heel, toe, slipping in acc:
        state = ("flat" if toe else "heel") if heel else ("toe" if toe else "air")
        out.append((state, F_x, F_z, wx / w if w > 0 else math.nan, slipping))
    return out


@pytest.mark.parametrize("cone", ["elliptic", "pyramidal"])
def test_the_contact_sensors_give_the_per_contact_computation_exactly(biped, cone):
    """From standing, random voltages for 1.2 s shake the robot through flat, heel, toe and air
    contacts (sliding too): at every 5th sample, sample() equals the reference computation over
    MuJoCo's contact list to the last bit, and its state is MuJoCo's qpos/qvel."""
    q = _standing(biped)
    tau, _ = static_split(biped, q)
    P = np.array([d.P for d in biped.drives])
    plant = MujocoPlant(biped, MjcfOptions(cone=cone))
    plant.reset(q, np.zeros(9), q[3:] + tau / P, np.zeros(6))
    rng = np.random.default_rng(5)
    seen, slipped = set(), False
    for k in range(1200):
        if k % 50 == 0:
            u = rng.uniform(-20, 20, 6)
        plant.step(u, 0.001)
        if k % 5:
            continue
        s = plant.sample()
        ref = _per_contact_reference(plant)
        for foot, (state, F_x, F_z, cop, slipping) in zip((s.left, s.right), ref):
            assert (foot.state, foot.F_x, foot.F_z, foot.slipping) == (state, F_x, F_z, slipping)
            assert foot.cop == cop or (math.isnan(foot.cop) and math.isnan(cop))
            seen.add(state)
            slipped |= slipping
        d = plant.data
        np.testing.assert_array_equal(np.concatenate([s.q, s.theta]), d.qpos[plant._pos_index])
        np.testing.assert_array_equal(np.concatenate([s.dq, s.dtheta]), d.qvel[plant._vel_index])
    assert seen == {"flat", "heel", "toe", "air"} and slipped
