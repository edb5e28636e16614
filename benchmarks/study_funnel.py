"""The rigorous funnel (hybridwalk.tube.funnel) on COMAN's right support for several box sizes:
what closes and what does not (issue 14). A measurement, not a certificate.

    python benchmarks/study_funnel.py [--at 0.1] [--ms 20] [--per-ms 10] [--radii 1e-4,3e-4,1e-3,2e-3,5e-3]
                                      [--decay 2] [--defect-pieces 4] [--law sampled]
                                      [--phase [--phase-runs continuous:2e-3,sampled:5e-4,sampled:2e-3:ds]]

The stretch is the one ``hybridwalk tube`` checks (:func:`hybridwalk.tubes.walk_stretch`): the
RSS mode chain (support foot held) with the paper's PDD law and gravity compensation at the
planned reference, from the chain walk's state ``--at`` s into its middle right-support phase,
for ``--ms`` ms, in windows of 1/``--per-ms`` ms; the metric from the backward Lyapunov DE with
decay ``--decay``. For each box half-width r, uniform (every scaled coordinate) and fitted to the
metric (r the largest, :func:`hybridwalk.tube.funnel.box_radius`), with the law continuous in
time (the enclosures' tightness does not depend on the law):

* the rate bound c (1/s, max over windows), rigorous (:func:`hybridwalk.tube.funnel.window_bounds`),
  against the largest rate sampled at 10 random points of each of 20 windows' boxes
  (:func:`hybridwalk.tube.funnel.sampled_rate`);
* the defect bound (metric units per s, max over windows), rigorous, against the defect sampled at
  5 points of each of those windows;
* the half-width factor (max of sqrt((P^-1)_ii)), the funnel's verdict from its largest start
  set and its largest link-angle half-width, and the steady-state gap: the defect bound times the
  half-width factor over -c, divided by r (the funnel's equilibrium against the box; below 1 the
  funnel would close for a stretch of any length, with a contracting c).

Then the same stretch's funnel (box ``--radius`` of FunnelOptions, the ``--law``: by default the
walk's sampled controller) for each gain set of :func:`hybridwalk.tube.gain_sets.gain_sets`: the
shipped gains, the shipped gains with K1 the uniform value that gives the paper's Table II
lambda_min(T) (K2 and K3 are not implied by the paper), the committed retuned (switched), robust
and tube-synthesised gains (each when its file is in certificates/coman); and with ``--phase`` the funnel over
nearly the whole middle phase of a mode (from 2 ms after it starts to 10 ms before it ends, for
each law, box and mode of ``--phase-runs``: by default the right support with the continuous law
and the box 2e-3 and with the walk's sampled controller and the box 5e-4, and the double support
(both feet welded, :class:`hybridwalk.tube.closed_loop.ModeLoop`) with the sampled controller and
the box 2e-3), in 2 processes.
"""

from __future__ import annotations

