"""Reading a 3D URDF safely into a kinematic tree (stage 1; the parser of ``hybridwalk import-urdf``,
:mod:`hybridwalk.model.urdf_import`).

The XML goes through ``defusedxml`` with DTDs, entities and external references forbidden, so no
entity is expanded and nothing is fetched (meshes are never opened: only ``<inertial>``, joint
origins, axes and limits are read). Limits, checked before any work on the content:

* MAX_URDF_BYTES = 8 MiB per file (IIT's COMAN URDF is 46 kB); a larger file is refused unparsed;
* MAX_URDF_LINKS = 1000 links (and as many joints).

The tree: exactly one root link; every joint names a known parent and child; a link is the child
of at most one joint; no cycle. Joint types ``fixed``, ``revolute`` and ``continuous`` are read;
any other type (prismatic, floating, planar) is refused. A link without ``<inertial>`` is
massless. A mass must be finite and >= 0, its inertia tensor (its rotation ``<origin rpy>``
applied) positive semidefinite: a point mass (zero tensor, say a sensor frame) is a
body, its I_yy about the segment COM coming from the parallel-axis term alone. Every
refusal is one line, a :class:`~hybridwalk.errors.ModelError` naming the file and the element.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hybridwalk.errors import ModelError
from hybridwalk.model.loading import read_bytes

__all__ = ["Inertial", "Joint", "Tree", "parse_urdf", "read_urdf", "rpy_matrix", "MAX_URDF_BYTES",
           "MAX_URDF_LINKS", "JOINT_TYPES"]

MAX_URDF_BYTES = 8 * 1024 * 1024
MAX_URDF_LINKS = 1000
#: The joint types read; any other is refused.
JOINT_TYPES = ("fixed", "revolute", "continuous")


@dataclass(frozen=True)
class Inertial:
    """A link's mass, COM (link frame) and inertia tensor about the COM (link frame axes)."""

    mass: float
    com: np.ndarray
    inertia: np.ndarray


@dataclass(frozen=True)
class Joint:
    """One URDF joint: origin (R, p) of the child frame in the parent frame, unit axis (child
    frame), limits (lower, upper) in rad or None (continuous or fixed)."""

    name: str
    type: str
    parent: str
    child: str
    rotation: np.ndarray
    translation: np.ndarray
    axis: np.ndarray
    limits: tuple[float, float] | None


@dataclass(frozen=True)
class Tree:
    """The robot: its name, links (name -> Inertial), joints (by child link) and the root link."""

    name: str
    links: dict[str, Inertial]
    joints: dict[str, Joint]
    root: str
    label: str

    def joint(self, name: str) -> Joint:
        for j in self.joints.values():
            if j.name == name:
                return j
        raise ModelError(f"{self.label}: no joint {name!r}")

    def children(self, link: str) -> list[Joint]:
        return [j for j in self.joints.values() if j.parent == link]

    def path(self, link: str) -> list[Joint]:
        """The joints from the root down to ``link``."""
        out = []
        while link in self.joints:
            out.append(self.joints[link])
            link = self.joints[link].parent
        return out[::-1]

    def subtree(self, link: str) -> list[str]:
        """``link`` and every link below it."""
        out, stack = [], [link]
        while stack:
            name = stack.pop()
            out.append(name)
            stack.extend(j.child for j in self.children(name))
        return out

    def poses(self, posture: dict[str, float]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """(R, p) of every link frame in the root frame, joints at ``posture`` (rad, default 0)."""
        out = {self.root: (np.eye(3), np.zeros(3))}
        stack = [self.root]
        while stack:
            name = stack.pop()
            R0, p0 = out[name]
            for j in self.children(name):
                Rj = j.rotation
                if j.type != "fixed":
                    Rj = Rj @ axis_angle(j.axis, posture.get(j.name, 0.0))
                out[j.child] = (R0 @ Rj, p0 + R0 @ j.translation)
                stack.append(j.child)
        return out


def rpy_matrix(rpy: np.ndarray) -> np.ndarray:
    """URDF's fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues' rotation by ``angle`` about the unit ``axis``."""
    K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)


