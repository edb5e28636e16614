"""Switched systems and their symmetries (hybridwalk.switched.systems)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import A1, ROT, SYM_PAIR, UNSTABLE_PAIR
from hybridwalk.switched.systems import (SwitchedSystem, Symmetry, orbit, representatives, tie_to_orbits,
                                         transition_key)


def test_a_broken_symmetry_is_refused():
    with pytest.raises(ValueError, match="symmetry does not hold"):
        SwitchedSystem({"a": (A1,), "b": (A1,)}, UNSTABLE_PAIR.resets,
                       symmetry=Symmetry({"a": "b", "b": "a"}, {"a": ROT, "b": ROT.T}))


def test_shapes_are_checked():
    with pytest.raises(ValueError, match="G must be"):
        SwitchedSystem({"a": (A1,)}, {("a", "a"): np.eye(3)})
    with pytest.raises(ValueError, match="unknown mode"):
        SwitchedSystem({"a": (A1,)}, {("a", "b"): np.eye(2)})


def test_orbits_and_representatives():
    assert representatives(SYM_PAIR) == (["a"], [("a", "b")])
    assert representatives(UNSTABLE_PAIR) == (["a", "b"], [("a", "b"), ("b", "a")])
    assert orbit(SYM_PAIR, "a") == ("a", "b") and orbit(UNSTABLE_PAIR, "a") == ("a",)
    assert tie_to_orbits(SYM_PAIR, {"a": 1.0, "b": 2.0}) == {"a": 1.0, "b": 1.0}
    assert transition_key(("a", "b")) == "a->b"
