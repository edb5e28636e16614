"""report.md, report.html and the figures from the records: the funnel's record may be given as a
function, called once the sections before it are rendered (the report re-checks the funnel
meanwhile, issue 12), with the same files as the record itself."""

from __future__ import annotations

import json
from pathlib import Path

from hybridwalk.report.render import render_report

ROOT = Path(__file__).resolve().parents[1]
FOLDER = ROOT / "certificates" / "coman"


def test_the_funnel_given_as_a_function_is_called_after_the_sections_before_it_with_the_same_files(monkeypatch):
    import hybridwalk.report.render as R

    cert = json.loads((FOLDER / "certificate.json").read_text())
    tube = json.loads((FOLDER / "tube.json").read_text())
    direct = render_report(cert, tube=tube)
    rendered: list[str] = []
    figure_switched = R.figure_switched
    monkeypatch.setattr(R, "figure_switched", lambda c: rendered.append("switched") or figure_switched(c))

    def later() -> dict:
        rendered.append("tube asked")
        return tube

    assert render_report(cert, tube=later) == direct
    assert rendered == ["switched", "tube asked"]
    assert render_report(cert, tube=lambda: None) == render_report(cert)
    assert "funnel.png" in direct and "funnel.png" not in render_report(cert, tube=lambda: None)


def test_the_funnels_for_each_gain_set_follow_the_funnel_given_directly_or_as_a_function():
    """(Two renderings: each draws every figure, about 10 s.)"""
    cert = json.loads((FOLDER / "certificate.json").read_text())
    tube = json.loads((FOLDER / "tube.json").read_text())
    record = json.loads((FOLDER / "tube-gains.json").read_text())
    compared = {"record": record, "recheck": [""] * len(record["compared"]), "not_compared": []}
    direct = render_report(cert, tube=tube, compared=compared)
    assert render_report(cert, tube=tube, compared=lambda: compared) == direct
    md = direct["report.md"].decode()
    assert md.index("## A certified funnel along a stretch") < md.index("### The funnel for each gain set")
    assert "## Funnels along a stretch of the walk" not in md           # the heading when there is no tube.json
