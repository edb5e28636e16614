"""The controller runtime against a direct numpy evaluation of the paper's laws, and the C step
against the Python runtime."""

from __future__ import annotations

import shutil
import subprocess

import numpy as np
import pytest
import sympy as sp

from hybridwalk.model.drives import shipped_drive_limits
from hybridwalk.walk.controller import ControllerRuntime, Measurement, build_c_check, c_config_text, c_sources
from hybridwalk.errors import OptionError
from hybridwalk.walk.fsm import FsmOptions, FsmState

FSM = FsmOptions(F_high=150.0, F_low=100.0, dwell=0.05, filter_tau=0.02)


def paper_law(d, gains, q_d, q, theta, dq, dtheta):
    """Eqs. (7)/(8) (SS, S = I) and (11)/(12) (DS), in the mode's own coordinates, written out:
    u = K1 (S q_d - theta) - K2 theta' - K3 S q' - V^-1 (V K1 P^-1 + I) (S^T)^+ tau_g(q_d),
    tau_g from the sympy derivation (not the generated functions)."""
    mode = d.mode
    S, P, V = mode.S, mode.P, mode.V
    K1, K2, K3 = gains.K1, gains.K2, gains.K3
    tau = np.asarray(sp.lambdify([d.q], d.tau_g, "numpy")(q_d), dtype=float).ravel()
    split = np.linalg.pinv(S.T) @ tau
    u_gc = -(1.0 / V) * (V * K1 / P + 1.0) * split
    return K1 * (S @ q_d - theta) - K2 * dtheta - K3 * (S @ dq) + u_gc


def random_measurement(rng, n=6, t=0.0, F=(50.0, 50.0)):
    q = rng.uniform(-0.6, 0.6, n)
    return Measurement(t, q, q + rng.uniform(-0.05, 0.05, n), rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), *F)


@pytest.fixture(scope="module")
def runtime(coman_artifacts, walk_gains):
    return ControllerRuntime(coman_artifacts, walk_gains, FSM, u_max=1e6)


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["rss", "lss", "ds"])
def test_runtime_equals_the_paper_law(coman, coman_derivations, walk_gains, runtime, rng, mode):
    E, Em = coman.embedding(mode), coman.motor_embedding(mode)
    for _ in range(5):
        runtime.state = FsmState(mode, -1e9)
        m = random_measurement(rng, F=(120.0, 120.0))  # inside the hysteresis band: no switch
        q_d = rng.uniform(-0.6, 0.6, 6)
        cmd = runtime.step(m, q_d)
        assert cmd.mode == mode and not cmd.switched
        # the measurement in the mode's coordinates (E, E_m signed permutations; DS: the average)
        Ep, Emp = np.linalg.pinv(E), Em.T
        u_mode = paper_law(coman_derivations[mode], walk_gains.mode(mode), Ep @ q_d, Ep @ m.q, Emp @ m.theta,
                           Ep @ m.dq, Emp @ m.dtheta)
        np.testing.assert_allclose(cmd.u, Em @ u_mode, rtol=1e-12, atol=1e-10)


def test_per_leg_reference_adds_each_legs_offset_and_leaves_the_ds_joints_alone(coman, coman_artifacts, walk_gains, rng):
    avg = ControllerRuntime(coman_artifacts, walk_gains, FSM, u_max=1e6)
    own = ControllerRuntime(coman_artifacts, walk_gains, FSM, u_max=1e6, ds_reference="per_leg")
    m, q_d = random_measurement(rng, F=(120.0, 120.0)), rng.uniform(-0.6, 0.6, 6)
    du = own.step(m, q_d).u - avg.step(m, q_d).u
    ds = coman.mode("ds")
    Em = coman.motor_embedding("ds")
    per_drive = Em.T @ q_d - ds.S @ (np.linalg.pinv(coman.embedding("ds")) @ q_d)  # each drive's leg offset
    np.testing.assert_allclose(du, Em @ (walk_gains.mode("ds").K1 * per_drive), atol=1e-10)
    # the added torque V du cancels on each DS joint through the springs: S^T (P / V * V du) = 0
    np.testing.assert_allclose(ds.S.T @ (Em.T @ du), 0.0, atol=1e-10)


