"""The physical biped as a MuJoCo model (MJCF), for an independent simulation of the walk.

:func:`biped_mjcf` writes the :class:`~hybridwalk.model.biped.PlanarBiped` of a walking model as
an MJCF document (built with :mod:`xml.etree.ElementTree`). The construction, body by body:

* **planar root**: the body ``trunk`` carries three joints, ``x`` (slide along world x), ``z``
  (slide along world z) and ``pitch`` (hinge about +y), so MuJoCo's qpos of the root is exactly the
  biped's (x, z, pitch): the body frame sits at the hip axis, world-aligned at q = 0;
* **links**: every other body is placed at its ``origin`` in the parent frame with a hinge about
  (0, 1, 0) named after its physical joint. MuJoCo turns a child about +y by R_y(phi), whose (x, z)
  block [[cos, sin], [-sin, cos]] is the rotation of :func:`hybridwalk.model.biped.frames`, so the
  hinge angles are the physical joint angles in their own sign; the link damper N is the hinge's
  ``damping``. The inertial is the body's mass at its COM (com_x, 0, com_z) with I_yy its inertia;
  I_xx = I_zz = I_yy (a physical tensor, the triangle inequality holds; these never act in the
  plane);
* **drives** (eq. (2), J theta'' + D theta' + P (theta - q) = V u): each drive is a body
  ``<joint>_rotor`` at the joint's axis in the link's parent, with a hinge ``<joint>_rotor`` about
  +y, *no mass* (a token :data:`ROTOR_BODY_MASS`, MuJoCo needs one) and the motor inertia as the hinge's ``armature`` J (armature adds J to the rotor
  degree of freedom's diagonal of the mass matrix only, so the rotor's inertia does not leak into
  the link dynamics: the paper's decoupled rotor), the motor damping D as its ``damping``, and a
  ``motor`` actuator of gear V on that hinge (ctrl = the voltage u, unlimited: the runtime clamps);
  the spring is a fixed tendon ``<joint>_spring`` of length theta - q_joint with stiffness P and
  rest length 0, so it applies P (theta - q) to the link joint and -P (theta - q) to the rotor;
* **feet**: two spheres per foot (``<foot>_heel``, ``<foot>_toe``) of radius r whose lowest points
  are the sole points of :class:`~hybridwalk.model.biped.FootGeometry` when the foot is flat; they
  collide with the ``floor`` plane (z = 0) only (no self-collision), friction mu;
* **joint limits**: each link hinge has its physical joint's range (``range``, ``limited="true"``),
  ``Body.limits`` of :mod:`hybridwalk.model.biped`, i.e. the model's link limits (for COMAN the URDF's
  ``<limit lower upper>`` of the pitch joints, ``hybridwalk/data/models/coman.toml``) in the
  physical sign convention. The end stops are MuJoCo limit constraints, active only at the range's
  ends (inside it they add no constraint row: a walk that stays inside is computed exactly as
  without them), of ``solreflimit`` (time constant ``limit_timeconst``, critically damped): a
  mechanical stop is far stiffer than a rubber sole, so its time constant is the shortest MuJoCo
  integrates stably, two timesteps. Measured (tests/test_walk_mjcf.py): the knee driven into a stop
  by its spring at 24 V (about 140 N m, three times the drive's 50 N m torque limit) passes it by
  at most 0.03 rad and rests within 0.01 rad of it. The base (x, z, pitch) and the rotors are
  unlimited;
* **contact sensors**: one MuJoCo ``contact`` sensor per sole sphere (``<foot>_<point>_contact``,
  geom1 the floor, geom2 the sphere, one slot, data :data:`CONTACT_SENSOR_DATA`): MuJoCo writes
  each sole point's contact (found, the force in the contact frame of ``mj_contactForce``, the
  point, the frame's normal and first tangent) into ``sensordata`` in the same forward pass that
  makes the contacts, which :class:`~hybridwalk.walk.mujoco_plant.MujocoPlant` reads as one
  array (a sphere meets the plane at one point, so one slot holds all of it);
* gravity (0, 0, -g); no gravity compensation of any kind.

Options (:class:`MjcfOptions`, documented there): timestep 1 ms (the control period: one MuJoCo step per sample; a
10 s walk at 0.5 ms differs by at most 7e-4 rad, same phases), the ``implicitfast``
integrator (the dampers D and N implicit), the elliptic friction cone, contact softness: the soles'
``solref`` (time constant 5 ms, critically damped); MuJoCo mixes a contact's solref from its two
geoms by their ``solmix`` (equal here), and the floor carries MuJoCo's default (20 ms, 1), so the
sole contacts' time constant is the mean, 12.5 ms (what ``d.contact.solref`` shows);
``solimp`` MuJoCo's default, the constraint solver MuJoCo's default (Newton, 100 iterations,
tolerance 1e-8; while walking it converges in one or two iterations).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

from hybridwalk.errors import OptionError
from hybridwalk.model.biped import BASE_COORDINATES, PlanarBiped

__all__ = ["MjcfOptions", "biped_mjcf", "rotor_name", "spring_name", "sole_geom_name", "contact_sensor_name",
           "FLOOR", "ROTOR_BODY_MASS", "CONTACT_SENSOR_DATA", "CONTACT_SENSOR_SIZE"]

#: The ground plane's geom name.
FLOOR = "floor"
#: Mass (kg) and inertia (kg m^2) of a rotor *body*: MuJoCo refuses moving bodies without mass, so
#: the rotor body gets this token mass at its axis; the motor inertia is the hinge's armature.
#: Its leak into the link dynamics is of this order (12 orders below the links').
ROTOR_BODY_MASS = 1e-12
#: What each sole's contact sensor reports, in this order: found (the number of contacts), the force
#: (normal, tangent 1, tangent 2; on geom2, the sole), the point (world), the normal and tangent 1.
CONTACT_SENSOR_DATA = "found force pos normal tangent"
#: Its length: 1 + 3 + 3 + 3 + 3.
CONTACT_SENSOR_SIZE = 13


@dataclass(frozen=True)
class MjcfOptions:
    """Options of the generated MJCF.

    timestep   : MuJoCo's integration step (s); the control period must be a multiple of it
    integrator : MuJoCo integrator ("implicitfast": damping implicit; "Euler", "RK4", "implicit")
    mu         : sliding friction coefficient of the soles on the floor (an assumption: rubber
                 soles on a hard floor; COMAN's is not documented)
    sole_radius: radius of the heel and toe spheres (m)
    contact_timeconst, contact_dampratio : ``solref`` of the sole geoms (s, -): time constant
                 (>= 2 timesteps for stability) and damping ratio; MuJoCo averages it with the
                 floor's into the contacts' (module docstring)
    floor_timeconst : ``solref`` time constant of the floor (s, with ``contact_dampratio``);
                 None (the default, what the walks use): MuJoCo's default (0.02, 1)
    cone       : friction cone, "elliptic" or "pyramidal"
    limit_timeconst : ``solreflimit`` time constant of the joint end stops (s, critically damped;
                 >= 2 timesteps)
    """

    timestep: float = 0.001
    integrator: str = "implicitfast"
    mu: float = 0.8
    sole_radius: float = 0.005
    contact_timeconst: float = 0.005
    contact_dampratio: float = 1.0
    cone: str = "elliptic"
    limit_timeconst: float = 0.002
    floor_timeconst: float | None = None

    def __post_init__(self):
        for name in ("timestep", "mu", "sole_radius", "contact_timeconst", "contact_dampratio", "limit_timeconst",
                     "floor_timeconst"):
            v = getattr(self, name)
            if v is None and name == "floor_timeconst":
                continue
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise OptionError(f"MjcfOptions.{name} must be a finite number > 0, got {v!r}")
        if self.integrator not in ("Euler", "RK4", "implicit", "implicitfast"):
            raise OptionError(f"MjcfOptions.integrator must be Euler, RK4, implicit or implicitfast, got {self.integrator!r}")
        if self.cone not in ("elliptic", "pyramidal"):
            raise OptionError(f"MjcfOptions.cone must be elliptic or pyramidal, got {self.cone!r}")
        for name in ("contact_timeconst", "limit_timeconst", "floor_timeconst"):
            if getattr(self, name) is not None and getattr(self, name) < 2 * self.timestep:
                raise OptionError(f"MjcfOptions.{name} ({getattr(self, name)}) must be at least two "
                                  f"timesteps ({2 * self.timestep})")


def rotor_name(joint: str) -> str:
    """Name of the rotor body, hinge and actuator of a physical joint's drive."""
    return f"{joint}_rotor"


def spring_name(joint: str) -> str:
    """Name of the tendon spring of a physical joint's drive."""
    return f"{joint}_spring"


def sole_geom_name(foot_body: str, point: str) -> str:
    """Name of a sole sphere, ``point`` "heel" or "toe"."""
    return f"{foot_body}_{point}"


def contact_sensor_name(foot_body: str, point: str) -> str:
    """Name of the contact sensor of a sole sphere."""
    return f"{sole_geom_name(foot_body, point)}_contact"


def _num(*values: float) -> str:
    return " ".join(repr(float(v)) for v in values)


def biped_mjcf(biped: PlanarBiped, options: MjcfOptions = MjcfOptions()) -> str:
    """The MJCF document of ``biped`` (see the module docstring), as a string."""
    root = ET.Element("mujoco", model=biped.name)
    ET.SubElement(root, "compiler", angle="radian", inertiafromgeom="false", autolimits="true")
    ET.SubElement(root, "option", timestep=_num(options.timestep), gravity=_num(0.0, 0.0, -biped.gravity),
                  integrator=options.integrator, cone=options.cone)
    world = ET.SubElement(root, "worldbody")
    floor = ET.SubElement(world, "geom", name=FLOOR, type="plane", size=_num(0, 0, 1), contype="0", conaffinity="1",
                          friction=_num(options.mu, 0.005, 0.0001))
    if options.floor_timeconst is not None:
        floor.set("solref", _num(options.floor_timeconst, options.contact_dampratio))
    elements = {}
    drive = {d.joint: d for d in biped.drives}
    heel, toe = biped.foot.contact_points
    r = options.sole_radius
    for b in biped.bodies:
        parent = world if b.parent is None else elements[b.parent]
        body = ET.SubElement(parent, "body", name=b.name, pos=_num(b.origin[0], 0.0, b.origin[1]))
        if b.parent is None:
            for name, axis in zip(BASE_COORDINATES, ((1, 0, 0), (0, 0, 1), (0, 1, 0))):
                ET.SubElement(body, "joint", name=name, type="slide" if name != "pitch" else "hinge",
                              axis=_num(*axis), limited="false", damping="0")
        else:
            ET.SubElement(body, "joint", name=b.joint, type="hinge", axis=_num(0, 1, 0), limited="true",
                          range=_num(*b.limits), solreflimit=_num(options.limit_timeconst, 1.0), damping=_num(b.N))
        ET.SubElement(body, "inertial", pos=_num(b.com[0], 0.0, b.com[1]), mass=_num(b.mass),
                      diaginertia=_num(b.inertia, b.inertia, b.inertia))
        elements[b.name] = body
        if b.joint is not None:  # the drive's rotor: massless, on the joint axis, in the parent link
            d = drive[b.joint]
            rotor = ET.SubElement(parent, "body", name=rotor_name(b.joint), pos=_num(b.origin[0], 0.0, b.origin[1]))
            ET.SubElement(rotor, "joint", name=rotor_name(b.joint), type="hinge", axis=_num(0, 1, 0),
                          limited="false", armature=_num(d.J), damping=_num(d.D))
            ET.SubElement(rotor, "inertial", pos=_num(0, 0, 0), mass=_num(ROTOR_BODY_MASS),
                          diaginertia=_num(ROTOR_BODY_MASS, ROTOR_BODY_MASS, ROTOR_BODY_MASS))
        if b.name in {biped.foot_body(s) for s in ("left", "right")}:
            for point, (px, pz) in (("heel", heel), ("toe", toe)):
                ET.SubElement(body, "geom", name=sole_geom_name(b.name, point), type="sphere", size=_num(r),
                              pos=_num(px, 0.0, pz + r), contype="1", conaffinity="0", condim="3",
                              friction=_num(options.mu, 0.005, 0.0001),
                              solref=_num(options.contact_timeconst, options.contact_dampratio))
    sensors = ET.SubElement(root, "sensor")
    for foot in (biped.foot_body(s) for s in ("left", "right")):
        for point in ("heel", "toe"):
            ET.SubElement(sensors, "contact", name=contact_sensor_name(foot, point), geom1=FLOOR,
                          geom2=sole_geom_name(foot, point), num="1", data=CONTACT_SENSOR_DATA)
    tendons = ET.SubElement(root, "tendon")
    actuators = ET.SubElement(root, "actuator")
    for j in biped.joints:
        d = drive[j]
        spring = ET.SubElement(tendons, "fixed", name=spring_name(j), stiffness=_num(d.P), springlength="0",
                               limited="false")
        ET.SubElement(spring, "joint", joint=rotor_name(j), coef="1")
        ET.SubElement(spring, "joint", joint=j, coef="-1")
        ET.SubElement(actuators, "motor", name=rotor_name(j), joint=rotor_name(j), gear=_num(d.V),
                      ctrllimited="false")
    ET.indent(root)
    return ET.tostring(root, encoding="unicode") + "\n"
