"""Model files: the shipped models load; every bad file gives one line naming the field, exit
status 2, no traceback, and writes nothing."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hybridwalk.cli import main
from hybridwalk.errors import ModelError
from hybridwalk.model import builtin_models, load_model, planar_chain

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
}


def test_every_bad_file_has_an_expectation():
    assert sorted(p.stem for p in BAD.glob("*.toml")) == sorted(EXPECTED)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_bad_model_raises_model_error(name):
    with pytest.raises(ModelError, match=None) as info:
        load_model(BAD / f"{name}.toml")
    assert EXPECTED[name] in str(info.value)
    assert f"{name}.toml" in str(info.value)


@pytest.mark.parametrize("name", sorted(EXPECTED))
@pytest.mark.parametrize("command", ["derive", "export-urdf"])
def test_bad_model_cli_one_line_exit_2_nothing_written(name, command, tmp_path, capsys):
    out = tmp_path / "out"
    argv = {"derive": ["derive", "--out", str(out)],
            "export-urdf": ["export-urdf", "--mode", "ss", "-o", str(out / "x.urdf")]}[command]
    code = main(argv + ["--model", str(BAD / f"{name}.toml")])
    captured = capsys.readouterr()
    assert code == 2
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and EXPECTED[name] in lines[0]
    assert "Traceback" not in captured.err
    assert not out.exists()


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
