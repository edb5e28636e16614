"""COMAN's right support through its switch to DS: the certified funnel across the reset (issue 14).

    python benchmarks/study_through.py [--at 0.888] [--ms 232] [--radius 2.5e-5] [--ds-radius 7e-4]
                                       [--ds-ms 200] [--ds-per-ms 4] [--ds-starts each]
                                       [--baseline 10 6e-4] [--count 50]

:func:`hybridwalk.tube_switch.funnel_through_switch`: the right-support funnel of
:func:`hybridwalk.tubes.walk_stretch` (``--at`` s into the middle RSS phase, ``--ms`` ms, the walk's
sampled controller, fitted box ``--radius``) with its certified switching window to DS; the DS
funnels (box ``--ds-radius``, ``--ds-per-ms`` windows per ms, to ``--ds-ms`` ms after the window
opens; ``--ds-starts each``: one from every switching instant, ``window``: one from the window's
first instant) from the reset image
of the RSS nominal (the legs averaged, the swing foot welded where it is: the span in the state);
at every switching instant the rigorous ratio of the reset image of the RSS ellipsoid to the DS
ellipsoid (at most 1: inside); and the window in which the FSM leaves DS, from the filtered forces
each switching instant leaves (:func:`hybridwalk.tube.guards.ds_exit_window`). 2 processes. The
proof is run a second time with the DS funnels of ``--baseline`` (their windows per ms and box;
the finer windows of the first certified configuration), its time beside the first's.

Beside the proof, ``--count`` solutions from random points of the RSS start set are run (RK4, the
law recomputed at every control instant) through the chain plant's force model and the FSM (filter
states drawn in the certified range, as ``study_switch.py``), reset into DS at their own switch (the
span their swing ankle has there), run on in DS with the DS law, and compared with the DS funnel of
their switching instant at its nodes: the worst |q - q_nom| / proved half-width (below 1: inside),
and the FSM run on the chain plant's lever rule (with its dwell, from each one's filter state at
its switch) until it leaves DS: its exit instant against the proved window of its switching instant.
A simulation can refute the certificate, it does not make one.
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
from hybridwalk.bounds.interval import Interval  # noqa: E402
from hybridwalk.model.chain import load_model  # noqa: E402
from hybridwalk.model.gains import load_gains  # noqa: E402
from hybridwalk.model.modes import SUPPORT  # noqa: E402
from hybridwalk.tube import funnel as fu  # noqa: E402
from hybridwalk.tube.closed_loop import ModeLoop  # noqa: E402
from hybridwalk.tube.nominal import rk4_step  # noqa: E402
from hybridwalk.bounds.spectral import matmul  # noqa: E402
from hybridwalk.tube.reset import deflection_reset, image_inside  # noqa: E402
from hybridwalk.tube.sampled import reference_at  # noqa: E402
from hybridwalk.tube_switch import DS_MODE, SwitchOptions, funnel_through_switch  # noqa: E402
from hybridwalk.tubes import FunnelOptions  # noqa: E402
from hybridwalk.walk.artifacts import open_artifacts  # noqa: E402
from study_switch import switches  # noqa: E402
from hybridwalk.walk.fsm import FsmOptions, fsm_step  # noqa: E402
from hybridwalk.walk.plant import foot_forces  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--at", type=float, default=0.888)
    ap.add_argument("--ms", type=int, default=232)
    ap.add_argument("--radius", type=float, default=2.5e-5)
    ap.add_argument("--ds-radius", type=float, default=7e-4)
    ap.add_argument("--ds-ms", type=int, default=200)
    ap.add_argument("--ds-per-ms", type=int, default=4)
    ap.add_argument("--ds-starts", choices=("each", "window"), default="each")
    ap.add_argument("--baseline", type=float, nargs=2, default=(10, 6e-4), metavar=("PER_MS", "RADIUS"),
                    help="a second proof with the DS funnels' windows per ms and box (the timing's baseline; 0 0: none)")
    ap.add_argument("--count", type=int, default=50)
    args = ap.parse_args()
    run = Run("study_through", ("numpy", "casadi", "scipy"))
    model = load_model("coman")
    artifacts = open_artifacts(model, ROOT / "derivations" / "coman")
    gains = load_gains(None, model)
    configs = [(args.ds_per_ms, args.ds_radius)] + ([(int(args.baseline[0]), args.baseline[1])] if args.baseline[0] else [])
    rows, runs = [], []
    for per_ms, radius in configs:
        options = SwitchOptions(stretch=FunnelOptions(at=args.at, duration=args.ms / 1000, radius=args.radius),
                                ds_duration=args.ds_ms / 1000, ds_radius=radius, ds_starts=args.ds_starts, ds_per_ms=per_ms)
        start = time.perf_counter()
        runs.append(funnel_through_switch(model, gains, artifacts, options, workers=2))
        rows.append(_proof_row(runs[-1], per_ms, radius, time.perf_counter() - start))
    result = runs[0]
    r = result.record
    ratios = [v for v in r.get("containment_ratio", []) if v is not None]
    base = float(rows[0][-1]) / float(rows[-1][-1])
    proof = Table(f"The right support through its switch to DS (shipped gains, sampled law; RSS box {args.radius:g}, "
                  f"DS funnels from {'each switching instant' if args.ds_starts == 'each' else 'the window'} to "
                  f"{args.ds_ms} ms after the window opens; 2 processes; the last row the baseline)",
                  ("DS windows per ms", "DS box", "RSS stretch (s)", "RSS verdict", "RSS largest half-width (rad)",
                   "switching window (s)", "span (mm)", "DS funnels", "DS certified", "DS largest half-width (rad)",
                   "largest containment ratio", "exit (s)", "smallest DS normal force (N)", "smallest ZMP margin (mm)",
                   "verdict", "time (s)"), rows,
                  notes=(r["claim"],) + (("Containment ratio per switching instant: " + ", ".join(
                      f"{t:.3f} s {v:.3g}" for t, v in zip(r["switch_t"], ratios)) + ".",) if ratios else ())
                  + ((f"Time against the baseline's, same run: {base:.2f}.",) if len(rows) > 1 else ()))
    tables = [proof]
    if r["verdict"] == "certified" and len(result.ds) > 1:
        tables.append(merged(result, model, gains))
    if r["verdict"] == "certified" and args.count:
        tables.append(simulated(result, model, gains, artifacts, args.count))
    run.write(tables)


def _proof_row(result, per_ms: int, radius: float, took: float) -> tuple[str, ...]:
    """The proof table's row of one run of :func:`funnel_through_switch`."""
    r, single = result.record, result.single.record
    ratios = [v for v in r.get("containment_ratio", []) if v is not None]
    parts, ex = r.get("ds_funnels", []), r.get("exit") or {}
    fmt = lambda v, f=".3g": "-" if v is None else format(v, f)  # noqa: E731
    return (str(per_ms), f"{radius:g}", f"{single['t0']:.3f}-{single['t1']:.3f}", single["verdict"],
            fmt(max(single.get("half_width_max", [np.nan]))), f"{r['t_a']:.3f}-{r['t_b']:.3f}" if "t_a" in r else "-",
            f"{1e3 * r['span'][0]:.4g}-{1e3 * r['span'][1]:.4g}" if "span" in r else "-",
            str(len(parts)), str(sum(p["verdict"] == "certified" for p in parts)),
            fmt(max((max(p["half_width_max"]) for p in parts), default=None)), fmt(max(ratios, default=None)),
            f"{ex['earliest']:.3f}-{ex['latest']:.3f} to {ex['to'].upper()}" if ex.get("to") else "not proved",
            fmt(min((p["normal_force_min"] for p in parts), default=None), ".4g"),
            fmt(1e3 * min((min(p["zmp_margin_min"]) for p in parts), default=np.nan)), r["verdict"], f"{took:.0f}")


