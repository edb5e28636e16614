"""The ``switched`` section of certificate.json: DS / LSS / RSS certified together (docs/design.md §7).

What each entry proves, and about which system (:mod:`hybridwalk.switched.error_dynamics` builds them):

* ``common.linearisation``: a common quadratic Lyapunov function of the linearisations at the
  walking posture, in the physical 24-dimensional state (DS embedded, V_DS = x^T Phi^T P Phi x),
  resets included (G^T P_j G <= P_i): exponential stability under *arbitrary* switching. When the
  solver reports the LMIs infeasible, that is only the solver's word; ``common.linearisation_dual``
  then carries a certificate of infeasibility (dual matrices Z_i >= 0 per mode, W_ij >= 0 per
  reset with M = sum_i Phi_i (A_i Z_i + Z_i A_i^T) Phi_i^T + sum_ij (Phi_j G W G^T Phi_j^T -
  Phi_i W Phi_i^T) positive definite, :func:`hybridwalk.switched.dual.common_infeasibility`), re-checked in
  floating point and exactly: it proves that no P >= 0, P != 0, satisfies He(P_i A_i) <= 0 in
  every mode and the reset inequalities; only when it passed exactly is the common function's
  verdict ``refuted``. ``common.gravity_ldi``: the same for the gravity LDI over the joint box; the
  linearisations belong to the LDI, so if they have no common function the LDI has none.
* ``mode_wise.gravity_ldi``: for each mode alone, one quadratic function for the whole gravity
  LDI over the joint box (S-procedure): the mode's error dynamics with the gravity stiffness any
  time-varying element of its hull over the box (inertia frozen at the posture, Coriolis term
  dropped) decay exponentially at the certified rate; ``mode_wise.gravity_ldi_walk_envelope``: the
  same over the envelope of the simulated default walk (q and q_d, widened by
  ``options.envelope_margin``). ``mode_wise.linearisation``: eigenvalues.
* ``dwell_time``: Geromel-Colaneri certificates for the linearisations with the resets: every
  switching signal on the DS <-> SS graph that stays at least T_i in mode i is exponentially
  stable. ``uniform``: the smallest T* found by bisection (the same for every mode);
  ``ds_given_single_support``: the
  smallest DS dwell when single support lasts at least the gait's single support;
  ``at_gait``: the certificate at the gait's shortest stays. The stays are those of the default
  walk (:class:`hybridwalk.walk.gait.GaitTiming`: planned by the trajectory generator and simulated
  by the closed loop, the shorter of the two per mode).
* ``robust_dwell`` (optional, ``options.robust_segments``): piecewise-linear Lyapunov functions
  for the gravity LDIs (``walk_envelope`` and ``joint_box``) at the gait's shortest stays (robust
  version of ``at_gait``); where that fails, ``ds_dwell``: the shortest certified DS dwell with
  single support at the gait (bisection, :func:`hybridwalk.switched.dwell.robust_min_dwell`): how close it gets.
* ``tracking``: per-mode joint-error bounds for a moving reference, the equilibrium jumps at the
  switches and their combination across switches (:mod:`hybridwalk.switched.error_bounds`).
* ``gait_comparison``: the certified dwell times against the walk's shortest stays, row by row
  (:func:`hybridwalk.switched.results.gait_comparison`); ``covered`` says whether the
  linearisations' certificate holds there.
* ``switching_graph``: the transitions certified (DS <-> SS, those of ``resets``) and the FSM's
  transitions the certificates leave out (the direct SS -> SS rows of
  :data:`hybridwalk.model.modes.TRANSITIONS`): every dwell-time claim is about the DS <-> SS graph.

The pieces are typed (:mod:`hybridwalk.switched.results`, :mod:`hybridwalk.switched.error_bounds`,
verdicts from :mod:`hybridwalk.verdicts`; plain data by :mod:`hybridwalk.switched.records`), and
certificate.json holds their ``to_record()``: numbers, verdicts and codes, no prose (the report,
:mod:`hybridwalk.report.switched`, words them). Every result carries its verdict from the
independent re-check (float margins; ball-arithmetic (arb) and rational checks when ``options.exact``, else
``numerical``, never ``certified``), the solver and its status, and every matrix the check needs,
so a third party can redo it with numpy (README, "Switched-system certificates"). No wall times.
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from multiprocessing import get_context
from typing import Any, Callable

from hybridwalk.derivation.symbolic import Derivation
from hybridwalk.model.chain import Model
from hybridwalk.model.gains import Gains
from hybridwalk.model.modes import double_support_modes, state_names, switching_graph
from hybridwalk.per_mode.regulation import ClosedLoop
from hybridwalk.bounds.exact import ARB_PREC
from hybridwalk.switched import peak, tracking
from hybridwalk.switched.cache import CacheMiss, SolveCache, hits_only, using
from hybridwalk.switched.cache import current as current_cache
from hybridwalk.switched.check import FLOAT_MARGIN, verify
from hybridwalk.switched.dual import common_infeasibility
from hybridwalk.switched.dwell import DWELL_EPS, dwell_certificate, dwell_time, min_dwell, robust_dwell, robust_min_dwell
from hybridwalk.switched.lyapunov import LmiResult, common_lyapunov, mode_lyapunov
from hybridwalk.switched.sdp import CLARABEL_OPTIONS, SCS_OPTIONS
from hybridwalk.switched.systems import SwitchedSystem
from hybridwalk.switched.error_bounds import L1_OPTIONS, RATE_ALPHAS, Tracking, envelope_box, tracking_bounds
from hybridwalk.switched.error_dynamics import (ModeErrorDynamics, SwitchedOptions, error_dynamics, gravity_ldi,
                                                nominal_system)
from hybridwalk.switched.records import arr, lmi_record, mode_record, resets_record, spectrum_record, transition_key
from hybridwalk.switched.results import (CommonLyapunov, GaitComparison, ModeLdi, Retune, RobustBox, RobustDwell,
                                         gait_comparison)
from hybridwalk.walk.gait import GaitTiming, planned_gait

__all__ = ["SwitchedCertificate", "certify_switched", "gains_comparison", "Hints", "hints_from_record"]

Say = Callable[[str], None]
#: Search -> its answer in a previous certificate (:func:`hints_from_record`): where each search
#: starts its bracket (:mod:`hybridwalk.switched.bisection`); never trusted, never recorded.
Hints = dict[str, float]


def _number(x: Any) -> float | None:
    return float(x) if isinstance(x, (int, float)) and not isinstance(x, bool) and x == x and abs(x) < 1e300 else None


def hints_from_record(section: dict[str, Any]) -> Hints:
    """The answers of the searches in a previous certificate.json's ``switched`` section, as
    hints for the same searches of the next run: ``common/<system>`` decay rates,
    ``dwell_time/uniform``, ``dwell_time/ds_given_single_support/<mode>``,
    ``robust_dwell/<box>/ds_dwell`` and ``retune/robust_dwell/<box>/ds_dwell`` dwell times. Read
    as plain numbers only: anything missing or malformed is no hint (a hint only orders the
    trials of a search; the answer is what the trials verify)."""
    out: Hints = {}

    def get(rec: Any, *path: str) -> Any:
        for k in path:
            rec = rec.get(k) if isinstance(rec, dict) else None
        return rec

    def put(key: str, value: Any) -> None:
        if (v := _number(value)) is not None and v > 0:
            out[key] = v

    for system in ("linearisation", "gravity_ldi"):
        put(f"common/{system}", get(section, "common", system, "decay_rate"))
    uniform = get(section, "dwell_time", "uniform", "dwell")
    if isinstance(uniform, dict) and uniform:
        put("dwell_time/uniform", max((_number(v) or 0.0) for v in uniform.values()))
    given = get(section, "dwell_time", "ds_given_single_support")
    for m, rec in (given.items() if isinstance(given, dict) else ()):
        put(f"dwell_time/ds_given_single_support/{m}", get(rec, "dwell", m))
    for head, where in (("", ("robust_dwell",)), ("retune/", ("retune", "robust_dwell"))):
        boxes = get(section, *where)
        for box, rec in (boxes.items() if isinstance(boxes, dict) else ()):
            mode = get(rec, "ds_dwell", "mode")
            if isinstance(mode, str):
                put(f"{head}robust_dwell/{box}/ds_dwell", get(rec, "ds_dwell", "dwell", mode))
    return out


@dataclass(frozen=True)
class SwitchedCertificate:
    """The ``switched`` section of certificate.json (module docstring), typed; ``to_record()`` is
    what certificate.json holds.

    dyn, envelope_dyn : each mode's error dynamics over the joint box and over the walk's envelope
    graph, excluded   : the switching graph certified (DS <-> SS) and the FSM's transitions it leaves
                        out (the direct SS -> SS rows, :func:`hybridwalk.model.modes.switching_graph`)
    mode_ldi          : box -> mode -> that mode alone over the box (gravity LDI)
    uniform, ds_given, at_gait : the dwell-time certificates of the linearisations
    """

    model: Model
    options: SwitchedOptions
    gait: GaitTiming
    dyn: dict[str, ModeErrorDynamics]
    envelope_dyn: dict[str, ModeErrorDynamics] | None
    nominal: SwitchedSystem
    graph: tuple[tuple[str, str], ...]
    excluded: tuple[tuple[str, str], ...]
    common: CommonLyapunov
    mode_ldi: dict[str, dict[str, ModeLdi]]
    uniform: LmiResult
    ds_given: dict[str, LmiResult]
    at_gait: LmiResult
    robust: RobustDwell
    tracking: Tracking
    comparison: GaitComparison
    retune: Retune | None = None

    def to_record(self) -> dict[str, Any]:
        o = self.options
        out = {
            "options": {k: getattr(o, k) for k in ("T_max", "dwell_tol", "beta_tol", "reference_rate",
                                                   "reference_radius", "robust_segments", "robust_tol",
                                                   "envelope_margin", "exact")}
            | {"float_margin": FLOAT_MARGIN, "dwell_eps": DWELL_EPS, "arb_prec": ARB_PREC,
               "solvers": list(o.solvers), "scs_options": dict(SCS_OPTIONS),
               "clarabel_options": dict(CLARABEL_OPTIONS),
               "tracking_inflation": tracking.INFLATE, "rate_alphas": list(RATE_ALPHAS),
               "l1": dict(L1_OPTIONS, decay_fractions=list(peak.DECAY_FRACTIONS))},
            "gait": _gait_record(self.gait, envelope=True),
            "physical_state": state_names(self.model),
            "modes": {m: mode_record(self.model, e, {} if self.envelope_dyn is None
                                     else {"walk_envelope": self.envelope_dyn[m]})
                      for m, e in self.dyn.items()},
            "resets": resets_record(self.model, self.nominal.resets),
            "switching_graph": {"transitions": [transition_key(t) for t in self.graph],
                                "excluded_fsm_transitions": [transition_key(t) for t in self.excluded]},
            "symmetry": None if self.nominal.symmetry is None else {
                "modes": self.nominal.symmetry.modes,
                "maps": {m: arr(S) for m, S in self.nominal.symmetry.maps.items()},
                "common": arr(self.nominal.symmetry.common)},
            "common": self.common.to_record(),
            "mode_wise": {
                "linearisation": {m: spectrum_record(e.A) for m, e in self.dyn.items()},
                "gravity_ldi": {m: r.to_record() for m, r in self.mode_ldi["joint_box"].items()},
                "gravity_ldi_walk_envelope": ({m: r.to_record() for m, r in self.mode_ldi["walk_envelope"].items()}
                                              if "walk_envelope" in self.mode_ldi else None)},
            "dwell_time": {"uniform": lmi_record(self.uniform),
                           "ds_given_single_support": {m: lmi_record(r) for m, r in self.ds_given.items()},
                           "at_gait": lmi_record(self.at_gait)},
            "robust_dwell": self.robust.to_record(),
            "tracking": self.tracking.to_record(),
            "gait_comparison": self.comparison.to_record(),
        }
        if self.retune is not None:
            out["retune"] = self.retune.to_record()
        return out


def _gait_record(gait: GaitTiming, *, envelope: bool) -> dict[str, Any]:
    out = {"planned": gait.planned, "simulated": gait.simulated, "shortest_stay": gait.shortest(), "source": gait.source}
    if envelope:
        out["envelope"] = None if gait.envelope is None else {m: arr(v) for m, v in gait.envelope.items()}
    return out


def _common(nominal: SwitchedSystem, ldi: SwitchedSystem, options: SwitchedOptions,
            say: Say, hints: Hints | None = None) -> CommonLyapunov:
    """The common quadratic Lyapunov function of the linearisations, its dual certificate when the
    solver reports the LMIs infeasible (then the gravity LDI's is implied, not searched), else the
    gravity LDI's."""
    ex, hints = options.exact, hints or {}
    say("switched: common quadratic Lyapunov function (linearisations)")
    lin = common_lyapunov(nominal, beta_tol=options.beta_tol, exact=ex, progress=say, solvers=options.solvers,
                          hint=hints.get("common/linearisation"))
    if lin.verdict == "not_found" and lin.solver_status == "infeasible":
        say("switched: certificate of infeasibility of the common function (dual, linearisations)")
        return CommonLyapunov(lin, common_infeasibility(nominal, exact=ex, solvers=options.solvers), None)
    say("switched: common quadratic Lyapunov function (gravity LDI)")
    return CommonLyapunov(lin, None, common_lyapunov(ldi, beta_tol=options.beta_tol, exact=ex, progress=say,
                                                     solvers=options.solvers, hint=hints.get("common/gravity_ldi")))


def _mode_ldi(system: SwitchedSystem, mode: str, exact: bool, done: dict[str, ModeLdi],
              solvers: tuple[str, ...]) -> ModeLdi:
    """One mode's LDI certificate; a mirror image reuses its source's (mapped), re-verified."""
    sym = system.symmetry
    src = sym.modes[mode] if sym is not None else mode
    if src == mode or src not in done or not done[src].result.certified:
        return ModeLdi(mode, mode_lyapunov(system, mode, exact=exact, solvers=solvers))
    r = done[src].result
    S = sym.maps[src]
    P = {mode: S @ r.P[src] @ S.T}
    mult = {k.replace(f"[{src}]", f"[{mode}]"): v for k, v in r.multipliers.items()}
    sub = SwitchedSystem({mode: system.A[mode]}, {}, {mode: system.uncertainty[mode]})
    check = verify(sub, P, decay_rate=r.decay_rate, multipliers=mult, exact=exact)
    return ModeLdi(mode, LmiResult("mode", "certified" if check.ok else "check_failed", r.solver, r.solver_status, P,
                                   r.decay_rate, None, check.margins, check.exact, check.message, multipliers=mult),
                   mirror_of=src)


def _robust_part(part: str, system: SwitchedSystem, stays: dict[str, float], ds: tuple[str, ...],
                 options: SwitchedOptions, cache: SolveCache | None = None,
                 hint: float | None = None) -> tuple[LmiResult, SolveCache | None]:
    """One part of a box's robust check: ``"at_gait"``, the piecewise-linear certificate of its
    gravity LDI at the gait's shortest stays; ``"ds_dwell"``, the shortest certified DS dwell with
    single support at the gait (bracketed from ``hint``; independent of the first). Top level (a
    worker runs it); ``cache`` (the caller's, pickled) is used and handed back."""
    K, ex = options.robust_segments, options.exact
    with using(cache):
        if part == "at_gait":
            return robust_dwell(system, stays, segments=K, exact=ex, solvers=options.solvers), cache
        fixed = {k: t for k, t in stays.items() if k not in ds}
        return robust_min_dwell(system, ds[0], fixed, stays[ds[0]], max(fixed.values()), segments=K,
                                tol=options.robust_tol, exact=ex, solvers=options.solvers, hint=hint), cache


def _robust_of_parts(box: str, at_gait: LmiResult, ds_dwell: LmiResult | None, stays: dict[str, float],
                     ds: tuple[str, ...]) -> RobustBox:
    """A box's :class:`RobustBox` from its parts (the DS dwell only where the gait's stays fail)."""
    if at_gait.certified or ds_dwell is None:
        return RobustBox(box, at_gait)
    return RobustBox(box, at_gait, ds_dwell, ds[0], {k: t for k, t in stays.items() if k not in ds})


def _robust_box(box: str, system: SwitchedSystem, stays: dict[str, float], ds: tuple[str, ...],
                options: SwitchedOptions, cache: SolveCache | None = None,
                hint: float | None = None) -> tuple[RobustBox, SolveCache | None]:
    """Both parts of one box's robust check (:func:`_robust_part`), the second where the first fails."""
    r = _robust_part("at_gait", system, stays, ds, options, cache)[0]
    r2 = None if r.certified or not ds else _robust_part("ds_dwell", system, stays, ds, options, cache, hint)[0]
    return _robust_of_parts(box, r, r2, stays, ds), cache


Task = tuple[str, str]  # (whose gains: "certified" or "compared", box)
Job = tuple[Task, str]  # (task, part: "whole", "at_gait" or "ds_dwell"; :func:`_robust_part`)


def _task_hint(task: Task, hints: Hints) -> float | None:
    """The hint of a robust task's DS dwell search: its own previous answer; for the compared
    gains without one, the certified gains' answer over the same box."""
    gains, box = task
    own = hints.get(f"{'retune/' if gains == 'compared' else ''}robust_dwell/{box}/ds_dwell")
    return own if own is not None else hints.get(f"robust_dwell/{box}/ds_dwell")


class _RobustRun:
    """The robust dwell checks of independent tasks ((gains, box) -> (system, stays)), under way
    while the caller computes the rest of the certificate (issue 12: the workers solve while this
    process runs the common function, the dwell-time searches and the tracking bound; the results
    do not depend on it). Started by the constructor, collected by :meth:`result`.

    In ``options.workers`` processes when there are several (single-threaded Clarabel each); the
    SDP cache in use is handed to each worker and their answers merged back. With a cache, each
    task is first tried in this process on cached answers alone (each re-verified float and exact
    as a fresh one); only the tasks that have something to solve become jobs: one per worker at
    once, the rest when one is free or here (:meth:`result`; with one worker all here). No task
    runs without ``options.robust_segments`` (an empty result)."""

    def __init__(self, tasks: dict[Task, tuple[SwitchedSystem, dict[str, float]]], ds: tuple[str, ...],
                 options: SwitchedOptions, say: Say, hints: Hints | None = None):
        self.tasks, self.ds, self.options, self.hints, self.say = tasks, ds, options, hints or {}, say
        self.done: dict[Task, RobustBox] = {}
        self.rest: dict[Task, tuple[SwitchedSystem, dict[str, float]]] = {}
        self.pending: list[Job] = []
        self.parts: dict[Job, Any] = {}
        self.cache, self.pool, self.futures, self.workers = current_cache(), None, {}, 1
        if options.robust_segments <= 0:
            return
        say(f"switched: robust dwell checks ({options.robust_segments} segments): "
            + ", ".join(f"{g} gains over the {b.replace('_', ' ')}" for g, b in tasks))
        if self.cache is not None:
            # first in this process, re-verifying cached answers only (an unchanged re-run: no worker
            # process started); a task with a problem to solve is left to the workers (CacheMiss), its
            # partial work discarded (a copy of the cache, merged back only when the task completed)
            for t, (system, stays) in tasks.items():
                child = self.cache.child()
                try:
                    with hits_only():
                        self.done[t] = _robust_box(t[1], system, stays, ds, options, child, _task_hint(t, self.hints))[0]
                except CacheMiss:
                    continue
                self.cache.merge(child)
        self.rest = {t: v for t, v in tasks.items() if t not in self.done}
        # the jobs, longest first: over a joint box (which contains the envelope) the gait's stays are
        # expected to fail, so its DS dwell search starts at once beside its check at the stays (wasted
        # only if that check succeeds); other boxes run whole, the search only after a failed check.
        # The results do not depend on the order or on where a job runs.
        split = [t for t in self.rest if t[1] == "joint_box" and ds]
        self.pending = ([(t, "ds_dwell") for t in split] + [(t, "whole") for t in self.rest if t not in split]
                        + [(t, "at_gait") for t in split])
        workers = min(options.workers, len(self.pending))
        if self.rest:
            say("switched: robust dwell checks to solve: " + ", ".join(f"{g} gains over the {b.replace('_', ' ')}"
                                                                       for g, b in self.rest)
                + (f", in {workers} processes" if workers > 1 else ""))
        self.workers = workers
        if workers > 1:
            self.pool = ProcessPoolExecutor(workers, mp_context=get_context("spawn"))
            while self.pending and len(self.futures) < workers:
                self._submit(self.pending.pop(0))

    def _job(self, job: Job) -> tuple[Callable, tuple]:
        (t, part), rest = job, (*self.rest[job[0]], self.ds, self.options)
        return (_robust_box, (t[1], *rest)) if part == "whole" else (_robust_part, (part, *rest))

    def _submit(self, job: Job) -> None:
        f, args = self._job(job)
        self.futures[job] = self.pool.submit(f, *args, self.cache and self.cache.child(),
                                             _task_hint(job[0], self.hints))

    def _here(self, job: Job) -> None:
        (g, box), part = job
        if self.pool is not None:
            self.say(f"switched: robust dwell check ({part.replace('_', ' ')}) of the {g} gains over the "
                     f"{box.replace('_', ' ')} in this process (the workers are busy)")
        f, args = self._job(job)
        self.parts[job] = f(*args, self.cache, _task_hint(job[0], self.hints))[0]

    def result(self) -> dict[Task, RobustBox]:
        """Every task's :class:`RobustBox`. A job not yet started goes to a worker when one is
        free, else it runs in this process (which has finished its own work: with 2 workers, the
        two DS dwell searches there and the single checks here); then the workers' results are
        collected and the pool closed."""
        if self.rest:
            self.say("switched: the robust dwell checks' results (from the worker processes, or solved here)")
        try:
            while self.pending:
                job = self.pending.pop(0)
                if self.pool is not None and sum(not f.done() for f in self.futures.values()) < self.workers:
                    self._submit(job)
                else:
                    self._here(job)
            for job, f in self.futures.items():
                self.parts[job], used = f.result()
                if self.cache is not None:
                    self.cache.merge(used)
        finally:
            self.close()
        for t, (_, stays) in self.rest.items():
            self.done[t] = self.parts[(t, "whole")] if (t, "whole") in self.parts else _robust_of_parts(
                t[1], self.parts[(t, "at_gait")], self.parts[(t, "ds_dwell")], stays, self.ds)
        return {t: self.done[t] for t in self.tasks if t in self.done}

    def close(self) -> None:
        """Stop the workers (nothing more is solved; a no-op once :meth:`result` returned)."""
        if self.pool is not None:
            self.pool.shutdown(wait=True, cancel_futures=True)
            self.pool = None


def _robust(tasks: dict[Task, tuple[SwitchedSystem, dict[str, float]]], ds: tuple[str, ...], options: SwitchedOptions,
            say: Say, hints: Hints | None = None) -> dict[Task, RobustBox]:
    """The robust checks of independent tasks, started and collected at once (:class:`_RobustRun`)."""
    return _RobustRun(tasks, ds, options, say, hints).result()


def _robust_of(done: dict[Task, RobustBox], gains: str, options: SwitchedOptions) -> RobustDwell:
    """The :class:`RobustDwell` of one set of gains from the tasks' results."""
    return RobustDwell(max(options.robust_segments, 0), {b: r for (g, b), r in done.items() if g == gains})


def certify_switched(model: Model, derivations: dict[str, Derivation], loops: dict[str, ClosedLoop], gains: Gains,
                     options: SwitchedOptions = SwitchedOptions(), progress: Say | None = None,
                     *, gait: GaitTiming | None = None,
                     compare: tuple[Gains, GaitTiming, str] | None = None,
                     hints: Hints | None = None) -> SwitchedCertificate:
    """The switched certificate (module docstring); deterministic. ``.to_record()`` is the
    ``switched`` section of certificate.json.

    ``gait``: the phase durations to read the certificates against (:func:`hybridwalk.walk.gait.walk_gait`
    for the planned and simulated default walk); default the planned gait alone. ``compare``:
    other gains (e.g. from ``hybridwalk tune --switched``), their own walk's timing and where they
    come from, judged the same way over the joint box (:func:`gains_comparison`), in ``retune``.
    ``hints``: the previous certificate's answers (:func:`hints_from_record`), where the searches
    start; the result is the same with or without them when the searches' trial outcomes are
    monotone (:mod:`hybridwalk.switched.bisection`)."""
    say = progress or (lambda _msg: None)
    hints = hints or {}
    if hints:
        say(f"switched: {len(hints)} searches start from a previous certificate's answers ({', '.join(sorted(hints))})")
    ex = options.exact
    if gait is None:
        gait = GaitTiming(planned_gait(model), None, "planned: hybridwalk.walk.trajectory.WalkOptions() (not simulated)")
    stays = gait.shortest()
    dyn = {m: error_dynamics(model, derivations[m], loops[m], gains) for m in model.mode_names}
    nominal, ldi = nominal_system(model, dyn), gravity_ldi(model, dyn)
    boxes = {"joint_box": ldi}
    dyn_w = None
    if gait.envelope is not None and options.envelope_margin is not None:
        dyn_w = {m: error_dynamics(model, derivations[m], loops[m], gains,
                                   box=envelope_box(model, m, gait.envelope[m], options.envelope_margin)) for m in model.mode_names}
        boxes["walk_envelope"] = gravity_ldi(model, dyn_w)

    ds = double_support_modes(model)
    tasks = {("certified", box): (system, stays) for box, system in boxes.items()}
    compared_dyn = None
    if compare is not None:
        compared_dyn = {m: error_dynamics(model, derivations[m], loops[m], compare[0]) for m in model.mode_names}
        tasks[("compared", "joint_box")] = (gravity_ldi(model, compared_dyn), compare[1].shortest())
    # the robust checks (the long part) first, in worker processes while this one computes the rest
    running = _RobustRun(tasks, ds, options, say, hints)
    try:
        common = _common(nominal, ldi, options, say, hints)

        mode_ldi: dict[str, dict[str, ModeLdi]] = {}
        for box, system in boxes.items():
            mode_ldi[box] = {}
            for m in model.mode_names:
                say(f"switched: {m} alone over the {box.replace('_', ' ')} (gravity LDI)")
                mode_ldi[box][m] = _mode_ldi(system, m, ex, mode_ldi[box], options.solvers)

        say("switched: uniform dwell time")
        uniform = dwell_time(nominal, T_max=options.T_max, tol=options.dwell_tol, mode_dependent=False, exact=ex,
                             progress=say, solvers=options.solvers, hint=hints.get("dwell_time/uniform"))
        ss_fixed = {m: t for m, t in stays.items() if m not in ds}
        ds_given = {m: min_dwell(nominal, m, ss_fixed, T_max=options.T_max, tol=options.dwell_tol, exact=ex,
                                 progress=say, solvers=options.solvers,
                                 hint=hints.get(f"dwell_time/ds_given_single_support/{m}")) for m in ds}
        say("switched: dwell-time certificate at the gait's shortest stays")
        at_gait = dwell_certificate(nominal, stays, exact=ex, solvers=options.solvers)
        say("switched: tracking bound")
        track = tracking_bounds(model, derivations, dyn, nominal, at_gait, options, gait.envelope)
        done = running.result()
    finally:
        running.close()
    robust = _robust_of(done, "certified", options)
    graph = tuple(nominal.resets)
    excluded = tuple(t for t in switching_graph(model, include_direct=True) if t not in graph)
    retune = None if compare is None else gains_comparison(model, derivations, loops, *compare, options, say,
                                                           robust=_robust_of(done, "compared", options),
                                                           dyn=compared_dyn)
    return SwitchedCertificate(model, options, gait, dyn, dyn_w, nominal, graph, excluded, common, mode_ldi, uniform,
                               ds_given, at_gait, robust, track, gait_comparison(uniform, ds_given, at_gait, robust, stays),
                               retune)


def gains_comparison(model: Model, derivations: dict[str, Derivation], loops: dict[str, ClosedLoop], gains: Gains,
                     gait: GaitTiming, source: str, options: SwitchedOptions = SwitchedOptions(),
                     progress: Say | None = None, *, robust: RobustDwell | None = None,
                     dyn: dict[str, ModeErrorDynamics] | None = None) -> Retune:
    """Other gains judged like the certified ones over the joint box: each mode's certified LDI
    decay rate and, with ``options.robust_segments``, the robust certificate at their own walk's
    shortest stays and the shortest certified DS dwell (how close they get to covering it); with
    the compared gains' error dynamics and the resets, so that every certificate can be re-checked.
    ``robust``, ``dyn``: the robust checks and the error dynamics of these gains when the caller
    computed them already (:func:`certify_switched` runs the robust checks with its own, in parallel)."""
    say = progress or (lambda _msg: None)
    if dyn is None:
        dyn = {m: error_dynamics(model, derivations[m], loops[m], gains) for m in model.mode_names}
    ldi = gravity_ldi(model, dyn)
    done: dict[str, ModeLdi] = {}
    for m in model.mode_names:
        say(f"switched, compared gains: {m} alone over the joint box (gravity LDI)")
        done[m] = _mode_ldi(ldi, m, options.exact, done, options.solvers)
    if robust is None:
        tasks = {("compared", "joint_box"): (ldi, gait.shortest())}
        robust = _robust_of(_robust(tasks, double_support_modes(model), options, say), "compared", options)
    return Retune(source, {m: (g.K1, g.K2, g.K3) for m, g in gains.modes.items()}, _gait_record(gait, envelope=False),
                  done, robust, model, dyn, ldi.resets)
