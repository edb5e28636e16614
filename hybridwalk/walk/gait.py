"""The walk's phase timing: what the switched certificates are read against.

The default walk is planned by :mod:`hybridwalk.walk.trajectory` (:func:`planned_gait`) and
simulated by :mod:`hybridwalk.walk.sim` (:func:`walk_gait`, which also records the envelope of q and
q_d per mode, the box of a second, tighter gravity LDI). The result, :class:`GaitTiming`, is plain
data; the switched certificate (:mod:`hybridwalk.switched.certificate`) takes it as an argument.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hybridwalk.errors import InfeasibleError
from hybridwalk.model.chain import Model
from hybridwalk.model.gains import Gains
from hybridwalk.model.modes import MODES, double_support_modes, pseudo_inverse
from hybridwalk.model.postures import WALKING_POSTURE, nominal_postures
from hybridwalk.walk.trajectory import WalkOptions

__all__ = ["GaitTiming", "planned_gait", "default_walk", "walk_gait", "mode_ranges", "completed_stays"]


@dataclass(frozen=True)
class GaitTiming:
    """The phase durations a switched certificate is read against: the shortest stay (s) in each
    mode of the default walk as the trajectory generator plans it and, when the walk was
    simulated, as the closed loop's FSM actually switched it.

    planned   : mode -> shortest planned stay (:class:`hybridwalk.walk.trajectory.WalkOptions`: single
                support t_ss, double support t_ds between steps)
    simulated : mode -> shortest completed stay of the simulated walk (the last stretch, cut by the
                end of the run, is not a completed stay), or None when it was not simulated
    source    : how the figures were obtained (recorded in certificate.json)
    envelope  : mode -> (j, 2) per-joint range (rad, mode coordinates) of q and q_d over the
                simulated samples in that mode, with the crouch the error dynamics are built at:
                the smallest box the walk's gravity LDI must cover
    visited   : mode -> (j, 2) per-joint range (rad, mode coordinates) of q and q_d over the
                simulated samples in that mode alone (no crouch): where the walk goes, the box of
                the per-mode theorems' walk reading (:func:`hybridwalk.per_mode.modes.walk_box`)
    """

    planned: dict[str, float]
    simulated: dict[str, float] | None
    source: str
    envelope: dict[str, np.ndarray] | None = None
    visited: dict[str, np.ndarray] | None = None

    def shortest(self) -> dict[str, float]:
        """Per mode, the shorter of the planned and the simulated stay: what a certificate must cover."""
        if self.simulated is None:
            return dict(self.planned)
        return {m: min(t, self.simulated.get(m, t)) for m, t in self.planned.items()}


def planned_gait(model: Model, walk: WalkOptions | None = None) -> dict[str, float]:
    """The shortest planned stay per mode of a walk (default: the trajectory generator's default
    gait): double support t_ds, single support t_ss (the standing phases at the start and the end
    are longer).

    >>> from hybridwalk.model.chain import load_model
    >>> planned_gait(load_model("coman"))
    {'rss': 1.0, 'lss': 1.0, 'ds': 0.25}
    """
    o = walk if walk is not None else WalkOptions()
    ds = double_support_modes(model)
    return {m: float(o.t_ds if m in ds else o.t_ss) for m in model.mode_names}


def default_walk(artifacts, duration: float = 10.0):
    """The default walk of ``duration`` seconds (:meth:`WalkOptions.for_duration`, what
    ``hybridwalk simulate`` runs), planned on the generated functions in ``artifacts``."""
    from hybridwalk.walk.trajectory import plan_walk

    return plan_walk(artifacts, WalkOptions.for_duration(duration))


def walk_gait(artifacts, gains: Gains, *, walk=None) -> GaitTiming:
    """Simulate ``walk`` (default: :func:`default_walk`) with ``gains`` and read its timing (the
    generated functions in ``artifacts``, :func:`hybridwalk.walk.artifacts.open_artifacts`; CasADi's VM,
    no compiler needed). Pass the same planned walk to judge several gain sets. Deterministic."""
    from hybridwalk.walk.sim import simulate

    model = artifacts.model
    walk = default_walk(artifacts) if walk is None else walk
    options = walk.options
    result = simulate(artifacts, gains, walk)
    if result.status != "completed":
        raise InfeasibleError(f"the default walk does not complete with these gains: {result.message}")
    n = len(model.physical_joints)
    visited = mode_ranges(model, result.mode, result.x[:, :n], result.q_d)
    envelope = {}
    for m, box in visited.items():
        crouch = nominal_postures(model, m)[WALKING_POSTURE]
        envelope[m] = np.column_stack([np.minimum(box[:, 0], crouch), np.maximum(box[:, 1], crouch)])
    return GaitTiming(planned_gait(model, options), completed_stays(result.segments()),
                      f"planned: hybridwalk.walk.trajectory.WalkOptions() (t_ss {options.t_ss:g} s, t_ds {options.t_ds:g} s); "
                      f"simulated: hybridwalk.walk.sim, default walk of {options.duration:g} s ({options.n_steps} steps), "
                      "shortest completed stay per mode", envelope, visited)


def mode_ranges(model: Model, mode: np.ndarray, q_phys: np.ndarray, q_d: np.ndarray) -> dict[str, np.ndarray]:
    """Per mode of the run, the (j, 2) range of q and q_d (K, physical order) over the samples
    whose mode (``mode``: index into MODES per sample) it is, in that mode's coordinates
    (q_mode = E^+ q_phys; in DS the legs' average): where a walk goes, :attr:`GaitTiming.visited`
    (the chain walk's here, the physical walk's in :func:`hybridwalk.walk.closed_loop.visited_ranges`)."""
    out = {}
    for k, m in enumerate(MODES):
        sel = mode == k
        if m in model.mode_names and sel.any():
            Ep = pseudo_inverse(model.embedding(m))
            q = np.vstack([q_phys[sel] @ Ep.T, q_d[sel] @ Ep.T])
            out[m] = np.column_stack([q.min(axis=0), q.max(axis=0)])
    return out


def completed_stays(segments: list[tuple[str, float, float]]) -> dict[str, float]:
    """Shortest completed stay per mode from (mode, start, end) stretches of a run
    (:meth:`hybridwalk.walk.sim.SimResult.segments`); the last stretch is cut by the end of the run.

    >>> completed_stays([("ds", 0.0, 1.2), ("rss", 1.2, 2.3), ("ds", 2.3, 2.5), ("lss", 2.5, 2.6)])
    {'ds': 0.2, 'rss': 1.1}
    """
    out: dict[str, float] = {}
    for m, a, b in segments[:-1]:
        out[m] = min(out.get(m, np.inf), round(b - a, 9))
    return out
