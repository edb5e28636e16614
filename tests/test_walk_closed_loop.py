"""The closed loop on a physical plant (MuJoCo): initial state, a short walk, the CLI switch."""

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from hybridwalk.cli import main
from hybridwalk.errors import OptionError
from hybridwalk.model.biped import SIDES, frames, planar_biped, world_point
from hybridwalk.model.gains import load_gains
from hybridwalk.walk.artifacts import open_artifacts
from hybridwalk.walk.closed_loop import (PhysicalOptions, physical_summary_text, simulate_physical, standing_state,
                                         static_split, summarize_physical)
from hybridwalk.walk.physical_outputs import PHYSICAL_TIMING_KEYS, PHYSICAL_WALK_FILES
from hybridwalk.walk.trajectory import WalkOptions, plan_walk

ROOT = Path(__file__).resolve().parents[1]
mujoco = pytest.importorskip("mujoco")


@pytest.fixture(scope="module")
def biped(coman):
    return planar_biped(coman)


@pytest.fixture(scope="module")
def artifacts(coman):
    return open_artifacts(coman, ROOT / "derivations" / "coman")


@pytest.fixture(scope="module")
def one_step(artifacts):
    """One step after 0.3 s of standing: DS until 0.55 s (plan), then LSS."""
    return plan_walk(artifacts, WalkOptions(n_steps=1, stand_before=0.3))


def test_static_split_balances_gravity(biped):
    rng = np.random.default_rng(1)
    q = np.concatenate([[0.1, 0.5, 0.05], rng.uniform(-0.5, 0.5, 6)])
    tau, w = static_split(biped, q)
    # the residual of the static balance, recomputed from the potential energy by a finer difference
    h = 1e-5
    g = np.zeros(biped.n_q)
    J = np.zeros((2, 3, biped.n_q))
    for i in range(biped.n_q):
        e = np.zeros(biped.n_q)
        e[i] = h
        V = [sum(b.mass * biped.gravity * world_point(frames(biped, x)[b.name], b.com)[1] for b in biped.bodies)
             for x in (q + e, q - e)]
        g[i] = (V[0] - V[1]) / (2 * h)
        for k, s in enumerate(SIDES):
            J[k, :, i] = (np.array(frames(biped, q + e)[biped.foot_body(s)]) -
                          np.array(frames(biped, q - e)[biped.foot_body(s)])) / (2 * h)
    residual = g - np.concatenate([np.zeros(3), tau]) - J[0].T @ w[0] - J[1].T @ w[1]
    assert np.abs(residual).max() < 1e-6
    assert w[:, 1].sum() == pytest.approx(biped.mass * biped.gravity, rel=1e-6)


def test_the_walk_starts_with_both_feet_flat_at_its_ankles(biped, one_step):
    q, theta = standing_state(biped, one_step)
    f = frames(biped, q)
    for side, ankle in (("left", one_step.ankle_left[0]), ("right", one_step.ankle_right[0])):
        x, z, phi = f[biped.foot_body(side)]
        assert (x, z) == pytest.approx(tuple(ankle), abs=1e-6) and phi == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_array_equal(q[3:], one_step.q[0])
    assert q[2] == 0.0 and np.abs(theta - q[3:]).max() < 0.05


