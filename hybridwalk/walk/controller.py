"""The controller runtime: what the robot runs at every control sample (paper Fig. 3).

One step takes a measurement in *physical* coordinates (link angles q, motor angles theta, their
rates, the normal foot forces F_L, F_R, the time t) and the reference q_d(t), and

1. runs the foot-force FSM (:func:`hybridwalk.walk.fsm.fsm_step`: hysteresis, minimum dwell);
2. maps everything into the active mode's coordinates, q_mode = E^+ q_phys, theta_mode = E_m^+
   theta_phys (for DS the average of the two legs; docs/design.md §2);
3. evaluates that mode's generated ``control`` function, the PDD law with desired gravity
   compensation (q* = q_d, re-evaluated at every sample as the reference moves; paper §III.C):
       SS (7), (8):  u = K1 (q_d - theta) - K2 theta' - K3 q' - V^-1 (V K1 P^-1 + I) tau_g(q_d)
       DS (11), (12): u = K1 (S q_d - theta) - K2 theta' - K3 S q' - V^-1 (V K1 P^-1 + I) (S^T)^+ tau_g0(q_d)
   with the gains of that mode, so on a switch the model, the gains and the gravity vector change;
4. saturates the voltages per drive (:mod:`hybridwalk.walk.saturation`: the current limit as a band
   |u - (D/V) theta'| <= tau_max / V around the back-EMF, then the supply |u| <= u_max; limits
   from :mod:`hybridwalk.model.drives`) and returns them in physical motor order, u_phys = E_m u_mode.

In DS, law (11) gives both drives of a joint the same reference S q_d,ds: the average of the two
legs (``ds_reference="average"``, the paper). With the feet a step apart the legs differ, and the
motors are then pulled toward the average while the ground holds the legs apart; at the next
switch into SS the swing leg's springs release that difference. ``ds_reference="per_leg"``
(beyond the paper) adds K1 (E_m^+ - S E^+) q_d,phys so that each drive tracks its own leg. The
added term moves both drives of a joint in opposite directions, so it does not act on the DS
model's joint (S^T P times it is zero): the DS equilibrium q_d and Theorem 2 are unchanged.

Only generated functions are called (``derivations/<model>/``, CasADi, no sympy). Steps 2-4 are one
CasADi function per mode, bound to fixed arrays (:class:`~hybridwalk.walk.artifacts.FunctionBuffer`), so
a Python step costs a few microseconds. The simulator calls this same object.

The C version (``hybridwalk/walk/c/hw_controller.c``) does the same four steps, and the same
feedforward, on the generated C code (``<mode>_control`` and ``<mode>_dtau_g_dq``);
:func:`build_c_check` compiles it with a small driver that reads a configuration and measurements
and prints the voltages, which the tests compare with this runtime.
"""

from __future__ import annotations

import math
import shutil
import subprocess
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import casadi as ca
import numpy as np

from hybridwalk.walk import DS_REFERENCES
from hybridwalk.derivation.laws import gravity_split, motor_equilibrium_rate, rate_feedforward
from hybridwalk.walk.artifacts import Artifacts, FunctionBuffer
from hybridwalk.errors import ArtifactError, OptionError
from hybridwalk.model.drives import SIMULATOR_CLAMP_V, DriveLimits, applied_limits, check_one_voltage_limit
from hybridwalk.model.gains import FEEDFORWARDS, Gains
from hybridwalk.model.modes import MODES, check_walking_model
from hybridwalk.walk.fsm import FsmOptions, FsmState, fsm_step
from hybridwalk.walk.saturation import mode_saturation

__all__ = ["Measurement", "Command", "ControllerRuntime", "check_feedforward", "mode_feedforward", "build_c_check", "c_config_text", "c_sources"]


@dataclass(frozen=True)
class Measurement:
    """One sample of the robot's sensors, physical coordinates (order of ``model.physical_joints``)."""

    t: float
    q: np.ndarray
    theta: np.ndarray
    dq: np.ndarray
    dtheta: np.ndarray
    F_L: float
    F_R: float


@dataclass(frozen=True)
class Command:
    """The runtime's answer: saturated motor voltages (V, physical motor order) and the mode."""

    u: np.ndarray
    mode: str
    switched: bool
    saturated: int   # number of channels the saturation changed (voltage or current limit)


