"""The foot-force FSM over a funnel (issue 14, item 3): when the walk's controller can switch.

A funnel is about one mode's model; the walk's FSM (:func:`hybridwalk.walk.fsm.fsm_step`) leaves
a single support SS for DS or the other SS only when the support foot's *filtered* force drops
below F_low (the rows of :data:`hybridwalk.model.modes.TRANSITIONS` out of LSS and RSS all need
F_support < F_low; SS -> other SS also needs the swing foot's filtered force above F_high, and is
tried first). In the chain walk (:mod:`hybridwalk.walk.plant`) the swing foot carries its contact
force (zero while its heel and toe are above the floor) and, with ``lever_rule_in_ss``, at least
the share w s F_z: w = clip(1 - h / contact_band, 0, 1), h the swing sole's lowest height, s the
lever rule's share at the ZMP (:meth:`~hybridwalk.tube.closed_loop.ModeLoop.lever_share`),
F_z the normal force; the support foot carries the rest. So over a funnel:

1. while every window's box keeps the swing foot's heel and toe above the floor, h > 0
   (:meth:`~hybridwalk.tube.closed_loop.ModeLoop.swing_height`, enclosed), the swing foot has
   no contact and the chain plant's dynamics are the funnel's model (the *clear* windows, from the
   start);
2. at each control instant t_j in them the raw forces lie in F_sup in [F_z,lo (1 - w_hi s_hi),
   F_z,hi (1 - w_lo s_lo)] and F_swing <= F_z,hi w_hi s_hi, with the bounds over the box of the
   window starting there (:func:`guard_forces`, rounded outward; w and s are in [0, 1]);
3. the filter F_j = F_{j-1} + a_j (F_j^raw - F_{j-1}), a_j = dt_j / (tau + dt_j) (``fsm_step``)
   is monotone in both arguments, so from a filter state in [F_0,lo, F_0,hi] entering the stretch,
   L_j <= F_j <= U_j with the recursion run on the bounds in interval arithmetic.

**No switch** (:func:`no_switch`): if every window is clear and L_j >= F_low at every instant, no
guard out of the mode holds at any sample of the stretch: the mode is the funnel's throughout, for
every solution in it (the FSM's guards taken on exact numbers: its own float rounding, a few ulps,
is not modelled). The filter state is the controller's memory of the forces before the stretch,
not a part of the mechanical state the funnel is about: the record gives the smallest F_0 for
which the argument closes (L_j is affine and increasing in F_0) and the chain walk's beside it.

**The switching window** (:func:`switch_window`). For a solution that enters the stretch in SS,
in it since at least the FSM's dwell before its last sample t_before (so its filtered support
force there is at least F_low: the guard did not fire) and with filtered forces there at most
F_0,max (an assumption the claim states: twice the robot's weight; a filtered force is a convex
combination of past raw ones, which the robot's weight and accelerations bound), no switch
occurs before the first clear instant t_a where L_j < F_low; at the first clear instant t_b where
U_j < F_low the guard holds, so the FSM has left SS by t_b; and when the swing foot's filtered
force stays at most F_high from t_a to t_b (U^swing_j <= F_high) the row to the other SS cannot fire:
the switch is to DS, at a control instant in [t_a, t_b]. Until it the solution follows the
funnel's model, so it is in the funnel until it switches. What follows the switch is not covered
here (:mod:`hybridwalk.tube_switch` continues it).

**Out of DS** (:func:`ds_exit_window`). In DS the chain plant splits the feet's normal force by
the lever rule (F_L = s F_z, s the left foot's share at the zero-moment point:
:func:`ds_guard_forces`); from the filtered forces a solution enters DS with
(:func:`switch_filters`), the filter run on the bounds gives boxes for the filtered (F_L, F_R) at
every control instant, and the rows of :data:`~hybridwalk.model.modes.TRANSITIONS` out of DS, with
the FSM's dwell, are evaluated on them atom by atom: where a row may fire, where the target's
must, and whether another one may before it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hybridwalk.bounds.interval import Interval, down, up
from hybridwalk.model.modes import SUPPORT, TRANSITIONS, Atom
from hybridwalk.tube.funnel import WindowBounds
from hybridwalk.tube.nominal import HermiteNominal

__all__ = ["guard_forces", "no_switch", "switch_window", "fsm_inputs", "fsm_record", "switch_proved", "fsm_words",
           "switch_filters", "ds_guard_forces", "ds_exit_window", "control_windows"]


def _filtered(F0: float, a: Interval, raw: np.ndarray, end: str) -> np.ndarray:
    """L_j (``end`` "lo") or U_j ("hi") of the module docstring, j = 1..len(raw), from F0 (the
    filter is monotone in both arguments: one end of each suffices)."""
    F, out = Interval.of(F0), []
    for j in range(len(raw)):
        aj = Interval(a.lo[j:j + 1], a.hi[j:j + 1])
        v = getattr(F, end)
        F = (1.0 - aj) * Interval(v, v) + aj * float(raw[j])
        out.append(float(getattr(F, end)[0]))
    return np.array(out)


def _gains(t_before: float, sample_t: np.ndarray, filter_tau: float) -> Interval:
    """a_j = dt_j / (tau + dt_j) of the filter at the instants ``sample_t`` (the first from t_before), enclosed."""
    t = np.concatenate([[t_before], np.asarray(sample_t, float)])
    dt = Interval.of(t[1:]) - Interval.of(t[:-1])
    return dt / (dt + float(filter_tau)) if filter_tau > 0 else Interval.of(np.ones(len(dt)))


def guard_forces(b: WindowBounds, at: np.ndarray, band: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(support lower, support upper, swing upper) raw forces (N) of item 2 of the module docstring
    over the windows ``at`` (those starting at the control instants), rounded outward; ``band``:
    the chain plant's contact band (m; 0: no lever rule, w = 0). The swing foot's contact force is
    taken as zero: they hold in the clear windows only."""
    Fz_lo, Fz_hi = np.maximum(b.normal_force[at], 0.0), np.maximum(b.normal_force_max[at], 0.0)
    s_lo, s_hi = b.lever_share[at, 0], b.lever_share[at, 1]
    if band > 0:
        w_hi = np.clip(up(1.0 - down(b.swing_clearance[at] / band)), 0.0, 1.0)
        w_lo = np.clip(down(1.0 - up(b.swing_height_max[at] / band)), 0.0, 1.0)
    else:
        w_hi = w_lo = np.zeros(len(at))
    return (down(Fz_lo * down(1.0 - up(w_hi * s_hi))), up(Fz_hi * up(1.0 - down(w_lo * s_lo))),
            up(Fz_hi * up(w_hi * s_hi)))


