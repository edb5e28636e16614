"""Time to certify COMAN's funnel (``hybridwalk tube``, issue 14) and its scaling with the window count.

    python benchmarks/bench_tube.py [--ms 5,10,20,40] [--workers 1,2]

For each stretch length (from the report's stretch start, ``hybridwalk tube``'s defaults
otherwise: sampled law, 10 windows per ms, fitted box 2e-3) and worker count: the wall time of
:func:`hybridwalk.tubes.funnel_along_walk` (the chain walk, the nominal, the metric, every window's
bounds and the check), the windows, the time per window, and the ratio of the time to the first
row's (the baseline: the shortest stretch on one process) against the ratio of the windows, same
run. The last line extrapolates, from the measured time per window of the longest stretch, what
one gait cycle of the default walk (two single-support and two double-support phases, at the
same window density) would cost at this rate; the funnel covers single support only, so that is
a cost estimate, not a certificate.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from _results import Run, Table  # noqa: E402
from hybridwalk.model.chain import load_model  # noqa: E402
from hybridwalk.model.gains import load_gains  # noqa: E402
from hybridwalk.tubes import FunnelOptions, funnel_along_walk  # noqa: E402
from hybridwalk.walk.artifacts import open_artifacts  # noqa: E402
from hybridwalk.walk.gait import default_walk  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ms", default="5,10,20,40", help="stretch lengths (ms), comma-separated")
    ap.add_argument("--workers", default="1,2", help="worker counts, comma-separated")
    args = ap.parse_args()
    run = Run("bench_tube", ("numpy", "casadi"))
    model = load_model("coman")
    gains = load_gains(None, model)
    artifacts = open_artifacts(model, ROOT / "derivations" / "coman")
    rows, base, per_window = [], None, None
    for workers in (int(v) for v in args.workers.split(",")):
        for ms in (float(v) for v in args.ms.split(",")):
            o = FunnelOptions(duration=ms / 1000)
            start = time.perf_counter()
            r = funnel_along_walk(model, gains, artifacts, o, workers=workers).record
            took = time.perf_counter() - start
            base = (took, r["windows"]) if base is None else base
            per_window = took / r["windows"]
            rows.append((f"{ms:g}", str(workers), str(r["windows"]), r["verdict"], f"{took:.1f}",
                         f"{1e3 * per_window:.1f}", f"{took / base[0]:.2f}x", f"{r['windows'] / base[1]:.1f}x"))
            print(rows[-1], flush=True)
    plan = default_walk(artifacts).options
    cycle = 2 * (plan.t_ss + plan.t_ds)                                   # DS, LSS, DS, RSS: two steps
    notes = (f"One gait cycle (two steps) of the default walk's plan is {cycle:.2f} s: at {o.per_ms} windows per ms and the last "
             f"row's {1e3 * per_window:.1f} ms per window that would be about {cycle * 1e3 * o.per_ms * per_window:.0f} s "
             "(an extrapolation of the cost; the funnel covers single support only, not the switches or DS).",)
    run.write([Table("COMAN RSS from the report's stretch start (sampled law, fitted box 2e-3, decay 2, shipped gains)",
                     ("stretch (ms)", "processes", "windows", "verdict", "time (s)", "per window (ms)",
                      "time against the first row", "windows against the first row"), rows, notes=notes)])


if __name__ == "__main__":
    main()
