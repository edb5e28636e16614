"""Names in model files are identifiers: one pattern for every name a file gives.

Model, mode, link, joint, drive and physical-joint (or motor) names must match

    NAME_PATTERN = ``[A-Za-z_][A-Za-z0-9_]{0,63}``

(ASCII letters, digits and underscores, not starting with a digit, 1 to NAME_MAX_LENGTH = 64
characters). These names become folder and file names (``OUT/<model>/<mode>_tau_g.casadi``), C
and CasADi identifiers (``hybridwalk_<model>.c``) and XML attribute values (URDF export), so a name
that is a plain identifier cannot leave an output folder (``..``, ``/``, ``.``), cannot be two
different names on two file systems (unicode normalisation, case is kept as given) and cannot be
read as code or markup anywhere it is pasted. Loading refuses any other name in one line naming
the field and the value, shown by :func:`shown` (its repr, cut to SHOWN_MAX_CHARS characters).
"""

from __future__ import annotations

import re
from typing import Any

__all__ = ["NAME_PATTERN", "NAME_MAX_LENGTH", "SHOWN_MAX_CHARS", "is_name", "shown"]

NAME_MAX_LENGTH = 64
NAME_PATTERN = f"[A-Za-z_][A-Za-z0-9_]{{0,{NAME_MAX_LENGTH - 1}}}"
#: The longest value repr an error message shows (longer ones end in "...").
SHOWN_MAX_CHARS = 40

_NAME = re.compile(NAME_PATTERN, re.ASCII)


def is_name(value: Any) -> bool:
    """True iff ``value`` is a ``str`` matching NAME_PATTERN in full.

    >>> [is_name(s) for s in ("r_hip", "_x9", "9x", "../x", "", "c\\u00f6man", "a" * 65)]
    [True, True, False, False, False, False, False]
    """
    return isinstance(value, str) and _NAME.fullmatch(value) is not None


def shown(value: Any, limit: int = SHOWN_MAX_CHARS) -> str:
    """``repr(value)`` on one line, cut to ``limit`` characters (a hostile value stays short).

    >>> shown("a" * 300)
    "'aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa..."
    >>> shown("two\\nlines")
    "'two\\\\nlines'"
    """
    text = repr(value)
    if len(text) > limit:
        text = text[: limit - 3] + "..."
    return text
