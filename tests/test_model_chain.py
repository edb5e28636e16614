"""Model files: the shipped models load; every bad file gives one line naming the field, exit
status 2, no traceback, and writes nothing."""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from hybridwalk.cli import main
from hybridwalk.errors import ModelError
from hybridwalk.model import builtin_models, load_model, model_from_dict, planar_chain
from hybridwalk.model.limits import MAX_LINKS_PER_MODE, MAX_MODES, RANGES
from hybridwalk.model.names import NAME_PATTERN, is_name

BAD = Path(__file__).parent / "bad_inputs"

# file -> a fragment the one-line message must contain (it names the field)
EXPECTED = {
    "negative_mass": "modes.ss.links[0].mass must be > 0",
    "zero_mass": "modes.ss.links[0].mass must be > 0",
    "negative_length": "modes.ss.links[0].length must be >= 0",
    "zero_stiffness": "modes.ss.drives[0].P must be > 0",
    "negative_stiffness": "modes.ss.drives[0].P must be > 0",
    "nan_inertia": "modes.ss.links[0].inertia must be finite",
    "inf_gravity": "gravity must be finite",
    "missing_mass": "modes.ss.links[0].mass is missing",
    "unknown_key": "modes.ss.links[0].colour is not a known field",
    "wrong_limits_count": "modes.ss.links[0].limits must be [lower, upper], got 3 values",
    "inverted_limits": "modes.ss.links[0].limits must have lower < upper",
    "string_number": "modes.ss.drives[0].D must be a number",
    "unknown_drive_joint": "modes.ss.drives[0].joint must name a joint of this mode",
    "bad_format": "format must be 'hybridwalk-model'",
    "not_toml": "not valid TOML",
    "undriven_joint": "leave joint 'j2' without a drive",
    "coman_wrong_count": "modes.lss.link_physical must have 6 entries",
    "coman_negative_gain": "modes.ds.drives[2].V must be > 0",
    # names are identifiers (NAME_PATTERN); the value is shown, cut to ~40 characters
    "name_traversal": f"name must be a name matching {NAME_PATTERN} (ASCII letters, digits, _), got '../escaped'",
    "name_absolute": "name must be a name matching [A-Za-z_][A-Za-z0-9_]{0,63} (ASCII letters, digits, _), got '/abs/path'",
    "name_dot": "name must be a name matching [A-Za-z_][A-Za-z0-9_]{0,63} (ASCII letters, digits, _), got '.'",
    "name_unicode": "name must be a name matching [A-Za-z_][A-Za-z0-9_]{0,63} (ASCII letters, digits, _), got 'c\u00f6man'",
    "name_long": "name must be a name matching [A-Za-z_][A-Za-z0-9_]{0,63} (ASCII letters, digits, _), got '" + "a" * 36 + "...",
    "name_code": "name must be a name matching [A-Za-z_][A-Za-z0-9_]{0,63} (ASCII letters, digits, _), got \"__import__('os')\"",
    "name_empty": "name must be a name matching [A-Za-z_][A-Za-z0-9_]{0,63} (ASCII letters, digits, _), got ''",
    "name_newline": "name must be a name matching [A-Za-z_][A-Za-z0-9_]{0,63} (ASCII letters, digits, _), got 'a\\nb'",
    "name_number": "name must be a name matching [A-Za-z_][A-Za-z0-9_]{0,63} (ASCII letters, digits, _), got 3",
    "mode_traversal": "modes: mode name must be a name matching [A-Za-z_][A-Za-z0-9_]{0,63} (ASCII letters, digits, _), got '../x'",
    "mode_absolute": "modes: mode name must be a name matching [A-Za-z_][A-Za-z0-9_]{0,63} (ASCII letters, digits, _), got '/abs/path'",
    "mode_dot": "modes: mode name must be a name matching [A-Za-z_][A-Za-z0-9_]{0,63} (ASCII letters, digits, _), got '.'",
    "mode_unicode": "modes: mode name must be a name matching [A-Za-z_][A-Za-z0-9_]{0,63} (ASCII letters, digits, _), got '\u00df'",
    "mode_long": "modes: mode name must be a name matching [A-Za-z_][A-Za-z0-9_]{0,63} (ASCII letters, digits, _), got '" + "m" * 36 + "...",
    "mode_code": "modes: mode name must be a name matching [A-Za-z_][A-Za-z0-9_]{0,63} (ASCII letters, digits, _), got \"__import__('os')\"",
    "mode_empty": "modes: mode name must be a name matching [A-Za-z_][A-Za-z0-9_]{0,63} (ASCII letters, digits, _), got ''",
    "link_name_bad": "modes.ss.links[0].name must be a name matching [A-Za-z_][A-Za-z0-9_]{0,63} (ASCII letters, digits, _), got 'lo wer'",
    "joint_name_bad": "modes.ss.links[0].joint must be a name matching [A-Za-z_][A-Za-z0-9_]{0,63} (ASCII letters, digits, _), got 'j1/../x'",
    "drive_name_bad": "modes.ss.drives[0].name must be a name matching [A-Za-z_][A-Za-z0-9_]{0,63} (ASCII letters, digits, _), got 'motor-1'",
    "physical_joint_bad": "physical_joints[0] must be a name matching [A-Za-z_][A-Za-z0-9_]{0,63} (ASCII letters, digits, _), got '../j1'",
    "duplicate_link": "modes.ss.links has the link name 'lower' twice",
    "duplicate_joint": "modes.ss.links has the joint name 'j1' twice",
    "duplicate_drive": "modes.ss.drives has the drive name 'j1_motor' twice",
    "unknown_key_newline": "'x\\ny' is not a known field",
    "description_control": "description must not hold control characters, got '\\x00' at 83",
    # documented physical ranges (RANGES): no later product of the model's numbers overflows
    "huge_mass": "modes.ss.links[0].mass must be in [1e-06, 10000] kg, got 1e+308",
    "tiny_mass": "modes.ss.links[0].mass must be in [1e-06, 10000] kg, got 1e-300",
    "huge_integer_mass": "modes.ss.links[0].mass must be finite, got 1000000000000000000000000000000000000...",
    "huge_length": "modes.ss.links[0].length must be in [0, 100] m, got 1000000.0",
    "huge_stiffness": "modes.ss.drives[0].P must be in [0.001, 1e+07] N m/rad, got 1e+300",
    "huge_gravity": "gravity must be in [0.001, 100] m/s^2, got 1e+308",
    "huge_axis": "modes.ss.links[0].axis must be in [-6.28319, 6.28319] rad, got 10000000000.0",
    "huge_limits": "modes.ss.links[0].limits[0] must be in [-6.28319, 6.28319] rad, got -1e+300",
    # file limits (model/loading.py)
    "deep_arrays": "not valid TOML (nested too deeply to parse",
    "deep_inline_tables": "not valid TOML (nested too deeply to parse",
    "deep_dotted_keys": "tables and arrays nested 20 levels deep; the limit is 10 (MAX_NESTING_DEPTH)",
    "not_utf8": "not UTF-8 text (byte 47",
    "too_many_links": "modes.ss.links has 25 entries, more than the limit of 24 links per mode (MAX_LINKS_PER_MODE; "
                      "20 links take ~36 s to derive); --max-links N (load_model(..., max_links=N)) raises it",
}


