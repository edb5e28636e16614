"""The walk's part of the report: a simulated walk's summary.json and its figures, by reference."""

from __future__ import annotations

from hybridwalk.report.markup import Block, fmt

__all__ = ["walk_blocks", "drive_blocks"]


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
    b += drive_blocks(walk)
    for name, caption in (("fig5_joint_tracking.png", "Joint tracking (paper Fig. 5)"),
                          ("fig6_com_feet.png", "CoM and feet (paper Fig. 6)"),
                          ("fig7_foot_forces.png", "Foot forces with the FSM phases shaded (paper Fig. 7)"),
                          ("fig8_voltages.png", "Control voltages (paper Fig. 8)"),
                          ("fig_modes.png", "Mode sequence, planned and driven by the forces")):
        b.append(Block("figure", (f"{walk_dir}/{name}", caption)))
    return b


def drive_blocks(walk: dict) -> list[Block]:
    """The drives along the walk (``summary.json`` ``drives``, :func:`hybridwalk.walk.sim.drive_summary`):
    the limits applied and their provenance, time saturated, peak |u|, peak motor torque and
    current per drive, the voltage jumps at the switches. Empty for a summary without them."""
    d = walk.get("drives")
    if d is None:
        return []
    lim = d["limits"]
    rows = [["drive", "u_max (V)", "i_max (A)", "tau_max (N m)", "saturated (s)", "saturated (%)", "of it: current (s)",
             "peak |u| (V)", "peak |u| asked (V)", "peak |V u - D theta'| (N m)", "peak current (A)"]]
    for name, p in d["per_drive"].items():
        ld = lim["drives"][name]
        rows.append([name, fmt(ld["voltage_limit_V"], 4), fmt(ld["current_limit_A"], 4),
                     fmt(ld["torque_limit_Nm"], 4) if not isinstance(ld["torque_limit_Nm"], list)
                     else ", ".join(fmt(t, 4) for t in ld["torque_limit_Nm"]),
                     fmt(p["saturated_s"], 4), fmt(p["saturated_percent"], 3), fmt(p["current_limited_s"], 4),
                     fmt(p["peak_abs_u_V"], 4), fmt(p["peak_abs_u_raw_V"], 4), fmt(p["peak_abs_motor_torque_Nm"], 4),
                     fmt(p["peak_abs_current_A"], 3)])
    jump = d["switch_voltage_jump_V"]
    prov = "; ".join(f"{k}: {v.split(':', 1)[0]}" for k, v in lim["provenance"].items())
    return [Block("p", f"Drive limits: {lim['source']} ({prov}; hybridwalk/data/drives/ documents each basis). "
                       f"The command was saturated for {fmt(d['saturated_s_any'], 4)} s of the walk on some drive; "
                       f"the largest voltage step at an FSM switch is {fmt(jump['max'], 4)} V (mean "
                       f"{fmt(jump['mean'], 4)} V; elsewhere at most {fmt(jump['max_elsewhere'], 4)} V per sample); "
                       f"gravity-compensation ramp {fmt(walk.get('gc_ramp_s'), 3)} s."),
            Block("table", rows)]
