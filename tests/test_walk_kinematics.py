"""World kinematics of the walking robot against an independent computation: every joint from
the link lengths and the summed angles by hand (numpy), the robot's CoM as the mass-weighted sum
of its seven bodies, the soles from the foot's own frame; the foot geometry's checks."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import box_sample
from hybridwalk.errors import OptionError
from hybridwalk.walk.kinematics import OTHER, SS_MODE, FootGeometry, WorldKinematics


def _along(phi):
    """e_a(phi) = (sin phi, cos phi): along a link of absolute angle phi (x forward, z up)."""
    return np.array([np.sin(phi), np.cos(phi)])


def _across(phi):
    """e_c(phi) = (cos phi, -sin phi)."""
    return np.array([np.cos(phi), -np.sin(phi)])


def _by_hand(mode, q: np.ndarray) -> tuple[np.ndarray, list[np.ndarray], np.ndarray]:
    """(joint positions (n + 1, 2), link COMs, absolute angles) of a chain from its base joint:
    phi_m = axis_m + q_1 + ... + q_m, joint m + 1 = joint m + l_m e_a(phi_m)."""
    phi = np.array([link.axis for link in mode.links]) + np.cumsum(q)
    joints = [np.zeros(2)]
    coms = []
    for link, p in zip(mode.links, phi):
        coms.append(joints[-1] + link.com_along * _along(p) + link.com_across * _across(p))
        joints.append(joints[-1] + link.length * _along(p))
    return np.array(joints), coms, phi


@pytest.fixture(scope="module")
def kin(coman_artifacts):
    return WorldKinematics(coman_artifacts)


@pytest.mark.parametrize("base", ["right", "left"])
def test_joints_and_com_by_hand(coman, kin, rng, base):
    mode = coman.mode(SS_MODE[base])
    E = coman.embedding(mode.name)
    Q = box_sample(mode, rng, 8)
    base_ankle = np.array([0.37, 0.09])
    out = kin.evaluate(Q @ E.T, base, base_ankle)            # physical joints q_phys = E q
    foot = mode.links[-1]                                    # the base foot is the same body as the swing foot
    for k, q in enumerate(Q):
        joints, coms, phi = _by_hand(mode, q)
        other = OTHER[base]
        np.testing.assert_allclose(out[f"ankle_{base}"][k], base_ankle, atol=0)
        np.testing.assert_allclose(out["hip"][k], base_ankle + joints[2], atol=1e-12)
        np.testing.assert_allclose(out["hip"][k], base_ankle + joints[3], atol=1e-12)  # coincident hip axes
        np.testing.assert_allclose(out[f"ankle_{other}"][k], base_ankle + joints[5], atol=1e-12)
        assert out[f"pitch_{base}"][k] == 0.0
        np.testing.assert_allclose(out[f"pitch_{other}"][k], phi[-1] - np.pi, atol=1e-12)  # flat foot: phi = pi
        # the base foot, flat (phi = pi) at the base ankle, and the six links of the chain
        masses = [link.mass for link in mode.links] + [foot.mass]
        points = coms + [foot.com_along * _along(np.pi) + foot.com_across * _across(np.pi)]
        com = sum(m * p for m, p in zip(masses, points)) / sum(masses)
        np.testing.assert_allclose(out["com"][k], base_ankle + com, atol=1e-12)
    assert kin.m_total == pytest.approx(sum(masses), rel=1e-15)


def test_soles_from_the_foots_own_frame(coman, kin, rng):
    """Heel and toe: the sole lies sole_height along the foot link (e_a) below the ankle, and
    ahead of it along -e_c; flat (phi = pi) the sole is level, the toe ahead."""
    foot = kin.foot
    mode = coman.mode("rss")
    Q = box_sample(mode, rng, 6)
    out = kin.evaluate(Q @ coman.embedding("rss").T, "right", np.zeros(2))
    for k, q in enumerate(Q):
        phi = _by_hand(mode, q)[2][-1]
        heel, toe = out["soles_left"][k]
        ankle = out["ankle_left"][k]
        np.testing.assert_allclose(heel, ankle + foot.sole_height * _along(phi) + foot.heel * _across(phi), atol=1e-12)
        np.testing.assert_allclose(toe, ankle + foot.sole_height * _along(phi) - foot.toe * _across(phi), atol=1e-12)
    heel, toe = out["soles_right"][0]                        # the base foot is flat
    np.testing.assert_allclose(heel, [-foot.heel, -foot.sole_height], atol=1e-15)
    np.testing.assert_allclose(toe, [foot.toe, -foot.sole_height], atol=1e-15)


def test_sole_points_pitch_toe_down():
    f = FootGeometry(sole_height=0.1, toe=0.2, heel=0.05)
    (heel, toe), = f.sole_points(np.array([[1.0, 0.5]]), np.array([0.3]))
    assert toe[1] < heel[1]                                  # positive pitch: toe down
    np.testing.assert_allclose(np.linalg.norm(toe - heel), 0.25, rtol=1e-14)
    np.testing.assert_allclose(np.linalg.norm(toe - [1.0, 0.5]), np.hypot(0.2, 0.1), rtol=1e-14)


@pytest.mark.parametrize("field", ["sole_height", "toe", "heel"])
@pytest.mark.parametrize("value", [-0.01, float("nan"), float("inf"), "0.1"])
def test_foot_geometry_is_validated(field, value):
    with pytest.raises(OptionError, match=f"FootGeometry.{field} must be a finite number >= 0"):
        FootGeometry(**({"sole_height": 0.1, "toe": 0.1, "heel": 0.1} | {field: value}))
