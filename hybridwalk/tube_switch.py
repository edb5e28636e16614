"""Stage 9: a funnel through a switch of the walk (issue 14), single support into double support.

A single-support funnel that reaches its phase's end (:func:`hybridwalk.tubes.funnel_along_walk`)
proves, with the FSM's guards over it (:func:`hybridwalk.tube.guards.switch_window`), that every
solution in it switches to DS at a control instant t_j of a window [t_a, t_b]. Here the funnel is
continued through that switch:

1. **The feet.** The chain plant welds the swing foot where it is at the switch, so the DS model's
   span x_L - x_R is the swing ankle's x relative to the support ankle then (its sign by the
   support's side), enclosed over the single-support funnel's boxes at every t_j: the DS closed
   loop (:class:`hybridwalk.tube.closed_loop.ModeLoop`) is checked for every span in that hull.
2. **The DS funnel.** The DS nominal starts at t_a from the reset image of the single-support
   nominal (:func:`hybridwalk.tube.reset.deflection_reset`: the legs averaged, their difference
   and its rates lost), with the walk's sampled law in DS along the DS reference (the legs'
   average of the plan), for ``ds_duration`` s; its funnel as any other
   (:func:`hybridwalk.tube.funnel.funnel`, the largest start set that stays in the box).
3. **The switch.** At every t_j the reset image of the single-support ellipsoid (the state just
   sampled: z^T S_0(P_j) z <= rho_j^2, :func:`hybridwalk.tube.sampled.start_metric`) lies in the
   DS funnel's ellipsoid at t_j (:func:`hybridwalk.tube.reset.image_inside`, rigorous). A
   solution entering DS at t_j is then below the DS funnel's bound at t_j and stays below it
   (the bound holds from any node on: the comparison argument of :mod:`hybridwalk.tube.funnel`).
4. **The exit.** A solution switching at t_j enters DS with its filtered foot forces in the
   bounds the switching window's recursion gives at t_j (:func:`hybridwalk.tube.guards.switch_filters`:
   the support's below F_low, the guard having fired). Over the DS funnel from t_j the lever
   rule's forces are bounded at every control instant (:func:`hybridwalk.tube.guards.ds_guard_forces`),
   the filter is run on the bounds and the FSM's rows out of DS are evaluated on the boxes with
   its dwell (:func:`hybridwalk.tube.guards.ds_exit_window`): no row can fire before t_c, the row
   to the other single support must fire at t_d, and no other row can fire up to t_d. Then the
   solution leaves DS for that single support at a control instant in [t_c, t_d], inside the DS
   funnel until then.

**What a certified result proves**: for the chain plant's mode models (the support foot held in
single support; both feet welded in DS, the legs as their average), the walk's sampled law and
FSM, along the planned reference: every solution in the single-support funnel that meets the
switching window's premises (:func:`hybridwalk.tube.guards.switch_window`) switches to DS in
[t_a, t_b] and is then in the DS funnel of its switching instant; when every exit is proved
(``exit["to"]``), until it leaves DS for the other single support in the hull of the [t_c, t_d],
else until the funnel's end (the FSM's dwell holds DS for its 0.1 s after each switch). The single
support after the exit is not covered: the rear foot is still on the floor then, and the chain
plant's swing contact acts on it, which the mode model does not have.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from typing import Any

import numpy as np

from hybridwalk.bounds.interval import Interval, down, up
from hybridwalk.bounds.spectral import matmul
from hybridwalk.errors import OptionError
from hybridwalk.model.chain import Model
from hybridwalk.model.gains import Gains
from hybridwalk.model.modes import OTHER_SIDE, SUPPORT
from hybridwalk.records import as_lists
from hybridwalk.tube import funnel as fu
from hybridwalk.tube.closed_loop import ModeLoop
from hybridwalk.tube.guards import control_windows, ds_exit_window, ds_guard_forces, switch_filters, switch_proved
from hybridwalk.tube.nominal import HermiteNominal, reference_spline
from hybridwalk.tube.reset import deflection_reset, image_inside
from hybridwalk.tube.sampled import held_nominal, start_metric
from hybridwalk.tubes import MAX_WINDOWS, FunnelOptions, funnel_on_stretch, walk_stretch
from hybridwalk.walk.gait import default_walk
from hybridwalk.walk.kinematics import SS_MODE

__all__ = ["SwitchOptions", "SwitchRun", "DsFunnel", "funnel_through_switch", "switch_bytes", "DS_MODE", "SWITCH_FILE"]

DS_MODE = "ds"
#: What ``hybridwalk tube --through-switch`` writes: the record of :func:`funnel_through_switch`
#: (its verdict, claim, the switching window, span, containment ratios and the DS funnels' bounds;
#: not the metrics: it is re-verified by running it again, not from its own data).
SWITCH_FILE = "tube-switch.json"


def switch_bytes(record: dict[str, Any]) -> bytes:
    """tube-switch.json as written: JSON, keys sorted, no NaN (an unbounded ratio is null)."""
    return (json.dumps(record, indent=1, sort_keys=True, allow_nan=False) + "\n").encode()


@dataclass(frozen=True)
class SwitchOptions:
    """The single-support ``stretch`` (it must reach past its phase's end: the switching window
    needs it), and the DS funnels' end ``ds_duration`` (s after t_a), box ``ds_radius`` (largest
    half-width, the stretch's box shape), ``ds_decay`` (1/s) and ``ds_per_ms`` (windows per
    millisecond; at most :data:`hybridwalk.tubes.MAX_WINDOWS` windows per DS funnel); ``ds_starts``:
    "each", one DS funnel from every switching instant t_j (its nominal from the reset image of the
    single-support nominal there), or "window", one from t_a for all of them."""

    stretch: FunnelOptions = FunnelOptions(at=0.888, duration=0.232, radius=2.5e-5)
    ds_duration: float = 0.2
    ds_radius: float = 7e-4
    ds_decay: float = 2.0
    ds_starts: str = "each"
    ds_per_ms: int = 4

    def __post_init__(self) -> None:
        for name, v, lo, hi in (("ds_duration", self.ds_duration, 1e-3, 0.5), ("ds_radius", self.ds_radius, 1e-9, 0.1),
                                ("ds_decay", self.ds_decay, 0.0, 100.0)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or not lo <= v <= hi:
                raise OptionError(f"tube: {name} must be a number in [{lo:g}, {hi:g}], got {v!r}")
        if isinstance(self.ds_per_ms, bool) or not isinstance(self.ds_per_ms, int) or not 1 <= self.ds_per_ms <= 100:
            raise OptionError(f"tube: ds_per_ms must be an integer in [1, 100], got {self.ds_per_ms!r}")
        if round(self.ds_duration * 1000) * self.ds_per_ms > MAX_WINDOWS:
            raise OptionError(f"tube: {round(self.ds_duration * 1000) * self.ds_per_ms} windows per DS funnel "
                              f"(ds_duration x ds_per_ms) exceed the limit of {MAX_WINDOWS}")
        if self.ds_starts not in ("each", "window"):
            raise OptionError(f"tube: ds_starts must be 'each' or 'window', got {self.ds_starts!r}")
        if self.stretch.law != "sampled":
            raise OptionError("tube: a funnel through a switch is about the walk's sampled law (law 'sampled')")


@dataclass(frozen=True)
class DsFunnel:
    """One DS funnel of a switch: its nominal, reference (the walk's DS samples) and funnel."""

    nominal: HermiteNominal
    reference: HermiteNominal
    funnel: fu.Funnel


@dataclass(frozen=True)
class SwitchRun:
    """The single-support funnel and record (:class:`hybridwalk.tubes.FunnelRun`), the DS funnels
    (:class:`DsFunnel`) and the record of the switch (its
    ``verdict``, ``claim``, the span's hull, the DS funnels' and the containment ratio at every
    switching instant)."""

    single: Any
    ds: list
    record: dict[str, Any]


def funnel_through_switch(model: Model, gains: Gains, artifacts, options: SwitchOptions = SwitchOptions(), *,
                          workers: int = 1) -> SwitchRun:
    """The funnel through the switch of the module docstring."""
    o = options.stretch
    st = walk_stretch(model, gains, artifacts, o)
    run = funnel_on_stretch(model, st, o, workers=workers)
    rec: dict[str, Any] = {"kind": "funnel_switch", "mode": o.mode, "target": DS_MODE, "options": {
        "stretch": dict(o.__dict__)} | {k: v for k, v in dataclasses.asdict(options).items() if k != "stretch"}}
    fsm = run.record.get("fsm")
    if run.record["verdict"] != "certified" or not fsm or not switch_proved(fsm) or fsm["switch"].get("to") != DS_MODE:
        why = ("the single-support funnel is not certified" if run.record["verdict"] != "certified" else
               "no switch to DS is proved in the single-support stretch")
        return SwitchRun(run, [], rec | _refused(why))
    sw = fsm["switch"]
    t_a, t_b = float(sw["earliest"]), float(sw["latest"])
    nom_a = st.nominal
    at = np.flatnonzero(np.isin(nom_a.t, st.reference.t) & (nom_a.t >= t_a - 1e-12) & (nom_a.t <= t_b + 1e-12))
    d_a = len(st.T)
    r_a = fu.box_radius(run.funnel.metric, d_a, o.radius, o.box)
    X = Interval.of(nom_a.x[at].T) + matmul(st.T, Interval(np.repeat(-r_a[:, None], len(at), 1),
                                                             np.repeat(r_a[:, None], len(at), 1)))
    sign = 1.0 if SUPPORT[o.mode] == "right" else -1.0               # x_L - x_R: the swing foot is the left one in RSS
    spans = st.loop.swing_ankle(X) * sign                            # the span each t_j welds, over its box
    lo, hi = float(down(np.min(spans.lo))), float(up(np.max(spans.hi)))
    rec |= {"t_a": t_a, "t_b": t_b, "span": [lo, hi], "switch_walk": run.record.get("switch_walk")}
    # the DS funnels: from t_a (``ds_starts="window"``) or from each t_j, their nominals from the
    # reset image of the single-support nominal there, to t_a + ds_duration
    walk = default_walk(artifacts)
    dt = float(walk.t[1] - walk.t[0])
    i_end = int(np.searchsorted(walk.t, t_a - 1e-9)) + round(options.ds_duration / dt)
    if i_end + 3 > len(walk.t):
        return SwitchRun(run, [], rec | _refused("the DS stretch runs past the walk's end"))
    if walk.t[i_end] <= t_b:
        return SwitchRun(run, [], rec | _refused(f"the DS funnels end at {walk.t[i_end]:.3f} s, not past the switching "
                                                 f"window's end {t_b:.3f} s (a longer ds_duration)"))
    mode, mg = model.mode(DS_MODE), gains.mode(DS_MODE)
    T, Ti = fu.deflection_scaling(mode, mg, constants=1)
    R = deflection_reset(model, o.mode, DS_MODE)
    Jspan = st.loop.swing_ankle_jacobian(X) * sign                   # (switches, dim_a)
    point = st.loop.swing_ankle(Interval.of(nom_a.x[at].T)) * sign
    target, left_support, dwell = SS_MODE[OTHER_SIDE[SUPPORT[o.mode]]], SUPPORT[o.mode] == "left", float(st.sim.fsm.dwell)
    _, entry_t, support_f, swing_f = switch_filters(fsm, run.funnel.bounds, nom_a, st.reference)
    left_f, right_f = (support_f, swing_f) if left_support else (swing_f, support_f)    # filtered, entering DS
    exits: list[dict[str, Any] | None] = [None] * len(at)
    groups = [list(range(len(at)))] if options.ds_starts == "window" else [[i] for i in range(len(at))]
    funnels, ratios, parts = [], np.full(len(at), np.inf), []
    for group in groups:
        j0 = at[group[0]]
        i0 = int(np.searchsorted(walk.t, nom_a.t[j0] - 1e-9))
        reference = reference_spline(walk, DS_MODE, i0, i_end)
        loop = ModeLoop(artifacts, mode, mg, reference, o.feedforward, (lo, hi), span_in_state=True)
        nodes = fu.refined_nodes(reference, 2, 2 + i_end - i0, options.ds_per_ms)
        samples = np.isin(nodes, reference.t)
        start = np.append(R @ nom_a.x[j0], float(point.mid_rad()[0][group[0]]))
        nominal = held_nominal(loop, reference, start, nodes, samples)
        try:
            F = fu.funnel(loop, reference, nominal, T, Ti, options.ds_radius, options.ds_decay,
                          defect_pieces=o.defect_pieces, workers=workers, samples=samples, box=o.box,
                          jump_weight=o.jump_weight)
        except ValueError as exc:
            return SwitchRun(run, funnels, rec | _refused(f"no DS funnel from {nom_a.t[j0]:.3f} s: {exc}"))
        funnels.append(DsFunnel(nominal, reference, F))
        b = F.bounds
        parts.append({"t0": float(nominal.t[0]), "t1": float(nominal.t[-1]), "verdict": F.verdict,
                      "message": F.message, "rho0": F.rho0,
                      "half_width_max": as_lists(F.half_widths.max(axis=0)[:len(mode.links)]),
                      "normal_force_min": float(b.normal_force.min()), "friction_needed_max": float(b.friction.max()),
                      "zmp_margin_min": as_lists(b.cop_margin.min(axis=0)), "voltage_max": float(b.voltage.max())})
        if F.verdict != "certified":
            continue
        t_ctrl, left, right = _ds_forces(loop, F, nominal, reference, T, Ti)
        for i in group:                                                  # the exit from DS, entered at t_j
            t_j = float(nom_a.t[at[i]])
            e, after = int(np.flatnonzero(entry_t == t_j)[0]), t_ctrl > t_j + 1e-12
            exits[i] = ds_exit_window(t_ctrl[after], left[after], right[after], since=t_j, dwell=dwell,
                                      F_high=sw["F_high"], F_low=fsm["F_low"], filter_tau=fsm["filter_tau"],
                                      left0=(float(left_f.lo[e]), float(left_f.hi[e])),
                                      right0=(float(right_f.lo[e]), float(right_f.hi[e])), target=target)
        # the switch: the image of the single-support ellipsoid under the reset g(y) = (R y, span(y)),
        # in its mean-value form over the box at t_j, inside the DS ellipsoid at t_j
        for i in group:
            j = at[i]
            k = int(np.flatnonzero(nominal.t == nom_a.t[j])[0])       # both on the walk's 1 ms samples
            g = _stacked_rows(matmul(R, nom_a.x[j][:, None])[:, 0], point[i:i + 1])
            c = matmul(Ti, (g - Interval.of(nominal.x[k]))[:, None])[:, 0]
            Jg = Interval(np.vstack([R, Jspan.lo[i:i + 1]]), np.vstack([R, Jspan.hi[i:i + 1]]))
            ratios[i] = image_inside(start_metric(run.funnel.metric[j]), float(run.funnel.rho[j]), c,
                                     matmul(Ti, matmul(Jg, st.T)), start_metric(F.metric[k]), float(F.rho[k]))
    rec |= {"switch_t": as_lists(nom_a.t[at]), "containment_ratio": [float(v) if np.isfinite(v) else None for v in ratios],
            "ds_funnels": parts, "exits": exits, "ds_joints": [link.joint for link in mode.links],
            "exit": _exit_summary(exits, target, next((float(s.t) for s in st.sim.switches
                                                      if s.source == DS_MODE and s.t > t_a), None))}
    failed = [p["t0"] for p in parts if p["verdict"] != "certified"]
    if failed:
        return SwitchRun(run, funnels, rec | _refused(f"the DS funnel from {failed[0]:.3f} s is not certified"))
    worst, t_end = float(ratios.max()), float(walk.t[i_end])
    if worst > 1.0:
        return SwitchRun(run, funnels, rec | _refused(
            f"the reset image of the {o.mode.upper()} funnel is not proved inside the DS funnel at every switching "
            f"instant (the largest ratio is {worst:.3g} > 1)"))
    half = max(max(p["half_width_max"]) for p in parts)
    held_until = min(t_a + dwell, t_end)
    staying = (f"until it leaves DS for {target.upper()} at a control instant between {rec['exit']['earliest']:.3f} and "
               f"{rec['exit']['latest']:.3f} s (the FSM's guards with its dwell over the DS funnels, from the filtered "
               f"foot forces the switching window's premises allow at its switching instant)" if rec["exit"]["to"] else
               f"until {t_end:.3f} s; DS is held by the FSM's dwell until {held_until:.3f} s at least")
    uncovered = ("Not covered: the " + target.upper() + " phase after it (the rear foot, loaded, then pushes on the "
                 "floor through the chain plant's swing contact, which the mode model does not have), the rest of the gait"
                 if rec["exit"]["to"] else f"Not covered: the switch out of DS ({rec['exit']['why']}), the rest of the gait")
    fz, fr = min(p["normal_force_min"] for p in parts), max(p["friction_needed_max"] for p in parts)
    heel, toe = (min(p["zmp_margin_min"][i] for p in parts) for i in (0, 1))
    u = max(p["voltage_max"] for p in parts)
    over = (f"; over every DS funnel the voltage as the law gives it is at most {u:.3g} V, the feet's total normal "
            f"force at least {fz:.4g} N, their |F_x| / F_z at most {fr:.3g} and the chain plant's zero-moment point at "
            f"least {1e3 * heel:.3g} mm from the rear heel and {1e3 * toe:.3g} mm from the front toe" if min(fz, heel, toe) > 0
            else "; the feet's contact is not proved over every DS funnel")
    rec |= {"verdict": "certified", "message": f"through the switch (largest containment ratio {worst:.3g})",
            "claim": (f"For the chain plant's mode models of {model.name} ({o.mode.upper()}: support foot held; DS: both "
                      f"feet welded, x_L - x_R from {1e3 * lo:.4g} to {1e3 * hi:.4g} mm, the legs moving as their average) with the "
                      "walk's sampled PDD law and FSM, along the planned reference: every solution in the "
                      f"{o.mode.upper()} funnel from {run.record['t0']:.3f} s that meets the switching window's premises "
                      f"switches to DS at a control instant between {t_a:.3f} and {t_b:.3f} s and is then, after the "
                      f"reset (the legs averaged, their difference's rates lost), in "
                      + ("the DS funnel" if len(parts) == 1 else "the DS funnel of its switching instant")
                      + f" (link-angle half-widths up to {half:.3g} rad) {staying}{over}. {uncovered}, the physical "
                      "plants' contacts.")}
    return SwitchRun(run, funnels, rec)


def _ds_forces(loop: ModeLoop, F: fu.Funnel, nominal: HermiteNominal, reference: HermiteNominal, T: np.ndarray,
               Ti: np.ndarray) -> tuple[np.ndarray, Interval, Interval]:
    """(the control instants, F_L, F_R there) over a DS funnel: the lever rule's forces
    (:func:`hybridwalk.tube.guards.ds_guard_forces`) over the boxes of the funnel's proved
    half-widths in the windows starting at the control instants (:func:`hybridwalk.tube.funnel.window_boxes`),
    not over the box it was checked in: the zero-moment point is sensitive to the accelerations,
    and the funnel is much thinner than its box early on."""
    at = control_windows(nominal, reference)
    X = fu.window_boxes(nominal, T, Ti, F.half_widths[at].T, at)[0]
    reaction, cop = loop.support_reaction(X)
    return (nominal.t[at], *ds_guard_forces(reaction[1], loop.lever_share(X, reaction, cop)))


def _exit_summary(exits: list[dict[str, Any] | None], target: str, exit_walk: float | None) -> dict[str, Any]:
    """The exit from DS over all switching instants (:func:`hybridwalk.tube.guards.ds_exit_window`
    of each): its hull [earliest, latest] and target when every one is proved, else why not."""
    out: dict[str, Any] = {"target": target, "earliest": None, "latest": None, "to": None, "why": None,
                           "walk": exit_walk}
    for e in exits:
        if e is None:
            return out | {"why": "a DS funnel is not certified"}
        if e["latest"] is None:
            return out | {"why": f"the guard to {target.upper()} is not proved before the DS funnel from "
                                 f"{e['since']:.3f} s ends at {e['last']:.3f} s"}
        if e["to"] != target:
            return out | {"why": f"another row out of DS may fire at {e['other_at']:.3f} s (entered at {e['since']:.3f} s)"}
    return out | {"earliest": min(e["earliest"] for e in exits), "latest": max(e["latest"] for e in exits), "to": target}


def _stacked_rows(a: Interval, b: Interval) -> Interval:
    return Interval(np.concatenate([a.lo, b.lo]), np.concatenate([a.hi, b.hi]))


def _refused(why: str) -> dict[str, Any]:
    return {"verdict": "not_found", "message": why, "claim": f"Not through the switch: {why}. Nothing is claimed past it."}
