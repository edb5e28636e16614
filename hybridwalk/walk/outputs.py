"""The files of a simulation run: time series, summary and figures in the spirit of the paper.

``simulation_files(result, walk, model)`` returns ``{name: bytes}`` for
:func:`hybridwalk.files.write_directory` (written all at once, nothing half-written):

* ``timeseries.npz`` (every array of the run and of the plan) and ``timeseries.csv`` (the main
  signals, one row per control sample), ``switches.csv`` (every FSM switch and its reset jumps),
  ``summary.json`` (:func:`hybridwalk.walk.sim.summarize`);
* ``fig5_joint_tracking.png`` (ankle, knee, hip of both legs, link angle vs reference, Fig. 5),
  ``fig6_com_feet.png`` (CoM and feet, Fig. 6), ``fig7_foot_forces.png`` (F_L, F_R with the FSM
  phases shaded as in Fig. 7: DS light purple, RSS red, LSS yellow; the thresholds), and
  ``fig8_voltages.png`` (control voltages, Fig. 8), ``fig_modes.png`` (FSM mode against the plan's
  phase, and the size of every reset jump).

The PNGs are deterministic: Agg backend, fixed size and dpi, no metadata (``Software`` removed).
So is the npz (fixed zip timestamps); only ``summary.json`` carries wall-clock times.
"""

from __future__ import annotations

import io
import json
import math
import zipfile

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from hybridwalk.model.modes import MODES  # noqa: E402
from hybridwalk.walk.sim import SimResult, summarize  # noqa: E402
from hybridwalk.walk.trajectory import PHASE_INDEX, Walk  # noqa: E402

__all__ = ["simulation_files", "npz_bytes", "figure_bytes", "DPI", "TIMESERIES_FILES", "WALK_FILES"]

DPI = 100
#: The time series files (left out with ``timeseries=False``) and every file a run writes: what
#: :func:`hybridwalk.files.write_directory` recognises as a walk folder's own before replacing it.
TIMESERIES_FILES = ("timeseries.npz", "timeseries.csv")
WALK_FILES = (*TIMESERIES_FILES, "switches.csv", "summary.json", "fig5_joint_tracking.png", "fig6_com_feet.png",
              "fig7_foot_forces.png", "fig8_voltages.png", "fig_modes.png")

SHADE = {"ds": "#d9c8f0", "rss": "#f4b8b8", "lss": "#f7eaa0"}  # Fig. 7: purple, red, yellow
JOINTS = ("ankle", "knee", "hip")


def npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    """An ``.npz`` archive (``numpy.load`` reads it) with fixed timestamps, byte-for-byte repeatable."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as z:
        for name in sorted(arrays):
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            arr = io.BytesIO()
            np.lib.format.write_array(arr, np.asarray(arrays[name]), allow_pickle=False)
            z.writestr(info, arr.getvalue())
    return buf.getvalue()


def figure_bytes(fig) -> bytes:
    """A figure as PNG at :data:`DPI`, without metadata; the figure is closed."""
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.08, top=0.92, hspace=0.25, wspace=0.2)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI, metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()


def _shade(ax, result: SimResult) -> None:
    for mode, a, b in result.segments():
        ax.axvspan(a, b, color=SHADE[mode], lw=0, zorder=0)


def _legs(model) -> dict[str, tuple[int, int, int]]:
    from hybridwalk.model.modes import leg_indices
    return leg_indices(model)


def joint_tracking_figure(t: np.ndarray, segments, q: np.ndarray, q_d: np.ndarray, model, *, label: str, title: str):
    """Ankle, knee and hip of both legs (deg): the link angle ``q`` (K, 6, physical order) against
    the reference ``q_d``, the FSM's modes (``segments``: (mode, start, end)) shaded."""
    legs = _legs(model)
    fig, axes = plt.subplots(3, 2, figsize=(11, 7.5), sharex=True)
    for c, side in enumerate(("left", "right")):
        for r, joint in enumerate(JOINTS):
            ax, i = axes[r, c], legs[side][r]
            for mode, a, b in segments:
                ax.axvspan(a, b, color=SHADE[mode], lw=0, zorder=0)
            ax.plot(t, np.degrees(q_d[:, i]), "k--", lw=1.0, label="reference $q_d$")
            ax.plot(t, np.degrees(q[:, i]), "C0", lw=1.0, label=label)
            ax.set_ylabel(f"{side} {joint} (deg)")
            ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="upper right", fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    fig.suptitle(title)
    return fig


def fig_joint_tracking(result: SimResult, model):
    return joint_tracking_figure(result.t, result.segments(), result.x[:, :result.q_d.shape[1]], result.q_d, model,
                                 label="link $q$", title="Joint tracking (cf. paper Fig. 5); shading: FSM mode "
                                                         "(DS purple, RSS red, LSS yellow)")