def test_saturation(coman_artifacts, walk_gains, rng):
    rt = ControllerRuntime(coman_artifacts, walk_gains, FSM, u_max=5.0)
    m = random_measurement(rng)
    cmd = rt.step(m, m.q + 1.0)  # a 1 rad error: far beyond 5 V
    assert np.abs(cmd.u).max() == 5.0 and cmd.saturated > 0


def gc_voltage(d, gains, q_d):
    """u_gc = -V^-1 (V K1 P^-1 + I) (S^T)^+ tau_g(q_d) in the mode's coordinates (sympy tau_g)."""
    mode = d.mode
    tau = np.asarray(sp.lambdify([d.q], d.tau_g, "numpy")(q_d), dtype=float).ravel()
    return -(1.0 / mode.V) * (mode.V * gains.K1 / mode.P + 1.0) * (np.linalg.pinv(mode.S.T) @ tau)


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["rss", "ds"])
def test_current_limit_is_a_band_around_the_back_emf(coman, coman_derivations, coman_artifacts, walk_gains, rng, mode):
    """With COMAN's limits (12 A, 24 V): the paper's law, then per drive the band
    |u - (D/V) theta'| <= 12 D / V^2 = 8.03 V and the supply |u| <= 24 V, written out here."""
    rt = ControllerRuntime(coman_artifacts, walk_gains, FSM, limits=shipped_drive_limits(coman))
    E, Em = coman.embedding(mode), coman.motor_embedding(mode)
    g, b = 25.52 / 6.175, 12 * 25.52 / 6.175 ** 2
    band_only = 0
    for _ in range(20):
        rt.state = FsmState(mode, -1e9)
        m = random_measurement(rng, F=(120.0, 120.0))
        q_d = m.q + rng.uniform(-0.15, 0.15, 6)
        cmd = rt.step(m, q_d)
        Ep = np.linalg.pinv(E)
        u = paper_law(coman_derivations[mode], walk_gains.mode(mode), Ep @ q_d, Ep @ m.q, Em.T @ m.theta,
                      Ep @ m.dq, Em.T @ m.dtheta)
        emf = g * (Em.T @ m.dtheta)
        expected = Em @ np.clip(np.clip(u, emf - b, emf + b), -24.0, 24.0)
        np.testing.assert_allclose(cmd.u, expected, rtol=1e-12, atol=1e-10)
        np.testing.assert_allclose(rt.u_raw, Em @ u, rtol=1e-12, atol=1e-10)
        band_only += int(np.sum((cmd.u != rt.u_raw) & (np.abs(cmd.u) < 24.0)))
        tau = 6.175 * cmd.u - 25.52 * m.dtheta   # the motor torque of the winding current
        assert np.all(np.abs(tau) <= 12 * 25.52 / 6.175 * (1 + 1e-12))
    assert band_only > 10   # the current limit, not the supply, is what binds here


@pytest.mark.slow
def test_gravity_compensation_ramp_carries_the_old_modes_term_and_fades(coman, coman_derivations, coman_artifacts,
                                                                       walk_gains, rng):
    """Bumpless transfer: at a DS -> LSS switch the ramped runtime adds E_m,ds u_gc,ds(q_d) -
    E_m,lss u_gc,lss(q_d) (sympy tau_g) to the plain one, w(t) = 1 - (t - t_s)/T of it later, none after T."""
    T, fsm = 0.02, FsmOptions(150.0, 100.0, dwell=0.0, filter_tau=0.0)
    plain = ControllerRuntime(coman_artifacts, walk_gains, fsm, u_max=1e6, t0=-1.0)
    ramped = ControllerRuntime(coman_artifacts, walk_gains, fsm, u_max=1e6, gc_ramp=T, t0=-1.0)
    m, q_d = random_measurement(rng, t=-0.5, F=(120.0, 120.0)), rng.uniform(-0.4, 0.4, 6)
    for rt in (plain, ramped):
        rt.step(m, q_d)
    np.testing.assert_array_equal(ramped.u, plain.u)     # no switch yet: the paper's law
    delta = None
    for t, w in ((0.0, 1.0), (0.005, 0.75), (0.015, 0.25), (0.03, 0.0)):
        sample = Measurement(t, m.q, m.theta, m.dq, m.dtheta, 300.0, 0.0)   # the left foot loaded: LSS
        a, c = plain.step(sample, q_d), ramped.step(sample, q_d)
        assert a.mode == c.mode == "lss"
        if delta is None:
            dec = coman_derivations
            Ep = {k: np.linalg.pinv(coman.embedding(k)) for k in ("ds", "lss")}
            delta = (coman.motor_embedding("ds") @ gc_voltage(dec["ds"], walk_gains.mode("ds"), Ep["ds"] @ q_d)
                     - coman.motor_embedding("lss") @ gc_voltage(dec["lss"], walk_gains.mode("lss"), Ep["lss"] @ q_d))
            assert np.abs(delta).max() > 0.5
        np.testing.assert_allclose(c.u - a.u, w * delta, atol=1e-9)
    with pytest.raises(OptionError, match="gc_ramp must be a finite number >= 0"):
        ControllerRuntime(coman_artifacts, walk_gains, FSM, gc_ramp=-1.0)


