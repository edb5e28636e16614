"""The hybrid automaton of the walk: modes DS, LSS, RSS, the foot-force FSM and the reset maps.

Paper §III.C and Fig. 2; docs/design.md §6. The finite state machine switches the controller (gains,
gravity vector, model) on the normal ground reaction forces F_L, F_R measured at the feet:

* DS -> LSS when F_L > F_high, DS -> RSS when F_R > F_high (a foot carries the robot);
* LSS/RSS -> DS when neither foot force exceeds its threshold: the support foot has unloaded
  below F_low and the other foot does not exceed F_high.

hybridwalk adds *hysteresis* (F_low < F_high: a mode is left only after the force has crossed the
other threshold, so noise around one threshold cannot chatter) and a *minimum dwell* T_dwell (no
switch earlier than T_dwell after the previous one). With F_low = F_high and T_dwell = 0 the
guards are the paper's (up to the case of a force exactly at the threshold). Two rows go beyond
Fig. 2: SS -> SS directly, when the load has moved from one foot to the other completely while the
dwell held the FSM (they never fire in a nominal walk, and are reported when they do). The
switched certificates' graph (:func:`switching_graph`) is this table mapped onto the model's
double- and single-support modes, without those direct rows: they are not certified.

Guards are strict: a force exactly at F_high does not enter single support, a force exactly at
F_low does not leave it. Rows are tried in table order; the first whose guard holds fires.

Reset maps (docs/design.md §2): every mode's coordinates are a fixed linear map of the physical joints,
q_phys = E q_mode (LSS, RSS: signed permutations; DS: E = -[I; I] per leg, both legs equal).
Switching from mode a to mode b maps q_b = E_b^+ E_a q_a, and likewise for the motors
(theta_b = E_mb^+ E_ma theta_a) and the rates. Into DS this averages the two legs: the part
(I - E_ds E_ds^+) q_phys of the physical configuration (the legs' difference) is not represented
by the DS model, and :func:`reset_jump` reports it. DS -> SS and SS -> SS keep the physical
configuration exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import block_diag

from hybridwalk.errors import ModelError
from hybridwalk.model.chain import Model

__all__ = [
    "MODES", "SUPPORT", "OTHER_SIDE", "Atom", "Transition", "TRANSITIONS", "transition_table", "ResetMap", "reset_map",
    "reset_jump", "leg_indices", "check_walking_model", "embedding", "pseudo_inverse", "double_support_modes",
    "SWITCH_KINDS", "switching_graph", "reset_maps", "state_names",
]

#: The modes of the walk (model mode names) and the foot (feet) each one stands on.
MODES = ("ds", "lss", "rss")
SUPPORT = {"ds": "both", "lss": "left", "rss": "right"}
#: The other foot: the swing foot of a single support on the key.
OTHER_SIDE = {"left": "right", "right": "left"}


@dataclass(frozen=True)
class Atom:
    """One comparison of a guard: ``force op bound`` with force F_L or F_R and bound a threshold
    (``F_high``, ``F_low``) or the other foot's force (``F_L``, ``F_R``)."""

    force: str
    op: str
    bound: str

    def holds(self, values: dict[str, float]) -> bool:
        a, b = values[self.force], values[self.bound]
        return a > b if self.op == ">" else (a < b if self.op == "<" else a >= b)

    def __str__(self) -> str:
        return f"{self.force} {self.op} {self.bound}"


@dataclass(frozen=True)
class Transition:
    """A row of the FSM: ``source -> target`` when every atom of ``guard`` holds."""

    source: str
    target: str
    guard: tuple[Atom, ...]
    paper: bool  # a transition of the paper's Fig. 2 (False: added by hybridwalk)

    def __str__(self) -> str:
        return f"{self.source.upper()} -> {self.target.upper()} when " + " and ".join(map(str, self.guard))


def _g(*atoms: str) -> tuple[Atom, ...]:
    return tuple(Atom(*a.split()) for a in atoms)


#: The FSM, first matching row wins (paper Fig. 2 plus hysteresis; docs/design.md §6).
TRANSITIONS: tuple[Transition, ...] = (
    Transition("ds", "lss", _g("F_L > F_high", "F_L >= F_R"), True),
    Transition("ds", "rss", _g("F_R > F_high", "F_R > F_L"), True),
    Transition("lss", "rss", _g("F_L < F_low", "F_R > F_high"), False),
    Transition("lss", "ds", _g("F_L < F_low"), True),
    Transition("rss", "lss", _g("F_R < F_low", "F_L > F_high"), False),
    Transition("rss", "ds", _g("F_R < F_low"), True),
)


