"""The content-addressed cache of SDP answers (hybridwalk.switched.cache): harmless by construction."""

from __future__ import annotations

import base64
import json
import subprocess
import sys

import cvxpy as cp
import numpy as np
from conftest import ROOT, UNSTABLE_PAIR
from hybridwalk.switched import cache as C
from hybridwalk.switched.dwell import dwell_time
from hybridwalk.switched.sdp import solve


def _problem(shift: float = 1.0):
    X = cp.Variable((2, 2), symmetric=True)
    return X, cp.Problem(cp.Minimize(cp.trace(X)), [X >> shift * np.eye(2)])


def test_the_key_is_the_problems_tree_and_a_hit_sets_the_variables():
    keys = [C.problem_key(_problem(s)[1], "CLARABEL", {}) for s in (1.0, 1.0, 2.0)]
    assert keys[0] == keys[1] != keys[2]
    assert C.problem_key(_problem()[1], "CLARABEL", {"max_threads": 2}) != keys[0]
    X = cp.Variable((2, 2), symmetric=True)                       # the same numbers, another tree
    assert C.problem_key(cp.Problem(cp.Minimize(cp.trace(X)), [X - np.eye(2) >> 0]), "CLARABEL", {}) != keys[0]
    X = cp.Variable((2, 2))                                       # the same tree, X not symmetric
    assert C.problem_key(cp.Problem(cp.Minimize(cp.trace(X)), [X >> np.eye(2)]), "CLARABEL", {}) != keys[0]
    cache = C.SolveCache()
    with C.using(cache):
        X, p = _problem()
        assert solve(p, "CLARABEL") == "solved"
        fresh = X.value.copy()
        X, p = _problem()
        assert solve(p, "CLARABEL") == "solved" and np.array_equal(X.value, fresh)
        Y = cp.Variable()
        assert solve(cp.Problem(cp.Minimize(Y), [Y >= 1, Y <= 0]), "CLARABEL") == "infeasible"
    assert (cache.hits, cache.misses) == (1, 2)


def _dwell(folder):
    cache = C.SolveCache(folder)
    with C.using(cache):
        r = dwell_time(UNSTABLE_PAIR, mode_dependent=False, exact=True)
    for name, data in cache.files().items():
        (folder / name).write_bytes(data)
    return r, cache


def test_an_unchanged_rerun_re_verifies_and_solves_nothing(tmp_path):
    fresh, first = _dwell(tmp_path)
    again, second = _dwell(tmp_path)
    assert first.misses > 0 and first.hits == 0
    assert second.misses == 0 and second.hits == first.misses and second.rejected == 0
    assert again.verdict == fresh.verdict == "certified" and again.dwell == fresh.dwell and again.exact is True
    assert all(np.array_equal(again.P[m], fresh.P[m]) for m in fresh.P)


def test_a_tampered_cached_answer_is_rejected_and_solved_anew(tmp_path):
    fresh, first = _dwell(tmp_path)
    for path in sorted(tmp_path.glob("*.json")):   # every answer's values negated: P < 0, not a certificate
        entry = json.loads(path.read_bytes())
        for v in entry["values"]:
            if v is not None:
                a = -np.frombuffer(base64.b64decode(v["f8"]), "<f8")
                v["f8"] = base64.b64encode(a.astype("<f8").tobytes()).decode()
        path.write_text(json.dumps(entry))
    again, second = _dwell(tmp_path)
    assert second.rejected > 0 and second.misses >= second.rejected
    assert again.verdict == "certified" and again.dwell == fresh.dwell
    assert all(np.array_equal(again.P[m], fresh.P[m]) for m in fresh.P)


def test_malformed_entries_are_misses(tmp_path):
    fresh, first = _dwell(tmp_path)
    paths = sorted(tmp_path.glob("*.json"))
    paths[0].write_bytes(b"\x00not json")
    entry = json.loads(paths[1].read_bytes())
    entry["values"] = entry["values"][:-1]                      # one variable short
    paths[1].write_text(json.dumps(entry))
    entry = json.loads(paths[2].read_bytes())
    entry["status"] = "__import__('os').system('true')"          # not a status: a miss, never evaluated
    paths[2].write_text(json.dumps(entry))
    again, second = _dwell(tmp_path)
    assert second.misses >= 3 and again.dwell == fresh.dwell


def test_cache_needs_switched():
    r = subprocess.run([sys.executable, "-m", "hybridwalk.cli", "certify", "--model", "coman", "--cache", "x"],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 2 and r.stderr.strip().splitlines() == [
        "hybridwalk: error: --cache needs --switched (it holds the switched searches' SDP answers)"]


def test_keys_do_not_depend_on_the_process(tmp_path):
    """The committed cache serves a fresh process: the robust dwell SDP's key (the largest tree:
    bmat, index, hstack, Parameters) is the same in two interpreters."""
    code = ("import cvxpy as cp, numpy as np\n"
            "from hybridwalk.switched import cache as C\n"
            "X = cp.Variable((3, 3), symmetric=True); lam = cp.Variable(2, nonneg=True); t = cp.Parameter(value=0.5)\n"
            "A = np.arange(9.0).reshape(3, 3); B = np.ones((3, 2))\n"
            "blk = cp.bmat([[A.T @ X + X @ A + t * X, X @ B], [B.T @ X, -cp.diag(lam)]])\n"
            "p = cp.Problem(cp.Maximize(cp.sum(lam[0:1])), [(blk + blk.T) / 2 << 0, X >> np.eye(3)])\n"
            "print(C.problem_key(p, 'CLARABEL', {'max_threads': 1}))\n")
    keys = {subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True).stdout
            for _ in range(2)}
    assert len(keys) == 1 and len(keys.pop().strip()) == 64


def test_hits_only_refuses_to_solve_a_miss_and_returns_a_hit():
    import pytest

    cache = C.SolveCache()
    with C.using(cache):
        X, p = _problem()
        with C.hits_only(), pytest.raises(C.CacheMiss):
            solve(p, "CLARABEL")
        assert X.value is None and not C.solving_refused()
        assert solve(_problem()[1], "CLARABEL") == "solved"      # solved and kept
        X, p = _problem()
        with C.hits_only():
            assert solve(p, "CLARABEL") == "solved" and X.value is not None
