"""Plain data for certificate.json: what every result's ``to_record()`` turns its arrays into."""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["as_lists"]


def as_lists(x: Any) -> Any:
    """A float array (or anything numpy reads as one) as nested lists of floats (JSON).

    >>> as_lists(np.eye(2))
    [[1.0, 0.0], [0.0, 1.0]]
    """
    return np.asarray(x, dtype=float).tolist()
