"""The command line as a user meets it: every subcommand's --help; usage errors are one line,
exit status 2; the bad-input corpus gives ``report`` one line, exit status 2 and nothing written
(the other commands: tests/test_model_chain.py); and the files meet: `simulate` then `report` (with --out, and with the defaults)
puts the walk into the report."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from conftest import ROOT
from hybridwalk.cli import build_parser, main
from test_files import tree

BAD = Path(__file__).parent / "bad_inputs"
SUBCOMMANDS = ("derive", "export-urdf", "import-urdf", "certify", "report", "tune", "bound", "robust", "simulate", "tube", "campaign")


def test_the_subcommands_are_the_documented_ones():
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    assert tuple(sub.choices) == SUBCOMMANDS


@pytest.mark.parametrize("command", [None, *SUBCOMMANDS])
def test_help(command, capsys):
    with pytest.raises(SystemExit) as info:
        main([command, "--help"] if command else ["--help"])
    out = capsys.readouterr().out
    assert info.value.code == 0
    assert out.startswith(f"usage: hybridwalk {command}" if command else "usage: hybridwalk ") and "options:" in out
    assert ("--model" in out) == (command not in (None, "import-urdf"))  # import-urdf makes a model


E = "hybridwalk: error: "
NUMBER_ERRORS = [  # every numeric option: out of range, NaN, infinity, not a number -> the exact line
    (["certify", "--tol", "0"], "argument --tol: must be a finite number in (0, 1], got '0'"),
    (["certify", "--tol", "inf"], "argument --tol: must be a finite number in (0, 1], got 'inf'"),
    (["bound", "--tol", "nan"], "argument --tol: must be a finite number in (0, 1], got 'nan'"),
    (["bound", "--tol", "2"], "argument --tol: must be a finite number in (0, 1], got '2'"),
    (["bound", "--max-boxes", "0"], "argument --max-boxes: must be an integer in [1, 10000000], got '0'"),
    (["bound", "--max-boxes", "1e9"], "argument --max-boxes: must be an integer in [1, 10000000], got '1e9'"),
    (["bound", "--max-seconds=-inf"], "argument --max-seconds: must be a finite number in (0, 86400] s, got '-inf'"),
    (["bound", "--max-seconds", "1e6"], "argument --max-seconds: must be a finite number in (0, 86400] s, got '1e6'"),
    (["certify", "--robust-dwell", "-1"], "argument --robust-dwell: must be an integer in [0, 16], got '-1'"),
    (["certify", "--robust-dwell", "two"], "argument --robust-dwell: must be an integer in [0, 16], got 'two'"),
    (["certify", "--robust-dwell", "17"], "argument --robust-dwell: must be an integer in [0, 16], got '17'"),
    (["certify", "--workers", "0"], "argument --workers: must be an integer in [1, 16], got '0'"),
    (["certify", "--reference-rate", "NaN"],
     "argument --reference-rate: must be a finite number in (0, 100] rad/s, got 'NaN'"),
    (["tune", "-o", "g.toml", "--max-evaluations", "0"],
     "argument --max-evaluations: must be an integer in [1, 10000], got '0'"),
    (["tune", "-o", "g.toml", "--alpha-margin", "inf"],
     "argument --alpha-margin: must be a finite number in (0, 10], got 'inf'"),
    (["tune", "-o", "g.toml", "--voltage-limit", "1e300"],
     "argument --voltage-limit: must be a finite number in (0, 1000] V, got '1e300'"),
    (["simulate", "--duration", "soon"], "argument --duration: must be a finite number in (0, 300] s, got 'soon'"),
    (["simulate", "--duration", "1e9"], "argument --duration: must be a finite number in (0, 300] s, got '1e9'"),
    (["simulate", "--duration", "nan"], "argument --duration: must be a finite number in (0, 300] s, got 'nan'"),
    (["derive", "--max-links", "0"], "argument --max-links: must be an integer in [1, 100], got '0'"),
    (["simulate", "--max-links", "1000"], "argument --max-links: must be an integer in [1, 100], got '1000'"),
]


@pytest.mark.parametrize("argv, message", [
    ([], "the following arguments are required: command"),
    (["fly"], "argument command: invalid choice: 'fly' (choose from ..."),
    (["derive", "--colour", "red"], "unrecognized arguments: --colour red"),
    (["export-urdf", "-o", "x.urdf"], "the following arguments are required: --mode"),
    (["tune"], "the following arguments are required: -o/--output"),
    (["bound", "--box", "cube"], "argument --box: invalid choice: 'cube' (choose from ..."),
    (["simulate", "--ds-reference", "left"], "argument --ds-reference: invalid choice: 'left' (choose from ..."),
    (["simulate", "--feedforward", "both"], "argument --feedforward: invalid choice: 'both' (choose from ..."),
    (["simulate", "--feedforward", ""], "argument --feedforward: invalid choice: '' (choose from ..."),
    *NUMBER_ERRORS,
])
def test_usage_errors_are_one_line_exit_2(argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as info:
        main(argv)
    captured = capsys.readouterr()
    assert info.value.code == 2
    lines = captured.err.splitlines()
    if message.endswith(" ..."):  # the list of choices is quoted differently by Python versions
        assert len(lines) == 1 and lines[0].startswith(E + message[:-4]), captured.err
    else:
        assert lines == [E + message], captured.err
    assert captured.out == "" and list(tmp_path.iterdir()) == []


def test_every_numeric_option_has_a_range():
    """No option is parsed as a bare float or int: each has a range checked by the parser."""
    for command, sub in next(a for a in build_parser()._actions if a.dest == "command").choices.items():
        for action in sub._actions:
            assert action.type not in (float, int), (command, action.dest)


@pytest.mark.parametrize("name", sorted(p.stem for p in BAD.glob("*.toml")))
def test_bad_model_in_report_is_one_line_exit_2_nothing_written(name, tmp_path, monkeypatch, capsys):
    """``report`` on the bad-input corpus (the other commands that read a model are run on it by
    tests/test_model_chain.py): one line naming the file, exit 2, nothing written."""
    monkeypatch.chdir(tmp_path)
    code = main(["report", "--out", str(tmp_path / "out"), "--model", str(BAD / f"{name}.toml")])
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith("hybridwalk: error: "), captured.err
    assert f"{name}.toml" in lines[0] and "Traceback" not in captured.err
    assert captured.out == "" and list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------------- files that meet

WALK_HEADING = "## The switched closed loop: a simulated walk"


def _report_with_a_walk(root: Path, out_args: list[str], capsys, *, report_before: bool = False) -> str:
    """The committed COMAN certificate copied below ``root``, a two-second walk simulated and the
    report rendered with ``out_args``; report.md, after checking that its figure links resolve."""
    certificates = root / (out_args[1] if out_args else "certificates")
    (certificates / "coman").mkdir(parents=True)
    shutil.copy(ROOT / "certificates" / "coman" / "certificate.json", certificates / "coman" / "certificate.json")
    if report_before:  # the control: without a walk, no walk section
        assert main(["report", *out_args]) == 0
        assert WALK_HEADING not in (certificates / "coman" / "report.md").read_text()
    assert main(["simulate", "--duration", "2", "--no-compile", "--no-timeseries",
                 "--derivations", str(ROOT / "derivations"), *out_args]) in (0, 1)
    assert (certificates / "walk" / "coman" / "summary.json").is_file()
    assert main(["report", *out_args]) == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert last.startswith(f"{Path(out_args[1] if out_args else 'certificates') / 'coman'}: wrote ") and "report.md" in last
    md = (certificates / "coman" / "report.md").read_text()
    links = [line.split("](", 1)[1].split(")", 1)[0] for line in md.splitlines() if "](../walk/" in line]
    assert len(links) == 5 and all((certificates / "coman" / link).is_file() for link in links), links
    return md


@pytest.mark.slow
def test_simulate_then_report_with_out(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    md = _report_with_a_walk(tmp_path, ["--out", "X"], capsys, report_before=True)
    assert WALK_HEADING in md


@pytest.mark.slow
def test_simulate_then_report_with_the_defaults(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    md = _report_with_a_walk(tmp_path, [], capsys)
    assert WALK_HEADING in md


@pytest.mark.parametrize("plant, argv, feedforward", [
    ("chain", [], "none"), ("chain", ["--feedforward", "rates"], "rates"),
    ("mujoco", ["--feedforward", "motor"], "motor"), ("rigid", [], "none")])
def test_simulate_passes_the_feedforward_to_the_walk(plant, argv, feedforward, tmp_path, monkeypatch):
    """``simulate --feedforward`` reaches :func:`hybridwalk.walks.simulate_walk` (chain) or
    :func:`hybridwalk.walks.simulate_physical_walk` (a physical plant); default none."""
    import hybridwalk.walks

    class Called(Exception):
        pass

    def record(*args, **kwargs):
        raise Called(kwargs)

    monkeypatch.setattr(hybridwalk.walks, "simulate_walk" if plant == "chain" else "simulate_physical_walk", record)
    with pytest.raises(Called) as info:
        main(["simulate", "--plant", plant, "--out", str(tmp_path / "out"), *argv])
    assert info.value.args[0]["feedforward"] == feedforward


# ----------------------------------------------------------------- output paths, before any work

def _refuses(argv: list[str], message: str, root: Path, capsys, code: int = 2) -> None:
    """``argv`` exits with ``code``, stderr exactly the one line ``message``, nothing on stdout, and
    nothing below ``root`` (which holds --out, the CWD and anything a link points to) changed."""
    before = tree(root)
    assert main(argv) == code
    captured = capsys.readouterr()
    assert captured.err.splitlines() == [E + message] and captured.out == "", captured.err
    assert tree(root) == before


OUT_COMMANDS = {  # every command with --out, as it would run (fast: each is refused before any work)
    "derive": ["derive"],
    "certify": ["certify", "--switched"],
    "simulate": ["simulate", "--duration", "2", "--derivations", str(ROOT / "derivations")],
    "report": ["report"],
}


@pytest.mark.parametrize("command", sorted(OUT_COMMANDS))
def test_out_naming_a_file_is_refused_before_any_work(command, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("not a folder")
    _refuses([*OUT_COMMANDS[command], "--out", "afile"], "--out afile: is a file, not a folder", tmp_path, capsys)
    _refuses([*OUT_COMMANDS[command], "--out", "afile/below"], "--out afile/below: afile is a file, not a folder",
             tmp_path, capsys)


@pytest.mark.parametrize("argv", [["export-urdf", "--mode", "ds"], ["tune"], ["tune", "--switched"]])
def test_dash_o_naming_a_folder_is_refused_before_any_work(argv, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "folder").mkdir()
    (tmp_path / "afile").write_text("x")
    _refuses([*argv, "-o", "folder"], "-o/--output folder: is a folder, not a file", tmp_path, capsys)
    _refuses([*argv, "-o", "afile/g.toml"], "-o/--output afile/g.toml: afile is a file, not a folder", tmp_path, capsys)


LINKED = {  # command -> the folder below --out that is made a link
    "derive": "coman", "certify": "coman", "report": "coman", "simulate": "walk/coman",
}


@pytest.mark.parametrize("command", sorted(LINKED))
def test_a_linked_model_folder_is_refused_and_nothing_is_written_through_it(command, tmp_path, monkeypatch, capsys):
    """OUT/<model> (OUT/walk/<model> for simulate) a symbolic link to a folder outside OUT: refused
    in one line, the linked folder untouched; the next run after the link is removed succeeds as
    far as its own checks go (no hidden ``.coman.old`` to remove by hand)."""
    monkeypatch.chdir(tmp_path)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "certificate.json").write_text("{}")
    link = tmp_path / "X" / LINKED[command]
    link.parent.mkdir(parents=True)
    link.symlink_to(elsewhere)
    _refuses([*OUT_COMMANDS[command], "--out", "X"], f"X/{LINKED[command]}: is a symbolic link; hybridwalk writes "
             "only into real folders below X (remove the link or choose another --out)", tmp_path, capsys)
    assert sorted(p.name for p in link.parent.iterdir()) == [Path(LINKED[command]).name]


@pytest.mark.parametrize("command, folder", [("derive", "coman"), ("simulate", "walk/coman")])
@pytest.mark.parametrize("intruder", ["notes.txt", "sub"])
def test_a_folder_with_foreign_files_is_not_replaced(command, folder, intruder, tmp_path, monkeypatch, capsys):
    """derive replaces OUT/<model> and simulate OUT/walk/<model> as a whole: a file (or folder)
    they did not write there refuses the run before any work, and nothing is deleted."""
    monkeypatch.chdir(tmp_path)
    target = tmp_path / "X" / folder
    target.mkdir(parents=True)
    (target / "summary.json").write_text("{}")          # a name hybridwalk writes there (simulate)
    (target / intruder).mkdir() if intruder == "sub" else (target / intruder).write_text("mine")
    foreign = sorted({intruder} | ({"summary.json"} if command == "derive" else set()))
    shown = ", ".join(repr(n) for n in foreign)
    _refuses([*OUT_COMMANDS[command], "--out", "X"], f"X/{folder}: holds {len(foreign)} "
             f"entr{'y' if len(foreign) == 1 else 'ies'} hybridwalk did not write ({shown}); refusing to replace the "
             "folder (move them away or choose another --out)", tmp_path, capsys)


def test_certificate_json_a_folder_is_refused_before_certifying(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "X" / "coman" / "certificate.json").mkdir(parents=True)
    _refuses(["certify", "--out", "X"], "X/coman/certificate.json: is a folder, not a file", tmp_path, capsys)


# -------------------------------------------------------------------------- --max-links, tune

def test_max_links_raises_the_link_limit(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    model = str(BAD / "too_many_links.toml")
    _refuses(["export-urdf", "--mode", "ss", "-o", "x.urdf", "--model", model],
             "too_many_links.toml: modes.ss.links has 25 entries, more than the limit of 24 links per mode (MAX_LINKS_PER_MODE; "
             "20 links take ~36 s to derive); --max-links N (load_model(..., max_links=N)) raises it", tmp_path, capsys)
    assert main(["export-urdf", "--mode", "ss", "-o", "x.urdf", "--model", model, "--max-links", "25"]) == 0
    assert capsys.readouterr().out == "x.urdf: URDF of chain2 mode ss (25 joints)\n"
    assert (tmp_path / "x.urdf").read_text().count("<joint ") >= 25
    _refuses(["export-urdf", "--mode", "ss", "-o", "y.urdf", "--model", "chain2", "--max-links", "1"],
             "chain2.toml: modes.ss.links has 2 entries, more than the limit of 1 links per mode (MAX_LINKS_PER_MODE; "
             "20 links take ~36 s to derive); --max-links N (load_model(..., max_links=N)) raises it", tmp_path, capsys)


def test_tune_without_feasible_gains_is_one_line_exit_2(tmp_path, monkeypatch, capsys):
    """A pendulum whose drive is too weak to hold it (V = 1e-3 N m/V, the lower end of its
    documented range): no gains meet the voltage budget. One line, exit 2, no gain file."""
    import functools

    import hybridwalk.synthesis.tuning as tuning

    monkeypatch.chdir(tmp_path)
    text = (ROOT / "hybridwalk" / "data" / "models" / "pendulum1.toml").read_text()
    assert "\nV = 6.0\n" in text
    (tmp_path / "weak.toml").write_text(text.replace("\nV = 6.0\n", "\nV = 0.001\n"))
    monkeypatch.setattr(tuning, "TuningOptions", functools.partial(tuning.TuningOptions, maxiter=3))  # quick
    before = tree(tmp_path)
    assert main(["tune", "--model", "weak.toml", "-o", "gains.toml"]) == 2
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert len(lines) == 1 and captured.out == "", captured.err
    assert lines[0].startswith(f"{E}ss: no gains satisfy the conditions within the ranges (worst: ")
    assert lines[0].endswith("); widen the ranges, raise the voltage limit or lower the margins")
    assert tree(tmp_path) == before


@pytest.mark.slow
def test_derive_cleans_its_leftovers_and_replaces_its_own_folder(tmp_path, monkeypatch, capsys):
    """What an interrupted derive leaves (a hidden staging folder, an earlier version's
    ``.coman.old``) is removed by the next derive into the same folder; derive replaces its own
    folder; nothing else in OUT is touched; ``derive --check`` then finds the files up to date."""
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "X"
    (out / ".coman.hybridwalk-staging-abcd_123").mkdir(parents=True)
    (out / ".coman.hybridwalk-staging-abcd_123" / "ds_tau_g.casadi").write_bytes(b"half")
    (out / ".coman.old").mkdir()
    (out / "keep.txt").write_text("a user's file beside the model folder")
    for _ in range(2):
        assert main(["derive", "--out", "X"]) == 0
        assert sorted(p.name for p in out.iterdir()) == ["coman", "keep.txt"]
    assert main(["derive", "--check", "--out", "X"]) == 0
    assert capsys.readouterr().out.splitlines()[-1].startswith("X/coman: 34 files up to date")
