"""The foot-force FSM over a funnel (issue 14, item 3): no switch can occur during the stretch.

A funnel is about one mode's model; the walk's FSM (:func:`hybridwalk.walk.fsm.fsm_step`) leaves
a single support SS for DS or the other SS only when the support foot's *filtered* force drops
below F_low (the rows of :data:`hybridwalk.model.modes.TRANSITIONS` out of LSS and RSS all need
F_support < F_low). In the chain walk the support foot's force is the whole normal force F_z
minus the swing foot's (:mod:`hybridwalk.walk.plant`): the swing foot's contact force (zero while
its heel and toe are above the floor) and, with ``lever_rule_in_ss``, at most the share
w F_z, w = clip(1 - h / contact_band, 0, 1), h the swing sole's lowest height (the lever-rule
share is at most 1). So over a funnel:

1. every window's box keeps the swing foot's heel and toe above the floor, h > 0
   (:meth:`hybridwalk.tube.closed_loop.ModeLoop.swing_clearance`, enclosed): the swing foot has
   no contact, so the chain plant's dynamics are the funnel's model;
2. at each control instant t_j of the stretch the support foot carries
   F_j^raw >= F_min,j min(1, h_j / contact_band), with F_min,j and h_j the smallest normal force
   (:meth:`~hybridwalk.tube.closed_loop.ModeLoop.support_reaction`) and sole height over the box
   of the window that starts there (rounded down);
3. the filter F_j = F_{j-1} + a_j (F_j^raw - F_{j-1}), a_j = dt_j / (tau + dt_j) (``fsm_step``)
   is monotone in both arguments, so from a filter state F_0 entering the stretch,
   F_j >= L_j with L_0 = F_0 and L_j = (1 - a_j) L_{j-1} + a_j F_j^raw's bound, in interval
   arithmetic;

and if L_j >= F_low at every instant, no guard out of the mode holds at any sample of the stretch:
the mode is the funnel's throughout, for every solution in it (the FSM's guards taken on exact
numbers: its own float rounding, a few ulps, is not modelled). The filter state is the
controller's memory of the forces before the stretch, not a part of the mechanical state the
funnel is about: :func:`no_switch` finds the smallest F_0 for which the argument closes (L_j is
affine and increasing in F_0) and states the chain walk's beside it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hybridwalk.bounds.interval import Interval, down, up
from hybridwalk.model.modes import SUPPORT
from hybridwalk.tube.funnel import WindowBounds
from hybridwalk.tube.nominal import HermiteNominal

__all__ = ["no_switch", "fsm_inputs", "fsm_record", "fsm_words"]


def _lower(F0: float, a: Interval, F_min: np.ndarray) -> np.ndarray:
    """L_j of the module docstring (lower ends), j = 1..len(F_min), from L_0 = F0."""
    L, out = Interval.of(F0), []
    for j in range(len(F_min)):
        aj = Interval(a.lo[j:j + 1], a.hi[j:j + 1])
        L = (1.0 - aj) * Interval(L.lo, L.lo) + aj * float(F_min[j])   # monotone: the lower ends suffice
        out.append(float(L.lo[0]))
    return np.array(out)


def no_switch(sample_t: np.ndarray, force_min: np.ndarray, clearance_at: np.ndarray, clearance_min: float, *,
              band: float, F_low: float, filter_tau: float, t_before: float, F0_walk: float) -> dict[str, Any]:
    """The record's ``fsm`` entry: whether no switch can occur over the stretch (module docstring).

    ``sample_t``: the control instants t_j of the stretch; ``force_min``, ``clearance_at``:
    F_min,j and h_j, the smallest normal force (N) and swing sole height (m) over the box of the
    window starting at t_j; ``clearance_min``: the swing sole's smallest height over every
    window's box (m); ``band``: the chain plant's ``contact_band`` (m; 0: no lever rule);
    ``F_low``, ``filter_tau``: the FSM's; ``t_before``: the FSM's last sample before the stretch
    (s), ``F0_walk``: the chain walk's filtered support force there (N). ``proved``: the sole stays
    above the floor and L_j >= F_low from F_0 = ``F0_walk``; ``F0_needed``: the smallest filter
    state that closes the argument (None when none does); ``filtered_min``: min_j L_j from
    ``F0_walk``; ``support_min``: the smallest bound on the support foot's raw force."""
    t = np.concatenate([[t_before], np.asarray(sample_t, float)])
    dt = Interval.of(t[1:]) - Interval.of(t[:-1])
    a = dt / (dt + float(filter_tau)) if filter_tau > 0 else Interval.of(np.ones(len(dt)))
    out: dict[str, Any] = {"F_low": float(F_low), "filter_tau": float(filter_tau), "contact_band": float(band),
                           "swing_clearance_min": float(clearance_min), "samples": len(sample_t),
                           "t_before": float(t_before), "F0_walk": float(F0_walk), "F0_needed": None,
                           "support_min": None, "filtered_min": None, "proved": False}
    if not clearance_min > 0:                                   # the swing foot may touch: not the model's
        return out
    share = np.ones(len(force_min)) if band <= 0 else np.minimum(1.0, down(np.asarray(clearance_at) / band))
    force_min = down(np.maximum(np.asarray(force_min, float), 0.0) * share)
    out["support_min"] = float(force_min.min())
    # L_j is affine and increasing in F_0: L_j(F_0) >= L_j(0) + F_0 prod(1 - a); the smallest F_0 with
    # min_j L_j >= F_low, from the two ends, then confirmed by the interval recursion itself
    zero, one = _lower(0.0, a, force_min), _lower(1e3, a, force_min)
    slope = (one - zero) / 1e3
    needed = float(up(np.max((F_low - zero) / slope) * (1 + 1e-9)))
    needed = max(needed, float(F_low))
    if np.min(_lower(needed, a, force_min)) < F_low:                         # never on COMAN; then say so
        needed = None
    walk = _lower(float(F0_walk), a, force_min)
    out |= {"F0_needed": needed, "filtered_min": float(walk.min()),
            "proved": bool(F0_walk >= F_low and walk.min() >= F_low)}
    return out


