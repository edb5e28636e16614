"""The simulated robot at single states: the foot forces sum to Newton's law for the whole robot,
F_L + F_R = F_z = m (g + z_G''), with z_G'' checked against finite differences of the CoM over
three plant steps; the lever rule's split; the compiled plant step equals CasADi's VM."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import box_sample
from hybridwalk.model.drives import shipped_drive_limits
from hybridwalk.model.modes import MODES
from hybridwalk.walk.plant import SUPPORT_SIDE, Plant, PlantOptions, foot_forces


@pytest.fixture(scope="module")
def plant(coman_artifacts):
    """The default plant, and below one with a 0.1 ms step for second differences of the CoM."""
    return Plant(coman_artifacts)


@pytest.fixture(scope="module")
def fine_plant(coman_artifacts):
    return Plant(coman_artifacts, PlantOptions(dt=1e-4))


def _robot_mass(model, mode: str) -> float:
    """Every body once: the mode's chain and its welded feet (SS: the support foot, the same body
    as the chain's swing foot; DS: both feet, the chain's links being the legs' sums)."""
    foot = model.mode("rss").links[-1].mass
    return sum(link.mass for link in model.mode(mode).links) + (2 if mode == "ds" else 1) * foot


def _near_rest(model, artifacts, mode, q, rng) -> np.ndarray:
    """[q; theta; dq; dtheta] in the mode's coordinates near the springs' balance with gravity
    (theta = theta_d(q) + 0.01 rad at most, rates below 0.2 rad/s): accelerations of a walk, not
    the ringing of a far-stretched spring."""
    n, m = model.mode(mode).n_joints, model.mode(mode).n_drives
    theta = np.asarray(artifacts.function(mode, "theta_d")(q)).ravel() + rng.uniform(-0.01, 0.01, m)
    return np.concatenate([q, theta, rng.uniform(-0.2, 0.2, n), rng.uniform(-0.2, 0.2, m)])


def _ss_state(model, artifacts, plant, mode, rng):
    """A physical state of an SS mode with the swing sole clear of the ground (no contact force)."""
    E, Em = model.embedding(mode), model.motor_embedding(mode)
    while True:
        xb = _near_rest(model, artifacts, mode, box_sample(model.mode(mode), rng, 1)[0], rng)
        q, th, dq, dth = np.split(xb, [6, 12, 18])
        x = np.concatenate([E @ q, Em @ th, E @ dq, Em @ dth])
        y, _ = (np.asarray(v).ravel() for v in plant.sense[mode](x, [0.0, 0.0]))
        if y[7] > 0.03:
            return x


def _ds_state(model, artifacts, rng):
    """A DS model state; with both ankles at the same x the legs are equal (z = 0 closes the chain)."""
    return _near_rest(model, artifacts, "ds", 0.3 * box_sample(model.mode("ds"), rng, 1)[0], rng)


@pytest.mark.parametrize("mode", MODES)
def test_foot_forces_sum_to_newtons_law(coman, coman_artifacts, fine_plant, rng, mode):
    """f = [F_L, F_R, F_z, x_zmp, x_G, z_G] and y[0:2] = G'': F_L + F_R = F_z = m (g + z_G''),
    m the whole robot, and G'' equals the second difference of G over three 0.1 ms steps at u = 0."""
    plant = fine_plant
    m, g, dt = _robot_mass(coman, mode), coman.gravity, plant.options.dt
    assert plant.masses[mode][1] == pytest.approx(m, rel=1e-12)
    assert m == pytest.approx(_robot_mass(coman, "rss"), rel=1e-6)  # the DS data are the legs' sums, rounded
    u, feet = np.zeros(6), np.zeros(2)
    if mode == "ds":
        x, z = _ds_state(coman, coman_artifacts, rng), np.zeros(2)
        ys = [np.asarray(plant.sense["ds"](x, z, feet)[0]).ravel()]
        for _ in range(2):
            x, _, y, z, f = (np.asarray(v).ravel() for v in plant.step["ds"](x, u, z, feet))
            ys.append(y)
    else:
        x = _ss_state(coman, coman_artifacts, plant, mode, rng)
        ys = [np.asarray(plant.sense[mode](x, feet)[0]).ravel()]
        for _ in range(2):
            x, y, f = (np.asarray(v).ravel() for v in plant.step[mode](x, u, feet))
            ys.append(y)
    G = np.array([y[2:4] for y in ys])
    second_difference = (G[0] - 2 * G[1] + G[2]) / dt ** 2
    np.testing.assert_allclose(ys[1][0:2], second_difference, atol=5e-4)  # m/s^2; O(dt^2) truncation ~5e-5
    F_L, F_R, F_z = f[0], f[1], f[2]
    assert F_L >= 0 and F_R >= 0
    np.testing.assert_allclose(F_L + F_R, F_z, rtol=1e-14, atol=1e-12)
    np.testing.assert_allclose(F_z, max(m * (g + ys[2][1]), 0.0), rtol=1e-12)
    if mode != "ds":  # the swing sole is in the air: the support foot carries everything
        assert (F_L, F_R) == ((F_z, 0.0) if SUPPORT_SIDE[mode] == "left" else (0.0, F_z))


