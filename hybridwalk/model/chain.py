"""Robot models as data: planar serial chains with series-elastic drives (paper eqs. (1)-(5)).

A model file is TOML (format ``hybridwalk-model``, ``format_version = 1``) describing one or more
*modes*. Each mode is a planar serial chain fixed at its base (the support foot, or both feet in
double support):

* ``links``: from the base upward/outward. Link ``i`` turns about its proximal joint ``joint``;
  its absolute angle is ``phi_i = axis_i + q_1 + ... + q_i`` (all joints rotate about the same
  +y axis, positive tipping an upright link forward). ``axis`` is the link's angle at q = 0,
  measured from the upward vertical (``0`` upright, ``pi`` hanging). ``length`` is the distance
  from the proximal joint to the next joint along the link; ``com_along`` and ``com_across`` place
  the centre of mass, along the link and across it (positive ``com_across`` is the side a positive
  joint rotation moves the link toward: forward for an upright link, backward for a hanging one).
  ``inertia`` is the moment of inertia about the COM (I_yy), ``N`` the link damping of eq. (1)
  (N0 of eq. (3) in double support), ``limits`` the joint range in this mode's coordinates.
* ``drives``: the series-elastic actuators of eqs. (2)/(4), each acting on one link's joint:
  ``P`` spring stiffness, ``J`` motor inertia, ``D`` motor damping, ``V`` voltage-to-torque gain
  V_TG. A mode with several drives per joint is over-actuated (double support, eq. (5)); the
  selection matrix S of eq. (5) is read from the drives' ``joint`` fields.
* ``physical``: how the mode's coordinates map to the robot's own joints ``physical_joints``
  (q_phys = E q_mode, each entry a joint name and a sign). A mode may instead say
  ``mirror_of = "rss"``: it is that chain with the legs exchanged, and gives only its own
  ``link_physical`` / ``drive_physical`` maps (docs/design.md §2). It is never derived a second time.

Loading validates every field once (``load_model``); the returned :class:`Model` is frozen.
Nothing in a file is ever evaluated as code. What a file may hold:

* every name (model, mode, link, joint, drive, physical joint or motor) matches NAME_PATTERN
  ``[A-Za-z_][A-Za-z0-9_]{0,63}`` (:mod:`hybridwalk.model.names`); link, joint and drive names
  are unique within a mode;
* every number is finite and inside its documented physical range RANGES (below; e.g. a mass in
  [1e-6, 1e4] kg, a length in [0, 100] m, an angle within 2 pi rad), so that no later product of
  the model's numbers (bounds, gains) overflows; a link or drive value may be an interval
  ``{nominal, lo, hi}`` (each end checked so; ``Model.intervals``, :mod:`hybridwalk.model.parameter_box`);
* at most MAX_LINKS_PER_MODE = 24 links per mode (``load_model(..., max_links=N)`` raises it),
  twice as many drives and physical joints, MAX_MODES = 16 modes, descriptions of at most
  MAX_DESCRIPTION_CHARS = 2000 characters;
* the file itself: at most 1 MiB, UTF-8 TOML, nested at most 10 levels
  (:mod:`hybridwalk.model.loading`).

The numbers are named constants in :mod:`hybridwalk.model.limits`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from hybridwalk.errors import ModelError, OptionError
from hybridwalk.model.limits import MAX_DESCRIPTION_CHARS, MAX_LINKS_PER_MODE, MAX_MODES, RANGES
from hybridwalk.model.loading import Fields, parse_toml, read_toml
from hybridwalk.model.names import shown

__all__ = ["Uncertain", "Link", "Drive", "Mode", "Model", "load_model", "model_from_dict", "builtin_models", "planar_chain"]

FORMAT = "hybridwalk-model"
FORMAT_VERSION = 1


@dataclass(frozen=True)
class Uncertain:
    """An interval [lo, hi] of one physical value ``field`` of ``part`` ("links", "drives") number
    ``index`` of source mode ``mode``; the nominal stays in the Link / Drive (and the digest)."""

    mode: str
    part: str
    index: int
    field: str
    lo: float
    hi: float


@dataclass(frozen=True)
class Link:
    """One rigid link of a planar chain and the joint at its proximal end."""

    name: str
    joint: str
    length: float
    mass: float
    com_along: float
    com_across: float
    inertia: float
    axis: float
    limits: tuple[float, float]
    N: float


@dataclass(frozen=True)
class Drive:
    """One series-elastic drive, eq. (2): J theta'' + D theta' + P (theta - q_joint) = V u."""

    name: str
    joint: int
    P: float
    J: float
    D: float
    V: float


