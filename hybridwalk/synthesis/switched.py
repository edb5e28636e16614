"""Gain synthesis for the switched system (``hybridwalk tune --switched``, docs/design.md §7).

The per-mode synthesis (:mod:`hybridwalk.synthesis.tuning`) maximises each mode's linearised decay rate.
Across switches what limits the certified dwell time of the gravity LDI over the joint box
(:mod:`hybridwalk.switched.error_dynamics`) is how fast each mode's *robust* Lyapunov function decreases over the
whole box: the certified decay rate beta_i of the mode's gravity LDI,

    He(P_i (A_i,c + B_i diag(delta) C_i)) + 2 beta_i P_i < 0   for every |delta_k| <= 1   (S-procedure),

and a stay of length T_i shrinks V_i by at least exp(-2 beta_i T_i). So this synthesis, for the
modes it is asked to retune (default: double support, whose stays are the short ones), starts
from the given gains and maximises beta_i (:func:`hybridwalk.switched.lyapunov.mode_lyapunov`, every value
re-checked) over uniform gains (K1, K2, K3), within the same conditions as the per-mode synthesis
(Theorems 1/2 with margins, voltage budget: :func:`hybridwalk.synthesis.tuning.gain_conditions`; the
gain ranges of :class:`hybridwalk.synthesis.tuning.TuningOptions`).
The search is Nelder-Mead in log-gains from the given gains with a fixed budget (deterministic:
the same gains and options give the same file). The decay rate is a proxy: the result is
judged by the certified dwell times of ``hybridwalk certify --switched --robust-dwell K`` with the
new gains (:func:`robust_dwell_comparison` runs that comparison for a report).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from hybridwalk.errors import GainsError, OptionError
from hybridwalk.switched.lyapunov import mode_lyapunov
from hybridwalk.switched.systems import SwitchedSystem
from hybridwalk.model.gains import Gains, ModeGains
from hybridwalk.model.chain import Model
from hybridwalk.per_mode.regulation import ClosedLoop
from hybridwalk.switched.error_dynamics import error_dynamics
from hybridwalk.model.modes import double_support_modes
from hybridwalk.derivation.symbolic import Derivation
from hybridwalk.synthesis.tuning import (TuningOptions, gain_conditions, holding_voltage, log_gain_search, options_dict,
                                        uniform_gains, with_mode_gains)
from hybridwalk.model.postures import nominal_postures

#: The provenance of the gains this synthesis makes (Gains.source).
SOURCE = "hybridwalk tune --switched"

__all__ = ["SwitchedTuningOptions", "ModeRetune", "ldi_decay_rate", "retune_mode", "tune_switched",
           "synthesize_switched", "switched_gain_file_header"]


@dataclass(frozen=True)
class SwitchedTuningOptions:
    """modes: modes to retune (None: the double-support modes); max_evaluations: Nelder-Mead
    budget per mode (each evaluation is one small SDP); the conditions are ``conditions``'s."""

    modes: tuple[str, ...] | None = None
    max_evaluations: int = 120
    conditions: TuningOptions = TuningOptions()


@dataclass(frozen=True)
class ModeRetune:
    """One retuned mode: gains and certified LDI decay rates before and after (1/s)."""

    mode: str
    before: ModeGains
    after: ModeGains
    decay_before: float | None
    decay_after: float | None
    conditions: tuple[float, ...]
    evaluations: int


def ldi_decay_rate(model: Model, d: Derivation, loop: ClosedLoop, gains: Gains) -> float | None:
    """beta of the mode's gravity LDI over the joint box, certified (None when none is found)."""
    e = error_dynamics(model, d, loop, gains)
    system = SwitchedSystem({e.mode: (e.A_center,)}, {}, {e.mode: (e.B, e.C)})
    r = mode_lyapunov(system, e.mode)
    return r.decay_rate if r.certified else None


