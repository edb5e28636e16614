"""The report's physical walks: the same controller and FSM on whole-robot simulators.

``hybridwalk simulate --plant P --ds-reference R`` writes ``OUT/walk-P-R/<model>/summary.json``
(:mod:`hybridwalk.walk.physical_outputs`); the report reads every such summary it finds and shows,
beside the chain plant's walk (the paper's welded-foot models, :mod:`hybridwalk.report.walk`):

* one table, a column per walk: status, phase sequence, phase durations, tracking and CoM
  errors, peak and lowest loaded foot forces, the contact-viability margins (F_z, friction, centre
  of pressure to heel and toe; negative = violated), slipping, time saturated, peak |u|;
* where two physical plants ran the same DS reference, whether they agree within
  :data:`PHASE_TOLERANCE_S` on every phase's mean duration and :data:`TRACKING_TOLERANCE_RAD` on
  every joint's largest tracking error, with the same phase sequence;
* for a completed walk that ends in another mode than the plan, how it ends (:func:`ending`): the
  last mode and since when, the contact states and the forces the FSM's guards saw at the end;
* ``walks.png`` (drawn here from the summaries' segments): the mode timeline of the plan and of
  every walk; and each physical walk's own figures, by reference.

These are simulations: numerical evidence about the models simulated, not certificates.
"""

from __future__ import annotations

import numpy as np

from hybridwalk.model.modes import OTHER_SIDE, SUPPORT
from hybridwalk.report.markup import Block, fmt, pyplot, save_png

__all__ = ["PHASE_TOLERANCE_S", "TRACKING_TOLERANCE_RAD", "physical_blocks", "figure_walks", "agreement", "ending"]

#: Two walks agree when their phase sequences are equal, each mode's mean stay differs by at most
#: this (s), and each joint's largest tracking error by at most TRACKING_TOLERANCE_RAD.
PHASE_TOLERANCE_S = 0.05
TRACKING_TOLERANCE_RAD = 0.05
_COLOR = {"ds": "#9b7fd0", "rss": "#e06666", "lss": "#e3c63b"}
_FIGURES = (("fig_physical_tracking.png", "joint tracking"),
            ("fig_physical_forces.png", "ground reactions (not clipped) and contact states"),
            ("fig_physical_viability.png", "contact-viability margins"),
            ("fig_physical_voltages.png", "voltages, saturation shaded"))


def _label(w: dict) -> str:
    return f"{w['plant']}, DS reference {w['ds_reference']}"


def _margin(w: dict, key: str) -> float | None:
    values = [f["viability_while_loaded"].get(key) for f in w["feet"].values()]
    values = [v for v in values if v is not None]
    return min(values) if values else None


def agreement(a: dict, b: dict) -> tuple[bool, list[str]]:
    """Whether walks ``a`` and ``b`` agree (module docstring), and the differences found."""
    diffs = []
    if a["mode_sequence"] != b["mode_sequence"]:
        diffs.append(f"phase sequences differ ({len(a['mode_sequence'])} against {len(b['mode_sequence'])} phases)")
    for m, da in a["phase_durations"].items():
        db = b["phase_durations"].get(m, {})
        if da.get("mean") is not None and db.get("mean") is not None and abs(da["mean"] - db["mean"]) > PHASE_TOLERANCE_S:
            diffs.append(f"{m.upper()} mean stay {fmt(da['mean'], 4)} s against {fmt(db['mean'], 4)} s")
    for j, ea in a["tracking_error_rad"]["physical_max"].items():
        eb = b["tracking_error_rad"]["physical_max"].get(j)
        if eb is not None and abs(ea - eb) > TRACKING_TOLERANCE_RAD:
            diffs.append(f"{j} tracking max {fmt(ea, 3)} rad against {fmt(eb, 3)} rad")
    return not diffs, diffs


_ON = {"flat": "flat on the ground", "heel": "on its heel", "toe": "on its toe", "air": "in the air"}


