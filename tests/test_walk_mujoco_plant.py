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
