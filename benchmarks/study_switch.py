"""The end of COMAN's right support: the funnel up to the FSM's switch to DS and the certified
switching window (issue 14, item 3). A measurement beside a certificate, not the report's.

    python benchmarks/study_switch.py [--stretches 0.888:232:200,0.102:1018:50,0.888:232:50:lss] [--radius 2.5e-4]

Each stretch at:ms:count[:mode] (:func:`hybridwalk.tubes.walk_stretch`) starts ``at`` s into the
middle phase of ``mode`` (default rss) of the default walk (right support: 5.312 s + 0.888 s =
6.200 s, its last 200 ms; 5.312 s + 0.102 s = 5.414 s, the whole phase from the FSM's dwell on;
the left support's last 200 ms, 4.950 s) and runs ``ms`` ms, past the chain
walk's own switch to DS (6.400 s; a stretch may reach 50 ms past it,
:data:`hybridwalk.tubes.SWITCH_REACH`), with the walk's sampled controller and the fitted box of
largest half-width ``--radius``, in 2 processes. The record's ``fsm["switch"]``
(:func:`hybridwalk.tube.guards.switch_window`) is the window of control instants in which every
solution in the funnel leaves RSS for DS, from the support foot's force bounds over the windows'
boxes (the chain plant's lever rule within its 5 mm band) and the FSM's filter.

Beside the proof, ``count`` solutions from random points of the start set (RK4 with the sampled
law, :func:`hybridwalk.tubes.funnel_solutions`) are run through the chain plant's own force model
(:class:`hybridwalk.walk.plant.Plant`, ``sense``) and the walk's FSM (:func:`hybridwalk.walk.fsm.fsm_step`)
from filter states drawn in the range the window is certified for: the instants at which they
switch, against the window (a simulation can refute the window, it cannot make it).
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
from hybridwalk.model.modes import SUPPORT, embedding  # noqa: E402
from hybridwalk.tube.closed_loop import from_deflections  # noqa: E402
from hybridwalk.tubes import FunnelOptions, funnel_along_walk, funnel_solutions  # noqa: E402
from hybridwalk.walk.artifacts import open_artifacts  # noqa: E402
from hybridwalk.walk.fsm import FsmOptions, FsmState, fsm_step  # noqa: E402
from hybridwalk.walk.plant import Plant  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stretches", default="0.888:232:200,0.102:1018:50,0.888:232:50:lss",
                    help="at (s):duration (ms):simulated solutions[:mode, default rss], comma-separated")
    ap.add_argument("--radius", type=float, default=2.5e-4)
    args = ap.parse_args()
    run = Run("study_switch", ("numpy", "casadi", "scipy"))
    model = load_model("coman")
    artifacts = open_artifacts(model, ROOT / "derivations" / "coman")
    gains = load_gains(None, model)
    fmt = lambda v: "-" if v is None else f"{v:.3f}"  # noqa: E731
    rows, claims, sims = [], [], []
    for item in args.stretches.split(","):
        at, ms, count, *rest = item.split(":")
        mode = rest[0] if rest else "rss"
        options = FunnelOptions(mode=mode, at=float(at), duration=int(ms) / 1000, radius=args.radius)
        start = time.perf_counter()
        rec = funnel_along_walk(model, gains, artifacts, options, workers=2).record
        took = time.perf_counter() - start
        sw = rec["fsm"]["switch"]
        ok = rec["verdict"] == "certified"
        rows.append((f"{mode.upper()} {rec['t0']:.3f}-{rec['t1']:.3f}", str(rec["windows"]), rec["verdict"],
                     f"{max(rec['start_half_width']):.3g}" if ok else "-", f"{max(rec['half_width_max']):.3g}" if ok else "-",
                     fmt(sw["clear_until"]), fmt(sw["earliest"]), fmt(sw["latest"]), sw["to"] or "not proved",
                     fmt(rec.get("switch_walk")), f"{took:.0f}"))
        claims.append(f"{mode.upper()} {rec['t0']:.3f}-{rec['t1']:.3f} s: {rec['claim']}")
        print(rows[-1], flush=True)
        if ok:
            sims.append(simulated(rec, model, gains, artifacts, int(count), sw))
    proof = Table(f"The funnel up to and past the chain walk's switch to DS (shipped gains, sampled law, fitted box "
                  f"{args.radius:g}, 2 processes) and its switching window",
                  ("stretch (s)", "windows", "verdict", "largest start half-width (rad)", "largest funnel half-width (rad)",
                   "swing sole clear until (s)", "no switch before (s)", "switched by (s)", "to",
                   "chain walk's switch (s)", "time (s)"), rows, notes=tuple(claims))
    run.write([proof, Table("Solutions from each start set through the chain plant's forces and the FSM (simulated)",
                            SIM_COLUMNS, sims, notes=SIM_NOTES)])


SIM_COLUMNS = ("stretch (s)", "solutions", "switched (by the clear instants' end)", "to", "earliest switch (s)",
               "latest switch (s)", "inside the certified window", "time (s)")
SIM_NOTES = ("Filter states drawn uniformly in the certified range; RK4 with 4 steps per window and the law recomputed "
             "from each solution's own state at every control instant; the FSM's dwell taken as satisfied (the window "
             "assumes the mode entered at least the dwell before the stretch).",)


def simulated(rec: dict, model, gains, artifacts, count: int, sw: dict) -> tuple[str, ...]:
    """The FSM on the chain plant's forces along ``count`` solutions from the start set
    (:func:`switches`): when they switch, against the window."""
    name = rec["mode"]
    start = time.perf_counter()
    switched = [(t, target) for t, target, _, _ in switches(rec, model, gains, artifacts, count)]
    took = time.perf_counter() - start
    times = np.array([t for t, _ in switched])
    done = np.isfinite(times)
    inside = done & (times >= (sw["earliest"] or np.inf)) & (times <= (sw["latest"] or -np.inf))
    targets = sorted({m for _, m in switched if m})
    return (f"{name.upper()} {rec['t0']:.3f}-{rec['t1']:.3f}", str(count), str(int(done.sum())), ", ".join(targets) or "-",
            f"{times[done].min():.3f}" if done.any() else "-", f"{times[done].max():.3f}" if done.any() else "-",
            f"{int(inside.sum())} of {count}", f"{took:.0f}")


def switches(rec: dict, model, gains, artifacts, count: int) -> list[tuple[float, str, np.ndarray | None, FsmState]]:
    """(switch instant, target mode, state y at it, the FSM's state after it) of ``count`` solutions from a certified record's
    start set (:func:`hybridwalk.tubes.funnel_solutions`, RK4 with 4 steps per window) run through
    the chain plant's force model and the FSM at the control instants up to the window's clear
    instants, from filter states drawn uniformly in [F_low, F0_max] (support) and [0, F0_max]
    (swing), the dwell taken as satisfied; (nan, "", None, its FSM state at the start) for one that does not switch."""
    fsm, sw, name = rec["fsm"], rec["fsm"]["switch"], rec["mode"]
    mode = model.mode(name)
    S, E = np.asarray(mode.S, float), embedding(model, name)
    sim_fsm = FsmOptions(F_high=sw["F_high"], F_low=fsm["F_low"], dwell=0.0, filter_tau=fsm["filter_tau"])
    rng = np.random.default_rng(0)
    swing0, support0 = rng.uniform(0, sw["F0_max"], count), rng.uniform(fsm["F_low"], sw["F0_max"], count)
    left = SUPPORT[name] == "left"                              # the FSM's filter holds (F_L, F_R)
    states = [FsmState(name, 0.0, float(b if left else a), float(a if left else b), fsm["t_before"])
              for a, b in zip(swing0, support0)]
    nodes, ref = np.asarray(rec["check"]["t"]), np.asarray(rec["check"]["reference"]["t"])
    plant = Plant(artifacts)
    out: list[tuple[float, str, np.ndarray | None, FsmState]] = [(np.nan, "", None, st) for st in states]
    for k, y in funnel_solutions(rec, model, gains.mode(name), artifacts, count=count, substeps=4, seed=5):
        t = nodes[k + 1]
        if t not in ref or t > sw["clear_until"]:
            continue
        for i, col in enumerate(from_deflections(y.T, S) @ E.T):
            if states[i].mode != name:
                continue
            f = np.asarray(plant.sense[name](col, np.zeros(2))[1]).ravel()
            states[i] = fsm_step(states[i], float(f[0]), float(f[1]), float(t), sim_fsm)
            if states[i].mode != name:
                out[i] = (float(t), states[i].mode, y[:, i].copy(), states[i])
    return out


if __name__ == "__main__":
    main()
