"""Stage 9: the physical plants started inside a certified funnel (issue 14), a simulation beside the proof.

:func:`hybridwalk.tubes.simulate_in_funnel` runs the funnel's own model (the support foot held).
Here the same start states (:func:`hybridwalk.tubes.funnel_starts`) are given to a physical plant
(:class:`hybridwalk.walk.physical.PhysicalPlant`: the floating biped on the ground,
hybridwalk's rigid-contact plant :class:`hybridwalk.walk.rigid_plant.RigidContactPlant` or MuJoCo
:class:`hybridwalk.walk.mujoco_plant.MujocoPlant`), driven by the walk's own controller
(:class:`hybridwalk.walk.controller.ControllerRuntime`: the FSM and the generated PDD law with
gravity compensation at the reference, eqs. (7)-(8), the voltage recomputed from the plant's sensed
state at every 1 ms sample and held), and compared with the funnel at its window nodes.

**The state maps** (:func:`floating_state`, :func:`mode_state`). A mode state y = (q, delta, q',
delta') of the pinned chain (support foot held, :mod:`hybridwalk.tube.closed_loop`) is the floating
biped with the physical joints q_phys = E q, the motors theta = E_m (S q + delta) (and the rates
alike), the base (x, z, pitch) placed so that the support foot is flat with its ankle at
(``ankle_x``, sole height) and moving so that the foot is at rest: (x', z', pitch') = -J_b^-1 J_j
q_phys', J the support foot frame's Jacobian (:meth:`hybridwalk.walk.contact.ContactDynamics.site_values`)
split into its base and joint columns. The swing foot is wherever the joints put it (in the air in
mid single support). The way back is what the controller senses: q = E^+ q_phys, theta_mode =
E_m^+ theta (exact for COMAN's signed permutations: the round trip is the identity to rounding).
On a sticking flat foot the rigid plant's joint dynamics are the pinned chain's (the foot frame
held by its three constraints), so its solutions are the model's up to integration error; MuJoCo's
soft contact lets the foot sink and turn, which the model does not have. MuJoCo runs twice: as the
walks run it (the contacts' time constant 12.5 ms, 1 ms steps) and with :data:`MUJOCO_STIFF`'s
stiff contact (1 ms, 0.1 ms steps), the limit the held foot stands for.

On MuJoCo a sole touching the floor at exactly zero distance is not a contact (MuJoCo reports
contacts at distance < 0), so the support foot is placed :data:`MUJOCO_SINK` = 1 nm below it: the
contact is there from the first step, carrying (by MuJoCo's soft constraint) most of the held
foot's reaction (at one start state of COMAN's committed funnel 196 N, the rigid plant's 211 N);
the foot then sinks into the floor as its soft contact needs (about 0.2 mm in 20 ms there).

What is compared: at each observed window node, |q_i - q_nom,i| / (the proved half-width of the
window ending there), the worst over the runs; which runs saw a contact event (at a sample, on
either plant: the support foot not flat or slipping, the swing foot touching; on the rigid plant
also its logged contact changes: lift-off, rotation about an edge, slip, touchdown), an FSM switch
or a saturated voltage, any of which leaves the funnel's model; and how far the support foot
moved (sink, tilt, slide).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hybridwalk.errors import ArtifactError, OptionError
from hybridwalk.model.biped import SIDES, site_index
from hybridwalk.model.chain import Model
from hybridwalk.model.gains import Gains, ModeGains
from hybridwalk.model.modes import OTHER_SIDE, SUPPORT
from hybridwalk.tube.closed_loop import from_deflections
from hybridwalk.tubes import TUBE_FILE, funnel_starts, recheck_funnel
from hybridwalk.walk.physical import CONTACT_STATES, FOOT_FIELDS, sampler, split_state, state_size

__all__ = ["PlantFunnelRun", "floating_state", "mode_state", "plant_in_funnel", "funnel_plants", "with_plants",
           "report_tube_record", "MUJOCO_SINK", "MUJOCO_STIFF", "PLANTS"]

#: m: MuJoCo's support foot starts this far below the floor (module docstring).
MUJOCO_SINK = 1e-9
#: The plants :func:`funnel_plants` runs (the keys of its result): hybridwalk's rigid plant, MuJoCo
#: as the walks run it, and MuJoCo with :data:`MUJOCO_STIFF`'s contact.
PLANTS = ("rigid", "mujoco", "mujoco_stiff")
#: MuJoCo with a stiff contact: the soles' and the floor's solref time constant 1 ms (the walks':
#: the soles' 5 ms averaged with the floor's default 20 ms, 12.5 ms) and a 0.1 ms step (two steps
#: per time constant at least: MuJoCo's stability rule), so that the support foot sinks and turns
#: far less, the limit the funnel's model (the foot held) stands for.
MUJOCO_STIFF = dict(timestep=1e-4, contact_timeconst=1e-3, floor_timeconst=1e-3)
_FOOT_FRAME = ("ankle_x", "ankle_z", "foot_angle")


@dataclass(frozen=True)
class PlantFunnelRun:
    """What :func:`plant_in_funnel` measured: ``count`` runs, observed every ``every`` windows at
    the nodes ``t`` (s); per joint the worst ratio |q_i - q_nom,i| / half-width over the runs and
    nodes (``worst``, (n,)) and per node the worst distance |q_i - q_nom,i| (``distance``, (nodes,
    n), rad); ``events``: event name -> number of runs that had it (module docstring); the support
    foot's largest sink below the sole height, |tilt| (rad) and |slide| along x (m) over the runs."""

    plant: str
    count: int
    every: int
    t: np.ndarray
    worst: np.ndarray
    distance: np.ndarray
    events: dict[str, int] = field(default_factory=dict)
    sink_max: float = 0.0
    tilt_max: float = 0.0
    slide_max: float = 0.0

    def record(self) -> dict[str, Any]:
        """The plain numbers (JSON), for the report."""
        return {"plant": self.plant, "count": self.count, "every": self.every, "t": self.t.tolist(),
                "worst": self.worst.tolist(), "distance": self.distance.tolist(), "events": dict(self.events),
                "sink_max": self.sink_max, "tilt_max": self.tilt_max, "slide_max": self.slide_max}


