"""Parameter boxes: the intervals of a model's physical values (issue 15 item 3, stage 1).

An interval comes from the model file itself (any link or drive value written as
``{nominal = x, lo = a, hi = b}``, :meth:`hybridwalk.model.loading.Fields.quantity`) or from a
**parameter-box file** applied on top of a model (:func:`apply_parameter_box`), which keeps the
model file (and its digest, derivations and certificates) as it is. A parameter-box file is TOML::

    format = "hybridwalk-parameter-box"
    format_version = 1
    model = "coman"                    # the name of the model it applies to (checked)
    description = "..."

    [[interval]]                       # applied in order: a later entry replaces an earlier one
    field = "mass"                     # links: length mass com_along com_across inertia N
                                       # drives: P J D V
    rel = 0.05                         # nominal * [1 - rel, 1 + rel] ...
    # lo = 4.56, hi = 9.94             # ... or absolute ends (then lo <= nominal <= hi)
    modes = ["rss", "ds"]              # optional: source modes (default: every non-mirror mode)
    names = ["trunk"]                  # optional: link or drive names (default: all of them)
    basis = "where the range comes from"

Every end is checked as the value itself (finite, sign, :data:`hybridwalk.model.limits.RANGES`),
every refusal is one line naming the file and entry (ModelError, exit status 2). The nominal
value stays the model's: derivations, gains and the digest use it; only the analyses over the
box (:mod:`hybridwalk.bounds.parametric`, :mod:`hybridwalk.per_mode.robust`) read the intervals.

A mirror mode (``mirror_of``) has its source's chain, hence its source's box.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import numpy as np

from hybridwalk.errors import ModelError
from hybridwalk.model.chain import Mode, Model, Uncertain
from hybridwalk.model.limits import MAX_DESCRIPTION_CHARS, RANGES
from hybridwalk.model.loading import Fields, parse_toml, read_toml
from hybridwalk.model.names import shown

__all__ = ["LINK_FIELDS", "DRIVE_FIELDS", "ModeBox", "mode_box", "with_values", "apply_parameter_box", "load_parameter_box",
           "builtin_parameter_boxes", "MAX_INTERVAL_ENTRIES"]

FORMAT = "hybridwalk-parameter-box"
FORMAT_VERSION = 1
#: The values of a link and of a drive that may carry an interval (and their sign rules).
LINK_FIELDS = {"length": "nonneg", "mass": "positive", "com_along": "", "com_across": "", "inertia": "nonneg",
               "N": "positive"}
DRIVE_FIELDS = {"P": "positive", "J": "positive", "D": "positive", "V": "positive"}
#: Entries of a parameter-box file.
MAX_INTERVAL_ENTRIES = 256
_TOP = {"format", "format_version", "model", "description", "interval"}
_ENTRY = {"field", "rel", "lo", "hi", "modes", "names", "basis"}

End = Literal["lo", "nominal", "hi"]


@dataclass(frozen=True, eq=False)
class ModeBox:
    """The parameter box of one mode: its nominal chain and the chains of the lower and upper
    ends of every value (each end a :class:`Mode` of its own, the nominal where no interval is
    given). ``uncertain`` lists the (part, index, field) that have an interval."""

    nominal: Mode
    lo: Mode
    hi: Mode
    uncertain: tuple[tuple[str, int, str], ...]

    def corner(self, **ends: End) -> Mode:
        """The chain with each named field at the given end, e.g. ``corner(P="lo", V="lo")``;
        fields not named stay nominal. A point of the box (so a witness of it)."""
        def pick(part: str, i: int, obj):
            changes = {f: getattr(getattr(getattr(self, e), part)[i], f) for f, e in ends.items() if hasattr(obj, f)}
            return dataclasses.replace(obj, **changes)
        for f in ends:
            if f not in LINK_FIELDS and f not in DRIVE_FIELDS:
                raise ModelError(f"corner: {shown(f)} is not a field with an interval")
        return dataclasses.replace(
            self.nominal, links=tuple(pick("links", i, lk) for i, lk in enumerate(self.nominal.links)),
            drives=tuple(pick("drives", k, d) for k, d in enumerate(self.nominal.drives)))

    def ends(self, part: str, field: str) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) arrays of one field over the links or drives."""
        return (np.array([getattr(x, field) for x in getattr(self.lo, part)]),
                np.array([getattr(x, field) for x in getattr(self.hi, part)]))

    def to_record(self) -> dict[str, Any]:
        """The intervals as plain data: ``{part: {name: {field: [lo, hi]}}}``."""
        out: dict[str, dict[str, dict[str, list[float]]]] = {}
        for part, i, f in self.uncertain:
            name = getattr(self.nominal, part)[i].name
            lo, hi = getattr(getattr(self.lo, part)[i], f), getattr(getattr(self.hi, part)[i], f)
            out.setdefault(part, {}).setdefault(name, {})[f] = [lo, hi]
        return out


