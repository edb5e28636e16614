"""Drive limits as data: the shipped COMAN table, its derived numbers against PARAMETERS.md,
hostile files refused with one line, the mode bounds through E_m."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hybridwalk.errors import ModelError
from hybridwalk.model.drives import (DriveLimits, drive_constants, drive_limits_path, load_drive_limits,
                                     shipped_drive_limits)


@pytest.fixture(scope="module")
def shipped(coman):
    return shipped_drive_limits(coman)


def test_shipped_coman_limits_and_their_derived_numbers(coman, shipped):
    assert shipped.drives == coman.physical_joints
    assert shipped.voltage == (24.0,) * 6 and shipped.current == (12.0,) * 6
    prov = dict(shipped.provenance)
    assert prov["current_limit"].startswith("DATA: S3") and prov["voltage_limit"].startswith("ESTIMATE")
    assert prov["torque_limit"].startswith("ESTIMATE")
    # PARAMETERS.md section 2.3: 12 A x K_t n = 49.6 N m at the link, about 8.0 V at stall
    for mode in coman.mode_names:
        np.testing.assert_allclose(shipped.torque(coman, mode), 12 * 25.52 / 6.175, rtol=1e-12)
        assert abs(shipped.torque(coman, mode)[0] - 49.6) < 0.05
        u_max, gain, band = shipped.mode_bounds(coman, mode)
        np.testing.assert_allclose(band, 12 * 25.52 / 6.175 ** 2, rtol=1e-15)   # 8.03 V
        assert abs(band[0] - 8.03) < 0.005
        np.testing.assert_allclose(gain, 25.52 / 6.175)
        np.testing.assert_allclose(u_max, 24.0)
    rec = shipped.to_record(coman)
    assert rec["drives"]["l_knee"] == {"voltage_limit_V": 24.0, "current_limit_A": 12.0,
                                       "torque_limit_Nm": pytest.approx(12 * 25.52 / 6.175, rel=1e-15)}


def test_voltage_only_is_the_simulator_clamp(coman):
    lim = DriveLimits.voltage_only(coman)
    assert lim.voltage == (100.0,) * 6 and not lim.has_current_limit
    assert all(math.isinf(t) for t in lim.torque(coman, "ds"))
    assert lim.to_record(coman)["drives"]["r_hip"]["current_limit_A"] is None
    with pytest.raises(ModelError, match="u_max must be a finite number > 0"):
        DriveLimits.voltage_only(coman, math.inf)


def test_mode_bounds_follow_each_drives_physical_joint(coman, tmp_path):
    """A per-drive value lands on the mode's drive that moves that physical joint (E_m)."""
    text = drive_limits_path(coman).read_text().replace("value = 24.0", "value = 24.0\nper_drive = { l_knee = 30.0 }")
    (tmp_path / "c.toml").write_text(text)
    lim = load_drive_limits(tmp_path / "c.toml", coman)
    for mode in coman.mode_names:
        Em = coman.motor_embedding(mode)
        u_max = lim.mode_bounds(coman, mode)[0]
        np.testing.assert_allclose(np.abs(Em) @ u_max, lim.voltage)
        assert (np.abs(Em) @ u_max)[coman.physical_joints.index("l_knee")] == 30.0
        V, D = drive_constants(coman, mode)
        np.testing.assert_allclose(np.abs(Em) @ coman.mode(mode).V, V)
        np.testing.assert_allclose(np.abs(Em) @ coman.mode(mode).D, D)


def test_limits_of_another_model_are_refused(coman, shipped):
    from hybridwalk.model import load_model

    other = load_model("chain2")
    with pytest.raises(ModelError, match="do not fit model"):
        shipped.mode_bounds(other, other.mode_names[0])
    with pytest.raises(ModelError, match="ships no drive limits"):
        shipped_drive_limits(other)


@pytest.mark.parametrize("edit,message", [
    (("value = 12.0", "value = -1.0"), r"current_limit\.value must be > 0, got -1\.0"),
    (("value = 12.0", "value = inf"), r"current_limit\.value must be finite"),
    (("value = 24.0", "value = 1e9"), r"voltage_limit\.value must be in \[0\.001, 10000\] V"),
    (("value = 24.0", 'value = "24"'), r"voltage_limit\.value must be a number, got '24'"),
    (('status = "DATA"', 'status = "SURE"'), r"current_limit\.status must be one of DATA, DERIVED, ESTIMATE"),
    (('status = "DATA"', 'status = "' + "x" * 5000 + '"'), r"status must be one of .*\.\.\.'?$"),
    (("format_version = 1", "format_version = true"), r"format_version must be 1, got True"),
    (('model = "coman"', 'model = "chain2"'), r"model must be 'coman'"),
    (("[torque_limit]", "[torque_limit]\nvalue = 50.0"), r"torque_limit\.value is not a known field"),
    (("value = 24.0", "value = 24.0\nper_drive = { l_elbow = 5.0 }"), r"per_drive\.l_elbow is not a known field"),
    (("value = 24.0", "value = 24.0\nper_drive = { l_knee = 0 }"), r"per_drive\.l_knee must be > 0"),
    (("[current_limit]", "[current_limits]"), r"current_limits is not a known field"),
    (('basis = """S3', 'basis = """\\u0007S3'), r"current_limit\.basis must not hold control characters"),
])
def test_hostile_files_are_refused_with_one_line(coman, tmp_path, edit, message):
    text = drive_limits_path(coman).read_text()
    assert edit[0] in text
    (tmp_path / "bad.toml").write_text(text.replace(edit[0], edit[1], 1))
    with pytest.raises(ModelError, match=message) as err:
        load_drive_limits(tmp_path / "bad.toml", coman)
    assert "\n" not in str(err.value) and len(str(err.value)) < 400


def test_unreadable_files(coman, tmp_path):
    with pytest.raises(ModelError, match="no such drive limits file"):
        load_drive_limits(tmp_path / "none.toml", coman)
    (tmp_path / "big.toml").write_bytes(b"#" * (2 << 20))
    with pytest.raises(ModelError, match="byte limit"):
        load_drive_limits(tmp_path / "big.toml", coman)
    (tmp_path / "bad.toml").write_text("format = ")
    with pytest.raises(ModelError, match="not valid TOML"):
        load_drive_limits(tmp_path / "bad.toml", coman)
