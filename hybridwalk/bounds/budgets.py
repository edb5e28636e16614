"""The default tolerances and budgets of the branch and bounds (:mod:`hybridwalk.bounds.alpha`),
in a module of their own so that the command line reads them without importing the solvers."""

from __future__ import annotations

from typing import Any

__all__ = ["DEFAULTS"]

DEFAULTS: dict[str, Any] = {"tol": 1e-3, "eig_tol": 1e-2, "samples": 4096, "starts": 6, "max_boxes": 200_000,
                            "max_seconds": 120.0, "seed": 0, "batch": None}
"""Default tolerance and budgets of :func:`~hybridwalk.bounds.alpha.alpha_bound` and
:func:`~hybridwalk.bounds.alpha.certify_min_eigenvalue`."""