def merged(result, model, gains) -> Table:
    """Whether the DS funnels of the switching instants hold one another at their common end: the
    rigorous ratio of each one's set there (on the state and its held sample, the sampled law's
    metric at the last node) inside the set of the one from the chain walk's own switching instant
    (:func:`hybridwalk.tube.reset.image_inside` with the identity map and the nominals' offsets at
    the end and at the last sample before it). At most 1 for all: one DS funnel carries on for all."""
    ds = result.ds
    starts = [float(d.nominal.t[0]) for d in ds]
    walk_t = result.record.get("switch_walk")
    m = starts.index(walk_t) if walk_t in starts else len(ds) // 2
    target = ds[m]
    _, Ti = fu.deflection_scaling(model.mode(DS_MODE), gains.mode(DS_MODE), constants=1)
    t_end = float(target.nominal.t[-1])
    t_s = float(target.reference.t[np.searchsorted(target.reference.t, t_end - 1e-9) - 1])   # the last sample before it
    rows = []
    for d in ds:
        c = []
        for t in (t_end, t_s):
            k, km = int(np.flatnonzero(d.nominal.t == t)[0]), int(np.flatnonzero(target.nominal.t == t)[0])
            c.append(matmul(Ti, (Interval.of(d.nominal.x[k]) - Interval.of(target.nominal.x[km]))[:, None])[:, 0])
        offset = Interval(np.concatenate([v.lo for v in c]), np.concatenate([v.hi for v in c]))
        ratio = image_inside(d.funnel.metric[-1], float(d.funnel.rho[-1]), offset, Interval.of(np.eye(len(offset.lo))),
                             target.funnel.metric[-1], float(target.funnel.rho[-1]))
        rows.append((f"{starts[ds.index(d)]:.3f}", f"{ratio:.3g}"))
    return Table(f"The DS funnels at their common end ({t_end:.3f} s) inside the one from {starts[m]:.3f} s "
                 "(rigorous ratio; at most 1: inside)", ("DS funnel from (s)", "ratio"), rows)