def test_every_bad_file_has_an_expectation():
    assert sorted(p.stem for p in BAD.glob("*.toml")) == sorted(EXPECTED)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_bad_model_raises_model_error(name):
    with pytest.raises(ModelError, match=None) as info:
        load_model(BAD / f"{name}.toml")
    assert EXPECTED[name] in str(info.value)
    assert f"{name}.toml" in str(info.value)


def cli_refuses(argv: list[str], fragment: str, workdir: Path, capsys) -> str:
    """Run the CLI in an empty ``workdir``: exit 2, stderr exactly one line "hybridwalk: error: ..."
    holding ``fragment``, nothing on stdout, and ``workdir`` (which holds every --out) left empty."""
    workdir.mkdir(exist_ok=True)
    code = main(argv)
    captured = capsys.readouterr()
    assert code == 2, captured
    assert captured.err.startswith("hybridwalk: error: ") and captured.err.count("\n") == 1, captured.err
    assert fragment in captured.err, captured.err
    assert captured.out == ""
    assert list(workdir.iterdir()) == []
    return captured.err


COMMANDS = {
    "derive": lambda out: ["derive", "--out", str(out)],
    "export-urdf": lambda out: ["export-urdf", "--mode", "ss", "-o", str(out / "x.urdf")],
    "bound": lambda out: ["bound"],
    "tune": lambda out: ["tune", "-o", str(out / "gains.toml")],
    "certify": lambda out: ["certify", "--out", str(out), "--derivations", str(out / "derivations")],
    "simulate": lambda out: ["simulate", "--out", str(out), "--derivations", str(out / "derivations")],
}


