"""Stage 9: the certified funnel along a stretch of the walk (issue 14), ``hybridwalk tube``.

Joins the chain walk (:mod:`hybridwalk.walk.sim`: the paper's switched closed loop on the mode
chains, which gives the gait's state where the stretch starts), the mode closed loop
(:class:`hybridwalk.tube.closed_loop.ModeLoop`) and the rigorous funnel
(:mod:`hybridwalk.tube.funnel`). The stretch starts inside one single-support phase of the default
walk: ``at`` seconds after the start of its middle phase of ``mode``, for ``duration`` seconds, and
ends at most :data:`SWITCH_REACH` after the chain walk leaves the phase (the mode's model
continues past that switch; the FSM's switching window says until when it is the walk's).

**What a certified result proves** (the record's ``claim`` says it in words): for that mode's
model (the support foot held, the paper's PDD law with gravity compensation at the reference,
evaluated at the walk's 1 ms control instants with the voltage held in between as the walk's
controller does (``law="sampled"``, :mod:`hybridwalk.tube.sampled`), or at every instant
(``law="continuous"``), the drive voltage as the law gives it: the record states the largest |u|
over the funnel against the drive limit, so the funnel is inside the unsaturated region exactly
when that is below the limit), along the planned reference (the cubic Hermite spline through the
walk's 1 ms samples), every solution that starts in the start ellipsoid around the chain walk's
state stays in the funnel for the whole stretch. Over every window's box the record also bounds
the support foot's reaction in that model (:meth:`hybridwalk.tube.closed_loop.ModeLoop.support_reaction`):
the smallest normal force F_z, the largest |F_x| / F_z (the friction it needs) and the smallest
distances of the centre of pressure from the heel and from the toe (the foot table's sole), so
that F_z > 0 and the CoP within the sole are proved, not assumed, when those are positive (the
claim says by how much they are not, otherwise); ``simulated_cop`` is the chain walk's CoP at its
samples beside them. The record's ``fsm`` (:mod:`hybridwalk.tube.guards`) says whether the
foot-force FSM is proved to stay in the mode over the stretch (the swing foot's heel and toe
enclosed above the floor, the support's filtered force above F_low from the chain walk's filter
state), so that the mode is a consequence, not an assumption; or, for a stretch that reaches
the phase's end, the control instants between which every solution in the funnel leaves the mode
for DS (``fsm["switch"]``; the chain walk's own switch is ``switch_walk``). Nothing about the rest
of the gait, what follows a switch, the impacts or the physical plants' contacts (nor, for the
continuous law, the controller's sampling).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from hybridwalk.errors import OptionError
from hybridwalk.bounds.interval import up
from hybridwalk.files import output_path, write_file
from hybridwalk.model.chain import Model
from hybridwalk.model.gains import FEEDFORWARDS, Gains
from hybridwalk.model.modes import embedding
from hybridwalk.records import as_lists, pack_upper, unpack_upper
from hybridwalk.tube import funnel as fu
from hybridwalk.tube.claims import contact_words, contact_words_ds, dwell_words
from hybridwalk.tube.closed_loop import ModeLoop, to_deflections
from hybridwalk.tube.guards import fsm_inputs, fsm_record, fsm_words, switch_proved
from hybridwalk.tube.nominal import HermiteNominal, reference_spline, rk4_step
from hybridwalk.tube.sampled import (JUMP_WEIGHTS, SampledLaw, held_nominal, held_voltages, law_matrix, reference_at,
                                     start_metric)
from hybridwalk.walk.gait import default_walk
from hybridwalk.walk.sim import SimOptions, simulate

__all__ = ["FunnelOptions", "FunnelRun", "Stretch", "check_stretch_mode", "walk_stretch", "funnel_along_walk", "funnel_on_stretch", "write_funnel", "tube_bytes", "recheck_funnel",
           "funnel_solutions", "simulate_in_funnel", "FunnelStarts", "funnel_starts", "TUBE_FILE", "LAWS"]

TUBE_FILE = "tube.json"
#: Resource bounds of one run (0.1 ms windows by default: a whole single-support phase of COMAN's
#: walk, about 1.1 s, is about 11000 windows and 10-20 minutes on 2 cores; memory is per chunk).
MAX_DURATION_S = 1.2
MAX_WINDOWS = 12000
#: How far (s) a stretch may reach past the chain walk's switch out of its phase: the funnel is
#: about the mode's model, and the FSM's switching window (:func:`hybridwalk.tube.guards.switch_window`)
#: needs the stretch to reach the latest switch of every solution in it.
SWITCH_REACH = 0.05
#: The control laws a funnel can be about (FunnelOptions.law).
LAWS = ("sampled", "continuous")
#: What a record's claim adds for each feedforward (FunnelOptions.feedforward).
FEEDFORWARD_WORDS = {"none": "", "motor": ", plus the reference-rate feedforward K2 theta_d' (beyond the paper)",
                     "rates": ", plus the reference-rate feedforward K2 theta_d' + K3 q_d' (beyond the paper)"}


@dataclass(frozen=True)
class FunnelOptions:
    """The stretch (``mode``, ``at`` s after its middle phase starts, ``duration`` s), the box's
    shape ``box`` and largest half-width ``radius`` in scaled coordinates
    (:func:`hybridwalk.tube.funnel.box_radius`), the metric's ``decay`` (1/s), windows per
    millisecond and defect sub-intervals per window (:func:`hybridwalk.tube.funnel.funnel`), and
    the control ``law``: "sampled" (the walk's controller: the PDD law at the 1 ms samples, its
    voltage held in between, :mod:`hybridwalk.tube.sampled`) or "continuous" (the law at every
    instant), and for the sampled law the metric's ``jump_weight`` at each sample
    (:func:`hybridwalk.tube.sampled.held_metric`: the drift since the sample, or the held sample)
    and the law's reference-rate ``feedforward`` (:func:`hybridwalk.derivation.laws.rate_feedforward`,
    beyond the paper; "none": the paper's law; the chain walk that gives the start runs the same law)."""

    mode: str = "rss"
    at: float = 0.1
    duration: float = 0.02
    radius: float = 2e-3
    decay: float = 2.0
    per_ms: int = 10
    defect_pieces: int = 4
    law: str = "sampled"
    box: str = "fitted"
    jump_weight: str = "drift"
    feedforward: str = "none"

    def __post_init__(self) -> None:
        if self.feedforward not in FEEDFORWARDS:
            raise OptionError(f"tube: feedforward must be one of {', '.join(FEEDFORWARDS)}, got {self.feedforward!r}")
        if self.feedforward != "none" and self.law != "sampled":
            raise OptionError("tube: a feedforward is the sampled law's (the continuous law is the paper's)")
        if self.law not in LAWS:
            raise OptionError(f"tube: law must be one of {', '.join(LAWS)}, got {self.law!r}")
        if self.jump_weight not in JUMP_WEIGHTS:
            raise OptionError(f"tube: jump_weight must be one of {', '.join(JUMP_WEIGHTS)}, got {self.jump_weight!r}")
        if self.box not in fu.BOX_SHAPES:
            raise OptionError(f"tube: box must be one of {', '.join(fu.BOX_SHAPES)}, got {self.box!r}")
        checks = [("at", self.at, 0.0, 2.0), ("duration", self.duration, 1e-3, MAX_DURATION_S),
                  ("radius", self.radius, 1e-9, 0.1), ("decay", self.decay, 0.0, 100.0)]
        for name, v, lo, hi in checks:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or not lo <= v <= hi:
                raise OptionError(f"tube: {name} must be a number in [{lo:g}, {hi:g}], got {v!r}")
        for name, v, hi in (("per_ms", self.per_ms, 100), ("defect_pieces", self.defect_pieces, 1000)):
            if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= hi:
                raise OptionError(f"tube: {name} must be an integer in [1, {hi}], got {v!r}")
        if round(self.duration * 1000) * self.per_ms > MAX_WINDOWS:
            raise OptionError(f"tube: {round(self.duration * 1000) * self.per_ms} windows (duration x per_ms) "
                              f"exceed {MAX_WINDOWS}")


