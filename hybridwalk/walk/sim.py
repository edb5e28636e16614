"""The switched closed loop: the controller runtime driving the simulated compliant robot.

Every control period dt (the walk's sample period, 1 ms by default):

1. the foot forces F_L, F_R are computed from the simulated state (:mod:`hybridwalk.walk.plant`: total
   force from the CoM acceleration, compliant contact of the swing foot, lever-rule split at the
   ZMP while both feet are down);
2. the *same* :class:`~hybridwalk.walk.controller.ControllerRuntime` as deployed gets the physical
   measurement (q, theta, q', theta', F_L, F_R, t) and the reference q_d(t), runs the FSM on these
   forces (so a switch happens when the forces say so, not when the plan's clock does) and returns
   the saturated voltages of the active mode;
3. on a switch the plant changes model too, through the reset map (the jumps are recorded); when a
   single-support phase ends, the swing foot is welded to the ground where it is (its sole height
   at that instant is recorded); welded feet stay put until they swing again;
4. the active mode's dynamics are integrated over dt with the voltages held (RK4, CasADi).

Nothing in the loop looks at the plan's phase clock: the plan only supplies q_d(t). The FSM may
therefore switch early or late with respect to the plan (``offset_from_plan_s`` in the summary),
or bounce (SS -> DS -> same SS), and the result shows it.

Guards are therefore evaluated at the control samples, exactly as the runtime does on the robot.
The result holds the time series (physical coordinates), the switches with their reset jumps,
the mode segments and the wall-clock time (real-time factor = simulated time / wall time of the
loop). :func:`summarize` condenses it into plain numbers for ``summary.json``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from hybridwalk.walk.artifacts import Artifacts, FunctionBuffer
from hybridwalk.walk.controller import ControllerRuntime, check_feedforward
from hybridwalk.errors import OptionError
from hybridwalk.model.drives import (SIMULATOR_CLAMP_V, DriveLimits, applied_limits, check_one_voltage_limit,
                                     drive_constants)
from hybridwalk.model.gains import Gains
from hybridwalk.model.modes import MODES, OTHER_SIDE, SUPPORT, reset_jump, reset_map, transition_table
from hybridwalk.walk.fsm import FsmOptions
from hybridwalk.walk.plant import Plant, PlantOptions
from hybridwalk.walk.trajectory import Walk

__all__ = ["SimOptions", "Switch", "SimResult", "simulate", "summarize", "summary_text", "drive_record", "motor_torque_of", "phase_record", "drive_summary"]

MODE_INDEX = {m: i for i, m in enumerate(MODES)}


@dataclass(frozen=True)
class SimOptions:
    """Options of the closed loop. ``fsm`` None: :meth:`FsmOptions.from_weight` of the robot's
    weight (thresholds 0.85 / 0.6 m g, 0.1 s dwell, 50 ms force filter); ``drives`` the drives'
    voltage and current limits (:mod:`hybridwalk.model.drives`, e.g. the shipped
    :func:`~hybridwalk.model.drives.shipped_drive_limits`), applied by the runtime and inside the
    plant; None (the default, what the certificates' walk uses): the runtime's clamp at +-``u_max``
    alone (V; the COMAN simulator's 100 V, PARAMETERS §2.2, not a hardware limit) and the plant
    unlimited; ``gc_ramp`` the runtime's bumpless transfer (s, 0: off;
    :meth:`ControllerRuntime.update`); ``ds_reference`` the runtime's DS reference, "average"
    (the paper's law (11)) or "per_leg" (see :mod:`hybridwalk.walk.controller`); ``feedforward``
    the runtime's reference-rate feedforward (:func:`hybridwalk.derivation.laws.rate_feedforward`,
    "none": the paper's law) on the plan's :meth:`~hybridwalk.walk.trajectory.Walk.reference_rate`."""

    plant: PlantOptions = field(default_factory=PlantOptions)
    fsm: FsmOptions | None = None
    u_max: float = SIMULATOR_CLAMP_V
    ds_reference: str = "average"   # the runtime's DS reference: "average" (paper) or "per_leg"
    drives: DriveLimits | None = None
    gc_ramp: float = 0.0
    feedforward: str = "none"

    def __post_init__(self):
        check_one_voltage_limit(self.drives, self.u_max, "SimOptions: ", "drives")
        check_feedforward(self.feedforward)

    def limits(self, model) -> DriveLimits:
        """The drive limits the runtime applies: ``drives``, or ``u_max`` on every drive."""
        return applied_limits(model, self.drives, self.u_max)


@dataclass(frozen=True)
class Switch:
    """One FSM switch and the reset it caused.

    representation_jump : ||(I - E_b E_b^+) q_phys|| (rad), what the target model cannot represent
                          (the legs' difference, on entering DS)
    physical_jump       : change of the simulated physical configuration (rad): on entering DS the
                          legs re-solved about their average for both welded feet flat (or made
                          equal, ``ds_configuration="average"``); 0 otherwise
    rate_jump           : ||(I - E_b E_b^+) q'_phys|| (rad/s), link rates lost on entering DS
    landing_height      : lowest sole point (m) of the swing foot when it is welded to the ground
                          at the end of single support (negative: below the ground; nan if none)
    """

    t: float
    source: str
    target: str
    representation_jump: float
    physical_jump: float
    rate_jump: float
    landing_height: float


@dataclass(frozen=True)
class SimResult:
    """Time series of a closed-loop run (K samples; physical coordinates) and its bookkeeping."""

    t: np.ndarray
    mode: np.ndarray        # (K,) index into MODES of the mode applied from t_k to t_k+1
    x: np.ndarray           # (K, 24) [q; theta; q'; theta'] physical
    q_d: np.ndarray         # (K, 6) reference
    u: np.ndarray           # (K, 6) saturated voltages (V), physical motor order
    u_raw: np.ndarray       # (K, 6) before saturation
    F_L: np.ndarray
    F_R: np.ndarray
    F_filtered: np.ndarray  # (K, 2) the forces the FSM's guards saw (low-pass filtered)
    F_z: np.ndarray
    zmp: np.ndarray
    com: np.ndarray         # (K, 2)
    ankle_left: np.ndarray  # (K, 2)
    ankle_right: np.ndarray
    sole_other: np.ndarray  # (K,) lowest sole point of the swing foot (m; 0 in DS)
    switches: tuple[Switch, ...]
    status: str             # "completed" | "diverged"
    message: str
    wall_time: float        # s, the loop
    setup_time: float       # s, building the functions
    fsm: FsmOptions
    options: SimOptions

    @property
    def real_time_factor(self) -> float:
        return float((self.t[-1] - self.t[0] + (self.t[1] - self.t[0])) / self.wall_time) if self.wall_time > 0 else math.inf

    def segments(self) -> list[tuple[str, float, float]]:
        """(mode, t_start, t_end) of each stretch of constant mode."""
        dt = self.t[1] - self.t[0]
        cut = np.flatnonzero(np.diff(self.mode)) + 1
        starts = np.concatenate([[0], cut])
        ends = np.concatenate([cut, [len(self.t)]])
        return [(MODES[self.mode[a]], float(self.t[a]), float(self.t[b - 1] + dt)) for a, b in zip(starts, ends)]


def simulate(artifacts: Artifacts, gains: Gains, walk: Walk, options: SimOptions = SimOptions(), *,
             perturbation: np.ndarray | None = None) -> SimResult:
    """Run the switched closed loop along ``walk`` (its full duration, at its sample period).

    The robot starts in DS at the closed loop's equilibrium for q_d(0) (:meth:`Plant.equilibrium`),
    plus ``perturbation`` (18: the DS model state [q; theta; q'; theta']) if given."""
    t_setup = time.perf_counter()
    model = artifacts.model
    dt = walk.options.dt
    if abs(options.plant.dt - dt) > 1e-15:
        raise OptionError(f"the plant's dt ({options.plant.dt}) must equal the walk's sample period ({dt})")
    plant = Plant(artifacts, options.plant, walk.options.foot, limits=options.drives)
    fsm = options.fsm or FsmOptions.from_weight(plant.kin.m_total * model.gravity)
    n = plant.n_phys
    xbuf, ubuf = np.zeros(4 * n), np.zeros(n)  # the physical state is the runtime's measurement
    runtime = ControllerRuntime(artifacts, gains, fsm, limits=options.limits(model), gc_ramp=options.gc_ramp,
                                initial_mode="ds", t0=float(walk.t[0]), ds_reference=options.ds_reference,
                                state_buffer=xbuf, feedforward=options.feedforward)
    rates = walk.reference_rate() if options.feedforward != "none" else None    # read by the law only with one
    x_eq = plant.equilibrium("ds", walk.q[0], gains.mode("ds").K1, options.ds_reference)
    nds = len(x_eq)
    dsbuf, zbuf, feet = np.zeros(nds), np.zeros(2), np.zeros(2)  # feet: welded ankles' x (L, R)
    steps = {m: FunctionBuffer(plant.step[m], [xbuf, ubuf, feet]) for m in MODES if m != "ds"}
    ds_step = FunctionBuffer(plant.step["ds"], [dsbuf, ubuf, zbuf, feet])
    side = {"left": 0, "right": 1}
    resets = {(a, b): reset_map(model, a, b) for a in MODES for b in MODES if a != b}
    Ep = {m: np.linalg.pinv(model.embedding(m)) for m in MODES}
    Emp = {m: np.linalg.pinv(model.motor_embedding(m)) for m in MODES}

    def mode_state(mode: str, x: np.ndarray) -> np.ndarray:
        q, th, dq, dth = np.split(x, 4)
        return np.concatenate([Ep[mode] @ q, Emp[mode] @ th, Ep[mode] @ dq, Emp[mode] @ dth])

    K = len(walk.t)
    log_x, log_u, log_raw = np.zeros((K, 4 * n)), np.zeros((K, n)), np.zeros((K, n))
    log_f = np.zeros((K, 6))      # F_L, F_R, F_z, zmp, filtered F_L, F_R
    log_pos = np.zeros((K, 7))    # com (2), ankle L (2), ankle R (2), lowest sole of the swing foot
    log_mode = np.zeros(K, dtype=int)
    switches: list[Switch] = []

    h0 = plant.foot.sole_height
    mode = "ds"
    feet[:] = walk.ankle_left[0, 0], walk.ankle_right[0, 0]
    dsbuf[:] = x_eq
    if perturbation is not None:
        dsbuf[:] += np.asarray(perturbation, dtype=float).reshape(nds)
    x0, zbuf[:] = plant.ds_physical(dsbuf, plant.legs_difference(walk.q[0]), feet[0] - feet[1])
    xbuf[:] = x0
    y, f = (np.asarray(v).ravel() for v in plant.sense["ds"](dsbuf, zbuf, feet))
    q_d_buf = runtime.inputs[0]
    status, message = "completed", f"{K} samples, {walk.t[-1] + dt:.3f} s"
    setup = time.perf_counter() - t_setup

    t0 = time.perf_counter()
    k_end = K
    for k in range(K):
        t = float(walk.t[k])
        F_L, F_R, F_z, zmp, x_G, z_G = f
        if mode == "ds":
            ankles = (feet[0], h0, feet[1], h0)
            sole = 0.0
        else:
            sup = SUPPORT[mode]
            swing_x, swing_z = feet[side[sup]] + y[4], h0 + y[5]
            ankles = (feet[0], h0, swing_x, swing_z) if sup == "left" else (swing_x, swing_z, feet[1], h0)
            sole = y[7]
        q_d_buf[:] = walk.q[k]
        if rates is not None:
            runtime.reference_rate[:] = rates[k]
        if runtime.update(t, F_L, F_R):
            new = runtime.mode
            r = resets[(mode, new)]
            rep = reset_jump(r, model, Ep[mode] @ xbuf[0:n])
            rate = float(np.linalg.norm(r.lost @ xbuf[2 * n:3 * n]))
            landing, phys = math.nan, 0.0
            if mode != "ds":  # the swing foot touches down: weld it where it is
                swing = OTHER_SIDE[SUPPORT[mode]]
                feet[side[swing]] = feet[side[SUPPORT[mode]]] + float(y[4])
                landing = float(y[7])
            if new == "ds":  # the reset into DS coordinates, then the legs the ground allows
                dsbuf[:] = r.apply(mode_state(mode, xbuf))
                x_new, zbuf[:] = plant.ds_physical(dsbuf, plant.legs_difference(xbuf[0:n]), feet[0] - feet[1])
                phys = float(np.linalg.norm(x_new[0:n] - xbuf[0:n]))
                xbuf[:] = x_new  # u of this sample came from the measurement before the reset
            switches.append(Switch(t, mode, new, rep, phys, rate, landing))
            mode = new
        log_x[k] = xbuf
        log_u[k] = runtime.u
        log_raw[k] = runtime.u_raw
        st = runtime.state
        log_f[k] = (F_L, F_R, F_z, zmp, st.F_L, st.F_R)
        log_pos[k] = (x_G, z_G, *ankles, sole)
        log_mode[k] = MODE_INDEX[mode]
        ubuf[:] = runtime.u
        if mode == "ds":
            ds_step()
            dsbuf[:] = ds_step.res[0]
            xbuf[:] = ds_step.res[1]
            y, f = ds_step.res[2], ds_step.res[4]
            zbuf[:] = ds_step.res[3]
        else:
            step = steps[mode]
            step()
            xbuf[:] = step.res[0]
            y, f = step.res[1], step.res[2]
        if not math.isfinite(xbuf.sum()):
            status, message = "diverged", f"non-finite state after t = {t:.4f} s"
            k_end = k + 1
            break
    wall = time.perf_counter() - t0

    s = slice(0, k_end)
    return SimResult(walk.t[s].copy(), log_mode[s], log_x[s], walk.q[s].copy(), log_u[s], log_raw[s],
                     log_f[s, 0], log_f[s, 1], log_f[s, 4:6], log_f[s, 2], log_f[s, 3], log_pos[s, 0:2], log_pos[s, 2:4],
                     log_pos[s, 4:6], log_pos[s, 6], tuple(switches), status, message, wall, setup, fsm, options)


def phase_record(segments: list[tuple[str, float, float]], walk: Walk) -> dict:
    """The phase part of a run's summary: steps planned, the FSM's mode sequence and segments, the
    count, mean, min and max duration per mode, and the plan's phases (the chain loop's and the
    physical loop's, :mod:`hybridwalk.walk.closed_loop`)."""
    durations: dict[str, list[float]] = {m: [] for m in MODES}
    for m, a, b in segments:
        durations[m].append(b - a)
    return {
        "steps_planned": walk.options.n_steps,
        "mode_sequence": [m for m, _, _ in segments],
        "segments": [{"mode": m, "start": a, "end": b} for m, a, b in segments],
        "phase_durations": {m: {"count": len(v), "mean": float(np.mean(v)) if v else None,
                                "min": float(np.min(v)) if v else None, "max": float(np.max(v)) if v else None}
                            for m, v in durations.items()},
        "planned_phases": [{"mode": m, "start": a, "end": b} for m, a, b in walk.phases],
    }


def summarize(result: SimResult, walk: Walk, model) -> dict:
    """Plain numbers of a run (what ``summary.json`` holds): modes, phases, jumps, errors, speed."""
    n = result.q_d.shape[1]
    q = result.x[:, :n]
    err = q - result.q_d
    names = list(model.physical_joints)
    segments = result.segments()
    mode_err = np.zeros(len(result.t))
    for i, m in enumerate(MODES):
        sel = result.mode == i
        if sel.any():
            mode_err[sel] = np.abs(err[sel] @ np.linalg.pinv(model.embedding(m)).T).max(axis=1)
    planned = [(m, a) for m, a, _ in walk.phases[1:]]
    offsets = []
    for sw in result.switches:
        same = [a for m, a in planned if m == sw.target]
        offsets.append(min((sw.t - a for a in same), key=abs) if same else math.nan)
    com_ref = walk.com[:len(result.t)]
    return {
        "status": result.status, "message": result.message,
        "simulated_seconds": float(len(result.t) * (result.t[1] - result.t[0])),
        "wall_seconds": result.wall_time, "setup_seconds": result.setup_time,
        "real_time_factor": result.real_time_factor,
        **phase_record(segments, walk),
        "switches": [{"t": s.t, "from": s.source, "to": s.target, "representation_jump_rad": s.representation_jump,
                      "physical_jump_rad": s.physical_jump, "rate_jump_rad_s": s.rate_jump,
                      "landing_height_m": None if math.isnan(s.landing_height) else s.landing_height,
                      "offset_from_plan_s": None if math.isnan(o) else o}
                     for s, o in zip(result.switches, offsets)],
        "tracking_error_rad": {
            "physical_max": {j: float(np.abs(err[:, i]).max()) for i, j in enumerate(names)},
            "physical_rms": {j: float(np.sqrt(np.mean(err[:, i] ** 2))) for i, j in enumerate(names)},
            "active_mode_max": float(mode_err.max()),
        },
        "com_error_m": {"max": float(np.abs(result.com - com_ref).max()),
                        "rms_x": float(np.sqrt(np.mean((result.com[:, 0] - com_ref[:, 0]) ** 2)))},
        "voltage": {"max_abs_V": float(np.abs(result.u).max()), "u_max_V": max(result.options.limits(model).voltage),
                    "saturated_fraction": float(np.mean(result.u != result.u_raw))},
        "drives": drive_summary(result, model),
        "min_other_sole_height_m": float(result.sole_other[result.mode != MODE_INDEX["ds"]].min())
        if np.any(result.mode != MODE_INDEX["ds"]) else None,
        "fsm": {"F_high_N": result.fsm.F_high, "F_low_N": result.fsm.F_low, "dwell_s": result.fsm.dwell,
                "transitions": transition_table().splitlines()},
        "plant": {"dt_s": result.options.plant.dt, "integrator": f"RK4, {result.options.plant.substeps} step(s) "
                  "per control period, zero-order hold", "ds_configuration": result.options.plant.ds_configuration,
                  "contact_band_m": result.options.plant.contact_band,
                  "contact_stiffness_N_per_m": result.options.plant.contact_stiffness,
                  "lever_rule_in_ss": result.options.plant.lever_rule_in_ss},
        "ds_reference": result.options.ds_reference,
        "gc_ramp_s": result.options.gc_ramp,
        "feedforward": result.options.feedforward,
    }


def motor_torque(result: SimResult, model) -> tuple[np.ndarray, np.ndarray]:
    """(tau_m, D/V), each (K, 6), at the control samples: tau_m = V u - D theta' (N m), the torque
    of the winding current i = tau_m / (D/V) (:mod:`hybridwalk.model.drives`), with the active
    mode's V, D per physical drive."""
    n = result.q_d.shape[1]
    return motor_torque_of(model, result.mode, result.u, result.x[:, 3 * n:4 * n])


def motor_torque_of(model, mode: np.ndarray, u: np.ndarray, dtheta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`motor_torque` of arrays: the active mode per sample (index into MODES), u, theta'."""
    V, D = np.ones(u.shape), np.zeros(u.shape)
    for i, m in enumerate(MODES):
        V[mode == i], D[mode == i] = drive_constants(model, m)
    return V * u - D * dtheta, D / V


def drive_summary(result: SimResult, model) -> dict:
    """Per physical drive: the time the runtime's saturation changed the command (s and % of the
    run; split into the supply limit, |u| = u_max, and the current limit otherwise), the peak
    |u| before and after it, the peak net motor torque |V u - D theta'| and its current
    (tau_m V / D), all at the control samples; the voltage jumps at the FSM switches
    (max_d |u_d(t_s) - u_d(t_s - dt)|); the limits with their provenance."""
    n = result.q_d.shape[1]
    return drive_record(model, result.options.limits(model), result.t, result.mode, result.u, result.u_raw,
                        result.x[:, 3 * n:4 * n], [s.t for s in result.switches])


def drive_record(model, limits: DriveLimits, t: np.ndarray, mode: np.ndarray, u: np.ndarray, u_raw: np.ndarray,
                 dtheta: np.ndarray, switch_times: list[float]) -> dict:
    """:func:`drive_summary` of any run's arrays (K samples, physical order): the chain loop's
    and the physical loop's (:mod:`hybridwalk.walk.closed_loop`) drive records are this one."""
    dt = float(t[1] - t[0])
    changed = u != u_raw
    at_supply = changed & (np.abs(u) >= np.asarray(limits.voltage))
    tau, per_amp = motor_torque_of(model, mode, u, dtheta)
    current = np.divide(tau, per_amp, out=np.full(tau.shape, np.nan), where=per_amp > 0)
    per = {}
    for i, name in enumerate(model.physical_joints):
        per[name] = {"saturated_s": float(changed[:, i].sum() * dt),
                     "saturated_percent": float(100.0 * changed[:, i].mean()),
                     "voltage_limited_s": float(at_supply[:, i].sum() * dt),
                     "current_limited_s": float((changed[:, i] & ~at_supply[:, i]).sum() * dt),
                     "peak_abs_u_V": float(np.abs(u[:, i]).max()),
                     "peak_abs_u_raw_V": float(np.abs(u_raw[:, i]).max()),
                     "peak_abs_motor_torque_Nm": float(np.abs(tau[:, i]).max()),
                     "peak_abs_current_A": float(np.nanmax(np.abs(current[:, i]))) if (per_amp[:, i] > 0).all()
                     else None,
                     "peak_abs_motor_rate_rad_s": float(np.abs(dtheta[:, i]).max())}
    k = [j for j in (int(np.searchsorted(t, ts)) for ts in switch_times) if 0 < j < len(t)]
    jumps = [float(np.abs(u[j] - u[j - 1]).max()) for j in k]
    steps = np.abs(np.diff(u, axis=0)).max(axis=1)
    steps[np.asarray(k, dtype=int) - 1] = 0.0
    return {"limits": limits.to_record(model), "per_drive": per,
            "saturated_s_any": float(changed.any(axis=1).sum() * dt),
            "switch_voltage_jump_V": {"max": max(jumps) if jumps else None,
                                      "mean": float(np.mean(jumps)) if jumps else None,
                                      "max_elsewhere": float(steps.max()) if len(steps) else None}}


def _or_none(v: float | None) -> str:
    return "-" if v is None else f"{v:.2f}"


def summary_text(summary: dict, where: str) -> str:
    """A run's :func:`summarize` in six lines, the first naming ``where`` its files are: status,
    mode sequence, mean phase durations, tracking errors and voltage, real-time factor."""
    seq = " ".join(m.upper() for m in summary["mode_sequence"])
    durations = ", ".join(f"{m.upper()} {d['count']} x {d['mean']:.3f} s"
                          for m, d in summary["phase_durations"].items() if d["count"])
    return "\n".join([
        f"{where}: {summary['status']} ({summary['message']}), {summary['steps_planned']} steps planned",
        f"  modes: {seq}",
        f"  phases (mean): {durations}",
        f"  tracking error, active mode: max {summary['tracking_error_rad']['active_mode_max']:.4f} rad; "
        f"CoM max {summary['com_error_m']['max']:.4f} m; max |u| {summary['voltage']['max_abs_V']:.1f} V",
        f"  drives ({summary['drives']['limits']['source']}): saturated {summary['drives']['saturated_s_any']:.3f} s; "
        f"peak motor torque {max(d['peak_abs_motor_torque_Nm'] for d in summary['drives']['per_drive'].values()):.1f} "
        f"N m; voltage jump at switches max {_or_none(summary['drives']['switch_voltage_jump_V']['max'])} V",
        f"  real-time factor {summary['real_time_factor']:.1f} (loop {summary['wall_seconds']:.2f} s, "
        f"setup {summary['setup_seconds']:.2f} s)",
    ])
