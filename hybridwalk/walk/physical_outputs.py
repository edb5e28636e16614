"""The files of a walk on a physical plant (``hybridwalk simulate --plant``).

:func:`hybridwalk.pipeline.simulate_physical_walk` plans the default walk, runs it on a physical
plant (:mod:`hybridwalk.walk.closed_loop`) and writes ``OUT/walk-<plant>-<ds reference>/<model>/``
with :func:`physical_walk_files`:

* ``summary.json`` (:func:`~hybridwalk.walk.closed_loop.summarize_physical`, without wall-clock
  figures, so the file depends only on the code and its inputs) and, unless left out,
  ``timeseries.npz`` (every logged array);
* ``fig_physical_tracking.png``: each physical joint against its reference, the FSM's modes shaded;
* ``fig_physical_forces.png``: each foot's normal and tangential ground reaction as the plant's
  contact model produces it (not clipped), the force the FSM saw, the thresholds, and below each
  foot its contact state (flat, heel, toe, air; slipping marked);
* ``fig_physical_viability.png``: the contact-viability margins while a foot is loaded: F_z, the
  friction margin mu F_z - |F_x|, and the centre of pressure's distance to the heel and to the toe
  (every margin must stay >= 0);
* ``fig_physical_voltages.png``: the applied voltages, the samples the drive limits changed shaded.

The folder name carries the DS reference because the paper's (``average``) and ``per_leg`` give
different walks on a physical robot, and the report shows both.
"""

from __future__ import annotations

import json

import numpy as np

from hybridwalk.model.biped import SIDES, PlanarBiped
from hybridwalk.model.drives import DriveLimits
from hybridwalk.model.modes import MODES, leg_indices
from hybridwalk.walk.closed_loop import PhysicalResult, foot_soles
from hybridwalk.walk.outputs import JOINTS, SHADE, figure_bytes, joint_tracking_figure, npz_bytes, plt
from hybridwalk.walk.physical import CONTACT_STATES

__all__ = ["PHYSICAL_WALK_FILES", "PHYSICAL_TIMING_KEYS", "physical_walk_folder", "physical_walk_files"]


#: The figures of a physical walk, and every file it writes.
PHYSICAL_FIGURES = ("fig_physical_tracking.png", "fig_physical_forces.png", "fig_physical_viability.png",
                    "fig_physical_voltages.png")
PHYSICAL_WALK_FILES = ("summary.json", "timeseries.npz", *PHYSICAL_FIGURES)
#: Wall-clock figures of a run: printed, never written.
PHYSICAL_TIMING_KEYS = ("wall_seconds", "setup_seconds", "real_time_factor", "cpu_seconds", "real_time_factor_cpu")
_CONTACT_SHADE = {"flat": "0.55", "heel": "C1", "toe": "C4", "air": "white"}


def physical_walk_folder(plant: str, ds_reference: str, feedforward: str = "none") -> str:
    """The folder below ``--out`` of a walk on a physical plant: ``walk-<plant>-<ds reference>``,
    with ``-ff-<feedforward>`` appended for a reference-rate feedforward other than "none"
    (:func:`hybridwalk.derivation.laws.rate_feedforward`), so that such runs do not overwrite the
    paper law's walk that the report reads."""
    return f"walk-{plant}-{ds_reference}" + (f"-ff-{feedforward}" if feedforward != "none" else "")


def _shade(ax, result: PhysicalResult) -> None:
    for mode, a, b in result.segments():
        ax.axvspan(a, b, color=SHADE[mode], lw=0, zorder=0)


def fig_tracking(result: PhysicalResult, model):
    return joint_tracking_figure(result.t, result.segments(), result.q[:, 3:], result.q_d, model,
                                 label="physical plant $q$", title="Joint tracking on the physical plant, FSM modes "
                                                                   "shaded: DS purple, RSS red, LSS yellow")


