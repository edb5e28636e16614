"""The foot-force finite state machine of the walk (paper §III.C, Fig. 2), sample by sample.

The transition table (the guards) is data in :mod:`hybridwalk.model.modes` (:data:`TRANSITIONS`);
this module runs it: the force filter, the minimum dwell, and the first matching row.
"""

from __future__ import annotations

import math
import operator
from dataclasses import dataclass
from typing import NamedTuple

from hybridwalk.errors import OptionError
from hybridwalk.model.modes import MODES, TRANSITIONS

__all__ = ["FsmOptions", "FsmState", "fsm_step"]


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
