"""Gain synthesis for the per-mode controllers (``hybridwalk tune``).

For each mode that is not a mirror, uniform diagonal gains (K1, K2, K3) are chosen to maximise
the slowest closed-loop decay rate at the mode's nominal postures,

    maximise   sigma(K) = min over postures q_d of  -max Re lambda(A(q_d, K))

where A is the linearisation of the closed loop at (q_d, theta_d, 0, 0) (:mod:`regulation`),
subject to the conditions of Theorems 1/2 with margins and to a voltage budget:

    lambda_min(T(K1))   >= (1 + alpha_margin) * alpha        (a), alpha the certified bound
    lambda_min(sym R)   >= min_dissipation                   (b)
    max |u_hold| + K1 e_design + (K2 + K3) w_design <= voltage_limit

u_hold = -V^-1 (S^T)^+ tau_g(q_d) is the voltage that holds a posture at equilibrium (it does
not depend on the gains); e_design and w_design are the motor-angle error and rate the budget
must leave room for. The search is scipy's differential evolution with a fixed seed, so the
result is deterministic; its output is the shipped gain file, never gains typed in by hand
(:meth:`Synthesis.gain_file`, whose header records the options and each mode's margins).

**Robust margins** (``synthesize(..., robust=True)``, ``hybridwalk robust --tune``): gains valid
over a model's whole parameter box (:mod:`hybridwalk.model.parameter_box`). Each constraint takes
its worst case over the box: alpha is the certified bound over the torus x the parameter box
(:func:`hybridwalk.bounds.parametric.alpha_over_box`), lambda_min(T) is taken at the corner
(P_lo, V_lo) where it is smallest and lambda_min(sym R) at (N_lo, D_lo, V_hi) (both by the
monotonicity proved in :mod:`hybridwalk.per_mode.robust`; for sym R - c I with c =
min_dissipation the same argument holds with D - c in place of D, which needs D_lo >= c, checked).
The decay rate is still the nominal model's, and so is the holding voltage of the budget (the
budget is a design margin, not a condition of the theorems). The result is then certified over
the box by :func:`hybridwalk.per_mode.robust.certify_mode_over_box`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np
from scipy.optimize import NonlinearConstraint, differential_evolution, minimize

from hybridwalk.bounds.alpha import AlphaBound, alpha_bound
from hybridwalk.bounds.parametric import alpha_over_box
from hybridwalk.errors import InfeasibleError, OptionError
from hybridwalk.model.chain import Model
from hybridwalk.model.parameter_box import ModeBox, mode_box
from hybridwalk.model.gains import Gains, ModeGains, gains_to_toml
from hybridwalk.per_mode.regulation import ClosedLoop, derive_closed_loops, equilibrium
from hybridwalk.per_mode.robust import GAMMA_CORNER, T_CORNER
from hybridwalk.per_mode.theorems import dissipation_matrix, stiffness_matrix
from hybridwalk.model.postures import nominal_postures

__all__ = ["TuningOptions", "ModeTuning", "Synthesis", "uniform_gains", "holding_voltage", "gain_conditions",
           "tune_mode", "tune", "options_dict", "gain_file_header", "synthesize", "GainSearch", "log_gain_search",
           "with_mode_gains"]


@dataclass(frozen=True)
class TuningOptions:
    """Design options of the synthesis (defaults are written into the gain file)."""

    alpha_margin: float = 0.10
    min_dissipation: float = 0.05
    voltage_limit: float = 24.0
    design_error: float = 0.1
    design_rate: float = 1.0
    K1_range: tuple[float, float] = (1.0, 400.0)
    K2_range: tuple[float, float] = (0.0, 10.0)
    K3_range: tuple[float, float] = (0.0, 10.0)
    seed: int = 0
    maxiter: int = 60


@dataclass(frozen=True, eq=False)
class ModeTuning:
    """The synthesis result of one mode: its gains, the decay rate sigma they reach (1/s), the
    margins of the conditions (a), (b) (lambda_min(T), lambda_min(sym R), floats) against the
    torus alpha used, the holding voltage and the voltage budget used (V). No verdict: a result
    is only returned when every condition holds (else :func:`tune_mode` raises)."""

    mode: str
    gains: ModeGains
    decay_rate: float
    lambda_min_T: float
    lambda_min_sym_R: float
    alpha: float
    holding_voltage: float
    voltage_budget_used: float


def uniform_gains(n: int, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(K1, K2, K3) with every drive at the values z = (k1, k2, k3)."""
    return np.full(n, z[0]), np.full(n, z[1]), np.full(n, z[2])


