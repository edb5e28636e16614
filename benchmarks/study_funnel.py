"""The rigorous funnel (hybridwalk.tube.funnel) on COMAN's right support for several box sizes:
what closes and what does not (issue 14). A measurement, not a certificate.

    python benchmarks/study_funnel.py [--at 0.1] [--ms 20] [--per-ms 10] [--radii 1e-5,3e-5,1e-4,3e-4]
                                      [--decay 2] [--defect-pieces 30]

The stretch is the one ``hybridwalk tube`` checks (:func:`hybridwalk.tubes.walk_stretch`): the
RSS mode chain (support foot held) with the paper's PDD law and gravity compensation at the
planned reference, continuous in time, from the chain walk's state ``--at`` s into its middle
right-support phase, for ``--ms`` ms, in windows of 1/``--per-ms`` ms; the metric from the
backward Lyapunov DE with decay ``--decay``. For each box half-width r (every scaled coordinate):

* the rate bound c (1/s, max over windows), rigorous (:func:`hybridwalk.tube.funnel.window_bounds`),
  against the largest rate sampled at 10 random points of each of 20 windows' boxes
  (:func:`hybridwalk.tube.funnel.sampled_rate`);
* the defect bound (metric units per s, max over windows), rigorous, against the defect sampled at
  5 points of each of those windows;
* the half-width factor (max of sqrt((P^-1)_ii)), the funnel's verdict from its largest start
  set and its largest link-angle half-width, and the steady-state gap: the defect bound times the
  half-width factor over -c, divided by r (the funnel's equilibrium against the box; below 1 the
  funnel would close for a stretch of any length, with a contracting c).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from _results import Run, Table  # noqa: E402
from hybridwalk.model.chain import load_model  # noqa: E402
from hybridwalk.model.gains import load_gains  # noqa: E402
from hybridwalk.tube import funnel as fu  # noqa: E402
from hybridwalk.tubes import FunnelOptions, walk_stretch  # noqa: E402
from hybridwalk.walk.artifacts import open_artifacts  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--at", type=float, default=0.1)
    ap.add_argument("--ms", type=int, default=20)
    ap.add_argument("--per-ms", type=int, default=10)
    ap.add_argument("--radii", default="1e-5,3e-5,1e-4,3e-4")
    ap.add_argument("--decay", type=float, default=2.0)
    ap.add_argument("--defect-pieces", type=int, default=30)
    args = ap.parse_args()
    run = Run("study_funnel", ("numpy", "casadi", "scipy"))
    model = load_model("coman")
    artifacts = open_artifacts(model, ROOT / "derivations" / "coman")
    options = FunnelOptions(at=args.at, duration=args.ms / 1000, per_ms=args.per_ms, decay=args.decay,
                            defect_pieces=args.defect_pieces)
    st = walk_stretch(model, load_gains(None, model), artifacts, options)
    loop, reference, nominal, T, Ti = st.loop, st.reference, st.nominal, st.T, st.Ti
    P = fu.metric_along(loop, nominal, T, Ti, args.decay)
    K, h = len(nominal.t) - 1, np.diff(nominal.t)
    probe = np.linspace(0, K - 1, 20).astype(int)
    rng = np.random.default_rng(0)
    true_defect = _sampled_defect(loop, nominal, P, Ti, probe, rng)
    rows = []
    for r in (float(v) for v in args.radii.split(",")):
        radius = np.full(24, r)
        start = time.perf_counter()
        b = fu.stretch_bounds(loop, reference, nominal, T, Ti, P, radius, args.defect_pieces)
        took = time.perf_counter() - start
        F = fu.check_funnel(b, h, fu.largest_start(b, h), args.decay)
        sampled = float(fu.sampled_rate(loop, nominal, P, T, Ti, radius, probe, 10, rng).max())
        c = float(b.rate.max())
        gap = f"{float(b.defect.max()) * float(b.half_width.max()) / -c / r:.3g}" if c < 0 else "no contraction"
        start = f"{F.half_widths[0, :6].max():.3g}" if F.verdict == "certified" else "-"
        rows.append((f"{r:g}", f"{c:+.3g}", f"{sampled:+.3g}", f"{float(b.defect.max()):.3g}", f"{true_defect:.3g}",
                     f"{float(b.half_width.max()):.3g}", F.verdict, start, gap, f"{1e3 * took / K:.1f}"))
        print(rows[-1], flush=True)
    run.write([Table(f"COMAN RSS, {nominal.t[0]:.3f}-{nominal.t[-1]:.3f} s of the default walk, from the chain walk's state: "
                     f"{K} windows of {1 / args.per_ms:g} ms, decay {args.decay:g} 1/s (rigorous bounds against "
                     "sampled values)",
                     ("box half-width r (z)", "rate bound c (1/s)", "sampled rate (1/s)", "defect bound (metric/s)",
                      "sampled defect (metric/s)", "half-width factor", "funnel verdict",
                      "largest link-angle half-width (rad)", "steady-state gap (< 1: any length)",
                      "ms per window"),
                     rows, notes=("The rate bound is the centred form with the preconditioned second derivatives "
                                  "(hybridwalk.tube.closed_loop); the defect bound is first order in the window "
                                  "(|w| <= (h/2) |w'| over the window). A funnel needs c < 0 and a gap below 1. "
                                  "Nothing here is a certificate for COMAN's walk (issue 14).",))])


def _sampled_defect(loop, nominal, P, Ti, probe, rng) -> float:
    worst = 0.0
    for k in probe:
        h = nominal.t[k + 1] - nominal.t[k]
        for u in h * rng.uniform(size=5):
            t = nominal.t[k] + u
            _, _, dp, _ = nominal.over(k, u, u)
            w = Ti @ (loop.f(t, nominal(np.array([t]))[0]) - dp.lo)
            worst = max(worst, float(np.sqrt(w @ P[k] @ w)))
    return worst


if __name__ == "__main__":
    main()