def test_a_short_mujoco_walk_stands_then_steps_on_its_left_foot(coman, biped, artifacts, one_step):
    from hybridwalk.walk.mujoco_plant import MujocoPlant

    gains = load_gains(None, coman)
    result = simulate_physical(artifacts, gains, one_step, MujocoPlant(biped),
                               PhysicalOptions(t_end=1.2, ds_reference="per_leg"))
    assert result.status == "completed", result.message
    assert len(result.t) == 1200 and np.all(np.isfinite(result.q))
    s = summarize_physical(result, one_step, biped, coman)
    assert s["mode_sequence"][:2] == ["ds", "lss"]
    assert s["segments"][0]["end"] > 0.3          # it stood first
    assert s["pre_roll"]["last_10ms_max_change"] < 1e-3 and not s["pre_roll"]["fsm_would_switch"]
    assert s["tracking_error_rad"]["max"] < 0.5 and s["com_error_m"]["max"] < 0.05
    assert abs(s["trunk_pitch_max_abs_rad"]) < 0.2
    # the left foot carries the robot in LSS, the right one swings in the air
    lss = result.mode == 1
    assert np.all(result.force[lss, 0, 1] > 0.5 * biped.mass * biped.gravity)
    assert np.any(result.contact[lss, 1] == 3)
    # how it ends: the last sample, the law's mode since the last switch, the guards' forces, the contacts
    end = s["end"]
    assert end["t_s"] == result.t[-1] and end["mode"] == s["mode_sequence"][-1] == "lss"
    assert end["since_s"] == result.switches[-1][0] == s["segments"][-1]["start"]
    assert [end["F_filtered_N"][f] for f in ("left", "right")] == result.F_filtered[-1].tolist()
    assert end["contact"]["left"] == "flat" and end["F_filtered_N"]["left"] > s["fsm"]["F_low_N"]
    # how near the joints come to their range ends (MuJoCo's end stops): the closest, per joint
    for b in (b for b in biped.bodies if b.joint is not None):
        q = result.q[:, 3 + biped.joints.index(b.joint)]
        assert s["joint_range_margin_min_rad"][b.joint] == min(q.min() - b.limits[0], b.limits[1] - q.max())
    assert min(s["joint_range_margin_min_rad"].values()) > 0
    json.dumps(s, allow_nan=False)
    assert "modes: DS LSS" in physical_summary_text(s, "here")
    # the configurations it visits per mode (the certificate's walk boxes): every sample in its box
    from hybridwalk.model.modes import pseudo_inverse
    from hybridwalk.walk.closed_loop import visited_ranges

    boxes = visited_ranges(result, coman)
    assert set(boxes) == {"ds", "lss"}
    for k, m in ((0, "ds"), (1, "lss")):
        Ep = pseudo_inverse(coman.embedding(m))
        q, q_d = result.q[result.mode == k, 3:] @ Ep.T, result.q_d[result.mode == k] @ Ep.T
        np.testing.assert_array_equal(boxes[m][:, 0], np.minimum(q.min(axis=0), q_d.min(axis=0)))
        np.testing.assert_array_equal(boxes[m][:, 1], np.maximum(q.max(axis=0), q_d.max(axis=0)))


def test_options_are_checked():
    with pytest.raises(OptionError, match="pre_roll"):
        PhysicalOptions(pre_roll=-1.0)
    with pytest.raises(OptionError, match="t_end"):
        PhysicalOptions(t_end=math.nan)


def test_cli_simulate_plant_mujoco_writes_its_summary(tmp_path, capsys):
    status = main(["simulate", "--plant", "mujoco", "--duration", "1.75", "--ds-reference", "per_leg",
                   "--out", str(tmp_path), "--derivations", str(ROOT / "derivations")])
    assert status == 0, capsys.readouterr()
    folder = tmp_path / "walk-mujoco-per_leg" / "coman"
    assert sorted(p.name for p in folder.iterdir()) == sorted(PHYSICAL_WALK_FILES)
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["plant"] == "mujoco" and summary["status"] == "completed"
    assert not set(PHYSICAL_TIMING_KEYS) & set(summary)   # the written summary is free of wall-clock figures
    assert summary["drives"]["limits"]["source"].startswith("voltage only")
    assert summary["mode_sequence"] == ["ds"]
    series = np.load(folder / "timeseries.npz")
    assert series["q"].shape == (len(series["t"]), 9) and series["t"][-1] >= 1.74
    assert str(folder) in capsys.readouterr().out


