"""The generated files of a model, ``derivations/<model>/``: their names and how one is loaded.

This module imports CasADi only (never sympy): the walk stage reads the generated functions
through it, while :mod:`hybridwalk.derivation.codegen` writes them.
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca

from hybridwalk.errors import ArtifactError

__all__ = ["FUNCTION_NAMES", "load_function"]

#: The generated functions of each mode, in manifest order (docs/design.md §8).
FUNCTION_NAMES = (
    "tau_g", "dtau_g_dq", "mass_matrix", "coriolis", "u_gc", "theta_d", "control",
    "forward_dynamics", "com_position", "joint_positions",
)


def load_function(directory: Path, mode: str, name: str) -> ca.Function:
    """Load one generated function, ``<directory>/<mode>_<name>.casadi`` (no sympy needed)."""
    path = Path(directory) / f"{mode}_{name}.casadi"
    if not path.is_file():
        raise ArtifactError(f"{path}: missing; run `hybridwalk derive`")
    return ca.Function.deserialize(path.read_text())