def holding_voltage(loop: ClosedLoop, postures: list[np.ndarray]) -> float:
    """max |u_hold| over the postures: the voltage that holds them at equilibrium (gain-free)."""
    n = loop.mode.n_drives
    zero = np.zeros(n)
    return max(float(np.abs(np.asarray(loop.voltage(equilibrium(loop, q), q, np.ones(n), zero, zero))).max())
               for q in postures)


def gain_conditions(mode, alpha: float, hold: float, options: TuningOptions = TuningOptions(),
                    box: ModeBox | None = None):
    """z = (k1, k2, k3) -> the margins of (a), (b) and the voltage budget (module docstring); all
    must be >= 0. Shared by every synthesis, so each searches within the same conditions. With a
    parameter ``box``, (a) and (b) are taken at their worst corners (robust margins)."""
    mode_T, mode_R = _worst_modes(mode, box, options)

    def conditions(z: np.ndarray) -> np.ndarray:
        K1, K2, K3 = uniform_gains(mode.n_drives, z)
        lam_T = np.linalg.eigvalsh(stiffness_matrix(mode_T, K1)).min()
        R = dissipation_matrix(mode_R, K2, K3)
        lam_R = np.linalg.eigvalsh((R + R.T) / 2).min()
        budget = hold + z[0] * options.design_error + (z[1] + z[2]) * options.design_rate
        return np.array([lam_T - (1 + options.alpha_margin) * alpha, lam_R - options.min_dissipation,
                         options.voltage_limit - budget])
    return conditions


@dataclass(frozen=True, eq=False)
class GainSearch:
    """The outcome of :func:`log_gain_search`: the starting and the best uniform gains z = (k1, k2,
    k3) with their costs (the best: the better of the start and Nelder-Mead's answer, its simplex's
    best vertex), and every evaluated z (the key rounded to 12 digits) with its cost and its
    unrounded value, in the order of evaluation."""

    start: np.ndarray
    best: np.ndarray
    cost_start: float
    cost_best: float
    costs: dict[tuple, float]
    points: dict[tuple, np.ndarray]

    @property
    def best_evaluated(self) -> np.ndarray:
        """The evaluated z of least cost (the first on a tie): with a small budget Nelder-Mead
        may stop before its last evaluated point enters the simplex, so this can beat ``best``."""
        key = min(self.costs, key=self.costs.__getitem__)
        return self.points[key]


def log_gain_search(z0: np.ndarray, conditions: Callable[[np.ndarray], np.ndarray], options: TuningOptions,
                    cost: Callable[[np.ndarray], float], max_evaluations: int) -> GainSearch:
    """Minimise ``cost`` over uniform gains z = (k1, k2, k3) within ``options``' gain ranges and
    ``conditions`` (:func:`gain_conditions`: every margin >= 0), from z0: Nelder-Mead in
    y = log(z + (0, f, f)) (f = 1e-6, since K2 and K3 may be 0) with the initial simplex
    y0 + 0.3 e_k and at most ``max_evaluations`` evaluations. A z outside the ranges or the
    conditions costs 1 + (its shortfall) without calling ``cost`` (so ``cost`` should stay below
    1 on the feasible gains); each z is evaluated once (a cache). Deterministic: the same inputs
    give the same search. The best is the better of z0 and Nelder-Mead's answer (never worse
    than the start)."""
    o = options
    lo, hi = np.array([o.K1_range[0], o.K2_range[0], o.K3_range[0]]), np.array([o.K1_range[1], o.K2_range[1], o.K3_range[1]])
    floor = 1e-6
    cache: dict[tuple, float] = {}
    points: dict[tuple, np.ndarray] = {}

    def gains_of(y: np.ndarray) -> np.ndarray:
        return np.exp(y) - np.array([0.0, floor, floor])

    def cost_of(y: np.ndarray) -> float:
        z = gains_of(y)
        key = tuple(np.round(z, 12))
        if key not in cache:
            points[key] = z
            if np.any(z < lo) or np.any(z > hi) or np.any(conditions(z) < 0):
                cache[key] = 1.0 + float(np.clip(-conditions(np.clip(z, lo, hi)).min(), 0, 1e6)
                                         + np.abs(z - np.clip(z, lo, hi)).sum())
            else:
                cache[key] = float(cost(z))
        return cache[key]

    y0 = np.log(np.asarray(z0, float) + np.array([0.0, floor, floor]))
    simplex = np.vstack([y0] + [y0 + 0.3 * np.eye(3)[k] for k in range(3)])
    res = minimize(cost_of, y0, method="Nelder-Mead",
                   options={"maxfev": max_evaluations, "initial_simplex": simplex, "xatol": 1e-3, "fatol": 1e-4})
    best = min([y0, res.x], key=cost_of)
    return GainSearch(gains_of(y0), gains_of(best), cost_of(y0), cost_of(best), cache, points)


