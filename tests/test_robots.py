"""The other robots end to end (issue 15 item 2), each fast: the Unitree G1 and Romeo (example-robot-data
6.0.0, shipped in hybridwalk/data/urdf) imported from their URDF with their drive table, derived,
condition (a) of the per-mode theorem certified in double support with the shipped gains (a
rigorous alpha bound over the joint limits on a small budget), and a one-step walk on the mode
chains that takes its step and tracks its reference."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from hybridwalk.bounds.alpha import alpha_bound
from hybridwalk.derivation.symbolic import derive
from hybridwalk.model.drive_table import load_drive_table
from hybridwalk.model.gains import load_gains
from hybridwalk.model.urdf_import import ImportOptions, import_urdf
from hybridwalk.model.urdf_tree import read_urdf
from hybridwalk.per_mode.theorems import stiffness_matrix
from hybridwalk.pipeline import derive_model
from hybridwalk.walk.artifacts import open_artifacts
from hybridwalk.walk.plant import PlantOptions
from hybridwalk.walk.sim import SimOptions, simulate
from hybridwalk.walk.trajectory import WalkOptions, plan_walk

DATA = Path(str(resources.files("hybridwalk").joinpath("data")))

#: robot -> URDF.
ROBOTS = {"g1": "g1_29dof_rev_1_0.urdf", "romeo": "romeo_small.urdf"}
#: The default walk's step length (m): G1 the paper's 0.12 m scaled by its leg, 0.636606 / 0.4268;
#: Romeo its own from its foot table (its ankle range does not fit the scaled walk).
STEP_LENGTH = {"g1": 0.12 * (0.30001 + 0.3365957524302487) / 0.4268, "romeo": 0.12}
#: Largest |E^+ (q - q_d)| in the active mode's coordinates (rad) and CoM error (m) on the one-step
#: walk (measured: G1 0.329 rad, 0.031 m; Romeo 0.237 rad, 0.023 m).
TRACKING_BOUND_RAD = 0.45
COM_BOUND_M = 0.08


@pytest.fixture(scope="module", params=sorted(ROBOTS))
def robot(request, tmp_path_factory):
    name = request.param
    urdf = ROBOTS[name]
    table = load_drive_table(DATA / "drives" / f"{name}-sea.toml")
    model = import_urdf(read_urdf(DATA / "urdf" / urdf), table, ImportOptions(name=name)).model
    out = tmp_path_factory.mktemp(f"derivations-{name}")
    derive_model(model, out)
    return name, model, open_artifacts(model, out / name)


def test_condition_a_holds_in_double_support_with_the_shipped_gains(robot):
    """lambda_min(T) of the shipped DS gains exceeds the rigorous upper bound on alpha over the
    DS joint limits (eq. (6); condition (a) of Theorem 1)."""
    name, model, _ = robot
    gains = load_gains(None, model)
    mode = model.mode("ds")
    lam_T = float(np.linalg.eigvalsh(stiffness_matrix(mode, gains.mode("ds").K1)).min())
    bound = alpha_bound(derive(model, "ds"), "limits", tol=0.01, max_boxes=2000, max_seconds=5.0)
    assert 0 < bound.lower <= bound.upper < lam_T


def test_a_one_step_walk_on_the_mode_chains(robot):
    """DS -> single support -> DS: the step is taken (the FSM leaves DS on the forces and lands),
    the swing foot lifts clear and ends where the plan puts it, the tracking stays bounded."""
    name, model, artifacts = robot
    walk = plan_walk(artifacts, WalkOptions(n_steps=1, stand_before=0.4, stand_after=0.8))
    assert walk.options.step_length == pytest.approx(STEP_LENGTH[name], rel=1e-12)
    r = simulate(artifacts, load_gains(None, model), walk, SimOptions(plant=PlantOptions(compile=False)))
    assert r.status == "completed" and np.all(np.isfinite(r.x))
    assert [m for m, _, _ in r.segments()] == ["ds", "lss", "ds"]
    err = np.zeros(len(r.t))
    for i, m in enumerate(("ds", "lss", "rss")):
        sel = r.mode == i
        err[sel] = np.abs((r.x[sel, :6] - r.q_d[sel]) @ np.linalg.pinv(walk.embeddings[m]).T).max(axis=1)
    assert err.max() < TRACKING_BOUND_RAD
    assert np.abs(r.com - walk.com).max() < COM_BOUND_M
    _, a, b = r.segments()[1]
    assert r.sole_other[(r.t >= a) & (r.t < b)].max() > 0.4 * walk.options.swing_height   # lifted clear
    np.testing.assert_allclose(r.ankle_right[-1, 0], walk.ankle_right[-1, 0], atol=0.02)
