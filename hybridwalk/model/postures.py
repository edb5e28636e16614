"""The nominal postures q_d an analysis is read at (per-mode synthesis, regulation, linearisation).

For a walking biped (modes ds, lss, rss; an ankle, knee and hip per leg, :func:`leg_indices`) they
come from the model's own double-support chain: knee bends of :data:`KNEE_BENDS` rad (straight
legs, the nominal walking crouch, a deeper crouch) toward the side of the knee's joint range that
is longer (the way the knee folds), with the ankle and the hip each taking half the bend back,
q_ds = (-b/2, b, -b/2), so the trunk stays upright (its absolute angle is the sum of the chain
angles) on flat feet. A bend is an angle, the same crouch relative to the leg for any leg length.
The physical posture E_ds q_ds (both legs alike) is then read in each mode's coordinates. For
COMAN (physical IIT convention) these are [ankle, knee, hip] = (0, 0, 0), (-0.2, 0.4, -0.2) and
(-0.3, 0.6, -0.3) rad. Other models use q = 0 and +-0.2 rad on every joint.
"""

from __future__ import annotations

import numpy as np

from hybridwalk.errors import ModelError
from hybridwalk.model.chain import Model
from hybridwalk.model.modes import check_walking_model

__all__ = ["nominal_postures", "crouch", "WALKING_POSTURE", "KNEE_BENDS"]


#: Index of the walking posture in :func:`hybridwalk.model.postures.nominal_postures` (the crouch).
WALKING_POSTURE = 1

#: Knee bends (rad) of the nominal postures: straight, the nominal walking crouch, a deeper crouch.
KNEE_BENDS = (0.0, 0.4, 0.6)


def _is_walking_biped(model: Model) -> bool:
    try:
        check_walking_model(model)
    except ModelError:
        return False
    return model.mode("ds").n_joints == 3


def crouch(model: Model, bend: float) -> np.ndarray:
    """Physical joint angles (``model.physical_joints`` order) of the crouch with knee bend
    ``bend`` (rad): q_phys = E_ds q_ds, q_ds = (-b/2, b, -b/2), b = +-bend toward the longer side
    of the DS knee's range (module docstring)."""
    lower, upper = model.mode("ds").limits[1]
    b = bend if abs(upper) >= abs(lower) else -bend
    q_ds = np.array([-b / 2, b, -b / 2])
    return model.embedding("ds") @ q_ds + 0.0   # + 0.0: no negative zeros


def nominal_postures(model: Model, mode: str) -> list[np.ndarray]:
    """q_d of the nominal postures in a mode's coordinates (q_mode = E^+ q_phys), clipped to the
    joint box. Models that are not walking bipeds use q = 0 and +-0.2 rad on every joint."""
    m = model.mode(mode)
    E = model.embedding(mode)
    out = []
    if _is_walking_biped(model):
        for bend in KNEE_BENDS:
            q = np.linalg.pinv(E) @ crouch(model, bend)
            out.append(np.clip(q, m.limits[:, 0], m.limits[:, 1]))
    else:
        out = [np.zeros(m.n_joints), np.full(m.n_joints, 0.2), np.full(m.n_joints, -0.2)]
        out = [np.clip(q, m.limits[:, 0], m.limits[:, 1]) for q in out]
    return out
