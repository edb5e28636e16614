"""hybridwalk.per_mode.worker: the per-mode certificate in a second process is the one computed in
this process (record equal, JSON bytes equal), its failures are raised here, and leaving the
context ends the process."""

from __future__ import annotations

import json
from multiprocessing import get_all_start_methods

import numpy as np
import pytest

from hybridwalk.model import load_model
from hybridwalk.bounds.alpha import alpha_bound
from hybridwalk.model.gains import gains_from_dict
from hybridwalk.per_mode.modes import CertifyOptions, certify_modes, walk_box
from hybridwalk.per_mode.regulation import derive_closed_loops
from hybridwalk.per_mode.theorems import uniform_K1_for_lambda
from hybridwalk.per_mode import worker
from hybridwalk.per_mode.worker import PerModeProcess, PerModeProcessError

FAST = CertifyOptions(regulation_runs=3, regulation_duration=4.0)


def _chain2():
    """chain2 with gains computed from it: lambda_min(T) = 1.5 alpha_torus (never typed in)."""
    model = load_model("chain2")
    derivations, _ = derive_closed_loops(model)
    modes = {}
    for mode in model.modes:
        K1 = uniform_K1_for_lambda(mode, 1.5 * alpha_bound(derivations[mode.name], "torus").upper)
        modes[mode.name] = {"K1": [K1] * mode.n_drives, "K2": [1.0] * mode.n_drives, "K3": [0.5] * mode.n_drives}
    return model, gains_from_dict({"format": "hybridwalk-gains", "format_version": 1, "model": model.name,
                                   "modes": modes}, model)


@pytest.mark.parametrize("method", [m for m in ("fork", "spawn") if m in get_all_start_methods()])
def test_the_second_process_gives_the_record_of_this_one(monkeypatch, method):
    monkeypatch.setattr(worker, "START_METHOD", method)
    model, gains = _chain2()
    boxes = {"ss": walk_box(np.array([[-0.2, 0.3], [0.1, 0.9]]), FAST.walk_margin)}
    loops = derive_closed_loops(model)
    here = certify_modes(model, *loops, gains, FAST, walk_boxes=boxes, walk_source="a test box").to_record()
    for closed_loops in (loops, None):                  # handed over, or derived there
        with PerModeProcess(model, gains, FAST, closed_loops) as beside:
            assert not beside.sent
            beside.send_walk_boxes(boxes, "a test box")
            assert beside.sent
            there = beside.record()
        assert there == here
        assert json.dumps(there, allow_nan=False) == json.dumps(here, allow_nan=False)
    assert set(there["modes"]["ss"]["boxes"]) == {"torus", "limits", "walk"}
    with PerModeProcess(model, gains, FAST, loops) as beside:     # no walk boxes sent: none
        assert beside.record() == certify_modes(model, *loops, gains, FAST).to_record()
        with pytest.raises(PerModeProcessError, match="sent already"):
            beside.send_walk_boxes(None)


def test_a_failure_there_is_raised_here_with_its_traceback():
    model, gains = _chain2()
    with PerModeProcess(model, gains, FAST) as beside:
        beside.send_walk_boxes({"ss": np.zeros((5, 2))})    # a box of 5 joints for a 2-joint mode
        with pytest.raises(Exception) as caught:
            beside.record()
    assert not isinstance(caught.value, PerModeProcessError)    # the process's own exception
    assert any("in the per-mode process" in note for note in getattr(caught.value, "__notes__", []))


def test_leaving_the_context_ends_the_process():
    model, gains = _chain2()
    with PerModeProcess(model, gains, FAST) as beside:
        assert beside.running                           # waiting for its walk boxes
    assert not beside.running