@dataclass(frozen=True)
class Mode:
    """A walking-phase model: the chain, its drives and its map to the physical joints.

    ``link_physical[i]`` lists (physical joint, sign) pairs for coordinate i;
    ``drive_physical[k]`` is the (physical motor, sign) of drive k.
    """

    name: str
    links: tuple[Link, ...]
    drives: tuple[Drive, ...]
    link_physical: tuple[tuple[tuple[str, int], ...], ...]
    drive_physical: tuple[tuple[str, int], ...]
    mirror_of: str | None = None
    description: str = ""

    @property
    def n_joints(self) -> int:
        return len(self.links)

    @property
    def n_drives(self) -> int:
        return len(self.drives)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(link.joint for link in self.links)

    @property
    def S(self) -> np.ndarray:
        """Selection matrix S (n_drives x n_joints) of eq. (5): row k picks drive k's joint."""
        S = np.zeros((self.n_drives, self.n_joints))
        for k, drive in enumerate(self.drives):
            S[k, drive.joint] = 1.0
        return S

    @property
    def P(self) -> np.ndarray:
        return np.array([d.P for d in self.drives])

    @property
    def J(self) -> np.ndarray:
        return np.array([d.J for d in self.drives])

    @property
    def D(self) -> np.ndarray:
        return np.array([d.D for d in self.drives])

    @property
    def V(self) -> np.ndarray:
        return np.array([d.V for d in self.drives])

    @property
    def N(self) -> np.ndarray:
        return np.array([link.N for link in self.links])

    @property
    def limits(self) -> np.ndarray:
        """Joint-limit box in this mode's coordinates, shape (n_joints, 2)."""
        return np.array([link.limits for link in self.links], dtype=float)


@dataclass(frozen=True)
class Model:
    """A validated robot model: gravity, the physical joints and the modes."""

    name: str
    description: str
    gravity: float
    physical_joints: tuple[str, ...]
    modes: tuple[Mode, ...]
    digest: str = field(compare=False)
    source: str = field(default="", compare=False)
    #: the intervals the file gives (docs/model-format.md), never part of the digest or of to_dict
    intervals: tuple["Uncertain", ...] = field(default=(), compare=False)

    @property
    def mode_names(self) -> tuple[str, ...]:
        return tuple(m.name for m in self.modes)

    def mode(self, name: str) -> Mode:
        for m in self.modes:
            if m.name == name:
                return m
        raise ModelError(f"model {self.name!r} has no mode {shown(name)} (modes: {', '.join(self.mode_names)})")

    def embedding(self, mode: str) -> np.ndarray:
        """E (n_physical x n_joints) with q_phys = E q_mode (docs/design.md §2)."""
        m = self.mode(mode)
        E = np.zeros((len(self.physical_joints), m.n_joints))
        for i, pairs in enumerate(m.link_physical):
            for joint, sign in pairs:
                E[self.physical_joints.index(joint), i] = sign
        return E

    def motor_embedding(self, mode: str) -> np.ndarray:
        """E_m (n_physical x n_drives) with theta_phys = E_m theta_mode."""
        m = self.mode(mode)
        E = np.zeros((len(self.physical_joints), m.n_drives))
        for k, (joint, sign) in enumerate(m.drive_physical):
            E[self.physical_joints.index(joint), k] = sign
        return E

    def to_dict(self) -> dict[str, Any]:
        """Canonical plain-data form (the model digest is the sha256 of its sorted JSON)."""
        return _canonical(self.name, self.description, self.gravity, self.physical_joints, self.modes)


