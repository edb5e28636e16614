"""Importing a 3D biped URDF as a sagittal walking model (stage 1, ``hybridwalk import-urdf``;
issue 15 item 1; the model format of :mod:`hybridwalk.model.chain`).

Steps (the tree is read by :mod:`hybridwalk.model.urdf_tree`; the drives by
:mod:`hybridwalk.model.drive_table`):

1. **Pitch joints.** Each leg's hip, knee and ankle pitch joints (roles :data:`ROLES`): by default
   the last three joints turning about +-y on the root-to-leaf path of the lowest leaf link (the
   other leg: the lowest leaf whose path ends in three other pitch joints); the leg whose ankle
   has the larger y is the left one (URDF frames: x forward, y left, z up). ``joints`` names any
   of them instead. At the import posture every chosen axis must be parallel to the root's y.
2. **Locking.** Every other joint is held at ``posture`` (rad, default 0; the pitch joints are 0
   there: q = 0 of every chain is the import posture). The root frame at that posture is the
   world: z up, gravity -z.
3. **Lumping.** Each link belongs to the segment of its nearest pitch-joint ancestor (the trunk:
   no such ancestor; fixed children merge into their parent's segment). A segment's mass is the
   sum, its COM the mass-weighted mean projected on the sagittal x-z plane, and its I_yy about
   that COM is sum_b (I_b,yy + m_b |c_b - c|^2_xz), I_b,yy the world-y entry of body b's tensor
   (parallel-axis theorem). With every joint axis along y this is exact: the 3D dynamics of the
   six pitch joints are the planar chain's (y offsets and products of inertia do not enter).
   ``drop`` removes links with their subtrees; ``total_mass`` scales the trunk's mass and I_yy
   (COM kept) so the lumped robot weighs that much (an ESTIMATE, say COMAN's trunk option B).
4. **Chains.** RSS from the right ankle up: support shank, support thigh, trunk, swing thigh,
   swing shank, swing foot (the right foot is fixed and leaves the dynamics). A link's length and
   ``axis`` come from its proximal and distal joint points (a zero-length link: axis 0 upward on
   the support side, pi hanging on the swing side); ``com_along``/``com_across`` are its COM in the
   frame (e_a, e_c) = ((sin a, cos a), (cos a, -sin a)) of the derivation. The support side enters
   with a minus sign (a chain joint turns the distal link about the proximal one), times the URDF
   axis sign: q_phys = sign q_chain. LSS is ``mirror_of = "rss"`` when the left-support chain equals
   RSS to MIRROR_TOLERANCE (geometry, inertia, limits, N and drive constants), else its own chain. DS (both legs together, q_l = q_r): shanks, thighs,
   trunk, each leg pair lumped into one link (masses summed, COM the weighted mean, I_yy about it),
   N0 = N_l + N_r, two drives per joint; the legs' joint points must agree in x-z.

Every written value carries its provenance (URDF link and joint names) as a TOML comment.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field

import numpy as np

from hybridwalk.errors import ModelError, OptionError
from hybridwalk.model.chain import Model, model_from_dict
from hybridwalk.model.drive_table import ROLES, DriveTable
from hybridwalk.model.loading import parse_toml
from hybridwalk.model.urdf_tree import Tree

__all__ = ["ImportOptions", "Segment", "Imported", "import_urdf", "lump", "parse_assignments", "MIRROR_TOLERANCE", "AXIS_TOLERANCE"]

#: Largest difference (m, kg, kg m^2, rad) between a left-support chain value and RSS's that still
#: writes LSS as a mirror (COMAN's URDF legs differ by 4e-9 in their last digits).
MIRROR_TOLERANCE = 1e-6
#: Largest deviation of a chosen pitch axis (unit vector, root frame) from +-y.
AXIS_TOLERANCE = 1e-9
#: Points closer than this in x-z are one point (m).
POINT_TOLERANCE = 1e-9


@dataclass(frozen=True)
class ImportOptions:
    """joints: role -> URDF joint (over the drive table's ``urdf_joint``; the rest found by axis); posture: locked joint -> angle (rad);
    drop: links removed with their subtrees; total_mass: scale the trunk to this robot mass (kg);
    name: the model's name (default: the URDF robot name); gravity (m/s^2); mirror_tolerance: LSS
    is written as RSS's mirror when their chain values differ by at most this (0: only if equal)."""

    joints: dict[str, str] = field(default_factory=dict)
    posture: dict[str, float] = field(default_factory=dict)
    drop: tuple[str, ...] = ()
    total_mass: float | None = None
    name: str | None = None
    gravity: float = 9.81
    mirror_tolerance: float = MIRROR_TOLERANCE


@dataclass(frozen=True)
class Segment:
    """A lumped rigid segment: mass (kg), COM (x, z) in the world (m), I_yy about it (kg m^2) and
    the URDF links with mass that make it."""

    mass: float
    com: np.ndarray
    inertia: float
    bodies: tuple[str, ...]


@dataclass(frozen=True)
class Imported:
    """The import: the model file text, the validated model, the URDF joint of each role, each
    role's axis sign (+1: the URDF axis is +y, -1: -y), the lumped segments (by role of their
    proximal pitch joint, and ``trunk``) and notes (a trunk rescaling)."""

    text: str
    model: Model
    joints: dict[str, str]
    axis_signs: dict[str, int]
    segments: dict[str, Segment]
    notes: tuple[str, ...]


def parse_assignments(text: str | None, option: str, value: type = str) -> dict:
    """``a=x,b=y`` -> {a: value(x), b: value(y)} (the CLI's --joints, --posture); one line naming
    the option on a bad entry."""
    out = {}
    for item in filter(None, (part.strip() for part in (text or "").split(","))):
        key, eq, v = item.partition("=")
        try:
            if not (key.strip() and eq):
                raise ValueError
            out[key.strip()] = value(v.strip())
        except ValueError:
            raise OptionError(f"{option}: expected NAME=VALUE[,NAME=VALUE...], got {item!r}") from None
    return out


def lump(tree: Tree, poses: dict, bodies: list[str]) -> Segment:
    """Mass, x-z COM and I_yy about it of ``bodies`` (module docstring, step 3)."""
    masses, coms, iyy, names = [], [], [], []
    for b in bodies:
        inertial = tree.links[b]
        if inertial.mass == 0:
            continue
        R, p = poses[b]
        c = p + R @ inertial.com
        masses.append(inertial.mass)
        coms.append(c[[0, 2]])
        iyy.append(float((R @ inertial.inertia @ R.T)[1, 1]))
        names.append(b)
    if not masses:
        return Segment(0.0, np.zeros(2), 0.0, ())
    m = np.asarray(masses)
    C = np.asarray(coms)
    com = (m[:, None] * C).sum(0) / m.sum()
    inertia = float(sum(iyy) + (m * ((C - com) ** 2).sum(1)).sum())
    return Segment(float(m.sum()), com, inertia, tuple(names))


def _combine(parts: list[tuple[Segment, np.ndarray]]) -> Segment:
    """Segments each shifted by -origin (x-z), lumped into one (the DS leg pairs)."""
    m = np.array([s.mass for s, _ in parts])
    C = np.array([s.com - o for s, o in parts])
    com = (m[:, None] * C).sum(0) / m.sum()
    inertia = float(sum(s.inertia for s, _ in parts) + (m * ((C - com) ** 2).sum(1)).sum())
    return Segment(float(m.sum()), com, inertia, tuple(b for s, _ in parts for b in s.bodies))


def _pitch_sign(tree: Tree, poses: dict, joint) -> int:
    """+1 / -1: the joint's axis in the root frame is +y / -y; 0 if it is neither."""
    a = poses[joint.child][0] @ joint.axis
    for s in (1, -1):
        if np.abs(a - s * np.array([0.0, 1.0, 0.0])).max() <= AXIS_TOLERANCE:
            return s
    return 0


def _find_legs(tree: Tree, poses: dict, named: dict[str, str]) -> dict[str, str]:
    label = tree.label
    leaves = sorted((poses[name][1][2], name) for name in tree.links if not tree.children(name))
    legs: list[tuple[str, str, str]] = []
    for _, leaf in leaves:
        pitch = [j.name for j in tree.path(leaf) if j.type != "fixed" and _pitch_sign(tree, poses, j)]
        if len(pitch) >= 3 and all(set(pitch[-3:]).isdisjoint(leg) for leg in legs):
            legs.append(tuple(pitch[-3:]))
        if len(legs) == 2:
            break
    if len(legs) < 2:
        raise ModelError(f"{label}: found {len(legs)} leg(s) with three pitch joints (axis +-y) each; "
                         f"name the joints (l_hip=..., r_hip=..., ...)")
    y = [poses[tree.joint(leg[2]).child][1][1] for leg in legs]
    left, right = (legs[0], legs[1]) if y[0] > y[1] else (legs[1], legs[0])
    found = {f"{side}_{part}": name for side, leg in (("l", left), ("r", right))
             for part, name in zip(("hip", "knee", "ankle"), leg)}
    return {**found, **named}


def _check_legs(tree: Tree, poses: dict, joints: dict[str, str]) -> dict[str, int]:
    label = tree.label
    if len(set(joints.values())) != len(ROLES):
        raise ModelError(f"{label}: the six leg pitch joints must be distinct, got {joints}")
    signs = {}
    for role in ROLES:
        j = tree.joint(joints[role])
        if j.type == "fixed":
            raise ModelError(f"{label}: joint {j.name!r} ({role}) is fixed")
        signs[role] = _pitch_sign(tree, poses, j)
        if not signs[role]:
            raise ModelError(f"{label}: joint {j.name!r} ({role}) does not turn about +-y at the import posture "
                             f"(axis {np.round(poses[j.child][0] @ j.axis, 6).tolist()})")
    for side in "lr":
        order = [tree.joint(joints[f"{side}_{p}"]) for p in ("hip", "knee", "ankle")]
        for upper, lower in zip(order, order[1:]):
            if upper not in tree.path(lower.child):
                raise ModelError(f"{label}: {upper.name!r} is not above {lower.name!r} in the tree ({side} leg)")
    return signs


def _chain_link(seg: Segment, p0: np.ndarray, p1: np.ndarray | None, upward: bool) -> dict[str, float]:
    d = np.zeros(2) if p1 is None else p1 - p0
    length = float(np.hypot(*d))
    if length > POINT_TOLERANCE:
        axis = math.atan2(d[0], d[1])
        axis = math.pi if abs(axis + math.pi) < 1e-12 else axis
    else:
        length, axis = 0.0, (0.0 if upward else math.pi)
    r = seg.com - p0
    e_a, e_c = np.array([math.sin(axis), math.cos(axis)]), np.array([math.cos(axis), -math.sin(axis)])
    return {"length": length, "axis": axis, "mass": seg.mass, "com_along": float(r @ e_a),
            "com_across": float(r @ e_c), "inertia": seg.inertia}


#: What must not reach a written line: URDF names and drive-table text are free text, and a line
#: break in one would start a new TOML line (control characters, NEL, the Unicode line separators).
_BREAKS = re.compile("[\x00-\x08\x0a-\x1f\x7f-\x9f\u2028\u2029]")


def _one_line(line: str) -> str:
    """``line`` with every control character replaced by a space (keeps a comment a comment)."""
    return _BREAKS.sub(" ", line)


def _f(x: float) -> str:
    return repr(float(0.0 if x == 0 else x))


def _bodies(seg: Segment) -> str:
    return " + ".join(seg.bodies) if seg.bodies else "(no mass)"


def _limits(tree: Tree, drives: DriveTable, joints: dict[str, str], role: str, sign: int) -> tuple[list[float], str]:
    jd = drives.joints[role]
    j = tree.joint(joints[role])
    if jd.limits is not None:
        lo, hi, why = *jd.limits, f"drive table{': ' + jd.limits_basis if jd.limits_basis else ''}"
    elif j.limits is not None:
        lo, hi, why = *j.limits, f"URDF {j.name} limit"
    else:
        lo, hi, why = -math.pi, math.pi, f"URDF {j.name} is continuous: [-pi, pi]"
    pair = sorted((sign * lo, sign * hi))
    return pair, f"rad, {why} [{lo:g}, {hi:g}]{', negated' if sign < 0 else ''}"


def _link_lines(name: str, joint: str, values: dict, seg_note: str, limits: tuple[list[float], str],
                N: float, N_note: str, physical: list[tuple[str, int]], geometry: str) -> list[str]:
    lo, hi = limits[0]
    phys = ", ".join(f'{{ joint = "{j}", sign = {s} }}' for j, s in physical)
    return [f"# geometry: {geometry}; mass, COM, I_yy: {seg_note}",
            f'name = "{name}"', f'joint = "{joint}"',
            f"length = {_f(values['length'])}   # m",
            f"axis = {_f(values['axis'])}   # rad from the upward vertical",
            f"mass = {_f(values['mass'])}   # kg",
            f"com_along = {_f(values['com_along'])}   # m along the link from its proximal joint",
            f"com_across = {_f(values['com_across'])}   # m across (e_c)",
            f"inertia = {_f(values['inertia'])}   # kg m^2, I_yy about the COM (parallel-axis theorem)",
            f"limits = [{_f(lo)}, {_f(hi)}]   # {limits[1]}",
            f"N = {_f(N)}   # N m s/rad, {N_note}",
            f"physical = [{phys}]"]


def _drive_lines(role: str, joint: str, sign: int, drives: DriveTable) -> list[str]:
    jd = drives.joints[role]
    units = {"P": "N m/rad", "J": "kg m^2", "D": "N m s/rad", "V": "N m/V"}
    lines = [f'name = "{role}_motor"', f'joint = "{joint}"']
    lines += [f"{k} = {_f(jd.values[k])}   # {units[k]}, drive table{': ' + jd.basis[k] if jd.basis[k] else ''}"
              for k in units]
    return lines + [f'physical = {{ joint = "{role}", sign = {sign} }}']


_RSS = (  # name, joint, segment, proximal role, distal role (None: end), upward, physical role
    ("support_shank", "support_ankle", "r_knee", "r_ankle", "r_knee", True, "r_ankle"),
    ("support_thigh", "support_knee", "r_hip", "r_knee", "r_hip", True, "r_knee"),
    ("trunk", "support_hip", "trunk", "r_hip", "l_hip", True, "r_hip"),
    ("swing_thigh", "swing_hip", "l_hip", "l_hip", "l_knee", False, "l_hip"),
    ("swing_shank", "swing_knee", "l_knee", "l_knee", "l_ankle", False, "l_knee"),
    ("swing_foot", "swing_ankle", "l_ankle", "l_ankle", None, False, "l_ankle"),
)
_DS = (("shanks", "ankle", "knee", "ankle", "knee"), ("thighs", "knee", "hip", "knee", "hip"))


def _other(role: str | None) -> str | None:
    return None if role is None or role == "trunk" else {"l": "r", "r": "l"}[role[0]] + role[1:]


def import_urdf(tree: Tree, drives: DriveTable, options: ImportOptions = ImportOptions()) -> Imported:
    """The walking model of ``tree`` (module docstring), validated by :func:`model_from_dict`."""
    label = tree.label
    for link in options.drop:
        if link not in tree.links:
            raise ModelError(f"{label}: --drop names an unknown link {link!r}")
    for name, angle in options.posture.items():
        tree.joint(name)
        if not (math.isfinite(angle) and abs(angle) <= 2 * math.pi):
            raise ModelError(f"{label}: posture {name} must be a finite angle within 2 pi rad, got {angle!r}")
    if options.total_mass is not None and not (math.isfinite(options.total_mass) and options.total_mass > 0):
        raise ModelError(f"{label}: --total-mass must be a finite mass > 0 kg, got {options.total_mass!r}")
    unknown = sorted(set(options.joints) - set(ROLES))
    if unknown:
        raise ModelError(f"{label}: unknown joint role {unknown[0]!r} (roles: {', '.join(ROLES)})")
    poses = tree.poses(options.posture)
    named = {r: jd.urdf_joint for r, jd in drives.joints.items() if jd.urdf_joint} | dict(options.joints)
    joints = _find_legs(tree, poses, named)
    signs = _check_legs(tree, poses, joints)
    for role in ROLES:
        if options.posture.get(joints[role], 0.0) != 0.0:
            raise ModelError(f"{label}: the pitch joint {joints[role]!r} ({role}) must be at 0 in the posture")
    dropped = {b for link in options.drop for b in tree.subtree(link)}
    for role in ROLES:
        if tree.joint(joints[role]).child in dropped:
            raise ModelError(f"{label}: --drop removes the pitch joint {joints[role]!r} ({role})")
    owner = {tree.joint(joints[r]).child: r for r in ROLES}
    groups: dict[str, list[str]] = {r: [] for r in (*ROLES, "trunk")}
    for link in tree.links:
        if link in dropped:
            continue
        key = next((owner[j.child] for j in reversed(tree.path(link)) if j.child in owner), "trunk")
        groups[key].append(link)
    segments = {k: lump(tree, poses, v) for k, v in groups.items()}
    notes = []
    legs = sum(segments[r].mass for r in ROLES)
    trunk_note = f"URDF {_bodies(segments['trunk'])}"
    if options.total_mass is not None:
        t = segments["trunk"]
        scale = (options.total_mass - legs) / t.mass if t.mass > 0 else -1.0
        if not scale > 0:
            raise ModelError(f"{label}: --total-mass {options.total_mass:g} kg leaves no trunk mass (legs {legs:g} kg)")
        segments["trunk"] = Segment(t.mass * scale, t.com, t.inertia * scale, t.bodies)
        trunk_note = (f"ESTIMATE: URDF {_bodies(t)} ({t.mass:.6g} kg, I_yy {t.inertia:.6g}) scaled by {scale:.6g} "
                      f"to a total of {options.total_mass:g} kg (COM kept)")
        notes.append(f"trunk scaled by {scale:.6g}: {t.mass:.6g} -> {t.mass * scale:.6g} kg")
    point = {r: poses[tree.joint(joints[r]).child][1][[0, 2]] for r in ROLES}

    def note(seg_key: str) -> str:
        return trunk_note if seg_key == "trunk" else f"URDF {_bodies(segments[seg_key])}"

    def chain(mirror: bool) -> tuple[list[dict], list[list[str]]]:
        values, lines = [], []
        for name, joint, seg, p0, p1, up, phys in _RSS:
            if mirror:
                seg, p0, p1, phys = _other(seg) or seg, _other(p0), _other(p1), _other(phys)
            v = _chain_link(segments[seg], point[p0], None if p1 is None else point[p1], up)
            s = -signs[phys] if up else signs[phys]
            geometry = (f"URDF {joints[p0]} -> {joints[p1]} in x-z" if p1 is not None
                        else f"URDF {joints[p0]}: end of the chain")
            jd = drives.joints[phys]
            limits = _limits(tree, drives, joints, phys, s)
            lines.append(_link_lines(name, joint, v, note(seg), limits,
                                     jd.values["N"], f"drive table{': ' + jd.basis['N'] if jd.basis['N'] else ''}",
                                     [(phys, s)], geometry)
                         + ["<drive>"] + _drive_lines(phys, joint, s, drives))
            values.append({**v, "lower": limits[0][0], "upper": limits[0][1], **jd.values})  # all a mirror must keep
        return values, lines

    rss_values, rss_lines = chain(False)
    lss_values, lss_lines = chain(True)
    gap = max(abs(a[k] - b[k]) for a, b in zip(rss_values, lss_values) for k in a)
    out = [f"# Imported by hybridwalk import-urdf from {label} (robot {tree.name!r}): the sagittal chains",
           "# of the leg pitch joints, every other joint locked at the import posture; values lumped from",
           "# the URDF links named in each comment (hybridwalk.model.urdf_import). Drives from the drive",
           f"# table {drives.source.rsplit('/', 1)[-1]}. Pitch joints: "
           + ", ".join(f"{r} = {joints[r]}" for r in ROLES) + ".",
           *(f"# locked: {k} = {v!r} rad" for k, v in sorted(options.posture.items())),
           *(f"# dropped (with its subtree): {d}" for d in options.drop),
           *(f"# {n}" for n in notes),
           "", 'format = "hybridwalk-model"', "format_version = 1"]
    name = options.name or re.sub(r"[^A-Za-z0-9_]", "_", tree.name)[:64]
    if not re.match(r"[A-Za-z_]", name):
        name = f"robot_{name}"[:64]
    total = sum(s.mass for s in segments.values())
    out += [f'name = "{name}"',
            "description = " + json.dumps(f"{name} imported from {label}: 6-DOF single support (RSS, LSS) and "
                                          f"3-DOF double support, {total:.6g} kg.", ensure_ascii=False), f"gravity = {_f(options.gravity)}",
            f"physical_joints = [{', '.join(repr(r).replace(chr(39), chr(34)) for r in ROLES)}]"]

    def mode_block(mode: str, lines: list[list[str]], description: str) -> list[str]:
        block = ["", f"[modes.{mode}]", f'description = "{description}"']
        for link in lines:
            cut = link.index("<drive>")
            block += ["", f"[[modes.{mode}.links]]", *link[:cut]]
        for link in lines:
            cut = link.index("<drive>")
            block += ["", f"[[modes.{mode}.drives]]", *link[cut + 1:]]
        return block

    out += mode_block("rss", rss_lines, "Right foot on the ground; q from the support ankle up.")
    if gap <= options.mirror_tolerance:
        pairs = [(_other(p), -signs[_other(p)] if up else signs[_other(p)]) for *_, up, p in _RSS]
        m = ", ".join(f'[{{ joint = "{j}", sign = {s} }}]' for j, s in pairs)
        d = ", ".join(f'{{ joint = "{j}", sign = {s} }}' for j, s in pairs)
        out += ["", "[modes.lss]", f'description = "Left foot on the ground; the mirror of RSS (chain values agree '
                f'to {gap:.2g})."', 'mirror_of = "rss"', f"link_physical = [{m}]", f"drive_physical = [{d}]"]
    else:
        out += mode_block("lss", lss_lines, "Left foot on the ground; q from the support ankle up.")
    out += _ds_block(tree, drives, joints, signs, segments, point, note)
    text = "\n".join(_one_line(line) for line in out) + "\n"
    model = model_from_dict(parse_toml(text.encode(), label, ModelError), label=f"import of {label}")
    return Imported(text, model, joints, signs, segments, tuple(notes))


def _ds_block(tree: Tree, drives: DriveTable, joints: dict, signs: dict, segments: dict, point: dict, note) -> list[str]:
    label = tree.label
    for part in ("ankle", "knee", "hip"):
        if np.abs(point[f"l_{part}"] - point[f"r_{part}"]).max() > POINT_TOLERANCE:
            raise ModelError(f"{label}: the {part} pitch joints {joints['l_' + part]!r}, {joints['r_' + part]!r} "
                             f"differ in x-z at the import posture; the double-support chain needs them aligned")
    block = ["", "[modes.ds]", 'description = "Both feet on the ground, both legs together (q_l = q_r); '
             'each leg pair lumped into one link; two drives per joint."']
    drive_lines = []
    links = [(n, j, [f"l_{s}", f"r_{s}"], p, d) for n, j, s, p, d in _DS] + [("trunk", "hip", ["trunk"], "hip", None)]
    for name, joint, segs, p0, p1 in links:
        parts = [(segments[s], point[f"{side}_{p0}"]) for s, side in zip(segs, "lr")]
        seg = _combine(parts)
        v = _chain_link(seg, np.zeros(2), None if p1 is None else point[f"r_{p1}"] - point[f"r_{p0}"], True)
        roles = [f"l_{p0}", f"r_{p0}"]
        s = {r: -signs[r] for r in roles}
        limits = [_limits(tree, drives, joints, r, s[r]) for r in roles]
        lo, hi = max(a[0][0] for a in limits), min(a[0][1] for a in limits)
        seg_note = note("trunk") if name == "trunk" else f"URDF {' + '.join(seg.bodies)}, both legs lumped"
        N = sum(drives.joints[r].values["N"] for r in roles)
        geometry = (f"URDF {joints['r_' + p0]} -> {joints['r_' + p1]} in x-z" if p1 is not None
                    else f"URDF {joints['r_' + p0]} / {joints['l_' + p0]} to the trunk COM")
        block += ["", "[[modes.ds.links]]", *_link_lines(
            name, joint, v, seg_note, ([lo, hi], "rad, both legs intersected: " + "; ".join(a[1][5:] for a in limits)),
            N, "N0 = N_l + N_r (two link dampers in parallel), drive table",
            [(r, s[r]) for r in roles], geometry)]
        for r in roles:
            drive_lines += ["", "[[modes.ds.drives]]", *_drive_lines(r, joint, s[r], drives)]
    return block + drive_lines