def floating_state(dynamics, model: Model, mode: str, y: np.ndarray, ankle_x: float = 0.0
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(q, q', theta, theta') of the floating biped (``dynamics``: a
    :class:`hybridwalk.walk.contact.ContactDynamics`) at the mode state y of the single-support
    ``mode`` (module docstring): the support foot flat, its ankle at (``ankle_x``, sole height),
    at rest."""
    E, Em, S = model.embedding(mode), model.motor_embedding(mode), np.asarray(model.mode(mode).S, float)
    side = SUPPORT[mode]
    n, m = E.shape[1], Em.shape[1]
    q, theta, dq, dtheta = np.split(from_deflections(y, S), np.cumsum([n, m, n]))
    qf = np.concatenate([np.zeros(3), E @ q])
    qf[2] = -dynamics.sites(qf)[site_index(side, "foot_angle")]     # the foot angle is the sum of pitch and joints
    s = dynamics.sites(qf)
    qf[0] = ankle_x - s[site_index(side, "ankle_x")]
    qf[1] = dynamics.biped.foot.sole_height - s[site_index(side, "ankle_z")]
    J = dynamics.site_values(qf, np.zeros(len(qf)))[1][[site_index(side, k) for k in _FOOT_FRAME]]
    dq_phys = E @ dq
    dqf = np.concatenate([-np.linalg.solve(J[:, :3], J[:, 3:] @ dq_phys), dq_phys])
    return qf, dqf, Em @ theta, Em @ dtheta


def mode_state(model: Model, mode: str, q: np.ndarray, dq: np.ndarray, theta: np.ndarray, dtheta: np.ndarray
               ) -> np.ndarray:
    """The mode states y = (q, delta, q', delta') the controller of ``mode`` senses at floating
    biped states (q (..., 9), q', theta (..., 6), theta'): q_mode = E^+ q_phys, theta_mode = E_m^+
    theta; shape (..., dim)."""
    Ep, Emp = np.linalg.pinv(model.embedding(mode)), np.linalg.pinv(model.motor_embedding(mode))
    S = np.asarray(model.mode(mode).S, float)
    qm, dqm = q[..., 3:] @ Ep.T, dq[..., 3:] @ Ep.T
    return np.concatenate([qm, theta @ Emp.T - qm @ S.T, dqm, dtheta @ Emp.T - dqm @ S.T], axis=-1)


def _contact_events(plant, feet: np.ndarray, support: str, logged: int) -> set[str]:
    """The events of a run that leave the held-foot model: the support foot not flat or slipping,
    the swing foot touching (from the samples' feet rows (nodes, 2, :data:`FOOT_FIELDS`): both
    plants), and the rigid plant's contact changes and unresolved contact problems logged since the
    start (its ``events`` after the first ``logged``, its ``violations``)."""
    out = {e.event for e in getattr(plant, "events", [])[logged:]} | {e.event for e in getattr(plant, "violations", [])}
    i, state, slipping = SIDES.index(support), FOOT_FIELDS.index("state"), FOOT_FIELDS.index("slipping")
    out |= {f"support_{CONTACT_STATES[int(c)]}" for c in feet[:, i, state] if CONTACT_STATES[int(c)] != "flat"}
    if np.any(feet[:, i, slipping]):
        out.add("support_slipping")
    if np.any(feet[:, SIDES.index(OTHER_SIDE[support]), state] != CONTACT_STATES.index("air")):
        out.add("swing_touching")
    return out


def plant_in_funnel(record: dict[str, Any], model: Model, gains: Gains, artifacts, plant, dynamics, *,
                    name: str = "", count: int = 200, seed: int = 0, every: int = 1, ankle_x: float = 0.0,
                    sink: float = 0.0) -> PlantFunnelRun:
    """Run the physical ``plant`` from ``count`` start states of a certified record
    (:func:`hybridwalk.tubes.funnel_starts`, the same as :func:`hybridwalk.tubes.simulate_in_funnel`'s
    for the same ``seed``) over its stretch, with the walk's controller runtime (``gains``, all
    modes: its FSM could switch; the 100 V clamp, :data:`hybridwalk.model.drives.SIMULATOR_CLAMP_V`:
    the funnel's law is unsaturated and a saturated sample is reported), observed every ``every``
    windows (the plant stepped that long with the voltage held; it must divide the windows per
    sample); ``dynamics``: the floating biped's :class:`hybridwalk.walk.contact.ContactDynamics`
    (the state maps' kinematics); the support foot's ankle at ``ankle_x``, ``sink`` m below the
    sole height (:data:`MUJOCO_SINK` on MuJoCo). The record's reference and start time; the FSM's
    mode entered ``options.at`` s before the stretch (as in the walk). The plant is read and the
    runtime fed as :func:`hybridwalk.walk.closed_loop.simulate_physical` does."""
    from hybridwalk.walk.controller import ControllerRuntime
    from hybridwalk.walk.fsm import FsmOptions

    st = funnel_starts(record, model, gains.mode(record["mode"]), count=count, seed=seed)
    o, nominal, samples = st.options, st.nominal, st.samples
    if samples is None:
        raise ValueError("plant_in_funnel: the record's law is continuous; a plant runs the sampled controller")
    per_sample = int(np.diff(np.flatnonzero(samples)).min())
    if every < 1 or per_sample % every:
        raise ValueError(f"plant_in_funnel: every = {every} must divide the {per_sample} windows per sample")
    mode, side = o.mode, SUPPORT[o.mode]
    E = model.embedding(mode)
    n = E.shape[1]
    biped = plant.biped
    n_q, n_j = biped.n_q, len(biped.joints)
    xbuf = np.zeros(4 * n_j)
    runtime = ControllerRuntime(artifacts, gains, FsmOptions.from_weight(biped.mass * biped.gravity), initial_mode=mode,
                                state_buffer=xbuf, feedforward=o.feedforward)
    to_runtime = np.r_[3:n_q + n_j, n_q + n_j + 3:state_size(biped)]   # [q_phys; theta; q_phys'; theta']
    sample_into = sampler(plant)
    K = len(nominal.t) - 1
    nodes = np.arange(every, K + 1, every)
    states, feet = np.zeros((len(nodes) + 1, state_size(biped))), np.zeros((len(nodes) + 1, 2, len(FOOT_FIELDS)))
    distance = np.zeros((len(nodes), n))
    worst = np.zeros(n)
    events: dict[str, int] = {}
    sink_max = tilt_max = slide_max = 0.0
    frame = [site_index(side, k) for k in _FOOT_FRAME]
    t0, sole, h = float(nominal.t[0]), biped.foot.sole_height, every * float(np.diff(nominal.t).min())
    for j in range(count):
        qf, dqf, theta, dtheta = floating_state(dynamics, model, mode, st.y[:, j], ankle_x)
        qf[1] -= sink
        plant.reset(qf, dqf, theta, dtheta, t0)
        runtime.reset(mode, t0 - o.at)
        logged = len(getattr(plant, "events", []))                  # the start's own touchdowns
        seen: set[str] = set()
        t = sample_into(states[0], feet[0])
        for i, k in enumerate(nodes):
            if samples[k - every]:                                  # a control instant: the voltage from the sensed state
                states[i].take(to_runtime, out=xbuf)
                q_d, dq_d = st.reference_at(k - every, rate=True)
                runtime.inputs[0][:], runtime.reference_rate[:] = E @ q_d, E @ dq_d
                if runtime.update(t, feet[i, 0, 1], feet[i, 1, 1]):  # the feet's F_z
                    seen.add(f"fsm_{runtime.mode}")
                if np.any(runtime.u != runtime.u_raw):
                    seen.add("saturated")
            plant.step(runtime.u, h)
            t = sample_into(states[i + 1], feet[i + 1])
            if abs(t - nominal.t[k]) > 1e-9:
                raise ValueError(f"plant_in_funnel: the plant is at {t} s, the node at {nominal.t[k]} s "
                                 f"(its step does not divide {every} windows)")
        q, th, dq, dth = split_state(states[1:], n_q)
        dev = np.abs(mode_state(model, mode, q, dq, th, dth)[:, :n] - nominal.x[nodes][:, :n])
        distance = np.maximum(distance, dev)
        worst = np.maximum(worst, (dev / st.half_widths[nodes - 1]).max(axis=0))
        seen |= _contact_events(plant, feet[1:], side, logged)
        foot = np.array([dynamics.sites(x[:n_q])[frame] for x in states[1:]])
        sink_max = max(sink_max, float((sole - foot[:, 1]).max()))
        tilt_max, slide_max = max(tilt_max, float(np.abs(foot[:, 2]).max())), max(slide_max, float(np.abs(foot[:, 0] - ankle_x).max()))
        for e in seen:
            events[e] = events.get(e, 0) + 1
    return PlantFunnelRun(name, count, every, nominal.t[nodes], worst, distance, dict(sorted(events.items())),
                          sink_max, tilt_max, slide_max)


def funnel_plants(record: dict[str, Any], model: Model, gains: Gains, artifacts, *, rigid_count: int = 20,
                  mujoco_count: int = 200, seed: int = 0) -> dict[str, dict[str, Any]]:
    """:func:`plant_in_funnel` on both physical plants, as the report runs it, as plain records
    (:meth:`PlantFunnelRun.record` with ``verdict`` "numerical": a simulation; "not_run" with a
    ``message`` when the plant is not available, MuJoCo not installed): hybridwalk's rigid plant (its
    RK4 substep one window, so every window node is observed; not compiled) and MuJoCo as the walk
    runs it (:class:`hybridwalk.walk.mjcf.MjcfOptions`: one 1 ms step per sample, so only the 1 ms
    sample nodes are observed) and MuJoCo with :data:`MUJOCO_STIFF`'s contact (a 0.1 ms step: every
    window node), ``rigid_count`` and ``mujoco_count`` runs (rigid: about 0.1 s each, MuJoCo: a few
    ms), the support ankle where the chain walk's is at the start (the default
    walk's plan). Keys as :data:`PLANTS`."""
    from hybridwalk.derivation.floating import floating_functions
    from hybridwalk.model.biped import planar_biped
    from hybridwalk.walk.contact import ContactDynamics
    from hybridwalk.walk.gait import default_walk
    from hybridwalk.walk.mjcf import MjcfOptions
    from hybridwalk.walk.mujoco_plant import MujocoPlant
    from hybridwalk.walk.rigid_plant import RigidContactPlant, RigidPlantOptions

    walk = default_walk(artifacts)                                  # the chain walk's support ankle at the start
    ankle = walk.ankle_right if SUPPORT[record["mode"]] == "right" else walk.ankle_left
    ankle_x = float(ankle[int(np.searchsorted(walk.t, float(record["t0"]) - 1e-9)), 0])
    biped = planar_biped(model)
    functions = floating_functions(biped)
    dynamics = ContactDynamics(functions)
    window = float(np.diff(np.asarray(record["check"]["t"], float)).min())
    per_ms = int(record["options"]["per_ms"])
    rigid = RigidContactPlant(functions, RigidPlantOptions(substep=round(window, 12)))
    out = {"rigid": plant_in_funnel(record, model, gains, artifacts, rigid, dynamics, name="rigid", count=rigid_count,
                                    seed=seed, ankle_x=ankle_x).record() | {"verdict": "numerical"}}
    for key, options in (("mujoco", MjcfOptions()), ("mujoco_stiff", MjcfOptions(**MUJOCO_STIFF))):
        try:
            mujoco = MujocoPlant(biped, options)
        except OptionError as exc:                                  # MuJoCo not installed
            out[key] = {"plant": key, "verdict": "not_run", "message": str(exc)}
            continue
        every = int(round(mujoco.timestep / window))
        if every < 1 or per_ms % every:
            every = per_ms
        out[key] = plant_in_funnel(record, model, gains, artifacts, mujoco, dynamics, name=key, count=mujoco_count,
                                   seed=seed, every=every, ankle_x=ankle_x, sink=MUJOCO_SINK).record() | {
                                       "verdict": "numerical"}
    return out


