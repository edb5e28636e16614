"""hybridwalk.tube.funnel: the Lyapunov-DE metric checked rigorously window by window; a soft
series-elastic pendulum tracking a sinusoid (certified, and simulated from the boundary of the
start set), and COMAN's right-support phase (the rate bound against sampled rates)."""

import numpy as np
import pytest

from hybridwalk.model.gains import load_gains
from hybridwalk.tube import funnel as fu
from hybridwalk.tube.closed_loop import ModeLoop
from hybridwalk.tube.nominal import HermiteNominal
from tests.tube_systems import soft_pendulum

@pytest.fixture(scope="module")
def pendulum(tmp_path_factory):
    return soft_pendulum(tmp_path_factory.mktemp("softpend"))


def test_the_soft_pendulum_funnel_is_certified_and_holds_its_simulations(pendulum):
    loop, reference, nominal, T, Ti = pendulum
    F = fu.funnel(loop, reference, nominal, T, Ti, np.full(4, 0.05), 0.5)
    assert F.verdict == "certified", F.message
    assert F.bounds.rate.max() < 0 and np.all(F.half_widths < 0.05)
    assert loop.foot is None and np.all(F.bounds.cop_margin == -np.inf)      # no foot table: no CoP bound
    # 16 solutions from the boundary of the start set, RK4 at a tenth of the window
    rng = np.random.default_rng(0)
    v = rng.normal(size=(4, 16))
    P0 = F.metric[0]
    z0 = F.rho0 * v / np.sqrt(np.einsum("in,ij,jn->n", v, P0, v))
    y = nominal.x[0][:, None] + T @ z0
    for k in range(len(nominal.t) - 1):
        t, h = nominal.t[k], (nominal.t[k + 1] - nominal.t[k]) / 10
        for _ in range(10):
            k1 = loop.f(t, y)
            k2 = loop.f(t + h / 2, y + h / 2 * k1)
            k3 = loop.f(t + h / 2, y + h / 2 * k2)
            y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + loop.f(t + h, y + h * k3))
            t += h
        z = Ti @ (y - nominal.x[k + 1][:, None])
        assert np.all(np.abs(z) <= F.half_widths[k][:, None]), k
        Pk = F.metric[k + 1]
        assert np.all(np.sqrt(np.einsum("in,ij,jn->n", z, Pk, z)) <= F.rho[k + 1])


def test_a_start_set_beyond_the_largest_leaves_the_box_and_a_tiny_box_has_none(pendulum):
    loop, reference, nominal, T, Ti = pendulum
    F = fu.funnel(loop, reference, nominal, T, Ti, np.full(4, 0.05), 0.5)
    h = np.diff(nominal.t)
    assert fu.check_funnel(F.bounds, h, F.rho0, 0.5).verdict == "certified"
    assert fu.check_funnel(F.bounds, h, 1.02 * F.rho0, 0.5).verdict == "not_found"
    coarse = fu.nominal_along(loop, nominal.x[0], fu.refined_nodes(reference, 0, len(reference.t) - 1, 1))
    tiny = fu.funnel(loop, reference, coarse, T, Ti, np.full(4, 1e-7), 0.5)
    assert tiny.verdict == "not_found" and "no start set" in tiny.message


def test_the_rigorous_rate_bounds_the_sampled_rates(pendulum):
    loop, reference, nominal, T, Ti = pendulum
    P = fu.metric_along(loop, nominal, T, Ti, 0.5)
    r = np.full(4, 0.05)
    k = np.arange(0, 150, 10)
    b = fu.window_bounds(loop, reference, nominal, T, Ti, P, r, k)
    assert np.all(fu.sampled_rate(loop, nominal, P, T, Ti, r, k, 20, np.random.default_rng(1)) <= b.rate + 1e-12)


