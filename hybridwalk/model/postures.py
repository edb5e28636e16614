"""The nominal postures q_d an analysis is read at (per-mode synthesis, regulation, linearisation).

For a biped with an ankle-knee-hip leg per side (six physical joints, the second named ``*knee``)
they are the straight legs, the nominal walking crouch and a deeper crouch, in the robot's own
joint convention; other models use q = 0 and +-0.2 rad on every joint.
"""

from __future__ import annotations

import numpy as np

from hybridwalk.model.chain import Model

__all__ = ["nominal_postures", "WALKING_POSTURE"]


#: Index of the walking posture in :func:`hybridwalk.model.postures.nominal_postures` (the crouch).
WALKING_POSTURE = 1


#: Physical postures (IIT convention, rad) the synthesis holds: [ankle, knee, hip] of each leg,
#: straight, the nominal walking crouch, and a deeper crouch.
_POSTURES_PHYSICAL = ((0.0, 0.0, 0.0), (-0.2, 0.4, -0.2), (-0.3, 0.6, -0.3))


def nominal_postures(model: Model, mode: str) -> list[np.ndarray]:
    """q_d of the nominal postures in a mode's coordinates (q_mode = E^+ q_phys), clipped to the
    joint box. Models with a single plain chain use q = 0 and +-0.2 rad on every joint."""
    m = model.mode(mode)
    E = model.embedding(mode)
    out = []
    if len(model.physical_joints) == 6 and model.physical_joints[1].endswith("knee"):
        for a, k, h in _POSTURES_PHYSICAL:
            q = np.linalg.pinv(E) @ np.array([a, k, h, a, k, h])
            out.append(np.clip(q, m.limits[:, 0], m.limits[:, 1]))
    else:
        out = [np.zeros(m.n_joints), np.full(m.n_joints, 0.2), np.full(m.n_joints, -0.2)]
        out = [np.clip(q, m.limits[:, 0], m.limits[:, 1]) for q in out]
    return out
