"""Stage 9: gains chosen for the certified funnel (issue 14, item 7), ``hybridwalk tube --synthesise``.

**Objective.** For the stretch of :class:`hybridwalk.tubes.FunnelOptions` (its mode, start, box
shape and largest half-width ``radius``, decay, windows, law and feedforward: with a feedforward
the gains are chosen for that law, and written to :func:`tuning_files`' names) and gains K, the certified funnel
gives per link angle i the tracking bound b_i(K) (rad, the record's ``tracking_bound_max``: the
largest |q_i - q_d,i| over the stretch of every solution that starts in the funnel's start set,
the nominal's lag behind the reference plus the funnel's proved half-width) and the start
half-width s_i(K) = rho_0 sqrt((P_0^-1)_ii) (``start_half_width``: the projection of the start
ellipsoid). ``objective="tracking"`` (the default: the certified tube radius around the reference,
issue 14's "minimise the certified tube radius") maximises

    J(K) = -max_i b_i(K)    (rad),

``objective="start"`` maximises J(K) = min_i s_i(K) (rad; every link angle alone may start J off
the chain walk's state). A funnel that is not certified, or whose largest |u| over the funnel
(``voltage_max``, a rigorous bound) exceeds the drive limit u_max of some drive (the model's
shipped drive limits, :func:`hybridwalk.model.drives.shipped_drive_limits`; without them the
voltage budget of :class:`hybridwalk.synthesis.tuning.TuningOptions` on every drive), has the worst
J: -1 rad for "tracking", 0 for "start".

The stretch is located in each candidate's own chain walk (``at`` s after the start of its middle
phase of the mode, :func:`hybridwalk.tubes.walk_stretch`): the gains move the walk's switches, so
the funnels of different gains may start at different times (each record entry gives its ``t0``).
Each summary keeps both the tracking bound and the start half-widths, whichever the objective.

**Search space and conditions.** Uniform gains z = (k1, k2, k3) of the stretch's mode (the source
of a mirror: its mirror follows), every other mode keeping the starting gains; a candidate must
satisfy the per-mode theorems' conditions with margins and the voltage budget
(:func:`hybridwalk.synthesis.tuning.gain_conditions`, against the certified torus alpha of the mode,
:func:`hybridwalk.bounds.alpha.alpha_bound`), checked before its funnel is computed. The search is
:func:`hybridwalk.synthesis.tuning.log_gain_search` (Nelder-Mead in log-gains from the starting
gains, as ``hybridwalk tune --switched``) with at most ``max_evaluations`` evaluations, its cost
-J (in mrad for "start"); the winner is the evaluated point of largest J (the start's J is the first evaluation).

**What is rigorous.** Each search evaluation is a certified funnel (:func:`hybridwalk.tubes.funnel_along_walk`)
over a *shorter* stretch (``search_duration`` s from the same start): rigorous for that stretch,
and only a proxy for the full one. The winner and the starting gains are then both certified over
the full stretch of the options, and the gains written are the winner's only when its full-stretch
J is larger than the starting gains' (else the starting gains are kept, and the record says so):
the result is never worse than the start on the full stretch, by certified numbers. Deterministic:
a fixed search with no random numbers, and funnels that do not depend on the worker count, so the
same inputs give the same gains file and record (wall times are printed, not recorded).
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from typing import Any

import numpy as np

from hybridwalk.bounds.alpha import alpha_bound
from hybridwalk.errors import GainsError, OptionError
from hybridwalk.model.chain import Model
from hybridwalk.model.drives import DriveLimits, drive_limits_path, shipped_drive_limits
from hybridwalk.model.gains import Gains, ModeGains, gains_to_toml
from hybridwalk.model.postures import nominal_postures
from hybridwalk.per_mode.regulation import derive_closed_loops
from hybridwalk.tube.gain_sets import GAIN_FILES
from hybridwalk.synthesis.tuning import (TuningOptions, gain_conditions, holding_voltage, log_gain_search, options_dict,
                                        uniform_gains, with_mode_gains)
from hybridwalk.tubes import FunnelOptions, check_stretch_mode, funnel_along_walk

__all__ = ["TubeTuningOptions", "TubeTuning", "tube_objective", "tuning_files", "synthesise_tube_gains", "GAINS_FILE", "RECORD_FILE",
           "SOURCE", "OBJECTIVES"]

#: The files ``hybridwalk tube --synthesise`` writes into OUT/<model>/ for the paper's law (the
#: gains file is the one the funnel comparison reads, :data:`hybridwalk.tube.gain_sets.GAIN_FILES`);
#: with a feedforward, :func:`tuning_files`.
GAINS_FILE = dict((key, name) for key, _, name in GAIN_FILES)["tube"]
RECORD_FILE = "gains-tube.json"
#: The provenance of the gains this synthesis makes (Gains.source).
SOURCE = "hybridwalk tube --synthesise"
#: The largest search budget (evaluations).
MAX_EVALUATIONS = 200
#: The objectives (module docstring), and what each record says J is.
OBJECTIVES = {"tracking": "J = -(the largest certified tracking bound |q - q_d| over link angles and the stretch, rad), "
                          "-1 when the funnel is not certified or its |u| exceeds the drive limit",
              "start": "J = min over link angles of the certified start half-width (rad), 0 when the funnel is "
                       "not certified or its |u| exceeds the drive limit"}


@dataclass(frozen=True)
class TubeTuningOptions:
    """The full stretch ``funnel`` (what the winner is certified over), the search stretch's
    length ``search_duration`` (s, from the same start, at most the full one), the Nelder-Mead
    budget ``max_evaluations``, the per-mode ``conditions`` and the ``objective`` (one of
    :data:`OBJECTIVES`)."""

    funnel: FunnelOptions = FunnelOptions()
    search_duration: float = 0.005
    max_evaluations: int = 40
    conditions: TuningOptions = TuningOptions()
    objective: str = "tracking"

    def __post_init__(self) -> None:
        if self.objective not in OBJECTIVES:
            raise OptionError(f"tube --synthesise: the objective must be one of {', '.join(OBJECTIVES)}, "
                              f"got {self.objective!r}")
        v = self.search_duration
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or not (
                1e-3 <= v <= self.funnel.duration):
            raise OptionError(f"tube --synthesise: the search duration must be a number in [0.001, "
                              f"{self.funnel.duration:g}] s (the stretch's duration), got {v!r}")
        m = self.max_evaluations
        if isinstance(m, bool) or not isinstance(m, int) or not 1 <= m <= MAX_EVALUATIONS:
            raise OptionError(f"tube --synthesise: max_evaluations must be an integer in [1, {MAX_EVALUATIONS}], "
                              f"got {m!r}")

    @property
    def search(self) -> FunnelOptions:
        """The search stretch's funnel options."""
        return dataclasses.replace(self.funnel, duration=float(self.search_duration))