def fig_forces(result: PhysicalResult, fsm_high: float, fsm_low: float):
    fig, axes = plt.subplots(4, 1, figsize=(11, 8), sharex=True, gridspec_kw={"height_ratios": [3, 0.5, 3, 0.5]})
    for k, side in enumerate(SIDES):
        ax, strip = axes[2 * k], axes[2 * k + 1]
        _shade(ax, result)
        F_x, F_z = result.force[:, k, 0], result.force[:, k, 1]
        ax.plot(result.t, F_z, "0.35", lw=0.7, label=f"$F_z$ ({side}, plant)")
        ax.plot(result.t, F_x, "C2", lw=0.7, label="$F_x$")
        ax.plot(result.t, result.F_filtered[:, k], "C0", lw=1.1, label="as seen by the FSM")
        ax.axhline(fsm_high, color="C3", ls="--", lw=0.8, label="$F_{high}$")
        ax.axhline(fsm_low, color="C2", ls="--", lw=0.8, label="$F_{low}$")
        lo, hi = float(min(F_z.min(), F_x.min(), 0.0)), float(max(F_z.max(), np.abs(F_x).max(), 2 * fsm_high))
        ax.set_ylim(lo - 0.05 * (hi - lo), hi + 0.05 * (hi - lo))   # every force inside the axes
        ax.set_ylabel(f"{side} foot (N)")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=7, ncol=3)
        for i, state in enumerate(CONTACT_STATES):
            on = result.contact[:, k] == i
            if on.any():
                strip.fill_between(result.t, 0, 1, where=on, color=_CONTACT_SHADE[state], lw=0, step="post",
                                   label=state)
        slip = result.slipping[:, k]
        if slip.any():
            strip.plot(result.t[slip], np.full(int(slip.sum()), 0.5), "|", color="C3", ms=5, label="slipping")
        strip.set_yticks([])
        strip.set_ylim(0, 1)
        strip.legend(loc="upper right", fontsize=6, ncol=5)
    axes[-1].set_xlabel("t (s)")
    fig.suptitle("Ground reactions of the physical plant (not clipped); strips: contact state of each foot")
    return fig


def fig_viability(result: PhysicalResult, biped: PlanarBiped):
    soles = foot_soles(biped, result.q)
    fig, axes = plt.subplots(3, 1, figsize=(11, 7), sharex=True)
    for k, (side, color) in enumerate(zip(SIDES, ("C2", "C3"))):
        loaded = result.contact[:, k] != CONTACT_STATES.index("air")
        F_x, F_z, cop = (np.where(loaded, result.force[:, k, j], np.nan) for j in range(3))
        axes[0].plot(result.t, F_z, color, lw=0.8, label=side)
        axes[1].plot(result.t, result.options.mu * F_z - np.abs(F_x), color, lw=0.8, label=side)
        axes[2].plot(result.t, cop - np.where(loaded, soles[:, k, 0], np.nan), color, lw=0.8, label=f"{side}: to heel")
        axes[2].plot(result.t, np.where(loaded, soles[:, k, 1], np.nan) - cop, color, ls=":", lw=0.8,
                     label=f"{side}: to toe")
    for ax, label in zip(axes, ("$F_z$ (N)", f"$\\mu F_z - |F_x|$ (N), $\\mu$ = {result.options.mu:g}",
                                "centre of pressure margin (m)")):
        _shade(ax, result)
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=7, ncol=4)
    axes[-1].set_xlabel("t (s)")
    fig.suptitle("Contact viability while a foot is loaded: every margin must stay >= 0")
    return fig


def fig_voltages(result: PhysicalResult, model, limits: DriveLimits):
    legs = leg_indices(model)
    changed = result.u != result.u_raw
    fig, axes = plt.subplots(3, 1, figsize=(11, 7), sharex=True)
    for r, joint in enumerate(JOINTS):
        ax = axes[r]
        for side, color in (("left", "C2"), ("right", "C3")):
            i = legs[side][r]
            ax.fill_between(result.t, 0, 1, where=changed[:, i], transform=ax.get_xaxis_transform(), color=color,
                            alpha=0.25, lw=0, step="post", label=f"{side} saturated" if changed[:, i].any() else None)
            ax.plot(result.t, result.u[:, i], color, lw=0.9, label=side)
        ax.set_ylabel(f"{joint} voltage (V)")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("t (s)")
    fig.suptitle(f"Voltages on the physical plant (drive limits: {limits.source}; shaded: saturated samples)")
    return fig


def physical_walk_files(result: PhysicalResult, summary: dict, model, biped: PlanarBiped, *,
                        timeseries: bool = True) -> dict[str, bytes]:
    """Every file of a physical run (module docstring), ``{name: bytes}``."""
    written = {k: v for k, v in summary.items() if k not in PHYSICAL_TIMING_KEYS}
    files = {"summary.json": (json.dumps(written, indent=2, sort_keys=True, allow_nan=False) + "\n").encode()}
    if timeseries:
        files["timeseries.npz"] = npz_bytes({
            "t": result.t, "mode": result.mode, "mode_names": np.array(MODES), "q": result.q, "dq": result.dq,
            "theta": result.theta, "dtheta": result.dtheta, "q_d": result.q_d, "u": result.u, "u_raw": result.u_raw,
            "force": result.force, "contact": result.contact, "contact_states": np.array(CONTACT_STATES),
            "slipping": result.slipping, "F_filtered": result.F_filtered})
    files["fig_physical_tracking.png"] = figure_bytes(fig_tracking(result, model))
    files["fig_physical_forces.png"] = figure_bytes(fig_forces(result, result.fsm.F_high, result.fsm.F_low))
    files["fig_physical_viability.png"] = figure_bytes(fig_viability(result, biped))
    files["fig_physical_voltages.png"] = figure_bytes(fig_voltages(result, model, result.options.limits(model)))
    return files
