"""Shared fixtures: seeded randomness and the COMAN model derived once per session."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hybridwalk.codegen import mode_functions
from hybridwalk.model import load_model
from hybridwalk.symbolic import derive_all

ROOT = Path(__file__).resolve().parents[1]
COMAN_MODES = ("rss", "lss", "ds")


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(0)


@pytest.fixture(scope="session")
def coman():
    return load_model("coman")


@pytest.fixture(scope="session")
def coman_derivations(coman):
    return derive_all(coman)


@pytest.fixture(scope="session")
def coman_functions(coman_derivations):
    """CasADi functions built in memory from the derivations (not the committed files)."""
    return {name: mode_functions(d) for name, d in coman_derivations.items()}


def box_sample(mode, rng, count):
    """Uniform samples from a mode's joint-limit box, shape (count, n)."""
    lim = mode.limits
    return rng.uniform(lim[:, 0], lim[:, 1], size=(count, len(lim)))
