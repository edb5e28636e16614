"""hybridwalk/walk/artifacts.py: the generated files are opened only when every one matches the
sha256 its manifest records (and the manifest the model digest); a swapped, truncated, missing or
extra file is refused naming the file, in the library and in the CLI (one line, exit status 1)."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import pytest

from conftest import ROOT
from hybridwalk.cli import main
from hybridwalk.derivation.layout import is_generated_name
from hybridwalk.errors import ArtifactError
from hybridwalk.walk.artifacts import open_artifacts
from test_files import tree

COMMITTED = ROOT / "derivations" / "coman"
RERUN = "run `hybridwalk derive --model coman`"


@pytest.fixture
def copy(tmp_path) -> Path:
    """A copy of the committed derivations/coman, to tamper with."""
    target = tmp_path / "derivations" / "coman"
    shutil.copytree(COMMITTED, target)
    return target


def _manifest(folder: Path) -> dict:
    return json.loads((folder / "manifest.json").read_text())


def _rewrite_manifest(folder: Path, manifest: dict) -> None:
    (folder / "manifest.json").write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")


def test_the_committed_files_open_and_the_manifest_covers_every_file(coman, copy):
    artifacts = open_artifacts(coman, copy)
    assert artifacts.function("rss", "tau_g").name() == "rss_tau_g"
    manifest = _manifest(copy)
    listed = {f["file"] for f in manifest["functions"]} | set(manifest["files"]) | {"manifest.json"}
    assert listed == {p.name for p in copy.iterdir()} and len(listed) == 34
    for f in manifest["functions"]:
        assert hashlib.sha256((copy / f["file"]).read_bytes()).hexdigest() == f["sha256"]
    assert all(is_generated_name("coman", name) for name in listed)


def _refused(coman, folder: Path) -> str:
    with pytest.raises(ArtifactError) as info:
        open_artifacts(coman, folder)
    return str(info.value)


def test_a_swapped_function_file_is_refused(coman, copy):
    shutil.copy(copy / "ds_tau_g.casadi", copy / "rss_tau_g.casadi")
    assert _refused(coman, copy) == (f"{copy / 'rss_tau_g.casadi'}: sha256 differs from manifest.json (changed, "
                                     f"truncated or swapped since `hybridwalk derive` wrote it); {RERUN}")


def test_a_truncated_function_file_is_refused(coman, copy):
    data = (copy / "rss_forward_dynamics.casadi").read_bytes()
    (copy / "rss_forward_dynamics.casadi").write_bytes(data[: len(data) // 2])
    assert _refused(coman, copy).startswith(f"{copy / 'rss_forward_dynamics.casadi'}: sha256 differs from manifest")


def test_a_changed_c_source_is_refused(coman, copy):
    with open(copy / "hybridwalk_coman.c", "a") as fh:
        fh.write("/* changed */\n")
    assert _refused(coman, copy).startswith(f"{copy / 'hybridwalk_coman.c'}: sha256 differs from manifest")


def test_a_missing_file_is_refused(coman, copy):
    (copy / "ds_control.casadi").unlink()
    assert _refused(coman, copy) == f"{copy / 'ds_control.casadi'}: missing (listed in manifest.json); {RERUN}"


def test_an_extra_file_is_refused(coman, copy):
    (copy / "zz_extra.casadi").write_bytes(b"")
    assert _refused(coman, copy) == (f"{copy / 'zz_extra.casadi'}: not a file `hybridwalk derive` wrote (not in "
                                     f"manifest.json); remove it or {RERUN}")


def test_a_linked_file_is_refused(coman, copy, tmp_path):
    shutil.move(copy / "ds_tau_g.casadi", tmp_path / "elsewhere.casadi")
    (copy / "ds_tau_g.casadi").symlink_to(tmp_path / "elsewhere.casadi")
    assert _refused(coman, copy) == f"{copy / 'ds_tau_g.casadi'}: not a regular file; {RERUN}"


@pytest.mark.parametrize("tamper, message", [
    (lambda m: m.pop("files"), "no sha256 of the C sources and the derivation (written by an older hybridwalk)"),
    (lambda m: m.update(functions="all"), "no list of functions"),
    (lambda m: m["functions"].pop(), "does not list the 30 function files of model 'coman'"),
    (lambda m: m["files"].update({"../../escape.c": "0" * 64}),
     "entry '../../escape.c' is not a plain file name with a sha256"),
    (lambda m: m["files"].update({"hybridwalk_coman.c": 5}),
     "entry 'hybridwalk_coman.c' is not a plain file name with a sha256"),
])
def test_a_malformed_manifest_is_refused(coman, copy, tamper, message):
    manifest = _manifest(copy)
    tamper(manifest)
    _rewrite_manifest(copy, manifest)
    assert _refused(coman, copy) == f"{copy / 'manifest.json'}: {message}; {RERUN}"


def test_a_manifest_of_another_model_version_is_refused(coman, copy):
    manifest = _manifest(copy)
    manifest["model_digest"] = "f" * 64
    _rewrite_manifest(copy, manifest)
    assert _refused(coman, copy).startswith(f"{copy / 'manifest.json'}: generated for another version of model "
                                            "'coman' (digest ffffffffffff")
    (copy / "manifest.json").write_text("[1, 2")
    assert _refused(coman, copy).startswith(f"{copy / 'manifest.json'}: unreadable (")
    (copy / "manifest.json").write_text("[]")
    assert _refused(coman, copy) == f"{copy / 'manifest.json'}: not a hybridwalk manifest; {RERUN}"


@pytest.mark.parametrize("command", ["simulate", "certify"])
def test_the_cli_refuses_tampered_files_in_one_line(command, copy, tmp_path, monkeypatch, capsys):
    """simulate, and certify's walk (the switched certificate is read against it): exit 1, one
    line naming the file, no traceback, and nothing written (the --out folder is not created)."""
    monkeypatch.chdir(tmp_path)
    shutil.copy(copy / "ds_tau_g.casadi", copy / "rss_tau_g.casadi")
    before = tree(tmp_path)
    extra = ["--switched"] if command == "certify" else ["--duration", "2"]
    code = main([command, "--out", str(tmp_path / "out"), "--derivations", str(copy.parent), *extra])
    captured = capsys.readouterr()
    assert code == 1 and captured.out == ""
    assert captured.err.splitlines() == [
        f"hybridwalk: error: {copy / 'rss_tau_g.casadi'}: sha256 differs from manifest.json (changed, truncated or "
        f"swapped since `hybridwalk derive` wrote it); {RERUN}"]
    assert tree(tmp_path) == before
