"""hybridwalk/stamps.py: a stamped stage is skipped only while every input and every output is the
one recorded; a tampered or deleted output is regenerated, a changed input re-runs the stage."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from hybridwalk import stamps

STAMPS_SCRIPT = Path(stamps.__file__)


@pytest.fixture
def stage(tmp_path):
    """A deterministic stage: reads in/model.txt, writes out/summary.json (its content upper-cased)
    and appends one line to runs.log each time it actually runs."""
    (tmp_path / "in").mkdir()
    (tmp_path / "in" / "model.txt").write_text("alpha 1\n")
    script = tmp_path / "stage.py"
    script.write_text(
        "import json, pathlib, sys\n"
        "root = pathlib.Path(sys.argv[1])\n"
        "(root / 'out').mkdir(exist_ok=True)\n"
        "text = (root / 'in' / 'model.txt').read_text()\n"
        "(root / 'out' / 'summary.json').write_text(json.dumps({'model': text.upper()}))\n"
        "with (root / 'runs.log').open('a') as f: f.write('run\\n')\n"
        "sys.exit(int(sys.argv[2]) if len(sys.argv) > 2 else 0)\n")

    def run(*extra: str, status: tuple[int, ...] = ()) -> int:
        return stamps.run_stamped(tmp_path / ".stamps" / "stage.json", [sys.executable, str(script), str(tmp_path), *extra],
                                  [tmp_path / "in"], [tmp_path / "out"], record_status=status)

    def runs() -> int:
        return len((tmp_path / "runs.log").read_text().splitlines())

    return tmp_path, run, runs


def test_unchanged_stage_is_skipped_and_its_outputs_kept(stage):
    root, run, runs = stage
    assert run() == 0 and runs() == 1
    assert run() == 0 and runs() == 1                       # skipped: nothing changed
    assert json.loads((root / "out" / "summary.json").read_text()) == {"model": "ALPHA 1\n"}


def test_tampered_output_is_regenerated(stage):
    root, run, runs = stage
    run()
    summary = root / "out" / "summary.json"
    summary.write_text(json.dumps({"model": "FORGED"}))       # an output edited by hand
    assert run() == 0 and runs() == 2
    assert json.loads(summary.read_text()) == {"model": "ALPHA 1\n"}
    (root / "out" / "planted.png").write_text("x")          # a file planted among the outputs
    run()
    assert runs() == 3
    summary.unlink()                                         # a deleted output
    run()
    assert runs() == 4 and summary.is_file()
    run()
    assert runs() == 4                                       # and then skipped again


def test_changed_input_reruns_the_stage(stage):
    root, run, runs = stage
    run()
    (root / "in" / "model.txt").write_text("alpha 2\n")
    run()
    assert runs() == 2
    assert json.loads((root / "out" / "summary.json").read_text()) == {"model": "ALPHA 2\n"}
    (root / "in" / "new-gains.toml").write_text("")          # a new file in an input folder
    run()
    assert runs() == 3


def test_changed_command_reruns_the_stage(stage):
    root, run, runs = stage
    run()
    run("0")                                                 # another command line
    assert runs() == 2


def test_failed_run_leaves_no_stamp_and_a_recorded_status_is_replayed(stage):
    root, run, runs = stage
    assert run("3") == 3
    assert not (root / ".stamps" / "stage.json").exists()
    assert run("3") == 3 and runs() == 2                     # not recorded: runs again
    assert run("1", status=(1,)) == 1 and runs() == 3
    assert run("1", status=(1,)) == 1 and runs() == 3        # recorded: skipped, exit status 1 replayed


def test_changed_package_source_changes_the_input_digest(tmp_path, monkeypatch):
    """Every stage's inputs hold the package's source: a copy with one module edited has another digest,
    an identical copy elsewhere the same one."""
    import shutil

    copy = tmp_path / "hybridwalk"
    shutil.copytree(stamps.PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy2(stamps.PACKAGE.parent / "pyproject.toml", tmp_path / "pyproject.toml")
    before = stamps.input_digest(["hybridwalk", "derive"], [])
    monkeypatch.setattr(stamps, "PACKAGE", copy)
    assert stamps.input_digest(["hybridwalk", "derive"], []) == before
    (copy / "version.py").write_text((copy / "version.py").read_text() + "\n# edited\n")
    assert stamps.input_digest(["hybridwalk", "derive"], []) != before


def test_script_runs_stdlib_only_and_skips(tmp_path):
    """The Makefile runs the module as a script: a second call with nothing changed says it skipped."""
    out = tmp_path / "out.txt"
    cmd = [sys.executable, str(STAMPS_SCRIPT), "--stamp", str(tmp_path / "s.json"), "--outputs", str(out), "--",
           sys.executable, "-c", f"open({str(out)!r}, 'w').write('x')"]
    first = subprocess.run(cmd, capture_output=True, text=True, check=True)
    second = subprocess.run(cmd, capture_output=True, text=True, check=True)
    assert "skipped" not in first.stdout and "skipped" in second.stdout


def _dry_run(*variables: str) -> list[str]:
    """The commands ``make report-stages`` would run (``make -n``), continuation lines joined."""
    root = STAMPS_SCRIPT.parents[1]
    out = subprocess.run(["make", "-n", "--no-print-directory", "report-stages", "VENV=/nonexistent-venv",
                          "OUT=/tmp/out-x", *variables], cwd=root, capture_output=True, text=True, check=True).stdout
    return [line for line in out.replace("\\\n", " ").splitlines() if line.strip()]


def test_makefile_stamps_every_deterministic_stage_and_never_certify():
    lines = _dry_run()
    certify = [line for line in lines if " certify " in line]
    assert len(certify) == 1 and "stamps.py" not in certify[0]
    stamped = [line for line in lines if "stamps.py" in line]
    for program in (" derive ", " tune ", " robust ", " report "):
        assert sum(program in line for line in stamped) == 1, program
    walks = [line for line in stamped if " simulate " in line]
    assert len(walks) == 5 and len({line.split("--outputs")[1].split()[0] for line in walks}) == 5
    assert sum("--record-status 1" in line for line in walks) == 2      # the two average-reference walks
    report = next(line for line in stamped if " report " in line)
    inputs = report.split("--inputs")[1].split("--outputs")[0].split()
    assert {"derivations/coman", "/tmp/out-x/coman", "/tmp/out-x/walk/coman",
            "/tmp/out-x/walk-rigid-average/coman"} <= set(inputs)            # what the report reads
    assert all("--stamp /tmp/out-x/.stamps/coman-" in line for line in stamped)
    assert not any("stamps.py" in line for line in _dry_run("SKIP=no"))


def test_makefile_compares_the_gain_sets_funnels_in_a_stamped_stage_of_its_own():
    """stage-tube-gains (hybridwalk tube --compare-gains): stamped, its inputs the gain files it
    reads from OUT, its exit status 1 (a set not certified) a result, not with GAINS' --gains."""
    lines = [line for line in _dry_run("GAINS=g.toml") if " tube " in line and "stamps.py" in line]
    (main,) = [line for line in lines if "--compare-gains" not in line]
    (compare,) = [line for line in lines if "--compare-gains" in line]
    inputs = compare.split("--inputs")[1].split("--outputs")[0].split()
    assert {f"/tmp/out-x/coman/{name}" for name in ("gains-switched.toml", "gains-robust.toml", "gains-tube.toml")} <= set(inputs)
    assert "--outputs /tmp/out-x/coman/tube-gains.json --record-status 1" in compare and "--gains" not in compare
    assert "--workers 2" in compare and "tube-gains.json" not in main
    assert not any(" tube " in line for line in _dry_run("TUBE="))
