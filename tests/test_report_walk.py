"""The report's walk section: the summary's drives block becomes a table of limits, time
saturated, peak voltage, motor torque and current; an older summary without it still renders."""

from __future__ import annotations

from hybridwalk.model.drives import shipped_drive_limits
from hybridwalk.report.markup import markdown
from hybridwalk.report.walk import drive_blocks, walk_blocks


def _summary(coman, drives: bool) -> dict:
    s = {"mode_sequence": ["ds", "lss", "ds"], "tracking_error_rad": {"active_mode_max": 0.37},
         "com_error_m": {"max": 0.05}, "voltage": {"max_abs_V": 12.4}, "steps_planned": 1, "status": "completed",
         "message": "10 samples", "phase_durations": {"ds": {"count": 2, "mean": 0.4, "min": 0.3, "max": 0.5},
                                                     "lss": {"count": 1, "mean": 1.1, "min": 1.1, "max": 1.1},
                                                     "rss": {"count": 0, "mean": None, "min": None, "max": None}},
         "gc_ramp_s": 0.0}
    if drives:
        per = {j: {"saturated_s": 0.009 if "knee" in j else 0.0, "saturated_percent": 0.09 if "knee" in j else 0.0,
                   "voltage_limited_s": 0.0, "current_limited_s": 0.009 if "knee" in j else 0.0,
                   "peak_abs_u_V": 12.36, "peak_abs_u_raw_V": 13.54, "peak_abs_motor_torque_Nm": 49.59,
                   "peak_abs_current_A": 12.0, "peak_abs_motor_rate_rad_s": 2.28} for j in coman.physical_joints}
        s["drives"] = {"limits": shipped_drive_limits(coman).to_record(coman), "per_drive": per,
                       "saturated_s_any": 0.015, "switch_voltage_jump_V": {"max": 8.08, "mean": 6.39, "max_elsewhere": 3.09}}
    return s


def test_drive_table(coman):
    text = markdown(walk_blocks(_summary(coman, True), "walk/coman"))
    assert "shipped: hybridwalk/data/drives/coman.toml" in text
    assert "voltage_limit: ESTIMATE; current_limit: DATA; torque_limit: ESTIMATE" in text
    row = next(line for line in text.splitlines() if line.startswith("| l_knee"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells == ["l_knee", "24", "12", "49.59", "0.009", "0.09", "0.009", "12.36", "13.54", "49.59", "12"]
    assert "largest voltage step at an FSM switch is 8.08 V" in text


def test_a_summary_without_drives_renders(coman):
    assert drive_blocks(_summary(coman, False)) == []
    assert "Drive limits" not in markdown(walk_blocks(_summary(coman, False), "walk/coman"))
