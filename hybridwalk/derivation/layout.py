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
from hybridwalk.model.names import is_name

__all__ = ["FUNCTION_NAMES", "FUNCTION_FILE", "MANIFEST", "DERIVATION_TEXT", "c_source_names", "function_path",
           "is_generated_name", "load_function"]

#: The generated functions of each mode, in manifest order (docs/design.md §8).
FUNCTION_NAMES = (
    "tau_g", "dtau_g_dq", "mass_matrix", "coriolis", "u_gc", "theta_d", "control",
    "forward_dynamics", "com_position", "joint_positions",
)

#: The file of one generated function, ``<mode>_<name>.casadi`` (``Function.save``'s format).
FUNCTION_FILE = "{mode}_{name}.casadi"

#: The manifest (model digest, versions, modes, and the sha256 of every other generated file) and
#: the derivation written out in LaTeX.
MANIFEST, DERIVATION_TEXT = "manifest.json", "derivation.md"


def c_source_names(model_name: str) -> tuple[str, str]:
    """The C source and header CasADi's code generator writes, ``hybridwalk_<model>.c`` / ``.h``."""
    return f"hybridwalk_{model_name}.c", f"hybridwalk_{model_name}.h"


def is_generated_name(model_name: str, name: str) -> bool:
    """True iff ``name`` is a file name ``hybridwalk derive`` writes into ``<out>/<model_name>/``
    (for any mode name: ``<mode>_<function>.casadi``, the C files, the manifest, the derivation),
    how a folder is recognised as derive's own before it is replaced.

    >>> [is_generated_name("coman", n) for n in ("ds_tau_g.casadi", "hybridwalk_coman.c", "notes.txt",
    ...                                          "../x_tau_g.casadi", "manifest.json")]
    [True, True, False, False, True]
    """
    if name in (MANIFEST, DERIVATION_TEXT, *c_source_names(model_name)):
        return True
    stem, dot, suffix = name.rpartition(".")
    return (dot == "." and suffix == "casadi"
            and any(stem.endswith(f"_{f}") and is_name(stem[:-len(f) - 1]) for f in FUNCTION_NAMES))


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
