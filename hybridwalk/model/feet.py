"""Foot geometry as data: the flat foot of a walking biped, with its provenance, and the robot's
own walk defaults where the paper's walk does not fit it (stage 1).

A foot is a flat plate (:class:`FootGeometry`): its sole ``sole_height`` below the ankle pitch
axis, its toe ``toe`` ahead of and its heel ``heel`` behind the ankle (m, the foot flat). A URDF's
inertial data and joints do not give it (the sole is a mesh or a collision box), so it is a side
table like the drive limits (:mod:`hybridwalk.model.drives`), shipped as
``hybridwalk/data/feet/<model>.toml`` and read by model name; the model file and its digest are
unchanged::

    format = "hybridwalk-foot"
    format_version = 1
    model = "coman"
    description = "..."
    sole_height = 0.09     # m, ankle axis to sole
    toe = 0.13             # m, ankle to toe, along the sole
    heel = 0.07            # m, ankle to heel
    [basis]                # where each number comes from ("DATA ..." or "ESTIMATE: ...")
    sole_height = "..."
    toe = "..."
    heel = "..."
    [walk]                 # optional: the robot's default walk (WalkOptions fields WALK_FIELDS)
    step_length = 0.12     # m
    basis = { step_length = "ESTIMATE: ..." }

Without ``[walk]`` the walk is the paper's, scaled to the leg
(:func:`hybridwalk.walk.trajectory.scaled_options`). Every refusal is one line naming the field (:class:`~hybridwalk.errors.ModelError`).
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from hybridwalk.errors import ModelError, OptionError
from hybridwalk.model.chain import Model
from hybridwalk.model.drives import check_side_table_header
from hybridwalk.model.loading import Fields, read_toml

__all__ = ["FootGeometry", "FootTable", "load_foot", "foot_table", "foot_geometry", "foot_path", "FOOT_FIELDS",
           "WALK_FIELDS"]

FORMAT = "hybridwalk-foot"
FORMAT_VERSION = 1
#: The foot's three lengths.
FOOT_FIELDS = ("sole_height", "toe", "heel")
#: The documented range of each length (m), bounds included.
FOOT_RANGE = (0.0, 2.0, "m")
#: The walk defaults a table may give, with their ranges (bounds included).
WALK_FIELDS = {"step_length": (0.0, 2.0, "m"), "swing_height": (0.0, 1.0, "m"), "knee_bend": (0.0, 2.0, "rad")}
MAX_BASIS_CHARS = 400


@dataclass(frozen=True)
class FootGeometry:
    """A flat foot (m): sole below the ankle, toe ahead of it, heel behind it. A model's own foot
    is :func:`foot_geometry`."""

    sole_height: float
    toe: float
    heel: float

    def __post_init__(self):
        for name in FOOT_FIELDS:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v >= 0):
                raise OptionError(f"FootGeometry.{name} must be a finite number >= 0, got {v!r}")

    @property
    def contact_points(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """(heel, toe) in the foot frame (at the ankle axis, aligned with the world when flat)."""
        return (-self.heel, -self.sole_height), (self.toe, -self.sole_height)

    def sole_points(self, ankle: np.ndarray, pitch: np.ndarray) -> np.ndarray:
        """World (x, z) of the heel and toe, shape (..., 2, 2), for ankle (..., 2) and the foot's
        pitch (...) (positive: toe down, the IIT ankle sign)."""
        ankle = np.asarray(ankle, dtype=float)
        c, s = np.cos(pitch), np.sin(pitch)
        out = []
        for ahead, down in self.contact_points:  # rotate (ahead, down) by the pitch
            out.append(np.stack([ankle[..., 0] + c * ahead + s * down,
                                 ankle[..., 1] - s * ahead + c * down], axis=-1))
        return np.stack(out, axis=-2)


@dataclass(frozen=True)
class FootTable:
    """A foot table: the foot, and the robot's walk defaults (``WALK_FIELDS`` it gives, name ->
    value) with their provenance."""

    foot: FootGeometry
    walk: dict[str, float]
    walk_basis: dict[str, str]


def foot_path(model: Model) -> Path | None:
    """The foot table shipped for a model (``hybridwalk/data/feet/<model>.toml``), if any."""
    res = resources.files("hybridwalk").joinpath("data", "feet").joinpath(f"{model.name}.toml")
    return Path(str(res)) if res.is_file() else None


def foot_table(model: Model) -> FootTable:
    """The model's shipped table (:func:`foot_path`); ModelError if it has none."""
    path = foot_path(model)
    if path is None:
        raise ModelError(f"model {model.name!r} ships no foot geometry (hybridwalk/data/feet/{model.name}.toml, "
                         "format hybridwalk-foot); give FootGeometry(...) to the walk and the plants")
    return load_foot(path, model)


def foot_geometry(model: Model) -> FootGeometry:
    """The model's foot, from its shipped table (:func:`foot_table`)."""
    return foot_table(model).foot


def _basis(fields: Fields, names) -> dict[str, str]:
    out = {}
    for name in names:
        out[name] = fields.text(name, max_chars=MAX_BASIS_CHARS)
        if not out[name].strip():
            fields.fail(fields.at(name), "must say where the value comes from")
    return out


def load_foot(path: str | Path, model: Model) -> FootTable:
    """Read and validate a foot table for ``model`` (unknown keys refused, every length in
    :data:`FOOT_RANGE` and every walk default in its :data:`WALK_FIELDS` range, each with a
    non-empty basis)."""
    path = Path(path)
    data = read_toml(path, ModelError, what="foot table")
    label = path.name
    top = Fields(label, "", data, {"format", "format_version", "model", "description", "basis", "walk", *FOOT_FIELDS},
                 ModelError)
    check_side_table_header(top, FORMAT, FORMAT_VERSION, model)
    _basis(Fields(label, "basis", top.get("basis"), set(FOOT_FIELDS), ModelError), FOOT_FIELDS)
    foot = FootGeometry(*(top.number(name, within=FOOT_RANGE) for name in FOOT_FIELDS))
    w = Fields(label, "walk", top.get("walk", {}), {"basis", *WALK_FIELDS}, ModelError)
    walk = {name: w.number(name, within=within) for name, within in WALK_FIELDS.items() if name in w.table}
    basis = _basis(Fields(label, "walk.basis", w.get("basis", {}), set(walk), ModelError), walk) if walk else {}
    return FootTable(foot, walk, basis)
