"""The generated files of a model, ``derivations/<model>/``: their names and how one is loaded.

This module imports CasADi only (never sympy): the walk stage reads the generated functions
through it, while :mod:`hybridwalk.derivation.codegen` writes them. Each function is one file in
CasADi's own format (``Function.save``), so ``casadi.Function.load`` reads it in Python and
``casadi::Function::load`` in C++, without hybridwalk.
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca

from hybridwalk.errors import ArtifactError

__all__ = ["FUNCTION_NAMES", "FUNCTION_FILE", "function_path", "load_function"]

#: The generated functions of each mode, in manifest order (docs/design.md §8).
FUNCTION_NAMES = (
    "tau_g", "dtau_g_dq", "mass_matrix", "coriolis", "u_gc", "theta_d", "control",
    "forward_dynamics", "com_position", "joint_positions",
)

#: The file of one generated function, ``<mode>_<name>.casadi`` (``Function.save``'s format).
FUNCTION_FILE = "{mode}_{name}.casadi"


def function_path(directory: Path, mode: str, name: str) -> Path:
    """``<directory>/<mode>_<name>.casadi``."""
    return Path(directory) / FUNCTION_FILE.format(mode=mode, name=name)


def load_function(directory: Path, mode: str, name: str) -> ca.Function:
    """Load one generated function, ``<directory>/<mode>_<name>.casadi``, with
    ``casadi.Function.load`` (no sympy needed)."""
    path = function_path(directory, mode, name)
    if not path.is_file():
        raise ArtifactError(f"{path}: missing; run `hybridwalk derive`")
    try:
        return ca.Function.load(str(path))
    except RuntimeError as exc:
        raise ArtifactError(f"{path}: not a CasADi function file ({str(exc).strip().splitlines()[-1]}); "
                            "run `hybridwalk derive`") from None
