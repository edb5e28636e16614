"""Time to certify alpha = sup ||d tau_g/dq||_2 to upper/lower - 1 <= 1e-3 (docs/design.md §5).

    python benchmarks/bench_bound.py [--max-n 24] [--samples 1000000] [--only parameter-box]

1. COMAN ds, lss, rss on the joint-limit box and on the torus (target: < 1 s each).
2. Plain sampling with 10^6 points on the same boxes, in the same run: its value and time, and
   the fact that its gap to the true maximum is unknown (it is only a lower bound).
3. alpha over the joint box x COMAN's parameter box (hybridwalk/data/uncertainty/coman.toml:
   masses +-5 %, trunk options B to C; N and P do not enter alpha), certified to the same 1e-3,
   with the nominal alpha's time on the same box in the same run, and the time of the 30
   parameter samples that give the attained lower bound (``--only parameter-box`` runs this
   table alone).
4. Generated planar chains (``planar_chain(N)``, N = 3, 6, 12, 24) on their own limit box and
   on the torus (target: N = 12 < 10 s), and on a "zig-zag" box (joints alternately in
   [0.1, 0.4] and [-0.6, -0.25]) whose constraints couple, the hard case for branch and bound.

Derivation (sympy) times are reported separately; they are not part of certifying alpha.
Wall-clock seconds (``time.perf_counter``) on whatever else the machine is doing, and the
process CPU seconds (``time.process_time``, which counts BLAS threads too). The tables go to
benchmarks/results/bench_bound.md (``_results``).
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import Run, Table, ratio  # noqa: E402

from hybridwalk.bounds.alpha import alpha_bound, box_bounds  # noqa: E402
from hybridwalk.bounds.enclosure import enclosure_for  # noqa: E402
from hybridwalk.bounds.parametric import alpha_over_box  # noqa: E402
from hybridwalk.model.parameter_box import load_parameter_box, mode_box  # noqa: E402
from hybridwalk.model import load_model, planar_chain  # noqa: E402
from hybridwalk.derivation.symbolic import derive, derive_all  # noqa: E402


def sample_max(d, box, count, seed=1, chunk=100_000):
    """Plain sampling: the largest ||d tau_g/dq||_2 over ``count`` uniform points (no bound)."""
    _, b = box_bounds(d, box)
    enc = enclosure_for(d)
    rng = np.random.default_rng(seed)
    best = 0.0
    t0 = time.perf_counter()
    for start in range(0, count, chunk):
        Q = rng.uniform(b[:, 0], b[:, 1], size=(min(chunk, count - start), d.n))
        best = max(best, float(np.abs(np.linalg.eigvalsh(enc.hessians(Q))).max()))
    return best, time.perf_counter() - t0


def timed(d, box, **kw):
    """alpha_bound and the process CPU time it took (wall time is in the result)."""
    c0 = time.process_time()
    r = alpha_bound(d, box, tol=1e-3, **kw)
    return r, time.process_time() - c0


def row(label, r, cpu):
    return (f"{label:<22}{r.lower:>14.6f}{r.upper:>14.6f}{r.gap:>11.2e}{r.boxes_processed:>9d}"
            f"{r.seconds:>9.3f}{cpu:>8.3f}  {r.status}")


def cells(label, r, cpu):
    return [label, f"{r.lower:.6f}", f"{r.upper:.6f}", f"{r.gap:.2e}", str(r.boxes_processed), f"{r.seconds:.3f} s",
            f"{cpu:.3f} s", r.status]


COLUMNS = ("case", "lower", "upper", "gap", "boxes", "wall", "cpu")
HEAD = f"{'case':<22}{'lower':>14}{'upper':>14}{'gap':>11}{'boxes':>9}{'wall s':>9}{'cpu s':>8}  status"


def parameter_box_table(samples: int = 30) -> Table:
    """COMAN: alpha over joint box x parameter box beside the nominal alpha, same run."""
    model = load_parameter_box("coman", load_model("coman"))
    rows = []
    print(f"\nalpha over joint box x COMAN's parameter box ({samples} parameter samples for the attained bound):")
    print(f"{'case':<22}{'nominal':>11}{'wall s':>8}{'box upper':>11}{'attained':>11}{'gap':>10}{'boxes':>8}"
          f"{'wall s':>8}{'samples s':>10}{'ratio':>8}")
    for mode in ("ds", "lss", "rss"):
        d = derive(model, mode)
        for box in ("limits", "torus"):
            nominal, _ = timed(d, box)
            t0 = time.perf_counter()
            r = alpha_over_box(d, mode_box(model, mode), box, samples=samples, tol=1e-3)
            total = time.perf_counter() - t0
            b = r.bound
            sampling = total - b.seconds
            print(f"{f'coman {mode} {box}':<22}{nominal.upper:>11.4f}{nominal.seconds:>8.3f}{b.upper:>11.4f}"
                  f"{r.sampled_lower:>11.4f}{b.upper / r.sampled_lower - 1:>10.2e}{b.boxes_processed:>8d}"
                  f"{b.seconds:>8.3f}{sampling:>10.2f}{ratio(b.seconds, nominal.seconds):>8}  {b.status}")
            rows.append([f"coman {mode} {box}", f"{nominal.upper:.6f}", f"{nominal.seconds:.3f} s",
                         str(nominal.boxes_processed), f"{b.upper:.6f}", f"{r.sampled_lower:.6f}",
                         f"{b.upper / r.sampled_lower - 1:.2e}", str(b.boxes_processed), f"{b.seconds:.3f} s",
                         ratio(b.seconds, nominal.seconds), f"{sampling:.2f} s", b.status])
    return Table("COMAN: alpha over joint box x parameter box (data/uncertainty/coman.toml), certified to "
                 "upper / lower - 1 <= 1e-3 over the relaxation (hybridwalk.bounds.parametric); baseline: the nominal "
                 f"alpha on the same box, same run (ratio: box wall / nominal wall); attained: the largest of {samples} "
                 "parameter samples and the two corners (gap: upper / attained - 1)",
                 ("case", "nominal alpha", "nominal wall", "nominal boxes", "box upper", "attained", "gap", "boxes",
                  "box wall", "ratio", "samples wall", "status"), rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-n", type=int, default=24, help="largest generated chain (default 24)")
    ap.add_argument("--samples", type=int, default=1_000_000, help="points for plain sampling")
    ap.add_argument("--only", choices=["parameter-box"], default=None,
                    help="run one table alone (parameter-box: alpha over COMAN's parameter box)")
    args = ap.parse_args()
    run = Run("bench_bound", ("numpy", "sympy", "python-flint"))
    if args.only == "parameter-box":
        run.write([parameter_box_table()])
        return
    print(f"hybridwalk bench_bound  (python {platform.python_version()}, numpy {np.__version__}, "
          f"{platform.machine()})\n")

    t0 = time.perf_counter()
    ds = derive_all(load_model("coman"))
    print(f"COMAN: derive all modes {time.perf_counter() - t0:.2f} s (not counted below)\n")
    print(HEAD)
    results = {}
    for mode in ("ds", "lss", "rss"):
        for box in ("limits", "torus"):
            r, cpu = timed(ds[mode], box)
            results[mode, box] = r, cpu
            print(row(f"coman {mode} {box}", r, cpu), "" if r.seconds < 1.0 else "  (over the 1 s target)")

    print(f"\nPlain sampling, {args.samples:,} points (a lower bound only; how far below alpha it is, "
          "sampling cannot tell):")
    print(f"{'case':<22}{'sampled max':>14}{'seconds':>9}{'certified upper':>17}{'shortfall':>11}")
    coman_rows = []
    for (mode, box), (r, cpu) in results.items():
        v, sec = sample_max(ds[mode], box, args.samples)
        print(f"{f'coman {mode} {box}':<22}{v:>14.6f}{sec:>9.2f}{r.upper:>17.6f}{1 - v / r.lower:>11.2e}")
        coman_rows.append(cells(f"coman {mode} {box}", r, cpu) + [f"{sec:.2f} s", ratio(r.seconds, sec),
                                                                  f"{1 - v / r.lower:.2e}"])

    chain_rows = []
    print("\nGenerated planar chains (planar_chain(N)):")
    print(HEAD + "   derive s")
    for n in (3, 6, 12, 24):
        if n > args.max_n:
            continue
        t0 = time.perf_counter()
        d = derive(planar_chain(n), "ss")
        t_derive = time.perf_counter() - t0
        zigzag = np.array([[0.1, 0.4] if i % 2 == 0 else [-0.6, -0.25] for i in range(n)])
        for label, box in (("limits", "limits"), ("torus", "torus"), ("zig-zag", zigzag)):
            r, cpu = timed(d, box, max_seconds=30.0)
            print(row(f"chain{n} {label}", r, cpu), f"{t_derive:>8.1f}")
            chain_rows.append(cells(f"chain{n} {label}", r, cpu) + [f"{t_derive:.1f} s"])
    box_table = parameter_box_table()
    run.write([
        Table(f"COMAN: alpha certified to upper / lower - 1 <= 1e-3 (target < 1 s each); baseline: plain sampling of "
              f"{args.samples:,} points on the same box, same run (ratio: certify wall / sampling wall; shortfall: "
              "1 - sampled max / certified lower, which sampling alone cannot know)",
              (*COLUMNS, "status", "sampling", "ratio", "shortfall"), coman_rows),
        Table("Generated planar chains (target: N = 12 under 10 s on each box); derivation timed apart",
              (*COLUMNS, "status", "derive"), chain_rows),
        box_table,
    ])


if __name__ == "__main__":
    main()
