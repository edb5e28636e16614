"""Wall-clock timings of the switched-system certificates (not a test; ``make bench``).

1. The whole COMAN switched certificate (``hybridwalk.switched_certificate.certify_switched``:
   common function, the three joint-box LDIs, the uniform dwell-time bisection, the DS dwell,
   the certificate at the gait, tracking bound, every check including the exact ones), once with
   Clarabel first (the default, SCS as fallback) and once with SCS alone, in the same run.
   Target: under 30 s with Clarabel.
2. Scaling with the chain length N = 3, 6, 12 (``planar_chain(N)``, one mode). A planar chain has
   no DS/SS structure, so a two-mode switched system is made from it: the same chain with two
   gain sets (a: K1 giving lambda_min(T) = 1.5 x a crude bound on ||d tau_g/dq||, K2 = 1,
   K3 = 0.5; b: twice that K1, K2 = 3, K3 = 0.8; both satisfy Theorem 1's (a) and (b)), identity
   resets (the state is continuous and in the same coordinates). Timed: the common function, the
   uniform dwell-time bisection, and one mode's gravity LDI over its joint box.

Run: ``PYTHONPATH=. python benchmarks/bench_switched.py [--skip-scs] [--sizes 3 6 12]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from hybridwalk import lmi
from hybridwalk.certify import prepare
from hybridwalk.enclosure import ChainHessian
from hybridwalk.gains import gains_from_dict, load_gains
from hybridwalk.model import load_model, planar_chain
from hybridwalk.stability import uniform_K1_for_lambda
from hybridwalk.switched import SwitchedOptions, error_dynamics
from hybridwalk.switched_certificate import certify_switched


def coman(solvers: tuple[str, ...]) -> tuple[float, dict]:
    model = load_model("coman")
    gains = load_gains(None, model)
    derivations, loops = prepare(model)
    t0 = time.perf_counter()
    with lmi.solver_order(*solvers):
        out = certify_switched(model, derivations, loops, gains, SwitchedOptions())
    return time.perf_counter() - t0, out


def _summary(out: dict) -> str:
    u = out["dwell_time"]["uniform"]
    T = f"{max(u['dwell'].values()):.4g} s" if u["verdict"] == "certified" else u["verdict"]
    solvers = sorted({h["solver"] for h in u["history"]})
    return (f"common {out['common']['linearisation']['verdict']}, T* {T} ({len(u['history'])} trials, "
            f"{'/'.join(solvers)}), gait covered: {out['gait_comparison']['covered']}")


def chain(n: int) -> dict[str, float]:
    model = planar_chain(n)
    mode = model.mode("ss")
    derivations, loops = prepare(model)
    d = derivations["ss"]
    h = ChainHessian(d)
    crude = float(sum(np.asarray(h.R.hi) * np.arange(1, n + 1)))      # ||sum w_k v_k v_k^T|| <= sum R_k (k)
    K1 = uniform_K1_for_lambda(mode, 1.5 * crude)
    sets = {"a": (K1, 1.0, 0.5), "b": (2 * K1, 3.0, 0.8)}
    dyn = {}
    for name, (k1, k2, k3) in sets.items():
        g = gains_from_dict({"format": "hybridwalk-gains", "format_version": 1, "model": model.name,
                             "modes": {"ss": {"K1": [k1] * n, "K2": [k2] * n, "K3": [k3] * n}}}, model)
        dyn[name] = error_dynamics(model, d, loops["ss"], g)
    eye = np.eye(dyn["a"].n)
    system = lmi.SwitchedSystem({m: (e.A,) for m, e in dyn.items()}, {("a", "b"): eye, ("b", "a"): eye})
    ldi = lmi.SwitchedSystem({"a": (dyn["a"].A_center,)}, {}, {"a": (dyn["a"].B, dyn["a"].C)})
    times = {}
    t0 = time.perf_counter()
    c = lmi.common_lyapunov(system, beta_tol=1e-2)
    times["common"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    dw = lmi.dwell_time(system, T_max=2.0, tol=0.05, mode_dependent=False)
    times["dwell"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    m = lmi.mode_lyapunov(ldi, "a")
    times["ldi"] = time.perf_counter() - t0
    times["result"] = (f"common {c.verdict} (beta {c.decay_rate if c.decay_rate is None else round(c.decay_rate, 3)}), "
                       f"dwell {dw.verdict} {None if dw.dwell is None else round(max(dw.dwell.values()), 4)} s, "
                       f"LDI {m.verdict}")
    return times


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--skip-scs", action="store_true")
    p.add_argument("--sizes", type=int, nargs="*", default=[3, 6, 12])
    args = p.parse_args()
    seconds, out = coman(("CLARABEL", "SCS"))
    print(f"COMAN switched certificate, Clarabel (SCS fallback): {seconds:6.1f} s  [{_summary(out)}]"
          f"  target < 30 s: {'met' if seconds < 30 else 'MISSED'}")
    if not args.skip_scs:
        seconds, out = coman(("SCS",))
        print(f"COMAN switched certificate, SCS only:                {seconds:6.1f} s  [{_summary(out)}]")
    print(f"{'N':>3} {'states':>6} {'common (s)':>11} {'dwell (s)':>10} {'LDI (s)':>8}  result")
    for n in args.sizes:
        t = chain(n)
        print(f"{n:>3} {4 * n:>6} {t['common']:>11.2f} {t['dwell']:>10.2f} {t['ldi']:>8.2f}  {t['result']}")


if __name__ == "__main__":
    main()