def no_switch(sample_t: np.ndarray, support_min: np.ndarray, clear: bool, clearance_min: float, *,
              band: float, F_low: float, filter_tau: float, t_before: float, F0_walk: float) -> dict[str, Any]:
    """The record's ``fsm`` entry without its ``switch``: whether no switch can occur over the
    stretch (module docstring).

    ``sample_t``: the control instants t_j of the stretch; ``support_min``: the lower bounds of the
    support foot's raw force there (N; :func:`guard_forces`); ``clear``: every window's box keeps
    the swing sole above the floor, ``clearance_min`` (m) its smallest height over them;
    ``band``: the chain plant's ``contact_band`` (m; 0: no lever rule); ``F_low``,
    ``filter_tau``: the FSM's; ``t_before``: the FSM's last sample before the stretch (s),
    ``F0_walk``: the chain walk's filtered support force there (N; below F_low when the FSM's dwell
    holds it in the mode). ``proved``: every window clear and L_j >= F_low at every instant of the
    stretch from F_0 = ``F0_walk``; ``F0_needed``: the smallest filter state that closes the
    argument (None when none does); ``filtered_min``: min_j L_j from ``F0_walk``;
    ``support_min``: the smallest bound on the support foot's raw force."""
    out: dict[str, Any] = {"F_low": float(F_low), "filter_tau": float(filter_tau), "contact_band": float(band),
                           "swing_clearance_min": float(clearance_min), "samples": len(sample_t),
                           "t_before": float(t_before), "F0_walk": float(F0_walk), "F0_needed": None,
                           "support_min": None, "filtered_min": None, "proved": False}
    if not clear:                                               # the swing foot may touch: not the model's
        return out
    a = _gains(t_before, sample_t, filter_tau)
    force_min = np.asarray(support_min, float)
    out["support_min"] = float(force_min.min())
    # L_j is affine and increasing in F_0: L_j(F_0) >= L_j(0) + F_0 prod(1 - a); the smallest F_0 with
    # min_j L_j >= F_low, from the two ends, then confirmed by the interval recursion itself
    zero, one = _filtered(0.0, a, force_min, "lo"), _filtered(1e3, a, force_min, "lo")
    slope = (one - zero) / 1e3
    needed = float(up(np.max((F_low - zero) / slope) * (1 + 1e-9)))
    needed = max(needed, 0.0)                # below F_low is possible: the FSM's dwell may hold it in the mode
    if np.min(_filtered(needed, a, force_min, "lo")) < F_low:
        needed = None
    walk = _filtered(float(F0_walk), a, force_min, "lo")
    out |= {"F0_needed": needed, "filtered_min": float(walk.min()),
            "proved": bool(walk.min() >= F_low)}
    return out