def test_coman_right_support_rate_bound_is_sound_and_contracting_at_a_tenth_of_a_milliradian(coman, coman_artifacts):
    """COMAN's RSS closed loop along its planned reference, 0.1 ms windows, box 1e-4 in z: the
    rigorous rate bound is negative (measured -0.05 1/s on 2026-12-17, where sampling gives about
    -2) and above every sampled rate."""
    from hybridwalk.walk.gait import default_walk
    walk = default_walk(coman_artifacts)
    mode, gains = coman.mode("rss"), load_gains(None, coman).mode("rss")
    i0 = int(np.searchsorted(walk.t, 5.41 - 1e-9))
    tr, qr = walk.t[i0 - 2:i0 + 5], walk.reference("rss")[i0 - 2:i0 + 5]
    reference = HermiteNominal(tr, qr, np.gradient(qr, tr, axis=0))
    loop = ModeLoop(coman_artifacts, mode, gains, reference)
    T, Ti = fu.deflection_scaling(mode, gains)
    theta = coman_artifacts.function("rss", "theta_d")(qr[2])
    y0 = np.concatenate([qr[2], np.array(theta).ravel() - qr[2], reference.m[2], np.zeros(6)])
    nominal = fu.nominal_along(loop, y0, fu.refined_nodes(reference, 2, 4, 10))
    P = fu.metric_along(loop, nominal, T, Ti, 2.0)
    r = np.full(24, 1e-4)
    k = np.array([0, 7, 15])
    b = fu.window_bounds(loop, reference, nominal, T, Ti, P, r, k)
    assert np.all(b.rate < 0), b.rate
    # the centre of pressure's margins: within the sole, and below those of the nominal's states
    # (inside each window's box) at the window's middle and ends
    foot = loop.foot
    assert np.all(b.cop_margin > 0) and np.all(b.cop_margin[:, 0] + b.cop_margin[:, 1] < foot.heel + foot.toe)
    for s in (0.0, 0.5, 1.0):
        _, p = loop.support_reaction(nominal(nominal.t[k] + s * (nominal.t[k + 1] - nominal.t[k])).T)
        assert np.all(b.cop_margin[:, 0] <= p + foot.heel) and np.all(b.cop_margin[:, 1] <= foot.toe - p)
    assert np.all(fu.sampled_rate(loop, nominal, P, T, Ti, r, k, 10, np.random.default_rng(2)) <= b.rate)
    # the box fitted to the metric, its largest half-width 1e-3: thinner where the ellipsoids are,
    # a sound bound still (above the sampled rates), and smaller than the uniform box's of 1e-3
    fitted = fu.box_radius(P, 24, 1e-3)
    assert fitted.max() == 1e-3 and fitted.min() < 0.5e-3
    inv = np.linalg.inv(P)[:, np.arange(24), np.arange(24)].max(axis=0)
    assert np.all(fitted >= 1e-3 * np.sqrt(inv / inv.max()))           # rounded up, never down
    bf, bu = (fu.window_bounds(loop, reference, nominal, T, Ti, P, rr, k) for rr in (fitted, np.full(24, 1e-3)))
    assert np.all(fu.sampled_rate(loop, nominal, P, T, Ti, fitted, k, 10, np.random.default_rng(3)) <= bf.rate)
    assert np.all(bf.rate < bu.rate), (bf.rate, bu.rate)


def test_box_radius_is_uniform_or_fitted_and_refuses_other_shapes():
    P = np.array([np.diag([1.0, 4.0, 16.0]), np.diag([1.0, 16.0, 64.0])])
    np.testing.assert_array_equal(fu.box_radius(P, 3, 0.5, "uniform"), [0.5, 0.5, 0.5])
    np.testing.assert_array_equal(fu.box_radius(P, 3, 0.5), [0.5, 0.25, 0.125])     # sqrt of max (P^-1)_ii
    np.testing.assert_array_equal(fu.box_radius(P, 2, 0.5), [0.5, 0.25])             # the first n coordinates
    with pytest.raises(ValueError, match="box shape"):
        fu.box_radius(P, 3, 0.5, "round")


def test_a_stretch_too_long_for_a_funnel_reports_the_longest_one_that_has_it(pendulum):
    """The same bounds with a defect that grows after the middle: no start set over the whole
    stretch, and the longest prefix that has one is found and is itself certified."""
    import dataclasses
    loop, reference, nominal, T, Ti = pendulum
    F = fu.funnel(loop, reference, nominal, T, Ti, np.full(4, 0.05), 0.5)
    h = np.diff(nominal.t)
    defect = F.bounds.defect.copy()
    defect[len(h) // 2:] = 100 * 0.05 / (F.bounds.half_width.max() * h.sum())   # leaves the box in a hundredth of the stretch
    b = dataclasses.replace(F.bounds, defect=defect)
    whole = fu.check_funnel(b, h, fu.largest_start(b, h), 0.5)
    assert whole.verdict == "not_found" and "the longest stretch from the start with a funnel is" in whole.message
    L, start = fu.longest_prefix(b, h)
    assert 0 < L < len(h) and start > 0
    cut = dataclasses.replace(b, **{f: getattr(b, f)[:L] for f in ("t", "rate", "defect", "half_width", "voltage",
                                                                  "normal_force", "friction", "cop_margin")})
    assert fu.check_funnel(cut, h[:L], start, 0.5).verdict == "certified"
    longer = dataclasses.replace(b, **{f: getattr(b, f)[:L + 1] for f in ("t", "rate", "defect", "half_width",
                                                                         "voltage", "normal_force", "friction",
                                                                         "cop_margin")})
    assert fu.largest_start(longer, h[:L + 1]) <= 0



def test_an_unknown_box_shape_is_refused_by_the_funnel_too(pendulum):
    loop, reference, nominal, T, Ti = pendulum
    with pytest.raises(ValueError, match="box shape"):
        fu.funnel(loop, reference, nominal, T, Ti, 1e-3, 2.0, box="round")
