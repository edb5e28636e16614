"""hybridwalk/files.py: output paths stay under the output folder, a folder is replaced only when it
holds the writer's own files, writes are atomic, concurrent writers into one folder take turns,
and the hidden leftovers of an interrupted write are cleaned by the next one (and only those)."""

from __future__ import annotations

import multiprocessing
import os
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from hybridwalk.errors import OptionError, OutputError
from hybridwalk.files import (check_file_option, check_folder_option, check_replaceable, output_path, write_directory,
                              write_file)

ROOT = Path(__file__).resolve().parents[1]


def tree(root: Path) -> dict[str, bytes | str]:
    """Every entry below ``root`` (hidden ones included): file bytes, link targets, folders."""
    out: dict[str, bytes | str] = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            p = Path(dirpath, name)
            rel = p.relative_to(root).as_posix()
            out[rel] = ("link:" + os.readlink(p)) if p.is_symlink() else ("dir" if p.is_dir() else p.read_bytes())
    return out


# ------------------------------------------------------------------------------ output paths

@pytest.mark.parametrize("part, message", [
    ("..", "output name '..' is not a plain file or folder name"),
    (".", "output name '.' is not a plain file or folder name"),
    ("", "output name '' is not a plain file or folder name"),
    ("a/b", "output name 'a/b' is not a plain file or folder name"),
    ("/abs", "output name '/abs' is not a plain file or folder name"),
    ("x\0y", "output name 'x\\x00y' is not a plain file or folder name"),
])
def test_output_path_takes_plain_names_only(tmp_path, part, message):
    with pytest.raises(OutputError) as info:
        output_path(tmp_path / "out", "walk", part)
    assert str(info.value) == message
    assert list(tmp_path.iterdir()) == []


def test_output_path_refuses_a_link_or_a_file_on_the_way(tmp_path):
    out, elsewhere = tmp_path / "out", tmp_path / "elsewhere"
    out.mkdir()
    elsewhere.mkdir()
    (out / "walk").symlink_to(elsewhere)
    with pytest.raises(OutputError) as info:
        output_path(out, "walk", "coman")
    assert str(info.value) == (f"{out / 'walk'}: is a symbolic link; hybridwalk writes only into real folders below "
                               f"{out} (remove the link or choose another --out)")
    (out / "walk").unlink()
    (out / "walk").write_text("a file")
    with pytest.raises(OutputError, match="^.*/out/walk: is a file, not a folder$"):
        output_path(out, "walk", "coman")
    with pytest.raises(OutputError, match="^.*/out/walk: is a file, not a folder$"):
        output_path(out / "walk", "coman")


def test_output_path_under_a_linked_out_folder_is_fine(tmp_path):
    """``--out`` itself may be a link (resolved before comparing); only the parts below it may not."""
    real = tmp_path / "real"
    real.mkdir()
    (tmp_path / "link").symlink_to(real)
    assert output_path(tmp_path / "link", "coman", "certificate.json") == tmp_path / "link" / "coman" / "certificate.json"


def test_folder_and_file_options(tmp_path):
    (tmp_path / "f").write_text("x")
    (tmp_path / "d").mkdir()
    assert check_folder_option(tmp_path / "d", "--out") == tmp_path / "d"
    assert check_folder_option(tmp_path / "new" / "deeper", "--out") == tmp_path / "new" / "deeper"
    assert check_file_option(tmp_path / "f", "-o") == tmp_path / "f"
    assert check_file_option(tmp_path / "new.toml", "-o") == tmp_path / "new.toml"
    for check, path, message in [
        (check_folder_option, tmp_path / "f", f"--out {tmp_path / 'f'}: is a file, not a folder"),
        (check_folder_option, tmp_path / "f" / "x", f"--out {tmp_path / 'f' / 'x'}: {tmp_path / 'f'} is a file, "
                                                    "not a folder"),
        (check_file_option, tmp_path / "d", f"-o {tmp_path / 'd'}: is a folder, not a file"),
        (check_file_option, tmp_path / "f" / "g.toml", f"-o {tmp_path / 'f' / 'g.toml'}: {tmp_path / 'f'} is a "
                                                       "file, not a folder"),
    ]:
        with pytest.raises(OptionError) as info:
            check(path, "--out" if check is check_folder_option else "-o")
        assert str(info.value) == message
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d", "f"]


