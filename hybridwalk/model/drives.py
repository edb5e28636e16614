"""Drive limits as data: the voltage and current limit of every drive, with their provenance.

A drive of the model is eq. (2), J theta'' + D theta' + P (theta - q) = V u (u the voltage, V in
N m/V: the motor torque at the link per volt, K_t n / R). Read as a DC motor behind a gear n,
V u - D theta' = n K_t i is the torque of the winding current i when D is the back-EMF
damping K_t K_e n^2 / R and K_t = K_e (SI units): then K_t n = D / V and a current limit
|i| <= i_max is the motor torque limit

    |V u - D theta'| <= tau_max = i_max D / V,   i.e.   |u - (D/V) theta'| <= tau_max / V,

a voltage band around the back-EMF (D/V) theta'; at stall |u| <= i_max D / V^2. With the
voltage (supply) limit |u| <= u_max the drive can apply

    sat(u) = clip(clip(u, (D theta' - tau_max)/V, (D theta' + tau_max)/V), -u_max, u_max)

(the band first, the supply last: a motor driven faster than its no-load speed cannot be given
more than u_max; :func:`hybridwalk.walk.saturation.drive_saturation`).

A limits file is TOML (format ``hybridwalk-drive-limits``, ``format_version = 1``), shipped as
``hybridwalk/data/drives/<model>.toml``; it is a side table, not part of the model file, so the
model digest and every certificate stay as they are::

    format = "hybridwalk-drive-limits"
    format_version = 1
    model = "coman"
    description = "..."
    [voltage_limit]            # V, |u| <= value
    value = 24.0
    status = "ESTIMATE"        # DATA | DERIVED | ESTIMATE
    basis = "..."              # where the number comes from, or why it is a guess
    per_drive = { l_knee = 30.0 }   # optional: a physical drive's own value
    [current_limit]            # A, |i| <= value (the same keys)
    ...
    [torque_limit]             # tau_max = current_limit x D / V: no value, its status and basis
    status = "DERIVED"
    basis = "..."

Values are checked against :data:`RANGES` (bounds included); every refusal is one line naming
the field (:class:`~hybridwalk.errors.ModelError`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from hybridwalk.errors import ModelError, OptionError
from hybridwalk.model.chain import Model
from hybridwalk.model.limits import MAX_DESCRIPTION_CHARS
from hybridwalk.model.loading import Fields, read_toml
from hybridwalk.model.names import shown

__all__ = ["DriveLimits", "load_drive_limits", "shipped_drive_limits", "drive_limits_path", "drive_constants",
           "STATUSES", "RANGES", "SIMULATOR_CLAMP_V", "check_one_voltage_limit", "applied_limits",
           "check_side_table_header"]

FORMAT = "hybridwalk-drive-limits"
FORMAT_VERSION = 1
#: The provenance classes of docs (shared/reference/coman/PARAMETERS.md): read from a source, computed
#: from such values, or a guess with its basis stated.
STATUSES = ("DATA", "DERIVED", "ESTIMATE")
#: The documented range of each limit, bounds included: (lower, upper, unit).
RANGES: dict[str, tuple[float, float, str]] = {
    "voltage_limit": (1e-3, 1e4, "V"),
    "current_limit": (1e-3, 1e4, "A"),
}
#: The voltage clamp of the COMAN simulator (S2 ``simu_def.h`` ``MAX_ACT_VOLTAGE``): a simulator
#: setting, not a drive's limit; hybridwalk's walk used it alone before drive limits existed.
SIMULATOR_CLAMP_V = 100.0
MAX_BASIS_CHARS = 2000


@dataclass(frozen=True)
class DriveLimits:
    """The limits of every physical drive (order ``model.physical_joints``).

    voltage    : u_max per drive (V), |u| <= u_max
    current    : i_max per drive (A); inf: no current limit
    provenance : (quantity, "STATUS: basis") for voltage_limit, current_limit, torque_limit
    source     : the file read, or how the limits were made
    """

    model: str
    drives: tuple[str, ...]
    voltage: tuple[float, ...]
    current: tuple[float, ...]
    provenance: tuple[tuple[str, str], ...]
    source: str = ""

    @classmethod
    def voltage_only(cls, model: Model, u_max: float = SIMULATOR_CLAMP_V) -> DriveLimits:
        """Every drive clamped at +-u_max, no current limit (``u_max`` the simulator's 100 V by
        default: what the walk used before drive limits; not a hardware limit)."""
        if isinstance(u_max, bool) or not isinstance(u_max, (int, float)) or not (math.isfinite(u_max) and u_max > 0):
            raise ModelError(f"u_max must be a finite number > 0 (V), got {u_max!r}")
        n = len(model.physical_joints)
        basis = ("ESTIMATE: the COMAN simulator's clamp MAX_ACT_VOLTAGE (S2 simu_def.h), a simulator setting"
                 if u_max == SIMULATOR_CLAMP_V else "ESTIMATE: given as an option")
        return cls(model.name, model.physical_joints, (float(u_max),) * n, (math.inf,) * n,
                   (("voltage_limit", basis), ("current_limit", "none: no current limit")),
                   f"voltage only, {u_max:g} V")

    @property
    def has_current_limit(self) -> bool:
        return any(math.isfinite(i) for i in self.current)

    def torque(self, model: Model, mode: str) -> np.ndarray:
        """tau_max = i_max D / V per physical drive (N m), with the mode's D, V (:func:`drive_constants`)."""
        V, D = drive_constants(model, mode)
        return np.asarray(self.current) * D / V

    def mode_bounds(self, model: Model, mode: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(u_max, D/V, tau_max/V) over the mode's drives (the order of its u), from the physical
        drives through E_m (each drive of a mode is one physical drive, up to the sign; the band
        is symmetric in the sign, so it is the same in either coordinates)."""
        self.check(model)
        m = model.mode(mode)
        index = [model.physical_joints.index(joint) for joint, _ in m.drive_physical]
        u_max = np.asarray(self.voltage)[index]
        band = np.asarray(self.current)[index] * m.D / m.V ** 2
        return u_max, m.D / m.V, band

    def check(self, model: Model) -> None:
        if self.model != model.name or tuple(self.drives) != tuple(model.physical_joints):
            raise ModelError(f"drive limits for {self.model!r} ({', '.join(self.drives)}) do not fit model "
                             f"{model.name!r} ({', '.join(model.physical_joints)})")

    def to_record(self, model: Model) -> dict[str, Any]:
        """Plain numbers: per drive u_max (V), i_max (A, None: none) and tau_max (N m) in each
        mode's D/V (one number if the modes agree), with the provenance."""
        per_mode = {m: self.torque(model, m) for m in model.mode_names}
        rows = {}
        for i, name in enumerate(self.drives):
            taus = sorted({float(t[i]) for t in per_mode.values()})
            rows[name] = {"voltage_limit_V": self.voltage[i],
                          "current_limit_A": self.current[i] if math.isfinite(self.current[i]) else None,
                          "torque_limit_Nm": (taus[0] if len(taus) == 1 else taus) if math.isfinite(taus[0]) else None}
        return {"source": self.source, "drives": rows, "provenance": dict(self.provenance)}


def check_one_voltage_limit(limits: DriveLimits | None, u_max: float, where: str, field: str) -> None:
    """The voltage limit is given once: either as ``u_max`` or in the drive limits ``limits`` (the
    option called ``field`` of ``where``), not both."""
    if limits is not None and u_max != SIMULATOR_CLAMP_V:
        raise OptionError(f"{where}give the voltage limit either as u_max or in {field}, not both")


def applied_limits(model: Model, limits: DriveLimits | None, u_max: float) -> DriveLimits:
    """The drive limits a runtime applies: ``limits``, or ``u_max`` on every drive
    (:meth:`DriveLimits.voltage_only`)."""
    return DriveLimits.voltage_only(model, u_max) if limits is None else limits


def drive_constants(model: Model, mode: str) -> tuple[np.ndarray, np.ndarray]:
    """(V, D) of the mode's drives placed on the physical drives (order ``physical_joints``;
    a physical drive the mode does not drive gets V = 1, D = 0)."""
    m = model.mode(mode)
    V, D = np.ones(len(model.physical_joints)), np.zeros(len(model.physical_joints))
    for k, (joint, _) in enumerate(m.drive_physical):
        i = model.physical_joints.index(joint)
        V[i], D[i] = m.V[k], m.D[k]
    return V, D


def drive_limits_path(model: Model) -> Path | None:
    """The limits file shipped for a built-in model (``hybridwalk/data/drives/<model>.toml``), if any."""
    res = resources.files("hybridwalk").joinpath("data", "drives").joinpath(f"{model.name}.toml")
    return Path(str(res)) if res.is_file() else None


def shipped_drive_limits(model: Model) -> DriveLimits:
    """The shipped limits of ``model`` (:func:`drive_limits_path`); ``source`` names the file
    inside the package (no machine path)."""
    path = drive_limits_path(model)
    if path is None:
        raise ModelError(f"model {model.name!r} ships no drive limits; pass a limits file")
    return replace(load_drive_limits(path, model), source=f"shipped: hybridwalk/data/drives/{model.name}.toml")


def check_side_table_header(top: Fields, fmt: str, version: int, model: Model) -> None:
    """The header of a side table of ``model`` (drive limits, :mod:`hybridwalk.model.feet`):
    ``format``, ``format_version``, ``model`` (the model in use) and an optional ``description``."""
    if top.get("format") != fmt:
        top.fail("format", f"must be {fmt!r}, got {shown(top.get('format'))}")
    if isinstance(top.get("format_version"), bool) or top.get("format_version") != version:
        top.fail("format_version", f"must be {version}, got {shown(top.get('format_version'))}")
    if top.name("model") != model.name:
        top.fail("model", f"must be {model.name!r} (the model in use), got {shown(top.get('model'))}")
    top.text("description", "", max_chars=MAX_DESCRIPTION_CHARS)


def load_drive_limits(path: str | Path, model: Model) -> DriveLimits:
    """Read and validate a limits file for ``model`` (size and nesting limits of
    :mod:`hybridwalk.model.loading`, then every field; unknown keys refused)."""
    path = Path(path)
    data = read_toml(path, ModelError, what="drive limits file")
    label = path.name
    top = Fields(label, "", data, {"format", "format_version", "model", "description", "voltage_limit",
                                   "current_limit", "torque_limit"}, ModelError)
    check_side_table_header(top, FORMAT, FORMAT_VERSION, model)
    provenance, values = [], {}
    for key in ("voltage_limit", "current_limit", "torque_limit"):
        has_value = key != "torque_limit"
        t = Fields(label, key, top.get(key), {"value", "status", "basis", "per_drive"} if has_value
                   else {"status", "basis"}, ModelError)
        status = t.string("status")
        if status not in STATUSES:
            t.fail(t.at("status"), f"must be one of {', '.join(STATUSES)}, got {shown(status)}")
        provenance.append((key, f"{status}: {t.text('basis', max_chars=MAX_BASIS_CHARS)}"))
        if not has_value:
            continue
        default = t.number("value", positive=True, within=RANGES[key])
        per = t.get("per_drive", {})
        pd = Fields(label, f"{key}.per_drive", per, set(model.physical_joints), ModelError)
        values[key] = tuple(pd.number(j, default, positive=True, within=RANGES[key]) for j in model.physical_joints)
    return DriveLimits(model.name, model.physical_joints, values["voltage_limit"], values["current_limit"],
                       tuple(provenance), str(path))
