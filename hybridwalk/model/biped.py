"""The physical robot: a floating-base sagittal biped built from a walking model's chains.

The mode chains of :mod:`hybridwalk.model.chain` are the paper's models, each with a foot welded
to the ground (eqs. (1)-(4)). The physical robot those chains describe is one tree, which this
module assembles from the right-single-support chain (RSS) and the physical joint map:

* the root is the **trunk** (the RSS chain's third link), a floating body in the sagittal plane
  with the generalised coordinates (x, z, pitch): the world position of the hip axis and the
  trunk's absolute angle (rotation about +y; 0 upright, positive tilts it forward);
* each leg hangs from the hip axis: **thigh** (hip joint), **shank** (knee joint), **foot**
  (ankle joint); the bodies' data are those of the RSS swing leg (links 4-6), the same body for
  either leg (the LSS chain is RSS mirrored, paper §IV.A); a child's joint sits at the parent
  link's distal point, length (sin a, cos a) with the link's axis a (straight down for a = pi;
  a thigh or shank may lean off it, the foot link must hang);
* the coordinates are q = [x, z, pitch, q_phys], q_phys the physical joint angles in the model's
  ``physical_joints`` order and sign convention (the one ``Model.embedding`` maps every mode to).

Frames: every body frame sits at its proximal joint and is aligned with the world (x forward,
z up) when pitch and all joints are 0 (legs straight down, feet flat: IIT's COMAN URDF
convention). A joint turns its child about +y: a vector (x, z) of the child frame has world
components R(phi) (x, z) with R(phi) = [[cos phi, sin phi], [-sin phi, cos phi]] and phi the
child's absolute angle. The hanging links' COMs follow :func:`hybridwalk.model.urdf.mode_urdf`:
(com_along sin a + com_across cos a, com_along cos a - com_across sin a) with the link's axis a.

Each physical joint carries one series-elastic drive (eq. (2): J theta'' + D theta' +
P (theta - q_joint) = V u, in the physical sign convention) and the link damper N of its chain
link. The feet are flat plates (:class:`~hybridwalk.model.feet.FootGeometry`, the model's foot
table) whose heel and toe are the contact points.

:func:`frames` is the one forward kinematics of this tree. It is written over a ``sin``/``cos``
pair, so the same code gives floats (``math``), arrays (``numpy``) and symbols (``sympy``): the
derivation stage differentiates exactly what the tests evaluate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from hybridwalk.errors import ModelError
from hybridwalk.model.chain import Model
from hybridwalk.model.feet import FootGeometry, foot_geometry
from hybridwalk.model.modes import check_walking_model, leg_indices

__all__ = ["FootGeometry", "Body", "BipedDrive", "PlanarBiped", "planar_biped", "frames", "BASE_COORDINATES",
           "SIDES"]

#: The floating base's coordinates, first in q.
BASE_COORDINATES = ("x", "z", "pitch")
#: The legs, in the order their bodies appear.
SIDES = ("left", "right")
_PREFIX = {"left": "l_", "right": "r_"}


@dataclass(frozen=True)
class Body:
    """One rigid body of the tree. ``origin`` is its joint's position in the parent frame, ``com``
    its centre of mass in its own frame (both m, (x, z)); ``inertia`` is I_yy about the COM."""

    name: str
    parent: str | None          # None: the floating root
    joint: str | None           # physical joint name (None for the root)
    origin: tuple[float, float]
    mass: float
    com: tuple[float, float]
    inertia: float
    N: float                    # link damper on the joint (Nm s/rad); 0 for the root
    limits: tuple[float, float]  # joint range (rad), physical sign convention


@dataclass(frozen=True)
class BipedDrive:
    """The series-elastic drive of one physical joint, eq. (2), in the physical sign convention."""

    joint: str
    P: float
    J: float
    D: float
    V: float


@dataclass(frozen=True)
class PlanarBiped:
    """The floating-base sagittal biped (see the module docstring). ``bodies`` lists the trunk
    first, then each leg's thigh, shank and foot (left, then right): every parent precedes its
    children. ``joints`` is the model's ``physical_joints`` order, the order of q[3:]."""

    name: str
    gravity: float
    bodies: tuple[Body, ...]
    joints: tuple[str, ...]
    drives: tuple[BipedDrive, ...]   # one per joint, in ``joints`` order
    foot: FootGeometry

    @property
    def n_q(self) -> int:
        return len(BASE_COORDINATES) + len(self.joints)

    @property
    def mass(self) -> float:
        return float(sum(b.mass for b in self.bodies))

    def body(self, name: str) -> Body:
        for b in self.bodies:
            if b.name == name:
                return b
        raise ModelError(f"biped {self.name!r} has no body {name!r}")

    def foot_body(self, side: str) -> str:
        return f"{_PREFIX[side]}foot"

    @property
    def coordinate_names(self) -> tuple[str, ...]:
        return BASE_COORDINATES + self.joints

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "gravity": self.gravity, "joints": list(self.joints),
                "bodies": [b.__dict__ | {"origin": list(b.origin), "com": list(b.com), "limits": list(b.limits)}
                           for b in self.bodies],
                "drives": [d.__dict__.copy() for d in self.drives], "foot": self.foot.__dict__.copy()}


def _hangs(link) -> bool:
    """The link hangs straight down at q = 0 (axis pi, to 1e-12 in cos)."""
    return abs(math.cos(link.axis) + 1.0) <= 1e-12