def check_feedforward(feedforward: str) -> None:
    """Refuse (:class:`OptionError`) a feedforward that is not one of
    :data:`~hybridwalk.model.gains.FEEDFORWARDS`."""
    if feedforward not in FEEDFORWARDS:
        raise OptionError(f"feedforward must be one of {', '.join(FEEDFORWARDS)}, got {feedforward!r}")


def mode_feedforward(artifacts: Artifacts, mode, gains, feedforward: str) -> ca.Function:
    """u_ff(q_d, q_d') in one mode's coordinates (``mode`` a :class:`hybridwalk.model.chain.Mode`,
    ``gains`` its :class:`~hybridwalk.model.gains.ModeGains`):
    :func:`~hybridwalk.derivation.laws.rate_feedforward` with theta_d' =
    :func:`~hybridwalk.derivation.laws.motor_equilibrium_rate` on the generated gravity Jacobian at
    q_d. The runtime's law and the funnels' (:class:`hybridwalk.tube.closed_loop.ModeLoop`) call it."""
    check_feedforward(feedforward)
    n = len(mode.links)
    q_d, dq_d = ca.SX.sym("q_d", n), ca.SX.sym("dq_d", n)
    S = np.asarray(mode.S, float)
    dtheta_d = motor_equilibrium_rate(dq_d, artifacts.function(mode.name, "dtau_g_dq")(q_d), np.asarray(mode.P, float), S)
    u = rate_feedforward(feedforward, dtheta_d, dq_d, ca.DM(gains.K2), ca.DM(gains.K3), S)
    return ca.Function(f"{mode.name}_mode_feedforward", [q_d, dq_d], [u], ["q_d", "dq_d"], ["u_ff"])