def switch_window(sample_t: np.ndarray, support_min: np.ndarray, support_max: np.ndarray, swing_max: np.ndarray, *,
                  F_low: float, F_high: float, filter_tau: float, t_before: float, F0_max: float) -> dict[str, Any]:
    """The record's ``fsm["switch"]``: the switching window of the module docstring over the clear
    control instants ``sample_t`` (their raw force bounds from :func:`guard_forces`), for filter
    states entering the stretch in [F_low, F0_max] (support) and [0, F0_max] (swing).

    ``earliest``: t_a, the first instant a switch can occur (None: none in the clear instants);
    ``latest``: t_b, the instant by which the FSM has left the mode (None: not proved within
    them); ``to``: "ds" when the swing foot's filtered force stays at most F_high up to t_b (the
    row to the other single support cannot fire at an instant where the support's guard may hold,
    from t_a to t_b), else None; ``clear_until``: the last clear
    instant (None when there is none)."""
    t = np.asarray(sample_t, float)
    out: dict[str, Any] = {"F_high": float(F_high), "F0_max": float(F0_max), "clear_samples": len(t),
                           "clear_until": float(t[-1]) if len(t) else None,
                           "earliest": None, "latest": None, "to": None}
    if not len(t):
        return out
    a = _gains(t_before, t, filter_tau)
    low = np.flatnonzero(_filtered(float(F_low), a, support_min, "lo") < F_low)
    high = np.flatnonzero(_filtered(float(F0_max), a, support_max, "hi") < F_low)
    if len(low):
        out["earliest"] = float(t[low[0]])
    if len(high):
        i, j = int(low[0]), int(high[0])                     # L_j <= U_j: a switch needs L_j < F_low, so i <= j
        out["latest"] = float(t[j])
        if np.all(_filtered(float(F0_max), a, swing_max, "hi")[i:j + 1] <= F_high):
            out["to"] = "ds"
    return out


