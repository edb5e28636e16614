"""The per-mode certificate of a model and gain set: every number of docs/design.md §4-§5 with its method,
witness and verdict (:mod:`hybridwalk.verdicts`), as typed results whose ``to_record()`` is the
plain data of ``certificates/<model>/certificate.json``.

For each mode and each box (``torus``: the paper's global statement; ``limits``: regional, valid
on the largest sublevel set of the Lyapunov function (22) inside the joint box; ``walk``, when the
walk was simulated: the box of the configurations the simulated walk visits in that mode, its q
and q_d widened by ``CertifyOptions.walk_margin``, regional like ``limits``. The walk box is read off
a simulation: it says whether the theorems hold where the walk goes, not that the walk stays
there):

* alpha: sampled lower bound with witness, certified upper bound (:mod:`hybridwalk.bounds.alpha`);
* (a)  lambda_min(T) > alpha (:class:`ConditionA`): certified when the certified lambda_min(T)
  exceeds the certified upper bound, refuted when it does not exceed the attained lower bound
  (then no valid alpha exists), not_found in between;
* (a') T - blkdiag(d tau_g/dq(q), 0) > 0 on the box, certified or refuted with a witness
  (:class:`hybridwalk.bounds.alpha.EigenCertificate`);
* (b)  sym(R) > 0 (equivalently gamma_0 > 0; gamma > 0 in single support), certified exactly
  (:class:`hybridwalk.per_mode.theorems.Margins`);
* the theorem (:class:`Theorem`): certified when (b) and (a) or (a') hold, else not_found with the
  conditions that did not hold.

Plus the equilibrium residual of (17)/(29) at the nominal postures, the numerical confirmation
by simulation (:mod:`hybridwalk.per_mode.regulation`), and the reading of the paper's Table II
(:class:`PaperReading`). Wall times are not part of the certificate (so regenerating it gives the
same file). The sentences a reader sees are composed from these records in
:mod:`hybridwalk.report.modes`.

A mirror mode (LSS, ``mirror_of = "rss"``) is the same chain in its own coordinates: its alpha
bounds, (a') and regulation runs are those of its source and are taken over, not recomputed
(listed in its record's ``reused_from_source``; see :func:`certify_modes`).
"""

from __future__ import annotations

import copy
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, replace
from typing import Any, Callable, Literal

import numpy as np

from hybridwalk.records import as_lists

from hybridwalk.bounds import alpha as bounds
from hybridwalk.derivation.symbolic import Derivation
from hybridwalk.model.chain import Mode, Model
from hybridwalk.model.gains import Gains, ModeGains
from hybridwalk.model.postures import nominal_postures
from hybridwalk.per_mode.regulation import (ClosedLoop, EquilibriumResidual, Regulation, equilibrium_residual,
                                            regulation_runs)
from hybridwalk.per_mode.theorems import (Margins, dissipation_matrix, stiffness_matrix, theorem_margins,
                                          uniform_K1_for_lambda)
from hybridwalk.verdicts import Verdict

__all__ = ["CertifyOptions", "TABLE_II", "BOXES", "WALK_BOX", "walk_box", "walk_boxes", "AlphaRun", "ConditionA", "condition_a", "Theorem", "theorem", "theorem_of",
           "BoxCertificate", "ModeCertificate", "RecoveredGain", "PaperReading", "PerModeCertificate",
           "alpha_run", "condition_a_prime", "regulation_run", "regulation_prepared", "certify_modes"]

BOXES = ("torus", "limits")
#: The box of the configurations the simulated walk visits (present when a walk was simulated).
WALK_BOX = "walk"
REGION = {"torus": "global (the torus [-pi, pi]^n, the paper's statement)",
          "limits": "regional (the joint-limit box: valid on the largest sublevel set of V (22) inside it)",
          WALK_BOX: "regional (the box of the simulated walk's q and q_d in this mode (box_source), widened "
                    "by options.walk_margin: valid on the largest sublevel set of V (22) inside it; the box is "
                    "read off a simulation, nothing proves the walk stays in it)"}

