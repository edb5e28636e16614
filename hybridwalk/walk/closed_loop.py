"""The closed loop on a physical plant: the controller runtime driving a whole simulated robot.

:func:`simulate_physical` runs the same :class:`~hybridwalk.walk.controller.ControllerRuntime` as
:func:`hybridwalk.walk.sim.simulate` (the generated laws, the foot-force FSM) on any
:class:`~hybridwalk.walk.physical.PhysicalPlant` (MuJoCo, :mod:`hybridwalk.walk.mujoco_plant`, or
hybridwalk's constrained-dynamics plant). Every control period dt (the walk's sample period):

1. read the plant's sample (physical q, theta, their rates, each foot's ground reaction), in place:
   :func:`~hybridwalk.walk.physical.sampler` writes it into the run's preallocated arrays (the
   :class:`PhysicalResult` series are copied out of them), no objects per sample;
2. give the runtime the measurement and q_d(t); the FSM sees F_L, F_R = the feet's F_z (what the
   plant's contact model produces, through the runtime's force filter), and the active law
   returns the saturated voltages u;
3. hold u for dt on the plant (zero-order hold).

There are no resets: the plant's state is the robot's, whatever the mode; a switch only changes
the law. The loop stops early when the state is not finite, the plant's clock jumps (MuJoCo
resets its state when its accelerations blow up), or the robot falls (the hip below
``fall_height`` m, by default 0.25 m times the leg over COMAN's,
:func:`~hybridwalk.walk.trajectory.leg_scale`, or |pitch| > ``fall_pitch`` rad).

**Initial state** (:func:`standing_state`): the walk's q_d(0) with the trunk upright and the
floating base placed by :func:`~hybridwalk.model.biped.frames` so that the left ankle is at the
walk's left ankle position (both feet flat at sole height on the ground); the motors at theta =
q + tau / P, with tau the least-norm static split of gravity over the six spring torques and the
two feet's wrenches (g(q) = S tau + J_L^T w_L + J_R^T w_R, g the gradient of the potential energy
and J the foot frames' Jacobians, both by central differences of frames()). Then a **pre-roll**
of ``pre_roll`` s (default 0.5 s) with the DS law holding q_d(0) lets the soft contacts and the
drives settle; it is not part of the result (its time runs from t0 - pre_roll to t0), and the FSM
is restarted in DS at t0. The summary reports the pre-roll's settling (state change in its last
10 ms) and whether the FSM would have switched in it.

:func:`summarize_physical` condenses a run into plain numbers in the style of
:func:`hybridwalk.walk.sim.summarize`: phase sequence and durations, tracking errors, CoM error,
foot forces and the contact-viability margins (F_z, mu F_z - |F_x|, centre of pressure to heel
and toe) while a foot is loaded, time per contact state, voltages, real-time factor.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from hybridwalk.errors import OptionError
from hybridwalk.model.biped import SIDES, PlanarBiped, frames, world_point
from hybridwalk.model.drives import SIMULATOR_CLAMP_V, DriveLimits, applied_limits, check_one_voltage_limit
from hybridwalk.model.gains import Gains
from hybridwalk.model.modes import MODES
from hybridwalk.walk.artifacts import Artifacts
from hybridwalk.walk.controller import ControllerRuntime, check_feedforward
from hybridwalk.walk.fsm import FsmOptions
from hybridwalk.walk.gait import mode_ranges
from hybridwalk.walk.physical import (CONTACT_STATES, FOOT_FIELDS, PhysicalPlant, sample_of, sampler, split_state,
                                      state_size)
from hybridwalk.walk.sim import drive_record, phase_record
from hybridwalk.walk.trajectory import Walk, leg_scale

__all__ = ["PhysicalOptions", "PhysicalResult", "standing_state", "static_split", "simulate_physical",
           "summarize_physical", "physical_summary_text", "foot_soles", "visited_ranges"]

MODE_INDEX = {m: i for i, m in enumerate(MODES)}
CONTACT_INDEX = {s: i for i, s in enumerate(CONTACT_STATES)}
_H = 1e-6  # central-difference step (rad, m) of the static split


#: Hip height (m) below which COMAN has fallen (half its standing hip height); other robots scale it
#: by :func:`~hybridwalk.walk.trajectory.leg_scale`.
FALL_HEIGHT = 0.25


@dataclass(frozen=True)
class PhysicalOptions:
    """Options of the physical closed loop.

    fsm          : None: :meth:`FsmOptions.from_weight` of the biped's weight (as the chain loop)
    u_max        : voltage clamp of the runtime (V), as :class:`hybridwalk.walk.sim.SimOptions`
    drives       : the drives' voltage and current limits (:mod:`hybridwalk.model.drives`) the
                   runtime applies at every control sample (the plant holds the saturated u for
                   dt); None: the clamp at +-u_max alone. Give one of u_max and drives.
    gc_ramp      : bumpless transfer of the gravity-compensation step (s, 0: off), as SimOptions
    ds_reference : the runtime's DS reference, "average" (paper) or "per_leg"
    feedforward  : the runtime's reference-rate feedforward, as SimOptions ("none": the paper's law)
    pre_roll     : settling time (s) before t0 with the DS law on q_d(0), not logged (>= 0)
    t_end        : stop at this time (s) instead of the walk's end (None: the whole walk)
    mu           : friction coefficient the viability margins are measured against (the plant's)
    fall_height, fall_pitch : the robot has fallen when the hip is below fall_height (m; None:
                   FALL_HEIGHT times the model's leg_scale) or the trunk's |pitch| exceeds
                   fall_pitch (rad)
    """

    fsm: FsmOptions | None = None
    u_max: float = SIMULATOR_CLAMP_V
    drives: DriveLimits | None = None
    gc_ramp: float = 0.0
    ds_reference: str = "average"
    feedforward: str = "none"
    pre_roll: float = 0.5
    t_end: float | None = None
    mu: float = 0.8
    fall_height: float | None = None
    fall_pitch: float = 1.0

    def __post_init__(self):
        check_one_voltage_limit(self.drives, self.u_max, "PhysicalOptions: ", "drives")
        check_feedforward(self.feedforward)
        for name in ("u_max", "gc_ramp", "pre_roll", "mu", "fall_height", "fall_pitch"):
            v = getattr(self, name)
            if v is None and name == "fall_height":
                continue
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise OptionError(f"PhysicalOptions.{name} must be a finite number >= 0, got {v!r}")
        if self.t_end is not None and not (math.isfinite(self.t_end) and self.t_end > 0):
            raise OptionError(f"PhysicalOptions.t_end must be > 0 or None, got {self.t_end!r}")

    def limits(self, model) -> DriveLimits:
        """The drive limits the runtime applies: ``drives``, or ``u_max`` on every drive."""
        return applied_limits(model, self.drives, self.u_max)


@dataclass(frozen=True)
class PhysicalResult:
    """Time series of a physical closed-loop run (K control samples) and its bookkeeping."""

    t: np.ndarray
    mode: np.ndarray        # (K,) index into MODES of the law applied from t_k to t_k+1
    q: np.ndarray           # (K, 9) [x, z, pitch, q_phys]
    dq: np.ndarray
    theta: np.ndarray       # (K, 6)
    dtheta: np.ndarray
    q_d: np.ndarray         # (K, 6)
    u: np.ndarray           # (K, 6) saturated voltages (V)
    u_raw: np.ndarray
    force: np.ndarray       # (K, 2, 3) per foot (left, right): F_x, F_z (N, on the robot), CoP x (m)
    contact: np.ndarray     # (K, 2) index into CONTACT_STATES
    slipping: np.ndarray    # (K, 2) bool
    F_filtered: np.ndarray  # (K, 2) the forces the FSM's guards saw
    switches: tuple[tuple[float, str, str], ...]   # (t, from, to)
    status: str             # "completed" | "diverged" | "fell"
    message: str
    wall_time: float        # s, the loop (pre-roll excluded)
    cpu_time: float         # s, this process's CPU time in the loop (on a shared machine: less than wall)
    setup_time: float       # s, runtime, initial state and pre-roll
    pre_roll: dict = field(default_factory=dict)
    fsm: FsmOptions | None = None
    options: PhysicalOptions = field(default_factory=PhysicalOptions)

    @property
    def real_time_factor(self) -> float:
        return float(len(self.t) * (self.t[1] - self.t[0]) / self.wall_time) if self.wall_time > 0 else math.inf

    @property
    def real_time_factor_cpu(self) -> float:
        """Simulated time / the loop's CPU time (what the machine's load does not inflate)."""
        return float(len(self.t) * (self.t[1] - self.t[0]) / self.cpu_time) if self.cpu_time > 0 else math.inf

    def segments(self) -> list[tuple[str, float, float]]:
        """(mode, t_start, t_end) of each stretch of constant mode."""
        dt = self.t[1] - self.t[0]
        cut = np.flatnonzero(np.diff(self.mode)) + 1
        starts, ends = np.concatenate([[0], cut]), np.concatenate([cut, [len(self.t)]])
        return [(MODES[self.mode[a]], float(self.t[a]), float(self.t[b - 1] + dt)) for a, b in zip(starts, ends)]


def _potential(biped: PlanarBiped, q) -> float:
    f = frames(biped, q)
    return sum(b.mass * biped.gravity * world_point(f[b.name], b.com)[1] for b in biped.bodies)


def static_split(biped: PlanarBiped, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The least-norm (tau, w) with g(q) = S tau + J_L^T w_L + J_R^T w_R: tau the six joint torques
    (physical order), w (2, 3) each foot's wrench on the foot frame's (x, z, phi) (N, N, Nm); g and
    the foot Jacobians J by central differences of :func:`frames` (step 1e-6)."""
    q = np.asarray(q, dtype=float)
    n = biped.n_q
    g = np.zeros(n)
    J = np.zeros((2, 3, n))
    feet = [biped.foot_body(s) for s in SIDES]
    for i in range(n):
        e = np.zeros(n)
        e[i] = _H
        g[i] = (_potential(biped, q + e) - _potential(biped, q - e)) / (2 * _H)
        fp, fm = frames(biped, q + e), frames(biped, q - e)
        for k, foot in enumerate(feet):
            J[k, :, i] = (np.array(fp[foot]) - np.array(fm[foot])) / (2 * _H)
    S = np.vstack([np.zeros((3, n - 3)), np.eye(n - 3)])
    A = np.hstack([S, J[0].T, J[1].T])
    x = np.linalg.lstsq(A, g, rcond=None)[0]
    return x[:n - 3], x[n - 3:].reshape(2, 3)


def standing_state(biped: PlanarBiped, walk: Walk) -> tuple[np.ndarray, np.ndarray]:
    """(q, theta) of the start: q_d(0), trunk upright, the base placed so that the left ankle is at
    the walk's (the right one follows from the plan's inverse kinematics, checked to 1 mm), the
    motors deflected by the static split's spring torques, theta = q + tau / P."""
    q = np.concatenate([[0.0, 0.0, 0.0], walk.q[0]])
    f = frames(biped, q)
    left, right = (f[biped.foot_body(s)] for s in SIDES)
    q[0], q[1] = walk.ankle_left[0, 0] - left[0], walk.ankle_left[0, 1] - left[1]
    miss = math.hypot(q[0] + right[0] - walk.ankle_right[0, 0], q[1] + right[1] - walk.ankle_right[0, 1])
    if miss > 1e-3 or max(abs(left[2]), abs(right[2])) > 1e-3:
        raise OptionError(f"the walk's start is not both feet flat at its ankles (right ankle off by {miss:.2g} m)")
    tau, _ = static_split(biped, q)
    return q, q[3:] + tau / np.array([d.P for d in biped.drives])


def simulate_physical(artifacts: Artifacts, gains: Gains, walk: Walk, plant: PhysicalPlant,
                      options: PhysicalOptions = PhysicalOptions()) -> PhysicalResult:
    """Run the controller runtime on ``plant`` along ``walk`` (see the module docstring)."""
    t_setup = time.perf_counter()
    biped = plant.biped
    dt = walk.options.dt
    fall_height = FALL_HEIGHT * leg_scale(artifacts.model) if options.fall_height is None else options.fall_height
    n = len(biped.joints)
    fsm = options.fsm or FsmOptions.from_weight(biped.mass * biped.gravity)
    xbuf = np.zeros(4 * n)
    t0 = float(walk.t[0])
    runtime = ControllerRuntime(artifacts, gains, fsm, limits=options.limits(artifacts.model), gc_ramp=options.gc_ramp,
                                initial_mode="ds", t0=t0 - options.pre_roll, ds_reference=options.ds_reference,
                                state_buffer=xbuf, feedforward=options.feedforward)
    q_d = runtime.inputs[0]
    rates = walk.reference_rate() if options.feedforward != "none" else None    # read by the law only with one
    sample_into = sampler(plant)
    n_q, n_state = biped.n_q, state_size(biped)
    # the runtime's [q_phys; theta; q_phys'; theta'] out of the plant's [q; theta; q'; theta']
    to_runtime = np.r_[3:n_q + n, n_q + n + 3:n_state]
    n_feet = len(FOOT_FIELDS)

    q0, theta0 = standing_state(biped, walk)
    plant.reset(q0, np.zeros(n_q), theta0, np.zeros(n), t0 - options.pre_roll)
    n_pre = int(round(options.pre_roll / dt))
    q_d[:] = walk.q[0]
    pre_switched = False
    pre_state, pre_feet = np.zeros((n_pre + 1, n_state)), np.zeros((n_pre + 1, 2, n_feet))
    for k in range(n_pre):
        x, f = pre_state[k], pre_feet[k]
        t = sample_into(x, f)
        x.take(to_runtime, out=xbuf)
        pre_switched |= runtime.update(t, f.item(0, 1), f.item(1, 1))
        plant.step(runtime.u, dt)
    s = sample_of(sample_into(pre_state[n_pre], pre_feet[n_pre]), pre_state[n_pre], pre_feet[n_pre], n_q)
    last_10ms = max(0, n_pre - max(1, int(round(0.01 / dt))))
    settle = float(np.abs(pre_state[n_pre - 1, :n_q + n] - pre_state[last_10ms, :n_q + n]).max()) if n_pre else 0.0
    pre = {"seconds": n_pre * dt, "fsm_would_switch": bool(pre_switched), "last_10ms_max_change": settle,
           "initial_spring_torque_Nm": [float(v) for v in (theta0 - q0[3:]) * [d.P for d in biped.drives]],
           "settled_q": [float(v) for v in s.q]}
    if not np.all(np.isfinite(s.q)):
        raise OptionError("the pre-roll diverged: the plant cannot hold the walk's initial posture")
    plant.reset(s.q, s.dq, s.theta, s.dtheta, t0)
    runtime.reset("ds", t0)

    K = len(walk.t) if options.t_end is None else min(len(walk.t), int(round((options.t_end - t0) / dt)))
    # per sample: the plant's state and feet (sample_into), the law's mode, u, u_raw, the filtered F_L, F_R
    states, feet = np.zeros((K, n_state)), np.zeros((K, 2, n_feet))
    u, u_raw, fsm_states = np.zeros((K, n)), np.zeros((K, n)), []   # fsm_states: the runtime's FsmState per sample
    switches: list[tuple[float, str, str]] = []
    status, message = "completed", f"{K} samples, {K * dt:.3f} s"
    setup = time.perf_counter() - t_setup
    start, start_cpu = time.perf_counter(), time.process_time()
    times, n_kept = walk.t.tolist(), n_q + n   # [q; theta], what must be finite
    k_end = K
    for k in range(K):
        t = times[k]
        x, f = states[k], feet[k]
        t_plant = sample_into(x, f)
        kept = x[:n_kept].tolist()
        z, pitch = kept[1], kept[2]
        if abs(t_plant - t) > 1e-6 * max(1.0, abs(t)) or not math.isfinite(sum(kept)):
            status, message, k_end = "diverged", f"plant state lost at t = {t:.4f} s (clock {t_plant:.4f} s)", k
            break
        if z < fall_height or abs(pitch) > options.fall_pitch:
            status, message, k_end = "fell", f"fell at t = {t:.4f} s (hip z {z:.3f} m, pitch {pitch:.3f} rad)", k
            break
        x.take(to_runtime, out=xbuf)
        q_d[:] = walk.q[k]
        if rates is not None:
            runtime.reference_rate[:] = rates[k]
        before = runtime.mode
        if runtime.update(t, f.item(0, 1), f.item(1, 1)):    # the feet's F_z
            switches.append((t, before, runtime.mode))
        fsm_states.append(runtime.state)
        u[k], u_raw[k] = runtime.u, runtime.u_raw
        plant.step(runtime.u, dt)
    wall, cpu = time.perf_counter() - start, time.process_time() - start_cpu
    if k_end < 2:
        raise OptionError(f"the physical walk stopped at its start: {message}")
    c = slice(0, k_end)
    q, theta, dq, dtheta = (a.copy() for a in split_state(states[c], n_q))
    f = feet[c]
    mode = np.array([MODE_INDEX[s.mode] for s in fsm_states], dtype=int)
    F_filtered = np.array([(s.F_L, s.F_R) for s in fsm_states], dtype=float)
    return PhysicalResult(walk.t[c].copy(), mode, q, dq, theta, dtheta, walk.q[c].copy(), u[c].copy(),
                          u_raw[c].copy(), f[:, :, :3].copy(), f[:, :, 3].astype(int), f[:, :, 4].astype(bool),
                          F_filtered, tuple(switches), status, message, wall, cpu, setup, pre, fsm, options)


def foot_soles(biped: PlanarBiped, q: np.ndarray, f: dict | None = None) -> np.ndarray:
    """The world x of each foot's heel and toe (K, 2 feet, 2) along q (K, 9); ``f``: the
    :func:`~hybridwalk.model.biped.frames` of q when already computed."""
    f = frames(biped, q.T, np.sin, np.cos) if f is None else f
    return np.stack([np.stack([world_point(f[biped.foot_body(s)], p, np.sin, np.cos)[0]
                               for p in biped.foot.contact_points], axis=-1) for s in SIDES], axis=1)


def _com_and_soles(biped: PlanarBiped, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """CoM (K, 2) and the soles' world x (K, 2 feet, heel/toe) along q (K, 9), from one frames()."""
    f = frames(biped, q.T, np.sin, np.cos)
    com = sum(b.mass * np.array(world_point(f[b.name], b.com, np.sin, np.cos)) for b in biped.bodies) / biped.mass
    return com.T, foot_soles(biped, q, f)


def summarize_physical(result: PhysicalResult, walk: Walk, biped: PlanarBiped, model) -> dict:
    """Plain numbers of a physical run (see the module docstring); wall-clock figures included."""
    err = result.q[:, 3:] - result.q_d
    segments = result.segments()
    com, soles = _com_and_soles(biped, result.q)
    com_ref = walk.com[:len(result.t)]
    dt = float(result.t[1] - result.t[0])
    feet = {}
    for k, side in enumerate(SIDES):
        F_x, F_z, cop = result.force[:, k, 0], result.force[:, k, 1], result.force[:, k, 2]
        loaded = result.contact[:, k] != CONTACT_INDEX["air"]
        margins = {}
        if loaded.any():
            margins = {"F_z_min_N": float(F_z[loaded].min()),
                       "friction_min_N": float((result.options.mu * F_z - np.abs(F_x))[loaded].min()),
                       "cop_to_heel_min_m": float((cop - soles[:, k, 0])[loaded].min()),
                       "cop_to_toe_min_m": float((soles[:, k, 1] - cop)[loaded].min())}
        feet[side] = {"F_z_max_N": float(F_z.max()), "F_x_max_abs_N": float(np.abs(F_x).max()),
                      "seconds_in_state": {s: float(np.sum(result.contact[:, k] == i) * dt)
                                           for i, s in enumerate(CONTACT_STATES)},
                      "slipping_seconds": float(result.slipping[:, k].sum() * dt),
                      "viability_while_loaded": margins}
    return {
        "status": result.status, "message": result.message,
        "simulated_seconds": float(len(result.t) * dt),
        "wall_seconds": result.wall_time, "setup_seconds": result.setup_time,
        "real_time_factor": result.real_time_factor, "cpu_seconds": result.cpu_time,
        "real_time_factor_cpu": result.real_time_factor_cpu,
        **phase_record(segments, walk),
        "switches": [{"t": t, "from": a, "to": b} for t, a, b in result.switches],
        "tracking_error_rad": {
            "physical_max": {j: float(np.abs(err[:, i]).max()) for i, j in enumerate(biped.joints)},
            "physical_rms": {j: float(np.sqrt(np.mean(err[:, i] ** 2))) for i, j in enumerate(biped.joints)},
            "max": float(np.abs(err).max())},
        "com_error_m": {"max": float(np.abs(com - com_ref).max()),
                        "rms_x": float(np.sqrt(np.mean((com[:, 0] - com_ref[:, 0]) ** 2)))},
        "trunk_pitch_max_abs_rad": float(np.abs(result.q[:, 2]).max()),
        "end": _end_record(result),
        "joint_range_margin_min_rad": _range_margins(result, biped),
        "feet": feet,
        "voltage": {"max_abs_V": float(np.abs(result.u).max()), "u_max_V": max(result.options.limits(model).voltage),
                    "saturated_fraction": float(np.mean(result.u != result.u_raw))},
        "drives": drive_record(model, result.options.limits(model), result.t, result.mode, result.u, result.u_raw,
                               result.dtheta, [t for t, _, _ in result.switches]),
        "gc_ramp_s": result.options.gc_ramp,
        "fsm": {"F_high_N": result.fsm.F_high, "F_low_N": result.fsm.F_low, "dwell_s": result.fsm.dwell},
        "pre_roll": result.pre_roll,
        "ds_reference": result.options.ds_reference,
        "feedforward": result.options.feedforward,
    }


def _range_margins(result: PhysicalResult, biped: PlanarBiped) -> dict[str, float]:
    """Per joint, the closest the walk's q comes to an end of the joint's range (rad; negative:
    past it). MuJoCo's MJCF has the ranges as end stops, the rigid plant has none."""
    limits = {b.joint: b.limits for b in biped.bodies if b.joint is not None}
    q = result.q[:, 3:]
    return {j: float(min((q[:, i] - limits[j][0]).min(), (limits[j][1] - q[:, i]).min()))
            for i, j in enumerate(biped.joints)}


def _end_record(result: PhysicalResult) -> dict:
    """How the run ends: the last sample's time, the FSM's mode and since when, the forces its
    guards saw there (filtered) and each foot's contact state."""
    since = result.switches[-1][0] if result.switches else float(result.t[0])
    return {"t_s": float(result.t[-1]), "mode": MODES[int(result.mode[-1])], "since_s": float(since),
            "F_filtered_N": {side: float(result.F_filtered[-1, k]) for k, side in enumerate(SIDES)},
            "contact": {side: CONTACT_STATES[int(result.contact[-1, k])] for k, side in enumerate(SIDES)}}


def physical_summary_text(summary: dict, where: str) -> str:
    """A physical run's :func:`summarize_physical` in a few lines, the first naming ``where``."""
    seq = " ".join(m.upper() for m in summary["mode_sequence"])
    durations = ", ".join(f"{m.upper()} {d['count']} x {d['mean']:.3f} s"
                          for m, d in summary["phase_durations"].items() if d["count"])
    low = min((f["viability_while_loaded"].get("F_z_min_N", math.inf) for f in summary["feet"].values()))
    return "\n".join([
        f"{where}: {summary['status']} ({summary['message']}), {summary['steps_planned']} steps planned",
        f"  modes: {seq}",
        f"  phases (mean): {durations}",
        f"  tracking error max {summary['tracking_error_rad']['max']:.4f} rad; CoM max {summary['com_error_m']['max']:.4f} m; "
        f"max |u| {summary['voltage']['max_abs_V']:.1f} V; lowest loaded F_z {low:.1f} N",
        f"  real-time factor {summary['real_time_factor']:.1f}, {summary['real_time_factor_cpu']:.1f} by CPU time "
        f"(loop {summary['wall_seconds']:.2f} s, "
        f"setup {summary['setup_seconds']:.2f} s)",
    ])


def visited_ranges(result: PhysicalResult, model) -> dict[str, np.ndarray]:
    """Per FSM mode, the (j, 2) range of the physical walk's q and q_d in that mode's coordinates
    over the samples the law of that mode ran (:func:`hybridwalk.walk.gait.mode_ranges`, as for
    the chain walk's :attr:`~hybridwalk.walk.gait.GaitTiming.visited`)."""
    return mode_ranges(model, result.mode, result.q[:, 3:], result.q_d)