def fsm_inputs(sim, k_sim: int, mode: str, weight: float) -> dict[str, float]:
    """What :func:`fsm_record` takes from the chain walk: its FSM's thresholds and filter, its
    plant's load-sharing band (0 without the lever rule), the FSM's last sample before the stretch
    and the filtered support force there, and F_0,max = twice the robot's ``weight`` (N)."""
    plant = sim.options.plant
    side = 0 if SUPPORT[mode] == "left" else 1
    return {"F_low": float(sim.fsm.F_low), "F_high": float(sim.fsm.F_high), "filter_tau": float(sim.fsm.filter_tau),
            "band": float(plant.contact_band) if plant.lever_rule_in_ss else 0.0,
            "t_before": float(sim.t[k_sim - 1]), "F0_walk": float(sim.F_filtered[k_sim - 1, side]),
            "F0_max": 2.0 * float(weight)}


def fsm_record(b: WindowBounds, nominal: HermiteNominal, reference: HermiteNominal,
               inputs: dict[str, float]) -> dict[str, Any]:
    """The record's ``fsm``: :func:`no_switch` and :func:`switch_window` at the stretch's control
    instants (the nodes that are the reference's 1 ms samples, the last excepted) with the force
    bounds of the window starting at each (:func:`guard_forces`); no switch needs every window
    clear, the window the clear instants: those before the first window whose box may touch the floor."""
    at, clear, touch = _instants(b, nominal, reference)
    lo, hi, swing = guard_forces(b, at, inputs["band"])
    out = no_switch(nominal.t[at], lo, not touch, float(b.swing_clearance.min()), band=inputs["band"],
                    F_low=inputs["F_low"], filter_tau=inputs["filter_tau"], t_before=inputs["t_before"],
                    F0_walk=inputs["F0_walk"])
    out["switch"] = switch_window(nominal.t[at][clear], lo[clear], hi[clear], swing[clear], F_low=inputs["F_low"],
                                  F_high=inputs["F_high"], filter_tau=inputs["filter_tau"],
                                  t_before=inputs["t_before"], F0_max=inputs["F0_max"])
    return out


def control_windows(nominal: HermiteNominal, reference: HermiteNominal) -> np.ndarray:
    """The windows of ``nominal`` that start at a control instant (a 1 ms sample of ``reference``),
    the last node excepted: where the FSM samples the forces."""
    return np.flatnonzero(np.isin(nominal.t[:-1], reference.t))


def _instants(b: WindowBounds, nominal: HermiteNominal, reference: HermiteNominal) -> tuple[np.ndarray, np.ndarray, bool]:
    """(the windows starting at the control instants, which of them are clear, whether any window may touch)."""
    at = control_windows(nominal, reference)
    touch = np.flatnonzero(~(b.swing_clearance > 0))
    return at, at < (touch[0] if len(touch) else len(b.t)), bool(len(touch))


def switch_filters(fsm: dict[str, Any], b: WindowBounds, nominal: HermiteNominal,
                   reference: HermiteNominal) -> tuple[np.ndarray, np.ndarray, Interval, Interval]:
    """(windows, t_j, support, swing) at the clear control instants of a single-support stretch
    whose record's ``fsm`` (:func:`fsm_record`) proves a switch: the filtered forces (N) at t_j of a
    solution that switches to DS there, under :func:`switch_window`'s premises (filter states
    entering in [F_low, F_0,max] and [0, F_0,max]): the support's in [L_j, min(U_j, F_low)] (the
    guard F_support < F_low fired), the swing foot's in [0, U^swing_j] (its raw force is >= 0)."""
    at, clear, _ = _instants(b, nominal, reference)
    lo, hi, swing = guard_forces(b, at, fsm["contact_band"])
    t, F_low, F0_max = nominal.t[at][clear], fsm["F_low"], fsm["switch"]["F0_max"]
    a = _gains(fsm["t_before"], t, fsm["filter_tau"])
    L = np.minimum(_filtered(F_low, a, lo[clear], "lo"), F_low)
    U = np.minimum(_filtered(F0_max, a, hi[clear], "hi"), F_low)
    return at[clear], t, Interval(L, U), Interval(np.zeros(len(t)), _filtered(F0_max, a, swing[clear], "hi"))