def retune_mode(model: Model, d: Derivation, loop: ClosedLoop, gains: Gains, alpha: float,
                options: SwitchedTuningOptions = SwitchedTuningOptions()) -> tuple[Gains, ModeRetune]:
    """Maximise the certified LDI decay rate of one mode over uniform gains (module docstring)."""
    mode = d.mode
    g0 = gains.mode(mode.name)
    z0 = np.array([float(np.mean(g0.K1)), float(np.mean(g0.K2)), float(np.mean(g0.K3))])
    if not all(np.allclose(k, k[0]) for k in (g0.K1, g0.K2, g0.K3)):
        raise GainsError(f"{mode.name}: the starting gains must be uniform over the drives")
    conditions = gain_conditions(mode, alpha, holding_voltage(loop, nominal_postures(model, mode.name)),
                                 options.conditions)

    def decay_cost(z: np.ndarray) -> float:
        beta = ldi_decay_rate(model, d, loop, with_mode_gains(gains, model, mode.name,
                                                              ModeGains(*uniform_gains(mode.n_drives, z)), SOURCE))
        return 1.0 if beta is None else -beta

    search = log_gain_search(z0, conditions, options.conditions, decay_cost, options.max_evaluations)
    z = search.best
    after = ModeGains(*uniform_gains(mode.n_drives, z))
    new = with_mode_gains(gains, model, mode.name, after, SOURCE)
    decay0 = -search.cost_start if search.cost_start < 0 else None
    decay1 = -search.cost_best if search.cost_best < 0 else None
    return new, ModeRetune(mode.name, g0, after, decay0, decay1, tuple(float(c) for c in conditions(z)),
                           len(search.costs))


def tune_switched(model: Model, derivations: dict[str, Derivation], loops: dict[str, ClosedLoop], gains: Gains,
                  alphas: dict[str, float], options: SwitchedTuningOptions = SwitchedTuningOptions()
                  ) -> tuple[Gains, dict[str, ModeRetune]]:
    """Retune the chosen modes in turn (mirrors follow their source); other modes keep their gains."""
    modes = options.modes if options.modes is not None else double_support_modes(model)
    results = {}
    for m in modes:
        if model.mode(m).mirror_of is not None:
            raise OptionError(f"{m} is the mirror of {model.mode(m).mirror_of}: retune the source")
        gains, results[m] = retune_mode(model, derivations[m], loops[m], gains, alphas[m], options)
    return gains, results


def synthesize_switched(model: Model, gains: Gains, options: SwitchedTuningOptions = SwitchedTuningOptions()
                        ) -> tuple[Gains, dict[str, ModeRetune]]:
    """The full synthesis of ``hybridwalk tune --switched`` (as :func:`hybridwalk.synthesis.tuning.synthesize`
    for the per-mode one): derivations, the certified alpha on the torus of each mode to retune,
    then :func:`tune_switched` from ``gains``."""
    from hybridwalk.bounds.alpha import alpha_bound
    from hybridwalk.per_mode.regulation import derive_closed_loops

    derivations, loops = derive_closed_loops(model)
    modes = options.modes if options.modes is not None else double_support_modes(model)
    alphas = {m: alpha_bound(derivations[m], "torus", max_seconds=1e9).upper for m in modes}
    return tune_switched(model, derivations, loops, gains, alphas, dataclasses.replace(options, modes=tuple(modes)))


def switched_gain_file_header(model: Model, start: str, options: SwitchedTuningOptions,
                              results: dict[str, ModeRetune]) -> str:
    """The header of the gain file ``hybridwalk tune --switched`` writes: provenance (``start``
    names the starting gains), the options, and per retuned mode its certified LDI decay rate
    before and after, the new gains and the margins of the per-mode conditions."""
    def rate(x):
        return "none" if x is None else f"{x:.6g} 1/s"
    return (f"Gains for model {model.name} (digest {model.digest[:16]}), produced by `hybridwalk tune --switched` "
            f"from {start};\ndo not edit by hand: rerun the synthesis instead (hybridwalk/synthesis/switched.py).\n"
            f"options: {options_dict(options.conditions)}, max_evaluations {options.max_evaluations}\n"
            + "\n".join(f"{r.mode}: certified gravity-LDI decay rate over the joint box {rate(r.decay_before)} -> "
                        f"{rate(r.decay_after)} ({r.evaluations} evaluations); K1 {r.after.K1[0]:.6g}, "
                        f"K2 {r.after.K2[0]:.6g}, K3 {r.after.K3[0]:.6g}; condition margins "
                        + ", ".join(f"{c:.4g}" for c in r.conditions) for r in results.values())
            + "\njudged by their dwell times: hybridwalk certify --switched --robust-dwell 4 --compare-gains FILE "
              "(or --gains FILE)")
