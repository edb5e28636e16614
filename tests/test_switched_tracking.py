"""The tracking-error bound across switches (hybridwalk.switched.tracking), on the textbook pair."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from conftest import UNSTABLE_PAIR
from hybridwalk.switched import tracking
from hybridwalk.switched.dwell import dwell_certificate


class _Jump:
    """A jump of the equilibrium bounded by ``size`` in the Euclidean norm: ||Delta||_P <= size sqrt(lambda_max(P))."""

    def __init__(self, size: float):
        self.size = size

    def bound(self, P: np.ndarray) -> float:
        return self.size * float(np.sqrt(np.linalg.eigvalsh(P).max()))


@pytest.fixture(scope="module")
def certificate():
    r = dwell_certificate(UNSTABLE_PAIR, {"a": 4.0, "b": 4.0})
    assert r.verdict == "certified"
    return r


def _bound(r, **kw):
    B = {m: np.array([[0.0], [1.0]]) for m in UNSTABLE_PAIR.modes}
    jumps = {t: _Jump(0.01) for t in UNSTABLE_PAIR.resets}
    joints = {m: np.eye(1) for m in UNSTABLE_PAIR.modes}
    return tracking.tracking_bound(UNSTABLE_PAIR, r.P, r.dwell, B, jumps, 0.1, joints, **kw)


def test_bound_is_verified_exactly_and_its_gains_are_the_matrix_norms(certificate):
    tb = _bound(certificate, exact=True)
    assert tb.verified and tb.exact is True, tb.message
    for (i, j), G in UNSTABLE_PAIR.resets.items():
        E = scipy.linalg.expm(UNSTABLE_PAIR.A[i][0] * certificate.dwell[i])
        Ri, Rj = scipy.linalg.sqrtm(certificate.P[i]).real, scipy.linalg.sqrtm(certificate.P[j]).real
        gain = np.linalg.norm(Rj @ G @ E @ np.linalg.inv(Ri), 2)
        assert gain <= tb.kappa[(i, j)] <= gain * (1 + 1e-5) and tb.kappa[(i, j)] < 1
    assert all(np.all(np.isfinite(v)) for v in tb.physical.values())
    assert tb.physical["combined"][0] >= max(tb.physical["rate"][0], tb.physical["jumps"][0])


def test_gains_below_the_true_norms_are_refused(certificate, monkeypatch):
    monkeypatch.setattr(tracking, "INFLATE", -1e-4)
    tb = _bound(certificate, exact=True)
    assert not tb.verified and tb.exact is None and "largest eigenvalue" in tb.message
