"""Plain data for certificate.json: what every result's ``to_record()`` turns its arrays into, and
the exact float32 packing of the funnel's metric in tube.json."""

from __future__ import annotations

import base64
from typing import Any

import numpy as np

__all__ = ["as_lists", "pack_upper", "unpack_upper"]


def as_lists(x: Any) -> Any:
    """A float array (or anything numpy reads as one) as nested lists of floats (JSON).

    >>> as_lists(np.eye(2))
    [[1.0, 0.0], [0.0, 1.0]]
    """
    return np.asarray(x, dtype=float).tolist()


def pack_upper(P: np.ndarray) -> str:
    """The upper triangles (row by row) of matrices (N, d, d) whose entries are float32 values
    (:func:`hybridwalk.tube.funnel.funnel` rounds its metric so), as base64 of little-endian
    float32: exact, and a quarter of the decimal text. numpy alone reads it back
    (:func:`unpack_upper`)."""
    iu = np.triu_indices(P.shape[-1])
    upper = np.asarray(P, float)[:, iu[0], iu[1]]
    packed = upper.astype("<f4")
    if not np.array_equal(packed.astype(float), upper):
        raise ValueError("pack_upper: the matrices are not float32 values")
    return base64.b64encode(packed.tobytes()).decode("ascii")


def unpack_upper(text: str, d: int) -> np.ndarray:
    """The symmetric matrices (N, d, d) of :func:`pack_upper`; ValueError when the text is not
    whole matrices of that size."""
    raw = base64.b64decode(text.encode("ascii"), validate=True)
    m = d * (d + 1) // 2
    if len(raw) % (4 * m):
        raise ValueError(f"not whole {d} x {d} upper triangles")
    upper = np.frombuffer(raw, "<f4").astype(float).reshape(-1, m)
    P = np.zeros((len(upper), d, d))
    iu = np.triu_indices(d)
    P[:, iu[0], iu[1]] = upper
    return P + np.triu(P, 1).swapaxes(1, 2)