class ControllerRuntime:
    """The switched PDD + gravity compensation controller of one robot (see the module doc).

    Fast interface (used by the simulator): write q_d, q, theta, dq, dtheta (physical) into
    ``self.inputs[0..4]`` in place, call :meth:`update`, read ``self.u`` (saturated) and
    ``self.u_raw``. :meth:`step` wraps the same call with dataclasses.
    """

    def __init__(self, artifacts: Artifacts, gains: Gains, fsm: FsmOptions, *, u_max: float = SIMULATOR_CLAMP_V,
                 limits: DriveLimits | None = None, gc_ramp: float = 0.0, initial_mode: str = "ds", t0: float = 0.0,
                 ds_reference: str = "average", state_buffer: np.ndarray | None = None, feedforward: str = "none"):
        """``limits``: the drives' voltage and current limits (:mod:`hybridwalk.model.drives`); None:
        every drive clamped at +-``u_max`` V, no current limit (:meth:`DriveLimits.voltage_only`).
        ``gc_ramp`` (s, 0: off): bumpless transfer, see :meth:`update`. ``state_buffer``:
        optionally a contiguous float64 array [q; theta; dq; dtheta] (4 n) that the runtime reads
        in place (``inputs[1..4]`` become views of it). ``feedforward``: the reference-rate
        feedforward (:func:`hybridwalk.derivation.laws.rate_feedforward`; "none": the paper's law);
        otherwise the caller writes the reference's rate q_d'(t) (physical) into
        ``self.reference_rate`` at every sample, beside q_d in ``inputs[0]``."""
        model = artifacts.model
        check_walking_model(model)
        if gains.model != model.name:
            raise OptionError(f"gains are for model {gains.model!r}, not {model.name!r}")
        if not (math.isfinite(u_max) and u_max > 0):
            raise OptionError(f"u_max must be a finite number > 0 (V), got {u_max!r}")
        check_one_voltage_limit(limits, u_max, "", "limits")
        if isinstance(gc_ramp, bool) or not isinstance(gc_ramp, (int, float)) or not (math.isfinite(gc_ramp)
                                                                                      and gc_ramp >= 0):
            raise OptionError(f"gc_ramp must be a finite number >= 0 (s), got {gc_ramp!r}")
        if ds_reference not in DS_REFERENCES:
            raise OptionError(f"ds_reference must be 'average' or 'per_leg', got {ds_reference!r}")
        self.ds_reference = ds_reference
        check_feedforward(feedforward)
        self.feedforward = feedforward
        if initial_mode not in MODES:
            raise OptionError(f"initial_mode must be one of {', '.join(MODES)}, got {initial_mode!r}")
        self.limits = applied_limits(model, limits, u_max)
        self.limits.check(model)
        self.model, self.gains, self.fsm, self.gc_ramp = model, gains, fsm, float(gc_ramp)
        self.state = FsmState(initial_mode, t0)
        n = len(model.physical_joints)
        if state_buffer is None:
            state_buffer = np.zeros(4 * n)
        if state_buffer.shape != (4 * n,) or state_buffer.dtype != np.float64 or not state_buffer.flags.c_contiguous:
            raise OptionError(f"state_buffer must be a contiguous float64 array of {4 * n}")
        # q_d, q, theta, dq, dtheta (physical), with the ramp also the offset (physical)
        self.inputs = [np.zeros(n)] + [state_buffer[i * n:(i + 1) * n] for i in range(4)]
        if self.gc_ramp > 0:
            self.inputs.append(np.zeros(n))
        #: q_d'(t), physical (rad/s): read by the law only with a feedforward
        self.reference_rate = np.zeros(n)
        if feedforward != "none":
            self.inputs.append(self.reference_rate)
        self._ramp_delta, self._ramp_start = np.zeros(n), -math.inf
        self._laws = {}
        for mode in MODES:
            self._laws[mode] = FunctionBuffer(self._physical_law(artifacts, mode), self.inputs)
        self.u = self._laws[initial_mode].res[0]
        self.u_raw = self._laws[initial_mode].res[1]

    def reference_correction(self, mode: str) -> np.ndarray:
        """R (n_m x 6) with u += K1 (R q_d,phys): zero except in DS with ``ds_reference="per_leg"``,
        where R = E_m^+ - S E^+ gives each drive its own leg's reference instead of S q_d,ds."""
        E, Em = self.model.embedding(mode), self.model.motor_embedding(mode)
        if mode != "ds" or self.ds_reference == "average":
            return np.zeros((Em.shape[1], E.shape[0]))
        return np.linalg.pinv(Em) - self.model.mode(mode).S @ np.linalg.pinv(E)

    def feedforward_law(self, artifacts: Artifacts, mode: str) -> ca.Function:
        """u_ff(q_d, q_d') of the mode (physical q_d and q_d' in, mode drives out):
        :func:`mode_feedforward` at E^+ q_d, E^+ q_d' plus K2 R q_d' with R of
        :meth:`reference_correction` (the rate of each drive's own reference, per-leg DS only)."""
        E = self.model.embedding(mode)
        Ep = ca.DM(np.linalg.pinv(E))
        g = self.gains.mode(mode)
        q_d, dq_d = ca.SX.sym("q_d", E.shape[0]), ca.SX.sym("dq_d", E.shape[0])
        u = mode_feedforward(artifacts, self.model.mode(mode), g, self.feedforward)(ca.mtimes(Ep, q_d), ca.mtimes(Ep, dq_d))
        R = self.reference_correction(mode)
        if np.any(R) and self.feedforward != "none":
            u = u + ca.DM(g.K2) * ca.mtimes(ca.DM(R), dq_d)
        return ca.Function(f"{mode}_feedforward", [q_d, dq_d], [u], ["q_d", "dq_d"], ["u_ff"])

    def _physical_law(self, artifacts: Artifacts, mode: str) -> ca.Function:
        """u_phys = E_m sat(control_mode(E^+ q_d, E^+ q, E_m^+ theta, E^+ dq, E_m^+ dtheta, K1, K2, K3)
        + K1 R q_d) with R of :meth:`reference_correction` and sat the drive saturation of
        :mod:`hybridwalk.walk.saturation` (at the measured E_m^+ theta'). With the ramp
        (``gc_ramp`` > 0) an input, a physical offset, is added before sat, and a third
        output is the gravity compensation alone, E_m u_gc(q_d) = E_m control(q_d, ., S q_d, 0, 0).
        With a feedforward the last input is q_d' and :meth:`feedforward_law` is added before sat."""
        E, Em = self.model.embedding(mode), self.model.motor_embedding(mode)
        Ep, Emp = ca.DM(np.linalg.pinv(E)), ca.DM(np.linalg.pinv(Em))
        g = self.gains.mode(mode)
        n = E.shape[0]
        names = (["q_d", "q", "theta", "dq", "dtheta"] + (["offset"] if self.gc_ramp > 0 else [])
                 + (["dq_d"] if self.feedforward != "none" else []))
        args = [ca.SX.sym(s, n) for s in names]
        q_d, q, th, dq, dth = args[:5]
        law = artifacts.function(mode, "control")
        K = (ca.DM(g.K1), ca.DM(g.K2), ca.DM(g.K3))
        dth_m = ca.mtimes(Emp, dth)
        u = law(ca.mtimes(Ep, q_d), ca.mtimes(Ep, q), ca.mtimes(Emp, th), ca.mtimes(Ep, dq), dth_m, *K)
        R = self.reference_correction(mode)
        if np.any(R):
            u = u + ca.DM(g.K1) * ca.mtimes(ca.DM(R), q_d)
        if self.feedforward != "none":
            u = u + self.feedforward_law(artifacts, mode)(q_d, args[-1])
        outputs = []
        if self.gc_ramp > 0:
            u = u + ca.mtimes(Emp, args[5])
            qd_m = ca.mtimes(Ep, q_d)
            zero = ca.DM.zeros(Em.shape[1])
            gc = law(qd_m, ca.mtimes(Ep, q), ca.mtimes(ca.DM(self.model.mode(mode).S), qd_m),
                     ca.DM.zeros(E.shape[1]), zero, *K)
            outputs = [ca.mtimes(ca.DM(Em), gc)]
        u_sat = mode_saturation(self.limits, self.model, mode)(u, dth_m)
        Emd = ca.DM(Em)
        return ca.Function(f"{mode}_runtime", args, [ca.mtimes(Emd, u_sat), ca.mtimes(Emd, u), *outputs],
                           names, ["u", "u_raw", "u_gc"][:2 + len(outputs)])

    @property
    def mode(self) -> str:
        return self.state.mode

    @property
    def u_max(self) -> float:
        """The largest supply limit over the drives (V); per drive: ``limits.voltage``."""
        return max(self.limits.voltage)

    def reset(self, mode: str = "ds", t0: float = 0.0) -> None:
        self.state = FsmState(mode, t0)
        self._ramp_delta[:], self._ramp_start = 0.0, -math.inf

    def ramp_weight(self, t: float) -> float:
        """w(t) = max(0, 1 - (t - t_s) / gc_ramp) after the last switch at t_s (0 without the ramp)."""
        return max(0.0, 1.0 - (t - self._ramp_start) / self.gc_ramp) if self.gc_ramp > 0 else 0.0

    def update(self, t: float, F_L: float, F_R: float) -> bool:
        """One control step on the bound input arrays; returns True if the FSM switched.

        Bumpless transfer (``gc_ramp`` = T > 0, beyond the paper): at a switch at t_s the
        gravity compensation applied so far (the old mode's E_m u_gc plus what is left of an
        earlier ramp) minus the new mode's, Delta, is carried over and faded out linearly,
        u = sat(u_new + w(t) Delta), w(t) = max(0, 1 - (t - t_s) / T); after T the law is the
        paper's again."""
        before = self.state.mode
        self.state = fsm_step(self.state, F_L, F_R, t, self.fsm)
        law = self._laws[self.state.mode]
        switched = self.state.mode != before
        if self.gc_ramp > 0:
            offset = self.inputs[5]
            if switched:
                old = self._laws[before]
                old()
                law()
                self._ramp_delta[:] = old.res[2] + self.ramp_weight(t) * self._ramp_delta - law.res[2]
                self._ramp_start = t
            offset[:] = self.ramp_weight(t) * self._ramp_delta
        law()
        self.u, self.u_raw = law.res[0], law.res[1]
        return switched

    def step(self, m: Measurement, q_d: np.ndarray, dq_d: np.ndarray | None = None) -> Command:
        """One control step from a :class:`Measurement`, the physical reference q_d(t) and, with a
        feedforward, its rate q_d'(t) (required then, ignored otherwise)."""
        n = len(self.inputs[0])
        values = [("q_d", q_d), ("q", m.q), ("theta", m.theta), ("dq", m.dq), ("dtheta", m.dtheta)]
        bufs = self.inputs[:5]
        if self.feedforward != "none":
            if dq_d is None:
                raise OptionError(f"the {self.feedforward!r} feedforward needs the reference's rate dq_d")
            values.append(("dq_d", dq_d))
            bufs.append(self.reference_rate)
        for buf, (name, v) in zip(bufs, values):
            v = np.asarray(v, dtype=float)
            if v.shape != (n,) or not np.all(np.isfinite(v)):
                raise OptionError(f"measurement {name} must be {n} finite numbers, got shape {v.shape}")
            buf[:] = v
        if not (math.isfinite(m.F_L) and math.isfinite(m.F_R) and math.isfinite(m.t)):
            raise OptionError("measurement t, F_L, F_R must be finite")
        switched = self.update(m.t, m.F_L, m.F_R)
        return Command(self.u.copy(), self.state.mode, switched, int(np.sum(self.u_raw != self.u)))


