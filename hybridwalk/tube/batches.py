"""Batches of interval matrices and boxes (issue 14): the axis moves, centred-form offsets,
intersections and stacks the closed loop's box methods share (:mod:`hybridwalk.tube.closed_loop`,
:mod:`hybridwalk.tube.reactions`). Batches are (N, rows, cols) for matrix products and (rows, N)
for :class:`hybridwalk.bounds.casadi_interval.IntervalFunction` inputs."""

from __future__ import annotations

import numpy as np

from hybridwalk.bounds.interval import Interval, down, up

__all__ = ["lead", "trail", "transposed", "offsets", "meet", "stacked"]


def lead(X: Interval) -> Interval:
    """The trailing batch axis of an :class:`IntervalFunction` output (rows, cols, N) moved to the
    front, (N, rows, cols), for batched matrix products."""
    return Interval(np.moveaxis(X.lo, -1, 0), np.moveaxis(X.hi, -1, 0))


def trail(X: Interval) -> Interval:
    """The inverse of :func:`lead` for vectors: (N, n) -> (n, N)."""
    return Interval(np.moveaxis(X.lo, 0, -1), np.moveaxis(X.hi, 0, -1))


def transposed(X: Interval) -> Interval:
    """X^T for a batch of interval matrices (N, r, c) -> (N, c, r)."""
    return Interval(np.swapaxes(X.lo, 1, 2), np.swapaxes(X.hi, 1, 2))


def offsets(X: Interval) -> tuple[np.ndarray, Interval]:
    """(c, X - c) of the boxes X (dim, N) for a centred form: c the float midpoints (dim, N), the
    offsets outward rounded as columns (N, dim, 1)."""
    mid = X.mid_rad()[0]
    return mid, Interval(down(X.lo - mid).T[..., None], up(X.hi - mid).T[..., None])


def meet(A: Interval, B: Interval) -> Interval:
    """The intersection of two enclosures of the same values."""
    return Interval(np.maximum(A.lo, B.lo), np.minimum(A.hi, B.hi))


def stacked(parts: list[Interval]) -> Interval:
    """Interval blocks stacked along the first axis."""
    return Interval(np.concatenate([p.lo for p in parts]), np.concatenate([p.hi for p in parts]))