def planar_chain(n_links: int, *, name: str | None = None) -> Model:
    """A generated n-link planar chain (one mode ``ss``), for scaling studies and benchmarks.

    Links alternate in size so that no two are alike: length 0.3 - 0.1 (i mod 3) / 10 m, mass
    2 - 0.25 (i mod 4) kg, COM at 45 % of the length, 1 cm across; COMAN-like drives.

    >>> m = planar_chain(3)
    >>> m.mode("ss").n_joints, m.mode("ss").n_drives
    (3, 3)
    """
    if n_links < 1:
        raise ModelError(f"planar_chain: n_links must be >= 1, got {n_links}")
    links, drives = [], []
    for i in range(n_links):
        length = 0.3 - 0.01 * (i % 3)
        links.append({
            "name": f"link{i + 1}", "joint": f"j{i + 1}", "length": length, "mass": 2.0 - 0.25 * (i % 4),
            "com_along": 0.45 * length, "com_across": 0.01, "inertia": 0.015 + 0.002 * (i % 3),
            "limits": [-1.0, 1.0], "N": 0.2,
        })
        drives.append({"name": f"m{i + 1}", "joint": f"j{i + 1}", "P": 395.46, "J": 0.1387, "D": 25.52, "V": 6.175})
    data = {"format": FORMAT, "format_version": FORMAT_VERSION, "name": name or f"chain{n_links}",
            "description": f"Generated {n_links}-link planar chain.", "gravity": 9.81,
            "modes": {"ss": {"links": links, "drives": drives}}}
    return model_from_dict(data, label=f"planar_chain({n_links})", max_links=max(n_links, MAX_LINKS_PER_MODE))


# ----------------------------------------------------------------------------------- loading


def builtin_models() -> tuple[str, ...]:
    """Names of the models shipped with the package (``hybridwalk/data/models/*.toml``)."""
    files = resources.files("hybridwalk").joinpath("data", "models")
    return tuple(sorted(p.name[:-5] for p in files.iterdir() if p.name.endswith(".toml")))


def load_model(name_or_path: str | Path = "coman", *, max_links: int = MAX_LINKS_PER_MODE) -> Model:
    """Load and validate a model: a built-in name (``coman``, ``pendulum1``, ...) or a TOML path.

    The file is read within the limits of :mod:`hybridwalk.model.loading` (size, nesting);
    ``max_links`` raises or lowers the per-mode link limit (see the module docstring).

    >>> m = load_model("pendulum1")
    >>> m.mode_names, m.mode("ss").links[0].mass
    (('ss',), 1.0)
    """
    s = str(name_or_path)
    if s in builtin_models():
        res = resources.files("hybridwalk").joinpath("data", "models").joinpath(f"{s}.toml")
        label = f"{s}.toml"
        data = parse_toml(res.read_bytes(), label, ModelError)
    else:
        path = Path(s)
        if not path.is_file():
            raise ModelError(f"{s if s.isprintable() and len(s) <= 200 else shown(s, 200)}: no such model file, and not a built-in model "
                             f"({', '.join(builtin_models())})")
        label = path.name
        data = read_toml(path, ModelError, what="model file")
    return model_from_dict(data, label=label, max_links=max_links)


_TOP = {"format", "format_version", "name", "description", "gravity", "physical_joints", "modes"}
_MODE = {"description", "links", "drives", "mirror_of", "link_physical", "drive_physical"}
_LINK = {"name", "joint", "length", "axis", "mass", "com_along", "com_across", "inertia", "limits", "N", "physical"}
_DRIVE = {"name", "joint", "P", "J", "D", "V", "physical"}
_MAP = {"joint", "sign"}