def mode_box(model: Model, mode: str) -> ModeBox:
    """The parameter box of ``mode`` from ``model.intervals`` (a mirror: its source's intervals).

    >>> from hybridwalk.model.chain import load_model
    >>> b = mode_box(load_model("pendulum1"), "ss")                 # no intervals: a point
    >>> b.uncertain, b.lo == b.nominal == b.hi
    ((), True)
    """
    m = model.mode(mode)
    source = m.mirror_of or m.name
    changes: dict[str, dict[tuple[str, int], dict[str, float]]] = {"lo": {}, "hi": {}}
    uncertain = []
    for u in model.intervals:
        if u.mode == source:
            changes["lo"].setdefault((u.part, u.index), {})[u.field] = u.lo
            changes["hi"].setdefault((u.part, u.index), {})[u.field] = u.hi
            uncertain.append((u.part, u.index, u.field))

    return ModeBox(m, with_values(m, changes["lo"]), with_values(m, changes["hi"]), tuple(sorted(set(uncertain))))


def with_values(mode: Mode, values: dict[tuple[str, int], dict[str, float]]) -> Mode:
    """``mode`` with the values ``values[(part, index)][field]`` ("links" or "drives", the item's
    index) in place of its own; every other value as it was."""
    return dataclasses.replace(
        mode, links=tuple(dataclasses.replace(lk, **values.get(("links", i), {})) for i, lk in enumerate(mode.links)),
        drives=tuple(dataclasses.replace(d, **values.get(("drives", k), {})) for k, d in enumerate(mode.drives)))


def builtin_parameter_boxes() -> tuple[str, ...]:
    """Names of the shipped parameter-box files (``hybridwalk/data/uncertainty/*.toml``)."""
    files = resources.files("hybridwalk").joinpath("data", "uncertainty")
    return tuple(sorted(p.name[:-5] for p in files.iterdir() if p.name.endswith(".toml")))


def load_parameter_box(name_or_path: str | Path, model: Model) -> Model:
    """``model`` with the intervals of a parameter-box file (a built-in name such as ``coman``, or
    a path) applied on top (:func:`apply_parameter_box`); the digest stays the model's."""
    s = str(name_or_path)
    if s in builtin_parameter_boxes():
        res = resources.files("hybridwalk").joinpath("data", "uncertainty", f"{s}.toml")
        return apply_parameter_box(parse_toml(res.read_bytes(), f"{s}.toml", ModelError), model, label=f"{s}.toml")
    path = Path(s)
    if not path.is_file():
        raise ModelError(f"{s if s.isprintable() and len(s) <= 200 else shown(s, 200)}: no such parameter-box file, and not a built-in one "
                         f"({', '.join(builtin_parameter_boxes())})")
    return apply_parameter_box(read_toml(path, ModelError, what="parameter-box file"), model, label=path.name)