def simulated(result, model, gains, artifacts, count: int) -> Table:
    """Solutions from the RSS start set through the FSM, the reset and the DS funnel of their
    switching instant (module docstring)."""
    rec = result.single.record
    name = rec["mode"]
    rss = ModeLoop(artifacts, model.mode(name), gains.mode(name))
    R, sign = deflection_reset(model, name, DS_MODE), (1.0 if SUPPORT[name] == "right" else -1.0)
    start = time.perf_counter()
    entering = {i: (t, np.append(R @ y, sign * float(rss.swing_ankle(Interval.of(y[:, None])).mid_rad()[0][0])), fsm)
                for i, (t, target, y, fsm) in enumerate(switches(rec, model, gains, artifacts, count)) if target == DS_MODE}
    worst, outside, starts = 0.0, 0, [float(d.nominal.t[0]) for d in result.ds]
    loop = ModeLoop(artifacts, model.mode(DS_MODE), gains.mode(DS_MODE), None, "none", tuple(result.record["span"]),
                    span_in_state=True)
    exits = result.record["exits"]
    dwell = next((e["dwell"] for e in exits if e is not None), None)
    fsm_ds = None if dwell is None else FsmOptions(F_high=rec["fsm"]["switch"]["F_high"], F_low=rec["fsm"]["F_low"],
                                                   dwell=dwell, filter_tau=rec["fsm"]["filter_tau"])
    left_after: list[tuple[float, str, tuple | None]] = []        # (exit instant, target, its DS funnel's window)
    for t in sorted({t for t, _, _ in entering.values()}):            # the solutions switching at t, together
        y = np.stack([v for s, v, _ in entering.values() if s == t], axis=1)
        states = [st for s, _, st in entering.values() if s == t]
        i_ds = starts.index(t) if t in starts else 0                 # a "window" run: its one DS funnel
        d, e = result.ds[i_ds], exits[result.record["switch_t"].index(t)]
        nominal, F = d.nominal, d.funnel
        control = np.isin(nominal.t, d.reference.t)
        out_at: list[tuple[float, str] | None] = [None] * len(states)
        for kk in range(int(np.flatnonzero(nominal.t == t)[0]), len(nominal.t) - 1):
            if control[kk]:                                         # a 1 ms control instant: sample the law
                qd = reference_at(d.reference, nominal.t[kk])
                u = loop.voltage(y, np.repeat(qd[:, None], y.shape[1], axis=1))
                if nominal.t[kk] > t and fsm_ds is not None:         # the FSM on the chain plant's lever rule
                    r, p = loop.support_reaction(y)
                    for j, st in enumerate(states):
                        if st.mode != DS_MODE:
                            continue
                        span = float(y[loop.core, j])
                        F_L, F_R = foot_forces(float(r[1, j]), float(p[j]), 0.5 * span, -0.5 * span)
                        states[j] = fsm_step(st, F_L, F_R, float(nominal.t[kk]), fsm_ds)
                        if states[j].mode != DS_MODE:
                            out_at[j] = (float(nominal.t[kk]), states[j].mode)
            y = rk4_step(lambda _t, v: loop.rhs_held(v, u), 0.0, y, nominal.t[kk + 1] - nominal.t[kk])
            ratio = (np.abs(y[:3] - nominal.x[kk + 1][:3, None]) / F.half_widths[kk][:3, None]).max(axis=0)
            live = np.array([o is None for o in out_at])             # in DS still: the funnel is about those
            worst = max(worst, float(ratio[live].max(initial=0.0)))
            outside += int(np.sum(ratio[live] > 1.0))
        window = None if e is None or e["to"] is None else (e["earliest"], e["latest"], e["to"])
        left_after += [(np.nan, DS_MODE, window) if o is None else (*o, window) for o in out_at]
    took = time.perf_counter() - start
    proved = [x for x in left_after if x[2] is not None]
    inside = sum(x[2][0] <= x[0] <= x[2][1] and x[1] == x[2][2] for x in proved)
    left = [x[0] for x in left_after if x[1] != DS_MODE]
    return Table("Solutions from the RSS start set through the FSM, the reset and the DS funnel of their switching "
                 "instant (simulated)",
                 ("solutions", "switched to DS", "switching instants (s)", "worst |q - q_nom| / half-width in DS",
                  "solution-nodes outside", "left DS", "exit instants (s)", "inside their proved exit window", "time (s)"),
                 [(str(count), str(len(entering)),
                   f"{min(t for t, _, _ in entering.values()):.3f}-{max(t for t, _, _ in entering.values()):.3f}"
                   if entering else "-",
                   f"{worst:.3g}", str(outside), str(len(left)),
                   f"{min(left):.3f}-{max(left):.3f}" if left else "-",
                   f"{inside}/{len(proved)}" if proved else "- (no exit proved)", f"{took:.0f}")],
                 notes=("Filter states drawn uniformly in the certified range; RK4 with 4 steps per window in RSS and "
                        "one per DS window in DS, the law recomputed from each solution's own state at every control instant; "
                        "the span each one welds is its swing ankle's x at its switch. In DS the FSM (with its dwell, "
                        "from the filter state each solution switched with) runs on the chain plant's lever rule "
                        "(hybridwalk.walk.plant.foot_forces) at the DS model's zero-moment point and span; a solution "
                        "is compared with its DS funnel until it leaves DS.",))


if __name__ == "__main__":
    main()