def ds_guard_forces(normal: Interval, share: Interval) -> tuple[Interval, Interval]:
    """(F_L, F_R) raw (N) of the chain plant's lever rule in DS, F_L = s F_z and F_R = (1 - s) F_z,
    from enclosures of F_z (``normal``, clipped at 0 as the plant's max(F_z, 0)) and of the left
    foot's share s (``share``, :meth:`~hybridwalk.tube.closed_loop.ModeLoop.lever_share`), rounded outward."""
    Fz_lo, Fz_hi = np.maximum(normal.lo, 0.0), np.maximum(normal.hi, 0.0)
    return (Interval(down(Fz_lo * share.lo), up(Fz_hi * share.hi)),
            Interval(down(Fz_lo * down(1.0 - share.hi)), up(Fz_hi * up(1.0 - share.lo))))


def _may(atom: Atom, v: dict[str, Interval]) -> np.ndarray:
    """Whether ``atom`` can hold for some values in the boxes ``v``."""
    a, c = v[atom.force], v[atom.bound]
    return a.lo < c.hi if atom.op == "<" else (a.hi > c.lo if atom.op == ">" else a.hi >= c.lo)


def _must(atom: Atom, v: dict[str, Interval]) -> np.ndarray:
    """Whether ``atom`` holds for all values in the boxes ``v``."""
    a, c = v[atom.force], v[atom.bound]
    return a.hi < c.lo if atom.op == "<" else (a.lo > c.hi if atom.op == ">" else a.lo >= c.hi)


def ds_exit_window(sample_t: np.ndarray, left: Interval, right: Interval, *, since: float, dwell: float,
                   F_high: float, F_low: float, filter_tau: float, left0: tuple[float, float],
                   right0: tuple[float, float], target: str) -> dict[str, Any]:
    """When the FSM leaves DS, entered at ``since`` (s), over its control instants ``sample_t``
    after it with the raw forces ``left``, ``right`` there (:func:`ds_guard_forces`), from filtered
    forces ``left0``, ``right0`` ((lo, hi), N) at ``since`` (:func:`switch_filters`).

    The filter runs on the bounds (monotone, as in :func:`switch_window`), giving boxes for the
    filtered (F_L, F_R) at each instant; the rows of :data:`~hybridwalk.model.modes.TRANSITIONS`
    out of DS are evaluated on them: a row *may* fire where every atom can hold and the dwell may
    have passed (t - since >= dwell - 1e-9: the FSM's own float subtraction is not modelled), it
    *must* where every atom holds for all values and the dwell has passed (>= dwell + 1e-9).
    ``earliest``: the first instant where a row may fire (before it the FSM is in DS); ``latest``:
    the first where the row to ``target`` must (None: not within the instants); ``to``:
    ``target`` when no other row may fire up to ``latest`` (the FSM then leaves DS for ``target``
    at a control instant in [earliest, latest]), else None, with ``other_at`` the first instant
    where another row may fire."""
    t = np.asarray(sample_t, float)
    out: dict[str, Any] = {"since": float(since), "dwell": float(dwell), "target": target, "samples": len(t),
                           "last": float(t[-1]) if len(t) else None, "earliest": None, "latest": None,
                           "to": None, "other_at": None}
    if not len(t):
        return out
    a = _gains(since, t, filter_tau)
    box = lambda F0, raw: Interval(_filtered(F0[0], a, raw.lo, "lo"), _filtered(F0[1], a, raw.hi, "hi"))  # noqa: E731
    v = {"F_L": box(left0, left), "F_R": box(right0, right), "F_high": Interval.of(np.full(len(t), float(F_high))),
         "F_low": Interval.of(np.full(len(t), float(F_low)))}
    possibly, surely = t - since >= dwell - 1e-9, t - since >= dwell + 1e-9
    rows = [r for r in TRANSITIONS if r.source == "ds"]
    may = {r.target: possibly & np.all([_may(x, v) for x in r.guard], axis=0) for r in rows}
    must = surely & np.all([_must(x, v) for x in next(r for r in rows if r.target == target).guard], axis=0)
    first = lambda m: int(np.flatnonzero(m)[0]) if np.any(m) else None  # noqa: E731
    i, j = first(np.any(list(may.values()), axis=0)), first(must)
    other = first(np.any([m for k, m in may.items() if k != target], axis=0))
    out |= {"earliest": None if i is None else float(t[i]), "latest": None if j is None else float(t[j]),
            "other_at": None if other is None else float(t[other]),
            "left_filtered_at_latest": None if j is None else [float(v["F_L"].lo[j]), float(v["F_L"].hi[j])],
            "right_filtered_at_latest": None if j is None else [float(v["F_R"].lo[j]), float(v["F_R"].hi[j])]}
    if j is not None and (other is None or other > j):
        out["to"] = target
    return out


