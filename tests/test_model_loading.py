"""Reading input files within the documented limits (model/loading.py, model/limits.py): size
checked before parsing, any parser failure or deep nesting one line naming the file, for model
files and gain files alike, through the CLI (exit 2, one line, nothing written)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from hybridwalk.errors import GainsError, ModelError
from hybridwalk.model import load_model
from hybridwalk.model.gains import load_gains
from hybridwalk.model.limits import MAX_FILE_BYTES, MAX_NESTING_DEPTH
from hybridwalk.model.loading import nesting_depth, parse_toml

from test_model_chain import cli_refuses

ROOT = Path(__file__).parents[1]
CHAIN2 = (ROOT / "hybridwalk" / "data" / "models" / "chain2.toml").read_text()
COMAN_GAINS = (ROOT / "hybridwalk" / "data" / "gains" / "coman.toml").read_text()


def test_documented_limits():
    assert MAX_FILE_BYTES == 1 << 20 and MAX_NESTING_DEPTH == 10


def _padded(text: str, size: int) -> str:
    """``text`` with a trailing comment making it exactly ``size`` bytes (still valid TOML)."""
    pad = size - len(text.encode()) - 3
    return text + "\n#" + "x" * pad + "\n"


def test_a_model_of_exactly_the_cap_loads_and_one_byte_more_is_refused(tmp_path):
    at_cap = tmp_path / "at_cap.toml"
    at_cap.write_text(_padded(CHAIN2, MAX_FILE_BYTES))
    assert at_cap.stat().st_size == MAX_FILE_BYTES
    assert load_model(at_cap).digest == load_model("chain2").digest
    over = tmp_path / "over.toml"
    over.write_text(_padded(CHAIN2, MAX_FILE_BYTES + 1))
    with pytest.raises(ModelError, match=f"over.toml: larger than the {MAX_FILE_BYTES} byte limit"):
        load_model(over)


def _sparse(path: Path, size: int) -> Path:
    with path.open("wb") as f:  # a 50 MB file of zero bytes that takes no disk space
        f.truncate(size)
    return path


def test_a_50_mb_file_is_refused_reading_only_the_cap(tmp_path, monkeypatch):
    big = _sparse(tmp_path / "big.toml", 50 << 20)
    sizes = []
    real_open = Path.open

    def spying_open(self, *args, **kwargs):
        stream = real_open(self, *args, **kwargs)
        real_read = stream.read
        stream.read = lambda n=-1: sizes.append(n) or real_read(n)
        return stream
    monkeypatch.setattr(Path, "open", spying_open)
    with pytest.raises(ModelError, match="big.toml: larger than"):
        load_model(big)
    assert sizes == [MAX_FILE_BYTES + 1]


def test_nesting_depth_counts_tables_and_arrays():
    assert nesting_depth({"a": {"b": [[1]]}}) == 4
    deep: dict = {}
    node = deep
    for _ in range(5000):  # deeper than Python's recursion limit: counted without recursion
        node["x"] = {}
        node = node["x"]
    assert nesting_depth(deep) == 5001


@pytest.mark.parametrize("text, message", [
    ("a = " + "[" * 3000 + "]" * 3000, "not valid TOML (nested too deeply to parse"),
    ("a = " + "{b = " * 3000 + "1" + "}" * 3000, "not valid TOML (nested too deeply to parse"),
    (".".join(["k"] * 11) + " = 1", "nested 11 levels deep; the limit is 10"),
    ("a = [[[[[[[[[[1]]]]]]]]]]", "nested 11 levels deep; the limit is 10"),
    ('a = "\n"', "not valid TOML (Illegal character"),
])
def test_parse_toml_refuses_in_one_line(text, message):
    with pytest.raises(ModelError) as info:
        parse_toml(text.encode(), "f.toml", ModelError)
    assert str(info.value).startswith("f.toml: ") and message in str(info.value)
    assert "\n" not in str(info.value)


def test_nesting_at_the_limit_parses():
    assert nesting_depth(parse_toml(b"a = [[[[[[[[[1]]]]]]]]]", "f.toml", ModelError)) == MAX_NESTING_DEPTH


def test_gain_files_share_the_limits(tmp_path, coman):
    assert load_gains(None, coman).model == "coman"  # the shipped file reads as before
    cases = {
        "big.toml": _padded(COMAN_GAINS, MAX_FILE_BYTES + 1),
        "deep.toml": COMAN_GAINS + "deep = " + "[" * 3000 + "]" * 3000 + "\n",
    }
    for name, text in cases.items():
        (tmp_path / name).write_text(text)
        with pytest.raises(GainsError, match=f"^{name}: "):
            load_gains(tmp_path / name, coman)


GAIN_CASES = {
    "big": (lambda p: _sparse(p, 50 << 20), f"big.toml: larger than the {MAX_FILE_BYTES} byte limit"),
    "deep": (lambda p: p.write_text(COMAN_GAINS + "x = " + "{a = " * 3000 + "1" + "}" * 3000 + "\n"),
             "deep.toml: not valid TOML (nested too deeply to parse"),
    "dotted": (lambda p: p.write_text(COMAN_GAINS + ".".join(["k"] * 30) + " = 1\n"),
               "dotted.toml: tables and arrays nested 32 levels deep; the limit is 10"),
    "binary": (lambda p: p.write_bytes(b"\x00\xff" * 100), "binary.toml: not UTF-8 text (byte 1"),
    "folder": (lambda p: p.mkdir(), "is not a regular file (a gain file is expected)"),
}


@pytest.mark.parametrize("case", sorted(GAIN_CASES))
@pytest.mark.parametrize("command", ["certify", "simulate"])
def test_bad_gain_file_through_the_cli(case, command, tmp_path, capsys, monkeypatch):
    make, message = GAIN_CASES[case]
    gains = tmp_path / f"{case}.toml"
    make(gains)
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    cli_refuses([command, "--gains", str(gains), "--out", str(work / "out"),
                 "--derivations", str(work / "derivations")], message, work, capsys)


@pytest.mark.parametrize("command", ["derive", "bound", "export-urdf"])
def test_oversized_and_special_model_files_through_the_cli(command, tmp_path, capsys, monkeypatch):
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    extra = {"derive": ["--out", str(work / "out")], "bound": [],
             "export-urdf": ["--mode", "ss", "-o", str(work / "x.urdf")]}[command]
    big = tmp_path / "big.toml"
    big.write_text(_padded(CHAIN2, MAX_FILE_BYTES + 1))
    cli_refuses([command, "--model", str(big)] + extra, "big.toml: larger than", work, capsys)
    if os.name == "posix":
        cli_refuses([command, "--model", "/dev/zero"] + extra, "/dev/zero: no such model file", work, capsys)