import argparse
import dataclasses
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
from hybridwalk.tube.gain_sets import gain_sets  # noqa: E402
from hybridwalk.tubes import FunnelOptions, funnel_along_walk, simulate_in_funnel, walk_stretch  # noqa: E402
from hybridwalk.walk.artifacts import open_artifacts  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--at", type=float, default=0.1)
    ap.add_argument("--ms", type=int, default=20)
    ap.add_argument("--per-ms", type=int, default=10)
    ap.add_argument("--radii", default="1e-4,3e-4,1e-3,2e-3,5e-3")
    ap.add_argument("--decay", type=float, default=2.0)
    ap.add_argument("--defect-pieces", type=int, default=4)
    ap.add_argument("--law", choices=("sampled", "continuous"), default="sampled",
                    help="the control law of the gain-set funnels (the box scan is the continuous law's)")
    ap.add_argument("--phase", action="store_true",
                    help="also the funnel over (nearly) the whole right-support phase (2 processes; 10-30 minutes)")
    ap.add_argument("--phase-runs", default="continuous:2e-3,sampled:5e-4,sampled:2e-3:ds",
                    help="the whole-phase funnels: law:box[:mode] (mode rss by default), comma-separated")
    args = ap.parse_args()
    run = Run("study_funnel", ("numpy", "casadi", "scipy"))
    model = load_model("coman")
    artifacts = open_artifacts(model, ROOT / "derivations" / "coman")
    options = FunnelOptions(at=args.at, duration=args.ms / 1000, per_ms=args.per_ms, decay=args.decay,
                            defect_pieces=args.defect_pieces, law="continuous")
    st = walk_stretch(model, load_gains(None, model), artifacts, options)
    loop, reference, nominal, T, Ti = st.loop, st.reference, st.nominal, st.T, st.Ti
    P = fu.metric_along(loop, nominal, T, Ti, args.decay)
    K, h = len(nominal.t) - 1, np.diff(nominal.t)
    probe = np.linspace(0, K - 1, 20).astype(int)
    rng = np.random.default_rng(0)
    true_defect = _sampled_defect(loop, nominal, P, Ti, probe, rng)
    rows = []
    for r, shape in ((float(v), shape) for v in args.radii.split(",") for shape in fu.BOX_SHAPES[::-1]):
        radius = fu.box_radius(P, 24, r, shape)
        start = time.perf_counter()
        b = fu.stretch_bounds(loop, reference, nominal, T, Ti, P, radius, args.defect_pieces)
        took = time.perf_counter() - start
        F = fu.check_funnel(b, h, fu.largest_start(b, h), args.decay)
        sampled = float(fu.sampled_rate(loop, nominal, P, T, Ti, radius, probe, 10, rng).max())
        c = float(b.rate.max())
        gap = f"{float(b.defect.max()) * float(b.half_width.max()) / -c / r:.3g}" if c < 0 else "no contraction"
        start = f"{F.half_widths[0, :6].max():.3g}" if F.verdict == "certified" else "-"
        rows.append((f"{r:g} ({shape})", f"{c:+.3g}", f"{sampled:+.3g}", f"{float(b.defect.max()):.3g}", f"{true_defect:.3g}",
                     f"{float(b.half_width.max()):.3g}", F.verdict, start, gap, f"{1e3 * took / K:.1f}"))
        print(rows[-1], flush=True)
    tables = [scan_table(args, nominal, K, rows), gains_table(model, artifacts, dataclasses.replace(options, law=args.law)),
              simulation_table(model, artifacts, dataclasses.replace(options, law=args.law))]
    if args.phase:
        items = [item.split(":") for item in args.phase_runs.split(",")]
        runs = [(v[0], float(v[1]), v[2] if len(v) > 2 else "rss") for v in items]
        tables.append(phase_table(model, artifacts, options, st, runs))
    run.write(tables)


def scan_table(args, nominal, K: int, rows) -> Table:
    return (Table(f"COMAN RSS, {nominal.t[0]:.3f}-{nominal.t[-1]:.3f} s of the default walk, from the chain walk's state: "
                     f"{K} windows of {1 / args.per_ms:g} ms, decay {args.decay:g} 1/s (rigorous bounds against "
                     "sampled values)",
                     ("box half-width r (z; its shape)", "rate bound c (1/s)", "sampled rate (1/s)", "defect bound (metric/s)",
                      "sampled defect (metric/s)", "half-width factor", "funnel verdict",
                      "largest link-angle half-width (rad)", "steady-state gap (< 1: any length)",
                      "ms per window"),
                     rows, notes=("The continuous law. The rate bound is the centred form with the preconditioned "
                                  "second derivatives (hybridwalk.tube.closed_loop); the defect bound is Taylor's "
                                  "theorem about each sub-interval's midpoint, second order in the sub-interval "
                                  "(hybridwalk.tube.defect), in metric units (the sampled defect is sqrt(w^T P w) at 5 "
                                  "points of each of 20 windows). A funnel of any length needs c < 0 and a gap below 1.",)))


def gains_table(model, artifacts, options) -> Table:
    """The same stretch's funnel for each gain set of :func:`hybridwalk.tube.gain_sets.gain_sets`
    (the gain files of the committed certificates/coman)."""
    rows = []
    for gain_set in gain_sets(model, ROOT / "certificates" / "coman"):
        label = gain_set.label
        r = funnel_along_walk(model, gain_set.gains, artifacts, options).record
        ok = r["verdict"] == "certified"
        rows.append((label, r["verdict"], f"{max(r['start_half_width']):.3g}" if ok else "-",
                     f"{max(r['half_width_max']):.3g}" if ok else "-",
                     f"{max(r['tracking_bound_max']):.4g}" if ok else "-", f"{max(r['simulated_error_max']):.4g}",
                     f"{max(r['voltage_max']):.3g}", f"{r['rate_max']:+.3g}"))
        print(rows[-1], flush=True)
    return Table(f"The funnel over the same stretch for each gain set ({options.law} law, box {options.radius:g}, "
                 f"{options.per_ms} windows per ms, {options.defect_pieces} defect pieces)",
                 ("gains", "verdict", "largest start half-width (rad)", "largest funnel half-width (rad)",
                  "largest tracking bound (rad)", "chain walk's largest error (rad)", "largest |u| over the funnel (V)",
                  "rate bound (1/s)"), rows,
                 notes=("Each row: hybridwalk.tubes.funnel_along_walk with those gains (the chain walk simulated "
                        "with them too). The tracking bound holds for solutions starting in the start set only.",))


