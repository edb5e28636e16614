"""The rigid-contact plant: energy and free-fall of the centre of mass in flight (no damping, no
contact), a static stance that stays put with the weight on the feet, a drop onto the ground whose
impacts leave the soles on it and whose reactions stay viable, a heel-first landing, and the
compiled step against CasADi's virtual machine."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from hybridwalk.derivation.floating import floating_functions
from hybridwalk.errors import OptionError
from hybridwalk.model.biped import SIDES, frames, planar_biped, site_index, world_point
from hybridwalk.walk.contact import CONTACT_SITES, constraint_rows
from hybridwalk.walk.physical import CONTACT_STATES
from hybridwalk.walk.rigid_plant import COMPLEMENTARITY_TOLERANCE, HELD_POINTS, RigidContactPlant, RigidPlantOptions

from test_walk_contact import _standing


@pytest.fixture(scope="module")
def biped(coman):
    return planar_biped(coman)


def _drive_arrays(biped):
    return (np.array([getattr(d, k) for d in biped.drives]) for k in "PJDV")


def _static_stance(biped):
    """(q, theta, u) standing on both flat feet in equilibrium: the joint torques hold gravity with
    the feet held ([S^T J^T] [tau; lambda] = g, minimum norm), the motors hold their springs."""
    q = _standing(biped)
    fun = floating_functions(biped)
    g = np.array(fun.dynamics(q, np.zeros(9))[2]).ravel()
    Jc = np.array(fun.sites(q, np.zeros(9))[1])[list(constraint_rows(("flat", "flat")))]
    sol = np.linalg.lstsq(np.hstack([np.vstack([np.zeros((3, 6)), np.eye(6)]), Jc.T]), g, rcond=None)[0]
    P, _, _, V = _drive_arrays(biped)
    theta = q[3:] + sol[:6] / P
    return q, theta, P * (theta - q[3:]) / V


def _energy(biped, fun, x):
    P, J, _, _ = _drive_arrays(biped)
    q, theta, dq, dtheta = x[:9], x[9:15], x[15:24], x[24:]
    T, V = (float(np.array(a).item()) for a in fun.energy(q, dq)[:2])
    return T + V + 0.5 * J @ dtheta ** 2 + 0.5 * P @ (theta - q[3:]) ** 2


def _com(biped, q):
    f = frames(biped, q)
    return sum(b.mass * np.array(world_point(f[b.name], b.com)) for b in biped.bodies) / biped.mass


@pytest.mark.slow
def test_flight_without_damping_keeps_energy_and_the_com_falls_freely(biped):
    bodies = tuple(dataclasses.replace(b, N=0.0) for b in biped.bodies)
    drives = tuple(dataclasses.replace(d, D=0.0) for d in biped.drives)
    free = dataclasses.replace(biped, bodies=bodies, drives=drives)
    fun = floating_functions(free)
    rng = np.random.default_rng(11)
    q = np.concatenate([[0.0, 3.0, 0.1], rng.uniform(-0.3, 0.3, 6)])
    dq = rng.uniform(-1, 1, 9)
    theta = q[3:] + rng.uniform(-0.05, 0.05, 6)
    eps = 1e-6  # the centre of mass velocity by a central difference along q'
    vc0 = (_com(free, q + eps * dq) - _com(free, q - eps * dq)) / (2 * eps)
    drift = {}
    for h in (0.0005, 0.00025):
        plant = RigidContactPlant(fun, RigidPlantOptions(substep=h))
        plant.reset(q, dq, theta, np.zeros(6))
        assert plant.contacts == ("air", "air")
        E0 = _energy(free, fun, plant.x)
        for _ in range(500):
            plant.step(np.zeros(6), 0.001)
        drift[h] = abs(_energy(free, fun, plant.x) - E0)
        assert plant.t == pytest.approx(0.5) and plant.events == [] and plant.violations == []
    assert drift[0.00025] < 1e-4  # J, of about 507 J (kinetic and spring energy about 5 J)
    assert drift[0.0005] > 16 * drift[0.00025]  # at least fourth order: RK4
    t = plant.t
    expect = _com(free, q) + vc0 * t + np.array([0.0, -0.5 * free.gravity * t ** 2])
    np.testing.assert_allclose(_com(free, plant.q), expect, atol=1e-8)


def test_static_stance_stays_put_with_the_weight_on_the_feet(biped):
    q, theta, u = _static_stance(biped)
    plant = RigidContactPlant(floating_functions(biped))
    plant.reset(q, np.zeros(9), theta, np.zeros(6))
    assert "air" not in plant.contacts and not plant.violations
    for _ in range(500):
        plant.step(u, 0.001)
        s = plant.sample()
        assert s.left.F_z + s.right.F_z == pytest.approx(biped.mass * biped.gravity, abs=1e-8)
    assert np.abs(s.q - q).max() < 1e-9 and np.abs(s.theta - theta).max() < 1e-9
    assert [e.event for e in plant.events] == ["touchdown_flat", "touchdown_flat"]  # the start
    assert plant.violations == []
    for side in SIDES:
        c = getattr(s, side)
        sole = plant.dynamics.sites(s.q)
        assert sole[site_index(side, "heel_x")] <= c.cop <= sole[site_index(side, "toe_x")]


def _drop(biped, pitch: float, mu: float = 0.8, duration: float = 0.5):
    """Drop the static stance from 1 cm (base pitched), motors held by a PD on their angles."""
    q, theta, u0 = _static_stance(biped)
    q = q.copy()
    q[1] += 0.01
    q[2] += pitch
    plant = RigidContactPlant(floating_functions(biped), RigidPlantOptions(mu=mu))
    plant.reset(q, np.zeros(9), theta, np.zeros(6))
    samples, lowest = [], {"held": 0.0, "released": 0.0}
    for _ in range(int(round(duration / 0.001))):
        s = plant.sample()
        samples.append(s)
        plant.step(u0 + 20.0 * (theta - s.theta) - 2.0 * s.dtheta, 0.001)
        sites = plant.dynamics.sites(plant.q)
        for side, state in zip(SIDES, plant.contacts):
            for p in ("heel", "toe"):
                kind = "held" if p in HELD_POINTS[state] else "released"
                lowest[kind] = min(lowest[kind], sites[site_index(side, f"{p}_z")])
    return plant, samples, lowest


@pytest.mark.slow
def test_a_drop_lands_on_the_soles_with_viable_reactions(biped):
    plant, samples, lowest = _drop(biped, 0.0)
    assert samples[0].left.state == samples[0].right.state == "air"
    first = plant.events[0]
    # free fall of 1 cm takes sqrt(2 h / g) = 45 ms (the legs move a little in flight)
    assert first.event.startswith("touchdown") and abs(first.t - math.sqrt(2 * 0.01 / biped.gravity)) < 0.005
    # every touchdown is projected onto the ground and the held points stay there; a released point
    # is at most its speed times the substep below it (a point that reached the ground within the
    # substep its foot's other point landed in, and leaves it: 3 um at 3 mm/s)
    assert lowest["held"] > -1e-6 and lowest["released"] > -1e-5
    for s in samples:
        for side in SIDES:
            c = getattr(s, side)
            if c.state == "air":
                continue
            assert c.F_z > 0
            sole = plant.dynamics.sites(s.q)
            if c.state == "flat":  # the cop on the sole, up to the pull the plant tolerates (per unit mass)
                heel, toe = sole[site_index(side, "heel_x")], sole[site_index(side, "toe_x")]
                share = (c.cop - heel) / (toe - heel)
                assert max(-share, share - 1.0, 0.0) * c.F_z / biped.mass <= COMPLEMENTARITY_TOLERANCE["settle"]
            else:  # an edge contact's centre of pressure is its edge
                assert c.cop == pytest.approx(sole[site_index(side, f"{c.state}_x")], abs=1e-12)
    final = samples[-1]
    assert final.left.state != "air" and final.right.state != "air"
    # held points do not move (up to the stabilisation's corrections)
    fun = floating_functions(biped)
    J = np.array(fun.sites(plant.q, plant.dq)[1])
    assert np.abs(J[list(constraint_rows(plant.contacts))] @ plant.dq).max() < 1e-3


def test_a_pitched_drop_lands_on_the_heels_first(biped):
    plant, _, lowest = _drop(biped, -0.08, duration=0.1)
    first = [e for e in plant.events if e.event.startswith("touchdown")][:1]
    assert first and first[0].event == "touchdown_heel"
    assert any(e.event == "touchdown_flat" for e in plant.events)
    assert lowest["held"] > -1e-6 and lowest["released"] > -1e-5


def _slip_velocity(plant, sample, side):
    """The tangential velocity of a held foot (ankle x' flat, the edge's x' on an edge)."""
    state = getattr(sample, side).state
    J = plant.dynamics.site_values(sample.q, sample.dq)[1]
    return J[site_index(side, CONTACT_SITES[state][0])] @ sample.dq


def test_on_a_slippery_floor_a_foot_slides_against_its_motion_and_the_energy_falls(biped):
    """mu = 0.05, the static stance with the drives unpowered (u = 0): a foot slides (slip_start),
    its friction force is -mu F_z sign(v) (on the cone, against the slip velocity) and the
    mechanical energy (links, motors, springs) falls at every period; every loaded foot keeps
    mu F_z - |F_x| >= 0."""
    mu = 0.05
    q, theta, _ = _static_stance(biped)
    fun = floating_functions(biped)
    plant = RigidContactPlant(fun, RigidPlantOptions(mu=mu))
    plant.reset(q, np.zeros(9), theta, np.zeros(6))
    energy, slid = [], 0
    for _ in range(200):
        s = plant.sample()
        energy.append(_energy(biped, fun, plant.x))
        for side in SIDES:
            c = getattr(s, side)
            if c.state == "air":
                continue
            assert mu * c.F_z - abs(c.F_x) >= -1e-9
            v = _slip_velocity(plant, s, side)
            if c.slipping and abs(v) > 1e-5:
                assert c.F_x == pytest.approx(-mu * c.F_z * math.copysign(1.0, v), rel=1e-12)
                slid += 1
            elif not c.slipping:
                assert abs(v) < 1e-6  # a sticking foot does not move
        plant.step(np.zeros(6), 0.001)
    assert slid > 50 and any(e.event == "slip_start" for e in plant.events)
    assert np.diff(energy).max() < 0.0
    assert energy[0] - energy[-1] > 0.05  # J


def test_a_slide_ends_in_sticking(biped):
    """The static stance (motors holding it) set down moving forward at 0.2 m/s: the touchdown's
    sticking impulse would leave the cone (no normal velocity to push against), so the feet slide;
    friction stops them within a few hundredths of a second, and both stick (``stick``) and stay
    stuck."""
    q, theta, u = _static_stance(biped)
    plant = RigidContactPlant(floating_functions(biped))
    dq = np.zeros(9)
    dq[0] = 0.2
    plant.reset(q, dq, theta, np.zeros(6))
    first = plant.sample()
    assert first.left.slipping and first.right.slipping
    heel0 = [plant.dynamics.sites(plant.q)[site_index(side, "heel_x")] for side in SIDES]
    for _ in range(100):
        plant.step(u, 0.001)
    s = plant.sample()
    sticks = {e.foot: e.t for e in plant.events if e.event == "stick"}
    assert set(sticks) == set(SIDES) and max(sticks.values()) < 0.05, plant.events
    assert not any(e.event == "slip_start" and e.t > min(sticks.values()) for e in plant.events)
    for side in SIDES:
        assert not getattr(s, side).slipping and abs(_slip_velocity(plant, s, side)) < 1e-6
    moved = [plant.dynamics.sites(plant.q)[site_index(side, "heel_x")] - x0 for side, x0 in zip(SIDES, heel0)]
    assert all(0.0 < d < 0.2 * 0.05 for d in moved), moved  # slid forward, less than v0 times the slide


def test_a_slide_that_stops_within_the_substep_sticks_at_once(biped):
    """The same stance set down at 10 um/s: the touchdown still takes the sliding impulses (they scale
    with the velocity), but friction would stop the feet within about 10 um/s / (mu g) = 1.3 us, far
    inside the substep, so they stick at the touchdown instant (``stick`` at t = 0): the sample
    reports the sticking reactions (the sliding ones differ by tens of newtons: F_x -49.7 N against
    +2.2 N on the left foot) and no slip velocity; a slide held for the substep instead reverses."""
    q, theta, u = _static_stance(biped)
    plant = RigidContactPlant(floating_functions(biped))
    dq = np.zeros(9)
    dq[0] = 1e-5
    plant.reset(q, dq, theta, np.zeros(6))
    s = plant.sample()
    assert {e.foot for e in plant.events if e.event == "stick" and e.t == 0.0} == set(SIDES), plant.events
    sticking = plant.dynamics.reactions(plant.contacts, plant.x)
    sliding = plant.dynamics.reactions(plant.contacts, plant.x, np.full(2, plant.options.mu))
    for side in SIDES:
        c = getattr(s, side)
        assert not c.slipping and abs(_slip_velocity(plant, s, side)) < 1e-12
        assert (c.F_x, c.F_z) == pytest.approx((sticking[side].F_x, sticking[side].F_z), abs=1e-9)
        assert abs(sliding[side].F_x - c.F_x) > 10.0  # N: what a sample of the slide would report
    for _ in range(20):
        plant.step(u, 0.001)
        assert not any(e.event == "slip_start" for e in plant.events)


def test_options_are_checked():
    with pytest.raises(OptionError):
        RigidPlantOptions(substep=0.0)
    with pytest.raises(OptionError):
        RigidPlantOptions(mu=-1.0)


@pytest.mark.slow
def test_the_compiled_step_equals_the_virtual_machine(biped, tmp_path, monkeypatch):
    monkeypatch.setenv("HYBRIDWALK_CACHE", str(tmp_path))
    q, theta, u = _static_stance(biped)
    out = []
    for compiled in (False, True):
        plant = RigidContactPlant(floating_functions(biped), RigidPlantOptions(compiled=compiled))
        plant.reset(q, np.zeros(9), theta, np.zeros(6))
        for _ in range(50):  # the motors pushed off their equilibrium: the robot moves on its feet
            plant.step(u + 0.2, 0.001)
        out.append(plant.x.copy())
    assert np.abs(out[0] - np.concatenate([q, theta, np.zeros(15)])).max() > 1e-4
    np.testing.assert_allclose(out[0], out[1], atol=1e-12, rtol=0)


def test_native_function_equals_casadi(tmp_path):
    import casadi as ca
    from hybridwalk.walk.jit import native_function
    a, b = ca.SX.sym("a", 4), ca.SX.sym("b", 2)
    f = ca.Function("native_check", [a, b], [ca.horzcat(a * b[0], ca.sin(a) + b[1]), ca.dot(a, a)])
    g = native_function(f, cache=tmp_path)
    rng = np.random.default_rng(2)
    for _ in range(3):
        x, y = rng.normal(size=4), rng.normal(size=2)
        got, want = g(x, y), f(x, y)
        assert [o.shape for o in got] == [(4, 2), (1, 1)]
        for o, w in zip(got, want):
            np.testing.assert_array_equal(o, np.array(w))


def _native_output(g, x):
    return g(x)[0].ravel()


def _external_output(g, x):
    return np.array(g(x)).ravel()


@pytest.mark.parametrize("loader, output", [("native_function", _native_output),
                                            ("compile_function", _external_output)])
def test_a_tampered_cached_library_is_rebuilt_not_used(tmp_path, loader, output):
    """A cached library replaced by one of another function with the same name (as a corrupted or
    planted file would be) is caught by the check against the virtual machine and rebuilt, by both
    loaders (ctypes for the rigid plant, casadi.external for the chain plant)."""
    import shutil

    import casadi as ca
    from hybridwalk.walk import jit
    load = getattr(jit, loader)
    a = ca.SX.sym("a", 3)
    good, bad = (ca.Function(f"tamper_check_{loader}", [a], [expr]) for expr in (ca.sin(a) * 2.0, ca.sin(a) * 2.0 + 1e-6))
    load(good, cache=tmp_path / "good")
    load(bad, cache=tmp_path / "bad")
    (lib,), (planted,) = (tuple((tmp_path / d).glob("*.so")) for d in ("good", "bad"))
    target = tmp_path / "cache" / lib.name
    target.parent.mkdir()
    shutil.copy(planted, target)  # the good function's name in the cache, the bad function's code
    x = np.array([0.1, -0.4, 0.3])
    np.testing.assert_array_equal(output(load(good, cache=target.parent), x), np.array(good(x)).ravel())
    assert target.read_bytes() != planted.read_bytes()  # rebuilt in place
    assert not list(target.parent.glob(".*.tmp"))


def test_buffered_function_equals_a_plain_call():
    import casadi as ca
    from hybridwalk.walk.jit import BufferedFunction
    a, b = ca.SX.sym("a", 4), ca.SX.sym("b", 2)
    f = ca.Function("buffered_check", [a, b], [ca.horzcat(a * b[0], ca.sin(a) + b[1]), ca.dot(a, a)])
    g = BufferedFunction(f)
    rng = np.random.default_rng(3)
    for _ in range(3):
        x, y = rng.normal(size=4), rng.normal(size=2)
        views = g.call_views(x, y)
        assert [o.shape for o in views] == [(4, 2), (1, 1)]
        for o, w in zip(views, f(x, y)):
            np.testing.assert_array_equal(o, np.array(w))


def test_the_plant_builds_for_a_foot_centred_on_the_ankle():
    """A foot reaching as far ahead as behind the ankle (COMAN with such a foot): the plant starts
    airborne (no contact to resolve in a straight-leg posture below the ground, where the held
    constraints are singular) and a reset on the ground then puts both feet on it, every contact
    problem resolved."""
    from hybridwalk.model import load_model
    from hybridwalk.model.feet import FootGeometry

    biped = planar_biped(load_model("coman"), FootGeometry(0.09, 0.1, 0.1))
    plant = RigidContactPlant(floating_functions(biped), RigidPlantOptions(compiled=False))
    assert plant.contacts == ("air", "air") and not plant.violations
    q = _standing(biped)
    plant.reset(q, np.zeros(9), np.zeros(6), np.zeros(6))
    assert "air" not in plant.contacts and not plant.violations


@pytest.mark.slow
def test_the_default_coman_walk_completes_within_the_friction_cone(coman, biped):
    """The 10 s COMAN walk (per-leg DS reference, shipped gains, drive limits) on the rigid plant
    with sliding: it completes; at every sample each loaded foot has mu F_z - |F_x| >= 0, except
    that a held foot's F_z may be slightly negative at a contact problem left unresolved (then, as
    it slides, mu F_z - |F_x| = -2 mu |F_z|, hundredths of a newton); the sliding samples are on the
    cone; the summary reports the slipping time, and the walk has some."""
    from pathlib import Path

    from hybridwalk.model.drives import shipped_drive_limits
    from hybridwalk.model.gains import load_gains
    from hybridwalk.walk.artifacts import open_artifacts
    from hybridwalk.walk.closed_loop import PhysicalOptions, simulate_physical, summarize_physical
    from hybridwalk.walk.trajectory import WalkOptions, plan_walk

    artifacts = open_artifacts(coman, Path(__file__).resolve().parents[1] / "derivations" / "coman")
    walk = plan_walk(artifacts, WalkOptions.for_duration(10.0))
    plant = RigidContactPlant(floating_functions(biped))
    mu = plant.options.mu
    r = simulate_physical(artifacts, load_gains(None, coman), walk, plant,
                          PhysicalOptions(drives=shipped_drive_limits(coman), ds_reference="per_leg", mu=mu))
    assert r.status == "completed", r.message
    held = r.contact != CONTACT_STATES.index("air")
    F_x, F_z = r.force[:, :, 0], r.force[:, :, 1]
    margin = mu * F_z - np.abs(F_x)
    assert np.all(margin[held] >= -2 * mu * np.maximum(0.0, -F_z[held]) - 1e-9)
    assert margin[held].min() > -0.5  # N
    np.testing.assert_allclose(np.abs(F_x[r.slipping]), mu * np.abs(F_z[r.slipping]), rtol=1e-12, atol=1e-12)
    feet = summarize_physical(r, walk, biped, coman)["feet"]
    dt = r.t[1] - r.t[0]
    for k, side in enumerate(SIDES):
        assert feet[side]["slipping_seconds"] == pytest.approx(r.slipping[:, k].sum() * dt)
    assert sum(feet[side]["slipping_seconds"] for side in SIDES) > 0.01
    # no slide held past its stop: a sample's sliding reaction holds while the foot slides (module
    # docstring); held for a substep after an impact, one reported 500.7 N = 2.9 m g at 1.534 s.
    # MuJoCo's peak on this walk is 195 N = 1.13 m g
    assert F_z.max() < 1.25 * biped.mass * biped.gravity


def test_sample_into_writes_the_sample_in_place(biped):
    """sample_into: the state [q; theta; q'; theta'] and each foot's (F_x, F_z, cop, state index,
    slipping) are sample()'s numbers, a sliding foot's too."""
    q, theta, _ = _static_stance(biped)
    plant = RigidContactPlant(floating_functions(biped), RigidPlantOptions(mu=0.05))
    plant.reset(q, np.zeros(9), theta, np.zeros(6))
    state, feet = np.zeros(30), np.zeros((2, 5))
    seen = set()
    for k in range(120):
        u = np.zeros(6) if k < 60 else np.full(6, 3.0)
        s, t = plant.sample(), plant.sample_into(state, feet)
        assert t == s.t
        np.testing.assert_array_equal(state, np.concatenate([s.q, s.theta, s.dq, s.dtheta]))
        for row, c in zip(feet, (s.left, s.right)):
            np.testing.assert_array_equal(row, [c.F_x, c.F_z, c.cop, CONTACT_STATES.index(c.state), c.slipping])
            seen.add((c.state, c.slipping))
        plant.step(u, 0.001)
    assert ("flat", True) in seen
