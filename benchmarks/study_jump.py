"""The sampled law's metric at the samples (hybridwalk.tube.sampled.held_metric): the drift weight
against the held-sample weight, on COMAN's right support (issue 14). A measurement, not a certificate.

    python benchmarks/study_jump.py [--ms 20,100] [--mus drift:0.03,drift:0.1,drift:0.3,sample:0.01]
                                    [--workers 2]

At each 1 ms sample the metric of zeta = (z, z_j) jumps: P(t_j-) is designed from P(t_j+) so that
V does not grow at the reset, and it must also weigh z_j (z' depends on it). The drift design
weighs w |z - z_j|^2, the drift since the last sample; the held-sample design (the earlier one,
the baseline here) weighs w |z_j|^2, w = mu tr(S)/n either way. For each stretch length (from the
start of the report's stretch, ``hybridwalk tube``'s defaults otherwise) and each (weight, mu):
the funnel's verdict, its largest start and funnel link-angle half-widths (rad), the funnel's
widening (their ratio), the rate bound (1/s), the smallest normal force (N) and the time, same
run. The start half-width is what the funnel proves tracking from: larger is better.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from unittest import mock

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from _results import Run, Table  # noqa: E402
from hybridwalk.model.chain import load_model  # noqa: E402
from hybridwalk.model.gains import load_gains  # noqa: E402
from hybridwalk.tube import sampled  # noqa: E402
from hybridwalk.tubes import FunnelOptions, funnel_along_walk  # noqa: E402
from hybridwalk.walk.artifacts import open_artifacts  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ms", default="20,100", help="stretch lengths (ms), comma-separated")
    ap.add_argument("--mus", default="sample:0.01,drift:0.03,drift:0.1,drift:0.3",
                    help="weight:mu pairs, comma-separated (the first is the baseline of the ratio column)")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    run = Run("study_jump", ("numpy", "casadi", "scipy"))
    model = load_model("coman")
    gains = load_gains(None, model)
    artifacts = open_artifacts(model, ROOT / "derivations" / "coman")
    pairs = [(w, float(mu)) for w, mu in (item.split(":") for item in args.mus.split(","))]
    rows = []
    for ms in (int(v) for v in args.ms.split(",")):
        base = None
        for weight, mu in pairs:
            o = FunnelOptions(duration=ms / 1000, jump_weight=weight)
            start = time.perf_counter()
            with mock.patch.dict(sampled.JUMP_MU, {weight: mu}):
                r = funnel_along_walk(model, gains, artifacts, o, workers=args.workers).record
            took = time.perf_counter() - start
            ok = r["verdict"] == "certified"
            s0 = max(r["start_half_width"]) if ok else None
            hw = max(r["half_width_max"]) if ok else None
            base = s0 if base is None else base
            rows.append((str(ms), weight, f"{mu:g}", r["verdict"], f"{s0:.3g}" if ok else "-",
                         f"{s0 / base:.2f}x" if ok and base else "-", f"{hw:.3g}" if ok else "-",
                         f"{hw / s0:.2f}" if ok else "-", f"{r['rate_max']:+.3g}" if ok else "-",
                         f"{r['normal_force_min']:.1f}" if ok else "-", f"{took:.0f}"))
            print(rows[-1], flush=True)
    run.write([Table("COMAN RSS from 5.412 s (the report's stretch start), sampled law, fitted box 2e-3, decay 2, "
                     f"shipped gains, {args.workers} processes",
                     ("stretch (ms)", "jump weight", "mu", "verdict", "largest start half-width (rad)",
                      "start against the first row", "largest funnel half-width (rad)", "widening (funnel / start)",
                      "rate bound max (1/s)", "smallest F_z (N)", "time (s)"), rows,
                     notes=("Each row: hybridwalk.tubes.funnel_along_walk with FunnelOptions(duration, jump_weight) "
                            "and that weight's mu (hybridwalk.tube.sampled.JUMP_MU) for the run; every funnel is "
                            "rigorous whatever the design (the reset factors are bounded, not assumed).",))])


if __name__ == "__main__":
    main()
