"""Nominal postures (hybridwalk.model.postures) come from the model: COMAN's are the paper's
(ankle, knee, hip) = (0, 0, 0), (-0.2, 0.4, -0.2), (-0.3, 0.6, -0.3) bit for bit; on every walking
biped the crouch bends the knee into its range and keeps the trunk upright on flat feet."""

from __future__ import annotations

import numpy as np
import pytest

from hybridwalk.model import load_model, planar_chain
from hybridwalk.model.postures import KNEE_BENDS, crouch, nominal_postures

PAPER = ((0.0, 0.0, 0.0), (-0.2, 0.4, -0.2), (-0.3, 0.6, -0.3))


@pytest.mark.parametrize("mode", ["rss", "lss", "ds"])
def test_coman_postures_are_the_papers_bit_for_bit(mode):
    model = load_model("coman")
    E = model.embedding(mode)
    for (a, k, h), q in zip(PAPER, nominal_postures(model, mode), strict=True):
        expected = np.linalg.pinv(E) @ np.array([a, k, h, a, k, h])
        assert q.tobytes() == expected.tobytes()


@pytest.mark.parametrize("name", ["coman", "g1", "romeo"])
def test_the_crouch_bends_the_knee_into_its_range_with_the_trunk_upright(name):
    model = load_model(name)
    ds = model.mode("ds")
    for bend in KNEE_BENDS[1:]:
        q_ds = np.linalg.pinv(model.embedding("ds")) @ crouch(model, bend)
        assert abs(q_ds[1]) == pytest.approx(bend, abs=1e-15) and ds.limits[1, 0] <= q_ds[1] <= ds.limits[1, 1]
        assert abs(q_ds.sum()) < 1e-15                      # trunk angle: the sum of the chain angles
        for mode in ("rss", "lss"):                    # both legs alike, within every joint box
            q = nominal_postures(model, mode)[KNEE_BENDS.index(bend)]
            np.testing.assert_allclose(model.embedding(mode) @ q, crouch(model, bend), rtol=0, atol=1e-15)


def test_other_models_use_zero_and_plus_minus_point_two():
    model = planar_chain(2)
    m = model.mode_names[0]
    got = nominal_postures(model, m)
    np.testing.assert_array_equal(np.array(got), np.clip(np.array([[0, 0], [0.2, 0.2], [-0.2, -0.2]]),
                                                         model.mode(m).limits[:, 0], model.mode(m).limits[:, 1]))
