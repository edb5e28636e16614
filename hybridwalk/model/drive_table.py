"""Drive tables: the series-elastic drive constants a URDF does not carry (stage 1; read by
``hybridwalk import-urdf``, :mod:`hybridwalk.model.urdf_import`).

A drive table is TOML (format ``hybridwalk-drive-table``, ``format_version = 1``). ``[default]``
gives every physical sagittal joint its drive of eq. (2), J theta'' + D theta' + P (theta - q) = V u,
and its link damping N of eq. (1); ``[joints.<role>]`` (role one of :data:`ROLES`) overrides any of
them for one joint, may give ``limits`` = [lower, upper] (rad, in the URDF joint's own angle)
in place of the URDF's, and ``urdf_joint`` names the URDF joint of that role (the importer's
``--joints`` wins over it; unnamed roles are found by axis). Each value has a provenance string in ``[basis]`` (``[joints.<role>.basis]``
for an override), written next to the value in the imported model::

    format = "hybridwalk-drive-table"
    format_version = 1
    description = "COMAN's series-elastic drives"
    [default]
    P = 395.46      # N m/rad, spring stiffness
    J = 0.1387      # kg m^2, motor inertia at the link
    D = 25.52       # N m s/rad, motor damping
    V = 6.175       # N m/V, voltage-to-torque gain
    N = 0.198       # N m s/rad, link damping (N0 = 2 N in double support)
    [default.basis]
    P = "DATA S2 Actuator_KKs[*_SAG]"
    ...
    [joints.l_knee]
    urdf_joint = "LKneeSag"
    P = 300.0
    basis = { P = "ESTIMATE: ..." }

Values are checked against the model ranges (:data:`hybridwalk.model.limits.RANGES`); unknown
keys are refused; every refusal is one line naming the field.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from hybridwalk.errors import ModelError
from hybridwalk.model.limits import MAX_DESCRIPTION_CHARS, RANGES
from hybridwalk.model.loading import Fields, read_toml
from hybridwalk.model.names import shown

__all__ = ["DriveTable", "JointDrive", "load_drive_table", "ROLES", "CONSTANTS"]

FORMAT = "hybridwalk-drive-table"
FORMAT_VERSION = 1
#: The physical sagittal joints of a biped's legs, the model's ``physical_joints`` order.
ROLES = ("l_ankle", "l_knee", "l_hip", "r_ankle", "r_knee", "r_hip")
#: The constants of one drive and its link.
CONSTANTS = ("P", "J", "D", "V", "N")
MAX_BASIS_CHARS = 400


@dataclass(frozen=True)
class JointDrive:
    """The drive of one physical joint: constants (P, J, D, V, N), their provenance, and joint
    limits (URDF angle, rad) replacing the URDF's, or None."""

    values: dict[str, float]
    basis: dict[str, str]
    limits: tuple[float, float] | None
    limits_basis: str
    urdf_joint: str | None = None


@dataclass(frozen=True)
class DriveTable:
    """A drive per role of :data:`ROLES`, the table's description and its file."""

    description: str
    joints: dict[str, JointDrive]
    source: str


def _read_values(f: Fields, where: str) -> tuple[dict[str, float], dict[str, str]]:
    values = {k: f.number(k, positive=True, within=RANGES[k]) for k in CONSTANTS if k in f.table}
    b = Fields(f.label, f"{where}.basis", f.get("basis", {}), set(CONSTANTS) | {"limits"}, ModelError)
    basis = {k: b.text(k, max_chars=MAX_BASIS_CHARS) for k in b.table}
    return values, basis


def load_drive_table(path: str | Path) -> DriveTable:
    """Read and validate a drive table (size and nesting limits of :mod:`hybridwalk.model.loading`)."""
    path = Path(path)
    data = read_toml(path, ModelError, what="drive table")
    label = path.name
    top = Fields(label, "", data, {"format", "format_version", "description", "default", "joints"}, ModelError)
    if top.get("format") != FORMAT:
        top.fail("format", f"must be {FORMAT!r}, got {shown(top.get('format'))}")
    if isinstance(top.get("format_version"), bool) or top.get("format_version") != FORMAT_VERSION:
        top.fail("format_version", f"must be {FORMAT_VERSION}, got {shown(top.get('format_version'))}")
    description = top.text("description", "", max_chars=MAX_DESCRIPTION_CHARS)
    default = Fields(label, "default", top.get("default"), set(CONSTANTS) | {"basis"}, ModelError)
    base, base_basis = _read_values(default, "default")
    for k in CONSTANTS:
        if k not in base:
            default.fail(default.at(k), "is missing")
    per = Fields(label, "joints", top.get("joints", {}), set(ROLES), ModelError)
    joints = {}
    for role in ROLES:
        values, basis = dict(base), {k: base_basis.get(k, "") for k in CONSTANTS}
        limits, limits_basis, urdf_joint = None, "", None
        if role in per.table:
            f = Fields(label, f"joints.{role}", per.table[role], set(CONSTANTS) | {"basis", "limits", "urdf_joint"}, ModelError)
            own, own_basis = _read_values(f, f"joints.{role}")
            if "urdf_joint" in f.table:
                urdf_joint = f.text("urdf_joint", max_chars=MAX_BASIS_CHARS)
            values.update(own)
            basis.update({k: own_basis.get(k, "") for k in own})
            if "limits" in f.table:
                pair = f.array("limits")
                if len(pair) != 2:
                    f.fail(f.at("limits"), f"must be [lower, upper], got {len(pair)} entries")
                lo, hi = (f.check_number(f.at("limits"), v, within=RANGES["limits"]) for v in pair)
                if not lo < hi:
                    f.fail(f.at("limits"), f"lower {lo!r} must be below upper {hi!r}")
                limits, limits_basis = (lo, hi), own_basis.get("limits", "")
        joints[role] = JointDrive(values, basis, limits, limits_basis, urdf_joint)
    return DriveTable(description, joints, str(path))