def test_cli_without_mujoco_is_one_line_and_exit_2(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco", None)   # import mujoco raises ImportError
    status = main(["simulate", "--plant", "mujoco", "--duration", "0.5", "--out", str(tmp_path),
                   "--derivations", str(ROOT / "derivations")])
    err = capsys.readouterr().err
    assert status == 2 and err.count("\n") == 1 and "pip install mujoco==4.1.0" in err
    assert not any(tmp_path.iterdir())


def test_the_rigid_plant_and_mujoco_walk_the_same_first_step(coman, biped, artifacts, one_step):
    """Two independent physical plants (hybridwalk's rigid contact on the sympy-derived dynamics,
    MuJoCo's soft contact on its own) under the same runtime: the same phases (DS, then LSS) with the
    DS stay within the report's phase tolerance, and every joint's tracking maximum within its
    tracking tolerance."""
    from hybridwalk.derivation.floating import floating_functions
    from hybridwalk.report.physical import PHASE_TOLERANCE_S, TRACKING_TOLERANCE_RAD
    from hybridwalk.walk.mujoco_plant import MujocoPlant
    from hybridwalk.walk.rigid_plant import RigidContactPlant

    gains = load_gains(None, coman)
    options = PhysicalOptions(t_end=1.2, ds_reference="per_leg")
    runs = {name: simulate_physical(artifacts, gains, one_step, plant, options)
            for name, plant in (("rigid", RigidContactPlant(floating_functions(biped))), ("mujoco", MujocoPlant(biped)))}
    segments = {name: r.segments() for name, r in runs.items()}
    for name, r in runs.items():
        assert r.status == "completed", (name, r.message)
        assert [m for m, _, _ in segments[name]][:2] == ["ds", "lss"], (name, segments[name])
    ds = {name: s[0][2] - s[0][1] for name, s in segments.items()}
    assert abs(ds["rigid"] - ds["mujoco"]) <= PHASE_TOLERANCE_S, ds
    err = {name: np.abs(r.q[:, 3:] - r.q_d).max(axis=0) for name, r in runs.items()}
    assert np.abs(err["rigid"] - err["mujoco"]).max() <= TRACKING_TOLERANCE_RAD, err


def test_a_plant_with_only_sample_runs_through_the_adapter_with_the_same_numbers(coman, biped, artifacts, one_step):
    """physical.sampler: a plant without sample_into (here MuJoCo behind the bare protocol) is read
    through write_sample(sample()); the walk equals the in-place one number for number."""
    from hybridwalk.walk.mujoco_plant import MujocoPlant
    from hybridwalk.walk.physical import sample_of, sampler, state_size, write_sample

    class BarePlant:
        def __init__(self):
            self._plant = MujocoPlant(biped)
            self.biped = biped

        def reset(self, *args, **kwargs):
            self._plant.reset(*args, **kwargs)

        def step(self, u, dt):
            self._plant.step(u, dt)

        def sample(self):
            return self._plant.sample()

    bare = BarePlant()
    assert sampler(bare) != bare._plant.sample_into and sampler(bare._plant) == bare._plant.sample_into
    gains = load_gains(None, coman)
    options = PhysicalOptions(t_end=0.3, ds_reference="per_leg", pre_roll=0.1)
    a = simulate_physical(artifacts, gains, one_step, MujocoPlant(biped), options)
    b = simulate_physical(artifacts, gains, one_step, bare, options)
    for name in ("mode", "q", "dq", "theta", "dtheta", "u", "u_raw", "force", "contact", "slipping", "F_filtered"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert a.pre_roll == b.pre_roll and a.switches == b.switches
    # write_sample and sample_of are each other's inverse
    s = bare.sample()
    state, feet = np.zeros(state_size(biped)), np.zeros((2, 5))
    assert write_sample(s, state, feet) == s.t
    back = sample_of(s.t, state, feet, biped.n_q)
    assert back.left == s.left and back.right == s.right
    for name in ("q", "dq", "theta", "dtheta"):
        np.testing.assert_array_equal(getattr(back, name), getattr(s, name))
