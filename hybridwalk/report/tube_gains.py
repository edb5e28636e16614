"""The funnel for each gain set (issue 14, item 7): a re-checked tube-gains.json record as one table."""

from __future__ import annotations

from typing import Any

import numpy as np

from hybridwalk.report.markup import Block, fmt

__all__ = ["compared_blocks"]


def _verdict(funnel: dict[str, Any], why: str) -> str:
    """The row's verdict, with the reason when it is not certified or its re-check failed."""
    if why:
        return f"check_failed: the re-check found that {why}; nothing of this row is claimed"
    if funnel["verdict"] == "certified":
        return "certified"
    longest = funnel.get("longest_funnel_windows")
    closed = ("" if longest is None else
              f"; the funnel check holds over its first {longest} of {funnel['windows']} windows")
    return f"{funnel['verdict']}: {funnel.get('message', '')}{closed}; nothing is claimed"


def _row(entry: dict[str, Any], why: str, voltage_limit: float | None) -> list[str]:
    """One row: label, stretch, verdict, then the proved numbers of a certified and re-checked
    funnel and the chain walk's beside them ("-" for a row that claims nothing)."""
    f = entry["funnel"]
    head = [entry["label"], f"{fmt(f['t0'], 4)}-{fmt(f['t1'], 4)}", _verdict(f, why)]
    if why or f["verdict"] != "certified":
        return head + ["-"] * 12
    limit = "" if voltage_limit is None else f" / {fmt(voltage_limit, 3)}"
    heel, toe = (None if v is None else 1e3 * v for v in f["cop_margin_min"])
    dev = float(np.max(f["simulated_deviation"]))
    return head + [fmt(max(f["start_half_width"]), 3), fmt(max(f["half_width_max"]), 3),
                   fmt(max(f["tracking_bound_max"]), 4), fmt(max(f["simulated_error_max"]), 4), fmt(dev, 3),
                   fmt(max(f["voltage_max"]), 3) + limit, fmt(f["normal_force_min"], 4),
                   fmt(f["friction_needed_max"], 3), fmt(heel, 3), fmt(toe, 3), fmt(f["rate_max"], 3),
                   _fsm_cell(f.get("fsm"))]


def _fsm_cell(fsm: dict[str, Any] | None) -> str:
    """Whether the FSM is proved to stay in the mode (:mod:`hybridwalk.tube.guards`), in a few words."""
    if not fsm:
        return "-"
    if fsm["proved"]:
        return f"proved (swing sole >= {fmt(1e3 * fsm['swing_clearance_min'], 3)} mm)"
    if not fsm["swing_clearance_min"] > 0:
        return f"not proved: the swing sole may touch ({fmt(1e3 * fsm['swing_clearance_min'], 3)} mm)"
    return f"not proved: filtered support force >= {fmt(fsm['filtered_min'], 4)} N, F_low {fmt(fsm['F_low'], 4)} N"


def compared_blocks(compared: dict[str, Any], voltage_limit: float | None = None) -> list[Block]:
    """The table of ``compared``: ``record`` (tube-gains.json), ``recheck`` (per entry, "" when its
    re-check passed, else why not: :func:`hybridwalk.tube_gains.recheck_compared`) and
    ``not_compared`` (the labels of gain sets there now that the record lacks)."""
    record, why = compared["record"], compared["recheck"]
    o = record["options"]
    rows = [["gains", "stretch (s)", "verdict", "largest start half-width (rad)", "largest funnel half-width (rad)",
             "largest tracking bound (rad)", "chain walk's largest error |q - q_d| (rad, simulated)",
             "chain walk's largest distance from the funnel's centre (rad, simulated)",
             "largest |u| (V)" + ("" if voltage_limit is None else " / limit"), "smallest F_z (N)",
             "largest abs(F_x) / F_z", "CoP margin to the heel (mm)", "CoP margin to the toe (mm)",
             "largest rate bound (1/s)", "FSM stays in the mode"]]
    rows += [_row(entry, w, voltage_limit) for entry, w in zip(record["compared"], why)]
    certified = sum(1 for e, w in zip(record["compared"], why) if not w and e["funnel"]["verdict"] == "certified")
    missing = compared.get("not_compared") or []
    law = ("the walk's sampled law (the PDD law with gravity compensation at the reference at the 1 ms control "
           "instants, held in between)" if o["law"] == "sampled" else "the PDD law continuous in time")
    b = [Block("h3", "The funnel for each gain set"),
         Block("p", f"`hybridwalk tube --compare-gains` (tube-gains.json, every row re-checked from its own record "
                    f"and gains before this report was written: {certified} of {len(rows) - 1} certified). Each row is "
                    f"a funnel of its own, computed as the one above: for the {o['mode'].upper()} mode model (support "
                    f"foot held; {law}, the voltage as the law gives it) along the planned reference over "
                    f"{fmt(1000 * o['duration'], 3)} ms from {fmt(o['at'], 3)} s into the middle {o['mode'].upper()} "
                    f"phase ({o['per_ms']} windows per ms, box {o['box']} with largest half-width {fmt(o['radius'], 3)}, "
                    f"metric decay {fmt(o['decay'], 3)} 1/s), with that row's gains; the chain walk is simulated with "
                    "them too, so each row starts from its own walk's state (its stretch's times are its walk's). A "
                    "certified row proves what the claim above says, with its own numbers: every solution that starts "
                    "within its start half-widths of its chain walk's state stays within its funnel half-widths for "
                    "the whole stretch (so within its tracking bound of the reference), its voltage at most the largest "
                    "|u| (proved over every window's box), and the support foot's normal force, friction and centre "
                    "of pressure as stated (enclosed over every window's box). Not covered, as above: the rest of the "
                    "gait, the switching, the impacts, the physical plants' contacts. The chain walk's columns are "
                    "simulations beside the proof. A row that is not certified, or whose re-check failed, claims "
                    "nothing and says why. A row \"with the rate feedforward\" is the same gains with the reference-rate "
                    "feedforward K2 theta_d' + K3 q_d' added to the law (beyond the paper: the rate terms act on "
                    "the rate errors, -K2 (theta' - theta_d') - K3 (q' - q_d')), its chain walk and its funnel both; "
                    "it is zero along a still reference, so the per-mode theorems and the switched certificates "
                    "hold for it unchanged.")]
    b.append(Block("table", rows))
    beyond = [e["label"] for e, w in zip(record["compared"], why) if not w and e["funnel"]["verdict"] == "certified"
              and any(v is not None and v < 0 for v in e["funnel"]["cop_margin_min"])]
    if beyond:
        b.append(Block("p", "A negative centre-of-pressure margin is how far the enclosure reaches beyond the sole: for "
                            + ", ".join(beyond) + " the funnel is certified but that the held foot does not tip is an "
                            "assumption over it, not proved (its claim says so)."))
    if missing:
        b.append(Block("p", "Not compared (their gain files are there now, the record is older): "
                            + ", ".join(missing) + "; `hybridwalk tube --compare-gains` compares them."))
    return b