# ------------------------------------------------------------------------------ the C version


def c_sources() -> Path:
    """The folder holding ``hw_controller.c``, ``hw_controller.h`` and the driver ``hw_check.c``."""
    return Path(str(resources.files("hybridwalk.walk").joinpath("c")))


def c_config_text(runtime: ControllerRuntime) -> str:
    """The runtime's configuration in the order ``hw_check`` reads it (see ``hw_controller.h``):
    F_high F_low dwell filter_tau gc_ramp feedforward (0 none, 1 motor, 2 rates: the index in
    :data:`~hybridwalk.model.gains.FEEDFORWARDS`), then per mode (ds, lss, rss): n_q n_m, E^+
    (n_q x 6), E_m^+ (n_m x 6), E_m (6 x n_m), R (n_m x 6,
    :meth:`ControllerRuntime.reference_correction`), S (n_m x n_q), K1, K2, K3, the saturation
    u_max, D/V, tau_max/V (:meth:`DriveLimits.mode_bounds`; ``inf``: no current limit), n_m each,
    and G = (S^T)^+ / P (n_m x n_q, :func:`~hybridwalk.derivation.laws.gravity_split` divided
    row-wise by P; the feedforward's theta_d' = S q_d' - G (d tau_g/dq) q_d'); all row-major,
    ``repr`` floats (exact round trip)."""
    f = runtime.fsm
    rows = [" ".join(repr(float(v)) for v in (f.F_high, f.F_low, f.dwell, f.filter_tau, runtime.gc_ramp))
            + f" {FEEDFORWARDS.index(runtime.feedforward)}"]
    for mode in MODES:
        E, Em = runtime.model.embedding(mode), runtime.model.motor_embedding(mode)
        md, g = runtime.model.mode(mode), runtime.gains.mode(mode)
        S = np.asarray(md.S, float)
        rows.append(f"{E.shape[1]} {Em.shape[1]}")
        for mat in (np.linalg.pinv(E), np.linalg.pinv(Em), Em, runtime.reference_correction(mode), S, g.K1, g.K2,
                    g.K3, *runtime.limits.mode_bounds(runtime.model, mode),
                    gravity_split(S) / np.asarray(md.P, float)[:, None]):
            rows.append(" ".join(repr(float(v)) for v in np.ravel(mat)))
    return "\n".join(rows) + "\n"


def build_c_check(artifacts: Artifacts, out_dir: str | Path, *, cc: str = "gcc", flags: tuple[str, ...] = ("-O2",)) -> Path:
    """Compile the C controller step with the generated C of the model and the ``hw_check``
    driver into ``out_dir/hw_check``; returns the executable's path."""
    compiler = shutil.which(cc)
    if compiler is None:
        raise ArtifactError(f"C compiler {cc!r} not found")
    src = c_sources()
    gen = artifacts.directory / f"hybridwalk_{artifacts.model.name}.c"
    if not gen.is_file():
        raise ArtifactError(f"{gen}: missing; run `hybridwalk derive`")
    out = Path(out_dir) / "hw_check"
    cmd = [compiler, *flags, "-std=c99", f"-I{artifacts.directory}", f"-I{src}",
           f'-DHW_MODEL_HEADER="hybridwalk_{artifacts.model.name}.h"',
           str(src / "hw_controller.c"), str(src / "hw_check.c"), str(gen), "-lm", "-o", str(out)]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        errors = [line for line in done.stderr.splitlines() if "error" in line] or done.stderr.splitlines()[-1:]
        raise ArtifactError(f"compiling the C controller failed: {errors[0] if errors else done.returncode}")
    return out