def apply_parameter_box(data: dict[str, Any], model: Model, *, label: str = "<parameter box>") -> Model:
    """Validate a parsed parameter-box file (module docstring) and return ``model`` with its
    intervals (the model's own intervals first, then the file's entries in order, a later one
    replacing an earlier one for the same value)."""
    top = Fields(label, "", data, _TOP, ModelError)
    if top.string("format") != FORMAT:
        top.fail("format", f"must be {FORMAT!r}, got {shown(data['format'])}")
    version = top.get("format_version")
    if version != FORMAT_VERSION or isinstance(version, bool):
        top.fail("format_version", f"must be {FORMAT_VERSION}, got {shown(version)}")
    if top.name("model") != model.name:
        top.fail("model", f"is {data['model']!r}, but the model is {model.name!r}")
    top.text("description", "", max_chars=MAX_DESCRIPTION_CHARS)
    entries = top.array("interval", at_most=MAX_INTERVAL_ENTRIES, limit=" entries (MAX_INTERVAL_ENTRIES)")
    sources = [m for m in model.modes if m.mirror_of is None]
    boxes = {(u.mode, u.part, u.index, u.field): u for u in model.intervals}
    for e, raw in enumerate(entries):
        f = Fields(label, f"interval[{e}]", raw, _ENTRY, ModelError)
        field = f.string("field")
        part = "links" if field in LINK_FIELDS else "drives" if field in DRIVE_FIELDS else None
        if part is None:
            f.fail(f.at("field"), f"must be one of {', '.join([*LINK_FIELDS, *DRIVE_FIELDS])}, got {shown(field)}")
        f.text("basis", max_chars=MAX_DESCRIPTION_CHARS)
        modes = _names(f, "modes", [m.name for m in sources])
        rule = (LINK_FIELDS | DRIVE_FIELDS)[field]
        has_rel, has_ends = "rel" in f.table, ("lo" in f.table or "hi" in f.table)
        if has_rel == has_ends:
            f.fail(f.where, "must give either rel or both lo and hi")
        rel = f.number("rel", nonneg=True, within=(0.0, 1.0, "(relative)")) if has_rel else None
        ends = None if has_rel else tuple(f.number(k, positive=rule == "positive", nonneg=rule == "nonneg",
                                                   within=RANGES[field]) for k in ("lo", "hi"))
        if ends is not None and ends[0] > ends[1]:
            f.fail(f.where, f"must have lo <= hi, got lo = {ends[0]!r} > hi = {ends[1]!r}")
        matched = 0
        for m in (model.mode(name) for name in modes):
            items = getattr(m, part)
            wanted = _names(f, "names", [x.name for x in items], missing_ok=len(modes) > 1)
            for i, item in enumerate(items):
                if item.name not in wanted:
                    continue
                nominal = getattr(item, field)
                lo, hi = ends if ends is not None else sorted((nominal * (1 - rel), nominal * (1 + rel)))
                where = f"{f.where} ({m.name}.{part}.{item.name}.{field})"
                for v in (lo, hi):
                    f.check_number(where, v, positive=rule == "positive", nonneg=rule == "nonneg",
                                   within=RANGES[field])
                if not lo <= nominal <= hi:
                    f.fail(where, f"[{lo!r}, {hi!r}] must contain the nominal value {nominal!r}")
                boxes[(m.name, part, i, field)] = Uncertain(m.name, part, i, field, float(lo), float(hi))
                matched += 1
        if not matched:
            f.fail(f.where, "matches no link or drive")
    return dataclasses.replace(model, intervals=tuple(boxes.values()))


def _names(f: Fields, key: str, known: list[str], *, missing_ok: bool = False) -> list[str]:
    """The names an entry lists under ``key`` (default: all ``known``), each checked."""
    if key not in f.table:
        return known
    names = f.array(key, at_most=MAX_INTERVAL_ENTRIES)
    for i, n in enumerate(names):
        f.check_name(f"{f.at(key)}[{i}]", n)
        if n not in known and not missing_ok:
            f.fail(f"{f.at(key)}[{i}]", f"names no {key[:-1]} of the model here (known: {', '.join(known)})")
    return [n for n in names if n in known]