def fsm_inputs(sim, k_sim: int, mode: str) -> dict[str, float]:
    """What :func:`no_switch` takes from the chain walk: its FSM's F_low and
    filter, its plant's load-sharing band (0 without the lever rule), the FSM's last sample before
    the stretch and the filtered support force there."""
    plant = sim.options.plant
    side = 0 if SUPPORT[mode] == "left" else 1
    return {"F_low": float(sim.fsm.F_low), "filter_tau": float(sim.fsm.filter_tau),
            "band": float(plant.contact_band) if plant.lever_rule_in_ss else 0.0,
            "t_before": float(sim.t[k_sim - 1]), "F0_walk": float(sim.F_filtered[k_sim - 1, side])}


def fsm_record(b: WindowBounds, nominal: HermiteNominal, reference: HermiteNominal,
               inputs: dict[str, float]) -> dict[str, Any]:
    """The record's ``fsm``: :func:`no_switch` at the stretch's control
    instants (the nodes that are the reference's 1 ms samples, the last excepted) with the smallest
    normal force of the window starting at each and the swing clearance over every window."""
    at = np.flatnonzero(np.isin(nominal.t[:-1], reference.t))
    return no_switch(nominal.t[at], b.normal_force[at], b.swing_clearance[at], float(b.swing_clearance.min()),
                     band=inputs["band"],
                     F_low=inputs["F_low"], filter_tau=inputs["filter_tau"], t_before=inputs["t_before"],
                     F0_walk=inputs["F0_walk"])


def fsm_words(fsm: dict[str, Any], mode: str) -> str:
    """The claim's sentence on the FSM (:func:`no_switch`)."""
    M, clear, band = mode.upper(), fsm["swing_clearance_min"], fsm["contact_band"]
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