def switch_proved(fsm: dict[str, Any]) -> bool:
    """Whether a record's ``fsm`` entry proves a switch to DS inside the stretch (and no stay
    throughout): what the claim then says of the stretch's end."""
    return not fsm["proved"] and (fsm.get("switch") or {}).get("to") == "ds"


def fsm_words(fsm: dict[str, Any], mode: str, switch_walk: float | None = None) -> str:
    """The claim's sentence on the FSM (:func:`no_switch`, :func:`switch_window`); ``switch_walk``:
    the chain walk's own switch out of the mode in the stretch (s), when it has one."""
    M, clear, band = mode.upper(), fsm["swing_clearance_min"], fsm["contact_band"]
    sw = fsm.get("switch") or {}
    if switch_proved(fsm):
        walk = "" if switch_walk is None else f"; the chain walk's at {switch_walk:.3f} s"
        after = ("" if clear > 0 else "; after the switch the swing foot may touch the floor, and the funnel is about "
                 f"the {M} model only")
        share = "" if band <= 0 else f", its lever rule sharing the load within {1e3 * band:.3g} mm"
        return (f"; and the foot-force FSM, on the chain plant's foot forces{share}, leaves {M} for DS at a control "
                f"instant between {sw['earliest']:.3f} s and {sw['latest']:.3f} s, for every solution in the funnel "
                f"that enters the stretch in {M} (in it for at least the FSM's dwell at the FSM's last control "
                f"instant before the stretch, its filtered foot forces then at most {sw['F0_max']:.4g} N, twice the "
                f"robot's weight){walk}: until then the swing foot's heel and toe stay above the floor, so the chain plant's "
                f"dynamics are the funnel's model and the solution is in the funnel until it switches{after}")
    if not clear > 0:
        return (f"; that the FSM stays in {M} is not proved, and the swing foot may touch the floor (its heel or "
                f"toe down to {1e3 * max(clear, -1.0):.3g} mm), where the chain plant's swing contact acts, which "
                "this model does not have")
    sole = (f"the swing foot's heel and toe stay at least {1e3 * clear:.3g} mm above the floor"
            + ("" if band <= 0 else f" (the chain plant's lever rule lets the swing foot share the load within "
                                    f"{1e3 * band:.3g} mm), so the support foot carries at least "
                                    f"{fsm['support_min']:.4g} N"))
    if fsm["proved"]:
        return (f"; and the foot-force FSM stays in {M} throughout: {sole}, and the filtered support force stays "
                f"at least {fsm['filtered_min']:.4g} N >= F_low = {fsm['F_low']:.4g} N at every control instant, "
                f"for any filter state of at least {fsm['F0_needed']:.4g} N entering the stretch (the chain walk's "
                f"is {fsm['F0_walk']:.4g} N)")
    low = "" if fsm["filtered_min"] is None else f" only above {fsm['filtered_min']:.4g} N"
    return (f"; {sole}, but that the FSM stays in {M} is not proved: from the chain walk's filter state "
            f"{fsm['F0_walk']:.4g} N the filtered support force is proved{low}, against F_low = {fsm['F_low']:.4g} N")