def read_urdf(path: str | Path) -> Tree:
    """Read and parse a URDF file (at most MAX_URDF_BYTES + 1 bytes are read)."""
    path = Path(path)
    data = read_bytes(path, ModelError, what="URDF file", limit=MAX_URDF_BYTES)
    return parse_urdf(data, path.name)


def _floats(label: str, where: str, text: str | None, n: int, default: str | None = None) -> np.ndarray:
    if text is None:
        if default is None:
            raise ModelError(f"{label}: {where} is missing")
        text = default
    parts = text.split()
    try:
        values = np.array([float(x) for x in parts])
    except ValueError:
        raise ModelError(f"{label}: {where} must be {n} numbers, got {text[:60]!r}") from None
    if len(values) != n:
        raise ModelError(f"{label}: {where} must be {n} numbers, got {len(values)}")
    if not np.all(np.isfinite(values)):
        raise ModelError(f"{label}: {where} must be finite, got {text[:60]!r}")
    return values


def _origin(label: str, where: str, element) -> tuple[np.ndarray, np.ndarray]:
    o = element.find("origin") if element is not None else None
    if o is None:
        return np.eye(3), np.zeros(3)
    xyz = _floats(label, f"{where} origin xyz", o.get("xyz"), 3, "0 0 0")
    rpy = _floats(label, f"{where} origin rpy", o.get("rpy"), 3, "0 0 0")
    return rpy_matrix(rpy), xyz