#: The paper's Table II (docs/design.md §4).
TABLE_II = {
    "ds": {"alpha": 68.0360, "lambda_min_T": 128.400, "lambda_min_gamma": 1.0540},
    "ss": {"alpha": 51.2735, "lambda_min_T": 74.6880, "lambda_min_gamma": 0.5931},
}

#: The conditions of Theorems 1/2, as named in the records ((a), (a'), (b)).
Condition = Literal["a", "a_prime", "b"]


@dataclass(frozen=True)
class CertifyOptions:
    """Tolerances and budgets; all written into certificate.json beside the numbers."""

    tol: float = 1e-3
    eig_tol: float = 1e-2  # (a') only needs lower >= 0; its margin is bracketed to 1 %
    max_boxes: int = 200_000
    max_seconds: float = 1e9  # no wall-clock budget by default: results stay deterministic
    seed: int = 0
    regulation_runs: int = 20
    regulation_duration: float = 6.0
    regulation_tolerance: float = 1e-3
    walk_margin: float = 0.05  # rad, around the simulated walk's q and q_d for the walk box

    def to_record(self) -> dict[str, Any]:
        """The ``options`` record of certificate.json (max_seconds is left out: it is a wall-clock
        budget, and a run it stopped says so in its own record)."""
        return {"tol": self.tol, "eig_tol": self.eig_tol, "max_boxes": self.max_boxes, "seed": self.seed,
                "regulation_runs": self.regulation_runs, "regulation_duration": self.regulation_duration,
                "regulation_tolerance": self.regulation_tolerance, "walk_margin": self.walk_margin}


@dataclass(frozen=True, eq=False)
class AlphaRun:
    """alpha on one box with its branch-and-bound history: [boxes processed, best lower bound,
    boxes still open] after each round (the last entry: the end of the run, 0 open when
    converged). No verdict of its own (:class:`hybridwalk.bounds.alpha.AlphaBound`)."""

    bound: bounds.AlphaBound
    history: tuple[tuple[int, float, int], ...]

    def to_record(self) -> dict[str, Any]:
        return self.bound.to_record() | {"history": [list(h) for h in self.history]}


@dataclass(frozen=True)
class ConditionA:
    """Condition (a) of Theorems 1/2 on one box, lambda_min(T) > alpha >= ||d tau_g/dq||:

    verdict         : "certified" when lambda_min(T) (certified lower bound) > alpha_upper;
                      "refuted" when lambda_min(T) <= alpha_lower = ||d tau_g/dq(witness)||
                      (no valid alpha exists); "not_found" in between (the gap of the bounds)
    margin          : lambda_min(T) - alpha_upper
    relative_margin : lambda_min(T) / alpha_upper - 1
    """

    verdict: Verdict
    margin: float
    relative_margin: float

    def to_record(self) -> dict[str, Any]:
        return {"verdict": self.verdict, "margin": self.margin, "relative_margin": self.relative_margin}


def condition_a(lam_T: float, alpha: bounds.AlphaBound) -> ConditionA:
    """(a) for lambda_min(T) = ``lam_T`` against the bracket [alpha.lower, alpha.upper]."""
    verdict: Verdict = "certified" if lam_T > alpha.upper else "refuted" if lam_T <= alpha.lower else "not_found"
    return ConditionA(verdict, lam_T - alpha.upper, lam_T / alpha.upper - 1)


@dataclass(frozen=True)
class Theorem:
    """Theorem 1 (single support) or 2 (double support) on one box.

    verdict : "certified" when (b) holds and (a) or (a') holds; else "not_found". The theorems'
              conditions are sufficient, not necessary: a condition that fails (even one refuted)
              means the theorem does not apply, not that the equilibrium is unstable, so the
              theorem's verdict is never "refuted".
    via     : the conditions the proof uses, ("a", "b") or ("a_prime", "b") (the latter only when
              (a) does not hold); None when not certified
    unmet   : the conditions that did not hold, in the order (b), (a), (a') (their own records
              say why)
    """

    verdict: Verdict
    via: tuple[Condition, ...] | None
    unmet: tuple[Condition, ...]

    def to_record(self) -> dict[str, Any]:
        return {"verdict": self.verdict, "via": None if self.via is None else list(self.via),
                "unmet": list(self.unmet)}


