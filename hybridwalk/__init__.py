"""hybridwalk: symbolic derivation and formal analysis of switched walking controllers for
compliant (series-elastic) bipeds.

Data flows one way: model (TOML) -> :mod:`symbolic` (sympy) -> :mod:`codegen` (CasADi, C) ->
analyses -> reports. See DESIGN.md of the project for the mathematics.
"""

from .errors import ArtifactError, GainsError, HybridwalkError, ModelError, OptionError, SolverFailure
from .model import Drive, Link, Mode, Model, builtin_models, load_model


def __getattr__(name):  # the closed loop (issue 5), imported on first use: it needs casadi and matplotlib
    lazy = {"plan_walk": "trajectory", "WalkOptions": "trajectory", "ControllerRuntime": "controller",
            "FsmOptions": "hybrid", "simulate": "sim", "SimOptions": "sim", "open_artifacts": "artifacts"}
    if name in lazy:
        from importlib import import_module
        return getattr(import_module(f".{lazy[name]}", __name__), name)
    raise AttributeError(f"module 'hybridwalk' has no attribute {name!r}")

__version__ = "0.1.0"

__all__ = [
    "ArtifactError", "GainsError", "HybridwalkError", "ModelError", "OptionError", "SolverFailure",
    "Drive", "Link", "Mode", "Model", "builtin_models", "load_model", "__version__",
    "open_artifacts", "plan_walk", "WalkOptions", "FsmOptions", "ControllerRuntime", "simulate", "SimOptions",
]
