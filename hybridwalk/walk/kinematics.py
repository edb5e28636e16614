"""Whole-robot kinematics in the world frame, from the generated single-support chains.

The world frame has x forward, z up and the ground at z = 0. A foot is a flat plate: its sole is
``sole_height`` below the ankle axis, its toe ``toe`` ahead of and its heel ``heel`` behind the
ankle (the model's foot table, :func:`hybridwalk.model.feet.foot_geometry`). Given the physical joint angles and the
world position of one ankle whose foot is flat on the ground (the *base* foot), the SS chain
standing on that foot (RSS for the right foot, LSS for the left) gives every other point with
its generated ``joint_positions`` and ``com_position`` functions:

* the other ankle, the hip and the other foot's pitch phi_6 - pi (0 when flat);
* the whole robot's centre of mass: the chain's COM (everything but the base foot) and the base
  foot's own COM, m G = m_chain G_chain + m_foot G_foot.

The base foot's inertial data are those of the chain's last link (the swing foot of the same
chain): a foot is the same body whichever leg it belongs to.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from hybridwalk.walk.artifacts import Artifacts
from hybridwalk.errors import ModelError
from hybridwalk.model.feet import FootGeometry, foot_geometry
from hybridwalk.model.modes import check_walking_model, leg_indices

__all__ = ["FootGeometry", "WorldKinematics", "SS_MODE", "OTHER"]

SS_MODE = {"left": "lss", "right": "rss"}
OTHER = {"left": "right", "right": "left"}


class WorldKinematics:
    """World positions of the walking robot from its physical joint angles (see module doc).

    :meth:`relative` is a CasADi function per base side, q_phys (6) -> [other ankle (2), hip (2),
    other foot pitch (1), robot COM (2)], all relative to the base ankle.
    """

    def __init__(self, artifacts: Artifacts, foot: FootGeometry | None = None):
        model = artifacts.model
        check_walking_model(model)
        foot = foot_geometry(model) if foot is None else foot
        self.model, self.foot = model, foot
        self.legs = leg_indices(model)
        rss = model.mode("rss")
        if rss.n_joints != 6 or rss.links[2].length != 0.0:
            raise ModelError(f"model {model.name!r}: walking needs a 6-link SS chain with coincident hip axes")
        self.shank, self.thigh = rss.links[0].length, rss.links[1].length
        self.m_chain = float(sum(link.mass for link in rss.links))
        foot_link = rss.links[-1]
        self.m_foot = foot_link.mass
        self.m_total = self.m_chain + self.m_foot
        # the base foot's COM relative to its ankle when flat (the hanging foot link at phi = pi)
        self.foot_com = np.array([-foot_link.com_across, -foot_link.com_along])
        self.functions = {side: self._relative(artifacts, side) for side in SS_MODE}
        self._maps: dict[tuple[str, int], ca.Function] = {}

    def _relative(self, artifacts: Artifacts, side: str) -> ca.Function:
        mode = SS_MODE[side]
        E = self.model.embedding(mode)
        q_phys = ca.SX.sym("q_phys", E.shape[0])
        q = ca.mtimes(ca.DM(E.T), q_phys)  # E is a signed permutation: E^+ = E^T
        joints = artifacts.function(mode, "joint_positions")(q)
        com = artifacts.function(mode, "com_position")(q)
        axis = self.model.mode(mode).links[-1].axis
        pitch = axis + ca.sum1(q) - np.pi
        robot_com = (self.m_chain * com + self.m_foot * ca.DM(self.foot_com)) / self.m_total
        out = ca.vertcat(joints[:, 5], joints[:, 2], pitch, robot_com)
        return ca.Function(f"{side}_world", [q_phys], [out], ["q_phys"], ["ankle_hip_pitch_com"])

    def evaluate(self, q_phys: np.ndarray, base_side: str, base_ankle: np.ndarray) -> dict[str, np.ndarray]:
        """Vectorised world kinematics: q_phys (K, 6), base ankle (K, 2) or (2,).

        Returns ``ankle_left``, ``ankle_right``, ``hip``, ``com`` (K, 2), ``pitch_left``,
        ``pitch_right`` (K,) and ``soles_left``, ``soles_right`` (K, 2, 2) (heel, toe).
        """
        q_phys = np.atleast_2d(np.asarray(q_phys, dtype=float))
        K = q_phys.shape[0]
        key = (base_side, K)
        if key not in self._maps:
            self._maps[key] = self.functions[base_side].map(K)
        rel = np.asarray(self._maps[key](q_phys.T)).T  # (K, 7)
        base = np.broadcast_to(np.asarray(base_ankle, dtype=float), (K, 2))
        other = OTHER[base_side]
        out = {f"ankle_{base_side}": base.copy(), f"ankle_{other}": base + rel[:, 0:2],
               "hip": base + rel[:, 2:4], f"pitch_{base_side}": np.zeros(K), f"pitch_{other}": rel[:, 4],
               "com": base + rel[:, 5:7]}
        for s in SS_MODE:
            out[f"soles_{s}"] = self.foot.sole_points(out[f"ankle_{s}"], out[f"pitch_{s}"])
        return out

    def ds_leg_difference(self, q_ds: ca.SX, span: ca.SX) -> ca.SX:
        """z = (dk, dh), half the left-minus-right knee and hip angles of the two legs in DS about
        their average q_ds (physical order E q_ds), with both feet flat and the left ankle ``span``
        ahead of the right (x_L - x_R), in closed form: the chain plant's closure
        (:meth:`hybridwalk.walk.plant.Plant._ds_legs`, which solves it by Newton steps).

        With the legs' hip angles h0 +- dh and knees k0 +- dk (the ankles move with them, a + k + h
        equal on both legs: both feet flat), the thigh's and shank's absolute angles are
        alpha +- dh and beta +- (dh + dk), alpha = phi + h0, beta = alpha + k0, phi = sum(q_ds); the
        ankle difference is then A (-cos alpha, sin alpha) + B (-cos beta, sin beta) with
        A = 2 thigh sin dh and B = 2 shank sin(dh + dk), linear in (A, B): with it = (span, 0),

            A = -span sin(beta) / sin(k0),   B = span sin(alpha) / sin(k0),
            dh = asin(A / (2 thigh)),        dk = asin(B / (2 shank)) - dh

        (the principal branch, the plant's from z = 0: the legs bend alike). Defined while the
        averaged knee is bent (sin k0 != 0) and |A| <= 2 thigh, |B| <= 2 shank."""
        avg = ca.mtimes(ca.DM(self.model.embedding("ds")), q_ds)
        _, lk, lh = self.legs["left"]
        h0, k0 = avg[lh], avg[lk]
        alpha = ca.sum1(q_ds) + h0
        beta = alpha + k0
        A = -span * ca.sin(beta) / ca.sin(k0)
        B = span * ca.sin(alpha) / ca.sin(k0)
        dh = ca.asin(A / (2 * self.thigh))
        return ca.vertcat(ca.asin(B / (2 * self.shank)) - dh, dh)

    def ds_spring_shift(self, q_ds: ca.SX, span: ca.SX) -> ca.SX:
        """E_m^+ d, the legs' difference d = q_phys - E q_ds seen by the DS motors (each motor's
        spring acts on its own leg, :mod:`hybridwalk.walk.plant`): d = (-(dk + dh), dk, dh) on the
        left leg's (ankle, knee, hip) and minus that on the right's, z = (dk, dh) of
        :meth:`ds_leg_difference`."""
        z = self.ds_leg_difference(q_ds, span)
        delta = ca.vertcat(-(z[0] + z[1]), z[0], z[1])
        D = np.zeros((len(self.model.physical_joints), 3))
        for i, (jl, jr) in enumerate(zip(self.legs["left"], self.legs["right"])):
            D[jl, i], D[jr, i] = 1.0, -1.0
        return ca.mtimes(ca.DM(np.linalg.pinv(self.model.motor_embedding("ds")) @ D), delta)
