"""The switched closed loop: standing converges to the equilibrium, a 6-step walk visits the
phases in order with bounded errors, the FSM follows the simulated forces, the integrator
agrees with scipy, and the command line writes its files."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

from conftest import ROOT
from hybridwalk.cli import main
from hybridwalk.errors import OptionError
from hybridwalk.model.gains import gains_to_toml
from hybridwalk.model.modes import MODES, TRANSITIONS
from hybridwalk.walk.fsm import FsmOptions
from hybridwalk.walk.jit import compile_function
from hybridwalk.walk.outputs import simulation_files
from hybridwalk.walk.plant import Plant, foot_forces
from hybridwalk.walk.sim import SimOptions, simulate
from hybridwalk.walk.trajectory import WalkOptions, plan_walk

#: The bounds this suite holds the 6-step walk to (docs/simulation.md refers to them).
TRACKING_BOUND_RAD = 0.3     # max |E^+ (q - q_d)| in the active mode's coordinates
COM_BOUND_M = 0.05


@pytest.fixture(scope="module")
def six_steps(coman_artifacts, walk_gains):
    walk = plan_walk(coman_artifacts, WalkOptions(n_steps=6))
    return walk, simulate(coman_artifacts, walk_gains, walk)


@pytest.mark.slow
def test_standing_in_ds_converges_to_the_equilibrium(coman, coman_artifacts, coman_derivations, walk_gains):
    """Theorem 2 in simulation: from a perturbed state, standing at a fixed posture (the FSM held
    in DS, so that the perturbation's ZMP excursion cannot switch it) converges to (q_d, theta_eq)."""
    walk = plan_walk(coman_artifacts, WalkOptions(n_steps=0, stand_before=8.0))  # slowest mode: tau ~ 0.65 s
    kick = np.zeros(18)
    kick[:3] = [0.03, -0.03, 0.02]
    kick[3:9] = 0.02
    held = SimOptions(fsm=FsmOptions(F_high=1e4, F_low=9e3))
    r = simulate(coman_artifacts, walk_gains, walk, held, perturbation=kick)
    assert r.status == "completed" and set(r.mode) == {MODES.index("ds")}
    # the equilibrium, independently: q = q_d, motors from the motor equation at rest with each
    # spring on its own leg, V (K1 (S q_d - theta) + u_gc) = P (theta - S q_d - E_m^T d)
    ds = coman.mode("ds")
    E, Em, S, P, V = coman.embedding("ds"), coman.motor_embedding("ds"), ds.S, ds.P, ds.V
    K1 = walk_gains.mode("ds").K1
    q_phys = walk.q[0]
    q_d = np.linalg.pinv(E) @ q_phys
    d = q_phys - E @ q_d
    tau = np.asarray(sp.lambdify([coman_derivations["ds"].q], coman_derivations["ds"].tau_g)(q_d), dtype=float).ravel()
    u_gc = -(K1 / P + 1 / V) * (np.linalg.pinv(S.T) @ tau)
    theta = (V * K1 * (S @ q_d) + V * u_gc + P * (S @ q_d + Em.T @ d)) / (V * K1 + P)
    # ... and it is an equilibrium of the DS joints, eq. (30): S^T P (S q_d - theta + E_m^T d) = tau_g0(q_d)
    np.testing.assert_allclose(S.T @ (P * (S @ q_d - theta + Em.T @ d)), tau, atol=1e-9)
    start = np.linalg.norm(r.x[0, :6] - q_phys) + np.linalg.norm(r.x[0, 6:12] - Em @ theta)
    np.testing.assert_allclose(r.x[-1, :6], q_phys, atol=1e-6)
    np.testing.assert_allclose(r.x[-1, 6:12], Em @ theta, atol=1e-6)
    np.testing.assert_allclose(r.x[-1, 12:], 0.0, atol=1e-5)
    end = np.linalg.norm(r.x[-1, :6] - q_phys) + np.linalg.norm(r.x[-1, 6:12] - Em @ theta)
    assert end < 1e-5 * start


@pytest.mark.slow
def test_six_step_walk(six_steps):
    walk, r = six_steps
    assert r.status == "completed" and np.all(np.isfinite(r.x))
    segs = r.segments()
    assert [m for m, _, _ in segs] == ["ds"] + ["lss", "ds", "rss", "ds"] * 3
    q = r.x[:, :6]
    err = np.zeros(len(r.t))
    for i, m in enumerate(MODES):
        sel = r.mode == i
        Ep = np.linalg.pinv(walk.embeddings[m])
        err[sel] = np.abs((q[sel] - r.q_d[sel]) @ Ep.T).max(axis=1)
    assert err.max() < TRACKING_BOUND_RAD
    assert np.abs(r.com - walk.com).max() < COM_BOUND_M
    assert np.abs(r.u).max() < r.options.u_max                      # no saturation
    # the feet end where the plan puts them, after lifting clear of the ground in every step
    np.testing.assert_allclose(r.ankle_left[-1, 0], walk.ankle_left[-1, 0], atol=0.01)
    np.testing.assert_allclose(r.ankle_right[-1, 0], walk.ankle_right[-1, 0], atol=0.01)
    for m, a, b in segs:
        if m != "ds":
            sel = (r.t >= a) & (r.t < b)
            assert r.sole_other[sel].max() > 0.02
    landings = [sw.landing_height for sw in r.switches if sw.target == "ds"]
    assert len(landings) == 6 and np.abs(landings).max() < 0.01


def test_double_support_keeps_both_feet_flat_on_the_ground(coman, coman_artifacts, six_steps):
    """In DS the physical legs are re-solved about the DS state: through the generated RSS chain
    from the right foot, the left foot is flat at its welded position."""
    walk, r = six_steps
    k = np.flatnonzero(r.mode == MODES.index("ds"))[::40]
    q = r.x[k, :6]
    E = coman.embedding("rss")
    joints = np.asarray(coman_artifacts.function("rss", "joint_positions").map(len(k))((q @ E).T))
    joints = joints.reshape(2, 7, -1, order="F")
    np.testing.assert_allclose(r.ankle_right[k, 0] + joints[0, 5], r.ankle_left[k, 0], atol=1e-8)
    np.testing.assert_allclose(joints[1, 5], 0.0, atol=1e-8)
    np.testing.assert_allclose((q @ E).sum(axis=1), 0.0, atol=1e-8)   # left foot flat


def test_every_switch_is_a_guard_on_the_filtered_forces(six_steps):
    walk, r = six_steps
    rows = {(t.source, t.target): t for t in TRANSITIONS}
    plan_starts = [a for _, a, _ in walk.phases]
    for sw in r.switches:
        k = int(np.searchsorted(r.t, sw.t))
        F_L, F_R = r.F_filtered[k]
        values = {"F_L": F_L, "F_R": F_R, "F_high": r.fsm.F_high, "F_low": r.fsm.F_low}
        assert all(a.holds(values) for a in rows[(sw.source, sw.target)].guard)
    # the switches do not happen on the plan's clock
    offsets = [min(abs(sw.t - a) for a in plan_starts) for sw in r.switches]
    assert max(offsets) > 0.05


def test_foot_forces_follow_newton_and_the_lever_rule(coman, six_steps):
    """F_L + F_R = F_z; standing, F_z is the weight; in single support F_z = m (g + z_G'') with
    z_G'' from finite differences of the logged CoM height; in DS the split is the lever rule at
    the ZMP between the welded ankles."""
    walk, r = six_steps
    np.testing.assert_allclose(r.F_L + r.F_R, r.F_z, rtol=1e-12, atol=1e-9)
    mass = sum(link.mass for link in coman.mode("rss").links) + coman.mode("rss").links[-1].mass
    np.testing.assert_allclose(r.F_z[:5], mass * 9.81, rtol=1e-6)  # at rest; DS chain + feet: 17.650004 kg
    dt = r.t[1] - r.t[0]
    acc = (r.com[2:, 1] - 2 * r.com[1:-1, 1] + r.com[:-2, 1]) / dt ** 2
    for m, a, b in r.segments():
        if m != "ds":
            k = np.flatnonzero((r.t > a + 0.4) & (r.t < b - 0.3))  # away from the switches' ringing
            np.testing.assert_allclose(r.F_z[k], mass * (9.81 + acc[k - 1]), atol=0.02 * mass * 9.81)
    ds = np.flatnonzero(r.mode == MODES.index("ds"))[::50]
    for k in ds:
        expect = foot_forces(r.F_z[k], r.zmp[k], r.ankle_left[k, 0], r.ankle_right[k, 0])
        np.testing.assert_allclose((r.F_L[k], r.F_R[k]), expect, rtol=1e-9, atol=1e-9)


@pytest.mark.slow
def test_the_clock_does_not_switch(coman_artifacts, walk_gains):
    """With F_high above the robot's weight no foot can exceed it: the plan steps, the FSM and
    the plant stay in double support, and the feet stay on the ground."""
    walk = plan_walk(coman_artifacts, WalkOptions(n_steps=1))
    r = simulate(coman_artifacts, walk_gains, walk, SimOptions(fsm=FsmOptions(F_high=1e4, F_low=9e3)))
    assert set(r.mode) == {MODES.index("ds")} and not r.switches
    assert "lss" in [m for m, _, _ in walk.phases]
    np.testing.assert_allclose(r.ankle_right[:, 1], walk.options.foot.sole_height, atol=1e-12)


@pytest.mark.slow
def test_rk4_step_agrees_with_scipy(coman, coman_artifacts, six_steps):
    """100 control periods of the RSS step (contact inactive: swing foot in the air) against
    DOP853 on the generated forward_dynamics with the same held voltages."""
    walk, r = six_steps
    plant = Plant(coman_artifacts)
    k = next(i for i in range(len(r.t)) if r.mode[i] == MODES.index("rss") and r.sole_other[i] > 0.02)
    x0, u = r.x[k].copy(), r.u[k].copy()
    step = plant.step["rss"]
    x = x0
    for _ in range(100):
        x, y, _ = (np.asarray(v).ravel() for v in step(x, u, [0.12, 0.0]))
        assert y[7] > 0.005  # sole above the ground: no contact force
    E, Em = coman.embedding("rss"), coman.motor_embedding("rss")
    fd = coman_artifacts.function("rss", "forward_dynamics")
    xb0 = np.concatenate([E.T @ x0[:6], Em.T @ x0[6:12], E.T @ x0[12:18], Em.T @ x0[18:]])
    sol = solve_ivp(lambda t, z: np.asarray(fd(z, Em.T @ u)).ravel(), (0, 100 * plant.options.dt), xb0,
                    method="DOP853", rtol=1e-11, atol=1e-12)
    xb = sol.y[:, -1]
    ref = np.concatenate([E @ xb[:6], Em @ xb[6:12], E @ xb[12:18], Em @ xb[18:]])
    np.testing.assert_allclose(x[:12], ref[:12], atol=1e-6)     # rad, after 0.1 s
    np.testing.assert_allclose(x[12:], ref[12:], atol=1e-4)     # rad/s


def test_compiled_functions_equal_the_vm_and_are_cached(tmp_path):
    import casadi as ca
    z = ca.SX.sym("z", 3)
    f = ca.Function("hw_test_f", [z], [ca.vertcat(ca.sin(z[0]) * z[1], z[2] ** 3 - ca.cos(z[1]))])
    try:
        g = compile_function(f, cache=tmp_path)
    except Exception as exc:  # no compiler in this environment
        pytest.skip(str(exc))
    v = np.array([0.3, -1.2, 2.0])
    np.testing.assert_array_equal(np.asarray(g(v)), np.asarray(f(v)))
    (lib,) = tmp_path.glob("*.so")
    stamp = lib.stat().st_mtime_ns
    compile_function(f, cache=tmp_path)
    assert [p.name for p in tmp_path.glob("*.so")] == [lib.name] and lib.stat().st_mtime_ns == stamp


@pytest.mark.slow
def test_outputs_are_complete_and_deterministic(coman, coman_artifacts, walk_gains):
    walk = plan_walk(coman_artifacts, WalkOptions(n_steps=1))
    r = simulate(coman_artifacts, walk_gains, walk)
    files = simulation_files(r, walk, coman)
    assert set(files) == {"timeseries.npz", "timeseries.csv", "switches.csv", "summary.json", "fig5_joint_tracking.png",
                          "fig6_com_feet.png", "fig7_foot_forces.png", "fig8_voltages.png", "fig_modes.png"}
    again = simulation_files(r, walk, coman)
    for name, data in files.items():
        if name.endswith((".png", ".npz", ".csv")):
            assert data == again[name], name
        if name.endswith(".png"):
            assert data.startswith(b"\x89PNG") and b"Software" not in data
    arrays = np.load(io.BytesIO(files["timeseries.npz"]))
    np.testing.assert_array_equal(arrays["x"], r.x)
    summary = json.loads(files["summary.json"])
    assert summary["mode_sequence"] == ["ds", "lss", "ds"] and summary["fsm"]["F_high_N"] == r.fsm.F_high
    assert len(files["switches.csv"].decode().splitlines()) == 1 + len(r.switches)


@pytest.mark.slow
def test_cli_simulate(tmp_path, walk_gains, capsys):
    gains = tmp_path / "gains.toml"
    gains.write_text(gains_to_toml(walk_gains))
    out = tmp_path / "sim"
    args = ["simulate", "--duration", "2.0", "--gains", str(gains), "--out", str(out), "--no-compile",
            "--derivations", str(ROOT / "derivations")]
    assert main(args) == 0
    assert (out / "walk" / "coman" / "fig7_foot_forces.png").is_file() and (out / "walk" / "coman" / "summary.json").is_file()
    assert "modes: DS" in capsys.readouterr().out
    assert main(args + ["--drive-limits", "shipped", "--gc-ramp", "0.02"]) == 0
    summary = json.loads((out / "walk" / "coman" / "summary.json").read_text())
    assert summary["drives"]["limits"]["drives"]["l_knee"]["current_limit_A"] == 12.0 and summary["gc_ramp_s"] == 0.02
    assert "drives (shipped: hybridwalk/data/drives/coman.toml)" in capsys.readouterr().out


@pytest.mark.parametrize("extra,message", [  # --duration: tests/test_cli.py (NUMBER_ERRORS)
    (["--gains", "missing.toml"], "missing.toml: no such gain file"),
    (["--drive-limits", "missing.toml"], "missing.toml: no such drive limits file"),
])
def test_cli_simulate_errors(tmp_path, capsys, extra, message):
    out = tmp_path / "sim"
    code = main(["simulate", "--out", str(out), "--derivations", str(ROOT / "derivations"), *extra])
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


@pytest.mark.slow
def test_walk_with_the_shipped_gains(coman, coman_artifacts):
    """The default `hybridwalk simulate`: the synthesised gains of hybridwalk/data/gains/coman.toml walk
    6 steps with every phase in order (looser bounds than the stiffer fixture gains above)."""
    from hybridwalk.model.gains import load_gains

    walk = plan_walk(coman_artifacts, WalkOptions(n_steps=6))
    r = simulate(coman_artifacts, load_gains(None, coman), walk)
    assert r.status == "completed" and np.all(np.isfinite(r.x))
    assert [m for m, _, _ in r.segments()] == ["ds"] + ["lss", "ds", "rss", "ds"] * 3
    err = np.zeros(len(r.t))
    for i, m in enumerate(MODES):
        sel = r.mode == i
        err[sel] = np.abs((r.x[sel, :6] - r.q_d[sel]) @ np.linalg.pinv(walk.embeddings[m]).T).max(axis=1)
    assert err.max() < 0.4
    assert np.abs(r.com - walk.com).max() < 0.06


def test_the_force_figure_shows_every_force(six_steps):
    """Fig. 7's axes contain the whole simulated force (nothing clipped at 2 F_high)."""
    import matplotlib.pyplot as plt

    from hybridwalk.walk.outputs import fig_foot_forces

    result = six_steps[1]
    fig = fig_foot_forces(result)
    try:
        for ax, force in zip(fig.axes[:2], (result.F_R, result.F_L)):
            lo, hi = ax.get_ylim()
            assert lo <= force.min() and force.max() <= hi
    finally:
        plt.close(fig)
@pytest.mark.slow
def test_walk_with_comans_drive_limits(coman, coman_artifacts):
    """The shipped gains with COMAN's drive limits (12 A, 24 V; hybridwalk/data/drives/coman.toml):
    the walk keeps its phases and tracking; the knees' current limit binds after the lift-offs and
    no sampled motor torque exceeds 12 A x D/V = 49.6 N m; the summary counts what the run logged."""
    from hybridwalk.model.drives import shipped_drive_limits
    from hybridwalk.model.gains import load_gains
    from hybridwalk.walk.sim import summarize

    walk = plan_walk(coman_artifacts, WalkOptions(n_steps=6))
    gains = load_gains(None, coman)
    r = simulate(coman_artifacts, gains, walk, SimOptions(drives=shipped_drive_limits(coman)))
    free = simulate(coman_artifacts, gains, walk)
    assert r.status == "completed"
    assert [m for m, _, _ in r.segments()] == [m for m, _, _ in free.segments()]
    s, s_free = summarize(r, walk, coman), summarize(free, walk, coman)
    assert s["tracking_error_rad"]["active_mode_max"] < 0.4
    tau = 6.175 * r.u - 25.52 * r.x[:, 18:24]
    assert np.abs(tau).max() <= 12 * 25.52 / 6.175 * (1 + 1e-12)
    assert np.abs(6.175 * free.u - 25.52 * free.x[:, 18:24]).max() > 70    # unlimited: about 80 N m
    d = s["drives"]
    changed = r.u != r.u_raw
    dt = r.t[1] - r.t[0]
    for i, name in enumerate(coman.physical_joints):
        assert d["per_drive"][name]["saturated_s"] == pytest.approx(changed[:, i].sum() * dt)
        assert d["per_drive"][name]["peak_abs_motor_torque_Nm"] == pytest.approx(np.abs(tau[:, i]).max())
    for knee in ("l_knee", "r_knee"):
        assert d["per_drive"][knee]["current_limited_s"] > 0 and d["per_drive"][knee]["peak_abs_current_A"] == \
            pytest.approx(12.0)
    assert d["limits"]["source"] == "shipped: hybridwalk/data/drives/coman.toml"
    assert s_free["drives"]["saturated_s_any"] == 0.0 and s_free["drives"]["limits"]["source"] == "voltage only, 100 V"
    assert d["switch_voltage_jump_V"]["max"] < s_free["drives"]["switch_voltage_jump_V"]["max"]
    with pytest.raises(OptionError, match="either as u_max or in drives"):
        SimOptions(u_max=24.0, drives=shipped_drive_limits(coman))


@pytest.mark.slow
def test_the_rate_feedforward_tracks_the_moving_reference_better(coman, coman_artifacts):
    """A measured fact, not a theorem (the feedforward is beyond the paper): on a two-step walk
    with the shipped gains, the feedforwards keep the phases and lower the largest tracking error,
    none > motor > rates (the numbers: docs/simulation.md)."""
    from hybridwalk.model.gains import load_gains
    from hybridwalk.walk.sim import summarize

    walk = plan_walk(coman_artifacts, WalkOptions(n_steps=2))
    gains = load_gains(None, coman)
    runs = {ff: simulate(coman_artifacts, gains, walk, SimOptions(feedforward=ff)) for ff in ("none", "motor", "rates")}
    assert all(r.status == "completed" for r in runs.values())
    assert {tuple(m for m, _, _ in r.segments()) for r in runs.values()} == {("ds", "lss", "ds", "rss", "ds")}
    error = {ff: summarize(r, walk, coman)["tracking_error_rad"]["active_mode_max"] for ff, r in runs.items()}
    assert error["none"] > error["motor"] > error["rates"], error
    assert {summarize(r, walk, coman)["feedforward"] for r in runs.values()} == {"none", "motor", "rates"}
