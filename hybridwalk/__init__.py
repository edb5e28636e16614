"""hybridwalk: symbolic derivation and formal analysis of switched walking controllers for
compliant (series-elastic) bipeds.

The package is organised by the stages of its pipeline; data flows one way::

    model -> derivation -> walk (generated functions at run time) -> bounds -> per_mode -> switched
          -> synthesis -> report;   pipeline joins them, cli delegates to pipeline

The main entry point of each stage is importable from here (loaded on first use, so
``import hybridwalk`` stays cheap and the walk runtime never loads sympy):

>>> import hybridwalk as hw
>>> model = hw.load_model("pendulum1")
>>> d = hw.derive(model, "ss")
>>> hw.gravity_torque(d, [0.5]).round(6)        # m g l sin(q), m = 1 kg, l = 0.5 m
array([2.351582])
"""

from hybridwalk.errors import (ArtifactError, GainsError, HybridwalkError, InfeasibleError, ModelError, OptionError,
                               OutputError, SolverFailure)
from hybridwalk.model.chain import Drive, Link, Mode, Model, builtin_models, load_model
from hybridwalk.version import __version__

#: Public name -> the module that defines it (imported on first use), stage by stage.
_LAZY = {
    # stage 1, model: gains (the model types are imported eagerly above, they need no sympy)
    "Gains": "model.gains", "load_gains": "model.gains",
    # stage 2, derivation (sympy, CasADi)
    "derive": "derivation.symbolic", "derive_all": "derivation.symbolic", "gravity_torque": "derivation.symbolic",
    "Derivation": "derivation.symbolic", "generate": "derivation.codegen",
    # stage 3, walk: the generated functions at run time (never sympy)
    "open_artifacts": "walk.artifacts", "plan_walk": "walk.trajectory", "WalkOptions": "walk.trajectory",
    "FsmOptions": "walk.fsm", "ControllerRuntime": "walk.controller", "simulate": "walk.sim",
    "SimOptions": "walk.sim",
    # stage 4, bounds
    "alpha_bound": "bounds.alpha", "AlphaBound": "bounds.alpha", "certify_min_eigenvalue": "bounds.alpha",
    # stage 5, per-mode certificates
    "theorem_margins": "per_mode.theorems", "Margins": "per_mode.theorems",
    "CertifyOptions": "per_mode.modes", "certify_modes": "per_mode.modes",
    "derive_closed_loops": "per_mode.regulation",
    # stage 6, switched certificates
    "SwitchedSystem": "switched.systems", "common_lyapunov": "switched.lyapunov", "dwell_time": "switched.dwell",
    "SwitchedOptions": "switched.error_dynamics", "error_dynamics": "switched.error_dynamics",
    "certify_switched": "switched.certificate",
    # stage 7, synthesis
    "synthesize": "synthesis.tuning", "synthesize_switched": "synthesis.switched",
    # stage 8, report
    "render_report": "report.render",
    # stage 9, pipeline
    "build_certificate": "pipeline", "certify": "pipeline", "certificate_header": "pipeline",
    "certificate_bytes": "pipeline",
}


def __getattr__(name: str):
    if name in _LAZY:
        from importlib import import_module

        return getattr(import_module(f"hybridwalk.{_LAZY[name]}"), name)
    raise AttributeError(f"module 'hybridwalk' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)


__all__ = [
    "ArtifactError", "GainsError", "HybridwalkError", "InfeasibleError", "ModelError", "OptionError",
    "OutputError", "SolverFailure",
    "Drive", "Link", "Mode", "Model", "builtin_models", "load_model", "__version__", *_LAZY,
]
