"""The re-check of certificates that no common quadratic Lyapunov function exists
(hybridwalk.switched.dual_check): tampered certificates, the exact LDL^T catching what floats
miss, and the weak (semidefinite) form."""

from __future__ import annotations

import pytest
import numpy as np
from conftest import A_SMALL, EMBED, RESETS, SHARED, UNSTABLE_PAIR as PAIR, numpy_adjoint
from hybridwalk.bounds.exact import fmpq_matrix
from hybridwalk.switched.dual import common_infeasibility
from hybridwalk.switched.dual_check import EXACT, adjoint, verify_infeasibility
from hybridwalk.switched.systems import SwitchedSystem


def _tampered(r, **changes):
    Z = {k: v.copy() for k, v in r.Z.items()}
    W = {k: v.copy() for k, v in r.W.items()}
    for k, f in changes.items():
        target = Z if k in Z else W
        key = k if k in Z else tuple(k.split("->"))
        target[key] = f(target[key])
    return Z, W


def test_tampered_dual_certificates_fail():
    r = common_infeasibility(PAIR)
    assert verify_infeasibility(PAIR, r.Z, r.W).ok
    # Z not PSD by a margin that floats see
    Z, W = _tampered(r, **{"lyapunov[a][0]": lambda X: X - 1.5 * np.linalg.eigvalsh(X).max() * np.diag([1.0, 0.0])})
    c = verify_infeasibility(PAIR, Z, W)
    assert not c.ok and "float check failed" in c.message
    # Z negative by 1e-14 of its norm: inside the float tolerance, caught by the exact LDL^T
    lam, V = np.linalg.eigh(r.Z["lyapunov[a][0]"])
    shave = (lam[0] + 1e-14 * lam[-1]) * np.outer(V[:, 0], V[:, 0])
    Z, W = _tampered(r, **{"lyapunov[a][0]": lambda X: (X - shave + (X - shave).T) / 2})
    assert np.linalg.eigvalsh(Z["lyapunov[a][0]"]).min() < 0
    c = verify_infeasibility(PAIR, Z, W)
    assert not c.ok and c.exact is False and "exact check failed" in c.message
    assert verify_infeasibility(PAIR, Z, W, exact=False).ok        # the float check alone would pass
    # the same dual for other flows: M is no longer PSD (SHARED has a common function, so no dual can pass)
    c = verify_infeasibility(SHARED, r.Z, r.W)
    assert not c.ok and "M not PSD" in c.message
    # a negative reset multiplier, a non-symmetric Z, a missing W
    Z, W = _tampered(r, **{"a->b": lambda X: X - np.eye(2)})
    assert not verify_infeasibility(PAIR, Z, W).ok
    Z, W = _tampered(r, **{"lyapunov[b][0]": lambda X: X + np.array([[0.0, 1e-9], [0.0, 0.0]])})
    assert "symmetric" in verify_infeasibility(PAIR, Z, W).message
    assert "missing" in verify_infeasibility(PAIR, r.Z, {}).message


@pytest.mark.slow
def test_a_semidefinite_dual_proves_the_weak_form_only():
    """Flows -I: P = e2 e2^T (singular) satisfies every inequality non-strictly, so no strong
    certificate exists and the search says not_found; the hand-made dual Z_small = 1, W = e1 e1^T
    gives M = diag(1, 0): it proves that no P > 0 works (fast switching doubles x_1, as above)."""
    system = SwitchedSystem({"big": (-np.eye(2),), "small": (A_SMALL,)}, RESETS, embeddings=EMBED)
    assert common_infeasibility(system).verdict == "not_found"
    Z = {"lyapunov[big][0]": np.zeros((2, 2)), "lyapunov[small][0]": np.ones((1, 1))}
    W = {("big", "small"): np.diag([1.0, 0.0]), ("small", "big"): np.zeros((1, 1))}
    np.testing.assert_array_equal(numpy_adjoint(system, Z, W), np.diag([1.0, 0.0]))
    for exact in (False, True):
        c = verify_infeasibility(system, Z, W, exact=exact)
        assert c.ok and not c.strong and c.statement.startswith("no P > 0"), c.message
        assert c.margins["adjoint"] == 0.0
    W[("big", "small")] = np.diag([0.5, 0.0])                      # M = diag(-1, 0): not PSD
    assert not verify_infeasibility(system, Z, W).ok


def test_the_exact_adjoint_matches_the_float_one():
    r = common_infeasibility(PAIR, exact=False)
    Mq = adjoint(PAIR, {k: fmpq_matrix(v) for k, v in r.Z.items()}, {k: fmpq_matrix(v) for k, v in r.W.items()}, EXACT)
    M = adjoint(PAIR, r.Z, r.W)
    np.testing.assert_allclose([[float(Mq[i, j]) for j in range(2)] for i in range(2)], M, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(M, numpy_adjoint(PAIR, r.Z, r.W), rtol=1e-12, atol=1e-15)