@dataclass(frozen=True)
class FunnelRun:
    """A funnel along the walk: the check's outcome (None when no metric could be designed) and the
    plain record written to tube.json."""

    funnel: fu.Funnel | None
    record: dict[str, Any]


@dataclass(frozen=True)
class Stretch:
    """The pieces of a funnel along the walk: the closed loop, the reference and the nominal
    splines, the scaling (T, T^-1), the chain walk with the index of its sample at the start, and
    for the sampled law its sample nodes (None: the continuous law)."""

    loop: ModeLoop
    reference: HermiteNominal
    nominal: HermiteNominal
    T: np.ndarray
    Ti: np.ndarray
    sim: Any
    k_sim: int
    steps: int
    samples: np.ndarray | None = None


def check_stretch_mode(model: Model, mode: str, *, single_support: bool = False) -> None:
    """Refuse (:class:`OptionError`) a ``mode`` that is not a mode of ``model``, or with
    ``single_support`` one that is not a single-support mode (every link driven)."""
    names = [m for m in model.mode_names
             if not single_support or model.mode(m).n_drives == len(model.mode(m).links)]
    if mode not in names:
        kind = "a single-support mode" if single_support else "a mode"
        raise OptionError(f"tube: mode must be {kind} of {model.name} ({', '.join(names)}), got {mode!r}")


