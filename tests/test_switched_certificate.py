"""The switched section as typed results and as certificate.json holds it: verdicts in the one
vocabulary (float-only checks are "numerical", never "certified"; an exact dual refutes the
common function), no prose in the record, the switching graph and what it leaves out, the
comparison with the walk read from the typed results, and the committed COMAN matrices
reproduced."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
import numpy as np
import pytest

from conftest import A1, A2
from hybridwalk.switched.dual import common_infeasibility
from hybridwalk.switched.lyapunov import LmiResult, common_lyapunov
from hybridwalk.switched.systems import SwitchedSystem
from hybridwalk.switched.records import lmi_record, lmi_verdict
from hybridwalk.switched.results import CommonLyapunov, RobustBox, RobustDwell, gait_comparison
from hybridwalk.verdicts import VERDICTS

ROOT = Path(__file__).resolve().parents[1]
SCHEMA = json.loads((ROOT / "hybridwalk" / "schemas" / "certificate.schema.json").read_text())
COMMITTED = json.loads((ROOT / "certificates" / "coman" / "certificate.json").read_text())
PAIR = SwitchedSystem({"a": (A1,), "b": (A2,)}, {("a", "b"): np.eye(2), ("b", "a"): np.eye(2)})


def _verdicts(rec, path="switched"):
    """Every (path, verdict) of a record, recursively."""
    if isinstance(rec, dict):
        for k, v in rec.items():
            if k in ("verdict", "at_gait_verdict"):
                yield f"{path}.{k}", v
            else:
                yield from _verdicts(v, f"{path}.{k}")
    elif isinstance(rec, list):
        for i, v in enumerate(rec):
            yield from _verdicts(v, f"{path}[{i}]")


def _result(verdict: str, exact, dwell=None) -> LmiResult:
    return LmiResult("dwell_time", verdict, "CLARABEL", "solved", {"a": np.eye(2)}, None, dwell,
                         {"block": -1.0}, exact, "float check passed")


def test_lmi_verdicts_map_onto_the_vocabulary():
    assert lmi_verdict(_result("certified", True)) == "certified"
    assert lmi_verdict(_result("certified", None)) == "numerical"          # --no-exact: float check only
    assert lmi_verdict(_result("not_found", None)) == "not_found"
    assert lmi_record(_result("certified", None))["verdict"] == "numerical"
    with pytest.raises(ValueError, match="not a verdict"):
        lmi_verdict(_result("not certified", None))


def test_an_exact_dual_refutes_the_common_function_a_float_one_does_not():
    lin = common_lyapunov(PAIR)
    assert lin.verdict == "not_found" and lin.solver_status == "infeasible"
    exact = CommonLyapunov(lin, common_infeasibility(PAIR, exact=True), None)
    assert exact.verdict == "refuted" and exact.gravity_verdict == "refuted"
    rec = exact.to_record()
    assert rec["linearisation"]["verdict"] == "refuted" and rec["linearisation_dual"]["verdict"] == "certified"
    assert rec["gravity_ldi"] == {"verdict": "refuted", "implied_by": "linearisation", "solver": lin.solver,
                                  "solver_status": "infeasible"}
    floating = CommonLyapunov(lin, common_infeasibility(PAIR, exact=False), None).to_record()
    assert floating["linearisation"]["verdict"] == "not_found"
    assert floating["linearisation_dual"]["verdict"] == "numerical"
    assert floating["gravity_ldi"]["verdict"] == "not_found"


def test_robust_dwell_verdict_is_the_strongest_box():
    stays = {"a": 1.0, "b": 0.2}
    assert RobustDwell(0, {}).verdict == "not_run" and RobustDwell(0, {}).to_record() == {
        "segments": 0, "verdict": "not_run", "holds_over": []}
    failed = LmiResult("robust_dwell", "not_found", "CLARABEL", "infeasible", {}, None, None, {}, None, "x")
    ds = _result("certified", True, {"a": 1.0, "b": 0.3})
    boxes = {"walk_envelope": RobustBox("walk_envelope", _result("certified", None, stays)),
             "joint_box": RobustBox("joint_box", failed, ds, "b", {"a": 1.0})}
    rb = RobustDwell(4, boxes)
    assert rb.verdict == "numerical" and rb.holds_over == ("walk_envelope",)
    rec = rb.to_record()
    assert list(rec) == ["segments", "walk_envelope", "joint_box", "verdict", "holds_over"]
    assert rec["joint_box"]["ds_dwell"]["mode"] == "b" and rec["joint_box"]["ds_dwell"]["verdict"] == "certified"
    # the comparison with the walk is read from these typed results
    g = gait_comparison(_result("certified", True, {"a": 0.1, "b": 0.1}), {"b": ds}, _result("certified", True, stays),
                        rb, stays)
    rows = {(r.question, r.box): r for r in g.rows}
    assert rows[("uniform_dwell", None)].covers and rows[("uniform_dwell", None)].against_s == {"b": 0.2}
    assert not rows[("ds_dwell", None)].covers and rows[("ds_dwell", None)].certified_s == 0.3
    assert rows[("robust_at_gait", "walk_envelope")].covers and rows[("robust_at_gait", "walk_envelope")].verdict == "numerical"
    assert not rows[("robust_at_gait", "joint_box")].covers
    assert rows[("robust_ds_dwell", "joint_box")].certified_s == 0.3 and not rows[("robust_ds_dwell", "joint_box")].covers
    assert g.covered and g.verdict == "certified"


# ------------------------------------------------------------------------------------- COMAN


@pytest.mark.slow
def test_coman_section_is_schema_valid_and_has_no_prose(coman_switched):
    result, rec = coman_switched
    from hybridwalk.report.certdata import CERTIFICATE_FORMAT_VERSION

    model = dict(COMMITTED["model"], data=result.model.to_dict())  # the committed file may be of format 1
    cert = dict(COMMITTED, format_version=CERTIFICATE_FORMAT_VERSION, model=model, switched=rec)
    jsonschema.validate(cert, SCHEMA)
    assert json.loads(json.dumps(rec, allow_nan=False)) == rec
    text = json.dumps(rec)
    for key in ('"statement"', '"claims"', '"description"', '"what"', '"against"'):
        assert key not in text
    assert "mirror image of" not in text and "implied:" not in text and "not requested" not in text


def test_float_only_verdicts_are_numerical_never_certified(coman_switched):
    """exact=False (--no-exact): every result that passed its float check says "numerical"; the
    only "certified" ones are the per-mode tracking bounds from the peak-to-peak gains, whose
    enclosure is rigorous (arb) whatever the option."""
    result, rec = coman_switched
    found = dict(_verdicts(rec))
    assert found and set(found.values()) <= set(VERDICTS)
    certified = {p for p, v in found.items() if v == "certified"}
    assert certified == {"switched.tracking.verdict"} | {f"switched.tracking.per_mode.{m}.verdict" for m in
                                                         ("rss", "lss", "ds")}
    for t in rec["tracking"]["per_mode"].values():
        assert set(t["bound_source"]) == {"l1"} and t["l1"]["verified"] and t["ellipsoid"]["exact"] is None
    assert rec["dwell_time"]["uniform"]["verdict"] == "numerical" and rec["dwell_time"]["uniform"]["exact"] is None
    assert rec["common"]["linearisation_dual"]["verdict"] == "numerical"
    assert rec["common"]["linearisation"]["verdict"] == "not_found"     # a float-only dual refutes nothing
    assert rec["common"]["gravity_ldi"]["verdict"] == "not_found"
    assert {m: r["verdict"] for m, r in rec["mode_wise"]["gravity_ldi"].items()} == dict.fromkeys(
        ("rss", "lss", "ds"), "numerical")
    assert rec["mode_wise"]["gravity_ldi"]["lss"]["mirror_of"] == "rss"
    assert rec["gait_comparison"]["verdict"] == "numerical" and rec["gait_comparison"]["covered"] is True
    assert rec["robust_dwell"] == {"segments": 0, "verdict": "not_run", "holds_over": []}
    assert rec["tracking"]["switched"]["verdict"] == "numerical"
    assert result.comparison.covered and result.common.verdict == "not_found"


def test_switching_graph_is_the_fsm_without_the_direct_rows(coman_switched):
    _, rec = coman_switched
    g = rec["switching_graph"]
    assert g["transitions"] == list(rec["resets"]) == ["ds->rss", "ds->lss", "rss->ds", "lss->ds"]
    assert g["excluded_fsm_transitions"] == ["rss->lss", "lss->rss"]
    assert {k: r["kind"] for k, r in rec["resets"].items()} == {
        "ds->rss": "exact_embedding", "ds->lss": "exact_embedding", "rss->ds": "leg_average", "lss->ds": "leg_average"}
    assert set(rec["tracking"]["jumps"]) == set(g["transitions"])


def test_comparison_rows_come_from_the_typed_results(coman_switched):
    result, rec = coman_switched
    rows = rec["gait_comparison"]["rows"]
    assert [r["question"] for r in rows] == ["uniform_dwell", "ds_dwell", "at_gait"]
    assert rows[0]["certified_s"] == max(result.uniform.dwell.values()) == max(rec["dwell_time"]["uniform"]["dwell"].values())
    assert rows[0]["against_s"] == {"ds": 0.25} and rows[0]["covers"] == (rows[0]["certified_s"] <= 0.25)
    assert rows[1]["certified_s"] == result.ds_given["ds"].dwell["ds"]
    assert rows[2]["against_s"] == rec["gait"]["shortest_stay"] == {"rss": 1.0, "lss": 1.0, "ds": 0.25}


def test_retune_record(coman_switched):
    result, rec = coman_switched
    rt = rec["retune"]
    assert list(rt) == ["source", "gains", "gait", "modes", "resets", "mode_wise", "robust_dwell"]
    assert rt["resets"] == rec["resets"] and rt["modes"]["ds"]["ldi"]["box"] == rec["modes"]["ds"]["ldi"]["box"]
    assert rt["mode_wise"]["ds"]["P"] and rt["modes"]["ds"]["A"] != rec["modes"]["ds"]["A"]
    assert rt["mode_wise"]["ds"]["verdict"] == "numerical" and rt["mode_wise"]["ds"]["decay_rate"] > 0
    assert rt["mode_wise"]["ds"]["decay_rate"] == result.retune.mode_wise["ds"].result.decay_rate
    assert rt["gait"] == {"planned": {"rss": 1.0, "lss": 1.0, "ds": 0.25}, "simulated": None,
                          "shortest_stay": {"rss": 1.0, "lss": 1.0, "ds": 0.25}, "source": "planned"}


def test_coman_matrices_are_the_committed_ones(coman_switched):
    """What does not depend on a solver or the walk (the linearisations, embeddings, resets, the
    joint-box LDIs, the symmetry) equals the committed certificate's."""
    _, rec = coman_switched
    old = COMMITTED["switched"]
    assert rec["physical_state"] == old["physical_state"]
    assert {k: r["G"] for k, r in rec["resets"].items()} == {k: r["G"] for k, r in old["resets"].items()}
    assert rec["symmetry"] == old["symmetry"]
    for m, new in rec["modes"].items():
        assert new["coordinates"] == old["modes"][m]["coordinates"] and new["embedding"] == old["modes"][m]["embedding"]
        for key in ("q_d", "x_eq", "A", "M", "K", "R", "rate_input"):
            np.testing.assert_allclose(new[key], old["modes"][m][key], rtol=1e-9, atol=1e-9, err_msg=f"{m} {key}")
        for key in ("box", "w_interval", "A_center", "B", "C"):
            np.testing.assert_allclose(new["ldi"][key], old["modes"][m]["ldi"][key], rtol=1e-9, atol=1e-9,
                                       err_msg=f"{m} ldi {key}")
    assert rec["options"] | {"robust_segments": 4, "exact": True, "dwell_tol": 0.03, "beta_tol": 0.01} == old["options"]