@dataclass(frozen=True, eq=False)
class TubeTuning:
    """The synthesis: the gains to write, whether they are the search's winner (else the
    starting gains), and the plain record (``gains-tube.json``)."""

    gains: Gains
    improved: bool
    record: dict[str, Any]

    def gain_file(self) -> str:
        """The gains file's text, with a header saying how it was made."""
        return gains_to_toml(self.gains, header=_header(self.record))

    def record_text(self) -> str:
        """The record as written (``gains-tube.json``): JSON, keys sorted, no NaN."""
        return json.dumps(self.record, indent=1, sort_keys=True, allow_nan=False) + "\n"


def tuning_files(feedforward: str) -> tuple[str, str]:
    """(gains file, record file) of the synthesis for the law with ``feedforward``: GAINS_FILE and
    RECORD_FILE for the paper's law, ``gains-tube-<feedforward>.toml`` and ``.json`` otherwise (the
    comparison reads the ``rates`` one, :data:`hybridwalk.tube.gain_sets.FILE_FEEDFORWARDS`)."""
    if feedforward == "none":
        return GAINS_FILE, RECORD_FILE
    return f"gains-tube-{feedforward}.toml", f"gains-tube-{feedforward}.json"


def tube_objective(record: dict[str, Any], u_max: np.ndarray, objective: str = "tracking") -> float:
    """J of the module docstring from a funnel record, when certified with |u| <= u_max on every
    drive: minus the largest tracking bound (``objective="tracking"``) or the smallest start
    half-width (``"start"``), rad; else the worst value, -1 or 0."""
    if objective not in OBJECTIVES:
        raise ValueError(f"tube_objective: objective must be one of {', '.join(OBJECTIVES)}, got {objective!r}")
    if record["verdict"] != "certified" or np.any(np.asarray(record["voltage_max"]) > u_max):
        return -1.0 if objective == "tracking" else 0.0
    if objective == "tracking":
        return -float(max(record["tracking_bound_max"]))
    return float(min(record["start_half_width"]))


def _summary(record: dict[str, Any], u_max: np.ndarray, g: ModeGains, objective: str) -> dict[str, Any]:
    """What the record of the synthesis keeps of one funnel."""
    out = {"K1": float(g.K1[0]), "K2": float(g.K2[0]), "K3": float(g.K3[0]), "verdict": record["verdict"],
           "objective": tube_objective(record, u_max, objective), "voltage_max": record.get("voltage_max"),
           "within_drive_limit": bool(record["verdict"] == "certified"
                                      and np.all(np.asarray(record["voltage_max"]) <= u_max))}
    for key in ("start_half_width", "half_width_max", "tracking_bound_max", "rho0", "t0", "t1", "claim", "message"):
        if key in record:
            out[key] = record[key]
    return out


def _drive_limit(model: Model, mode: str, conditions: TuningOptions) -> tuple[np.ndarray, str]:
    """u_max per drive of the mode (V) and where it comes from."""
    limits = (shipped_drive_limits(model) if drive_limits_path(model) is not None
              else DriveLimits.voltage_only(model, conditions.voltage_limit))
    return limits.mode_bounds(model, mode)[0], limits.source