def fig_com_feet(result: SimResult, walk: Walk):
    K = len(result.t)
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(11, 7), sharex=True)
    for ax in (ax1, ax2):
        _shade(ax, result)
        ax.grid(alpha=0.3)
    ax1.plot(result.t, walk.com[:K, 0], "k--", lw=1.0, label="CoM plan")
    ax1.plot(result.t, result.com[:, 0], "C0", lw=1.2, label="CoM")
    ax1.plot(result.t, walk.zmp_ref[:K], ":", color="0.4", lw=1.0, label="ZMP reference")
    ax1.plot(result.t, result.ankle_left[:, 0], "C2", lw=1.0, label="left ankle")
    ax1.plot(result.t, result.ankle_right[:, 0], "C3", lw=1.0, label="right ankle")
    ax1.set_ylabel("x forward (m)")
    ax1.legend(loc="upper left", fontsize=8)
    ax2.plot(result.t, walk.com[:K, 1], "k--", lw=1.0, label="CoM plan")
    ax2.plot(result.t, result.com[:, 1], "C0", lw=1.2, label="CoM")
    ax2.plot(result.t, result.ankle_left[:, 1], "C2", lw=1.0, label="left ankle")
    ax2.plot(result.t, result.ankle_right[:, 1], "C3", lw=1.0, label="right ankle")
    ax2.plot(result.t, walk.ankle_left[:K, 1], "C2:", lw=0.8)
    ax2.plot(result.t, walk.ankle_right[:K, 1], "C3:", lw=0.8)
    ax2.set_ylabel("z up (m)")
    ax2.set_xlabel("t (s)")
    ax2.legend(loc="upper left", fontsize=8)
    fig.suptitle("Centre of mass and feet from the link angles (cf. paper Fig. 6); dotted: planned ankles")
    return fig


def fig_foot_forces(result: SimResult):
    fig, axes = plt.subplots(2, 1, figsize=(11, 6.5), sharex=True)
    for ax, side, raw, filt in ((axes[0], "right", result.F_R, result.F_filtered[:, 1]),
                                (axes[1], "left", result.F_L, result.F_filtered[:, 0])):
        _shade(ax, result)
        ax.plot(result.t, raw, color="0.55", lw=0.6, label=f"$F_{{{side[0].upper()}}}$ simulated")
        ax.plot(result.t, filt, "C0", lw=1.2, label="as seen by the FSM (filtered)")
        ax.axhline(result.fsm.F_high, color="C3", lw=0.8, ls="--", label="$F_{high}$")
        ax.axhline(result.fsm.F_low, color="C2", lw=0.8, ls="--", label="$F_{low}$")
        ax.set_ylabel(f"{side} foot normal force (N)")
        peak = float(np.nanmax(np.abs(np.concatenate([raw, filt])))) if len(raw) else 0.0
        top = max(2.0 * result.fsm.F_high, 1.05 * peak, 1.0)  # never clip the simulated force
        ax.set_ylim(min(-0.05 * top, 1.05 * float(np.nanmin(raw)) if len(raw) else 0.0), top)
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("t (s)")
    fig.suptitle("Ground reaction forces, FSM phases shaded: DS purple, RSS red, LSS yellow (cf. paper Fig. 7)")
    return fig


def fig_voltages(result: SimResult, model):
    """The voltages per joint (both legs); where the saturation changed a command, a dark tick
    below the axis; the supply limit as dotted lines when it is within 1.5 times the peak."""
    legs = _legs(model)
    limits = result.options.limits(model)
    fig, axes = plt.subplots(3, 1, figsize=(11, 7), sharex=True)
    changed = result.u != result.u_raw
    for r, joint in enumerate(JOINTS):
        ax = axes[r]
        _shade(ax, result)
        peak = 0.0
        for side, color in (("left", "C2"), ("right", "C3")):
            i = legs[side][r]
            ax.plot(result.t, result.u[:, i], color, lw=0.9, label=f"{side}")
            peak = max(peak, float(np.abs(result.u[:, i]).max()))
            if changed[:, i].any():
                ax.plot(result.t[changed[:, i]], np.full(int(changed[:, i].sum()), -1.1 * peak), "|", color=color,
                        ms=6, label=f"{side} saturated")
            if limits.voltage[i] < 1.5 * max(peak, 1e-9):
                ax.axhline(limits.voltage[i], color="0.3", ls=":", lw=0.8)
                ax.axhline(-limits.voltage[i], color="0.3", ls=":", lw=0.8)
        ax.set_ylabel(f"{joint} voltage (V)")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("t (s)")
    where = "current and supply limits" if limits.has_current_limit else f"±{max(limits.voltage):g} V"
    fig.suptitle(f"Control voltages, saturated at {where} (ticks: saturated samples; cf. paper Fig. 8)")
    return fig