def test_runtime_follows_the_foot_forces(coman_artifacts, walk_gains, rng):
    rt = ControllerRuntime(coman_artifacts, walk_gains, FsmOptions(150.0, 100.0, dwell=0.0, filter_tau=0.0))
    q_d = np.zeros(6)
    modes = [rt.step(random_measurement(rng, t=k * 1e-3, F=F), q_d).mode
             for k, F in enumerate([(80, 80), (160, 10), (160, 10), (90, 80), (10, 160), (80, 80)])]
    assert modes == ["ds", "lss", "lss", "ds", "rss", "ds"]


def test_inputs_are_validated(coman_artifacts, walk_gains, runtime, rng):
    m = random_measurement(rng)
    with pytest.raises(OptionError, match="measurement q must be 6 finite numbers"):
        runtime.step(Measurement(0.0, np.zeros(5), m.theta, m.dq, m.dtheta, 0.0, 0.0), np.zeros(6))
    with pytest.raises(OptionError, match="measurement theta must be 6 finite"):
        runtime.step(Measurement(0.0, m.q, m.theta * np.nan, m.dq, m.dtheta, 0.0, 0.0), np.zeros(6))
    with pytest.raises(OptionError, match="ds_reference must be 'average' or 'per_leg'"):
        ControllerRuntime(coman_artifacts, walk_gains, FSM, ds_reference="both")
    with pytest.raises(OptionError, match="u_max must be a finite number > 0"):
        ControllerRuntime(coman_artifacts, walk_gains, FSM, u_max=0.0)
    with pytest.raises(OptionError, match="either as u_max or in limits"):
        ControllerRuntime(coman_artifacts, walk_gains, FSM, u_max=8.0, limits=shipped_drive_limits(coman_artifacts.model))


# ------------------------------------------------------------------------------ the reference-rate feedforward


@pytest.fixture(scope="module")
def two_steps(coman_artifacts):
    from hybridwalk.walk.trajectory import WalkOptions, plan_walk
    return plan_walk(coman_artifacts, WalkOptions(n_steps=2))


def motor_reference(artifacts, runtime, mode, q_d):
    """The drives' reference of ``mode`` at the physical q_d: the generated theta_d(E^+ q_d) plus
    R q_d (R: the per-leg DS reference's correction, 0 otherwise)."""
    qm = np.linalg.pinv(artifacts.model.embedding(mode)) @ q_d
    return np.asarray(artifacts.function(mode, "theta_d")(qm)).ravel() + runtime.reference_correction(mode) @ q_d


def central_rate(f, q_d, dq_d, h=1e-6):
    """(f(q_d + h q_d') - f(q_d - h q_d')) / 2h: the rate of f along a reference moving at q_d'."""
    return (f(q_d + h * dq_d) - f(q_d - h * dq_d)) / (2 * h)


