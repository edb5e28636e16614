"""Reading input files: size and nesting limits, TOML parsing, and a field reader that names
every field in its errors (model files, :mod:`hybridwalk.model.chain`; gain files,
:mod:`hybridwalk.model.gains`).

Limits (named constants in :mod:`hybridwalk.model.limits`), checked before any work on the
content:

* MAX_FILE_BYTES = 1 MiB per model or gain file (the shipped COMAN model is 12 kB). At most
  MAX_FILE_BYTES + 1 bytes are read; a larger file is refused before it is parsed.
* The file must be UTF-8 TOML. Any parser failure (a syntax error, or nesting so deep that the
  parser runs out of stack, RecursionError) is one line naming the file.
* MAX_NESTING_DEPTH = 10 levels of tables and arrays (a model file needs 7: top, ``modes``, a
  mode, ``links``, a link, ``physical``, a map entry); deeper data (e.g. long dotted keys) is
  refused after parsing, before validation.

Every refusal is a :class:`~hybridwalk.errors.HybridwalkError` of the caller's class (ModelError
or GainsError) with a one-line message; the CLI turns it into exit status 2.
"""

from __future__ import annotations

import math
import tomllib
import unicodedata
from pathlib import Path
from typing import Any

from hybridwalk.errors import HybridwalkError
from hybridwalk.model.limits import MAX_FILE_BYTES, MAX_NESTING_DEPTH
from hybridwalk.model.names import NAME_PATTERN, is_name, shown

__all__ = ["read_toml", "read_bytes", "parse_toml", "nesting_depth", "Fields"]



def read_toml(path: Path, error: type[HybridwalkError], *, what: str) -> dict[str, Any]:
    """Read a TOML file of at most MAX_FILE_BYTES and parse it (:func:`parse_toml`).

    ``what`` names the kind of file in the messages ("model file", "gain file"); ``error`` is
    the exception class raised.
    """
    path = Path(path)
    return parse_toml(read_bytes(path, error, what=what, limit=MAX_FILE_BYTES), path.name, error)


def read_bytes(path: Path, error: type[HybridwalkError], *, what: str, limit: int) -> bytes:
    """At most ``limit + 1`` bytes of a regular file (the caller refuses more than ``limit``)."""
    try:
        if path.exists() and not path.is_file():
            raise error(f"{path}: is not a regular file (a {what} is expected)")
        with path.open("rb") as stream:
            return stream.read(limit + 1)
    except FileNotFoundError:
        raise error(f"{path}: no such {what}") from None
    except OSError as exc:
        raise error(f"{path}: cannot read ({type(exc).__name__}: {exc.strerror or exc})") from None


def parse_toml(data: bytes, label: str, error: type[HybridwalkError]) -> dict[str, Any]:
    """Parse TOML bytes within the limits of this module; ``label`` names the file in messages."""
    if len(data) > MAX_FILE_BYTES:
        raise error(f"{label}: larger than the {MAX_FILE_BYTES} byte limit for input files "
                    f"(MAX_FILE_BYTES), refused before parsing")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{label}: not UTF-8 text (byte {exc.start}: {exc.reason})") from None
    try:
        parsed = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{label}: not valid TOML ({' '.join(str(exc).split())})") from None
    except RecursionError:
        raise error(f"{label}: not valid TOML (nested too deeply to parse; the limit is "
                    f"{MAX_NESTING_DEPTH} levels, MAX_NESTING_DEPTH)") from None
    except Exception as exc:  # noqa: BLE001 - any parser failure is the file's fault
        raise error(f"{label}: not valid TOML (the parser failed: {type(exc).__name__})") from None
    depth = nesting_depth(parsed)
    if depth > MAX_NESTING_DEPTH:
        raise error(f"{label}: tables and arrays nested {depth} levels deep; the limit is "
                    f"{MAX_NESTING_DEPTH} (MAX_NESTING_DEPTH)")
    return parsed


def nesting_depth(value: Any) -> int:
    """Levels of dicts and lists in ``value`` (a scalar is 0), counted without recursion.

    >>> nesting_depth({"a": [1, {"b": 2}]}), nesting_depth(3)
    (3, 0)
    """
    deepest, stack = 0, [(value, 1)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, dict):
            children = item.values()
        elif isinstance(item, list):
            children = item
        else:
            continue
        deepest = max(deepest, depth)
        stack.extend((child, depth + 1) for child in children)
    return deepest


def _key(key: Any) -> str:
    """A table key as it appears in a message: as is if it is a name, else its short repr."""
    return key if is_name(key) else shown(key)