def with_mode_gains(gains: Gains, model: Model, mode: str, g: ModeGains, source: str) -> Gains:
    """``gains`` with mode ``mode``'s replaced by ``g`` (its mirrors follow their source), marked
    as made by ``source``."""
    modes = dict(gains.modes)
    modes[mode] = g
    for m in model.modes:
        if m.mirror_of == mode:
            modes[m.name] = g
    return dataclasses.replace(gains, modes=modes, source=source)


def _worst_modes(mode, box: ModeBox | None, options: TuningOptions):
    """(chain for (a), chain for (b)): the mode itself, or the box's worst corners."""
    if box is None:
        return mode, mode
    if box.lo.D.min() < options.min_dissipation:
        raise OptionError(f"{mode.name}: robust margins need D_lo >= min_dissipation = {options.min_dissipation:g}, "
                          f"got D_lo = {box.lo.D.min():g}")
    return box.corner(**T_CORNER), box.corner(**GAMMA_CORNER)


def tune_mode(loop: ClosedLoop, alpha: float, postures: list[np.ndarray],
              options: TuningOptions = TuningOptions(), box: ModeBox | None = None) -> ModeTuning:
    """Synthesise uniform gains for one mode (see the module docstring; ``box``: robust margins,
    ``alpha`` then the bound over the box, and the reported lambda_min at the worst corners)."""
    mode = loop.mode
    n = mode.n_drives
    equilibria = [(q, equilibrium(loop, q)) for q in postures]
    hold = holding_voltage(loop, postures)

    def decay(z: np.ndarray) -> float:
        K = uniform_gains(n, z)
        return min(-float(np.linalg.eigvals(np.asarray(loop.jacobian(x, q, *K))).real.max()) for q, x in equilibria)

    conditions = gain_conditions(mode, alpha, hold, options, box)

    bounds = [options.K1_range, options.K2_range, options.K3_range]
    result = differential_evolution(
        lambda z: -decay(z), bounds, constraints=[NonlinearConstraint(conditions, 0.0, np.inf)],
        seed=options.seed, maxiter=options.maxiter, popsize=12, tol=1e-8, polish=False, updating="deferred",
    )
    z = result.x
    c = conditions(z)
    if np.any(c < 0):
        worst = ("(a) lambda_min(T) >= (1 + alpha_margin) alpha", "(b) lambda_min(sym R) >= min_dissipation",
                 "the voltage budget")[int(np.argmin(c))]
        raise InfeasibleError(f"{mode.name}: no gains satisfy the conditions within the ranges (worst: {worst}, "
                              f"short by {-c.min():.4g}); widen the ranges, raise the voltage limit or lower the margins")
    K1, K2, K3 = uniform_gains(n, z)
    mode_T, mode_R = _worst_modes(mode, box, options)
    R = dissipation_matrix(mode_R, K2, K3)
    return ModeTuning(
        mode=mode.name, gains=ModeGains(K1, K2, K3), decay_rate=decay(z),
        lambda_min_T=float(np.linalg.eigvalsh(stiffness_matrix(mode_T, K1)).min()),
        lambda_min_sym_R=float(np.linalg.eigvalsh((R + R.T) / 2).min()), alpha=alpha, holding_voltage=hold,
        voltage_budget_used=float(options.voltage_limit - c[2]),
    )