def _fields(label: str, where: str, table: Any, allowed: set[str]) -> Fields:
    return Fields(label, where, table, allowed, ModelError)


def model_from_dict(data: dict[str, Any], *, label: str = "<model>", max_links: int = MAX_LINKS_PER_MODE) -> Model:
    """Validate plain data (as parsed from TOML) into a :class:`Model` (names, ranges, limits as
    in the module docstring; ``max_links`` is the per-mode link limit)."""
    if isinstance(max_links, bool) or not isinstance(max_links, int) or max_links < 1:
        raise OptionError(f"max_links must be an integer >= 1, got {shown(max_links)}")
    top = _fields(label, "", data, _TOP)
    if top.string("format") != FORMAT:
        top.fail("format", f"must be {FORMAT!r}, got {shown(data['format'])}")
    version = top.get("format_version")
    if version != FORMAT_VERSION or isinstance(version, bool):
        top.fail("format_version", f"must be {FORMAT_VERSION}, got {shown(version)}")
    name = top.name("name")
    description = top.text("description", "", max_chars=MAX_DESCRIPTION_CHARS)
    gravity = top.number("gravity", positive=True, within=RANGES["gravity"])
    modes_table = top.get("modes")
    if not isinstance(modes_table, dict) or not modes_table:
        top.fail("modes", "must be a non-empty table of modes")
    if len(modes_table) > MAX_MODES:
        top.fail("modes", f"has {len(modes_table)} modes, more than the limit of {MAX_MODES} (MAX_MODES)")
    for mode_name in modes_table:
        top.check_name("modes: mode name", mode_name)
    raise_it = "; --max-links N (load_model(..., max_links=N)) raises it"

    physical = top.get("physical_joints", None)
    explicit = physical is not None
    if physical is not None:
        physical = tuple(top.array("physical_joints", at_most=2 * max_links,
                                   limit=f" physical joints (twice the link limit){raise_it}"))
        if not physical:
            top.fail("physical_joints", "must be a non-empty array of names")
        for i, p in enumerate(physical):
            top.check_name(f"physical_joints[{i}]", p)
        if len(set(physical)) != len(physical):
            top.fail("physical_joints", "has a repeated name")
    elif len(modes_table) != 1:
        top.fail("physical_joints", "is missing (required when a model has more than one mode)")

    raw_modes, intervals = {}, []
    for mode_name, table in modes_table.items():
        raw_modes[mode_name] = _fields(label, f"modes.{mode_name}", table, _MODE)

    chains = {}
    for mode_name, f in raw_modes.items():
        if "mirror_of" not in f.table:
            *chains[mode_name], found = _chain(f, physical, max_links, raise_it)
            intervals += [dataclasses.replace(u, mode=mode_name) for u in found]
    if not chains:
        top.fail("modes", "needs at least one mode that is not a mirror")
    if physical is None:  # a single plain chain: its own joints are the physical ones
        (only,) = chains.values()
        physical = tuple(link.joint for link in only[0])

    modes = []
    for mode_name, f in raw_modes.items():
        if mode_name in chains:
            links, drives, link_phys, drive_phys = chains[mode_name]
            mirror_of = None
        else:
            mirror_of = f.name("mirror_of")
            if mirror_of not in chains:
                f.fail(f.at("mirror_of"), f"must name a mode that is not itself a mirror, got {mirror_of!r}")
            links, drives, _, _ = chains[mirror_of]
            lp = f.array("link_physical")
            if len(lp) != len(links):
                f.fail(f.at("link_physical"), f"must have {len(links)} entries (one per coordinate), got {len(lp)}")
            link_phys = tuple(_map_list(f, f"{f.at('link_physical')}[{i}]", v) for i, v in enumerate(lp))
            dp = f.array("drive_physical")
            if len(dp) != len(drives):
                f.fail(f.at("drive_physical"), f"must have {len(drives)} entries (one per drive), got {len(dp)}")
            drive_phys = tuple(_map_one(f, f"{f.at('drive_physical')}[{k}]", v) for k, v in enumerate(dp))
        desc = f.text("description", "", max_chars=MAX_DESCRIPTION_CHARS)
        mode = Mode(mode_name, links, drives, link_phys, drive_phys, mirror_of, desc)
        _check_maps(f, mode, physical, explicit)
        modes.append(mode)

    canon = _canonical(name, description, gravity, physical, modes)
    digest = hashlib.sha256(json.dumps(canon, sort_keys=True).encode()).hexdigest()
    return Model(name, description, gravity, physical, tuple(modes), digest, label, tuple(intervals))