@pytest.mark.slow
def test_robust_checks_in_worker_processes_match_one_process():
    """The independent robust dwell tasks give the same certificates in two worker processes as
    in this one, and the workers' SDP answers come back into the caller's cache."""
    import dataclasses

    from conftest import UNSTABLE_PAIR
    from hybridwalk.switched import cache as C
    from hybridwalk.switched.certificate import _robust
    from hybridwalk.switched.dwell import dwell_time
    from hybridwalk.switched.error_dynamics import SwitchedOptions
    from hybridwalk.switched.systems import SwitchedSystem

    T = dwell_time(UNSTABLE_PAIR, mode_dependent=False).dwell["a"]
    unc = {m: (0.05 * np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]])) for m in ("a", "b")}
    sys_u = SwitchedSystem(UNSTABLE_PAIR.A, UNSTABLE_PAIR.resets, unc)
    tasks = {("certified", "wide"): (sys_u, {"a": 0.5 * T, "b": 0.5 * T}), ("compared", "wide"): (sys_u, {"a": 3 * T, "b": 3 * T})}
    runs = {}
    for workers in (1, 2):
        options = SwitchedOptions(robust_segments=4, robust_tol=0.2, workers=workers)
        cache = C.SolveCache()
        with C.using(cache):
            runs[workers] = (_robust(tasks, ("b",), options, lambda _m: None), cache)
    (one, c1), (two, c2) = runs[1], runs[2]
    assert set(one) == set(two) == set(tasks)
    for t in tasks:
        a, b = one[t], two[t]
        assert a.verdict == b.verdict and (a.ds_dwell is None) == (b.ds_dwell is None)
        for x, y in ((a.at_gait, b.at_gait), (a.ds_dwell, b.ds_dwell)):
            if x is not None:
                assert dataclasses.replace(x, history=()).to_record() == dataclasses.replace(y, history=()).to_record()
    assert one[("certified", "wide")].ds_dwell is not None and one[("compared", "wide")].verdict == "certified"
    assert sorted(c1.used) == sorted(c2.used) and c2.misses == c1.misses > 0


