"""The worked example and the public API: examples/walkthrough.py runs and says what its files say,
every name of ``hybridwalk.__all__`` resolves (lazily), the README's example uses only those names,
and every "docs/design.md §n" the code cites exists."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import hybridwalk as hw
from hybridwalk.verdicts import VERDICTS

ROOT = Path(__file__).resolve().parent.parent


def _env() -> dict[str, str]:
    """This checkout first on the path, whatever is installed."""
    return dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])))


@pytest.mark.parametrize("name", hw.__all__)
def test_every_public_name_resolves(name):
    assert getattr(hw, name) is not None
    assert name in dir(hw)


@pytest.mark.slow
def test_import_loads_no_heavy_backend():
    code = "import sys, hybridwalk; print(sorted({'sympy', 'casadi', 'cvxpy', 'scipy'} & set(sys.modules)))"
    run = subprocess.run([sys.executable, "-c", code], env=_env(), capture_output=True, text=True, check=True)
    assert run.stdout.strip() == "[]"


def test_readme_example_uses_public_names():
    readme = (ROOT / "README.md").read_text()
    block = re.search(r"```python\n(.*?)```", readme, re.S).group(1)
    used = set(re.findall(r"\bhw\.(\w+)", block))
    assert used and used <= set(hw.__all__), used - set(hw.__all__)


@pytest.mark.slow
def test_readme_example_runs_as_written(tmp_path):
    """The README's Python block, verbatim: Theorem 1's conditions on COMAN's RSS hold, and the
    report renders from the per-mode certificate."""
    block = re.search(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), re.S).group(1)
    run = subprocess.run([sys.executable, "-c", block + "\nprint(sorted(files))\n"], env=_env(), cwd=tmp_path,
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    lines = run.stdout.strip().splitlines()
    assert lines[0] == "True True" and "'report.md'" in lines[-1] and not any(tmp_path.iterdir())


def test_design_sections_cited_by_the_code_exist():
    design = (ROOT / "docs" / "design.md").read_text()
    headings = set(re.findall(r"^#{2,3} (\d+(?:\.\d+)?)\.? ", design, re.M))
    cited = set()
    for path in (ROOT / "hybridwalk").rglob("*"):
        if path.suffix in (".py", ".json", ".toml", ".c", ".h"):
            for ref in re.findall(r"docs/design\.md §([\d.§\-, ]+)", path.read_text()):
                cited |= set(re.findall(r"\d+(?:\.\d+)?", ref))
    assert cited and cited <= headings, sorted(cited - headings)
    assert not re.search(r"\bDESIGN §", "".join(p.read_text() for p in (ROOT / "hybridwalk").rglob("*.py")))


@pytest.mark.slow
def test_walkthrough(tmp_path):
    run = subprocess.run([sys.executable, str(ROOT / "examples" / "walkthrough.py"), "out"], cwd=tmp_path,
                         env=_env(), capture_output=True, text=True, timeout=1800)
    assert run.returncode == 0, run.stderr[-3000:]
    out = tmp_path / "out"
    assert sorted(p.name for p in out.iterdir()) == [
        "alpha_bounds.png", "certificate.json", "margins.png", "regulation.png", "report.html", "report.md",
        "switched.png"]
    cert = json.loads((out / "certificate.json").read_text())
    jsonschema = pytest.importorskip("jsonschema")
    jsonschema.validate(cert, json.loads((ROOT / "hybridwalk" / "schemas" / "certificate.schema.json").read_text()))

    # What it prints is what the file holds, in the one vocabulary.
    printed = dict(line.rsplit(": ", 1) for line in run.stdout.splitlines()
                   if line.startswith(("per-mode ", "switched ")))
    assert set(printed.values()) <= set(VERDICTS), printed
    sw = cert["switched"]
    expected = {f"per-mode {m} {box}": r["theorem"]["verdict"]
                for m, rec in cert["modes"].items() for box, r in rec["boxes"].items()}
    expected["switched common (linearisations)"] = sw["common"]["linearisation"]["verdict"]
    expected |= {f"switched {m} alone (gravity LDI, joint box)": r["verdict"]
                 for m, r in sw["mode_wise"]["gravity_ldi"].items()}
    expected |= {f"switched dwell time {k}": sw["dwell_time"][k]["verdict"] for k in ("uniform", "at_gait")}
    assert printed == expected

    # The verdicts themselves, for the shipped COMAN gains: Theorems 1 and 2 hold in every mode on
    # both boxes; no common quadratic Lyapunov function exists for the linearisations (refuted by the dual); each mode
    # alone is quadratically stable over the joint box; dwell times are certified, at the gait too.
    assert set(expected) == {f"per-mode {m} {b}" for m in ("rss", "lss", "ds") for b in ("torus", "limits")} | {
        "switched common (linearisations)", "switched dwell time uniform", "switched dwell time at_gait"} | {
        f"switched {m} alone (gravity LDI, joint box)" for m in ("rss", "lss", "ds")}
    assert {k: v for k, v in expected.items() if v != "certified"} == {"switched common (linearisations)": "refuted"}
    assert cert["modes"]["rss"]["boxes"]["torus"]["alpha"]["upper"] < cert["modes"]["rss"]["margins"]["lambda_min_T"]["value"]

    report = (out / "report.md").read_text()
    assert report.startswith("# Certificate report: coman\n")
    assert "\n## Switched system: DS, LSS and RSS together\n" in report
    assert "\n## The switched closed loop: a simulated walk\n" not in report   # the example simulates none
