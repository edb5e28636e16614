"""The matrix inequalities of a tube: one formula (:func:`flow_block`) for the SDP (cvxpy
expressions), the float check (numpy) and the rigorous check (python-flint ``arb_mat``).

**Uncertainty groups.** A in [A_c - A_r, A_c + A_r] is written A = A_c + sum_(i,j) A_r[i,j]
delta_ij e_i e_j^T, |delta_ij| <= 1, so (A - A_c) d = E q with one scalar q_g per group g and
q_g^2 <= d^T diag(W_g) d:

* ``"entry"``: one group per nonzero A_r[i, j], q_g = delta_ij d_j, E's column A_r[i,j] e_i,
  W_g = e_j;
* ``"row"``: one group per row i with a nonzero A_r[i, :], rho_i = sum_j A_r[i, j],
  q_i = sum_j (A_r[i,j] / rho_i) delta_ij d_j, E's column rho_i e_i and, by Cauchy-Schwarz with
  weights summing to 1, q_i^2 <= sum_j (A_r[i,j] / rho_i) d_j^2: W_i = A_r[i, :] / rho_i (fewer
  multipliers, a little more conservative).

Both are normalised (each W_g sums to 1, the size of the uncertainty is in E): the multipliers
are then of one order of magnitude, which the solver needs. The forcing is w = w_c + diag(w_r) v, |v_i| <= 1
(only the components with w_r_i > 0 get a v_i).

**Flow block** (S-procedure, multipliers sigma_g >= 0 for the groups, mu_i >= 0 for the forcing,
a fixed decay lam > 0): with V = d^T P d and Pdot the (constant) derivative of P inside a window,

    [[Pdot + A_c^T P + P A_c + lam P + diag(sum_g sigma_g W_g),  P E,  P diag(w_r), P w_c    ],
     [E^T P,                                   -diag(sigma),  0,           0          ],
     [diag(w_r) P,                              0,           -diag(mu),    0          ],
     [w_c^T P,                                  0,            0,         sum(mu) - lam]]  <= 0

is the quadratic form in (d, q, v, 1) of V' + lam (V - 1) + sum_g sigma_g (d^T W_g d - q_g^2)
+ sum_i mu_i (1 - v_i^2); <= 0 for all (d, q, v) gives V' <= -lam (V - 1) for every A and w of
the enclosure (the multiplier terms are >= 0 there). The block is linear in (P, Pdot, sigma,
mu) for fixed lam.
"""

from __future__ import annotations

import operator
from dataclasses import dataclass
from typing import Any, Callable, Literal

import cvxpy as cp
import flint
import numpy as np

from hybridwalk.bounds.exact import arb_blocks, arb_matrix

__all__ = ["Grouping", "Ops", "NUMPY", "CVXPY", "ARB", "groups", "group_weights", "flow_block", "forcing_columns",
           "as_arb"]

Grouping = Literal["entry", "row"]


@dataclass(frozen=True)
class Ops:
    """The few operations :func:`flow_block` needs, for one kind of matrix."""

    mm: Callable[[Any, Any], Any]
    T: Callable[[Any], Any]
    bmat: Callable[[list], Any]
    diag: Callable[[Any], Any]
    zeros: Callable[[int, int], Any]
    scalar: Callable[[Any], Any]          # a scalar as a 1 x 1 matrix


def _arb_diag(v) -> flint.arb_mat:
    M = flint.arb_mat(len(v), len(v))
    for i, x in enumerate(v):
        M[i, i] = x
    return M


def _arb_scalar(x) -> flint.arb_mat:
    M = flint.arb_mat(1, 1)
    M[0, 0] = x
    return M


NUMPY = Ops(operator.matmul, lambda a: a.T, np.block, np.diag, lambda r, c: np.zeros((r, c)), lambda x: np.array([[x]]))
CVXPY = Ops(operator.matmul, lambda a: a.T, cp.bmat, cp.diag, lambda r, c: np.zeros((r, c)),
            lambda x: cp.reshape(x, (1, 1), order="C") if isinstance(x, cp.Expression) else np.array([[x]]))