def test_hints_are_read_from_a_record_as_plain_numbers_only():
    from hybridwalk.switched.certificate import hints_from_record

    hints = hints_from_record(COMMITTED["switched"])
    old = COMMITTED["switched"]
    assert hints["dwell_time/uniform"] == max(old["dwell_time"]["uniform"]["dwell"].values())
    assert hints["robust_dwell/joint_box/ds_dwell"] == old["robust_dwell"]["joint_box"]["ds_dwell"]["dwell"]["ds"]
    assert hints["retune/robust_dwell/joint_box/ds_dwell"] == \
        old["retune"]["robust_dwell"]["joint_box"]["ds_dwell"]["dwell"]["ds"]
    assert hints_from_record({}) == {}
    broken = {"dwell_time": {"uniform": {"dwell": {"a": "x", "b": float("nan")}}, "ds_given_single_support": [1]},
              "common": {"linearisation": {"decay_rate": True}, "gravity_ldi": 7},
              "robust_dwell": {"joint_box": {"ds_dwell": {"mode": 3}}}, "retune": "no"}
    assert hints_from_record(broken) == {}


@pytest.mark.slow
def test_a_run_hinted_by_its_own_answers_writes_the_same_record(coman, coman_derivations, coman_functions,
                                                                 coman_switched):
    """certify_switched started from the answers of its own record (as `certify` does from the
    certificate.json it replaces) gives the same record: the searches end at the same edges and
    record the same deciding trials."""
    from hybridwalk.model.gains import load_gains
    from hybridwalk.per_mode.regulation import closed_loop
    from hybridwalk.switched.certificate import certify_switched, hints_from_record
    from hybridwalk.switched.error_dynamics import SwitchedOptions
    from hybridwalk.walk.gait import GaitTiming, planned_gait

    _, rec = coman_switched
    hints = hints_from_record(rec)
    assert "dwell_time/uniform" in hints
    loops = {m: closed_loop(coman_derivations[m].mode, coman_functions[m]) for m in coman.mode_names}
    other = load_gains(ROOT / "certificates" / "coman" / "gains-switched.toml", coman)
    compare = (other, GaitTiming(planned_gait(coman), None, "planned"), "gains-switched.toml")
    lines: list[str] = []
    hinted = certify_switched(coman, coman_derivations, loops, load_gains(None, coman),
                              SwitchedOptions(exact=False, dwell_tol=0.2, beta_tol=0.2), lines.append,
                              compare=compare, hints=hints)
    assert hinted.to_record() == rec
    assert sum("uniform dwell time " in line and " s" in line for line in lines) <= 2