def synthesise_tube_gains(model: Model, start: Gains, artifacts, options: TubeTuningOptions = TubeTuningOptions(), *,
                          workers: int = 1, say=lambda msg: None) -> TubeTuning:
    """The synthesis of the module docstring from the gains ``start`` (uniform over the tuned
    mode's drives), the funnels' bounds in ``workers`` processes (the result does not depend on
    it); ``say`` receives a progress line per step."""
    o = options
    check_stretch_mode(model, o.funnel.mode, single_support=True)
    tuned = model.mode(o.funnel.mode).mirror_of or o.funnel.mode
    g0 = start.mode(tuned)
    if not all(np.allclose(k, k[0]) for k in (g0.K1, g0.K2, g0.K3)):
        raise GainsError(f"{tuned}: the starting gains must be uniform over the drives")
    u_max, limit_source = _drive_limit(model, o.funnel.mode, o.conditions)
    say(f"the starting gains over the full stretch ({o.funnel.duration:g} s)")
    full_start = funnel_along_walk(model, start, artifacts, o.funnel, workers=workers).record
    derivations, loops = derive_closed_loops(model)
    alpha = alpha_bound(derivations[tuned], "torus", max_seconds=1e9).upper
    conditions = gain_conditions(model.mode(tuned), alpha, holding_voltage(loops[tuned], nominal_postures(model, tuned)),
                                 o.conditions)
    n = model.mode(tuned).n_drives
    evaluations: list[dict[str, Any]] = []

    def gains_at(z: np.ndarray) -> Gains:
        return with_mode_gains(start, model, tuned, ModeGains(*uniform_gains(n, z)), SOURCE)

    def cost(z: np.ndarray) -> float:
        say(f"evaluation {len(evaluations) + 1}: K1 {z[0]:.6g}, K2 {z[1]:.6g}, K3 {z[2]:.6g}")
        try:
            record = funnel_along_walk(model, gains_at(z), artifacts, o.search, workers=workers).record
        except OptionError as exc:             # this candidate's walk has no such stretch: nothing proved
            record = {"verdict": "not_found", "message": str(exc)}
        entry = _summary(record, u_max, ModeGains(*uniform_gains(n, z)), o.objective)
        evaluations.append(entry | {"conditions": [float(c) for c in conditions(z)]})
        return -(1e3 if o.objective == "start" else 1.0) * entry["objective"]      # below 1, as the search needs

    z0 = np.array([float(g0.K1[0]), float(g0.K2[0]), float(g0.K3[0])])
    search = log_gain_search(z0, conditions, o.conditions, cost, o.max_evaluations)
    winner = search.best_evaluated
    best = gains_at(winner)
    if np.array_equal(winner, search.start):                # no better point found: the start's funnel
        full_best = full_start
    else:
        say(f"the winner over the full stretch ({o.funnel.duration:g} s)")
        full_best = funnel_along_walk(model, best, artifacts, o.funnel, workers=workers).record
    j0, j1 = tube_objective(full_start, u_max, o.objective), tube_objective(full_best, u_max, o.objective)
    improved = j1 > j0
    record = {"kind": "tube_tuning", "model": model.name, "model_digest": model.digest, "tuned_mode": tuned,
              "objective": OBJECTIVES[o.objective],
              "funnel_options": dict(o.funnel.__dict__), "search_duration": float(o.search_duration),
              "max_evaluations": o.max_evaluations, "conditions": options_dict(o.conditions),
              "alpha_torus": float(alpha), "drive_limit_V": [float(v) for v in u_max], "drive_limit_source": limit_source,
              "search": {"evaluated_points": len(search.costs), "evaluations": evaluations},
              "start": _summary(full_start, u_max, g0, o.objective),
              "winner": _summary(full_best, u_max, best.mode(tuned), o.objective) | {
                  "conditions": [float(c) for c in conditions(winner)]},
              "chosen": "winner" if improved else "start"}
    chosen = best if improved else dataclasses.replace(start, source=SOURCE)
    return TubeTuning(chosen, improved, record)


def _header(record: dict[str, Any]) -> str:
    """The gains file's header: provenance, options, the certified objective of the start and
    of the winner over the full stretch, and which was kept."""
    s, w, f = record["start"], record["winner"], record["funnel_options"]
    return (f"Gains for model {record['model']} (digest {record['model_digest'][:16]}), produced by `{SOURCE}`;\n"
            "do not edit by hand: rerun the synthesis instead (hybridwalk/tube_tuning.py).\n"
            f"objective: {record['objective']}; funnel {f}, searched over {record['search_duration']:g} s with at "
            f"most {record['max_evaluations']} evaluations; conditions {record['conditions']}\n"
            f"{record['tuned_mode']}: start K1 {s['K1']:.6g}, K2 {s['K2']:.6g}, K3 {s['K3']:.6g}: J {s['objective']:.6g} "
            f"rad ({s['verdict']}); winner K1 {w['K1']:.6g}, K2 {w['K2']:.6g}, K3 {w['K3']:.6g}: J "
            f"{w['objective']:.6g} rad ({w['verdict']}); kept: the {record['chosen']}")
