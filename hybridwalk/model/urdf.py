"""Export one mode's chain as a fixed-base planar URDF, so any rigid-body library can recompute
tau_g(q) and M(q) from it (docs/design.md §8, ``hybridwalk export-urdf``).

Every link frame is aligned with the world at q = 0 (x forward, y left, z up), as in IIT's COMAN
URDF; joint i turns about +y, and its origin in the parent frame is the previous link's tip
``length * e_a(axis)``. The joints appear in the mode's q order. Only I_yy matters for a planar
chain; I_xx and I_zz are set equal to it so the inertia tensor is physical.

Nothing is pasted into the XML unescaped: attribute values go through ``quoteattr``, the one
comment through :func:`xml_comment` (which keeps ``--`` and characters XML forbids out of it),
and numbers through ``repr(float)``. Loaded models hold only identifier names
(:mod:`hybridwalk.model.names`), so neither path is ever needed to defuse a loaded name; the
escaping guards a :class:`Model` built by hand. Link names must be unique in the exported
chain and differ from the fixed base link ``base``; joint names must be unique.
"""

from __future__ import annotations

import math
import re
from xml.sax.saxutils import quoteattr

from hybridwalk.errors import ModelError
from hybridwalk.model.chain import Model
from hybridwalk.model.names import shown

__all__ = ["mode_urdf", "xml_comment", "BASE_LINK"]

#: The URDF link of the fixed base (the support foot); no link of the chain may take its name.
BASE_LINK = "base"
#: Characters XML 1.0 does not allow in a document (its Char production), and line breaks.
_NOT_IN_COMMENT = re.compile("[^\t\x20-\ud7ff\ue000-\ufffd\U00010000-\U0010ffff]|[\n\r]")


def _f(x: float) -> str:
    return repr(float(x))


def xml_comment(text: str) -> str:
    """``<!-- text -->`` that stays one comment whatever ``text`` holds: characters XML forbids and
    line breaks become spaces, and ``-`` runs are split so that ``--`` (which XML forbids inside a
    comment, and which ``-->`` would need) cannot occur.

    >>> xml_comment("a --> <b/> -")
    '<!-- a - -> <b/> -  -->'
    """
    text = _NOT_IN_COMMENT.sub(" ", text)
    while "--" in text:
        text = text.replace("--", "- -")
    return f"<!-- {text}{' ' if text.endswith('-') else ''} -->"


def _check_unique(model: Model, mode: str) -> None:
    m = model.mode(mode)
    seen = {BASE_LINK}
    for link in m.links:
        if link.name in seen:
            raise ModelError(f"{model.name} mode {mode}: link name {shown(link.name)} is used twice in the URDF "
                             f"(links must be unique and not {BASE_LINK!r}, the fixed base)")
        seen.add(link.name)
    if len(set(m.joint_names)) != len(m.joint_names):
        raise ModelError(f"{model.name} mode {mode}: a joint name is used twice in the URDF")


def mode_urdf(model: Model, mode: str) -> str:
    """The URDF text of a mode's chain (a mirror mode has its source's links, in its own q order)."""
    m = model.mode(mode)
    _check_unique(model, mode)
    lines = ['<?xml version="1.0"?>',
             xml_comment(f"hybridwalk export-urdf: model {model.name} (digest {model.digest[:16]}), mode {m.name}; "
                         f"fixed base = the support foot; gravity {_f(model.gravity)} m/s^2 along -z"),
             f"<robot name={quoteattr(f'{model.name}_{m.name}')}>",
             f"  <link name={quoteattr(BASE_LINK)}/>"]
    parent, tip = BASE_LINK, (0.0, 0.0)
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