@pytest.mark.slow
def test_robust_checks_of_an_unchanged_rerun_are_re_verified_in_this_process(tmp_path):
    """With every answer cached, the robust tasks are re-verified here (no worker process, nothing
    solved) to the same records; a task with an answer missing alone goes to the workers."""
    import dataclasses

    from conftest import UNSTABLE_PAIR
    from hybridwalk.switched import cache as C
    from hybridwalk.switched.certificate import _robust
    from hybridwalk.switched.dwell import dwell_time
    from hybridwalk.switched.error_dynamics import SwitchedOptions
    from hybridwalk.switched.systems import SwitchedSystem

    T = dwell_time(UNSTABLE_PAIR, mode_dependent=False).dwell["a"]
    unc = {m: (0.05 * np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]])) for m in ("a", "b")}
    sys_u = SwitchedSystem(UNSTABLE_PAIR.A, UNSTABLE_PAIR.resets, unc)
    tasks = {("certified", "wide"): (sys_u, {"a": 0.5 * T, "b": 0.5 * T}), ("compared", "wide"): (sys_u, {"a": 3 * T, "b": 3 * T})}
    options = SwitchedOptions(robust_segments=4, robust_tol=0.2, workers=2)

    def run(folder):
        said: list[str] = []
        cache = C.SolveCache(folder)
        with C.using(cache):
            out = _robust(tasks, ("b",), options, said.append)
        return out, cache, said

    cold, c0, said0 = run(None)
    assert any("to solve" in s and "in 2 processes" in s for s in said0)
    for name, data in c0.files().items():
        (tmp_path / name).write_bytes(data)
    warm, c1, said1 = run(tmp_path)
    assert not any("to solve" in s for s in said1)
    assert (c1.misses, c1.rejected) == (0, 0) and c1.hits >= len(c0.used) and sorted(c1.used) == sorted(c0.used)

    def records(out):
        return {t: [None if x is None else dataclasses.replace(x, history=()).to_record()
                    for x in (out[t].at_gait, out[t].ds_dwell)] for t in tasks}

    assert list(warm) == list(tasks) and records(warm) == records(cold)
    used = {}
    for t in tasks:                                   # the answers each task uses
        with C.using(C.SolveCache(tmp_path)) as probe:
            _robust({t: tasks[t]}, ("b",), options, lambda _m: None)
        used[t] = set(probe.used)
    only_compared = used[("compared", "wide")] - used[("certified", "wide")]
    assert only_compared
    for key in only_compared:
        (tmp_path / f"{key}.json").unlink()
    partial, c2, said2 = run(tmp_path)
    assert [s for s in said2 if "to solve" in s] == ["switched: robust dwell checks to solve: compared gains over the wide"]
    assert records(partial) == records(cold) and c2.misses > 0 and list(partial) == list(tasks)