def transition_table() -> str:
    """The FSM as text, one row per line (what the simulation summary reports).

    >>> print(transition_table().splitlines()[0])
    DS -> LSS when F_L > F_high and F_L >= F_R   (Fig. 2)
    """
    return "\n".join(f"{t}   ({'Fig. 2' if t.paper else 'added: direct SS -> SS'})" for t in TRANSITIONS)


# ----------------------------------------------------------------------------------- resets


def check_walking_model(model: Model) -> None:
    """The walk needs the paper's three modes and a left and a right leg (ankle, knee, hip)."""
    missing = [m for m in MODES if m not in model.mode_names]
    if missing:
        raise ModelError(f"model {model.name!r} has no mode {missing[0]!r}; walking needs modes ds, lss, rss")
    leg_indices(model)


def leg_indices(model: Model) -> dict[str, tuple[int, int, int]]:
    """Indices of (ankle, knee, hip) of each leg in the physical joints (names ``l_*``, ``r_*``)."""
    names = model.physical_joints
    out = {}
    for side, prefix in (("left", "l_"), ("right", "r_")):
        try:
            out[side] = tuple(names.index(prefix + j) for j in ("ankle", "knee", "hip"))
        except ValueError:
            raise ModelError(f"model {model.name!r}: walking needs physical joints "
                             f"{prefix}ankle, {prefix}knee, {prefix}hip; has {', '.join(names)}") from None
    return out


@dataclass(frozen=True)
class ResetMap:
    """The state map of a switch ``source -> target``:

        q_b = Rq q_a,  dq_b = Rq dq_a,  theta_b = Rm theta_a,  dtheta_b = Rm dtheta_a
        Rq = E_b^+ E_a,  Rm = E_mb^+ E_ma

    ``lost`` = I - E_b E_b^+ (physical), the projector onto what mode b cannot represent.
    """

    source: str
    target: str
    Rq: np.ndarray
    Rm: np.ndarray
    lost: np.ndarray

    def apply(self, x: np.ndarray) -> np.ndarray:
        """Map a full state x = [q; theta; dq; dtheta] of the source mode."""
        nq, nm = self.Rq.shape[1], self.Rm.shape[1]
        q, th, dq, dth = np.split(np.asarray(x, dtype=float), np.cumsum([nq, nm, nq]))
        return np.concatenate([self.Rq @ q, self.Rm @ th, self.Rq @ dq, self.Rm @ dth])


def reset_map(model: Model, source: str, target: str) -> ResetMap:
    """The reset of a switch, from the embeddings of the two modes (docs/design.md §2).

    >>> from hybridwalk.model.chain import load_model
    >>> r = reset_map(load_model("coman"), "rss", "ds")
    >>> r.Rq.shape, (np.round(r.Rq[0], 12) + 0.0).tolist()   # DS ankle: support and swing ankles averaged
    ((3, 6), [0.5, 0.0, 0.0, 0.0, 0.0, -0.5])
    """
    Ea, Eb = model.embedding(source), model.embedding(target)
    Ema, Emb = model.motor_embedding(source), model.motor_embedding(target)
    Eb_pinv = pseudo_inverse(Eb)
    return ResetMap(source, target, Eb_pinv @ Ea, pseudo_inverse(Emb) @ Ema,
                    np.eye(Eb.shape[0]) - Eb @ Eb_pinv)


def reset_jump(reset: ResetMap, model: Model, q_a: np.ndarray) -> float:
    """Size of the configuration jump of a reset: || q_phys - E_b q_b ||_2 (rad), the part of
    the physical configuration the target mode does not represent (0 for DS -> SS and SS -> SS)."""
    q_phys = model.embedding(reset.source) @ np.asarray(q_a, dtype=float)
    return float(np.linalg.norm(reset.lost @ q_phys))


# ------------------------------------------------------------- mode coordinates and the switching graph


