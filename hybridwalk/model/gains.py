"""Controller gains as data: K1, K2, K3 of the PDD laws (7) and (11), one set per mode.

A gain file is TOML (format ``hybridwalk-gains``, ``format_version = 1``)::

    format = "hybridwalk-gains"
    format_version = 1
    model = "coman"                       # the model the gains belong to
    [modes.rss]
    K1 = [..]   # V/rad, motor position gain, one entry per drive, > 0
    K2 = [..]   # V s/rad, motor velocity gain, >= 0
    K3 = [..]   # V s/rad, link velocity gain, >= 0
    [modes.lss]
    mirror_of = "rss"                     # same chain, same gains in its own coordinates

All gains are diagonal (vectors over the mode's drives). Loading validates every field and
refuses unknown keys; nothing in the file is evaluated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from hybridwalk.errors import GainsError
from hybridwalk.model.chain import Model
from hybridwalk.model.loading import read_toml

__all__ = ["ModeGains", "Gains", "load_gains", "gains_from_dict", "gains_to_toml", "default_gains_path", "FEEDFORWARDS"]

#: How the rate gains K2, K3 may also act on the reference's rate, the law's reference-rate
#: feedforward (beyond the paper; :func:`hybridwalk.derivation.laws.rate_feedforward`): none (the
#: paper's law (7), (11)), the motor-rate term's (K2 theta_d'), or both rate terms' (K2 theta_d' + K3 S q_d').
FEEDFORWARDS = ("none", "motor", "rates")

FORMAT = "hybridwalk-gains"
FORMAT_VERSION = 1


@dataclass(frozen=True)
class ModeGains:
    """Diagonal gains of one mode: u = K1 (S q_d - theta) - K2 theta' - K3 S q' + u_gc."""

    K1: np.ndarray
    K2: np.ndarray
    K3: np.ndarray


@dataclass(frozen=True)
class Gains:
    model: str
    modes: dict[str, ModeGains]
    mirrors: dict[str, str]
    source: str = ""

    def mode(self, name: str) -> ModeGains:
        try:
            return self.modes[name]
        except KeyError:
            raise GainsError(f"no gains for mode {name!r}") from None


def default_gains_path(model: Model) -> Path | None:
    """The gain file shipped for a built-in model (``hybridwalk/data/gains/<model>.toml``), if any."""
    res = resources.files("hybridwalk").joinpath("data", "gains").joinpath(f"{model.name}.toml")
    return Path(str(res)) if res.is_file() else None


def load_gains(path: str | Path | None, model: Model) -> Gains:
    """Load and validate the gains of ``model`` (the shipped file when ``path`` is None)."""
    if path is None:
        path = default_gains_path(model)
        if path is None:
            raise GainsError(f"model {model.name!r} ships no gains; pass --gains FILE")
    path = Path(path)
    data = read_toml(path, GainsError, what="gain file")  # size and nesting limits: model/loading.py
    return gains_from_dict(data, model, label=path.name)


def _fail(label: str, where: str, why: str) -> None:
    raise GainsError(f"{label}: {where} {why}")


def _vector(label: str, where: str, raw: Any, size: int, *, positive: bool) -> np.ndarray:
    if not isinstance(raw, list):
        _fail(label, where, f"must be an array of {size} numbers")
    if len(raw) != size:
        _fail(label, where, f"must have {size} entries (one per drive), got {len(raw)}")
    out = []
    for i, v in enumerate(raw):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            _fail(label, f"{where}[{i}]", f"must be a number, got {v!r}")
        v = float(v)
        if not math.isfinite(v):
            _fail(label, f"{where}[{i}]", f"must be finite, got {v!r}")
        if positive and not v > 0:
            _fail(label, f"{where}[{i}]", f"must be > 0, got {v!r}")
        if not v >= 0:
            _fail(label, f"{where}[{i}]", f"must be >= 0, got {v!r}")
        out.append(v)
    return np.array(out)


def gains_from_dict(data: dict[str, Any], model: Model, *, label: str = "<gains>") -> Gains:
    """Validate plain data (as parsed from TOML) against a model's modes and drive counts."""
    allowed = {"format", "format_version", "model", "description", "modes", "synthesis"}
    unknown = sorted(set(data) - allowed)
    if unknown:
        _fail(label, unknown[0], f"is not a known field (known: {', '.join(sorted(allowed))})")
    if data.get("format") != FORMAT:
        _fail(label, "format", f"must be {FORMAT!r}, got {data.get('format')!r}")
    if data.get("format_version") != FORMAT_VERSION:
        _fail(label, "format_version", f"must be {FORMAT_VERSION}, got {data.get('format_version')!r}")
    if data.get("model") != model.name:
        _fail(label, "model", f"must be {model.name!r} (the model in use), got {data.get('model')!r}")
    modes = data.get("modes")
    if not isinstance(modes, dict):
        _fail(label, "modes", "is missing (a table with one entry per mode)")
    for name in modes:
        if name not in model.mode_names:
            _fail(label, f"modes.{name}", f"is not a mode of {model.name} ({', '.join(model.mode_names)})")
    out: dict[str, ModeGains] = {}
    mirrors: dict[str, str] = {}
    for mode in model.modes:
        where = f"modes.{mode.name}"
        table = modes.get(mode.name)
        if table is None:
            _fail(label, where, "is missing")
        if not isinstance(table, dict):
            _fail(label, where, "must be a table")
        if "mirror_of" in table:
            extra = sorted(set(table) - {"mirror_of"})
            if extra:
                _fail(label, f"{where}.{extra[0]}", "is not allowed beside mirror_of")
            if table["mirror_of"] != mode.mirror_of:
                _fail(label, f"{where}.mirror_of", f"must be {mode.mirror_of!r} (the model's mirror), got "
                      f"{table['mirror_of']!r}")
            mirrors[mode.name] = mode.mirror_of
            continue
        extra = sorted(set(table) - {"K1", "K2", "K3"})
        if extra:
            _fail(label, f"{where}.{extra[0]}", "is not a known field (known: K1, K2, K3)")
        vecs = {}
        for key in ("K1", "K2", "K3"):
            if key not in table:
                _fail(label, f"{where}.{key}", "is missing")
            vecs[key] = _vector(label, f"{where}.{key}", table[key], mode.n_drives, positive=key == "K1")
        out[mode.name] = ModeGains(**vecs)
    for name, source in mirrors.items():
        if source not in out:
            _fail(label, f"modes.{name}.mirror_of", f"names {source!r}, which has no gains of its own")
        out[name] = out[source]
    ordered = {m.name: out[m.name] for m in model.modes}
    return Gains(model.name, ordered, mirrors, label)


def _fmt(v: np.ndarray) -> str:
    return "[" + ", ".join(repr(float(x)) for x in v) + "]"


def gains_to_toml(gains: Gains, *, header: str = "") -> str:
    """The gain file text (deterministic); mirror modes are written as ``mirror_of``."""
    lines = [f"# {line}" if line else "#" for line in header.splitlines()]
    lines += [f'format = "{FORMAT}"', f"format_version = {FORMAT_VERSION}", f'model = "{gains.model}"', ""]
    for name, g in gains.modes.items():
        lines.append(f"[modes.{name}]")
        if name in gains.mirrors:
            lines.append(f'mirror_of = "{gains.mirrors[name]}"')
        else:
            lines += [f"K1 = {_fmt(g.K1)}   # V/rad", f"K2 = {_fmt(g.K2)}   # V s/rad", f"K3 = {_fmt(g.K3)}   # V s/rad"]
        lines.append("")
    return "\n".join(lines)
