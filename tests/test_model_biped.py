"""The physical biped tree against the generated single-support chains: with either foot flat at
its ankle, the tree's ankles, hip, foot pitches and centre of mass equal WorldKinematics' (which
evaluates the sympy-derived RSS/LSS chain functions); the masses and drives are the chains'."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hybridwalk.errors import ModelError
from hybridwalk.model.biped import SIDES, frames, planar_biped, world_point
from hybridwalk.model.chain import planar_chain
from hybridwalk.walk.kinematics import WorldKinematics


def _com(biped, q):
    f = frames(biped, q)
    total = np.zeros(2)
    for b in biped.bodies:
        total += b.mass * np.array(world_point(f[b.name], b.com))
    return total / biped.mass


def _standing_on(biped, q_phys, side, ankle_world):
    """Base coordinates that put ``side``'s ankle at ankle_world with its foot flat."""
    q = np.concatenate([[0.0, 0.0, 0.0], q_phys])
    f = frames(biped, q)
    foot = f[biped.foot_body(side)]
    pitch = -foot[2]  # the foot's absolute angle is pitch + (hip + knee + ankle)
    q[2] = pitch
    f = frames(biped, q)
    foot = f[biped.foot_body(side)]
    q[0] += ankle_world[0] - foot[0]
    q[1] += ankle_world[1] - foot[1]
    return q


def test_mass_and_drives_are_the_chains(coman):
    biped = planar_biped(coman)
    rss = coman.mode("rss")
    assert biped.mass == pytest.approx(sum(link.mass for link in rss.links) + rss.links[-1].mass, rel=1e-14)
    assert [d.joint for d in biped.drives] == list(coman.physical_joints)
    assert {d.P for d in biped.drives} == {d.P for d in rss.drives}
    assert biped.n_q == 9 and biped.coordinate_names[:3] == ("x", "z", "pitch")
    # every parent precedes its children
    seen = set()
    for b in biped.bodies:
        assert b.parent is None or b.parent in seen
        seen.add(b.name)


@pytest.fixture(scope="module")
def g1_artifacts(tmp_path_factory):
    """The G1: its thigh leans 6.9e-6 rad off the vertical (the tree puts the knee where the
    chain does, not straight below the hip)."""
    from hybridwalk.model import load_model
    from hybridwalk.pipeline import derive_model
    from hybridwalk.walk.artifacts import open_artifacts
    model = load_model("g1")
    out = tmp_path_factory.mktemp("derivations-g1")
    derive_model(model, out)
    return open_artifacts(model, out / "g1")


@pytest.mark.parametrize("robot", ["coman", "g1"])
def test_tree_kinematics_equal_the_generated_chains(robot, request):
    artifacts = request.getfixturevalue(f"{robot}_artifacts")
    biped = planar_biped(artifacts.model)
    kin = WorldKinematics(artifacts)
    rng = np.random.default_rng(3)
    for _ in range(20):
        q_phys = rng.uniform(-0.8, 0.8, 6)
        ankle = rng.uniform(-1, 1, 2)
        for side in SIDES:
            q = _standing_on(biped, q_phys, side, ankle)
            f = frames(biped, q)
            world = kin.evaluate(q_phys, side, ankle)
            for s in SIDES:
                foot = f[biped.foot_body(s)]
                np.testing.assert_allclose(foot[:2], world[f"ankle_{s}"][0], atol=1e-12)
                # WorldKinematics' pitch is the foot's angle from flat (hanging: phi - pi... here 0 flat)
                np.testing.assert_allclose(foot[2] - f[biped.foot_body(side)][2], world[f"pitch_{s}"][0], atol=1e-12)
            np.testing.assert_allclose(f["trunk"][:2], world["hip"][0], atol=1e-12)
            np.testing.assert_allclose(_com(biped, q), world["com"][0], atol=1e-12)
            soles = biped.foot.sole_points(np.array(f[biped.foot_body(side)][:2]), 0.0)
            np.testing.assert_allclose(soles[:, 1], ankle[1] - biped.foot.sole_height, atol=1e-12)


def test_frames_accept_numpy_and_sympy(coman):
    import sympy as sp
    biped = planar_biped(coman)
    q = sp.symbols("x z pitch q1:7")
    sym = frames(biped, q, sp.sin, sp.cos)["l_foot"]
    values = dict(zip(q, [0.1, 0.2, 0.3, -0.2, 0.4, 0.1, 0.3, -0.5, 0.2]))
    num = frames(biped, list(values.values()))["l_foot"]
    for a, b in zip(sym, num):
        assert float(a.subs(values)) == pytest.approx(b, abs=1e-14)
    vec = frames(biped, np.array(list(values.values()))[:, None] * np.ones(3), np.sin, np.cos)["l_foot"]
    np.testing.assert_allclose(vec[0], num[0], atol=1e-14)
    assert math.isfinite(num[2])


def test_not_a_walking_model_is_refused():
    with pytest.raises(ModelError):
        planar_biped(planar_chain(3))
