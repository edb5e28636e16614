"""Benchmark of ``hybridwalk campaign``: samples per second in process and on a
``distributed.LocalCluster`` of 1 and 2 worker processes, in the same run (issue 15 item 4).

    python benchmarks/bench_campaign.py [--samples 20] [--walk-seconds 4]

COMAN with its parameter box (hybridwalk/data/uncertainty/coman.toml) and the shipped gains; each
sample derives its chains, bounds alpha, decides the per-mode theorems and walks on MuJoCo
(``--walk-seconds 0``: no walk). The cluster's start-up is inside the time (what a user waits
for); the three runs must give the same table (checked before anything is written). Target of
the issue: 2 workers at least 1.7x one. The table goes to benchmarks/results/bench_campaign.md.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from _results import Run, Table, ratio  # noqa: E402
from hybridwalk.campaign import CampaignOptions, campaign_table, run_campaign  # noqa: E402
from hybridwalk.model.chain import load_model  # noqa: E402
from hybridwalk.model.gains import load_gains  # noqa: E402
from hybridwalk.model.parameter_box import load_parameter_box  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=20)
    ap.add_argument("--walk-seconds", type=float, default=4.0)
    args = ap.parse_args()
    run = Run("bench_campaign", ("dask", "distributed", "mujoco", "numpy"))
    coman = load_model("coman")
    model, gains = load_parameter_box("coman", coman), load_gains(None, coman)
    options = CampaignOptions(samples=args.samples, walk_seconds=args.walk_seconds)
    rows, tables = [], {}
    for label, workers in (("in process", 0), ("LocalCluster, 1 worker", 1), ("LocalCluster, 2 workers", 2)):
        done: list[float] = []
        t0 = time.perf_counter()
        result = run_campaign(model, gains, options, workers=workers,
                              progress=lambda n, total: done.append(time.perf_counter()))
        wall = time.perf_counter() - t0
        steady = (len(done) - 1) / (done[-1] - done[0])    # samples / s once the first one is done
        rows.append((label, wall, done[0] - t0, steady))
        tables[label] = campaign_table(result)
        print(f"{label}: {wall:.1f} s, first sample after {done[0] - t0:.1f} s, {steady:.2f} samples/s", flush=True)
    if len(set(tables.values())) != 1:
        raise SystemExit("the three runs gave different tables")
    base_wall, base_rate = rows[1][1], rows[1][3]
    run.write([Table(f"COMAN campaign of {args.samples} samples (walk {args.walk_seconds:g} s on MuJoCo; "
                     f"{os.cpu_count()} logical cores); ratios: to 1 worker, same run",
                     ("run", "wall time", "speed-up (wall)", "first sample after", "samples / s after the first",
                      "speed-up (throughput)"),
                     [(label, f"{t:.1f} s", ratio(base_wall, t), f"{first:.1f} s", f"{rate:.2f}", ratio(rate, base_rate))
                      for label, t, first, rate in rows],
                     notes=("Every run gives the same table (checked). The wall time includes the cluster's start-up "
                            "(worker processes importing hybridwalk); the throughput counts the samples finished "
                            "after the first one, per second.",))])


if __name__ == "__main__":
    main()