def theorem(a: ConditionA, a_prime: bounds.EigenCertificate, b: Verdict) -> Theorem:
    """The theorem's verdict from its conditions' verdicts (see :class:`Theorem`)."""
    return theorem_of(a.verdict, a_prime.verdict, b)


def theorem_of(a: Verdict, a_prime: Verdict, b: Verdict) -> Theorem:
    """The theorem from the verdicts of (a), (a') and (b) alone (:class:`Theorem`); (a') may be
    "not_run" where it cannot change the verdict."""
    held = {"b": b == "certified", "a": a == "certified", "a_prime": a_prime == "certified"}
    unmet = tuple(c for c in ("b", "a", "a_prime") if not held[c])
    if held["b"] and (held["a"] or held["a_prime"]):
        return Theorem("certified", ("a", "b") if held["a"] else ("a_prime", "b"), unmet)
    return Theorem("not_found", None, unmet)


@dataclass(frozen=True, eq=False)
class BoxCertificate:
    """One mode on one box: alpha, (a), (a') and the theorem."""

    box: str
    alpha: AlphaRun
    condition_a: ConditionA
    condition_a_prime: bounds.EigenCertificate
    theorem: Theorem
    source: str | None = None   # the walk box: which simulated walk it was read off

    def to_record(self) -> dict[str, Any]:
        region = ({"box_bounds": as_lists(self.alpha.bound.box_bounds), "box_source": self.source or ""}
                  if self.box == WALK_BOX else {})
        return {"region": REGION[self.box], **region, "alpha": self.alpha.to_record(),
                "condition_a": self.condition_a.to_record(), "condition_a_prime": self.condition_a_prime.to_record(),
                "theorem": self.theorem.to_record()}




@dataclass(frozen=True, eq=False)
class ModeCertificate:
    """Everything certified about one mode with its gains (one entry of ``modes``).

    reused_from_source : for a mirror mode (when reuse is on), what was taken over from its
                         source's computation (a subset of ``REUSABLE``, in that order); else None
    """

    mode: Mode
    gains: ModeGains
    T: np.ndarray
    R: np.ndarray
    margins: Margins
    boxes: dict[str, BoxCertificate]
    equilibrium: tuple[EquilibriumResidual, ...]
    regulation: Regulation
    reused_from_source: tuple[str, ...] | None = None

    def to_record(self) -> dict[str, Any]:
        mode, g = self.mode, self.gains
        return {
            "n_joints": mode.n_joints, "n_drives": mode.n_drives, "joints": list(mode.joint_names),
            "mirror_of": mode.mirror_of,
            **({} if self.reused_from_source is None else {"reused_from_source": list(self.reused_from_source)}),
            "gains": {"K1": as_lists(g.K1), "K2": as_lists(g.K2), "K3": as_lists(g.K3)},
            "matrices": {"S": as_lists(mode.S), "T": as_lists(self.T), "R": as_lists(self.R)},
            "margins": self.margins.to_record(),
            "boxes": {box: r.to_record() for box, r in self.boxes.items()},
            "equilibrium": [e.to_record() for e in self.equilibrium],
            "regulation": self.regulation.to_record(),
        }


@dataclass(frozen=True, eq=False)
class RecoveredGain:
    """The uniform K1 that gives Table II's lambda_min(T) on our model, and the paper's
    conditions with it: (a) against our alpha on each box, (a') on the joint box."""

    mode: str
    lambda_min_T_table_ii: float
    uniform_K1: float
    condition_a: dict[str, ConditionA]
    condition_a_prime_limits: bounds.EigenCertificate
    condition_a_prime_walk: bounds.EigenCertificate | None = None

    def to_record(self) -> dict[str, Any]:
        walk = {} if self.condition_a_prime_walk is None else {
            "condition_a_prime_walk": self.condition_a_prime_walk.to_record()}
        return {"mode": self.mode, "lambda_min_T_table_ii": self.lambda_min_T_table_ii,
                "uniform_K1": self.uniform_K1, "method": "brentq on lambda_min(T(K1 * ones)) = Table II value",
                "condition_a": {box: a.to_record() for box, a in self.condition_a.items()},
                "condition_a_prime_limits": self.condition_a_prime_limits.to_record(), **walk}


