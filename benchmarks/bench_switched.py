"""Wall-clock timings of the switched-system certificates (not a test; ``make bench``).

1. The whole COMAN switched certificate (``hybridwalk.switched.certificate.certify_switched``:
   common function, the three joint-box LDIs, the uniform dwell-time bisection, the DS dwell,
   the certificate at the gait, tracking bound, every check including the exact ones), once with
   Clarabel first (the default, SCS as fallback) and once with SCS alone, in the same run.
   Target: under 30 s with Clarabel.
2. Scaling with the chain length N = 3, 6, 12 (``planar_chain(N)``, one mode). A planar chain has
   no DS/SS structure, so a two-mode switched system is made from it: the same chain with two
   gain sets (a: K1 giving lambda_min(T) = 1.5 ||d tau_g/dq(q_d)|| at the posture, capped at 95 %
   of what the series springs allow; K2 = 1, K3 = 0.5; b: twice that K1, K2 = 3, K3 = 0.8),
   identity resets (the state is continuous and in the same coordinates), linearised at
   q_d = 0.2 rad on every joint. Timed: the common function (with its decay-rate bisection when
   one exists), one dwell-time SDP at T = 1 s, and one mode's gravity-LDI SDP over the joint box
   (2^N vertices by the S-procedure, one LMI). Whether each mode is Hurwitz is printed: the
   upright chain's gravity load grows with N while the springs bound the stiffness.

3. The certificate as ``make report`` runs it (``--robust-dwell 4``: the default walk simulated,
   the robust dwell checks over the walk's envelope and the joint box, the DS dwell bisection);
   minutes, skipped with ``--skip-robust``.

4. The ``certify`` stage of ``make report`` (``hybridwalk certify --switched --robust-dwell 4
   --compare-gains certificates/coman/gains-switched.toml``, a subprocess each) cold, with an empty
   SDP cache and no previous certificate; hinted cold, with an empty cache and the cold run's
   certificate.json under ``--out`` (its answers start the searches,
   :mod:`hybridwalk.switched.bisection`); then warm, with the cache and certificate the cold run
   left (every answer re-verified, nothing solved): total and per-stage seconds from
   ``timings.json``, the SDPs solved and the cache hits (the deterministic measure on a shared
   machine), and whether the three certificates are byte-identical. Then one robust dwell SDP of that run (the joint box at
   the DS dwell it certified) solved by Clarabel with its default thread count and with one thread
   (the setting hybridwalk uses), and its exact re-check by ball LDL^T (hybridwalk) against rational
   LDL^T (the previous kernel, kept in this script as the baseline), same run. Skipped with
   ``--skip-pipeline``.

Run: ``PYTHONPATH=. python benchmarks/bench_switched.py [--skip-scs] [--skip-robust] [--skip-pipeline]
[--sizes 3 6 12]``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from hybridwalk.switched.dwell import dwell_certificate
from hybridwalk.switched.lyapunov import common_lyapunov, mode_lyapunov
from hybridwalk.switched.systems import SwitchedSystem
from hybridwalk.per_mode.regulation import derive_closed_loops
from hybridwalk.bounds.enclosure import ChainHessian
from hybridwalk.model.gains import gains_from_dict, load_gains
from hybridwalk.model import load_model, planar_chain
from hybridwalk.per_mode.theorems import stiffness_matrix, uniform_K1_for_lambda
from hybridwalk.walk.artifacts import open_artifacts
from hybridwalk.switched.error_dynamics import SwitchedOptions, error_dynamics
from hybridwalk.walk.gait import walk_gait
from hybridwalk.switched.certificate import certify_switched
from hybridwalk.model.postures import nominal_postures

ROOT = Path(__file__).resolve().parents[1]


def coman(solvers: tuple[str, ...], robust: int = 0) -> tuple[float, dict]:
    """The COMAN switched certificate with the shipped gains; ``robust`` > 0 adds what
    ``make report`` adds: the simulated default walk (its stays and envelope, timed too) and the
    robust dwell checks with that many segments."""
    model = load_model("coman")
    gains = load_gains(None, model)
    derivations, loops = derive_closed_loops(model)
    t0 = time.perf_counter()
    gait = walk_gait(open_artifacts(model, ROOT / "derivations" / model.name), gains) if robust else None
    out = certify_switched(model, derivations, loops, gains, SwitchedOptions(robust_segments=robust, solvers=solvers),
                           gait=gait).to_record()
    return time.perf_counter() - t0, out


def _summary(out: dict) -> str:
    u = out["dwell_time"]["uniform"]
    T = f"{max(u['dwell'].values()):.4g} s" if u["verdict"] == "certified" else u["verdict"]
    solvers = sorted({h["solver"] for h in u["history"]})
    text = (f"common {out['common']['linearisation']['verdict']}, T* {T} ({len(u['history'])} deciding trials, "
            f"{'/'.join(solvers)}), gait covered: {out['gait_comparison']['covered']}")
    rb = out["robust_dwell"]
    for box in ("walk_envelope", "joint_box"):
        if box in rb:
            d = rb[box].get("ds_dwell")
            text += (f"; robust {box}: {rb[box]['at_gait']['verdict']}"
                     + (f", DS dwell {d['dwell'][d['mode']]:.4g} s ({len(d['history'])} deciding SDPs)" if d and d["dwell"] else ""))
    return text


def chain(n: int, T: float = 1.0) -> dict:
    model = planar_chain(n)
    mode = model.mode("ss")
    derivations, loops = derive_closed_loops(model)
    d = derivations["ss"]
    q_d = nominal_postures(model, "ss")[1]
    H = ChainHessian(d).hessians(q_d[None])[0]
    limit = float(np.linalg.eigvalsh(stiffness_matrix(mode, np.full(n, 1e6))).min())
    K1 = uniform_K1_for_lambda(mode, min(1.5 * float(np.abs(np.linalg.eigvalsh(H)).max()), 0.95 * limit))
    sets = {"a": (K1, 1.0, 0.5), "b": (2 * K1, 3.0, 0.8)}
    dyn = {}
    for name, (k1, k2, k3) in sets.items():
        g = gains_from_dict({"format": "hybridwalk-gains", "format_version": 1, "model": model.name,
                             "modes": {"ss": {"K1": [k1] * n, "K2": [k2] * n, "K3": [k3] * n}}}, model)
        dyn[name] = error_dynamics(model, d, loops["ss"], g)
    eye = np.eye(dyn["a"].n)
    system = SwitchedSystem({m: (e.A,) for m, e in dyn.items()}, {("a", "b"): eye, ("b", "a"): eye})
    ldi = SwitchedSystem({"a": (dyn["a"].A_center,)}, {}, {"a": (dyn["a"].B, dyn["a"].C)})
    out = {"hurwitz": all(np.linalg.eigvals(e.A).real.max() < 0 for e in dyn.values())}
    t0 = time.perf_counter()
    c = common_lyapunov(system, beta_tol=0.05)
    out["common"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    dw = dwell_certificate(system, {"a": T, "b": T})
    out["dwell"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    m = mode_lyapunov(ldi, "a")
    out["ldi"] = time.perf_counter() - t0
    out["result"] = (f"Hurwitz {out['hurwitz']}; common {c.verdict} ({len(c.history)} recorded trials); dwell {T:g} s "
                     f"{dw.verdict}; LDI ({2 ** n} vertices) {m.verdict}")
    return out


def _certify_run(out: Path, cache: Path, previous: bytes | None = None) -> tuple[float, dict, bytes, tuple[int, int]]:
    """One ``certify`` subprocess writing to ``out`` with the SDP cache ``cache``; ``previous``: a
    certificate.json put under ``out`` first (its answers are the searches' hints). Wall seconds,
    timings.json, certificate.json and (cached answers re-verified, SDPs solved)."""
    import re

    cmd = [sys.executable, "-m", "hybridwalk.cli", "certify", "--model", "coman", "--out", str(out), "--switched",
           "--robust-dwell", "4", "--cache", str(cache), "--compare-gains",
           str(ROOT / "certificates" / "coman" / "gains-switched.toml")]
    folder = out / "coman"
    if previous is not None:
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "certificate.json").write_bytes(previous)
    t0 = time.perf_counter()
    run = subprocess.run(cmd, check=True, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    seconds = time.perf_counter() - t0
    counts = re.search(r"SDP cache .*: (\d+) cached answers re-verified, (\d+) solved", run.stderr)
    return (seconds, json.loads((folder / "timings.json").read_text()), (folder / "certificate.json").read_bytes(),
            (int(counts[1]), int(counts[2])))


def _stages(timings: dict) -> dict[str, float]:
    """Seconds per stage: the per-mode part (before the first switched line), the robust checks,
    the tracking bound, the rest of the switched section."""
    out = {"per mode (alpha, regulation)": 0.0, "robust dwell": 0.0, "tracking bound": 0.0, "other switched": 0.0}
    steps = timings["steps"]
    out["per mode (alpha, regulation)"] = steps[0]["start_s"] if steps else timings["total_s"]
    for s in steps:
        key = ("robust dwell" if "robust dwell checks" in s["step"] else
               "tracking bound" if "tracking bound" in s["step"] else "other switched")
        out[key] += s["seconds"]
    return out


def pipeline() -> None:
    """Section 4 of the module docstring."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        runs = {"cold": _certify_run(tmp / "cold", tmp / "cache")}
        runs["hinted cold"] = _certify_run(tmp / "hinted", tmp / "cache-hinted", previous=runs["cold"][2])
        runs["warm"] = _certify_run(tmp / "warm", tmp / "cache", previous=runs["cold"][2])
        stages = {k: _stages(r[1]) for k, r in runs.items()}
        print("`make report`'s certify stage (subprocess, wall seconds): cold (empty SDP cache, no previous "
              "certificate), hinted cold (empty cache, the cold run's certificate.json under --out: its answers "
              "start the searches) and warm (the cold run's cache and certificate: every answer re-verified, "
              "nothing solved)")
        print(f"{'stage':32s} " + " ".join(f"{k + ' (s)':>16}" for k in runs))
        for stage in stages["cold"]:
            print(f"{stage:32s} " + " ".join(f"{stages[k][stage]:16.1f}" for k in runs))
        print(f"{'total (with start-up)':32s} " + " ".join(f"{r[0]:16.1f}" for r in runs.values()))
        print(f"{'SDPs solved (cache hits)':32s} " + " ".join(f"{f'{r[3][1]} ({r[3][0]})':>16}" for r in runs.values()))
        same = all(r[2] == runs["cold"][2] for r in runs.values())
        cold_s, warm_s = runs["cold"][0], runs["warm"][0]
        print(f"certificates byte-identical: {same}; targets: cold < 60 s "
              f"{'met' if cold_s < 60 else 'MISSED'}, unchanged re-run < 15 s {'met' if warm_s < 15 else 'MISSED'}")
        cert = json.loads(runs["cold"][2])
    _threads(cert)


def _rational_check(system, P, dwell, P_nodes, mult) -> bool:
    """The previous exact kernel, kept here as the baseline: every strict block of a robust dwell
    certificate formed in exact rationals (fmpq_mat) and tested by rational LDL^T."""

    from hybridwalk.bounds.exact import fmpq_blocks, fmpq_matrix, fmpq_positive, to_fmpq
    from hybridwalk.switched.blocks import flow_conditions

    nodes = {m: [fmpq_matrix(X) for X in v] for m, v in P_nodes.items()}
    if not all(fmpq_positive(X) for v in nodes.values() for X in v):
        return False
    for f in flow_conditions(system, system.modes, P, 0.0, dwell, P_nodes, mult):
        Aq, Pq = fmpq_matrix(f.A), fmpq_matrix(f.P)
        top = Aq.transpose() * Pq + Pq * Aq
        if f.segment is not None:
            k, K = f.segment
            top = top + (nodes[f.mode][k + 1] - nodes[f.mode][k]) * (to_fmpq(K) / to_fmpq(dwell[f.mode]))
        if f.unc is not None:
            Bq, Cq, Lq = fmpq_matrix(f.unc[0]), fmpq_matrix(f.unc[1]), fmpq_matrix(np.diag(f.lam))
            top = fmpq_blocks([[top + Cq.transpose() * Lq * Cq, Pq * Bq], [(Pq * Bq).transpose(), -Lq]])
        if not fmpq_positive(-top):
            return False
    for (i, j), G in system.resets.items():
        Gq = fmpq_matrix(G)
        if not fmpq_positive(-(Gq.transpose() * nodes[j][0] * Gq - nodes[i][-1])):
            return False
    return True


def _exact_kernels(cert: dict, ldi) -> None:
    """The exact re-check of the run's robust certificate (joint box, DS dwell): ball LDL^T
    (hybridwalk.switched.check) against rational LDL^T (the previous kernel), same run."""
    from hybridwalk.switched.check import verify

    rec = cert["switched"]["robust_dwell"]["joint_box"]["ds_dwell"]
    P = {m: np.array(v) for m, v in rec["P"].items()}
    nodes = {m: tuple(np.array(X) for X in v) for m, v in rec["P_nodes"].items()}
    mult = {k: np.array(v) for k, v in rec["multipliers"].items()}
    t0 = time.perf_counter()
    ball = verify(ldi, P, dwell=rec["dwell"], P_nodes=nodes, multipliers=mult, exact=True)
    t_ball = time.perf_counter() - t0
    t0 = time.perf_counter()
    rational = _rational_check(ldi, P, rec["dwell"], nodes, mult)
    t_rat = time.perf_counter() - t0
    print("Exact re-check of the robust certificate (joint box, DS dwell, 4 segments, 20 blocks):")
    print(f"  rational LDL^T (previous kernel)  {t_rat:7.2f} s  ({'passes' if rational else 'FAILS'})")
    print(f"  ball LDL^T (arb, {'passes' if ball.exact else 'FAILS'})           {t_ball:7.2f} s  "
          f"ratio {t_ball / t_rat:.3f}")


def _threads(cert: dict) -> None:
    """One robust dwell SDP (joint box, at the certified DS dwell): Clarabel's threads, same run."""
    import cvxpy as cp

    from hybridwalk.switched import sdp
    from hybridwalk.switched.dwell import robust_dwell
    from hybridwalk.switched.error_dynamics import gravity_ldi

    model = load_model("coman")
    gains = load_gains(None, model)
    derivations, loops = derive_closed_loops(model)
    ldi = gravity_ldi(model, {m: error_dynamics(model, derivations[m], loops[m], gains) for m in model.mode_names})
    _exact_kernels(cert, ldi)
    dwell = cert["switched"]["robust_dwell"]["joint_box"]["ds_dwell"]["dwell"]
    times = {}
    original = dict(sdp.CLARABEL_OPTIONS)
    for label, opts in (("Clarabel default threads", {}), ("Clarabel max_threads = 1", {"max_threads": 1})):
        sdp.CLARABEL_OPTIONS.clear()
        sdp.CLARABEL_OPTIONS.update(opts)
        t0 = time.perf_counter()
        r = robust_dwell(ldi, dwell, segments=4, solvers=("CLARABEL",))
        times[label] = (time.perf_counter() - t0, r.verdict)
    sdp.CLARABEL_OPTIONS.clear()
    sdp.CLARABEL_OPTIONS.update(original)
    base = times["Clarabel default threads"][0]
    print(f"One robust dwell SDP (joint box, dwell {dwell}, 4 segments; cvxpy {cp.__version__}):")
    for label, (t, verdict) in times.items():
        print(f"  {label:26s} {t:7.1f} s  ratio {t / base:5.2f}  ({verdict})")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--skip-scs", action="store_true")
    p.add_argument("--sizes", type=int, nargs="*", default=[3, 6, 12])
    p.add_argument("--skip-robust", action="store_true", help="skip the make-report variant with --robust-dwell 4")
    p.add_argument("--skip-pipeline", action="store_true", help="skip make report's certify, cold against warm")
    args = p.parse_args()
    if not args.skip_pipeline:
        pipeline()
    seconds, out = coman(("CLARABEL", "SCS"))
    print(f"COMAN switched certificate, Clarabel (SCS fallback): {seconds:6.1f} s  [{_summary(out)}]"
          f"  target < 30 s: {'met' if seconds < 30 else 'MISSED'}")
    if not args.skip_scs:
        seconds, out = coman(("SCS",))
        print(f"COMAN switched certificate, SCS only:                {seconds:6.1f} s  [{_summary(out)}]")
    if not args.skip_robust:
        seconds, out = coman(("CLARABEL", "SCS"), robust=4)
        print(f"COMAN, as `make report` runs it (walk simulated, robust dwell, 4 segments): {seconds:6.1f} s  "
              f"[{_summary(out)}]")
    print("Chains (two gain sets on planar_chain(N), identity resets); seconds per search:")
    print(f"{'N':>3} {'states':>6} {'common (s)':>11} {'dwell SDP (s)':>14} {'LDI SDP (s)':>12}  result")
    for n in args.sizes:
        t = chain(n)
        print(f"{n:>3} {4 * n:>6} {t['common']:>11.2f} {t['dwell']:>14.2f} {t['ldi']:>12.2f}  {t['result']}", flush=True)


if __name__ == "__main__":
    from _results import Run  # what main prints becomes benchmarks/results/bench_switched.md

    with Run("bench_switched", ("numpy", "cvxpy", "clarabel", "scs", "python-flint")).recording():
        main()
