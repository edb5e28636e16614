"""tau_g and M against an independent rigid-body library (Pinocchio) on the exported URDF."""

from __future__ import annotations

import numpy as np
import pytest

from hybridwalk.cli import main

from conftest import COMAN_MODES, box_sample

pin = pytest.importorskip("pinocchio", reason="Pinocchio (PyPI 'pin', in the test extra) is needed")


def _pinocchio_model(path, gravity):
    model = pin.buildModelFromUrdf(str(path))
    model.gravity.linear = np.array([0.0, 0.0, -gravity])
    return model, model.createData()


@pytest.mark.parametrize("mode", COMAN_MODES)
def test_exported_urdf_matches_pinocchio(coman, coman_functions, tmp_path, rng, mode):
    path = tmp_path / f"{mode}.urdf"
    assert main(["export-urdf", "--mode", mode, "-o", str(path)]) == 0
    model, data = _pinocchio_model(path, coman.gravity)
    assert [model.names[i] for i in range(1, model.njoints)] == list(coman.mode(mode).joint_names)
    f = coman_functions[mode]
    for q in np.vstack([box_sample(coman.mode(mode), rng, 10), rng.uniform(-np.pi, np.pi, (5, model.nq))]):
        # Pinocchio's generalized gravity is dU_g/dq = -tau_g
        g = pin.computeGeneralizedGravity(model, data, q)
        np.testing.assert_allclose(np.asarray(f["tau_g"](q)).ravel(), -g, atol=1e-9, rtol=0)
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        np.testing.assert_allclose(np.asarray(f["mass_matrix"](q)), M, atol=1e-9, rtol=0)
        dq = rng.uniform(-2, 2, model.nq)
        # C(q, dq) dq: Pinocchio's nonLinearEffects minus gravity
        Cdq = pin.nonLinearEffects(model, data, q, dq) - g
        np.testing.assert_allclose(np.asarray(f["coriolis"](q, dq)) @ dq, Cdq, atol=1e-9, rtol=0)


def test_urdf_export_is_deterministic(tmp_path):
    a, b = tmp_path / "a.urdf", tmp_path / "b.urdf"
    assert main(["export-urdf", "--mode", "ds", "-o", str(a)]) == 0
    assert main(["export-urdf", "--mode", "ds", "-o", str(b)]) == 0
    assert a.read_bytes() == b.read_bytes()
