"""The funnel's part of the report (issue 14): a re-checked tube.json record, in words and per joint."""

from __future__ import annotations

import numpy as np

from hybridwalk.report.markup import Block, fmt, pyplot, save_png

__all__ = ["tube_blocks", "figure_funnel"]


#: How the figure marks each physical plant's runs (``plants`` of the record), and what it calls them.
PLANT_MARKS = {"rigid": ("+", "tab:blue", "hybridwalk's rigid plant"),
               "mujoco": ("o", "tab:orange", "MuJoCo (the walks' contact)"),
               "mujoco_stiff": ("x", "tab:purple", "MuJoCo with a stiff contact (1 ms, 0.1 ms steps)")}


def figure_funnel(tube: dict) -> bytes:
    """Per joint: the funnel's proved half-width over each window (a step line), the chain walk's
    distance from the funnel's centre at its 1 ms samples and, when the record has ``plants``
    (:func:`hybridwalk.tube_plants.funnel_plants`), each physical plant's worst distance over its
    runs at each observed node, on a log scale."""
    plt = pyplot()
    t = np.asarray(tube["check"]["t"], float)
    hw = np.asarray(tube["half_width_windows"], float)
    ts, dev = np.asarray(tube["simulated_t"], float), np.asarray(tube["simulated_deviation"], float)
    fig, axes = plt.subplots(1, len(tube["joints"]), figsize=(12, 3.4), sharey=True)
    for i, (ax, name) in enumerate(zip(axes, tube["joints"])):
        ax.step(1e3 * (t[:-1] - t[0]), hw[:, i], where="post", color="tab:green", label="funnel half-width (proved)")
        ax.semilogy(1e3 * (ts - t[0]), np.maximum(dev[:, i], 1e-12), "x", color="tab:red", ms=4,
                    label="chain walk (1 kHz sampled law)")
        for key, run in _plant_runs(tube):
            marker, colour, label = PLANT_MARKS[key]
            tp, dp = np.asarray(run["t"], float), np.asarray(run["distance"], float)
            ax.semilogy(1e3 * (tp - t[0]), np.maximum(dp[:, i], 1e-12), marker, color=colour, ms=3, mfc="none",
                        label=f"{label}, worst of {run['count']} runs")
        ax.set_title(name, fontsize=8)
        ax.set_xlabel(f"ms after {t[0]:.3f} s", fontsize=8)
        ax.tick_params(labelsize=7)
    axes[0].set_ylabel("|q - q_nom| (rad)", fontsize=8)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=7, loc="lower center", ncol=min(len(labels), 3), frameon=False)
    fig.tight_layout(rect=(0, 0.06 * ((len(labels) + 2) // 3) + 0.02, 1, 1))
    return save_png(fig)


def _plant_runs(tube: dict) -> list[tuple[str, dict]]:
    """The record's physical-plant runs that were run (``plants``, verdict "numerical"), in
    :data:`PLANT_MARKS` order."""
    plants = tube.get("plants") or {}
    return [(k, plants[k]) for k in PLANT_MARKS if k in plants and plants[k].get("verdict") == "numerical"]


def _plant_words(tube: dict) -> str:
    """The physical plants started in the funnel's start set (``plants``), in words: per plant the
    runs, the worst |q_i - q_nom,i| / proved half-width and where, the contact events, the support
    foot's motion; "" when the record has none."""
    plants = tube.get("plants")
    if not plants:
        return ""
    joints, parts = tube["joints"], []
    for key in PLANT_MARKS:
        run = plants.get(key)
        if run is None:
            continue
        name = PLANT_MARKS[key][2]
        if run.get("verdict") != "numerical":
            parts.append(f"{name}: not run ({run.get('message', 'not available')})")
            continue
        worst = np.asarray(run["worst"], float)
        at = int(np.argmax(worst))
        step = fmt(run["every"] / tube["options"]["per_ms"], 3)
        where = "every window node" if run["every"] == 1 else f"the nodes {step} ms apart (its steps)"
        inside = ("inside the funnel" if worst.max() < 1 else
                  f"outside it by up to {fmt(float(worst.max()), 3)} times its half-width")
        events = run["events"]
        happened = ("no contact event, FSM switch or saturation" if not events else
                    "runs with " + ", ".join(f"{e} ({c})" for e, c in events.items()))
        parts.append(f"{name} ({run['count']} runs, observed at {where}): worst ratio {fmt(float(worst.max()), 3)} "
                     f"({joints[at]}), {inside}; {happened}; the support foot sank at most "
                     f"{fmt(1e3 * run['sink_max'], 3)} mm, turned {fmt(run['tilt_max'], 3)} rad and slid "
                     f"{fmt(1e3 * run['slide_max'], 3)} mm")
    return (" The physical plants, started from random points of the start set (half on its boundary; the floating "
            "biped with the support foot flat and at rest where the chain walk's is, the swing foot in the air) and "
            "driven by the walk's controller runtime (the same sampled law, its voltage from the plant's own sensed "
            "state every 1 ms), against the proved half-width of each window, |q_i - q_nom,i| / half-width: "
            + "; ".join(parts) + ". On a sticking flat foot the rigid plant's joints move as the funnel's model "
            "(the foot held); MuJoCo's soft contact lets the foot sink and turn, which that model does not have: "
            "as the walks run it (the contact's time constant 12.5 ms, 1 ms steps) and with a stiff contact (1 ms, "
            "0.1 ms steps; the limit the held foot stands for) (simulations beside the proof, not part of it).")


def _cop_words(tube: dict) -> str:
    """The support foot's centre of pressure over the funnel in words (``cop_margin_min``: the
    proved smallest distances from the heel and the toe), beside the chain walk's at its samples."""
    heel, toe = tube.get("cop_margin_min", [None, None])
    if heel is None or toe is None:
        return "its centre of pressure is not bounded, so that the held foot does not tip is an assumption of the model."
    foot, cop = tube.get("foot"), tube.get("simulated_cop")
    beside = ""
    if foot is not None and cop:
        p = 1e3 * np.asarray(cop, float)
        m = np.asarray(tube["cop_margin_windows"], float)
        lo, hi = 1e3 * (m[:, 0] - foot["heel"]), 1e3 * (foot["toe"] - m[:, 1])
        beside = (f" (enclosed between {fmt(float(lo.min()), 3)} and {fmt(float(hi.max()), 3)} mm ahead of the ankle, "
                  f"at most {fmt(float((hi - lo).max()), 3)} mm wide over one window; the chain walk's, at its "
                  f"{len(p)} samples, from {fmt(float(p.min()), 3)} to {fmt(float(p.max()), 3)} mm; the foot from "
                  f"{fmt(-1e3 * foot['heel'], 3)} to {fmt(1e3 * foot['toe'], 3)} mm)")
    if min(heel, toe) > 0:
        return (f"its centre of pressure (the held foot's moment balance) stays at least {fmt(1e3 * heel, 3)} mm "
                f"ahead of the heel and {fmt(1e3 * toe, 3)} mm behind the toe over the funnel{beside}: in the model the "
                "held foot does not tip over its heel or toe (proved over every window's box, not assumed).")
    beyond = " and ".join(f"{fmt(-1e3 * v, 3)} mm beyond the {name}" for name, v in (("heel", heel), ("toe", toe)) if v <= 0)
    return (f"its centre of pressure (the held foot's moment balance) is not proved within the sole over the funnel: "
            f"its enclosure reaches {beyond}{beside}, so that the held foot does not tip is an assumption there.")


def tube_blocks(tube: dict, voltage_limit: float | None = None) -> list[Block]:
    """The funnel along a stretch of the walk (``hybridwalk tube``, re-checked before rendering):
    the claim, per joint the start set, the funnel, the nominal's lag and the tracking bound
    beside the chain walk's error, and the scale of what is not covered."""
    o = tube["options"]
    b = [Block("h2", "A certified funnel along a stretch of the walk"),
         Block("p", f"`hybridwalk tube` ({tube['windows']} windows of {fmt(1 / o['per_ms'], 3)} ms, "
                     + (f"box fitted to the funnel's ellipsoids, largest half-width {fmt(o['radius'], 3)}" if o.get("box") == "fitted"
                        else f"box half-width {fmt(o['radius'], 3)}")
                     + f" in scaled coordinates, metric decay {fmt(tube.get('decay_used', o['decay']), 3)} 1/s; "
                     f"re-checked from tube.json before this report was written): {tube['verdict']}. "
                     f"{tube['claim']}")]
    if tube["verdict"] != "certified":
        return b
    rows = [["joint", "start half-width (rad)", "funnel half-width (rad)", "nominal lag |q_nom - q_d| (rad)",
             "tracking bound (rad)", "chain walk's error (rad)"]]
    for i, name in enumerate(tube["joints"]):
        rows.append([name, fmt(tube["start_half_width"][i], 3), fmt(tube["half_width_max"][i], 3),
                     fmt(tube["nominal_lag_max"][i], 4), fmt(tube["tracking_bound_max"][i], 4),
                     fmt(tube["simulated_error_max"][i], 4)])
    span = tube["t1"] - tube["t0"]
    contact = (f"The support foot's normal force stays at or above {fmt(tube['normal_force_min'], 4)} N and needs a "
               f"friction coefficient of at most {fmt(tube['friction_needed_max'], 3)} over the funnel"
               if tube["friction_needed_max"] is not None and tube["normal_force_min"] > 0 else
               f"The support foot's normal force is not proved positive over the funnel (lower bound "
               f"{fmt(tube['normal_force_min'], 4)} N)") + " (Newton for the whole robot); " + _cop_words(tube)
    outside = [f"{name} ({fmt(tube['simulated_error_max'][i], 4)} against {fmt(tube['tracking_bound_max'][i], 4)} rad)"
               for i, name in enumerate(tube["joints"]) if tube["simulated_error_max"][i] > tube["tracking_bound_max"][i]]
    if o.get("law", "continuous") == "continuous":
        sampled = ("" if not outside else
                   " The chain walk's own error exceeds the bound at " + ", ".join(outside) + ": its controller holds "
                   "the voltage over each 1 ms sample, which the funnel's model (the continuous law) does not, and "
                   "that difference is larger than the funnel.")
    else:
        dev, hw = np.asarray(tube["simulated_deviation"]), np.asarray(tube["half_width_windows"])
        at = np.minimum(np.arange(len(dev)) * o["per_ms"], len(hw) - 1)
        inside = int(np.sum(np.all(dev <= hw[at], axis=1)))
        sampled = (f" The chain walk (the same sampled law on the mode chain, the walk's RK4) is inside the proved "
                   f"funnel at {inside} of its {len(dev)} samples in the stretch (largest distance from the funnel's "
                   f"centre {fmt(float(dev.max()), 3)} rad, smallest proved half-width {fmt(float(hw.min()), 3)} rad)"
                   " (a simulation beside the proof, not part of it).")
    volt = max(tube["voltage_max"])
    limit = "" if voltage_limit is None else f" against the drive limit {fmt(voltage_limit, 3)} V"
    b += [Block("table", rows),
          Block("figure", ("funnel.png", "The funnel's half-width per joint (proved, over each window) and the "
                                         "chain walk's distance from the funnel's centre"
                           + (", with the physical plants' worst distances over their runs" if _plant_runs(tube) else ""))),
          Block("p", f"Reading: the tracking bound is proved only for solutions that start within the start "
                     f"half-widths of the chain walk's state (at most {fmt(max(tube['start_half_width']), 3)} rad), "
                     f"over {fmt(1000 * span, 3)} ms of one single-support phase; the largest |u| over the funnel is "
                     f"{fmt(volt, 3)} V{limit}. {contact} "
                     "The lag of the nominal itself (the closed loop's response to the "
                     f"moving reference) is the error the walk has; the funnel adds the proved spread around it.{sampled}"
                     f"{_plant_words(tube)} A "
                     "certificate for the gait needs the funnel to be wide enough to absorb the switching and the "
                     f"impacts and to close over a cycle: its rate bound reaches {fmt(tube['rate_max'], 3)} 1/s and "
                     f"its defect bound {fmt(tube['defect_max'], 3)} per s here, and it is not attempted beyond this "
                     "stretch (hybridwalk's open issue 14).")]
    return b