def simulation_table(model, artifacts, options, count: int = 200) -> Table:
    """``count`` solutions of the funnel's closed loop from its start set (half on the boundary),
    simulated (:func:`hybridwalk.tubes.simulate_in_funnel`): the largest ratio of each joint's
    distance from the nominal to the proved half-width; from the certified start set and from
    ones 2 and 10 times wider (not certified)."""
    gains = load_gains(None, model)
    r = funnel_along_walk(model, gains, artifacts, options).record
    rows = []
    for scale in (1.0, 2.0, 10.0):
        rec = dict(r, rho0=r["rho0"] * scale)
        start = time.perf_counter()
        worst = simulate_in_funnel(rec, model, gains.mode(options.mode), artifacts, count=count, substeps=5)
        rows.append((f"{scale:g}", "certified" if scale == 1.0 else "not certified",
                     *(f"{w:.3g}" for w in worst), "yes" if np.all(worst < 1) else "no",
                     f"{time.perf_counter() - start:.0f}"))
        print(rows[-1], flush=True)
    return Table(f"{count} simulated solutions from the start set of the {options.law} law's funnel "
                 f"({r['t0']:.3f}-{r['t1']:.3f} s, shipped gains): the largest distance from the nominal over the proved "
                 "half-width, per joint, at every node",
                 ("start set (x rho_0)", "start set", *r["joints"], "all inside", "time (s)"), rows,
                 notes=("RK4 with 5 steps per window; with the sampled law each solution's voltage is recomputed "
                        "from its own state at every 1 ms sample and held. Half the starts are on the start set's "
                        "boundary. A simulation beside the proof: the wider start sets are not covered by it, and "
                        "their solutions may leave.",))


def phase_table(model, artifacts, options, short, runs: list[tuple[str, float, str]]) -> Table:
    """The funnel from 2 ms after the middle phase of a mode starts to 10 ms before it ends, for
    each (law, box half-width, mode) of ``runs``."""
    rows, claims = [], []
    for law, radius, mode in runs:
        phases = [s for s in short.sim.segments() if s[0] == mode]
        _, a, b = phases[len(phases) // 2]              # the phase walk_stretch takes
        ms = int((b - a - 0.012) * 1000)
        o = dataclasses.replace(options, mode=mode, at=0.002, duration=ms / 1000, law=law, radius=radius)
        start = time.perf_counter()
        r = funnel_along_walk(model, load_gains(None, model), artifacts, o, workers=2).record
        took = time.perf_counter() - start
        ok = r["verdict"] == "certified"
        rows.append((mode.upper(), law, f"{radius:g}", f"{r['t0']:.3f}-{r['t1']:.3f}", str(r["windows"]), r["verdict"],
                     f"{max(r['start_half_width']):.3g}" if ok else "-", f"{max(r['half_width_max']):.3g}" if ok else "-",
                     f"{max(r['half_width_windows'][-1]):.3g}" if ok else "-",
                     f"{max(r['tracking_bound_max']):.4g}" if ok else "-",
                     f"{max(r['simulated_error_max']):.4g}" if "simulated_error_max" in r else "-",
                     f"{r['rate_max']:+.3g}" if r.get("rate_max") is not None else "-",
                     f"{max(r['voltage_max']):.3g}" if "voltage_max" in r else "-", f"{took:.0f}"))
        claims.append(f"{mode.upper()}, {law}, box {radius:g}: {r['claim']}")
        print(rows[-1], flush=True)
    return Table("The funnel over nearly the whole middle phase of a mode (shipped gains, 2 processes)",
                 ("mode", "law", "box", "stretch (s)", "windows", "verdict", "largest start half-width (rad)",
                  "largest funnel half-width (rad)", "funnel half-width in the last window (rad)", "largest tracking bound (rad)", "chain walk's largest error (rad)",
                  "rate bound (1/s)", "largest |u| (V)", "time (s)"), rows, notes=tuple(claims))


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
