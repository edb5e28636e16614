"""The few exception classes of hybridwalk.

Library code raises these; only :mod:`hybridwalk.cli` turns them into a one-line message and
exit status 2.
"""

from __future__ import annotations


class HybridwalkError(Exception):
    """Base class: an input or a state the user has to fix."""


class ModelError(HybridwalkError, ValueError):
    """A model file or a Model field is invalid."""


class GainsError(HybridwalkError, ValueError):
    """A gain file or a gain value is invalid."""


class OptionError(HybridwalkError, ValueError):
    """A command-line or keyword option is invalid."""


class ArtifactError(HybridwalkError, RuntimeError):
    """Generated artifacts are missing, stale or inconsistent."""


class OutputError(HybridwalkError, ValueError):
    """An output path cannot be written safely: it leaves ``--out``, goes through a symbolic link,
    is a file where a folder goes (or the reverse), or is a folder holding files hybridwalk did not
    write (:mod:`hybridwalk.files`)."""


class InfeasibleError(HybridwalkError, ArithmeticError):
    """No result exists under the conditions asked for: no gains satisfy the theorems' conditions
    within the ranges (``tune``), or the walk a certificate is read against does not complete."""


class SolverFailure(HybridwalkError, RuntimeError):
    """A numerical backend failed; it is reported, never turned into a result."""
