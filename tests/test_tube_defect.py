"""hybridwalk.tube.defect: the nominal's defect bound against the defect sampled densely (the
spline's own derivative), on the soft pendulum (both laws) and on COMAN's stiff drives."""

import numpy as np
import pytest

from hybridwalk.model.gains import load_gains
from hybridwalk.tube.defect import defect_bound
from hybridwalk.tube.sampled import held_voltages
from tests.tube_systems import soft_pendulum


@pytest.fixture(scope="module")
def pendulum(tmp_path_factory):
    return soft_pendulum(tmp_path_factory.mktemp("softpend"))


def sampled_defect(rhs, nominal, Ti, windows, per: int = 50) -> np.ndarray:
    """max over ``per`` points of each window of |T^-1 (rhs(k, t, x_nom) - x_nom')| (floats, the
    spline's own derivative), (n, N)."""
    out = []
    for k in windows:
        h = nominal.t[k + 1] - nominal.t[k]
        x0, x1, m0, m1 = nominal.x[k], nominal.x[k + 1], nominal.m[k], nominal.m_end[k + 1]
        slope = (x1 - x0) / h
        a2, a3 = (3 * slope - 2 * m0 - m1) / h, (m0 + m1 - 2 * slope) / h ** 2
        u = np.linspace(0.0, h, per)[:, None]
        x, dx = x0 + m0 * u + a2 * u ** 2 + a3 * u ** 3, m0 + 2 * a2 * u + 3 * a3 * u ** 2
        out.append(np.abs(Ti @ (rhs(k, nominal.t[k] + u[:, 0], x.T) - dx.T)).max(axis=1))
    return np.array(out).T


def test_the_defect_bound_contains_the_sampled_defect_and_its_slack_is_second_order(pendulum):
    """Taylor's theorem about each sub-interval's midpoint: the bound holds the defect sampled at
    50 points per window, and four times the sub-intervals cut its slack over the sample by 10 or
    more (second order: 16; measured 16 on 2026-12-17, the first-order form would give 4)."""
    loop, reference, nominal, T, Ti = pendulum
    k = np.arange(0, 200, 25)
    sampled = sampled_defect(lambda k, t, x: loop.f(t, x), nominal, Ti, k)
    slack = []
    for pieces in (2, 4, 8):
        bound = defect_bound(loop, reference, nominal, Ti, k, pieces)
        assert np.all(sampled <= bound), pieces
        slack.append((bound - sampled).max())
    assert slack[2] * 10 <= slack[0] and slack[2] < slack[1] < slack[0], slack


def test_the_held_law_defect_bound_contains_its_sampled_defect(tmp_path):
    """The sampled law's nominal (the voltage held between samples, the rate jumping at them):
    its defect under the held voltage is enclosed, and tight (the bound within a factor 3)."""
    loop, reference, nominal, T, Ti, samples = soft_pendulum(tmp_path, "sampled")
    u = held_voltages(loop, reference, nominal, samples)
    k = np.arange(0, 200, 7)
    sampled = sampled_defect(lambda j, t, x: loop.rhs_held(x, u.lo[j][:, None]), nominal, Ti, k)
    bound = defect_bound(loop, reference, nominal, Ti, k, 8, held=u[k])
    assert np.all(sampled <= bound)
    assert bound.max() <= 3 * sampled.max(), (bound.max(), sampled.max())


def test_coman_defect_bound_is_within_a_factor_two_of_the_sampled_defect(coman, coman_artifacts):
    """On COMAN's stiff drives, 0.1 ms windows and 10 sub-intervals: the rigorous defect is at
    most twice the largest sampled one (measured 1.2x on 2026-12-17; the first-order form was 800x
    at 30 sub-intervals), and never below it."""
    from hybridwalk.tubes import FunnelOptions, walk_stretch
    st = walk_stretch(coman, load_gains(None, coman), coman_artifacts, FunnelOptions(duration=0.002, law="continuous"))
    k = np.arange(len(st.nominal.t) - 1)
    bound = defect_bound(st.loop, st.reference, st.nominal, st.Ti, k, 10)
    sampled = sampled_defect(lambda k, t, x: st.loop.f(t, x), st.nominal, st.Ti, k)
    assert np.all(sampled <= bound)
    assert bound.max() <= 2 * sampled.max(), (bound.max(), sampled.max())