# ------------------------------------------------------------------------ replacing a folder

def test_write_directory_replaces_its_own_folder(tmp_path):
    target = tmp_path / "coman"
    write_directory(target, {"a.txt": b"1", "b.txt": b"2"})
    write_directory(target, {"a.txt": b"3"}, recognised={"b.txt"})  # b.txt: written by an earlier run
    assert tree(tmp_path) == {"coman": "dir", "coman/a.txt": b"3"}


@pytest.mark.parametrize("intruder", ["file", "folder", "link"])
def test_write_directory_refuses_a_folder_with_foreign_entries(tmp_path, intruder):
    target = tmp_path / "coman"
    write_directory(target, {"a.txt": b"1"})
    if intruder == "file":
        (target / "notes.txt").write_text("mine")
    elif intruder == "folder":
        (target / "a_folder").mkdir()
    else:
        (target / "a.txt").unlink()
        (target / "a.txt").symlink_to(tmp_path / "elsewhere")
    before = tree(tmp_path)
    with pytest.raises(OutputError) as info:
        write_directory(target, {"a.txt": b"2"})
    name = {"file": "'notes.txt'", "folder": "'a_folder'", "link": "'a.txt'"}[intruder]
    assert str(info.value) == (f"{target}: holds 1 entry hybridwalk did not write ({name}); refusing to replace the "
                               "folder (move them away or choose another --out)")
    assert tree(tmp_path) == before


def test_write_directory_refuses_a_link_or_a_file_in_place_of_the_folder(tmp_path):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "keep.txt").write_text("keep")
    (tmp_path / "coman").symlink_to(elsewhere)
    before = tree(tmp_path)
    with pytest.raises(OutputError, match="coman: is a symbolic link; hybridwalk replaces only real folders"):
        write_directory(tmp_path / "coman", {"keep.txt": b"overwritten?"})
    assert tree(tmp_path) == before
    (tmp_path / "coman").unlink()
    (tmp_path / "coman").write_text("a file")
    with pytest.raises(OutputError, match="coman: is a file, not a folder; hybridwalk would replace it"):
        write_directory(tmp_path / "coman", {"a.txt": b"1"})
    assert (tmp_path / "coman").read_text() == "a file"


def test_check_replaceable_accepts_a_predicate(tmp_path):
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "ds_tau_g.casadi").write_bytes(b"")
    check_replaceable(tmp_path / "x", lambda name: name.endswith(".casadi"))
    check_replaceable(tmp_path / "absent", ())
    with pytest.raises(OutputError, match="holds 1 entry"):
        check_replaceable(tmp_path / "x", ())


def test_write_file_is_atomic_and_refuses_a_folder(tmp_path):
    path = write_file(tmp_path / "a" / "b.json", "{}")
    assert path.read_text() == "{}" and tree(tmp_path) == {"a": "dir", "a/b.json": b"{}"}
    with pytest.raises(OutputError, match="^.*/a: is a folder, not a file$"):
        write_file(tmp_path / "a", b"x")
    (tmp_path / "f").write_text("x")
    with pytest.raises(OutputError, match="^.*/f: is a file, not a folder$"):
        write_file(tmp_path / "f" / "g.json", b"x")


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_write_errors_are_output_errors(tmp_path):
    (tmp_path / "ro").mkdir()
    (tmp_path / "ro").chmod(0o500)
    try:
        with pytest.raises(OutputError, match="cannot write"):
            write_file(tmp_path / "ro" / "x.json", b"x")
        with pytest.raises(OutputError, match="cannot write"):
            write_directory(tmp_path / "ro" / "coman", {"a": b"x"})
    finally:
        (tmp_path / "ro").chmod(0o700)