@dataclass(frozen=True, eq=False)
class PaperReading:
    """Table II beside ours: ``recovered`` per Table II column ("ds", "ss"). A comparison, not a
    claim: no verdict of its own (its conditions carry theirs)."""

    recovered: dict[str, RecoveredGain]

    def to_record(self) -> dict[str, Any]:
        return {"table_ii": copy.deepcopy(TABLE_II), "recovered": {k: r.to_record() for k, r in self.recovered.items()}}


@dataclass(frozen=True, eq=False)
class PerModeCertificate:
    """The per-mode certificate: ``modes`` (in the model's order) and ``paper``; its
    :meth:`to_record` is the ``modes`` and ``paper`` sections of certificate.json."""

    modes: dict[str, ModeCertificate]
    paper: PaperReading

    def to_record(self) -> dict[str, Any]:
        return {"modes": {name: m.to_record() for name, m in self.modes.items()}, "paper": self.paper.to_record()}


def alpha_run(d: Derivation, box: str | np.ndarray, options: CertifyOptions, progress=None) -> AlphaRun:
    """alpha on one box (a name of :func:`hybridwalk.bounds.alpha.alpha_bound` or an (n, 2) array),
    recording the branch-and-bound history (see :class:`AlphaRun`)."""
    history: list[tuple[int, float, int]] = []
    user_cb = progress(f"alpha {d.mode.name} {_label(box)}") if progress else None

    def cb(n, lo, n_open):
        history.append((int(n), float(lo), int(n_open)))
        if user_cb:
            user_cb(n, lo, n_open)

    alpha = bounds.alpha_bound(d, box, tol=options.tol, max_boxes=options.max_boxes,
                               max_seconds=options.max_seconds, seed=options.seed, progress=cb)
    if not history or history[-1][0] != alpha.boxes_processed:
        history.append((int(alpha.boxes_processed), float(alpha.lower), 0))
    return AlphaRun(alpha, tuple(history))


def _label(box: str | np.ndarray) -> str:
    return box if isinstance(box, str) else WALK_BOX


def condition_a_prime(d: Derivation, T: np.ndarray, box: str | np.ndarray, options: CertifyOptions,
                      progress=None) -> bounds.EigenCertificate:
    """Condition (a') on one box: T - blkdiag(d tau_g/dq(q), 0) >= 0 for every q in it."""
    user_cb = progress(f"(a') {d.mode.name} {_label(box)}") if progress else None
    return bounds.certify_min_eigenvalue(d, T, c=0.0, box=box, tol=options.eig_tol, max_boxes=options.max_boxes,
                                         max_seconds=options.max_seconds, seed=options.seed, progress=user_cb)


def regulation_run(loop: ClosedLoop, g: ModeGains, q_d: np.ndarray, options: CertifyOptions) -> Regulation:
    """The simulated regulation runs to ``q_d`` with the options' runs, duration and tolerance."""
    return regulation_prepared(loop, g, q_d, options)()


def regulation_prepared(loop: ClosedLoop, g: ModeGains, q_d: np.ndarray,
                        options: CertifyOptions) -> Callable[[], Regulation]:
    """:func:`regulation_run` in two steps (:func:`hybridwalk.per_mode.regulation.regulation_runs`):
    built here, integrated by the returned function (on any thread)."""
    return regulation_runs(loop, g, q_d, runs=options.regulation_runs, duration=options.regulation_duration,
                           tolerance=options.regulation_tolerance, seed=options.seed)


#: What a mirror mode takes over from its source's computation (``reused_from_source``).
REUSABLE = ("alpha", "condition_a_prime", "regulation")