def embedding(model: Model, mode: str) -> np.ndarray:
    """Phi_m = blkdiag(E, E_m, E, E_m): physical 24-state from the mode's state."""
    E, Em = model.embedding(mode), model.motor_embedding(mode)
    Z = np.zeros
    r, c = E.shape, Em.shape
    top = np.hstack([E, Z((r[0], c[1])), Z(r), Z((r[0], c[1]))])
    mot = np.hstack([Z((c[0], r[1])), Em, Z((c[0], r[1])), Z(c)])
    return np.vstack([top, mot, np.hstack([Z(r), Z((r[0], c[1])), E, Z((r[0], c[1]))]),
                      np.hstack([Z((c[0], r[1])), Z(c), Z((c[0], r[1])), Em])])


def pseudo_inverse(Phi: np.ndarray) -> np.ndarray:
    """Phi^+ = (Phi^T Phi)^-1 Phi^T for an embedding whose columns are orthogonal (each physical
    joint belongs to one coordinate), computed exactly (column norms are 1 or 2).

    >>> pseudo_inverse(np.array([[1.0], [1.0]]))      # DS: both legs' knees -> the averaged knee
    array([[0.5, 0.5]])
    """
    gram = Phi.T @ Phi
    if not np.array_equal(gram, np.diag(np.diag(gram))):
        raise ValueError("embedding columns are not orthogonal")
    return Phi.T / np.diag(gram)[:, None]


def double_support_modes(model: Model) -> tuple[str, ...]:
    """Modes with more drives than joints (two per joint: double support)."""
    return tuple(m.name for m in model.modes if m.n_drives > m.n_joints)


def _support_kind(mode: str) -> str:
    """``double`` or ``single``: the kind of support of an FSM mode (:data:`SUPPORT`)."""
    return "double" if SUPPORT[mode] == "both" else "single"


#: The kinds of switch the FSM has, (source kind, target kind), from :data:`TRANSITIONS`:
#: double -> single and single -> double (Fig. 2), single -> single (the direct rows).
SWITCH_KINDS: tuple[tuple[str, str], ...] = tuple(dict.fromkeys(
    (_support_kind(t.source), _support_kind(t.target)) for t in TRANSITIONS))


def switching_graph(model: Model, *, include_direct: bool = False) -> tuple[tuple[str, str], ...]:
    """The FSM's transitions (:data:`TRANSITIONS`) mapped onto the model's modes: every pair
    (a, b), a != b, whose kinds of support (double: :func:`double_support_modes`, single: the
    others) are those of an FSM row. ``include_direct`` False leaves out the direct single ->
    single rows (LSS <-> RSS), which the switched certificates do not cover. Order: double ->
    single, single -> double, single -> single, each in the model's mode order (the order of the
    certificates' SDPs).

    >>> from hybridwalk.model.chain import load_model
    >>> switching_graph(load_model("coman"))
    (('ds', 'rss'), ('ds', 'lss'), ('rss', 'ds'), ('lss', 'ds'))
    >>> switching_graph(load_model("coman"), include_direct=True)[4:]
    (('rss', 'lss'), ('lss', 'rss'))
    """
    ds = double_support_modes(model)
    if not ds:
        return ()
    kind = {m: "double" if m in ds else "single" for m in model.mode_names}
    order = [("double", "single"), ("single", "double")] + ([("single", "single")] if include_direct else [])
    return tuple((a, b) for k in order if k in SWITCH_KINDS
                 for a in model.mode_names for b in model.mode_names if a != b and (kind[a], kind[b]) == k)


def reset_maps(model: Model, graph: tuple[tuple[str, str], ...] | None = None) -> dict[tuple[str, str], np.ndarray]:
    """G_ij = Phi_j^+ Phi_i = blkdiag(Rq, Rm, Rq, Rm) of :func:`reset_map` for every transition of
    ``graph`` (default :func:`switching_graph`; physical state continuous)."""
    out = {}
    for i, j in (switching_graph(model) if graph is None else graph):
        r = reset_map(model, i, j)
        out[(i, j)] = block_diag(r.Rq, r.Rm, r.Rq, r.Rm)
    return out


def state_names(model: Model, mode: str | None = None) -> list[str]:
    """Names of the state coordinates: physical (mode None) or of a mode."""
    if mode is None:
        j = list(model.physical_joints)
        return j + [f"motor:{n}" for n in j] + [f"d {n}" for n in j] + [f"d motor:{n}" for n in j]
    m = model.mode(mode)
    j, d = list(m.joint_names), [dr.name for dr in m.drives]
    return j + d + [f"d {n}" for n in j] + [f"d {n}" for n in d]