def ending(w: dict, chain: dict | None = None) -> str | None:
    """A sentence on how a completed walk ends when its last mode is not the plan's (None
    otherwise, or for a summary without an ``end`` record); ``chain``: the chain plant's walk."""
    end, planned = w.get("end"), w["planned_phases"][-1]
    if w["status"] != "completed" or end is None or end["mode"] == planned["mode"]:
        return None
    mode, F, contact = end["mode"], end["F_filtered_N"], end["contact"]
    text = (f"{_label(w)} ends in {mode.upper()}, entered at {fmt(end['since_s'], 4)} s, where the plan ends in "
            f"{planned['mode'].upper()} ({fmt(planned['start'], 4)} to {fmt(planned['end'], 4)} s). At its last sample "
            f"({fmt(end['t_s'], 4)} s) the left foot is {_ON[contact['left']]}, the right foot {_ON[contact['right']]}, and the "
            f"forces the FSM's guards see are F_L = {fmt(F['left'], 4)} N, F_R = {fmt(F['right'], 4)} N.")
    support = SUPPORT[mode]
    if support in F:
        other = OTHER_SIDE[support]
        text += (f" {mode.upper()} ends when the {support} foot's force falls below F_low = "
                 f"{fmt(w['fsm']['F_low_N'], 4)} N; it stays at {fmt(F[support], 4)} N")
        if contact[other] != "air":
            text += (f" with the {other} foot on the ground too: the single-support law compensates gravity as if "
                     f"the {support} leg carried the whole robot, so standing on both feet the weight stays on that "
                     f"leg, and the guard never fires")
            if chain is not None and chain["mode_sequence"][-1] == planned["mode"]:
                text += (". The chain plant's walk does end in " + planned["mode"].upper() + ": its foot forces "
                         "are a lever rule on the centre of mass between the feet, not a reaction")
        text += "."
    return text


def _durations(w: dict) -> str:
    return "; ".join(f"{m.upper()} {d['count']} x {fmt(d['mean'], 3)} s" for m, d in w["phase_durations"].items()
                     if d["count"])


