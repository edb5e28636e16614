"""The walk's part of the report: a simulated walk's summary.json and its figures, by reference."""

from __future__ import annotations

from hybridwalk.report.markup import Block, fmt

__all__ = ["walk_blocks"]


def walk_blocks(walk: dict, walk_dir: str) -> list[Block]:
    """The simulated walk (``hybridwalk simulate``): its summary and figures, by reference."""
    seq = " ".join(m.upper() for m in walk["mode_sequence"])
    te, com, volt = walk["tracking_error_rad"], walk["com_error_m"], walk["voltage"]
    rows = [["phase", "count", "mean (s)", "min (s)", "max (s)"]]
    for m, d in walk["phase_durations"].items():
        if d["count"]:
            rows.append([m.upper(), str(d["count"]), fmt(d["mean"], 4), fmt(d["min"], 4), fmt(d["max"], 4)])
    b = [Block("h2", "The switched closed loop: a simulated walk"),
         Block("p", f"`hybridwalk simulate` with the same gains: {walk['steps_planned']} steps planned, "
                     f"{walk['status']} ({walk['message']}). Mode sequence driven by the simulated foot forces: {seq}. "
                     f"Tracking error in the active mode's coordinates: max {fmt(te['active_mode_max'], 4)} rad; "
                     f"CoM error max {fmt(com['max'], 3)} m; largest |u| {fmt(volt['max_abs_V'], 4)} V."),
         Block("table", rows)]
    for name, caption in (("fig5_joint_tracking.png", "Joint tracking (paper Fig. 5)"),
                          ("fig6_com_feet.png", "CoM and feet (paper Fig. 6)"),
                          ("fig7_foot_forces.png", "Foot forces with the FSM phases shaded (paper Fig. 7)"),
                          ("fig8_voltages.png", "Control voltages (paper Fig. 8)"),
                          ("fig_modes.png", "Mode sequence, planned and driven by the forces")):
        b.append(Block("figure", (f"{walk_dir}/{name}", caption)))
    return b