def tune(model: Model, loops: dict[str, ClosedLoop], alphas: dict[str, float],
         options: TuningOptions = TuningOptions(), *, robust: bool = False) -> tuple[Gains, dict[str, ModeTuning]]:
    """Gains for every mode; a mirror mode takes its source's gains (same chain, docs/design.md §2).
    ``robust``: margins over each mode's parameter box (module docstring)."""
    results: dict[str, ModeTuning] = {}
    for m in model.modes:
        if m.mirror_of is None:
            results[m.name] = tune_mode(loops[m.name], alphas[m.name], nominal_postures(model, m.name), options,
                                        mode_box(model, m.name) if robust else None)
    modes = {m.name: results[m.mirror_of or m.name].gains for m in model.modes}
    mirrors = {m.name: m.mirror_of for m in model.modes if m.mirror_of}
    return Gains(model.name, modes, mirrors, "hybridwalk tune"), results


def options_dict(options: TuningOptions) -> dict:
    """Options as plain data (for the gain file header and certificate.json)."""
    return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(options).items()}


def gain_file_header(model: Model, options: TuningOptions, results: dict[str, ModeTuning], *,
                     robust: bool = False) -> str:
    """The header of the gain file ``hybridwalk tune`` writes: provenance, the options, and per
    tuned mode its decay rate and the margins of (a), (b) and the voltage budget (``robust``: over
    the parameter box, at the worst corners)."""
    return (f"Gains for model {model.name} (digest {model.digest[:16]}), produced by "
            f"`hybridwalk {'robust --tune' if robust else 'tune'}`;\n"
            "do not edit by hand: rerun the synthesis instead (hybridwalk/synthesis/tuning.py).\n"
            f"options: {options_dict(options)}\n"
            + ("robust margins over the parameter box: alpha over the torus x the box, lambda_min(T) at "
               "(P_lo, V_lo), lambda_min(sym R) at (N_lo, D_lo, V_hi)\n" if robust else "")
            + "\n".join(f"{r.mode}: decay rate {r.decay_rate:.6g} 1/s, lambda_min(T) {r.lambda_min_T:.6g} > "
                        f"(1 + margin) alpha_torus = {(1 + options.alpha_margin) * r.alpha:.6g}, "
                        f"lambda_min(sym R) {r.lambda_min_sym_R:.6g}, voltage budget {r.voltage_budget_used:.4g} V"
                        for r in results.values()))


@dataclass(frozen=True, eq=False)
class Synthesis:
    """What ``hybridwalk tune`` computes: the gains of every mode, the per-mode results of the
    tuned (non-mirror) modes, and the certified torus alpha each was tuned against."""

    model: Model
    options: TuningOptions
    gains: Gains
    modes: dict[str, ModeTuning]
    alphas: dict[str, AlphaBound]
    robust: bool = False

    @property
    def header(self) -> str:
        """The gain file's header (:func:`gain_file_header`)."""
        return gain_file_header(self.model, self.options, self.modes, robust=self.robust)

    def gain_file(self) -> str:
        """The gain file's text (deterministic: the shipped ``data/gains/<model>.toml``)."""
        return gains_to_toml(self.gains, header=self.header)


def synthesize(model: Model, options: TuningOptions = TuningOptions(), *, robust: bool = False) -> Synthesis:
    """The full synthesis of ``hybridwalk tune``: certified alpha on the torus per mode, then
    :func:`tune`. ``robust``: alpha over the torus x each mode's parameter box and the worst
    corners in every constraint (module docstring)."""
    derivations, loops = derive_closed_loops(model)
    alphas = {}
    for m in model.modes:
        if m.mirror_of is None:
            d = derivations[m.name]
            alphas[m.name] = (alpha_over_box(d, mode_box(model, m.name), "torus", max_seconds=1e9).bound if robust
                              else alpha_bound(d, "torus", max_seconds=1e9))
    gains, results = tune(model, loops, {k: a.upper for k, a in alphas.items()}, options, robust=robust)
    return Synthesis(model, options, gains, results, alphas, robust)