def _inertial(label: str, link: str, element) -> Inertial:
    e = element.find("inertial")
    if e is None:
        return Inertial(0.0, np.zeros(3), np.zeros((3, 3)))
    where = f"link {link!r} inertial"
    R, com = _origin(label, where, e)
    m = e.find("mass")
    mass = float(_floats(label, f"{where} mass value", None if m is None else m.get("value"), 1)[0])
    if mass < 0:
        raise ModelError(f"{label}: {where} mass must be >= 0, got {mass!r}")
    i = e.find("inertia")
    if i is None:
        raise ModelError(f"{label}: {where} inertia is missing")
    v = {k: float(_floats(label, f"{where} inertia {k}", i.get(k), 1)[0])
         for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
    I_local = np.array([[v["ixx"], v["ixy"], v["ixz"]], [v["ixy"], v["iyy"], v["iyz"]], [v["ixz"], v["iyz"], v["izz"]]])
    inertia = R @ I_local @ R.T
    low = float(np.linalg.eigvalsh(I_local).min())
    scale = max(1.0, float(np.abs(I_local).max()))
    # Positive semidefinite: a point mass (I = 0, say a sensor frame) is a valid body.
    if not low >= -1e-12 * scale:
        raise ModelError(f"{label}: {where} inertia must be positive semidefinite (mass {mass:g} kg), "
                         f"its least eigenvalue is {low!r}")
    return Inertial(mass, com, inertia)


def _joint(label: str, e) -> Joint:
    name = e.get("name")
    if not name:
        raise ModelError(f"{label}: a joint has no name attribute")
    kind = e.get("type")
    where = f"joint {name!r}"
    if kind not in JOINT_TYPES:
        raise ModelError(f"{label}: {where} has type {kind!r}; only {', '.join(JOINT_TYPES)} joints are read")
    ends = []
    for tag in ("parent", "child"):
        t = e.find(tag)
        if t is None or not t.get("link"):
            raise ModelError(f"{label}: {where} {tag} link is missing")
        ends.append(t.get("link"))
    R, p = _origin(label, where, e)
    axis = np.zeros(3)
    limits = None
    if kind != "fixed":
        a = e.find("axis")
        axis = _floats(label, f"{where} axis xyz", None if a is None else a.get("xyz"), 3, "1 0 0")
        norm = float(np.linalg.norm(axis))
        if not norm > 1e-12:
            raise ModelError(f"{label}: {where} axis must not be zero")
        axis = axis / norm
    if kind == "revolute":
        lim = e.find("limit")
        if lim is None:
            raise ModelError(f"{label}: {where} (revolute) limit is missing")
        lo = float(_floats(label, f"{where} limit lower", lim.get("lower"), 1, "0")[0])
        hi = float(_floats(label, f"{where} limit upper", lim.get("upper"), 1, "0")[0])
        if not lo <= hi:
            raise ModelError(f"{label}: {where} limit lower {lo!r} exceeds upper {hi!r}")
        limits = (lo, hi)
    return Joint(name, kind, ends[0], ends[1], R, p, axis, limits)


def parse_urdf(data: bytes, label: str) -> Tree:
    """Parse URDF bytes into a checked :class:`Tree` (module docstring: limits and refusals)."""
    from defusedxml import DefusedXmlException
    from defusedxml.ElementTree import ParseError, fromstring

    if len(data) > MAX_URDF_BYTES:
        raise ModelError(f"{label}: larger than the {MAX_URDF_BYTES} byte limit for URDF files "
                         f"(MAX_URDF_BYTES), refused before parsing")
    try:
        root = fromstring(data, forbid_dtd=True, forbid_entities=True, forbid_external=True)
    except DefusedXmlException as exc:
        raise ModelError(f"{label}: refused XML ({type(exc).__name__}: DTDs, entities and external "
                         f"references are not allowed)") from None
    except ParseError as exc:
        raise ModelError(f"{label}: not well-formed XML ({' '.join(str(exc).split())})") from None
    except Exception as exc:  # noqa: BLE001 - any parser failure is the file's fault
        raise ModelError(f"{label}: not a readable XML file ({type(exc).__name__})") from None
    if root.tag != "robot":
        raise ModelError(f"{label}: the root element must be <robot>, got <{str(root.tag)[:40]}>")
    link_elements = root.findall("link")
    joint_elements = root.findall("joint")
    if len(link_elements) > MAX_URDF_LINKS or len(joint_elements) > MAX_URDF_LINKS:
        raise ModelError(f"{label}: {len(link_elements)} links and {len(joint_elements)} joints, more than "
                         f"the limit of {MAX_URDF_LINKS} (MAX_URDF_LINKS)")
    links: dict[str, Inertial] = {}
    for e in link_elements:
        name = e.get("name")
        if not name:
            raise ModelError(f"{label}: a link has no name attribute")
        if name in links:
            raise ModelError(f"{label}: link {name!r} is defined twice")
        links[name] = _inertial(label, name, e)
    if not links:
        raise ModelError(f"{label}: the robot has no link")
    joints: dict[str, Joint] = {}
    names = set()
    for e in joint_elements:
        j = _joint(label, e)
        if j.name in names:
            raise ModelError(f"{label}: joint {j.name!r} is defined twice")
        names.add(j.name)
        for end in (j.parent, j.child):
            if end not in links:
                raise ModelError(f"{label}: joint {j.name!r} names an unknown link {end!r}")
        if j.child in joints:
            raise ModelError(f"{label}: link {j.child!r} is the child of two joints "
                             f"({joints[j.child].name!r}, {j.name!r})")
        joints[j.child] = j
    roots = [name for name in links if name not in joints]
    if len(roots) != 1:
        raise ModelError(f"{label}: the links must form one tree; found {len(roots)} roots"
                         f"{' (a cycle)' if not roots else ': ' + ', '.join(roots[:4])}")
    for start in links:  # one root, single parents: a link that never reaches the root is on a cycle
        seen, link = set(), start
        while link in joints:
            if link in seen:
                raise ModelError(f"{label}: the joints form a cycle through link {link!r}")
            seen.add(link)
            link = joints[link].parent
    return Tree(root.get("name") or "robot", links, joints, roots[0], label)
