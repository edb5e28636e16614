"""Export one mode's chain as a fixed-base planar URDF, so any rigid-body library can recompute
tau_g(q) and M(q) from it (docs/design.md §8, ``hybridwalk export-urdf``).

Every link frame is aligned with the world at q = 0 (x forward, y left, z up), as in IIT's COMAN
URDF; joint i turns about +y, and its origin in the parent frame is the previous link's tip
``length * e_a(axis)``. The joints appear in the mode's q order. Only I_yy matters for a planar
chain; I_xx and I_zz are set equal to it so the inertia tensor is physical.
"""

from __future__ import annotations

import math
from xml.sax.saxutils import quoteattr

from hybridwalk.model.chain import Model

__all__ = ["mode_urdf"]


def _f(x: float) -> str:
    return repr(float(x))


def mode_urdf(model: Model, mode: str) -> str:
    """The URDF text of a mode's chain (a mirror mode has its source's links, in its own q order)."""
    m = model.mode(mode)
    lines = ['<?xml version="1.0"?>',
             f"<!-- hybridwalk export-urdf: model {model.name} (digest {model.digest[:16]}), mode {mode}; "
             f"fixed base = the support foot; gravity {_f(model.gravity)} m/s^2 along -z -->",
             f"<robot name={quoteattr(f'{model.name}_{mode}')}>",
             '  <link name="base"/>']
    parent, tip = "base", (0.0, 0.0)
    for i, link in enumerate(m.links):
        s, c = math.sin(link.axis), math.cos(link.axis)
        com_x = link.com_along * s + link.com_across * c
        com_z = link.com_along * c - link.com_across * s
        lo, hi = link.limits
        lines += [
            f"  <joint name={quoteattr(link.joint)} type=\"revolute\">",
            f"    <parent link={quoteattr(parent)}/>",
            f"    <child link={quoteattr(link.name)}/>",
            f"    <origin xyz=\"{_f(tip[0])} 0 {_f(tip[1])}\" rpy=\"0 0 0\"/>",
            '    <axis xyz="0 1 0"/>',
            f"    <limit lower=\"{_f(lo)}\" upper=\"{_f(hi)}\" effort=\"1000\" velocity=\"100\"/>",
            "  </joint>",
            f"  <link name={quoteattr(link.name)}>",
            "    <inertial>",
            f"      <origin xyz=\"{_f(com_x)} 0 {_f(com_z)}\" rpy=\"0 0 0\"/>",
            f"      <mass value=\"{_f(link.mass)}\"/>",
            f"      <inertia ixx=\"{_f(link.inertia)}\" ixy=\"0\" ixz=\"0\" iyy=\"{_f(link.inertia)}\" "
            f"iyz=\"0\" izz=\"{_f(link.inertia)}\"/>",
            "    </inertial>",
            "  </link>",
        ]
        parent, tip = link.name, (link.length * s, link.length * c)
    lines.append("</robot>")
    return "\n".join(lines) + "\n"
