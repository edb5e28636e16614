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


class SolverFailure(HybridwalkError, RuntimeError):
    """A numerical backend failed; it is reported, never turned into a result."""