def _unique(f: Fields, key: str, kind: str, names: list[str]) -> None:
    seen = set()
    for n in names:
        if n in seen:
            f.fail(f.at(key), f"has the {kind} {n!r} twice ({kind}s are unique within a mode)")
        seen.add(n)


def _chain(f: Fields, physical: tuple[str, ...] | None, max_links: int, raise_it: str):
    raw_links = f.array("links", at_most=max_links, limit=f" links per mode (MAX_LINKS_PER_MODE; 20 links take ~36 s to derive){raise_it}")
    if not raw_links:
        f.fail(f.at("links"), "must have at least one link")
    links, link_phys, intervals = [], [], []
    for i, raw in enumerate(raw_links):
        lf = _fields(f.label, f"{f.at('links')}[{i}]", raw, _LINK)
        lim = lf.array("limits")
        if len(lim) != 2:
            lf.fail(lf.at("limits"), f"must be [lower, upper], got {len(lim)} values")
        lo = lf.check_number(lf.at("limits") + "[0]", lim[0], within=RANGES["limits"])
        hi = lf.check_number(lf.at("limits") + "[1]", lim[1], within=RANGES["limits"])
        if not lo < hi:
            lf.fail(lf.at("limits"), f"must have lower < upper, got [{lo}, {hi}]")
        q = _quantities(lf, ("links", i), intervals, length={"nonneg": True}, mass={"positive": True}, com_along={},
                        com_across={"default": 0.0}, inertia={"nonneg": True}, N={"positive": True})
        links.append(Link(name=lf.name("name"), joint=lf.name("joint"), axis=lf.number("axis", 0.0, within=RANGES["axis"]),
                          limits=(lo, hi), **q))
        if physical is None:
            if "physical" in lf.table:
                lf.fail(lf.at("physical"), "needs physical_joints at the top of the file")
            link_phys.append(((links[-1].joint, 1),))
        else:
            link_phys.append(_map_list(lf, lf.at("physical"), lf.get("physical")))
    _unique(f, "links", "link name", [link.name for link in links])
    joints = [link.joint for link in links]
    _unique(f, "links", "joint name", joints)

    raw_drives = f.array("drives", at_most=2 * max_links,
                         limit=f" drives per mode (twice the link limit){raise_it}")
    drives, drive_phys = [], []
    for k, raw in enumerate(raw_drives):
        df = _fields(f.label, f"{f.at('drives')}[{k}]", raw, _DRIVE)
        joint = df.name("joint")
        if joint not in joints:
            df.fail(df.at("joint"), f"must name a joint of this mode ({', '.join(joints)}), got {joint!r}")
        q = _quantities(df, ("drives", k), intervals, P={"positive": True}, J={"positive": True}, D={"positive": True},
                        V={"positive": True})
        drives.append(Drive(name=df.name("name"), joint=joints.index(joint), **q))
        if physical is None:
            drive_phys.append((joint, 1))
        else:
            drive_phys.append(_map_one(df, df.at("physical"), df.get("physical")))
    _unique(f, "drives", "drive name", [d.name for d in drives])
    undriven = sorted(set(range(len(joints))) - {d.joint for d in drives})
    if undriven:
        f.fail(f.at("drives"), f"leave joint {joints[undriven[0]]!r} without a drive")
    return tuple(links), tuple(drives), tuple(link_phys), tuple(drive_phys), tuple(intervals)