@pytest.mark.parametrize("ds_reference", ["average", "per_leg"])
def test_feedforward_rate_is_the_derivative_of_the_generated_theta_d_along_the_walk(
        coman, coman_artifacts, walk_gains, two_steps, ds_reference):
    """theta_d' of :meth:`ControllerRuntime.feedforward_law` (the chain rule through the generated
    gravity Jacobian) against central differences of the generated theta_d along the walk's
    reference, the cubic Hermite spline through the samples with slopes Walk.reference_rate(), at
    mid-sample instants (where the spline is a cubic) of every planned phase."""
    from scipy.interpolate import CubicHermiteSpline

    walk = two_steps
    spline = CubicHermiteSpline(walk.t, walk.q, walk.reference_rate(), axis=0)
    rate = spline.derivative()
    rt = ControllerRuntime(coman_artifacts, walk_gains, FSM, ds_reference=ds_reference, feedforward="motor")
    h = 1e-6
    for i, mode in enumerate(("ds", "lss", "rss")):
        ff = rt.feedforward_law(coman_artifacts, mode)
        K2 = walk_gains.mode(mode).K2
        ks = np.flatnonzero(walk.phase == i)
        moving = 0
        for k in ks[np.linspace(len(ks) // 10, len(ks) - len(ks) // 10 - 2, 6).astype(int)]:
            t = 0.5 * (walk.t[k] + walk.t[k + 1])
            fd = (motor_reference(coman_artifacts, rt, mode, spline(t + h))
                  - motor_reference(coman_artifacts, rt, mode, spline(t - h))) / (2 * h)
            got = np.asarray(ff(spline(t), rate(t))).ravel() / K2
            assert np.linalg.norm(got - fd) <= 1e-6 * np.linalg.norm(fd), (mode, t, got, fd)
            moving += np.linalg.norm(fd) > 1e-2
        assert moving >= 3, mode   # the reference really moves there


@pytest.mark.parametrize("feedforward", ["motor", "rates"])
def test_a_feedforward_is_the_paper_law_on_a_still_reference(coman_artifacts, walk_gains, rng, feedforward):
    """With q_d' = 0 every feedforward gives bit for bit the voltages of "none" (the paper's law,
    test_runtime_equals_the_paper_law), in every mode and with both DS references; "none" ignores
    a q_d' it is given."""
    for ds_reference in ("average", "per_leg"):
        paper = ControllerRuntime(coman_artifacts, walk_gains, FSM, ds_reference=ds_reference, u_max=1e6)
        ff = ControllerRuntime(coman_artifacts, walk_gains, FSM, ds_reference=ds_reference, u_max=1e6,
                               feedforward=feedforward)
        for mode in ("ds", "lss", "rss"):
            paper.state = ff.state = FsmState(mode, -1e9)
            for _ in range(5):
                m, q_d = random_measurement(rng, F=(120.0, 120.0)), rng.uniform(-0.6, 0.6, 6)
                u = paper.step(m, q_d).u
                assert np.array_equal(ff.step(m, q_d, np.zeros(6)).u, u)
                assert np.array_equal(paper.step(m, q_d, rng.uniform(-1, 1, 6)).u, u)
                assert not np.array_equal(ff.step(m, q_d, rng.uniform(-1, 1, 6)).u, u)


@pytest.mark.parametrize("ds_reference", ["average", "per_leg"])
@pytest.mark.parametrize("mode", ["ds", "lss", "rss"])
def test_on_the_reference_the_feedforward_cancels_the_rate_terms(coman, coman_artifacts, walk_gains, rng, mode,
                                                                    ds_reference):
    """At a state moving with the reference (q' = q_d', theta' = theta_d', theta_d' the central
    difference of the generated theta_d (+ R q_d) along q_d'): with "rates" both rate terms cancel,
    u = K1 (S q_d - theta) + u_gc (+ K1 R q_d), the generated control at zero rates; with "motor"
    only -K3 S q' is left; "none" keeps both rate terms (the control)."""
    E, Em = coman.embedding(mode), coman.motor_embedding(mode)
    Ep, Emp = np.linalg.pinv(E), np.linalg.pinv(Em)
    S, g = coman.mode(mode).S, walk_gains.mode(mode)
    control = coman_artifacts.function(mode, "control")
    runtimes = {ff: ControllerRuntime(coman_artifacts, walk_gains, FSM, ds_reference=ds_reference, u_max=1e6,
                                      feedforward=ff) for ff in ("none", "motor", "rates")}
    for _ in range(4):
        q_d, dq_d = rng.uniform(-0.6, 0.6, 6), rng.uniform(-1, 1, 6)
        R = runtimes["none"].reference_correction(mode)
        dtheta_d = central_rate(lambda q: motor_reference(coman_artifacts, runtimes["none"], mode, q), q_d, dq_d)
        q, theta = q_d + rng.uniform(-0.1, 0.1, 6), rng.uniform(-0.6, 0.6, 6)
        m = Measurement(0.0, q, theta, dq_d, Em @ dtheta_d, 120.0, 120.0)
        at_rest = (np.asarray(control(Ep @ q_d, Ep @ q, Emp @ theta, np.zeros(E.shape[1]), np.zeros(Em.shape[1]),
                                      g.K1, g.K2, g.K3)).ravel() + g.K1 * (R @ q_d))
        k3_term = g.K3 * (S @ (Ep @ dq_d))
        expected = {"rates": at_rest, "motor": at_rest - k3_term, "none": at_rest - k3_term - g.K2 * dtheta_d}
        for ff, rt in runtimes.items():
            rt.state = FsmState(mode, -1e9)
            u = rt.step(m, q_d, dq_d).u
            np.testing.assert_allclose(Emp @ u, expected[ff], rtol=0, atol=1e-7, err_msg=ff)
        assert np.abs(k3_term).max() > 1e-2 and np.abs(g.K2 * dtheta_d).max() > 1e-2  # the terms are there


def test_feedforward_options_are_checked(coman_artifacts, walk_gains, rng):
    from hybridwalk.walk.closed_loop import PhysicalOptions
    from hybridwalk.walk.controller import check_feedforward
    from hybridwalk.walk.sim import SimOptions

    rt = ControllerRuntime(coman_artifacts, walk_gains, FSM, feedforward="rates")
    m = random_measurement(rng)
    with pytest.raises(OptionError, match="the 'rates' feedforward needs the reference's rate dq_d"):
        rt.step(m, np.zeros(6))
    with pytest.raises(OptionError, match="measurement dq_d must be 6 finite numbers"):
        rt.step(m, np.zeros(6), np.full(6, np.inf))
    for junk in ("both", "", "Rates", None, 1):
        with pytest.raises(OptionError, match="feedforward must be one of none, motor, rates"):
            check_feedforward(junk)
    for make in (lambda: ControllerRuntime(coman_artifacts, walk_gains, FSM, feedforward="velocity"),
                 lambda: SimOptions(feedforward="velocity"), lambda: PhysicalOptions(feedforward="velocity")):
        with pytest.raises(OptionError, match="feedforward must be one of none, motor, rates, got 'velocity'"):
            make()


# ------------------------------------------------------------------------------ the C step


@pytest.fixture(scope="module", params=[(), ("-DHW_SCALAR_TRIG",)], ids=["libmvec", "scalar-libm"])
def c_check(coman_artifacts, tmp_path_factory, request):
    """The C step built as on this machine (libmvec's sin/cos where glibc has it) and with the
    scalar libm fallback of machines without libmvec (-DHW_SCALAR_TRIG)."""
    if shutil.which("gcc") is None:
        pytest.skip("gcc not available")
    return build_c_check(coman_artifacts, tmp_path_factory.mktemp("c"), flags=("-O2", *request.param))


def force_sequence(n, rng):
    """Forces that sweep the load L -> R -> L with noise, so that every row of the FSM fires."""
    s = 0.5 + 0.5 * np.sin(np.linspace(0, 6 * np.pi, n))
    F_L = 200 * s + rng.normal(0, 5, n)
    return np.column_stack([F_L, 200 - F_L])


@pytest.mark.slow
@pytest.mark.parametrize("ds_reference,limits,feedforward", [
    ("average", "8V", "none"), ("per_leg", "8V", "none"), ("average", "coman", "none"), ("per_leg", "8V+ramp", "none"),
    ("average", "wide", "motor"), ("per_leg", "wide", "motor"), ("average", "wide", "rates"),
    ("per_leg", "wide", "rates"), ("average", "coman", "motor"), ("per_leg", "8V+ramp", "rates")])
def test_c_step_matches_the_python_runtime(coman_artifacts, walk_gains, c_check, rng, ds_reference, limits,
                                           feedforward):
    """The C step equals the runtime, with a plain 8 V clamp, with COMAN's current limit (the
    band around the back-EMF binding without the 24 V supply), with the gravity ramp, and with
    each reference-rate feedforward ("wide": a 1 kV clamp that never binds, so that the
    feedforward reaches the voltages unclipped). The C driver is given dq_d only with a feedforward
    (NULL otherwise)."""
    kw = ({"u_max": 8.0} if limits == "8V" else {"u_max": 8.0, "gc_ramp": 0.05} if limits == "8V+ramp"
          else {"u_max": 1e3} if limits == "wide" else {"limits": shipped_drive_limits(coman_artifacts.model)})
    rt = ControllerRuntime(coman_artifacts, walk_gains, FSM, t0=0.0, ds_reference=ds_reference,
                           feedforward=feedforward, **kw)
    plain = ControllerRuntime(coman_artifacts, walk_gains, FSM, t0=0.0, ds_reference=ds_reference, u_max=8.0,
                              feedforward=feedforward)
    paper = ControllerRuntime(coman_artifacts, walk_gains, FSM, t0=0.0, ds_reference=ds_reference, **kw)
    band_only, clipped, ramp_effect, ff_effect = 0, 0, 0.0, 0.0
    n = 600
    forces = force_sequence(n, rng)
    lines, expected = [], []
    for k in range(n):
        m = random_measurement(rng, t=k * 1e-3, F=tuple(forces[k]))
        q_d, dq_d = m.q + rng.uniform(-0.3, 0.3, 6), rng.uniform(-1.0, 1.0, 6)
        cmd = rt.step(m, q_d, dq_d)
        band_only += int(np.sum((cmd.u != rt.u_raw) & (np.abs(cmd.u) < 8.0)))
        clipped += int(np.sum(cmd.u != rt.u_raw))
        plain.step(m, q_d, dq_d)
        paper.step(m, q_d)
        ramp_effect = max(ramp_effect, float(np.abs(rt.u_raw - plain.u_raw).max()))
        ff_effect = max(ff_effect, float(np.abs(rt.u_raw - paper.u_raw).max()))
        expected.append((cmd.mode, cmd.u))
        lines.append(" ".join(repr(float(v)) for v in (m.t, m.F_L, m.F_R, *q_d, *dq_d, *m.q, *m.theta, *m.dq,
                                                         *m.dtheta)))
    done = subprocess.run([str(c_check)], input=c_config_text(rt) + "\n".join(lines) + "\n",
                          capture_output=True, text=True, check=True)
    rows = [line.split() for line in done.stdout.splitlines()]
    assert len(rows) == n
    names = ("ds", "lss", "rss")
    modes = [names[int(r[0])] for r in rows]
    assert modes == [m for m, _ in expected]
    assert set(modes) == set(names) and sum(a != b for a, b in zip(modes, modes[1:])) >= 6
    u_c = np.array([[float(v) for v in r[1:]] for r in rows])
    u_py = np.array([u for _, u in expected])
    if limits.startswith("8V"):
        assert np.abs(u_py).max() == 8.0  # saturation is exercised
    elif limits == "wide":
        assert clipped == 0               # nothing saturates
    else:
        assert band_only > 100            # the current limit is exercised
    assert (ramp_effect > 0.1) == limits.endswith("ramp")
    assert (ff_effect > 0.1) == (feedforward != "none")
    np.testing.assert_allclose(u_c, u_py, rtol=0, atol=1e-12)


@pytest.mark.slow
def test_c_config_refuses_an_unknown_feedforward(coman_artifacts, walk_gains, c_check):
    """hw_check reads the feedforward as 0, 1 or 2 and refuses anything else (exit 2)."""
    text = c_config_text(ControllerRuntime(coman_artifacts, walk_gains, FSM, feedforward="rates"))
    first, rest = text.split("\n", 1)
    assert first.endswith(" 2")
    done = subprocess.run([str(c_check)], input=first[:-1] + "3\n" + rest, capture_output=True, text=True)
    assert done.returncode == 2 and "bad configuration" in done.stderr


@pytest.mark.parametrize("extra", [(), ("-DHW_SCALAR_TRIG",)], ids=["libmvec", "scalar-libm"])
def test_c_controller_compiles_without_warnings(coman_artifacts, tmp_path, extra):
    """The hand-written C (hw_controller.c, hw_check.c; not the generated code) is warning-free
    under -Wall -Wextra -pedantic at the flags the C tests build with."""
    if shutil.which("gcc") is None:
        pytest.skip("gcc not available")
    src = c_sources()
    for name in ("hw_controller.c", "hw_check.c"):
        done = subprocess.run(["gcc", "-O2", *extra, "-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror",
                               f"-I{coman_artifacts.directory}", f"-I{src}",
                               f'-DHW_MODEL_HEADER="hybridwalk_{coman_artifacts.model.name}.h"', "-c",
                               str(src / name), "-o", str(tmp_path / f"{name}.o")], capture_output=True, text=True)
        assert done.returncode == 0 and done.stderr == "", done.stderr
