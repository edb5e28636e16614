"""The hybrid automaton of the walk: modes DS, LSS, RSS, the foot-force FSM and the reset maps.

Paper §III.C and Fig. 2; DESIGN §6. The finite state machine switches the controller (gains,
gravity vector, model) on the normal ground reaction forces F_L, F_R measured at the feet:

* DS -> LSS when F_L > F_high, DS -> RSS when F_R > F_high (a foot carries the robot);
* LSS/RSS -> DS when neither foot force exceeds its threshold: the support foot has unloaded
  below F_low and the other foot does not exceed F_high.

hybridwalk adds *hysteresis* (F_low < F_high: a mode is left only after the force has crossed the
other threshold, so noise around one threshold cannot chatter) and a *minimum dwell* T_dwell (no
switch earlier than T_dwell after the previous one). With F_low = F_high and T_dwell = 0 the
guards are the paper's (up to the case of a force exactly at the threshold). Two rows go beyond
Fig. 2: SS -> SS directly, when the load has moved from one foot to the other completely while the
dwell held the FSM (they never fire in a nominal walk, and are reported when they do).

Guards are strict: a force exactly at F_high does not enter single support, a force exactly at
F_low does not leave it. Rows are tried in table order; the first whose guard holds fires.

Reset maps (DESIGN §2): every mode's coordinates are a fixed linear map of the physical joints,
q_phys = E q_mode (LSS, RSS: signed permutations; DS: E = -[I; I] per leg, both legs equal).
Switching from mode a to mode b maps q_b = E_b^+ E_a q_a, and likewise for the motors
(theta_b = E_mb^+ E_ma theta_a) and the rates. Into DS this averages the two legs: the part
(I - E_ds E_ds^+) q_phys of the physical configuration (the legs' difference) is not represented
by the DS model, and :func:`reset_jump` reports it. DS -> SS and SS -> SS keep the physical
configuration exactly.
"""

from __future__ import annotations

import math
import operator
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .errors import ModelError, OptionError
from .model import Model

__all__ = [
    "MODES", "SUPPORT", "Atom", "Transition", "TRANSITIONS", "FsmOptions", "FsmState", "fsm_step",
    "transition_table", "ResetMap", "reset_map", "reset_jump", "leg_indices", "check_walking_model",
]

#: The modes of the walk (model mode names) and the foot (feet) each one stands on.
MODES = ("ds", "lss", "rss")
SUPPORT = {"ds": "both", "lss": "left", "rss": "right"}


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


#: The FSM, first matching row wins (paper Fig. 2 plus hysteresis; DESIGN §6).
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