def _distal(link) -> tuple[float, float]:
    """The link's distal joint in its own frame: length (sin a, cos a) with its axis a (the
    direction e_a of :mod:`hybridwalk.derivation.symbolic`); (0, -length) for a hanging link, so
    sin(pi)'s 1e-16 does not enter. A leg link may lean (the G1's thigh: 6.9e-6 rad off pi)."""
    if _hangs(link):
        return (0.0, -link.length)
    return (link.length * math.sin(link.axis), link.length * math.cos(link.axis))


def _com(link) -> tuple[float, float]:
    s, c = math.sin(link.axis), math.cos(link.axis)
    return (link.com_along * s + link.com_across * c, link.com_along * c - link.com_across * s)


def planar_biped(model: Model, foot: FootGeometry | None = None) -> PlanarBiped:
    """The physical biped of a walking model (modes ds, lss, rss; a 6-link RSS chain whose third
    link is the trunk, with the two hip axes coincident, links 4-6 hanging); ``foot``: the model's
    own (:func:`hybridwalk.model.feet.foot_geometry`) by default."""
    check_walking_model(model)
    foot = foot_geometry(model) if foot is None else foot
    rss = model.mode("rss")
    if rss.n_joints != 6 or rss.links[2].length != 0.0:
        raise ModelError(f"model {model.name!r}: the physical biped needs a 6-link SS chain with coincident hip axes")
    trunk, thigh, shank, foot_link = rss.links[2], rss.links[3], rss.links[4], rss.links[5]
    if not _hangs(foot_link):
        raise ModelError(f"model {model.name!r}: RSS link {foot_link.name!r} must hang (axis pi) for the physical biped")
    E = model.embedding("rss")
    joints = model.physical_joints
    sign = {joints[int(np.flatnonzero(E[:, i])[0])]: float(E[:, i].sum()) for i in range(6)}
    # the swing leg's physical limits (coordinate = sign * physical joint): link i of RSS holds them
    limits = {}
    for i, link in enumerate(rss.links):
        name = joints[int(np.flatnonzero(E[:, i])[0])]
        lo, hi = sorted((sign[name] * link.limits[0], sign[name] * link.limits[1]))
        limits[name] = (lo, hi)
    legs = leg_indices(model)
    bodies = [Body("trunk", None, None, (0.0, 0.0), trunk.mass, _com(trunk), trunk.inertia, 0.0, (-math.inf, math.inf))]
    for side in SIDES:
        ankle, knee, hip = (joints[i] for i in legs[side])
        p = _PREFIX[side]
        for body, parent, joint, origin, link in (
                (f"{p}thigh", "trunk", hip, (0.0, 0.0), thigh),
                (f"{p}shank", f"{p}thigh", knee, _distal(thigh), shank),
                (f"{p}foot", f"{p}shank", ankle, _distal(shank), foot_link)):
            bodies.append(Body(body, parent, joint, origin, link.mass, _com(link), link.inertia, link.N, limits[joint]))
    Em = model.motor_embedding("rss")
    by_joint = {joints[int(np.flatnonzero(Em[:, k])[0])]: d for k, d in enumerate(rss.drives)}
    missing = [j for j in joints if j not in by_joint]
    if missing:
        raise ModelError(f"model {model.name!r}: physical joint {missing[0]!r} has no drive in the RSS chain")
    drives = tuple(BipedDrive(j, by_joint[j].P, by_joint[j].J, by_joint[j].D, by_joint[j].V) for j in joints)
    return PlanarBiped(model.name, model.gravity, tuple(bodies), joints, drives, foot)


def frames(biped: PlanarBiped, q, sin: Callable = math.sin, cos: Callable = math.cos) -> dict[str, tuple]:
    """Forward kinematics: body name -> (x, z, phi), the world position of the body frame's origin
    (its joint) and its absolute angle, for q = [x, z, pitch, q_phys] (any sequence whose entries
    ``sin``/``cos`` accept: floats, numpy arrays, sympy symbols)."""
    index = {j: 3 + k for k, j in enumerate(biped.joints)}
    out: dict[str, tuple] = {}
    for b in biped.bodies:
        if b.parent is None:
            out[b.name] = (q[0], q[1], q[2])
            continue
        px, pz, pphi = out[b.parent]
        c, s = cos(pphi), sin(pphi)
        ox, oz = b.origin
        out[b.name] = (px + c * ox + s * oz, pz - s * ox + c * oz, pphi + q[index[b.joint]])
    return out


def world_point(frame: tuple, point: tuple[float, float], sin: Callable = math.sin, cos: Callable = math.cos) -> tuple:
    """World (x, z) of a point given in a body frame (x, z, phi) of :func:`frames`."""
    x, z, phi = frame
    c, s = cos(phi), sin(phi)
    return (x + c * point[0] + s * point[1], z - s * point[0] + c * point[1])


#: The seven sites of one foot the ground can hold (the foot frame, then the heel and toe points):
#: the order of the site vector of :mod:`hybridwalk.derivation.floating` (left foot, then right).
SITE_NAMES = ("ankle_x", "ankle_z", "foot_angle", "heel_x", "heel_z", "toe_x", "toe_z")


def site_index(side: str, site: str) -> int:
    """Row of one site in the 14-vector of both feet's sites."""
    return SIDES.index(side) * len(SITE_NAMES) + SITE_NAMES.index(site)


__all__ += ["world_point", "SITE_NAMES", "site_index"]