def test_lever_rule_split():
    """DS split at the ZMP between the welded ankles, clipped to the support polygon."""
    assert foot_forces(100.0, 0.06, 0.0, 0.12) == (50.0, 50.0)
    assert foot_forces(100.0, 0.30, 0.0, 0.12) == (0.0, 100.0)        # ahead of the right ankle
    assert foot_forces(-5.0, 0.06, 0.0, 0.12) == (0.0, 0.0)           # no pull from the ground
    assert foot_forces(80.0, 1.0, 0.05, 0.05) == (40.0, 40.0)         # ankles together: halves


@pytest.mark.slow
def test_compiled_step_equals_casadis_vm(coman, coman_artifacts, plant, rng, tmp_path, monkeypatch):
    """``PlantOptions(compile=True)``: every mode's step compiled to C (a fresh cache) computes
    what the VM computes, to rounding."""
    monkeypatch.setenv("HYBRIDWALK_CACHE", str(tmp_path))
    try:
        compiled = Plant(coman_artifacts, PlantOptions(compile=True))
    except Exception as exc:  # ArtifactError: no C compiler here
        pytest.skip(str(exc))
    assert len(list(tmp_path.glob("*.so"))) == len(MODES)
    u, feet = rng.uniform(-5, 5, 6), np.array([0.02, -0.05])
    for mode in MODES:
        if mode == "ds":
            args = [_ds_state(coman, coman_artifacts, rng), u, np.zeros(2), np.zeros(2)]
        else:
            args = [_ss_state(coman, coman_artifacts, plant, mode, rng), u, feet]
        for c, vm in zip(compiled.step[mode](*args), plant.step[mode](*args)):
            c, vm = np.asarray(c).ravel(), np.asarray(vm).ravel()
            np.testing.assert_allclose(c, vm, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(vm).max()), err_msg=mode)


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["rss", "ds"])
def test_the_drives_current_limit_acts_inside_the_plant(coman, coman_artifacts, plant, rng, mode):
    """With COMAN's limits a 1000 V command drives each motor with its current-limited torque:
    over a 1 us step the motor rates change as with the unlimited plant given the band's edge
    u = (D theta' + tau_max) / V (tau_max = 12 A x D/V, written out here); commands inside the
    band act as given; 1000 V and 500 V give the same step."""
    fine = PlantOptions(dt=1e-6)
    limited = Plant(coman_artifacts, fine, limits=shipped_drive_limits(coman))
    free = Plant(coman_artifacts, fine)
    Em = coman.motor_embedding(mode)
    if mode == "ds":
        xb = _ds_state(coman, coman_artifacts, rng)
        x, extra = xb, (np.zeros(2), np.zeros(2))
        dtheta = Em @ xb[12:]
        rates = slice(12, 18)
    else:
        x = _ss_state(coman, coman_artifacts, plant, mode, rng)
        extra = (np.array([0.02, -0.05]),)
        dtheta = x[18:]
        rates = slice(18, 24)
    tau_max = 12 * 25.52 / 6.175
    edge = (25.52 * dtheta + tau_max) / 6.175            # physical: the upper edge of the band
    big = np.full(6, 1000.0)
    a = np.asarray(limited.step[mode](x, big, *extra)[0]).ravel()
    b = np.asarray(free.step[mode](x, edge, *extra)[0]).ravel()
    dt = fine.dt
    # to O(dt): the limited plant holds V u - D theta' at tau_max as theta' moves, the fixed edge does not
    np.testing.assert_allclose((a[rates] - x[rates]) / dt, (b[rates] - x[rates]) / dt, rtol=1e-3)
    np.testing.assert_array_equal(a, np.asarray(limited.step[mode](x, big / 2, *extra)[0]).ravel())
    unlimited = np.asarray(free.step[mode](x, big, *extra)[0]).ravel()
    assert np.abs((unlimited[rates] - x[rates]) / dt).max() > 1e4      # 1000 V would accelerate far more
    small = edge - 1.0                                                    # inside the band and the supply
    np.testing.assert_array_equal(np.asarray(limited.step[mode](x, small, *extra)[0]).ravel(),
                                  np.asarray(free.step[mode](x, small, *extra)[0]).ravel())
