"""The reference-rate feedforward (hybridwalk.derivation.laws.rate_feedforward, beyond the paper) on
COMAN: the whole walk and the funnel, for the shipped gains and the gains synthesised for the funnel
of the paper's law and of the law with the rates feedforward (issue 14, item 7). A measurement, not a certificate (the funnels in it are rigorous; the walks are simulations).

    python benchmarks/study_feedforward.py [--feedforwards none,motor,rates] [--ms 20] [--workers 2]

For each gain set and feedforward, same run: the chain walk of the default walk (the paper's mode
chains, hybridwalk.walk.sim) with that law, its largest and RMS tracking error |q - q_d| over all
joints and the whole walk, the largest |u| and the time its voltage is saturated (the runtime's
clamp); then the funnel of ``hybridwalk tube`` (``--feedforward``, the report's stretch options
otherwise) from that walk's state: its verdict, stretch, largest certified tracking bound, the
chain walk's error there, the smallest normal force and CoP margin, each with its time. The first
feedforward is the baseline of the ratio columns.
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
from hybridwalk.model.gains import FEEDFORWARDS, load_gains  # noqa: E402
from hybridwalk.tubes import FunnelOptions, funnel_along_walk  # noqa: E402
from hybridwalk.walk.artifacts import open_artifacts  # noqa: E402
from hybridwalk.walk.gait import default_walk  # noqa: E402
from hybridwalk.walk.sim import SimOptions, simulate  # noqa: E402

GAIN_SETS = (("shipped", None), ("synthesised for the funnel", ROOT / "certificates" / "coman" / "gains-tube.toml"),
             ("synthesised for the funnel of the law with the rates feedforward",
              ROOT / "certificates" / "coman" / "gains-tube-rates.toml"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--feedforwards", default=",".join(FEEDFORWARDS), help="comma-separated, the first the baseline")
    ap.add_argument("--ms", type=float, default=20.0, help="the funnel's stretch (ms)")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    kinds = args.feedforwards.split(",")
    run = Run("study_feedforward", ("numpy", "casadi"))
    model = load_model("coman")
    artifacts = open_artifacts(model, ROOT / "derivations" / "coman")
    walk = default_walk(artifacts)
    walks, funnels = [], []
    for label, path in GAIN_SETS:
        gains = load_gains(path, model)
        base_walk = base_track = None
        for kind in kinds:
            start = time.perf_counter()
            sim = simulate(artifacts, gains, walk, SimOptions(feedforward=kind))
            took = time.perf_counter() - start
            err = np.abs(sim.x[:, :sim.q_d.shape[1]] - sim.q_d)
            worst, rms = float(err.max()), float(np.sqrt(np.mean(err ** 2)))
            base_walk = worst if base_walk is None else base_walk
            saturated = float(np.mean(np.any(sim.u != sim.u_raw, axis=1)) * (walk.t[-1] - walk.t[0]))
            walks.append((label, kind, sim.status, f"{worst:.4g}", f"{worst / base_walk:.2f}x", f"{rms:.4g}",
                          f"{float(np.abs(sim.u).max()):.3g}", f"{saturated:.3g}", f"{took:.1f}"))
            print(walks[-1], flush=True)
            start = time.perf_counter()
            r = funnel_along_walk(model, gains, artifacts, FunnelOptions(duration=args.ms / 1000, feedforward=kind),
                                  workers=args.workers).record
            took = time.perf_counter() - start
            ok = r["verdict"] == "certified"
            track = max(r["tracking_bound_max"]) if ok else None
            base_track = track if base_track is None else base_track
            heel, toe = r["cop_margin_min"] if ok else (None, None)
            funnels.append((label, kind, r["verdict"], f"{r['t0']:.3f}-{r['t1']:.3f}",
                            f"{track:.4g}" if ok else "-", f"{track / base_track:.2f}x" if ok and base_track else "-",
                            f"{max(r['simulated_error_max']):.4g}" if ok else "-",
                            f"{max(r['start_half_width']):.3g}" if ok else "-",
                            f"{max(r['voltage_max']):.3g}" if ok else "-",
                            f"{r['normal_force_min']:.1f}" if ok else "-",
                            f"{1e3 * heel:.1f} / {1e3 * toe:.1f}" if ok else "-", f"{took:.0f}"))
            print(funnels[-1], flush=True)
    run.write([
        Table("The chain walk (default walk, 10 s, hybridwalk.walk.sim) with each feedforward",
              ("gains", "feedforward", "status", "largest |q - q_d| (rad)", "against the first feedforward",
               "RMS |q - q_d| (rad)", "largest |u| (V)", "saturated (s)", "time (s)"), walks,
              notes=("|q - q_d| over the six physical joints and every 1 ms sample; saturated: the time any drive's "
                     "voltage was clamped by the runtime (the simulator's 100 V clamp, no drive limits).",)),
        Table(f"The funnel over {args.ms:g} ms from 0.1 s into the middle RSS phase of each walk (sampled law, fitted "
              f"box 2e-3, decay 2, {args.workers} processes)",
              ("gains", "feedforward", "verdict", "stretch (s)", "largest certified tracking bound (rad)",
               "against the first feedforward", "chain walk's largest error there (rad)",
               "largest start half-width (rad)", "largest |u| (V)", "smallest F_z (N)", "CoP margin heel / toe (mm)",
               "time (s)"), funnels,
              notes=("Each funnel starts from its own walk's state (the feedforward moves the switches, so the "
                     "stretches differ); the tracking bound is the funnel plus the nominal's lag behind the reference, "
                     "proved for solutions from the start set over that stretch only.",))])


if __name__ == "__main__":
    main()
