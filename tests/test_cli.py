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

BAD = Path(__file__).parent / "bad_inputs"
SUBCOMMANDS = ("derive", "export-urdf", "certify", "report", "tune", "bound", "simulate")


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
    assert ("--model" in out) == (command is not None)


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
