"""hybridwalk.pipeline: the previous certificate's answers as hints (previous_hints)."""

from __future__ import annotations

import json
from pathlib import Path

from hybridwalk.model import load_model
from hybridwalk.pipeline import previous_hints
from hybridwalk.switched.certificate import hints_from_record

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = ROOT / "certificates" / "coman" / "certificate.json"


def test_hints_come_only_from_a_certificate_of_the_same_model(tmp_path):
    model = load_model("coman")
    cert = json.loads(COMMITTED.read_text())
    assert previous_hints(COMMITTED, model) == hints_from_record(cert["switched"]) != {}
    other = dict(cert, model=dict(cert["model"], digest="0" * 64))
    (tmp_path / "other.json").write_text(json.dumps(other))
    (tmp_path / "junk.json").write_bytes(b"\xff{not json")
    (tmp_path / "list.json").write_text("[1, 2]")
    for name in ("other.json", "junk.json", "list.json", "missing.json"):
        assert previous_hints(tmp_path / name, model) == {}
    assert previous_hints(None, model) == {}


def test_the_per_mode_sections_from_a_second_process_are_the_same_certificate():
    from test_per_mode_worker import FAST, _chain2

    from hybridwalk.per_mode.worker import PerModeProcess
    from hybridwalk.pipeline import build_certificate, certificate_bytes

    model, gains = _chain2()
    with PerModeProcess(model, gains, FAST) as beside:
        there = build_certificate(model, gains, FAST, per_mode=beside)
    assert certificate_bytes(there) == certificate_bytes(build_certificate(model, gains, FAST))