def physical_blocks(walks: dict[str, tuple[dict, str]], chain: dict | None) -> list[Block]:
    """The physical walks (``walks``: folder name -> (summary, folder relative to the report)) beside
    the chain plant's walk ``chain`` (its summary, or None)."""
    if not walks:
        return []
    summaries = [s for s, _ in walks.values()]
    b = [Block("h2", "The walk on physical plants"),
         Block("p", "The same controller runtime and FSM drive a whole-robot simulator: the floating-base sagittal "
                    "biped (hybridwalk.model.biped) with both legs, six series-elastic drives and heel/toe feet on "
                    "the ground, whose contact model produces the foot forces the FSM reads (no formula, no welded "
                    "feet). These are simulations, not certificates. Margins below are minima while a foot is "
                    "loaded; a negative margin is a violation of contact viability.")]
    cols = ([("chain plant (paper's models), DS reference " + chain.get("ds_reference", "average"), chain)]
            if chain is not None else []) + [(_label(s), s) for s in summaries]
    rows = [["quantity"] + [c for c, _ in cols]]

    def row(name, f):
        rows.append([name] + [f(w) for _, w in cols])

    row("status", lambda w: f"{w['status']} ({w['message']})")
    row("phases", lambda w: str(len(w["mode_sequence"])))
    row("phase durations (count x mean)", _durations)
    row("tracking error max (rad)", lambda w: fmt(max(w["tracking_error_rad"]["physical_max"].values()), 4))
    row("CoM error max (m)", lambda w: fmt(w["com_error_m"]["max"], 3))
    row("peak foot F_z (N)", lambda w: fmt(max(f["F_z_max_N"] for f in w["feet"].values()), 4)
        if "feet" in w else "–")
    row("lowest loaded F_z (N)", lambda w: fmt(_margin(w, "F_z_min_N"), 3) if "feet" in w else "–")
    row("friction margin min, mu F_z - |F_x| (N)", lambda w: fmt(_margin(w, "friction_min_N"), 3)
        if "feet" in w else "–")
    row("centre of pressure to heel, min (m)", lambda w: fmt(_margin(w, "cop_to_heel_min_m"), 3) if "feet" in w else "–")
    row("centre of pressure to toe, min (m)", lambda w: fmt(_margin(w, "cop_to_toe_min_m"), 3) if "feet" in w else "–")
    row("slipping (s, left / right)", lambda w: " / ".join(fmt(w["feet"][s]["slipping_seconds"], 3) for s in
                                                           ("left", "right")) if "feet" in w else "–")
    row("joint range margin min (rad)", lambda w: fmt(min(w["joint_range_margin_min_rad"].values()), 3)
        if "joint_range_margin_min_rad" in w else "–")
    row("time saturated, any drive (s)", lambda w: fmt(w["drives"]["saturated_s_any"], 4) if "drives" in w else "–")
    row("drive limits", lambda w: w["drives"]["limits"]["source"] if "drives" in w else "–")
    row("peak |u| (V)", lambda w: fmt(w["voltage"]["max_abs_V"], 4))
    b.append(Block("table", rows))
    b.append(Block("p", "Reading the margins: a foot that reaches its friction cone slides, on MuJoCo and on "
                        "hybridwalk's rigid plant (Coulomb sliding: the friction force -mu F_z sign(v) against the "
                        "slip velocity, until the foot sticks again), with a friction margin of 0 while it slides, "
                        "counted as slipping; on the rigid plant the margin is negative only where a held foot's F_z "
                        "is (a contact problem left unresolved). MuJoCo's centre of pressure "
                        "is the force-weighted mean of its contact points, which lie on the heel and toe spheres (radius MjcfOptions.sole_radius, hybridwalk.walk.mjcf), so "
                        "it can sit up to a radius outside the heel or toe point. The rigid plant's reactions include "
                        "the constraint stabilisation (Baumgarte) forces, so a foot about to lift can show a slightly "
                        "negative F_z (the table's lowest loaded F_z) at the sample before its contact is released."))
    by_reference: dict[str, list[dict]] = {}
    for s in summaries:
        by_reference.setdefault(s["ds_reference"], []).append(s)
    for ref, group in by_reference.items():
        for i in range(len(group)):
            for j in range(i + 1, len(group)):
                ok, diffs = agreement(group[i], group[j])
                b.append(Block("p", f"{_label(group[i])} against {_label(group[j])}: "
                                    + ("they agree (same phase sequence, mean stays within "
                                       f"{PHASE_TOLERANCE_S:g} s, joint tracking maxima within "
                                       f"{TRACKING_TOLERANCE_RAD:g} rad)." if ok else
                                       "they differ: " + "; ".join(diffs) + ".")))
    b += [Block("p", text) for text in (ending(w, chain) for w in summaries) if text is not None]
    b.append(Block("figure", ("walks.png", "Mode timelines: the plan and every simulated walk")))
    for name, (s, folder) in walks.items():
        for file, caption in _FIGURES:
            b.append(Block("figure", (f"{folder}/{file}", f"{_label(s)}: {caption}")))
    return b


def figure_walks(walks: dict[str, tuple[dict, str]], chain: dict | None) -> bytes:
    """The mode timeline (from each summary's ``segments``) of the plan and of every walk."""
    plt = pyplot()
    rows = []
    first = chain if chain is not None else next(iter(walks.values()))[0]
    rows.append(("plan", first["planned_phases"], None))
    if chain is not None:
        rows.append(("chain plant", chain["segments"], chain["status"]))
    rows += [(_label(s), s["segments"], s["status"]) for s, _ in walks.values()]
    fig, ax = plt.subplots(figsize=(11, 0.6 * len(rows) + 1.2))
    for k, (label, segments, status) in enumerate(rows):
        y = len(rows) - 1 - k
        for seg in segments:
            ax.barh(y, seg["end"] - seg["start"], left=seg["start"], color=_COLOR[seg["mode"]], edgecolor="k", lw=0.3)
        if status is not None and status != "completed":
            end = segments[-1]["end"] if segments else 0.0
            ax.text(end, y, f"  {status}", va="center", fontsize=8, color="C3")
    ax.set_yticks(np.arange(len(rows)), [r[0] for r in reversed(rows)], fontsize=8)
    ax.set_xlabel("t (s)")
    handles = [plt.Rectangle((0, 0), 1, 1, color=c) for c in _COLOR.values()]
    ax.legend(handles, [m.upper() for m in _COLOR], loc="upper right", fontsize=7, ncol=3)
    ax.set_title("Mode sequence of the plan and of each simulated walk (FSM on each plant's foot forces)")
    fig.tight_layout()
    return save_png(fig)
