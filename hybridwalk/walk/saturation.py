"""The drive saturation, in one place for the controller runtime and the simulated plant.

Per drive (:mod:`hybridwalk.model.drives`): the current limit is the band
|u - (D/V) theta'| <= tau_max / V around the back-EMF of eq. (2) (tau_max = i_max D / V the motor
torque limit), the supply limit |u| <= u_max; the band is applied first, the supply last:

    sat(u) = clip(clip(u, g theta' - b, g theta' + b), -u_max, u_max),   g = D/V, b = tau_max/V.

The runtime applies it to its command at the control sample (its measured theta'); the plant
applies it inside every Runge-Kutta stage with the instantaneous theta' (the drive's current loop
acts continuously, the command is held). ``hw_controller.c`` does the same as the runtime.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from hybridwalk.model.chain import Model
from hybridwalk.model.drives import DriveLimits

__all__ = ["drive_saturation", "mode_saturation"]


def drive_saturation(u, dtheta, u_max: np.ndarray, gain: np.ndarray, band: np.ndarray):
    """sat(u) of the module doc on CasADi vectors (u, theta' over the same drives); with every
    band infinite only the supply clamp is built (the same expression as a plain clamp)."""
    if np.all(np.isinf(band)):
        out = u
    else:
        centre = ca.DM(gain) * dtheta
        out = ca.fmin(ca.fmax(u, centre - ca.DM(band)), centre + ca.DM(band))
    return ca.fmin(ca.fmax(out, -ca.DM(u_max)), ca.DM(u_max))


def mode_saturation(limits: DriveLimits, model: Model, mode: str):
    """(u, theta') -> sat(u) over the mode's drives (its own coordinates), as a Python callable on CasADi
    expressions (:meth:`DriveLimits.mode_bounds`)."""
    u_max, gain, band = limits.mode_bounds(model, mode)
    return lambda u, dtheta: drive_saturation(u, dtheta, u_max, gain, band)
