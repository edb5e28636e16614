"""hybridwalk: symbolic derivation and formal analysis of switched walking controllers for
compliant (series-elastic) bipeds.

Data flows one way: model (TOML) -> :mod:`symbolic` (sympy) -> :mod:`codegen` (CasADi, C) ->
analyses -> reports. See DESIGN.md of the project for the mathematics.
"""

from .errors import ArtifactError, GainsError, HybridwalkError, ModelError, OptionError, SolverFailure
from .model import Drive, Link, Mode, Model, builtin_models, load_model

__version__ = "0.1.0"

__all__ = [
    "ArtifactError", "GainsError", "HybridwalkError", "ModelError", "OptionError", "SolverFailure",
    "Drive", "Link", "Mode", "Model", "builtin_models", "load_model", "__version__",
]