@pytest.mark.parametrize("name", sorted(EXPECTED))
@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_bad_model_cli_one_line_exit_2_nothing_written(name, command, tmp_path, capsys, monkeypatch):
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)  # a command's default output folder would land here
    cli_refuses(COMMANDS[command](work / "out") + ["--model", str(BAD / f"{name}.toml")], EXPECTED[name], work, capsys)


def test_unknown_option_exits_2(capsys):
    with pytest.raises(SystemExit) as info:
        main(["derive", "--colour", "red"])
    assert info.value.code == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_unknown_mode_is_one_line(tmp_path, capsys):
    code = main(["export-urdf", "--mode", "xss", "-o", str(tmp_path / "x.urdf")])
    assert code == 2 and "no mode 'xss'" in capsys.readouterr().err


@pytest.mark.parametrize("name", builtin_models())
def test_builtin_models_load(name):
    model = load_model(name)
    assert model.name == name and len(model.digest) == 64


def test_coman_published_figures(coman):
    """The shipped COMAN model carries the published figures (PARAMETERS.md)."""
    rss = coman.mode("rss")
    lengths = {lk.name: lk.length for lk in rss.links}
    assert lengths["support_thigh"] == 0.2258 and lengths["support_shank"] == 0.2010
    masses = {lk.name: lk.mass for lk in rss.links}
    assert masses["support_thigh"] == pytest.approx(3.617, abs=1e-3)
    assert masses["support_shank"] == pytest.approx(2.140, abs=1e-3)
    total = sum(masses.values()) + 0.666467  # plus the fixed support foot
    assert total == pytest.approx(17.65, abs=1e-3)
    for mode in ("rss", "ds"):
        m = coman.mode(mode)
        np.testing.assert_array_equal(m.P, 395.46)
        np.testing.assert_array_equal(m.J, 0.1387)
        np.testing.assert_array_equal(m.D, 25.52)
        np.testing.assert_array_equal(m.V, 6.175)


def test_ds_selection_matrix_and_embeddings(coman):
    ds = coman.mode("ds")
    np.testing.assert_array_equal(ds.S, np.kron(np.eye(3), np.ones((2, 1))))  # eq. (5)
    E, Em = coman.embedding("ds"), coman.motor_embedding("ds")
    np.testing.assert_array_equal(Em @ ds.S, E)  # each drive sits on its joint's physical side
    for mode in ("rss", "lss"):
        E = coman.embedding(mode)
        np.testing.assert_array_equal(E.T @ E, np.eye(6))  # a signed permutation


def test_digest_ignores_comments_and_tracks_values(tmp_path):
    text = (Path(__file__).parents[1] / "hybridwalk" / "data" / "models" / "chain2.toml").read_text()
    (tmp_path / "a.toml").write_text("# another comment\n" + text)
    (tmp_path / "b.toml").write_text(text.replace("mass = 2.0", "mass = 2.5", 1))
    base = load_model("chain2").digest
    assert load_model(tmp_path / "a.toml").digest == base
    assert load_model(tmp_path / "b.toml").digest != base


def test_planar_chain_is_valid_for_any_length():
    for n in (1, 3, 24):
        assert planar_chain(n).mode("ss").n_joints == n
    with pytest.raises(ModelError):
        planar_chain(0)


# ------------------------------------------------------------------ names, limits, digests


SHIPPED_DIGESTS = {  # recorded before names and ranges were validated: validation changes no digest
    # coman: since it is generated from IIT's URDF by import-urdf (it was 241ebf54... hand-lumped)
    "coman": "3464acac8030dd7dfd6bd7905d9923726305ddb650dcda4c309d45992e0948ae",
    "pendulum1": "069f205a0710746678ca34b086b0cd0c1c6e8e788be058419545cb7065d2fd13",
    "chain2": "78889822040dbc632f3d52a0ee1ce1854b380c14e28dabf7214c6acbc907cab6",
}


@pytest.mark.parametrize("name", sorted(SHIPPED_DIGESTS))
def test_shipped_models_keep_their_digests(name):
    assert load_model(name).digest == SHIPPED_DIGESTS[name]


def test_committed_artifacts_carry_the_coman_digest():
    root = Path(__file__).parents[1]
    manifest = json.loads((root / "derivations" / "coman" / "manifest.json").read_text())
    certificate = json.loads((root / "certificates" / "coman" / "certificate.json").read_text())
    assert manifest["model_digest"] == certificate["model"]["digest"] == load_model("coman").digest


