"""A Pinocchio model of a PlanarBiped, built independently of hybridwalk's derivation (shared by the
floating-dynamics and contact tests): a planar root (prismatic x, prismatic z, revolute y, the
first two massless), then every body on a revolute-y joint at its origin, with its mass, COM
(x, 0, z) and I_yy. Pinocchio's RY turns a child vector (x, z) into (c x + s z, -s x + c z), the
module's R(phi), so angles map one to one."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from hybridwalk.model.biped import SIDES


def pinocchio_biped(biped):
    """(model, data, perm, site frames): pinocchio's q = our q[perm]; site frames per side (foot, heel, toe)."""
    model = pin.Model()
    model.gravity.linear = np.array([0.0, 0.0, -biped.gravity])
    jx = model.addJoint(0, pin.JointModelPX(), pin.SE3.Identity(), "base_x")
    jz = model.addJoint(jx, pin.JointModelPZ(), pin.SE3.Identity(), "base_z")
    ids, perm = {}, [0, 1, 2]
    for b in biped.bodies:
        if b.parent is None:
            jid = model.addJoint(jz, pin.JointModelRY(), pin.SE3.Identity(), "pitch")
        else:
            place = pin.SE3(np.eye(3), np.array([b.origin[0], 0.0, b.origin[1]]))
            jid = model.addJoint(ids[b.parent], pin.JointModelRY(), place, b.joint)
            perm.append(3 + biped.joints.index(b.joint))
        inertia = pin.Inertia(b.mass, np.array([b.com[0], 0.0, b.com[1]]), np.diag([1e-3, b.inertia, 1e-3]))
        model.appendBodyToJoint(jid, inertia, pin.SE3.Identity())
        ids[b.name] = jid
    frames = {}
    for side in SIDES:
        jid = ids[biped.foot_body(side)]
        fr = [model.addFrame(pin.Frame(f"{side}_ankle", jid, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME))]
        for name, (px, pz) in zip(("heel", "toe"), biped.foot.contact_points):
            fr.append(model.addFrame(pin.Frame(f"{side}_{name}", jid, 0, pin.SE3(np.eye(3), np.array([px, 0.0, pz])),
                                               pin.FrameType.OP_FRAME)))
        frames[side] = fr
    return model, model.createData(), np.array(perm), frames


def pinocchio_sites(model, data, frames, qp, vp):
    """(s, J, J' v) of the 14 sites in pinocchio's coordinate order (rows as SITE_NAMES per side)."""
    pin.forwardKinematics(model, data, qp, vp, np.zeros(model.nv))
    pin.computeJointJacobians(model, data, qp)
    pin.updateFramePlacements(model, data)
    s, J, b = [], [], []
    world = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    for side in SIDES:
        for k, fid in enumerate(frames[side]):
            Jf = pin.getFrameJacobian(model, data, fid, world)
            acc = pin.getFrameClassicalAcceleration(model, data, fid, world)
            pos = data.oMf[fid].translation
            s += [pos[0], pos[2]]
            J += [Jf[0], Jf[2]]
            b += [acc.linear[0], acc.linear[2]]
            if k == 0:  # the ankle frame also holds the foot angle
                R = data.oMf[fid].rotation
                s.append(np.arctan2(R[0, 2], R[0, 0]))
                J.append(Jf[4])
                b.append(acc.angular[1])
    return np.array(s), np.array(J), np.array(b)
