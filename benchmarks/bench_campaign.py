"""Benchmark of ``hybridwalk campaign``: samples per second in process and on a
``distributed.LocalCluster`` of 1 and 2 worker processes, in the same run (issue 15 item 4).

    python benchmarks/bench_campaign.py [--samples 16] [--walk-seconds 4]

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
    ap.add_argument("--samples", type=int, default=16)
    ap.add_argument("--walk-seconds", type=float, default=4.0)
    args = ap.parse_args()
    run = Run("bench_campaign", ("dask", "distributed", "mujoco", "numpy"))
    coman = load_model("coman")
    model, gains = load_parameter_box("coman", coman), load_gains(None, coman)
    options = CampaignOptions(samples=args.samples, walk_seconds=args.walk_seconds)
    rows, tables = [], {}
    for label, workers in (("in process", 0), ("LocalCluster, 1 worker", 1), ("LocalCluster, 2 workers", 2)):
        t0 = time.perf_counter()
        result = run_campaign(model, gains, options, workers=workers)
        rows.append((label, time.perf_counter() - t0))
        tables[label] = campaign_table(result)
        print(f"{label}: {rows[-1][1]:.1f} s", flush=True)
    if len(set(tables.values())) != 1:
        raise SystemExit("the three runs gave different tables")
    base = rows[1][1]
    run.write([Table(f"COMAN campaign of {args.samples} samples (walk {args.walk_seconds:g} s on MuJoCo; "
                     f"{os.cpu_count()} logical cores); ratio: to 1 worker, same run",
                     ("run", "wall time", "samples / s", "speed-up over 1 worker"),
                     [(label, f"{t:.1f} s", f"{args.samples / t:.2f}", ratio(base, t)) for label, t in rows],
                     notes=("Every run gives the same table (checked). The cluster's start-up is included.",))])


if __name__ == "__main__":
    main()
