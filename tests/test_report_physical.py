"""The report's physical walks: the agreement rule against hand-made summaries, the table and
figure from them, and a summary.json that simulate did not write refused in one line."""

from __future__ import annotations

import copy
import json

import pytest

from hybridwalk.report.markup import markdown
from hybridwalk.report.physical import (PHASE_TOLERANCE_S, TRACKING_TOLERANCE_RAD, agreement, ending,
                                        figure_walks, physical_blocks)


def _summary(plant="mujoco", ds=0.33, knee=0.37, sequence=("ds", "lss", "ds", "rss")) -> dict:
    segments, t = [], 0.0
    for m in sequence:
        d = ds if m == "ds" else 1.2
        segments.append({"mode": m, "start": t, "end": t + d})
        t += d
    durations = {m: {"count": sequence.count(m), "mean": (ds if m == "ds" else 1.2) if m in sequence else None}
                 for m in ("ds", "lss", "rss")}
    foot = {"F_z_max_N": 195.0, "F_x_max_abs_N": 20.0, "slipping_seconds": 0.1,
            "viability_while_loaded": {"F_z_min_N": 0.3, "friction_min_N": 0.0, "cop_to_heel_min_m": 0.01,
                                       "cop_to_toe_min_m": -0.002}}
    return {"plant": plant, "ds_reference": "per_leg", "status": "completed", "message": "ok",
            "mode_sequence": list(sequence), "segments": segments, "planned_phases": segments,
            "phase_durations": durations,
            "tracking_error_rad": {"physical_max": {"l_knee": knee, "r_knee": 0.3}},
            "com_error_m": {"max": 0.05}, "feet": {"left": foot, "right": foot},
            "voltage": {"max_abs_V": 9.1}}


def test_agreement_within_the_stated_tolerances():
    a = _summary()
    assert agreement(a, _summary("rigid", ds=0.33 + 0.9 * PHASE_TOLERANCE_S,
                                 knee=0.37 + 0.9 * TRACKING_TOLERANCE_RAD)) == (True, [])
    ok, diffs = agreement(a, _summary("rigid", ds=0.33 + 1.1 * PHASE_TOLERANCE_S))
    assert not ok and diffs == ["DS mean stay 0.33 s against 0.385 s"]
    ok, diffs = agreement(a, _summary("rigid", knee=0.37 + 1.1 * TRACKING_TOLERANCE_RAD))
    assert not ok and diffs[0].startswith("l_knee tracking max")
    ok, diffs = agreement(a, _summary("rigid", sequence=("ds", "lss")))
    assert not ok and diffs[0] == "phase sequences differ (4 against 2 phases)"


def test_the_table_shows_every_walk_and_the_comparison():
    walks = {"walk-mujoco-per_leg": (_summary(), "../walk-mujoco-per_leg/coman"),
             "walk-rigid-per_leg": (_summary("rigid", ds=0.5), "../walk-rigid-per_leg/coman")}
    text = markdown(physical_blocks(walks, None))
    assert "| quantity | mujoco, DS reference per_leg | rigid, DS reference per_leg |" in text
    assert "centre of pressure to toe, min (m) | -0.002 | -0.002" in text
    assert "they differ: DS mean stay 0.33 s against 0.5 s" in text
    assert "](../walk-rigid-per_leg/coman/fig_physical_forces.png)" in text
    assert figure_walks(walks, None)[:8] == b"\x89PNG\r\n\x1a\n"
    assert physical_blocks({}, None) == []


def _ended(mode="rss", contact=("flat", "flat"), plan=("ds", "lss", "ds", "rss", "ds")) -> dict:
    """A walk run along ``plan`` whose FSM stayed in ``mode`` after its fourth phase."""
    w = _summary(sequence=plan[:4])
    w["planned_phases"] = _summary(sequence=plan)["segments"]
    w["fsm"] = {"F_high_N": 147.2, "F_low_N": 103.9, "dwell_s": 0.1}
    w["end"] = {"t_s": 10.0, "mode": mode, "since_s": 3.9, "F_filtered_N": {"left": 7.9, "right": 165.3},
                "contact": dict(zip(("left", "right"), contact))}
    return w


def test_a_walk_that_ends_in_another_mode_than_the_plan_says_how():
    chain = _summary(sequence=("ds", "lss", "ds", "rss", "ds"))
    text = ending(_ended(), chain)
    assert text.startswith("mujoco, DS reference per_leg ends in RSS, entered at 3.9 s, where the plan ends in DS")
    assert "the left foot is flat on the ground, the right foot flat on the ground" in text
    assert "F_L = 7.9 N, F_R = 165.3 N" in text
    assert "RSS ends when the right foot's force falls below F_low = 103.9 N; it stays at 165.3 N" in text
    assert "with the left foot on the ground too" in text and "The chain plant's walk does end in DS" in text
    # the swing foot still in the air: no reading about the weight on both feet; no chain walk: no comparison
    lifted = ending(_ended(contact=("air", "flat")))
    assert "the left foot is in the air" in lifted and "stays at 165.3 N." in lifted and "ground too" not in lifted and "chain plant" not in lifted
    # the walk ends as planned, or did not complete, or its summary predates the end record: nothing to say
    assert ending(_ended(plan=("ds", "lss", "ds", "rss", "rss")) | {"end": _ended()["end"]}) is None
    assert ending(_ended() | {"status": "fell"}) is None
    assert ending(_summary()) is None
    walks = {"walk-mujoco-per_leg": (_ended(), "../walk-mujoco-per_leg/coman")}
    assert text in markdown(physical_blocks(walks, chain))


def test_a_summary_simulate_did_not_write_is_one_line(tmp_path, capsys):
    """report with a physical walk's summary.json missing a key: an artifact error, exit 1, one line, nothing written."""
    from conftest import ROOT
    from hybridwalk.cli import main

    (tmp_path / "coman").mkdir()
    (tmp_path / "coman" / "certificate.json").write_bytes((ROOT / "certificates" / "coman" / "certificate.json")
                                                          .read_bytes())
    folder = tmp_path / "walk-mujoco-per_leg" / "coman"
    folder.mkdir(parents=True)
    broken = copy.deepcopy(_summary())
    del broken["feet"]["left"]
    (folder / "summary.json").write_text(json.dumps(broken))
    capsys.readouterr()
    code = main(["report", "--model", "coman", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 1 and err.count("\n") == 1 and "is not one `hybridwalk simulate` wrote" in err, err
    assert sorted(p.name for p in (tmp_path / "coman").iterdir()) == ["certificate.json"]
    (folder / "summary.json").write_bytes(b"\xff" * 10)
    code = main(["report", "--model", "coman", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 1 and "unreadable" in err and err.count("\n") == 1


@pytest.mark.parametrize("key", ["status", "mode_sequence"])
def test_physical_blocks_need_the_summary_keys(key):
    s = _summary()
    del s[key]
    with pytest.raises(KeyError):
        physical_blocks({"walk-mujoco-per_leg": (s, "x")}, None)