def certify_modes(model: Model, derivations: dict[str, Derivation], loops: dict[str, ClosedLoop],
                  gains: Gains, options: CertifyOptions = CertifyOptions(),
                  progress: Callable[[str], Callable[[int, float, float], None] | None] | None = None,
                  *, reuse_mirrors: bool = True, walk_boxes: dict[str, np.ndarray] | None = None,
                  walk_source: str = "",
                  walk_later: Callable[[], tuple[dict[str, np.ndarray] | None, str]] | None = None
                  ) -> PerModeCertificate:
    """The per-mode certificate (``to_record()``: the ``modes`` and ``paper`` sections of
    certificate.json, see the JSON Schema).

    A mirror mode (``mirror_of``) is its source's chain re-labelled, in its own coordinates the same
    equations: its alpha bounds are the source's, and so are condition (a') and the regulation runs
    when its gains (and its regulation target in its own coordinates) are the source's. Those are
    taken over instead of computed again, listed in the record's ``reused_from_source``; everything
    else (T, R, margins, equilibria, verdicts) is computed for the mode itself. ``reuse_mirrors=False``
    computes every mode from scratch (the same numbers).

    ``walk_boxes``: mode -> (n, 2) box of the configurations the simulated walk visits in that
    mode (:func:`walk_box`); each mode then has a third box, ``walk``. A mirror's walk box is its
    own (the walk visits the mirrored modes differently), so nothing of it is taken over.
    ``walk_source`` says which simulated walk the walk boxes were read off (recorded).
    ``walk_later``: instead of the two, a function giving (``walk_boxes``, ``walk_source``), called
    once, when the first walk box is needed: the first mode's regulation runs and its ``torus`` and
    ``limits`` boxes go on before (while the caller's walk is still simulated,
    :mod:`hybridwalk.per_mode.worker`); the same certificate.
    """
    walk = _Walk(walk_later if walk_later is not None else lambda: (walk_boxes, walk_source))
    modes: dict[str, ModeCertificate] = {}
    # The regulation runs are integrated on a second thread while this one bounds alpha and (a')
    # (CasADi releases the GIL; each run built here, integrated there; the same numbers).
    with ThreadPoolExecutor(1, thread_name_prefix="regulation") as pool:
        regulation: dict[str, Future[Regulation]] = {}
        for mode in sorted(model.modes, key=lambda m: m.mirror_of is not None):  # sources before mirrors
            modes[mode.name] = _mode_certificate(model, mode, derivations, loops, gains, options, progress, modes,
                                                 regulation, pool, reuse_mirrors, walk)
        paper = _paper_reading(model, modes, derivations, options, walk.get()[0])
        modes = {m.name: replace(modes[m.name], regulation=regulation[m.name].result()) for m in model.modes}
    return PerModeCertificate(modes, paper)  # the model's order


class _Walk:
    """The walk boxes and their source, asked for once (:func:`certify_modes`' ``walk_later``)."""

    def __init__(self, later: Callable[[], tuple[dict[str, np.ndarray] | None, str]]):
        self._later, self._got = later, None

    def get(self) -> tuple[dict[str, np.ndarray] | None, str]:
        if self._got is None:
            self._got = self._later()
        return self._got