@dataclass(frozen=True)
class FsmOptions:
    """Thresholds (N), minimum dwell (s) and force low-pass time constant (s) of the FSM.

    The guards see the foot forces through a first-order low-pass filter (what an F/T signal
    chain does; impacts at touchdown last a few ms): F_f += a (F - F_f), a = dt / (tau + dt),
    dt the time since the previous sample; ``filter_tau = 0`` uses the raw forces.
    Requires 0 <= F_low <= F_high, dwell >= 0, filter_tau >= 0.
    """

    F_high: float
    F_low: float
    dwell: float = 0.1
    filter_tau: float = 0.05

    def __post_init__(self):
        for name in ("F_high", "F_low", "dwell", "filter_tau"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise OptionError(f"FsmOptions.{name} must be a finite number >= 0, got {v!r}")
        if self.F_low > self.F_high:
            raise OptionError(f"FsmOptions: F_low ({self.F_low}) must not exceed F_high ({self.F_high})")

    @classmethod
    def from_weight(cls, weight: float, *, high: float = 0.85, low: float = 0.6, dwell: float = 0.1,
                    filter_tau: float = 0.05) -> FsmOptions:
        """Thresholds as fractions of the robot's weight m g (defaults 0.85 and 0.6; dwell 0.1 s;
        50 ms force filter). F_low > 0.5 m g, so that standing evenly on both feet is DS.

        >>> FsmOptions.from_weight(100.0)
        FsmOptions(F_high=85.0, F_low=60.0, dwell=0.1, filter_tau=0.05)
        """
        return cls(F_high=high * weight, F_low=low * weight, dwell=dwell, filter_tau=filter_tau)


class FsmState(NamedTuple):
    """The active mode, the time it was entered, and the filtered forces at the last sample t.
    (Immutable like the package's dataclasses; a NamedTuple because one is made every sample.)"""

    mode: str
    since: float
    F_L: float = math.nan
    F_R: float = math.nan
    t: float = math.nan


# TRANSITIONS compiled for the runtime's inner loop: per source mode, (target, ((i, op, j), ...))
# over the values (F_L, F_R, F_high, F_low); the table above stays the single definition.
_INDEX = {"F_L": 0, "F_R": 1, "F_high": 2, "F_low": 3}
_OPS = {">": operator.gt, "<": operator.lt, ">=": operator.ge}
_ROWS = {m: tuple((r.target, tuple((_INDEX[a.force], _OPS[a.op], _INDEX[a.bound]) for a in r.guard))
                  for r in TRANSITIONS if r.source == m) for m in MODES}


def fsm_step(state: FsmState, F_L: float, F_R: float, t: float, options: FsmOptions) -> FsmState:
    """One sample of the FSM: filter the forces (:class:`FsmOptions`), then the first row of
    :data:`TRANSITIONS` leaving ``state.mode`` whose guard holds fires, provided
    ``t - state.since >= options.dwell``; else the mode is kept.

    >>> o = FsmOptions(F_high=80.0, F_low=60.0, dwell=0.0, filter_tau=0.0)
    >>> fsm_step(FsmState("ds", 0.0), 81.0, 19.0, 0.1, o)
    FsmState(mode='lss', since=0.1, F_L=81.0, F_R=19.0, t=0.1)
    >>> fsm_step(FsmState("lss", 0.0), 70.0, 30.0, 0.2, o).mode     # inside the hysteresis band
    'lss'
    """
    tau = options.filter_tau
    if tau > 0 and state.F_L == state.F_L:  # a previous sample exists (not nan)
        a = (t - state.t) / (tau + (t - state.t))
        F_L = state.F_L + a * (F_L - state.F_L)
        F_R = state.F_R + a * (F_R - state.F_R)
    mode, since = state.mode, state.since
    if t - since >= options.dwell:
        v = (F_L, F_R, options.F_high, options.F_low)
        for target, atoms in _ROWS[mode]:
            for i, op, j in atoms:
                if not op(v[i], v[j]):
                    break
            else:
                mode, since = target, t
                break
    return FsmState(mode, since, F_L, F_R, t)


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
    """The reset of a switch, from the embeddings of the two modes (DESIGN §2).

    >>> from hybridwalk.model import load_model
    >>> r = reset_map(load_model("coman"), "rss", "ds")
    >>> r.Rq.shape, (np.round(r.Rq[0], 12) + 0.0).tolist()   # DS ankle: support and swing ankles averaged
    ((3, 6), [0.5, 0.0, 0.0, 0.0, 0.0, -0.5])
    """
    Ea, Eb = model.embedding(source), model.embedding(target)
    Ema, Emb = model.motor_embedding(source), model.motor_embedding(target)
    Eb_pinv = np.linalg.pinv(Eb)
    return ResetMap(source, target, Eb_pinv @ Ea, np.linalg.pinv(Emb) @ Ema,
                    np.eye(Eb.shape[0]) - Eb @ Eb_pinv)


def reset_jump(reset: ResetMap, model: Model, q_a: np.ndarray) -> float:
    """Size of the configuration jump of a reset: || q_phys - E_b q_b ||_2 (rad), the part of
    the physical configuration the target mode does not represent (0 for DS -> SS and SS -> SS)."""
    q_phys = model.embedding(reset.source) @ np.asarray(q_a, dtype=float)
    return float(np.linalg.norm(reset.lost @ q_phys))