@pytest.mark.parametrize("name", builtin_models())
def test_shipped_names_are_identifiers(name):
    model = load_model(name)
    names = [model.name, *model.physical_joints]
    for mode in model.modes:
        names += [mode.name, *(lk.name for lk in mode.links), *mode.joint_names, *(d.name for d in mode.drives)]
        names += [j for pairs in mode.link_physical for j, _ in pairs] + [j for j, _ in mode.drive_physical]
    assert all(is_name(n) for n in names), [n for n in names if not is_name(n)]


def _chain2() -> dict:
    return tomllib.loads((Path(__file__).parents[1] / "hybridwalk" / "data" / "models" / "chain2.toml").read_text())


def _set(data: dict, field: str, value: float) -> dict:
    if field == "gravity":
        data["gravity"] = value
    elif field in "PJDV":
        data["modes"]["ss"]["drives"][0][field] = value
    elif field == "limits":
        data["modes"]["ss"]["links"][0]["limits"] = [value, 2 * math.pi] if value < 0 else [-2 * math.pi, value]
    else:
        data["modes"]["ss"]["links"][0][field] = value
    return data


@pytest.mark.parametrize("field", sorted(RANGES))
def test_ranges_include_their_bounds_and_refuse_beyond(field):
    lo, hi, _ = RANGES[field]
    for inside in (lo, hi):
        model_from_dict(_set(_chain2(), field, inside))
    for outside in (math.nextafter(lo, -math.inf), math.nextafter(hi, math.inf)):
        with pytest.raises(ModelError, match=rf"\.?{field}(\[\d\])? must be"):
            model_from_dict(_set(_chain2(), field, outside))


@pytest.mark.parametrize("end", [0, 1])
def test_alpha_bound_stays_finite_at_the_ends_of_every_range(end):
    """Every number at the bottom (or the top) of its range at once: the derivation and the
    interval bound of alpha stay finite (mass = 1e308 overflowed them before the ranges)."""
    from hybridwalk.bounds.alpha import alpha_bound
    from hybridwalk.derivation.symbolic import derive

    data = _chain2()
    data["gravity"] = RANGES["gravity"][end]
    for link in data["modes"]["ss"]["links"]:
        link.update({k: RANGES[k][end] for k in ("length", "mass", "com_along", "com_across", "inertia", "axis", "N")})
        link["limits"] = list(RANGES["limits"][:2])
    for drive in data["modes"]["ss"]["drives"]:
        drive.update({k: RANGES[k][end] for k in "PJDV"})
    result = alpha_bound(derive(model_from_dict(data), "ss"), box="limits")
    assert result.status == "converged" and 0 < result.lower <= result.upper < math.inf


def test_link_limit_is_raised_by_a_keyword():
    assert MAX_LINKS_PER_MODE == 24
    with pytest.raises(ModelError, match="--max-links N \\(load_model\\(..., max_links=N\\)\\) raises it"):
        load_model(BAD / "too_many_links.toml")
    assert load_model(BAD / "too_many_links.toml", max_links=25).mode("ss").n_joints == 25
    with pytest.raises(ModelError, match="more than the limit of 1 links per mode"):
        load_model("chain2", max_links=1)
    assert planar_chain(MAX_LINKS_PER_MODE + 1).mode("ss").n_joints == MAX_LINKS_PER_MODE + 1  # asked for


def test_mode_limit():
    data = _chain2()
    data["modes"] = {f"m{i}": data["modes"]["ss"] for i in range(MAX_MODES + 1)}
    with pytest.raises(ModelError, match=f"modes has {MAX_MODES + 1} modes, more than the limit of {MAX_MODES}"):
        model_from_dict(data)


def test_description_limit():
    data = _chain2()
    data["description"] = "x" * 2001
    with pytest.raises(ModelError, match="description has 2001 characters, more than the limit of 2000"):
        model_from_dict(data)


def test_name_pattern_is_the_documented_one():
    assert NAME_PATTERN == "[A-Za-z_][A-Za-z0-9_]{0,63}"
    assert is_name("a" * 64) and not is_name("a" * 65)
    assert not any(is_name(s) for s in ("../escaped", "/abs/path", ".", "c\u00f6man", "__import__('os')", "",
                                        "x\n", "\uff41", "a b", "1x", None, 3))


def test_an_unknown_mode_is_shown_short(coman):
    with pytest.raises(ModelError) as info:
        coman.mode("x" * 300 + "\nsecond line")
    assert "\n" not in str(info.value) and len(str(info.value)) < 120


def test_max_links_must_be_a_positive_integer():
    from hybridwalk.errors import OptionError
    for bad in (0, -1, 2.5, True):
        with pytest.raises(OptionError, match="max_links must be an integer >= 1"):
            load_model("chain2", max_links=bad)
