"""``hybridwalk robust``: which verdicts survive over a parameter box, and robust gains.

For a model with intervals (its own, or a parameter-box file applied on top,
:mod:`hybridwalk.model.parameter_box`) and a gain set, every mode is certified over the box
(:func:`hybridwalk.per_mode.robust.certify_mode_over_box`: alpha over joint box x parameter box,
(a), (a'), (b) and the theorem on the torus and on the joint-limit box). With ``tune``, gains with
robust margins are synthesised (:func:`hybridwalk.synthesis.tuning.synthesize` with
``robust=True``) and certified over the box the same way. A mirror mode takes its source's alpha
bounds (the same chain); everything that depends on its gains is computed for it.

The result, :class:`RobustStudy`, is a frozen dataclass whose :meth:`RobustStudy.to_record` is the
``robust.json`` the command writes (no wall times: the same inputs give the same file).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from hybridwalk.derivation.symbolic import derive
from hybridwalk.model.chain import Model
from hybridwalk.model.gains import Gains
from hybridwalk.model.parameter_box import mode_box
from hybridwalk.per_mode.modes import CertifyOptions
from hybridwalk.per_mode.robust import RobustMode, certify_mode_over_box
from hybridwalk.synthesis.tuning import Synthesis, TuningOptions, options_dict, synthesize
from hybridwalk.version import __version__

__all__ = ["FORMAT", "RobustStudy", "certify_over_box", "robust_study", "summary", "summary_text"]

FORMAT = "hybridwalk-robust"


def certify_over_box(model: Model, gains: Gains, options: CertifyOptions = CertifyOptions(), *,
                     same_box: dict[str, RobustMode] | None = None) -> dict[str, RobustMode]:
    """Every mode of ``model`` with ``gains`` over its parameter box (sources before mirrors, a
    mirror reusing its source's alpha bounds); in the model's mode order. ``same_box``: results of
    another gain set over the same model, box and options, whose alpha bounds are reused (alpha
    does not depend on the gains)."""
    out: dict[str, RobustMode] = {}
    for m in sorted(model.modes, key=lambda m: m.mirror_of is not None):
        alphas = ({box: r.alpha for box, r in out[m.mirror_of].boxes.items()} if m.mirror_of else
                  {box: r.alpha for box, r in same_box[m.name].boxes.items()} if same_box else None)
        out[m.name] = certify_mode_over_box(derive(model, m.name), mode_box(model, m.name), gains.mode(m.name),
                                            options, alphas=alphas)
    return {m.name: out[m.name] for m in model.modes}


@dataclass(frozen=True, eq=False)
class RobustStudy:
    """The verdicts over the parameter box with the given gains (``given``) and, when asked, the
    robust synthesis (``synthesis``) and the verdicts of its gains (``robust``)."""

    model: Model
    parameter_box: str
    options: CertifyOptions
    given: dict[str, RobustMode]
    synthesis: Synthesis | None = None
    robust: dict[str, RobustMode] | None = None

    def to_record(self) -> dict[str, Any]:
        rec: dict[str, Any] = {
            "format": FORMAT, "hybridwalk_version": __version__, "model": self.model.name,
            "model_digest": self.model.digest, "parameter_box": self.parameter_box,
            "options": self.options.to_record(), "given_gains": {k: m.to_record() for k, m in self.given.items()},
            "summary": {"given_gains": summary(self.given)},
        }
        if self.synthesis is not None and self.robust is not None:
            s = self.synthesis
            rec["robust_synthesis"] = {
                "options": options_dict(s.options),
                "tuning": {k: {"decay_rate": t.decay_rate, "lambda_min_T_worst": t.lambda_min_T,
                               "lambda_min_sym_R_worst": t.lambda_min_sym_R, "alpha_torus_box": t.alpha,
                               "holding_voltage": t.holding_voltage, "voltage_budget_used": t.voltage_budget_used}
                           for k, t in s.modes.items()},
                "modes": {k: m.to_record() for k, m in self.robust.items()},
            }
            rec["summary"]["robust_gains"] = summary(self.robust)
        return rec


def summary_text(record: dict[str, Any]) -> str:
    """The ``summary`` of a robust.json record, one line per gain set and mode."""
    lines = []
    for gains, modes in record["summary"].items():
        for mode, v in modes.items():
            boxes = "; ".join(f"{box}: alpha <= {v[box]['alpha_upper']:.6g} (attained {v[box]['alpha_sampled']:.6g}), "
                              f"(a) {v[box]['a']}, (a') {v[box]['a_prime']}, theorem {v[box]['theorem']}"
                              for box in v if box != "b")
            lines.append(f"{gains} {mode}: (b) {v['b']}; {boxes}")
    return "\n".join(lines)


def summary(modes: dict[str, RobustMode]) -> dict[str, dict[str, Any]]:
    """Per mode: the verdict of (b) and, per joint box, of (a), (a') and the theorem."""
    return {k: {"b": m.condition_b.verdict,
                **{box: {"a": b.condition_a.verdict, "a_prime": b.condition_a_prime.verdict,
                         "theorem": b.theorem.verdict, "alpha_upper": b.alpha.upper,
                         "alpha_sampled": b.alpha.sampled_lower} for box, b in m.boxes.items()}}
            for k, m in modes.items()}


def robust_study(model: Model, gains: Gains, *, parameter_box: str = "", tune: bool = False,
                 options: CertifyOptions = CertifyOptions(), tuning: TuningOptions = TuningOptions()) -> RobustStudy:
    """Certify ``gains`` over the model's parameter box, and with ``tune`` synthesise robust gains
    and certify them too (module docstring). ``parameter_box`` names the box's source (recorded)."""
    given = certify_over_box(model, gains, options)
    if not tune:
        return RobustStudy(model, parameter_box, options, given)
    synthesis = synthesize(model, tuning, robust=True)
    return RobustStudy(model, parameter_box, options, given, synthesis,
                       certify_over_box(model, synthesis.gains, options, same_box=given))