class Fields:
    """Reads one TOML table, naming every field in its errors and refusing unknown keys.

    ``where`` is the dotted path of the table (``modes.ss.links[0]``); every message is
    ``"<label>: <where>.<key> <why>"`` on one line, values shown by :func:`shown`.
    """

    def __init__(self, label: str, where: str, table: Any, allowed: set[str], error: type[HybridwalkError]):
        self.label, self.where, self.error = label, where, error
        if not isinstance(table, dict):
            self.fail(where, f"must be a table, got {type(table).__name__}")
        unknown = sorted(set(table) - allowed)
        if unknown:
            self.fail(self.at(unknown[0]), f"is not a known field (known: {', '.join(sorted(allowed))})")
        self.table = table

    def at(self, key: Any) -> str:
        return f"{self.where}.{_key(key)}" if self.where else _key(key)

    def fail(self, where: str, why: str) -> None:
        raise self.error(f"{self.label}: {where} {why}")

    def get(self, key: str, default: Any = ...) -> Any:
        if key not in self.table:
            if default is ...:
                self.fail(self.at(key), "is missing")
            return default
        return self.table[key]

    def string(self, key: str, default: Any = ...) -> str:
        v = self.get(key, default)
        if not isinstance(v, str) or not v:
            self.fail(self.at(key), f"must be a non-empty string, got {shown(v)}")
        return v

    def text(self, key: str, default: Any = ..., *, max_chars: int) -> str:
        """A free-text field: a string of at most ``max_chars`` characters, no control characters
        but newline and tab."""
        v = self.get(key, default)
        if not isinstance(v, str):
            self.fail(self.at(key), f"must be a string, got {type(v).__name__}")
        if len(v) > max_chars:
            self.fail(self.at(key), f"has {len(v)} characters, more than the limit of {max_chars}")
        bad = next((c for c in v if unicodedata.category(c) == "Cc" and c not in "\n\t"), None)
        if bad is not None:
            self.fail(self.at(key), f"must not hold control characters, got {bad!r} at {v.index(bad)}")
        return v

    def name(self, key: str, default: Any = ...) -> str:
        """A name field: a string matching NAME_PATTERN (:mod:`hybridwalk.model.names`)."""
        return self.check_name(self.at(key), self.get(key, default))

    def check_name(self, where: str, v: Any) -> str:
        if not is_name(v):
            self.fail(where, f"must be a name matching {NAME_PATTERN} (ASCII letters, digits, _), got {shown(v)}")
        return v

    def number(self, key: str, default: Any = ..., *, positive: bool = False, nonneg: bool = False,
               within: tuple[float, float, str] | None = None) -> float:
        v = self.get(key, default)
        return self.check_number(self.at(key), v, positive=positive, nonneg=nonneg, within=within)

    def check_number(self, where: str, v: Any, *, positive: bool = False, nonneg: bool = False,
                     within: tuple[float, float, str] | None = None) -> float:
        """A finite number (> 0 if ``positive``, >= 0 if ``nonneg``) inside ``within`` =
        (lower, upper, unit), a documented physical range, bounds included."""
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.fail(where, f"must be a number, got {shown(v)}")
        try:
            v = float(v)
        except OverflowError:  # an integer beyond the float range
            self.fail(where, f"must be finite, got {shown(v)}")
        if not math.isfinite(v):
            self.fail(where, f"must be finite, got {v!r}")
        if positive and not v > 0:
            self.fail(where, f"must be > 0, got {v!r}")
        if nonneg and not v >= 0:
            self.fail(where, f"must be >= 0, got {v!r}")
        if within is not None and not within[0] <= v <= within[1]:
            lo, hi, unit = within
            self.fail(where, f"must be in [{lo:g}, {hi:g}] {unit}, got {v!r}")
        return v

    def quantity(self, key: str, default: Any = ..., *, positive: bool = False, nonneg: bool = False,
                 within: tuple[float, float, str] | None = None) -> tuple[float, tuple[float, float] | None]:
        """A physical value that may be uncertain: a number (``mass = 2.0``: no interval) or a table
        ``{nominal = 2.0, lo = 1.9, hi = 2.1}`` with lo <= nominal <= hi, each end checked as the
        number itself (finite, sign, ``within``). Returns (nominal, (lo, hi) or None)."""
        v = self.get(key, default)
        where = self.at(key)
        if not isinstance(v, dict):
            if isinstance(v, (list, str)):
                self.fail(where, f"must be a number or a {{nominal, lo, hi}} table, got {shown(v)}")
            return self.check_number(where, v, positive=positive, nonneg=nonneg, within=within), None
        unknown = sorted(set(v) - {"nominal", "lo", "hi"})
        if unknown:
            self.fail(f"{where}.{_key(unknown[0])}", "is not a known field of an interval (known: hi, lo, nominal)")
        ends = []
        for part in ("nominal", "lo", "hi"):
            if part not in v:
                self.fail(f"{where}.{part}", "is missing (an interval is {nominal = x, lo = a, hi = b})")
            ends.append(self.check_number(f"{where}.{part}", v[part], positive=positive, nonneg=nonneg,
                                          within=within))
        nominal, lo, hi = ends
        if lo > hi:
            self.fail(where, f"must have lo <= hi, got lo = {lo!r} > hi = {hi!r}")
        if not lo <= nominal <= hi:
            self.fail(where, f"must have lo <= nominal <= hi, got lo = {lo!r}, nominal = {nominal!r}, hi = {hi!r}")
        return nominal, (lo, hi)

    def array(self, key: str, default: Any = ..., *, at_most: int | None = None, limit: str = "") -> list:
        """An array field, of at most ``at_most`` entries (``limit`` says which limit and how to raise it)."""
        v = self.get(key, default)
        if not isinstance(v, list):
            self.fail(self.at(key), f"must be an array, got {type(v).__name__}")
        if at_most is not None and len(v) > at_most:
            self.fail(self.at(key), f"has {len(v)} entries, more than the limit of {at_most}{limit}")
        return v