def _mode_certificate(model: Model, mode: Mode, derivations: dict[str, Derivation], loops: dict[str, ClosedLoop],
                      gains: Gains, options: CertifyOptions, progress, modes: dict[str, ModeCertificate],
                      regulation: dict[str, Future[Regulation]], pool: ThreadPoolExecutor, reuse_mirrors: bool,
                      walk: _Walk) -> ModeCertificate:
    """One mode's certificate (see :func:`certify_modes`), its regulation runs submitted to ``pool``
    (``regulation[mode]``, its source's future when taken over) and left out (None) until they end
    (:func:`certify_modes` puts them in)."""
    d = derivations[mode.name]
    g = gains.mode(mode.name)
    T = stiffness_matrix(mode, g.K1)
    margins = theorem_margins(mode, g.K1, g.K2, g.K3)
    postures = nominal_postures(model, mode.name)
    src = modes.get(mode.mirror_of) if reuse_mirrors and mode.mirror_of else None
    same_gains = src is not None and all(np.array_equal(getattr(g, k), getattr(src.gains, k))
                                         for k in ("K1", "K2", "K3"))
    reused = set()
    loop = loops[mode.name]   # its regulation runs first: they go on while alpha and (a') are bounded
    if same_gains and np.array_equal(postures[1], nominal_postures(model, src.mode.name)[1]):
        regulation[mode.name] = regulation[src.mode.name]
        reused.add("regulation")
    else:
        regulation[mode.name] = pool.submit(regulation_prepared(loop, g, postures[1], options))
    def regions():    # the walk box last, asked for only when the torus and limits boxes are done
        yield from ((box, box) for box in BOXES)
        walk_boxes = walk.get()[0]
        if walk_boxes is not None and mode.name in walk_boxes:
            yield WALK_BOX, walk_boxes[mode.name]

    per_box = {}
    for box, region in regions():
        if src is not None and box in BOXES:
            alpha = src.boxes[box].alpha
            reused.add("alpha")
        else:
            alpha = alpha_run(d, region, options, progress)
        if same_gains and box in BOXES:
            ap = src.boxes[box].condition_a_prime
            reused.add("condition_a_prime")
        else:
            ap = condition_a_prime(d, T, region, options, progress)
        a = condition_a(margins.lambda_min_T, alpha.bound)
        per_box[box] = BoxCertificate(box, alpha, a, ap, theorem(a, ap, margins.condition_b),
                                      walk.get()[1] if box == WALK_BOX else None)
    return ModeCertificate(
        mode, g, T, dissipation_matrix(mode, g.K2, g.K3), margins, per_box,
        tuple(equilibrium_residual(loop, g, q) for q in postures), None,
        tuple(k for k in REUSABLE if k in reused) if mode.mirror_of and reuse_mirrors else None)


def walk_box(visited: np.ndarray, margin: float) -> np.ndarray:
    """The walk box of one mode: the (n, 2) range of the simulated q and q_d in that mode
    (:attr:`hybridwalk.walk.gait.GaitTiming.visited`) widened by ``margin`` (rad) on each side.

    >>> walk_box(np.array([[0.1, 0.3], [-0.2, -0.1]]), 0.05).round(3).tolist()
    [[0.05, 0.35], [-0.25, -0.05]]
    """
    v = np.asarray(visited, dtype=float)
    return np.column_stack([v[:, 0] - margin, v[:, 1] + margin])


def walk_boxes(margin: float, gait=None, visited=None) -> tuple[dict[str, np.ndarray] | None, str]:
    """The ``walk_boxes`` and ``walk_source`` of :func:`certify_modes`: :func:`walk_box` (widened by
    ``margin``) of each mode's range in ``visited`` ((source, mode -> range), e.g. a walk on a
    physical plant) or, without it, in the simulated ``gait``'s
    (:attr:`hybridwalk.walk.gait.GaitTiming.visited`, its ``source``); (None, "") without either."""
    if visited is not None:
        source, ranges = visited
    elif gait is not None and gait.visited is not None:
        source, ranges = gait.source, gait.visited
    else:
        return None, ""
    return {m: walk_box(v, margin) for m, v in ranges.items()}, source


def _paper_reading(model: Model, modes: dict[str, ModeCertificate], derivations: dict[str, Derivation],
                   options: CertifyOptions, walk_boxes: dict[str, np.ndarray] | None = None) -> PaperReading:
    """Table II beside ours, and the uniform K1 the paper's lambda_min(T) values imply."""
    recovered: dict[str, RecoveredGain] = {}
    for mode in model.modes:
        if mode.mirror_of is not None:
            continue
        key = "ds" if mode.S.shape[0] != mode.S.shape[1] else "ss"
        if key in recovered:
            continue
        lam = TABLE_II[key]["lambda_min_T"]
        K1 = uniform_K1_for_lambda(mode, lam)
        T = stiffness_matrix(mode, np.full(mode.n_drives, K1))
        boxes = modes[mode.name].boxes
        walk = (condition_a_prime(derivations[mode.name], T, walk_boxes[mode.name], options)
                if WALK_BOX in boxes else None)
        recovered[key] = RecoveredGain(
            mode.name, lam, K1, {box: condition_a(lam, boxes[box].alpha.bound) for box in boxes},
            condition_a_prime(derivations[mode.name], T, "limits", options), walk)
    return PaperReading(recovered)
