"""hybridwalk.tube_plants: the physical plants started in a certified funnel (3 ms of COMAN's right
support, built here): the state maps round-trip, the rigid plant stays inside and follows the
funnel's model, a start 20x outside leaves, MuJoCo's soft contact is measured, and a missing MuJoCo
is "not run"."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from hybridwalk.errors import OptionError
from hybridwalk.model.biped import planar_biped, site_index
from hybridwalk.model.gains import load_gains
from hybridwalk.tubes import FunnelOptions, funnel_along_walk, funnel_starts, simulate_in_funnel, tube_bytes

MODE = "rss"


@pytest.fixture(scope="module")
def setup(coman, coman_artifacts):
    from hybridwalk.derivation.floating import floating_functions
    from hybridwalk.walk.contact import ContactDynamics

    gains = load_gains(None, coman)
    run = funnel_along_walk(coman, gains, coman_artifacts, FunnelOptions(duration=0.003))
    assert run.record["verdict"] == "certified", run.record["message"]
    functions = floating_functions(planar_biped(coman))
    return json.loads(tube_bytes(run.record)), gains, functions, ContactDynamics(functions)


def test_the_state_maps_round_trip_and_put_the_support_foot_flat_at_rest(setup, coman):
    from hybridwalk.tube_plants import floating_state, mode_state
    record, gains, _, dyn = setup
    y = funnel_starts(record, coman, gains.mode(MODE), count=6, seed=1).y
    rng = np.random.default_rng(2)
    y = np.concatenate([y, y[:, :3] + rng.normal(size=(24, 3)) * np.r_[np.full(12, 0.01), np.full(12, 1.0)][:, None]], axis=1)
    frame = [site_index("right", k) for k in ("ankle_x", "ankle_z", "foot_angle")]
    for j in range(y.shape[1]):
        q, dq, theta, dtheta = floating_state(dyn, coman, MODE, y[:, j], ankle_x=0.3)
        assert np.abs(mode_state(coman, MODE, q, dq, theta, dtheta) - y[:, j]).max() < 1e-12
        s, J, _ = dyn.site_values(q, dq)
        np.testing.assert_allclose(s[frame], [0.3, dyn.biped.foot.sole_height, 0.0], atol=1e-12)
        assert np.abs(J[frame] @ dq).max() < 1e-12                       # the support foot at rest
        if j < 6:                                                        # the start set's: the swing foot in the air
            assert min(s[site_index("left", "heel_z")], s[site_index("left", "toe_z")]) > 1e-3


def test_the_rigid_plant_stays_inside_and_follows_the_funnels_model(setup, coman, coman_artifacts):
    """On a sticking flat foot the rigid plant's joints are the held-foot model's: 12 runs from the
    start set (its RK4 substep one window, every window node observed) stay inside (measured worst
    ratio 0.496, support ankle), with no contact event, FSM switch or saturation and the foot still
    (moved 2.5e-16 m), and their worst ratios are the funnel's model's own (simulate_in_funnel, same
    starts, RK4 of 10 steps per window) to 1e-6 (measured 8.6e-9 relative)."""
    from hybridwalk.tube_plants import plant_in_funnel
    from hybridwalk.walk.rigid_plant import RigidContactPlant, RigidPlantOptions
    record, gains, functions, dyn = setup
    plant = RigidContactPlant(functions, RigidPlantOptions(substep=1e-4))
    run = plant_in_funnel(record, coman, gains, coman_artifacts, plant, dyn, name="rigid", count=12, seed=3)
    assert np.all(run.worst < 1) and run.events == {}
    assert max(run.sink_max, run.tilt_max, run.slide_max) < 1e-9
    model = simulate_in_funnel(record, coman, gains.mode(MODE), coman_artifacts, count=12, substeps=10, seed=3)
    np.testing.assert_allclose(run.worst, model, rtol=1e-6)
    assert run.distance.shape == (30, 6) and run.t[0] == pytest.approx(record["t0"] + 1e-4)


def test_a_start_twenty_times_outside_the_start_set_leaves_the_funnel_on_the_rigid_plant(setup, coman, coman_artifacts):
    """The check can fail: from rho_0 x 20 (not certified) the rigid plant's solutions leave
    (measured worst ratio 10.7, support hip; the foot still sticks, no contact event)."""
    from hybridwalk.tube_plants import plant_in_funnel
    from hybridwalk.walk.rigid_plant import RigidContactPlant, RigidPlantOptions
    record, gains, functions, dyn = setup
    wide = copy.deepcopy(record)
    wide["rho0"] *= 20
    plant = RigidContactPlant(functions, RigidPlantOptions(substep=1e-4))
    run = plant_in_funnel(wide, coman, gains, coman_artifacts, plant, dyn, count=8, seed=3)
    assert run.worst.max() > 1


def test_mujoco_is_measured_and_its_soft_contact_sinks(setup, coman, coman_artifacts):
    """MuJoCo as the walk runs it (1 ms steps, observed at the 3 sample nodes), 40 runs: the numbers
    are finite; its support foot sinks into the floor (measured 1.8e-5 m in 3 ms) and turns (1.7e-6
    rad), which the rigid plant's does not, and its worst ratio is larger than the funnel's model's
    from the same starts (measured 0.874 against 0.542: inside on this 3 ms record, whose start set
    is wider; over the committed 20 ms record MuJoCo reaches 4.13, support knee, and leaves)."""
    from hybridwalk.tube_plants import MUJOCO_SINK, plant_in_funnel
    from hybridwalk.walk.mujoco_plant import MujocoPlant
    record, gains, _, dyn = setup
    run = plant_in_funnel(record, coman, gains, coman_artifacts, MujocoPlant(planar_biped(coman)), dyn,
                          name="mujoco", count=40, seed=3, every=10, sink=MUJOCO_SINK)
    assert run.distance.shape == (3, 6) and np.all(np.isfinite(run.distance)) and np.all(np.isfinite(run.worst))
    assert run.sink_max > 5e-6 and run.tilt_max > 5e-7
    model = simulate_in_funnel(record, coman, gains.mode(MODE), coman_artifacts, count=40, substeps=4, seed=3)
    assert run.worst.max() > model.max()


def test_funnel_plants_runs_both_and_says_not_run_without_mujoco(setup, coman, coman_artifacts, monkeypatch):
    from hybridwalk import tube_plants
    from hybridwalk.walk import mujoco_plant
    record, gains, _, _ = setup
    both = tube_plants.funnel_plants(record, coman, gains, coman_artifacts, rigid_count=2, mujoco_count=4)
    assert [both[k]["verdict"] for k in tube_plants.PLANTS] == ["numerical", "numerical", "numerical"]
    assert both["rigid"]["every"] == 1 and both["mujoco"]["every"] == 10 and both["mujoco"]["count"] == 4
    assert both["mujoco_stiff"]["every"] == 1 and both["mujoco_stiff"]["count"] == 4
    assert json.loads(json.dumps(both)) == both                           # plain numbers

    def absent(*_, **__):
        raise OptionError("the MuJoCo plant needs the Python package mujoco")
    monkeypatch.setattr(mujoco_plant, "MujocoPlant", absent)
    without = tube_plants.funnel_plants(record, coman, gains, coman_artifacts, rigid_count=2)
    for key in ("mujoco", "mujoco_stiff"):
        assert without[key] == {"plant": key, "verdict": "not_run",
                                "message": "the MuJoCo plant needs the Python package mujoco"}
    assert without["rigid"] == both["rigid"]                              # seeded: the same runs


def test_an_every_that_does_not_divide_a_sample_is_refused(setup, coman, coman_artifacts):
    from hybridwalk.tube_plants import plant_in_funnel
    record, gains, _, dyn = setup
    with pytest.raises(ValueError, match="every = 3 must divide the 10 windows per sample"):
        plant_in_funnel(record, coman, gains, coman_artifacts, None, dyn, every=3)


def test_with_plants_adds_the_runs_to_a_certified_record_only(setup, coman, coman_artifacts):
    from hybridwalk.tube_plants import with_plants
    record, gains, _, _ = setup
    refused = dict(record, verdict="not_found")
    assert with_plants(refused, coman, gains.modes, coman_artifacts) is refused
    added = with_plants(record, coman, gains.modes, coman_artifacts)
    assert "plants" not in record and {k: v for k, v in added.items() if k != "plants"} == record
    assert added["plants"]["rigid"]["count"] == 20 and added["plants"]["mujoco"]["count"] == 200


def test_with_the_rates_feedforward_the_rigid_plant_follows_the_funnels_model_too(setup, coman, coman_artifacts):
    """The walk's runtime with the feedforward (the reference's slope at each sample written beside
    q_d, physical) on the rigid plant gives the funnel model's own worst ratios (its
    ModeLoop.voltage with the feedforward): the two implementations of the law agree, inside."""
    from hybridwalk.tube_plants import plant_in_funnel
    from hybridwalk.walk.rigid_plant import RigidContactPlant, RigidPlantOptions
    _, gains, functions, dyn = setup
    run = funnel_along_walk(coman, gains, coman_artifacts, FunnelOptions(duration=0.002, feedforward="rates"))
    assert run.record["verdict"] == "certified", run.record["message"]
    record = json.loads(tube_bytes(run.record))
    plant = RigidContactPlant(functions, RigidPlantOptions(substep=1e-4))
    got = plant_in_funnel(record, coman, gains, coman_artifacts, plant, dyn, name="rigid", count=6, seed=4)
    model = simulate_in_funnel(record, coman, gains.mode(MODE), coman_artifacts, count=6, substeps=10, seed=4)
    assert np.all(got.worst < 1) and got.events == {}
    np.testing.assert_allclose(got.worst, model, rtol=1e-6)


def test_mujoco_with_a_stiff_contact_sinks_far_less_and_comes_closer_to_the_model(setup, coman, coman_artifacts):
    """MUJOCO_STIFF (the soles' and the floor's time constant 1 ms, 0.1 ms steps, every window node
    observed) against the walks' MuJoCo from the same 40 starts: the support foot sinks and turns
    less (measured over these 3 ms 2.9e-6 against 1.8e-5 m, 5.3e-7 against 1.7e-6 rad; over the
    committed 20 ms record 3.6e-6 against 2.3e-4 m), and the worst ratio is nearer the funnel model's own."""
    from hybridwalk.tube_plants import MUJOCO_SINK, MUJOCO_STIFF, plant_in_funnel
    from hybridwalk.walk.mjcf import MjcfOptions
    from hybridwalk.walk.mujoco_plant import MujocoPlant
    record, gains, _, dyn = setup
    runs = {name: plant_in_funnel(record, coman, gains, coman_artifacts, MujocoPlant(planar_biped(coman), options), dyn,
                                  name=name, count=40, seed=3, every=every, sink=MUJOCO_SINK)
            for name, options, every in (("soft", MjcfOptions(), 10), ("stiff", MjcfOptions(**MUJOCO_STIFF), 1))}
    soft, stiff = runs["soft"], runs["stiff"]
    assert stiff.distance.shape == (30, 6) and stiff.events == {}
    assert stiff.sink_max < 0.25 * soft.sink_max and stiff.tilt_max < 0.5 * soft.tilt_max
    model = simulate_in_funnel(record, coman, gains.mode(MODE), coman_artifacts, count=40, substeps=10, seed=3)
    assert np.abs(stiff.worst - model).max() < np.abs(soft.worst - model).max()