def _quantities(f: Fields, at: tuple[str, int], intervals: list, **spec: dict) -> dict[str, float]:
    """Read the physical values named in ``spec`` (each a number or a {nominal, lo, hi} table,
    :meth:`Fields.quantity`); the nominal values are returned, the intervals appended to
    ``intervals`` as :class:`Uncertain` (mode filled in by the caller)."""
    out = {}
    for key, opts in spec.items():
        opts = dict(opts)
        out[key], box = f.quantity(key, opts.pop("default", ...), within=RANGES[key], **opts)
        if box is not None:
            intervals.append(Uncertain("", at[0], at[1], key, *box))
    return out


def _map_one(f: Fields, where: str, raw: Any) -> tuple[str, int]:
    mf = _fields(f.label, where, raw, _MAP)
    joint = mf.name("joint")
    sign = mf.get("sign")
    if sign not in (1, -1) or isinstance(sign, bool):
        mf.fail(mf.at("sign"), f"must be 1 or -1, got {shown(sign)}")
    return joint, int(sign)


def _map_list(f: Fields, where: str, raw: Any) -> tuple[tuple[str, int], ...]:
    if not isinstance(raw, list) or not raw:
        f.fail(where, "must be a non-empty array of {joint, sign} tables")
    return tuple(_map_one(f, f"{where}[{j}]", r) for j, r in enumerate(raw))


def _check_maps(f: Fields, mode: Mode, physical: tuple[str, ...], explicit: bool) -> None:
    """Each physical joint is mapped exactly once; with explicit physical joints, each physical
    motor is driven once and sits on its drive's joint."""
    where = f.where
    used: dict[str, int] = {}
    for i, pairs in enumerate(mode.link_physical):
        for joint, _ in pairs:
            if joint not in physical:
                f.fail(f"{where}: coordinate {mode.links[i].joint!r}", f"maps to unknown physical joint {joint!r}")
            if joint in used:
                f.fail(f"{where}: physical joint {joint!r}", "is mapped to twice")
            used[joint] = i
    missing = [p for p in physical if p not in used]
    if missing:
        f.fail(f"{where}: physical joint {missing[0]!r}", "is not mapped to any coordinate")
    motors = set()
    for k, (joint, sign) in enumerate(mode.drive_physical):
        drive = mode.drives[k]
        if joint not in physical:
            f.fail(f"{where}: drive {drive.name!r}", f"maps to unknown physical motor {joint!r}")
        if not explicit:
            continue
        if joint in motors:
            f.fail(f"{where}: physical motor {joint!r}", "is driven twice")
        motors.add(joint)
        if (joint, sign) not in mode.link_physical[drive.joint]:
            f.fail(f"{where}: drive {drive.name!r}",
                   f"maps to motor ({joint!r}, {sign}) but its joint {mode.links[drive.joint].joint!r} "
                   f"maps to {list(mode.link_physical[drive.joint])}")


def _canonical(name, description, gravity, physical, modes) -> dict[str, Any]:
    return {
        "format": FORMAT, "format_version": FORMAT_VERSION, "name": name, "description": description,
        "gravity": gravity, "physical_joints": list(physical),
        "modes": {
            m.name: {
                "mirror_of": m.mirror_of,
                "links": [vars(link) | {"limits": list(link.limits)} for link in m.links],
                "drives": [vars(d) for d in m.drives],
                "link_physical": [[list(p) for p in pairs] for pairs in m.link_physical],
                "drive_physical": [list(p) for p in m.drive_physical],
            }
            for m in modes
        },
    }
