"""Switched linear systems with resets, and their symmetries (the data every search and check reads).

A :class:`SwitchedSystem` is a set of modes i, each with state dimension n_i, vertex matrices
A_i^(v) and optionally a structured uncertainty,

    x' = (A_i^(v) + B_i diag(delta(t)) C_i) x,      |delta_k(t)| <= 1, delta measurable,

(a linear differential inclusion: for every fixed delta the matrix is affine in delta, so its
range over the box is the polytope spanned by the 2^k sign patterns), resets x_j(t+) = G_ij x_i(t-)
for the allowed transitions i -> j, and optionally embeddings Phi_i into a common space. A
:class:`Symmetry` (e.g. the mirror LSS <-> RSS) lets a search look for an invariant certificate
only, which is no loss (the average of a certificate and its mirror image is one): the searches
then work on :func:`representatives` and tie values along each :func:`orbit`.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np

__all__ = ["Symmetry", "SwitchedSystem", "representatives", "orbit", "tie_to_orbits", "transition_key"]


@dataclass(frozen=True)
class Symmetry:
    """An involutive symmetry: mode m goes to ``modes[m]``, its state by the orthogonal matrix
    ``maps[m]`` (x_pi(m) = S_m x_m), the common space by ``common`` (S_c).

    Required (checked by :class:`SwitchedSystem`): A_pi(m) = S_m A_m S_m^T for every vertex,
    B_pi(m) = S_m B_m, C_pi(m) = C_m S_m^T, G_pi(i)pi(j) = S_j G_ij S_i^T, and
    Phi_pi(m) S_m = S_c Phi_m. Then certificates may be sought with P_pi(m) = S_m P_m S_m^T.
    """

    modes: dict[str, str]
    maps: dict[str, np.ndarray]
    common: np.ndarray | None = None


@dataclass(frozen=True)
class SwitchedSystem:
    """Modes with vertex matrices, optional uncertainty (B_i, C_i) and embeddings, and resets.

    A           : mode -> vertex matrices (the first is the nominal one, used by exp)
    resets      : (i, j) -> G_ij (n_j x n_i), one per allowed transition
    uncertainty : mode -> (B_i, C_i): A + B_i diag(delta) C_i, |delta_k| <= 1
    embeddings  : mode -> Phi_i (N x n_i) into a common space (common Lyapunov functions)
    symmetry    : an optional :class:`Symmetry`
    """

    A: dict[str, tuple[np.ndarray, ...]]
    resets: dict[tuple[str, str], np.ndarray]
    uncertainty: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    embeddings: dict[str, np.ndarray] | None = None
    symmetry: Symmetry | None = None

    def __post_init__(self) -> None:
        for m, vs in self.A.items():
            if not vs or any(V.shape != vs[0].shape or V.shape[0] != V.shape[1] for V in vs):
                raise ValueError(f"mode {m!r}: vertex matrices must be square and of one size")
        for (i, j), G in self.resets.items():
            if i not in self.A or j not in self.A:
                raise ValueError(f"reset {i}->{j}: unknown mode")
            if G.shape != (self.dim(j), self.dim(i)):
                raise ValueError(f"reset {i}->{j}: G must be {self.dim(j)} x {self.dim(i)}, got {G.shape}")
        for m, (B, C) in self.uncertainty.items():
            if B.shape[0] != self.dim(m) or C.shape != (B.shape[1], self.dim(m)):
                raise ValueError(f"mode {m!r}: uncertainty needs B (n x k) and C (k x n), got {B.shape}, {C.shape}")
        if self.embeddings is not None:
            N = {Phi.shape[0] for Phi in self.embeddings.values()}
            if len(N) != 1 or set(self.embeddings) != set(self.A):
                raise ValueError("embeddings: one matrix per mode, all into the same space")
            for m, Phi in self.embeddings.items():
                if Phi.shape[1] != self.dim(m):
                    raise ValueError(f"embedding of {m!r} must have {self.dim(m)} columns, got {Phi.shape[1]}")
        if self.symmetry is not None:
            self._check_symmetry(self.symmetry)

    def _check_symmetry(self, s: Symmetry) -> None:
        def same(X, Y, what):
            if X.shape != Y.shape or not np.allclose(X, Y, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(Y).max())):
                raise ValueError(f"symmetry does not hold: {what}")
        for m in self.A:
            pm, S = s.modes[m], s.maps[m]
            if s.modes[pm] != m:
                raise ValueError(f"symmetry must be an involution on modes ({m} -> {pm})")
            same(S @ S.T, np.eye(len(S)), f"map of {m} is not orthogonal")
            same(s.maps[pm] @ S, np.eye(len(S)), f"maps of {pm} and {m} are not inverse")
            for V, W in zip(self.A[m], self.A[pm]):
                same(S @ V @ S.T, W, f"A[{pm}] = S A[{m}] S^T")
            if m in self.uncertainty:
                B, C = self.uncertainty[m]
                B2, C2 = self.uncertainty[pm]
                same(S @ B, B2, f"B[{pm}] = S B[{m}]")
                same(C @ S.T, C2, f"C[{pm}] = C[{m}] S^T")
            if self.embeddings is not None:
                if s.common is None:
                    raise ValueError("symmetry with embeddings needs the common-space map")
                same(self.embeddings[pm] @ S, s.common @ self.embeddings[m], f"Phi[{pm}] S = S_c Phi[{m}]")
        for (i, j), G in self.resets.items():
            key = (s.modes[i], s.modes[j])
            if key not in self.resets:
                raise ValueError(f"symmetry maps reset {i}->{j} to a missing one {key[0]}->{key[1]}")
            same(s.maps[j] @ G @ s.maps[i].T, self.resets[key], f"G[{key[0]}->{key[1]}] = S G[{i}->{j}] S^T")

    @property
    def modes(self) -> tuple[str, ...]:
        return tuple(self.A)

    def dim(self, mode: str) -> int:
        return self.A[mode][0].shape[0]

    def vertices(self, mode: str) -> list[np.ndarray]:
        """Every vertex of the mode's polytope: A^(v) + B diag(s) C for s in {-1, 1}^k.

        >>> s = SwitchedSystem({"m": (np.array([[-1.0]]),)}, {}, {"m": (np.array([[0.5]]), np.array([[1.0]]))})
        >>> [float(V[0, 0]) for V in s.vertices("m")]
        [-1.5, -0.5]
        """
        out = list(self.A[mode])
        if mode in self.uncertainty:
            B, C = self.uncertainty[mode]
            out = [V + B @ np.diag(np.array(s, float)) @ C for V in self.A[mode]
                   for s in itertools.product((-1.0, 1.0), repeat=B.shape[1])]
        return out


def representatives(system: SwitchedSystem) -> tuple[list[str], list[tuple[str, str]]]:
    """Modes and transitions up to the symmetry (all of them without one), in the system's order."""
    sym = system.symmetry
    modes: list[str] = []
    trans: list[tuple[str, str]] = []
    for m in system.modes:
        if sym is None or sym.modes[m] not in modes:
            modes.append(m)
    for key in system.resets:
        if sym is None or (sym.modes[key[0]], sym.modes[key[1]]) not in trans:
            trans.append(key)
    return modes, trans


def orbit(system: SwitchedSystem, mode: str) -> tuple[str, ...]:
    """The modes tied to ``mode`` by the symmetry (``mode`` and its image)."""
    sym = system.symmetry
    return (mode,) if sym is None or sym.modes[mode] == mode else (mode, sym.modes[mode])


def tie_to_orbits(system: SwitchedSystem, values: dict[str, float]) -> dict[str, float]:
    """Per-mode values (e.g. dwell times) made equal on each symmetry orbit: the representative's value."""
    out = dict(values)
    for m in representatives(system)[0]:
        for k in orbit(system, m):
            out[k] = values[m]
    return out


def transition_key(transition: tuple[str, str]) -> str:
    """The name of a transition (i, j) in records: ``"i->j"``."""
    return f"{transition[0]}->{transition[1]}"
