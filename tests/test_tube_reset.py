"""hybridwalk.tube.reset: the reset in deflection coordinates against the reset map on the
generated state, and the containment bound against the exact largest value over an ellipsoid
(closed form: a spectral norm) and against sampled points."""

import numpy as np
import pytest
import scipy.linalg

from hybridwalk.bounds.interval import Interval
from hybridwalk.model.modes import reset_map
from hybridwalk.tube.closed_loop import from_deflections, to_deflections
from hybridwalk.tube.reset import deflection_reset, image_inside


@pytest.mark.parametrize("source, target", [("rss", "ds"), ("lss", "ds"), ("ds", "lss"), ("ds", "rss")])
def test_the_deflection_reset_is_the_reset_map(coman, source, target, rng):
    R = deflection_reset(coman, source, target)
    assert set(np.unique(np.abs(R))) <= {0.0, 0.5, 1.0}            # exact entries
    r = reset_map(coman, source, target)
    S_a, S_b = (np.asarray(coman.mode(m).S, float) for m in (source, target))
    for _ in range(5):
        y = rng.normal(size=R.shape[1])
        np.testing.assert_allclose(R @ y, to_deflections(r.apply(from_deflections(y, S_a)), S_b), atol=1e-14)


def _spd(rng, n, spread=3.0):
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    return (Q * np.exp(rng.uniform(-spread, spread, n))) @ Q.T


def test_the_containment_ratio_is_the_exact_largest_value_rounded_up(rng):
    n_a, n_b = 7, 5
    S_a, S_b = _spd(rng, n_a), _spd(rng, n_b)
    M = rng.normal(size=(n_b, n_a))
    # with c = 0 the largest sqrt(w^T S_b w) over z^T S_a z <= rho_a^2 is rho_a ||S_b^1/2 M S_a^-1/2||_2
    exact = 0.7 * np.linalg.norm(np.real(scipy.linalg.sqrtm(S_b)) @ M @ np.linalg.inv(np.real(scipy.linalg.sqrtm(S_a))), 2)
    ratio = image_inside(S_a, 0.7, Interval.of(np.zeros(n_b)), Interval.of(M), S_b, 2.0)
    assert exact / 2.0 <= ratio <= exact / 2.0 * (1 + 1e-6)


def test_the_containment_ratio_bounds_every_sampled_image_point(rng):
    n_a, n_b = 6, 4
    S_a, S_b = _spd(rng, n_a, 2.0), _spd(rng, n_b, 2.0)
    M, c = rng.normal(size=(n_b, n_a)), rng.normal(size=n_b)
    box_M, box_c = Interval(M - 1e-3, M + 1e-3), Interval(c - 1e-3, c + 1e-3)
    ratio = image_inside(S_a, 0.5, box_c, box_M, S_b, 1.0)
    L = np.linalg.cholesky(S_a)
    v = rng.normal(size=(n_a, 2000))
    z = 0.5 * np.linalg.solve(L.T, v / np.linalg.norm(v, axis=0))    # on the boundary z^T S_a z = 0.25
    for sign in (-1.0, 1.0):
        w = (c + sign * 1e-3)[:, None] + (M + sign * 1e-3) @ z
        assert np.sqrt(np.einsum("in,ij,jn->n", w, S_b, w)).max() <= ratio
    far = image_inside(S_a, 0.5, box_c, box_M, S_b, 1e-3)                # a much smaller target: not inside
    assert far > 1.0


def test_a_non_definite_metric_gives_no_containment():
    S = np.diag([1.0, -1.0])
    assert image_inside(S, 1.0, Interval.of(np.zeros(2)), Interval.of(np.eye(2)), np.eye(2), 1.0) == np.inf