@pytest.mark.slow
def test_robust_checks_run_in_the_workers_while_the_caller_computes():
    """The robust jobs are submitted when the run starts, as many as there are workers, a joint
    box's DS dwell search first, beside its check at the stays (the caller computes the rest of
    the certificate meanwhile, its SDPs in the same cache); a job left when the caller asks for
    the results runs in the caller while the workers are busy; the results are those of the tasks
    run whole in one process; a run closed before its result stops its workers."""
    import dataclasses

    from conftest import UNSTABLE_PAIR
    from hybridwalk.switched import cache as C
    from hybridwalk.switched.certificate import _robust, _RobustRun
    from hybridwalk.switched.dwell import dwell_time
    from hybridwalk.switched.error_dynamics import SwitchedOptions
    from hybridwalk.switched.systems import SwitchedSystem

    T = dwell_time(UNSTABLE_PAIR, mode_dependent=False).dwell["a"]
    unc = {m: (0.05 * np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]])) for m in ("a", "b")}
    sys_u = SwitchedSystem(UNSTABLE_PAIR.A, UNSTABLE_PAIR.resets, unc)
    narrow = SwitchedSystem(UNSTABLE_PAIR.A, UNSTABLE_PAIR.resets, {m: (0.5 * b, c) for m, (b, c) in unc.items()})
    tasks = {("certified", "joint_box"): (sys_u, {"a": 0.5 * T, "b": 0.5 * T}),
             ("compared", "joint_box"): (sys_u, {"a": 3 * T, "b": 3 * T}),
             ("certified", "walk_envelope"): (narrow, {"a": 0.5 * T, "b": 0.5 * T})}
    options = SwitchedOptions(robust_segments=4, robust_tol=0.2, workers=2)
    alone_cache = C.SolveCache()
    with C.using(alone_cache):
        alone = _robust(tasks, ("b",), dataclasses.replace(options, workers=1), lambda _m: None)
    cache = C.SolveCache()
    with C.using(cache):
        run = _RobustRun(tasks, ("b",), options, lambda _m: None)
        # under way: the joint boxes' DS dwell searches (beside their checks at the stays, still to run)
        assert set(run.futures) == {(("certified", "joint_box"), "ds_dwell"), (("compared", "joint_box"), "ds_dwell")}
        assert run.pending == [(("certified", "walk_envelope"), "whole"), (("certified", "joint_box"), "at_gait"),
                               (("compared", "joint_box"), "at_gait")]
        meanwhile = dwell_time(UNSTABLE_PAIR, mode_dependent=False)          # the caller's own SDPs
        both = run.result()
    assert run.pool is None and meanwhile.certified and not run.pending
    assert set(both) == set(tasks)
    for t in tasks:
        assert both[t].to_record() == alone[t].to_record()
    assert set(alone_cache.used) < set(cache.used)                           # the workers' answers merged back
    with C.using(C.SolveCache()):
        stopped = _RobustRun(tasks, ("b",), options, lambda _m: None)
        stopped.close()
    assert stopped.pool is None