def with_plants(record: dict[str, Any], model: Model, gains: dict[str, ModeGains], artifacts) -> dict[str, Any]:
    """A re-checked tube.json record for the report: a certified one with ``plants``, the
    :func:`funnel_plants` records with the gains ``gains`` (mode -> :class:`ModeGains`, the
    certificate's; seeded, about 5 s on COMAN), else the record as it is (tube.json is not changed)."""
    if record.get("verdict") != "certified":
        return record
    return record | {"plants": funnel_plants(record, model, Gains(model.name, dict(gains), {}, "the certificate's"),
                                             artifacts)}


def report_tube_record(folder: Path, model: Model, cert: dict[str, Any]) -> dict[str, Any] | None:
    """The report's funnel: tube.json beside the certificate, re-checked against the certificate's
    gains (:func:`hybridwalk.tubes.recheck_funnel`), or None when there is none; a record that does
    not follow is an :class:`hybridwalk.errors.ArtifactError`; a certified one with ``plants``
    (:func:`with_plants`)."""
    from hybridwalk.report.recheck import load_json_record
    from hybridwalk.tube_gains import mode_gains
    from hybridwalk.walk.artifacts import open_artifacts

    path = folder / TUBE_FILE
    if not path.is_file():
        return None
    record = load_json_record(path)
    mode = record.get("mode") if isinstance(record.get("mode"), str) else ""
    if mode not in cert["modes"]:
        raise ArtifactError(f"{path}: not a record `hybridwalk tube` wrote for {model.name}; run it again")
    if model.mode(mode).n_drives != len(model.mode(mode).links):
        raise ArtifactError(f"{path}: a double-support funnel; the report's funnel section is about a single "
                            "support (write the DS record to another --out)")
    gains, artifacts = {m: mode_gains(r["gains"]) for m, r in cert["modes"].items()}, open_artifacts(model)
    why = recheck_funnel(record, model, gains[mode], artifacts, workers=min(2, os.cpu_count() or 1))
    if why:
        raise ArtifactError(f"{path}: {why} (for the certificate's gains); run `hybridwalk tube` again")
    return with_plants(record, model, gains, artifacts)