ARB = Ops(operator.mul, lambda a: a.transpose(), arb_blocks, _arb_diag, lambda r, c: flint.arb_mat(r, c), _arb_scalar)


def groups(A_r: np.ndarray, grouping: Grouping) -> list[tuple[int, int | None]]:
    """The uncertainty groups in their fixed order: (i, j) per nonzero entry, or (i, None) per
    nonzero row (module docstring)."""
    A_r = np.asarray(A_r, float)
    if grouping == "entry":
        return [(int(i), int(j)) for i, j in zip(*np.nonzero(A_r))]
    if grouping == "row":
        return [(int(i), None) for i in np.nonzero(A_r.any(axis=1))[0]]
    raise ValueError(f"grouping must be 'entry' or 'row', got {grouping!r}")


def group_weights(A_r: np.ndarray, grouping: Grouping, number: Callable[[float], Any] = float) -> tuple[list, list]:
    """(E, W): the n x G matrix E (as rows) and the weights W_g (as G rows of length n), in
    ``number`` arithmetic (float, or exact arb balls for the check: the sums then enclose the
    exact ones). Normalised so that each W_g sums to 1 (module docstring)."""
    n = A_r.shape[1]
    gs = groups(A_r, grouping)
    zero = number(0.0)
    E = [[zero] * len(gs) for _ in range(n)]
    W = []
    for g, (i, j) in enumerate(gs):
        row = [zero] * n
        if j is not None:
            E[i][g] = number(float(A_r[i, j]))
            row[j] = number(1.0)
        else:
            entries = [number(float(x)) for x in A_r[i]]
            rho = sum(entries[1:], entries[0])
            E[i][g] = rho
            row = [e / rho for e in entries]
        W.append(row)
    return E, W


def flow_block(A_c, P, Pdot, lam, E, Wsig, sigma, F, w_c, mu, ops: Ops):
    """The flow block of the module docstring. ``E``: n x G; ``Wsig``: the diagonal
    sum_g sigma_g W_g (length n); ``F``: n x m, the columns w_r_i e_i of the forced components;
    ``w_c``: n x 1; ``sigma`` (G), ``mu`` (m): multipliers; ``lam``: the decay. All in the matrix
    kind of ``ops`` (numpy, cvxpy, arb)."""
    size = lambda v: v.shape[0] if hasattr(v, "shape") else len(v)  # noqa: E731
    n, G, m = size(A_c) if hasattr(A_c, "shape") else A_c.nrows(), size(sigma), size(mu)
    top = Pdot + ops.mm(ops.T(A_c), P) + ops.mm(P, A_c) + P * lam
    if G:
        top = top + ops.diag(Wsig)
    total = mu[0] if m else 0.0
    for i in range(1, m):
        total = total + mu[i]
    cols = [(n, P), (G, E), (m, F), (1, w_c)]        # the coupling of d with (d, q, v, 1)
    diag = {1: -ops.diag(sigma) if G else None, 2: -ops.diag(mu) if m else None, 3: ops.scalar(total - lam)}
    keep = [a for a, (k, _) in enumerate(cols) if k > 0]
    rows = []
    for a in keep:
        row = []
        for b in keep:
            if a == 0 and b == 0:
                row.append(top)
            elif a == 0 or b == 0:
                X = ops.mm(P, cols[max(a, b)][1])
                row.append(X if a == 0 else ops.T(X))
            else:
                row.append(diag[a] if a == b else ops.zeros(cols[a][0], cols[b][0]))
        rows.append(row)
    return ops.bmat(rows)


def forcing_columns(w_r: np.ndarray) -> np.ndarray:
    """F (n x m): w_r_i e_i for the components with w_r_i > 0."""
    idx = np.nonzero(np.asarray(w_r, float) > 0)[0]
    F = np.zeros((len(w_r), len(idx)))
    F[idx, np.arange(len(idx))] = np.asarray(w_r, float)[idx]
    return F


def as_arb(x: np.ndarray) -> flint.arb_mat:
    """A float matrix (or vector, as a column) as exact balls."""
    x = np.asarray(x, float)
    return arb_matrix(x.reshape(-1, 1) if x.ndim == 1 else x)