# ----------------------------------------------------------------- interrupted and concurrent

_KILLED_WRITER = """
import os, sys
from pathlib import Path
import hybridwalk.files as files
def die(src, dst):  # the process dies between staging and swapping, as under `kill -9`
    os._exit(9)
files.os.rename = files.os.replace = die
files.{writer}
"""


def _killed(writer: str, cwd: Path) -> None:
    done = subprocess.run([sys.executable, "-c", _KILLED_WRITER.format(writer=writer)], cwd=cwd,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert done.returncode == 9


@pytest.mark.slow
def test_leftovers_of_a_killed_run_are_cleaned_by_the_next(tmp_path):
    write_directory(tmp_path / "coman", {"a.txt": b"1"})
    _killed("write_directory(Path('coman'), {'a.txt': b'2'})", tmp_path)
    leftovers = sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".coman.hybridwalk-staging-"))
    assert len(leftovers) == 1 and (tmp_path / leftovers[0] / "a.txt").read_bytes() == b"2"
    assert (tmp_path / "coman" / "a.txt").read_bytes() == b"1"       # the old folder is intact
    (tmp_path / ".coman.old").mkdir()                                  # what earlier versions left
    (tmp_path / ".coman.hybridwalk-old-abcd_123").mkdir()
    not_ours = [".coman.mine", ".coman.hybridwalk-staging-x", ".other.hybridwalk-staging-abcd_123", "coman2"]
    for name in not_ours:
        (tmp_path / name).mkdir()
    write_directory(tmp_path / "coman", {"a.txt": b"3"})
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["coman", *not_ours])
    assert (tmp_path / "coman" / "a.txt").read_bytes() == b"3"


@pytest.mark.slow
def test_temporary_files_of_a_killed_write_are_cleaned_by_the_next(tmp_path):
    _killed("write_file(Path('certificate.json'), b'{}')", tmp_path)
    [leftover] = [p.name for p in tmp_path.iterdir()]
    assert leftover.startswith(".certificate.json.hybridwalk-tmp-")
    (tmp_path / ".certificate.json.hybridwalk-tmp-abcd_123").write_text("half")
    (tmp_path / ".certificate.json.mine").write_text("not ours")
    write_file(tmp_path / "certificate.json", b"{}")
    assert sorted(p.name for p in tmp_path.iterdir()) == [".certificate.json.mine", "certificate.json"]


def _replace_many(target: str, tag: int, times: int) -> None:
    for i in range(times):
        write_directory(Path(target), {"who.txt": f"{tag} {i}".encode(), f"only_{tag}.txt": b"x"},
                        recognised=lambda name: name.startswith("only_"))


def _check_after_racing(tmp_path: Path, writers: int, times: int) -> None:
    assert sorted(p.name for p in tmp_path.iterdir()) == ["coman"]     # no staging folder left
    files = sorted(p.name for p in (tmp_path / "coman").iterdir())
    tag, i = (tmp_path / "coman" / "who.txt").read_text().split()
    assert files == sorted(["who.txt", f"only_{tag}.txt"]) and int(tag) in range(writers) and int(i) == times - 1


def test_concurrent_threads_replacing_one_folder_all_succeed(tmp_path):
    errors = []

    def run(tag):
        try:
            _replace_many(str(tmp_path / "coman"), tag, 40)
        except BaseException as exc:  # noqa: BLE001 - collected and asserted below
            errors.append(exc)
    threads = [threading.Thread(target=run, args=(tag,)) for tag in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    _check_after_racing(tmp_path, 3, 40)


@pytest.mark.slow
def test_concurrent_processes_replacing_one_folder_all_succeed(tmp_path):
    ctx = multiprocessing.get_context("spawn")
    procs = [ctx.Process(target=_replace_many, args=(str(tmp_path / "coman"), tag, 30)) for tag in range(2)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(120)
    assert [p.exitcode for p in procs] == [0, 0]
    _check_after_racing(tmp_path, 2, 30)