def fig_modes(result: SimResult, walk: Walk):
    K = len(result.t)
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(11, 5.5), sharex=True)
    order = {PHASE_INDEX[m]: i for i, m in enumerate(("lss", "ds", "rss"))}
    plan = np.array([order[p] for p in walk.phase[:K]])
    fsm = np.array([order[PHASE_INDEX[MODES[m]]] for m in result.mode])
    ax1.step(result.t, plan, "k--", where="post", lw=1.0, label="plan (clock)")
    ax1.step(result.t, fsm, "C0", where="post", lw=1.5, label="FSM (forces)")
    ax1.set_yticks([0, 1, 2], ["LSS", "DS", "RSS"])
    ax1.legend(loc="upper right", fontsize=8)
    ax1.grid(alpha=0.3)
    ts = [s.t for s in result.switches]
    if ts:
        ax2.stem(ts, [s.representation_jump for s in result.switches], linefmt="C1-", markerfmt="C1o", basefmt=" ",
                 label="not represented by the target model (rad)")
        ax2.stem(ts, [s.physical_jump for s in result.switches], linefmt="C0-", markerfmt="C0s", basefmt=" ",
                 label="physical configuration jump (rad)")
        ax2.legend(loc="upper right", fontsize=8)
    else:
        ax2.text(0.5, 0.5, "no switch", transform=ax2.transAxes, ha="center")
    ax2.set_xlim(result.t[0], result.t[-1])
    ax2.set_ylabel("reset jump (rad)")
    ax2.set_xlabel("t (s)")
    ax2.grid(alpha=0.3)
    fig.suptitle("Mode sequence (FSM on the simulated foot forces vs the plan) and reset jumps")
    return fig


def _csv(header: list[str], rows: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.savetxt(buf, rows, fmt="%.17g", delimiter=",", header=",".join(header), comments="")
    return buf.getvalue()


#: Wall-clock figures of a run: printed, never written (the files must not depend on the machine's load).
TIMING_KEYS = ("wall_seconds", "setup_seconds", "real_time_factor")


def simulation_files(result: SimResult, walk: Walk, model, *, timeseries: bool = True,
                     summary: dict | None = None) -> dict[str, bytes]:
    """Every file of a run (see the module doc); ``timeseries=False`` leaves out the npz and the
    large CSV (the committed report keeps only the figures, the summary and the switches).
    ``summary``: the run's :func:`hybridwalk.walk.sim.summarize`, when already computed."""
    K, n = len(result.t), result.q_d.shape[1]
    names = list(model.physical_joints)
    summary = summarize(result, walk, model) if summary is None else summary
    summary = {k: v for k, v in summary.items() if k not in TIMING_KEYS}
    arrays = {
        "t": result.t, "mode": result.mode, "mode_names": np.array(MODES), "x": result.x, "q_d": result.q_d,
        "u": result.u, "u_raw": result.u_raw, "F_L": result.F_L, "F_R": result.F_R, "F_filtered": result.F_filtered,
        "F_z": result.F_z, "zmp": result.zmp, "com": result.com, "ankle_left": result.ankle_left,
        "ankle_right": result.ankle_right, "sole_swing": result.sole_other, "physical_joints": np.array(names),
        "plan_phase": walk.phase[:K], "plan_com": walk.com[:K], "plan_zmp_ref": walk.zmp_ref[:K],
        "plan_zmp": walk.zmp[:K], "plan_ankle_left": walk.ankle_left[:K], "plan_ankle_right": walk.ankle_right[:K],
    }
    header = (["t", "mode", "F_L", "F_R", "F_L_filtered", "F_R_filtered", "F_z", "zmp", "com_x", "com_z"]
              + [f"q_{j}" for j in names] + [f"q_d_{j}" for j in names] + [f"u_{j}" for j in names])
    rows = np.column_stack([result.t, result.mode, result.F_L, result.F_R, result.F_filtered, result.F_z, result.zmp,
                            result.com, result.x[:, :n], result.q_d, result.u])
    sw_header = ["t", "from", "to", "representation_jump_rad", "physical_jump_rad", "rate_jump_rad_s", "landing_height_m"]
    sw_lines = [",".join(sw_header)] + [
        ",".join([repr(s.t), s.source, s.target, repr(s.representation_jump), repr(s.physical_jump),
                  repr(s.rate_jump), "" if math.isnan(s.landing_height) else repr(s.landing_height)])
        for s in result.switches]
    files = dict(zip(TIMESERIES_FILES, (npz_bytes(arrays), _csv(header, rows)))) if timeseries else {}
    files |= {
        "switches.csv": ("\n".join(sw_lines) + "\n").encode(),
        "summary.json": (json.dumps(summary, indent=2, sort_keys=True) + "\n").encode(),
        "fig5_joint_tracking.png": figure_bytes(fig_joint_tracking(result, model)),
        "fig6_com_feet.png": figure_bytes(fig_com_feet(result, walk)),
        "fig7_foot_forces.png": figure_bytes(fig_foot_forces(result)),
        "fig8_voltages.png": figure_bytes(fig_voltages(result, model)),
        "fig_modes.png": figure_bytes(fig_modes(result, walk)),
    }
    assert set(files) <= set(WALK_FILES), set(files) - set(WALK_FILES)
    return files