def feet_span(sim, k: int) -> float:
    """x_L - x_R (m) of the chain walk's welded feet at its sample k (a double-support phase: the
    span :class:`hybridwalk.tube.closed_loop.ModeLoop` needs there)."""
    return float(sim.ankle_left[k, 0] - sim.ankle_right[k, 0])


def walk_stretch(model: Model, gains: Gains, artifacts, options: FunnelOptions = FunnelOptions()) -> Stretch:
    """The stretch of the module docstring: the default walk simulated on the mode chains, its
    state ``at`` s into the middle phase of ``mode``, the reference spline through the walk's 1 ms
    samples there, and the nominal from that state (one RK4 step per window)."""
    o = options
    check_stretch_mode(model, o.mode)
    walk = default_walk(artifacts)
    sim = simulate(artifacts, gains, walk, SimOptions(feedforward=o.feedforward))
    phases = [s for s in sim.segments() if s[0] == o.mode]
    if not phases:
        raise OptionError(f"tube: the default walk has no {o.mode} phase")
    _, a, b = phases[len(phases) // 2]
    dt = float(walk.t[1] - walk.t[0])
    steps = round(o.duration / dt)
    i0 = int(np.searchsorted(walk.t, a + o.at - 1e-9))
    if walk.t[i0] + steps * dt > b + SWITCH_REACH or i0 < 2 or i0 + steps + 3 > len(walk.t):
        raise OptionError(f"tube: the stretch {a + o.at:.3f}-{a + o.at + o.duration:.3f} s leaves the {o.mode} phase "
                          f"{a:.3f}-{b:.3f} s by more than {1e3 * SWITCH_REACH:g} ms")
    mode, mg = model.mode(o.mode), gains.mode(o.mode)
    reference = reference_spline(walk, o.mode, i0, i0 + steps)
    k_sim = int(np.searchsorted(sim.t, walk.t[i0] - 1e-9))
    span = feet_span(sim, k_sim) if mode.n_drives != len(mode.links) else None
    loop = ModeLoop(artifacts, mode, mg, reference, o.feedforward, span)
    T, Ti = fu.deflection_scaling(mode, mg)
    y0 = to_deflections(sim.x[k_sim] @ np.linalg.pinv(embedding(model, o.mode)).T, np.asarray(mode.S, float))
    nodes = fu.refined_nodes(reference, 2, 2 + steps, o.per_ms)
    if o.law == "continuous":
        return Stretch(loop, reference, fu.nominal_along(loop, y0, nodes), T, Ti, sim, k_sim, steps)
    samples = np.isin(nodes, reference.t)                          # the walk's 1 ms control instants
    return Stretch(loop, reference, held_nominal(loop, reference, y0, nodes, samples), T, Ti, sim, k_sim, steps,
                   samples)


def funnel_along_walk(model: Model, gains: Gains, artifacts, options: FunnelOptions = FunnelOptions(), *,
                      workers: int = 1) -> FunnelRun:
    """The funnel of the module docstring along :func:`walk_stretch`, in ``workers`` processes."""
    return funnel_on_stretch(model, walk_stretch(model, gains, artifacts, options), options, workers=workers)


def funnel_on_stretch(model: Model, st: Stretch, options: FunnelOptions, *, workers: int = 1) -> FunnelRun:
    """:func:`funnel_along_walk` on a stretch at hand (:func:`walk_stretch` of ``options``)."""
    o = options
    mode = model.mode(o.mode)
    n = len(mode.links)
    try:
        F = fu.funnel(st.loop, st.reference, st.nominal, st.T, st.Ti, o.radius, o.decay, defect_pieces=o.defect_pieces,
                      workers=workers, samples=st.samples, box=o.box, jump_weight=o.jump_weight)
    except ValueError as exc:                     # no metric: nothing to check, nothing claimed
        t0, t1 = float(st.nominal.t[0]), float(st.nominal.t[-1])
        return FunnelRun(None, {"kind": "funnel_walk", "verdict": "not_found", "message": str(exc), "mode": o.mode,
                                "t0": t0, "t1": t1, "windows": len(st.nominal.t) - 1, "options": dict(o.__dict__),
                                "joints": [link.joint for link in mode.links],
                                "claim": f"No funnel: {exc}. Nothing is claimed for this stretch."})
    return FunnelRun(F, _record(model, o, F, st.nominal, st.reference, st.sim, st.k_sim, st.steps, n, st.loop))


def _record(model: Model, o: FunnelOptions, F: fu.Funnel, nominal: HermiteNominal, reference: HermiteNominal,
            sim, k_sim: int, steps: int, n: int, loop: ModeLoop) -> dict[str, Any]:
    """The plain record: verdict, claim, the proved half-widths and tracking bounds per joint, the
    largest voltage, the support foot's reaction (its normal force, friction and centre of
    pressure: :func:`_contact_record`), the simulated errors and centre of pressure beside them,
    and every matrix the check used."""
    t0, t1 = float(nominal.t[0]), float(nominal.t[-1])
    K = len(nominal.t) - 1
    certified = F.verdict == "certified"
    names = [link.joint for link in model.mode(o.mode).links]
    rec: dict[str, Any] = {"kind": "funnel_walk", "verdict": F.verdict, "message": F.message, "mode": o.mode,
                           "decay_used": F.decay,
                           "t0": t0, "t1": t1, "windows": K, "options": dict(o.__dict__), "joints": names}
    u = F.bounds.voltage.max(axis=0)
    rec |= {"rate_max": float(F.bounds.rate.max()), "defect_max": float(F.bounds.defect.max()),
            "voltage_max": as_lists(u), "rho0": F.rho0} | _contact_record(F.bounds)
    for key in ("rate_max", "defect_max"):
        rec[key] = _finite(rec[key])
    lag_windows = _lag_windows(nominal, reference, n)
    lag = lag_windows.max(axis=0)
    x_sim = sim.x[k_sim:k_sim + steps + 1] @ np.linalg.pinv(embedding(model, o.mode)).T    # the chain's states
    q_sim = x_sim[:, :n]
    simulated = np.abs(q_sim - sim.q_d[k_sim:k_sim + steps + 1] @ np.linalg.pinv(model.embedding(o.mode)).T).max(axis=0)
    t_sim = sim.t[k_sim:k_sim + steps + 1]
    _, cop = loop.support_reaction(to_deflections(x_sim, loop.S).T)
    ds = loop.double_support
    rec["fsm"] = None if ds else fsm_record(F.bounds, nominal, reference, fsm_inputs(sim, k_sim, o.mode, loop.weight))
    rec["switch_walk"] = next((float(s.t) for s in sim.switches if s.source == o.mode and t0 < s.t <= t1), None)
    if ds:
        entered = max(float(s.t) for s in sim.switches if s.target == o.mode and s.t <= t0 + 1e-9)
        rec |= {"span": loop.span, "entered_walk": entered, "dwell": float(sim.fsm.dwell)}
    rec |= {"nominal_lag_max": as_lists(lag), "simulated_error_max": as_lists(simulated),
            "simulated_t": as_lists(t_sim), "simulated_deviation": as_lists(np.abs(q_sim - nominal(t_sim)[:, :n])),
            "simulated_cop": as_lists(cop)}
    if loop.foot is not None:
        rec["foot"] = {"sole_height": loop.foot.sole_height, "heel": loop.foot.heel, "toe": loop.foot.toe}
    law = ("the paper's PDD law with gravity compensation at the reference, " +
           ("evaluated at the walk's 1 ms control instants and held in between (as the walk's controller)"
            if o.law == "sampled" else "continuous in time") + FEEDFORWARD_WORDS[o.feedforward])
    if certified:
        P0 = F.metric[0] if F.law is None else start_metric(F.metric[0])
        start = F.rho0 * np.sqrt(np.diag(np.linalg.inv(P0)))[:n]
        half = F.half_widths.max(axis=0)[:n]
        track = up(lag_windows + F.half_widths[:, :n]).max(axis=0)
        rec |= {"start_half_width": as_lists(start), "half_width_max": as_lists(half),
                "tracking_bound_max": as_lists(track), "half_width_windows": as_lists(F.half_widths[:, :n])}
        held = (f"both feet welded {1e3 * abs(loop.span):.4g} mm apart, the legs moving as their average with each "
                "motor's spring on its own leg, as the chain plant's" if ds else "support foot held")
        rec["claim"] = (f"For the {o.mode.upper()} mode model of {model.name} ({held}; {law}, the voltage "
                        f"as the law gives it, at most {u.max():.3g} V over the funnel; "
                        f"{contact_words_ds(F.bounds) if ds else contact_words(F.bounds)}), along the planned reference from "
                        f"{t0:.3f} s to {t1:.3f} s: every solution that starts within the ellipsoid around the "
                        f"chain walk's state at {t0:.3f} s (link-angle half-widths up to {start.max():.3g} rad) stays "
                        f"in the funnel (link-angle half-widths up to {half.max():.3g} rad) for the whole stretch"
                        + (dwell_words(rec, t1) if ds else fsm_words(rec['fsm'], o.mode, rec['switch_walk']))
                        + ". Not covered: the rest of the gait, the "
                        + ("switch before the stretch and what follows the one in it" if not ds and switch_proved(rec["fsm"])
                           else "switches before and after the stretch")
                        + ", the impacts, the physical plants' "
                        "contacts" + (", the controller's 1 kHz sampling." if o.law == "continuous" else "."))
    else:
        L, _ = fu.longest_prefix(F.bounds, np.diff(nominal.t))
        rec["longest_funnel_windows"] = L
        rec["claim"] = f"No funnel: {F.message}. Nothing is claimed for this stretch."
    rec["check"] = {"t": as_lists(nominal.t), "x": as_lists(nominal.x), "m": as_lists(nominal.m),
                    "m_end": as_lists(nominal.m_end),
                    "reference": {"t": as_lists(reference.t), "x": as_lists(reference.x), "m": as_lists(reference.m)},
                    "P_upper_f32_base64": pack_upper(F.metric)}
    if F.law is not None:
        rec["check"]["P_end_upper_f32_base64"] = pack_upper(F.law.P_end[_jumps(F.law.samples)])
    return rec


def _jumps(samples: np.ndarray) -> np.ndarray:
    """The nodes where the sampled law's metric jumps: the sample nodes but the first and last."""
    k = np.flatnonzero(samples)
    return k[(k > 0) & (k < len(samples) - 1)]


def _finite(x: float) -> float | None:
    """A float for the record, None for an unbounded one (JSON has no infinity)."""
    return float(x) if np.isfinite(x) else None


def _contact_record(b: fu.WindowBounds) -> dict[str, Any]:
    """The support foot's reaction over the funnel, for the record (every window's box): the
    smallest normal force (N), the largest |F_x| / F_z (None: unbounded), the smallest centre of
    pressure margins to the heel and to the toe (m; None: unbounded) and per window (the
    re-check compares them)."""
    margin = b.cop_margin.min(axis=0)
    return {"normal_force_min": float(b.normal_force.min()), "friction_needed_max": _finite(b.friction.max()),
            "cop_margin_min": [_finite(v) for v in margin],
            "cop_margin_windows": [[_finite(v) for v in row] for row in b.cop_margin]}








def _lag_windows(nominal: HermiteNominal, reference: HermiteNominal, n: int) -> np.ndarray:
    """max |q_nom(t) - q_d(t)| over each window (K, n), enclosed: the nominal's and the reference's
    splines over the window (:meth:`hybridwalk.tube.nominal.HermiteNominal.over`), subtracted."""
    k = np.arange(len(nominal.t) - 1)
    h = nominal.t[k + 1] - nominal.t[k]
    _, p, _, _ = nominal.over(k, 0.0, up(h)[:, None])
    _, qd, _, _ = reference.over(*fu.reference_piece(reference, nominal.t[k], nominal.t[k + 1]))
    return (p[:, :n] - qd).mag()


def write_funnel(model: Model, run: FunnelRun, out: str | Path) -> Path:
    """Write ``out/<model>/tube.json`` (atomically)."""
    return write_file(output_path(out, model.name, TUBE_FILE), tube_bytes(run.record))


def tube_bytes(record: dict[str, Any]) -> bytes:
    """tube.json as written: compact JSON (the check's arrays are most of it), keys sorted, no NaN."""
    return (json.dumps(record, separators=(",", ":"), sort_keys=True, allow_nan=False) + "\n").encode()


def recheck_funnel(record: dict[str, Any], model: Model, mode_gains, artifacts, *, workers: int = 1) -> str:
    """Re-check a tube.json record from its own data: the nominal, the reference and the metric
    it stores, the model and gains, every window's bounds recomputed and the funnel propagated
    from the stored rho_0. "" when the record follows (same verdict, and for a certified one the
    stored half-widths, tracking bounds and contact bounds (``normal_force_min``,
    ``friction_needed_max``, ``cop_margin_min``, ``cop_margin_windows``) are the recomputed ones,
    to the last bit), else why not. A record that certifies nothing claims nothing and is not
    re-checked. ``mode_gains``:
    the :class:`hybridwalk.model.gains.ModeGains` of the record's mode the funnel is to be about;
    ``workers``: processes for the windows' bounds."""
    if record.get("verdict") != "certified":
        return ""
    try:
        o, nominal, reference, samples, P, P_end, rho0, decay = _parsed(record, model)
        span = _span(record, model.mode(o.mode))
    except (KeyError, TypeError, ValueError, IndexError, OptionError) as exc:
        return f"the record is malformed ({type(exc).__name__}: {str(exc)[:80]})"
    mode, mg = model.mode(o.mode), mode_gains
    d = 2 * (len(mode.links) + mode.n_drives)
    loop = ModeLoop(artifacts, mode, mg, reference, o.feedforward, span)
    T, Ti = fu.deflection_scaling(mode, mg)
    law = None if samples is None else SampledLaw(samples, P_end, held_voltages(loop, reference, nominal, samples),
                                                  law_matrix(loop, T, Ti))
    b = fu.stretch_bounds(loop, reference, nominal, T, Ti, P, fu.box_radius(P, d, o.radius, o.box), o.defect_pieces,
                          workers=workers, law=law)
    F = fu.check_funnel(b, np.diff(nominal.t), rho0, decay)
    if F.verdict != record["verdict"]:
        return f"the recomputed verdict is {F.verdict} ({F.message}), the record says {record['verdict']}"
    n = len(mode.links)
    if F.verdict == "certified":
        track = up(_lag_windows(nominal, reference, n) + F.half_widths[:, :n]).max(axis=0)
        if not (np.array_equal(F.half_widths.max(axis=0)[:n], np.asarray(record["half_width_max"], float))
                and np.array_equal(F.half_widths[:, :n], np.asarray(record["half_width_windows"], float))
                and np.array_equal(track, np.asarray(record["tracking_bound_max"], float))):
            return "the recomputed half-widths or tracking bounds differ from the record's"
        recomputed = _contact_record(F.bounds)
        if any(record.get(key) != value for key, value in recomputed.items()):
            return "the recomputed contact bounds (normal force, friction, centre of pressure) differ from the record's"
        stored = record.get("fsm")
        if loop.double_support:
            return "" if stored is None else "a double-support record has no FSM guard bounds"
        try:
            inputs = {k: float(stored[v]) for k, v in (("F_low", "F_low"), ("filter_tau", "filter_tau"),
                                                      ("band", "contact_band"), ("t_before", "t_before"),
                                                      ("F0_walk", "F0_walk"))}
            inputs |= {k: float(stored["switch"][k]) for k in ("F_high", "F0_max")}
        except (KeyError, TypeError, ValueError, AttributeError):
            return "the record's fsm entry is malformed"
        if fsm_record(F.bounds, nominal, reference, inputs) != stored:
            return "the recomputed FSM guard bounds (swing clearance, filtered support force) differ from the record's"
    return ""


def _span(record: dict[str, Any], mode) -> float | None:
    """The feet's span of a double-support record (a finite number, else ValueError); None in single support."""
    if mode.n_drives == len(mode.links):
        return None
    span = record.get("span")
    if isinstance(span, bool) or not isinstance(span, (int, float)) or not np.isfinite(span) or abs(span) > 2.0:
        raise ValueError(f"a double-support record needs the feet's span (m), got {span!r}")
    return float(span)


def _parsed(record: dict[str, Any], model: Model) -> tuple:
    """(options, nominal, reference, samples or None, P, P_end or None, rho_0, decay) of a
    tube.json record; KeyError, TypeError, ValueError, IndexError or OptionError when malformed."""
    o = FunnelOptions(**record["options"])
    c = record["check"]
    nominal = HermiteNominal(*(np.asarray(c[k], float) for k in ("t", "x", "m", "m_end")))
    ref = c["reference"]
    reference = HermiteNominal(*(np.asarray(ref[k], float) for k in ("t", "x", "m")))
    mode = model.mode(o.mode)
    d = 2 * (len(mode.links) + mode.n_drives)
    samples = np.isin(nominal.t, reference.t) if o.law == "sampled" else None
    P = unpack_upper(c["P_upper_f32_base64"], d if samples is None else 2 * d)
    if len(P) != len(nominal.t):
        raise ValueError(f"{len(P)} metric nodes for {len(nominal.t)} nodes")
    P_end = None
    if samples is not None:
        P_end, jumps = P.copy(), _jumps(samples)
        P_end[jumps] = unpack_upper(c["P_end_upper_f32_base64"], 2 * d)[:len(jumps)]
    return o, nominal, reference, samples, P, P_end, float(record["rho0"]), float(record["decay_used"])


@dataclass(frozen=True)
class FunnelStarts:
    """Random start states of a certified record's funnel (:func:`funnel_starts`): the record's
    options, nominal, reference and sample nodes (None: the continuous law), the proved link-angle
    half-widths per window (K, n), and the start states y (dim, count) in the mode's deflection
    coordinates (:func:`hybridwalk.tube.closed_loop.to_deflections`)."""

    options: FunnelOptions
    nominal: HermiteNominal
    reference: HermiteNominal
    samples: np.ndarray | None
    half_widths: np.ndarray
    y: np.ndarray

    def reference_at(self, k: int, *, rate: bool = False):
        """q_d at node k (a sample node of the walk's 1 ms reference), in the mode's coordinates;
        with ``rate`` the pair (q_d, q_d') (:func:`hybridwalk.tube.sampled.reference_at`)."""
        return reference_at(self.reference, self.nominal.t[k], rate=rate)


def funnel_starts(record: dict[str, Any], model: Model, mode_gains, *, count: int = 200, seed: int = 0) -> FunnelStarts:
    """``count`` random points of a certified record's start set z^T S_0 z <= rho_0^2 (y = y_nom(t_0)
    + T z), half of them on its boundary, drawn with the generator of ``seed``: the starts of
    :func:`simulate_in_funnel` and of :mod:`hybridwalk.tube_plants`."""
    o, nominal, reference, samples, P, _, rho0, _ = _parsed(record, model)
    T, _ = fu.deflection_scaling(model.mode(o.mode), mode_gains)
    S0 = P[0] if samples is None else start_metric(P[0])
    rng = np.random.default_rng(seed)
    v = rng.normal(size=(len(S0), count))
    v /= np.linalg.norm(v, axis=0)
    v[:, count // 2:] *= rng.uniform(size=count - count // 2) ** (1.0 / len(S0))      # inside the ball
    z0 = rho0 * np.linalg.solve(np.linalg.cholesky(S0).T, v)                # z0^T S0 z0 = rho0^2 |v|^2
    return FunnelStarts(o, nominal, reference, samples, np.asarray(record["half_width_windows"], float),
                        nominal.x[0][:, None] + T @ z0)


def funnel_solutions(record: dict[str, Any], model: Model, mode_gains, artifacts, *, count: int = 200,
                     substeps: int = 10, seed: int = 0) -> Iterator[tuple[int, np.ndarray]]:
    """(k, y) after each window k: the states y (dim, count) at node k + 1 of ``count`` solutions
    of a certified record's closed loop (its mode, gains and law) from random points of its start
    set, half of them on its boundary (:func:`funnel_starts`). RK4 with ``substeps`` steps per
    window; with the sampled law each solution's voltage is recomputed from its own state at every
    sample and held. A simulation beside the proof: it can refute a wrong certificate, it does not
    make one."""
    st = funnel_starts(record, model, mode_gains, count=count, seed=seed)
    nominal, samples, y = st.nominal, st.samples, st.y
    mode = model.mode(st.options.mode)
    loop = ModeLoop(artifacts, mode, mode_gains, st.reference, st.options.feedforward, _span(record, mode))
    for k in range(len(nominal.t) - 1):
        t0, h = nominal.t[k], (nominal.t[k + 1] - nominal.t[k]) / substeps
        if samples is not None and samples[k]:
            u = loop.voltage(y, *(np.repeat(v[:, None], count, axis=1) for v in st.reference_at(k, rate=True)))
        g = ((lambda t, x: loop.rhs_held(x, u)) if samples is not None else loop.f)
        for j in range(substeps):
            y = rk4_step(g, t0 + j * h, y, h)
        yield k, y


def simulate_in_funnel(record: dict[str, Any], model: Model, mode_gains, artifacts, *, count: int = 200,
                       substeps: int = 10, seed: int = 0) -> np.ndarray:
    """Per joint (n,), the largest |q_i - q_nom,i(t)| / (the proved half-width of its window) over
    the nodes of :func:`funnel_solutions`: below 1, every one stayed inside."""
    n = len(model.mode(record["mode"]).links)
    nominal_x, hw = np.asarray(record["check"]["x"], float), np.asarray(record["half_width_windows"], float)
    worst = np.zeros(n)
    for k, y in funnel_solutions(record, model, mode_gains, artifacts, count=count, substeps=substeps, seed=seed):
        worst = np.maximum(worst, np.abs(y[:n] - nominal_x[k + 1][:n, None]).max(axis=1) / hw[k])
    return worst
