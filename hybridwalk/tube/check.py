"""The independent re-check of a tube (numpy and python-flint; no cvxpy): every matrix rebuilt
from the stored P_k, multipliers, decay and enclosures.

Conditions (the names of :attr:`TubeCheck.margins`):

* ``flow[k][end]``: the flow block (:func:`hybridwalk.tube.blocks.flow_block`) of window k at
  its start (P_k, multipliers of that end) and at its end (P_{k+1}), Pdot = (P_{k+1} - P_k)/(t1 - t0),
  negative definite;
* ``P[k] > 0``: every node positive definite;
* ``box[k][end]``: containment of {d^T P d <= 1} in the window's box |d_i| < r_i at both ends,
  (P^-1)_ii < r_i^2 for every i (strict: the ellipsoid lies in the open box; P(t) is affine in
  t and [[P, e_i], [e_i^T, r_i^2]] >= 0 is affine in P, so the two ends cover the window);
* ``radius[k]``: the stored tube half-widths rho_i of node k, (P_k^-1)_ii < rho_i^2;
* ``initial``: the initial set inside {d^T P_0 d <= 1}: S_0 - P_0 > 0 (ellipsoid
  {d^T S_0 d <= 1}) or v^T P_0 v < 1 at every vertex v of a box;
* ``periodic`` (optional): P_K - P_0 > 0, the last ellipsoid inside the first.

The float check requires every block's largest eigenvalue below -``margin`` ||block|| after a
congruence D B D with D the powers of 2 nearest |B_ii|^-1/2 (the same definiteness; the margins
are those of the balanced block, so rows of very different scale, e.g. the rates' and the
forcing's, do not hide a definite block behind a relative tolerance); the exact
check forms every block in ball arithmetic (``arb_mat`` at
:data:`hybridwalk.bounds.exact.ARB_PREC` bits) from exact balls of the stored floats (group
weights and Pdot included) and runs LDL^T on the balls
(:func:`hybridwalk.bounds.exact.arb_positive`): the verdict holds for the exact matrices.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any, Sequence

import flint
import numpy as np

from hybridwalk.bounds.exact import ARB_PREC, arb_positive, arb_precision
from hybridwalk.tube.blocks import ARB, NUMPY, Grouping, as_arb, flow_block, forcing_columns, group_weights
from hybridwalk.tube.enclosure import WindowEnclosure

__all__ = ["FLOAT_MARGIN", "TubeCheck", "tube_blocks", "box_violations", "check_tube"]

#: Float check: every negative-definite block's largest eigenvalue below -FLOAT_MARGIN * ||block||.
FLOAT_MARGIN = 1e-11


@dataclass(frozen=True)
class TubeCheck:
    """Outcome of :func:`check_tube`: ``ok`` (float, and exact when it ran), the largest
    eigenvalue of every negative-definite block after balancing (``margins``), ``exact`` (None
    when not run)."""

    ok: bool
    margins: dict[str, float]
    exact: bool | None
    message: str


def box_violations(windows: Sequence[WindowEnclosure], nodes: Sequence[np.ndarray], radii: np.ndarray,
                   arb: bool = False) -> list[str]:
    """The containments that fail: ``box[k][end]`` ((P^-1)_ii < r_i^2 for the window's box at
    both its ends) and ``radius[k]`` ((P_k^-1)_ii < rho_i^2 for the stored half-widths). For
    P > 0, (P^-1)_ii is the squared half-width of the ellipsoid's bounding box. With ``arb``
    the inverse is the ball inverse of the exact matrix and a comparison holds only if proved."""
    n = nodes[0].shape[0]
    if arb:
        inv = [as_arb(X).inv() for X in nodes]
        below = lambda a, b: bool(a < flint.arb(float(b)) ** 2)  # noqa: E731
    else:
        inv = [np.linalg.inv(X) for X in nodes]
        below = lambda a, b: bool(a < float(b) ** 2)  # noqa: E731
    bad = [f"radius[{k}][{i}]" for k in range(len(nodes)) for i in range(n) if not below(inv[k][i, i], radii[k][i])]
    for k, W in enumerate(windows):
        for end, node in (("start", k), ("end", k + 1)):
            bad += [f"box[{k}][{end}][{i}]" for i in range(n) if not below(inv[node][i, i], W.radius[i])]
    return bad


def tube_blocks(windows: Sequence[WindowEnclosure], nodes: Sequence[np.ndarray], multipliers: Sequence[dict],
                decay: float, grouping: Grouping, radii: np.ndarray, *, initial_ellipsoid: np.ndarray | None = None,
                initial_box: np.ndarray | None = None, periodic: bool = False, arb: bool = False) -> dict[str, Any]:
    """Every matrix that must be negative definite, by name (module docstring), as numpy arrays
    or (``arb``) as ball matrices built from exact balls."""
    ops = ARB if arb else NUMPY
    mat = as_arb if arb else (lambda x: np.asarray(x, float))
    num = flint.arb if arb else float
    n = nodes[0].shape[0]
    P = [mat(X) for X in nodes]
    out: dict[str, Any] = {}
    for k, W in enumerate(windows):
        h = num(W.t1) - num(W.t0)
        Pdot = (P[k + 1] - P[k]) * (num(1.0) / h)
        E, weights = group_weights(W.A_r, grouping, num)
        E = (flint.arb_mat(E) if E and E[0] else flint.arb_mat(n, 0)) if arb else np.array(E, float).reshape(n, -1)
        F = mat(forcing_columns(W.w_r))
        for end, node in (("start", k), ("end", k + 1)):
            sig = [num(float(s)) for s in multipliers[k][f"sigma_{end}"]]
            mu = [num(float(s)) for s in multipliers[k][f"mu_{end}"]]
            Wsig = [sum((sig[g] * weights[g][j] for g in range(len(sig))), num(0.0)) for j in range(n)]
            if not arb:
                sig, mu, Wsig = np.array(sig), np.array(mu), np.array(Wsig)
            out[f"flow[{k}][{end}]"] = flow_block(mat(W.A_c), P[node], Pdot, num(decay), E, Wsig, sig, F,
                                                  mat(np.asarray(W.w_c, float).reshape(-1, 1)), mu, ops)
    for k in range(len(P)):
        out[f"P[{k}] > 0"] = -P[k]
    if initial_ellipsoid is not None:
        out["initial"] = P[0] - mat(initial_ellipsoid)
    if initial_box is not None:
        for signs in itertools.product((-1.0, 1.0), repeat=n):
            v = mat((np.asarray(signs) * np.asarray(initial_box, float)).reshape(-1, 1))
            out[f"initial{tuple(int(s) for s in signs)}"] = ops.T(v) * P[0] * v - ops.scalar(num(1.0)) if arb \
                else v.T @ P[0] @ v - 1.0
    if periodic:
        out["periodic"] = P[0] - P[-1]
    return out


def check_tube(windows: Sequence[WindowEnclosure], nodes: Sequence[np.ndarray], multipliers: Sequence[dict],
               decay: float, grouping: Grouping, radii: np.ndarray, *, initial_ellipsoid: np.ndarray | None = None,
               initial_box: np.ndarray | None = None, periodic: bool = False, margin: float = FLOAT_MARGIN,
               exact: bool = True) -> TubeCheck:
    """Re-check a tube (module docstring): float first, then (``exact``) ball arithmetic."""
    kw = dict(initial_ellipsoid=initial_ellipsoid, initial_box=initial_box, periodic=periodic)
    if len(nodes) != len(windows) + 1 or any(np.any(np.asarray(m[k]) < 0) for m in multipliers for k in m):
        return TubeCheck(False, {}, None, "need one P per window end and multipliers >= 0")
    if not all(np.all(np.isfinite(X)) for X in nodes):
        return TubeCheck(False, {}, None, "a Lyapunov matrix is not finite")
    blocks = tube_blocks(windows, nodes, multipliers, decay, grouping, radii, **kw)
    margins, bad = {}, []
    for name, B in blocks.items():
        B = (B + B.T) / 2
        d = 2.0 ** -np.round(np.log2(np.sqrt(np.maximum(np.abs(np.diag(B)), 1e-300))))
        B = d[:, None] * B * d[None, :]     # Jacobi-balanced (powers of 2): the same definiteness
        lam = float(np.linalg.eigvalsh(B).max())
        margins[name] = lam
        if not lam < -margin * max(np.linalg.norm(B, 2), 1e-300):
            bad.append(f"{name}: largest eigenvalue {lam:.3g}")
    bad += box_violations(windows, nodes, radii)
    if bad:
        return TubeCheck(False, margins, None, "float check failed: " + "; ".join(bad[:3]))
    if not exact:
        return TubeCheck(True, margins, None, "float check passed")
    with arb_precision(ARB_PREC):
        for name, B in tube_blocks(windows, nodes, multipliers, decay, grouping, radii, arb=True, **kw).items():
            if not arb_positive(-B):
                return TubeCheck(False, margins, False, f"exact check failed at {name}")
        bad = box_violations(windows, nodes, radii, arb=True)
        if bad:
            return TubeCheck(False, margins, False, f"exact check failed at {bad[0]}")
    return TubeCheck(True, margins, True, "float and exact checks passed")
