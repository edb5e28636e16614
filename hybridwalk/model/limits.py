"""The documented limits on input files, in one place (the model format reference is
:mod:`hybridwalk.model.chain`, the reading rules :mod:`hybridwalk.model.loading`).

Every limit is checked at load time, before any derivation or analysis, and a refusal is one
line naming the field (exit status 2 from the CLI). Names are limited by
:data:`hybridwalk.model.names.NAME_PATTERN`.
"""

from __future__ import annotations

import math

__all__ = ["MAX_FILE_BYTES", "MAX_NESTING_DEPTH", "MAX_LINKS_PER_MODE", "MAX_MODES", "MAX_DESCRIPTION_CHARS",
           "RANGES"]

#: Bytes of a model or gain file (1 MiB; the shipped COMAN model is 12 kB), checked before parsing.
MAX_FILE_BYTES = 1 << 20
#: Levels of nested tables and arrays in a model or gain file (a model file needs 7).
MAX_NESTING_DEPTH = 10
#: Links per mode a file may give (a keyword of load_model / model_from_dict raises it): the
#: symbolic derivation grows steeply with the chain (20 links take about 36 s, 200 do not finish).
#: Drives per mode and physical joints are limited to twice this number.
MAX_LINKS_PER_MODE = 24
#: Modes per model.
MAX_MODES = 16
#: Characters of a model's or a mode's description (free text: no control characters but
#: newline and tab).
MAX_DESCRIPTION_CHARS = 2000
#: The documented physical range of every numeric field, bounds included: (lower, upper, unit).
#: Fields that must be > 0 (or >= 0) are refused with that message first.
RANGES: dict[str, tuple[float, float, str]] = {
    "gravity": (1e-3, 100.0, "m/s^2"),
    "length": (0.0, 100.0, "m"),
    "com_along": (-100.0, 100.0, "m"),
    "com_across": (-100.0, 100.0, "m"),
    "mass": (1e-6, 1e4, "kg"),
    "inertia": (0.0, 1e6, "kg m^2"),
    "axis": (-2 * math.pi, 2 * math.pi, "rad"),
    "limits": (-2 * math.pi, 2 * math.pi, "rad"),
    "N": (1e-6, 1e6, "N m s/rad"),
    "P": (1e-3, 1e7, "N m/rad"),
    "J": (1e-6, 1e4, "kg m^2"),
    "D": (1e-6, 1e6, "N m s/rad"),
    "V": (1e-3, 1e4, "N m/V"),
}
