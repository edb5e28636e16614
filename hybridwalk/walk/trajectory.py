"""The reference walk: footsteps, ZMP preview control of the CoM, swing feet, inverse kinematics.

Paper §III.C ("a preview control approach [4] ... computed in an offline manner") and §IV.B
(12 cm steps, about 0.8 Hz). The walk scales with the robot: the step length and the swing
height are the paper's for COMAN's leg (:data:`PAPER_LEG`) times the model's leg (shank + thigh)
over it, the feet are the model's (:func:`hybridwalk.model.feet.foot_geometry`), the CoM height is
the model's own CoM in the standing crouch (a knee bend, an angle), and the timing is the paper's.
The pipeline, all offline:

1. **Footsteps.** The robot starts standing with the feet one step apart (right foot at x = 0,
   left foot at x = L; in the sagittal plane a weight shift needs the feet apart), the CoM midway.
   Each step is a single-support phase on the front foot, T_ss = (1 - f_ds) / f_step, while the
   rear foot swings 2 L forward, then a double-support phase T_ds = f_ds / f_step. The last step
   closes to L / 2 (the CoM decelerates toward the final stance and a full step would land out of
   the leg's reach), and the robot ends standing with the CoM midway between its feet.
2. **ZMP reference** p_ref(t), piecewise linear: on the support ankle in SS, a ramp from one ankle
   to the other in DS, midway between the feet while standing.
3. **Preview control** (Kajita et al. 2003, cart-table model with the CoM at constant height z_c):
   X = [x, x', x''], X_{k+1} = A X_k + B u_k (u the CoM jerk), p_k = C X_k = x - (z_c / g) x''.
   The optimal preview servo (Katayama et al. 1985) on the augmented system x*_k = [p_k; X_k -
   X_{k-1}] with cost sum Qe e_k^2 + R (u_k - u_{k-1})^2 has the gains of the discrete algebraic
   Riccati equation (scipy ``solve_discrete_are``):
       u_k = -G_i sum_{i<=k} (p_i - p_ref,i) - G_x X_k - sum_{j=1..N} G_p(j) p_ref,k+j.
   Between preview samples the jerk is constant, so the CoM is the exact cubic on any finer grid.
4. **Swing foot**: minimum-jerk in x, a smooth bump 64 h tau^3 (1 - tau)^3 in z, flat.
5. **Inverse kinematics** of the planar legs (thigh and shank lengths of the model), trunk upright,
   feet flat, in the IIT sign convention. The hip position is found so that the *model's* whole-
   robot CoM (generated ``com_position``) equals the planned CoM at height z_c (a fixed-point
   iteration); the references are the physical joint angles q_d(t).

References in a mode's own coordinates are q_d,mode = E^+ q_d,phys (:meth:`Walk.reference`). For
the single-support modes E is a signed permutation (E^+ = E^T). **For DS this is the average of
the two legs**: the paper's DS model assumes both legs equal, so its reference is the mean of the
left and right joint references, and the legs' difference is not a reference of the DS controller.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.linalg import solve, solve_discrete_are

from hybridwalk.walk.artifacts import Artifacts
from hybridwalk.errors import OptionError
from hybridwalk.model.modes import OTHER_SIDE, leg_indices
from hybridwalk.model.feet import foot_path, foot_table
from hybridwalk.walk.kinematics import FootGeometry, WorldKinematics

__all__ = ["WalkOptions", "PreviewGains", "preview_gains", "preview_control", "Walk", "plan_walk",
           "scaled_options", "leg_scale", "leg_ik", "minimum_jerk", "PAPER_LEG", "PAPER_STEP_LENGTH",
           "PAPER_SWING_HEIGHT", "PAPER_KNEE_BEND"]

PHASE_INDEX = {"ds": 0, "lss": 1, "rss": 2}

#: The paper's walk (§IV.B) was planned for COMAN's leg, shank 0.201 m + thigh 0.2258 m: 12 cm
#: steps with 4 cm of sole clearance. A model's default step length and swing height are these
#: times its own leg (shank + thigh of its RSS chain) over PAPER_LEG.
PAPER_LEG = 0.201 + 0.2258
PAPER_STEP_LENGTH = 0.12
PAPER_SWING_HEIGHT = 0.04
#: Knee flexion (rad) of the paper walk's standing posture.
PAPER_KNEE_BEND = 0.7


@dataclass(frozen=True)
class WalkOptions:
    """Options of the reference walk (defaults: the paper's walk at about 0.8 Hz, scaled to the
    model's leg and feet by :func:`plan_walk`; None: from the model).

    n_steps         : number of steps (single-support phases); 0 stands still
    step_length     : L (m), distance between consecutive footprints (None: PAPER_STEP_LENGTH
                      times the model's leg over PAPER_LEG)
    step_frequency  : steps per second; one step = one SS plus one DS phase
    ds_fraction     : share of each step spent in double support
    swing_height    : peak sole clearance of the swing foot (m) (None: PAPER_SWING_HEIGHT, scaled so)
    knee_bend       : knee flexion (rad) of the standing posture that sets the CoM height
                      (None: PAPER_KNEE_BEND)
    com_height      : z_c (m) of the cart-table model; None: the model's CoM in that posture
    stand_before, stand_after : standing time (s) before the first weight shift and at the end
    dt              : sample period of the references (s), the controller period
    preview_dt, preview_horizon : preview controller period and preview time (s)
    Qe, R           : weights of the ZMP error and of the jerk increment
    foot            : foot geometry (None: the model's, :func:`hybridwalk.model.feet.foot_geometry`)
    """

    n_steps: int = 7
    step_length: float | None = None
    step_frequency: float = 0.8
    ds_fraction: float = 0.2
    swing_height: float | None = None
    knee_bend: float | None = None
    com_height: float | None = None
    stand_before: float = 1.0
    stand_after: float = 0.5
    dt: float = 0.001
    preview_dt: float = 0.005
    preview_horizon: float = 1.6
    Qe: float = 1.0
    R: float = 1e-6
    foot: FootGeometry | None = None

    def __post_init__(self):
        if not isinstance(self.n_steps, int) or isinstance(self.n_steps, bool) or self.n_steps < 0:
            raise OptionError(f"WalkOptions.n_steps must be an integer >= 0, got {self.n_steps!r}")
        for name in ("step_length", "step_frequency", "swing_height", "knee_bend", "stand_before",
                     "stand_after", "dt", "preview_dt", "preview_horizon", "Qe", "R"):
            v = getattr(self, name)
            if v is None and name in ("step_length", "swing_height", "knee_bend"):
                continue
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise OptionError(f"WalkOptions.{name} must be a finite number >= 0, got {v!r}")
        for name in ("step_frequency", "dt", "preview_dt", "preview_horizon", "R"):
            if not getattr(self, name) > 0:
                raise OptionError(f"WalkOptions.{name} must be > 0, got {getattr(self, name)!r}")
        if not 0 < self.ds_fraction < 1:
            raise OptionError(f"WalkOptions.ds_fraction must be in (0, 1), got {self.ds_fraction!r}")
        if self.com_height is not None and not self.com_height > 0:
            raise OptionError(f"WalkOptions.com_height must be > 0 or None, got {self.com_height!r}")

    @property
    def t_ss(self) -> float:
        return (1 - self.ds_fraction) / self.step_frequency

    @property
    def t_ds(self) -> float:
        return self.ds_fraction / self.step_frequency

    @property
    def duration(self) -> float:
        return self.stand_before + self.t_ds + self.n_steps / self.step_frequency + self.stand_after

    @classmethod
    def for_duration(cls, duration: float, **kwargs) -> WalkOptions:
        """The most steps that fit in ``duration`` seconds with at least ``stand_after`` of standing
        at the end; the final standing time is stretched to fill ``duration`` exactly.

        >>> o = WalkOptions.for_duration(10.0)
        >>> o.n_steps, o.duration
        (6, 10.0)
        """
        probe = cls(n_steps=0, **kwargs)
        if not duration >= probe.duration:
            raise OptionError(f"duration must be at least {probe.duration} s (standing and one weight shift), "
                              f"got {duration!r}")
        n = int(math.floor((duration - probe.duration) * probe.step_frequency + 1e-9))
        walking = cls(n_steps=n, **kwargs)
        kwargs["stand_after"] = probe.stand_after + (duration - walking.duration)
        return cls(n_steps=n, **kwargs)


# ------------------------------------------------------------------------------ preview control


@dataclass(frozen=True)
class PreviewGains:
    """Gains of the ZMP preview servo and the Riccati solution they come from."""

    dt: float
    z_c: float
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    P: np.ndarray       # stabilising solution of the DARE of the augmented system
    Gi: float           # integral gain
    Gx: np.ndarray      # state gain (3,)
    Gp: np.ndarray      # preview gains G_p(1..N)


def preview_gains(dt: float, z_c: float, g: float, horizon: float, Qe: float = 1.0, R: float = 1e-6) -> PreviewGains:
    """Preview gains of the cart-table model (Kajita et al. 2003; Katayama et al. 1985).

    >>> pg = preview_gains(0.005, 0.45, 9.81, 1.6)
    >>> len(pg.Gp), bool(abs(pg.Gp[-1]) < 1e-3 * abs(pg.Gp).max())   # the preview has decayed
    (320, True)
    """
    A = np.array([[1.0, dt, dt * dt / 2], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    B = np.array([[dt ** 3 / 6], [dt * dt / 2], [dt]])
    C = np.array([[1.0, 0.0, -z_c / g]])
    At = np.block([[np.eye(1), C @ A], [np.zeros((3, 1)), A]])
    Bt = np.vstack([C @ B, B])
    Q = np.zeros((4, 4))
    Q[0, 0] = Qe
    Rm = np.array([[R]])
    P = solve_discrete_are(At, Bt, Q, Rm)
    S = Rm + Bt.T @ P @ Bt
    K = solve(S, Bt.T @ P @ At)
    Ac = At - Bt @ K
    It = np.array([[1.0], [0.0], [0.0], [0.0]])
    N = int(round(horizon / dt))
    Gp = np.empty(N)
    X = -Ac.T @ P @ It
    Gp[0] = -K[0, 0]
    for j in range(1, N):
        Gp[j] = solve(S, Bt.T @ X)[0, 0]
        X = Ac.T @ X
    return PreviewGains(dt, z_c, A, B, C, P, float(K[0, 0]), K[0, 1:].copy(), Gp)


def preview_control(gains: PreviewGains, p_ref: np.ndarray, x0: float) -> tuple[np.ndarray, np.ndarray]:
    """Run the preview servo over ``p_ref`` (sampled at gains.dt; padded with its last value for
    the preview) from rest at x0. Returns the states X (K, 3) and jerks u (K,).

    The summed control law assumes zero history (X_-1 = 0, p_ref = 0 before k = 0), so the servo
    runs in coordinates relative to x0 (the model is translation invariant) and starts at rest.
    """
    K, N = len(p_ref), len(gains.Gp)
    rel = np.asarray(p_ref, dtype=float) - x0
    padded = np.concatenate([rel, np.full(N + 1, rel[-1])])
    preview = np.correlate(padded[1:], gains.Gp, mode="valid")[:K]  # sum_j Gp(j) p_ref[k + j]
    X = np.zeros((K, 3))
    u = np.zeros(K)
    x = np.zeros(3)
    integral = 0.0
    A, B, C, Gx, Gi = gains.A, gains.B[:, 0], gains.C[0], gains.Gx, gains.Gi
    for k in range(K):
        X[k] = x
        integral += C @ x - rel[k]
        u[k] = -Gi * integral - Gx @ x - preview[k]
        x = A @ x + B * u[k]
    X[:, 0] += x0
    return X, u


# ------------------------------------------------------------------------------ feet and legs


def minimum_jerk(tau: np.ndarray) -> np.ndarray:
    """s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 on [0, 1] (zero rate and acceleration at the ends)."""
    tau = np.clip(tau, 0.0, 1.0)
    return tau ** 3 * (10 - 15 * tau + 6 * tau * tau)


def leg_ik(hip: np.ndarray, ankle: np.ndarray, thigh: float, shank: float) -> np.ndarray:
    """Physical (ankle, knee, hip) angles of a planar leg, trunk upright and foot flat, IIT signs:
    hip > 0 swings the leg backward, knee > 0 is flexion, ankle > 0 is toe down.

    ankle - hip = thigh u(h) + shank u(h + k) with u(phi) = -(sin phi, cos phi), and the foot is
    flat when h + k + a = 0. Raises OptionError if the ankle is out of reach.

    >>> np.round(leg_ik(np.array([[0.0, 0.5]]), np.array([[0.0, 0.09]]), 0.2258, 0.201), 4)
    array([[-0.2988,  0.564 , -0.2652]])
    """
    d = np.asarray(ankle, dtype=float) - np.asarray(hip, dtype=float)
    r2 = np.sum(d * d, axis=-1)
    c = (r2 - thigh ** 2 - shank ** 2) / (2 * thigh * shank)
    if np.any(c > 1.0) or np.any(c < -1.0):
        k = int(np.argmax(r2))
        raise OptionError(f"walk: an ankle is out of reach of the leg at sample {k} (distance "
                          f"{np.sqrt(r2[k]):.4f} m, leg {thigh + shank:.4f} m); bend the knees more or shorten the steps")
    k = np.arccos(c)
    psi = np.arctan2(-d[..., 0], -d[..., 1])
    h = psi - np.arctan2(shank * np.sin(k), thigh + shank * np.cos(k))
    return np.stack([-(h + k), k, h], axis=-1)


@dataclass(frozen=True)
class Walk:
    """A planned walk sampled every ``options.dt``: world positions (x, z), ZMP and references.

    phases : ((mode, t_start, t_end), ...) the clock schedule of the plan (not the FSM's)
    q      : (K, 6) physical joint references q_d(t) (order of ``model.physical_joints``)
    """

    options: WalkOptions
    t: np.ndarray
    phase: np.ndarray          # (K,) index into ("ds", "lss", "rss") of the planned phase
    phases: tuple[tuple[str, float, float], ...]
    footsteps: tuple[tuple[str, float], ...]   # (foot, ankle x) in the order the feet land
    zmp_ref: np.ndarray
    zmp: np.ndarray            # ZMP of the cart-table model along the planned CoM
    com: np.ndarray            # (K, 2) planned CoM (x, z_c)
    com_model: np.ndarray      # (K, 2) the model's CoM at q (equals com up to the IK tolerance)
    hip: np.ndarray
    ankle_left: np.ndarray
    ankle_right: np.ndarray
    q: np.ndarray
    preview: PreviewGains
    embeddings: dict = field(repr=False)

    def reference(self, mode: str) -> np.ndarray:
        """q_d in a mode's coordinates, (K, n): E^+ q_d,phys (for DS the average of both legs)."""
        return self.q @ np.linalg.pinv(self.embeddings[mode]).T

    def reference_rate(self) -> np.ndarray:
        """q_d'(t) at the samples, (K, 6) physical: the central differences of ``q`` (one-sided at
        the ends, ``numpy.gradient``), the slopes of the cubic Hermite spline through the samples
        that the funnels take as the reference (:mod:`hybridwalk.tubes`), so that a feedforward
        (:func:`hybridwalk.derivation.laws.rate_feedforward`) sees the same q_d' in both."""
        return np.gradient(self.q, self.t, axis=0)


def _schedule(o: WalkOptions) -> tuple[list, list, list, list]:
    """Phases, ZMP knots (t, p), swings (foot, t0, t1, x0, x1) and footsteps of the plan."""
    L = o.step_length
    feet = {"right": 0.0, "left": L}
    phases, knots, swings = [], [(0.0, L / 2)], []
    t = o.stand_before
    knots.append((t, L / 2))
    support = "left"
    if o.n_steps:
        t += o.t_ds
        knots.append((t, feet[support]))
    phases.append(("ds", 0.0, t))
    footsteps = [("right", 0.0), ("left", L)]
    for k in range(o.n_steps):
        swing = OTHER_SIDE[support]
        last = k == o.n_steps - 1
        x1 = feet[support] + (L / 2 if last else L)  # the last step closes to half a step
        swings.append((swing, t, t + o.t_ss, feet[swing], x1))
        phases.append(("lss" if support == "left" else "rss", t, t + o.t_ss))
        t += o.t_ss
        knots.append((t, feet[support]))
        feet[swing] = x1
        footsteps.append((swing, x1))
        target = (feet["left"] + feet["right"]) / 2 if last else x1
        phases.append(("ds", t, t + o.t_ds + (o.stand_after if last else 0.0)))
        t += o.t_ds
        knots.append((t, target))
        support = swing
    if not o.n_steps:
        phases[-1] = ("ds", 0.0, o.duration)
    knots.append((o.duration, knots[-1][1]))
    return phases, knots, swings, footsteps


def plan_walk(artifacts: Artifacts, options: WalkOptions = WalkOptions(), *, ik_tol: float = 1e-9,
              ik_iterations: int = 50) -> Walk:
    """Plan the reference walk of a model (see the module docstring for the method); the
    walk's ``options`` are ``options`` with every None filled in from the model."""
    model = artifacts.model
    kin = WorldKinematics(artifacts, options.foot)
    o = scaled_options(options, kin)
    legs = leg_indices(model)
    g, h0 = model.gravity, o.foot.sole_height

    def joints(hip, a_left, a_right):
        q = np.zeros((len(hip), len(model.physical_joints)))
        for side, ankle in (("left", a_left), ("right", a_right)):
            q[:, list(legs[side])] = leg_ik(hip, ankle, kin.thigh, kin.shank)
        return q

    # CoM height of the standing posture: feet together under the hips, knees bent by knee_bend.
    leg = math.sqrt(kin.thigh ** 2 + kin.shank ** 2 + 2 * kin.thigh * kin.shank * math.cos(o.knee_bend))
    hip0 = np.array([[0.0, h0 + leg]])
    stand = _standing_com(kin, joints, hip0, h0)
    z_c = o.com_height if o.com_height is not None else float(stand[0, 1])
    offset = hip0[0] - stand[0]  # hip minus CoM, the first guess of the iteration

    phases, knots, swings, footsteps = _schedule(o)
    K = int(round(o.duration / o.dt)) + 1
    t = np.arange(K) * o.dt
    kt, kp = np.array(knots).T
    zmp_ref = np.interp(t, kt, kp)

    # preview control at its own period, then the exact cubic CoM on the fine grid
    pg = preview_gains(o.preview_dt, z_c, g, o.preview_horizon, o.Qe, o.R)
    tp = np.arange(int(math.ceil(o.duration / o.preview_dt)) + 1) * o.preview_dt
    X, u = preview_control(pg, np.interp(tp, kt, kp), o.step_length / 2)
    j = np.minimum((t / o.preview_dt + 1e-9).astype(int), len(tp) - 1)
    tau = t - tp[j]
    x = X[j, 0] + X[j, 1] * tau + X[j, 2] * tau ** 2 / 2 + u[j] * tau ** 3 / 6
    acc = X[j, 2] + u[j] * tau
    com = np.stack([x, np.full(K, z_c)], axis=1)
    zmp = x - z_c / g * acc

    # feet: flat, ankles at sole height, swinging feet on min-jerk / bump profiles
    ankles = {"right": np.tile([0.0, h0], (K, 1)), "left": np.tile([o.step_length, h0], (K, 1))}
    phase = np.zeros(K, dtype=int)
    for mode, t0, t1 in phases:
        phase[(t >= t0 - 1e-12) & (t < t1 - 1e-12)] = PHASE_INDEX[mode]
    phase[-1] = PHASE_INDEX[phases[-1][0]]
    for foot, t0, t1, x0, x1 in swings:
        after = t >= t1
        inside = (t > t0) & ~after
        tau_s = (t[inside] - t0) / (t1 - t0)
        a = ankles[foot]
        a[inside, 0] = x0 + (x1 - x0) * minimum_jerk(tau_s)
        a[inside, 1] = h0 + o.swing_height * 64 * tau_s ** 3 * (1 - tau_s) ** 3
        a[after, 0] = x1

    # hips such that the model's CoM is the planned one (fixed point, gain from the standing pose)
    hip = com + offset
    gain = _com_gain(kin, joints, hip0, h0)
    for _ in range(ik_iterations):
        q = joints(hip, ankles["left"], ankles["right"])
        com_model = kin.evaluate(q, "right", ankles["right"])["com"]
        err = com - com_model
        if np.abs(err).max() < ik_tol:
            break
        hip = hip + err / gain
    else:
        raise OptionError(f"walk: the CoM inverse kinematics did not converge (error {np.abs(err).max():.2e} m)")

    embeddings = {m: model.embedding(m) for m in model.mode_names}
    _check_limits(model, q, t, embeddings)
    return Walk(o, t, phase, tuple(phases), tuple(footsteps), zmp_ref, zmp, com, com_model, hip,
                ankles["left"], ankles["right"], q, pg, embeddings)


def leg_scale(model) -> float:
    """The model's leg (shank + thigh: the lengths of its RSS chain's first two links) over
    :data:`PAPER_LEG`; exactly 1 for COMAN."""
    rss = model.mode("rss")
    return (rss.links[0].length + rss.links[1].length) / PAPER_LEG


def scaled_options(options: WalkOptions, kin: WorldKinematics) -> WalkOptions:
    """``options`` with the model's values for every None: the robot's own walk defaults from its
    foot table (:class:`hybridwalk.model.feet.FootTable`) where it gives them, else the paper's
    step length and swing height times :func:`leg_scale` and the paper's knee bend; the foot
    the model's."""
    scale = leg_scale(kin.model)
    own = foot_table(kin.model).walk if foot_path(kin.model) is not None else {}
    paper = {"step_length": PAPER_STEP_LENGTH * scale, "swing_height": PAPER_SWING_HEIGHT * scale,
             "knee_bend": PAPER_KNEE_BEND}
    return replace(options, foot=kin.foot, **{name: own.get(name, value) for name, value in paper.items()
                                              if getattr(options, name) is None})


def _standing_com(kin: WorldKinematics, joints, hip: np.ndarray, h0: float) -> np.ndarray:
    """The model's CoM (1, 2) with the hip at ``hip`` (1, 2) and both ankles at (0, h0)."""
    feet = np.array([[0.0, h0]])
    return kin.evaluate(joints(hip, feet, feet), "right", feet[0])["com"]


def _com_gain(kin: WorldKinematics, joints, hip0: np.ndarray, h0: float) -> np.ndarray:
    """d CoM / d hip (x and z separately) at the standing posture, by central differences."""
    gain = np.empty(2)
    for i in range(2):
        e = np.zeros((1, 2))
        e[0, i] = 1e-5
        hi, lo = (_standing_com(kin, joints, hip0 + s * e, h0)[0, i] for s in (1, -1))
        gain[i] = (hi - lo) / 2e-5
    return gain


def _check_limits(model, q: np.ndarray, t: np.ndarray, embeddings: dict) -> None:
    for mode in ("lss", "rss"):
        qm = q @ embeddings[mode]  # E^T q_phys
        lim = model.mode(mode).limits
        bad = np.argwhere((qm < lim[:, 0]) | (qm > lim[:, 1]))
        if len(bad):
            k, i = bad[0]
            joint = model.mode(mode).links[i].joint
            raise OptionError(f"walk: {mode} joint {joint} = {qm[k, i]:.4f} rad at t = {t[k]:.3f} s is outside "
                              f"its limits [{lim[i, 0]}, {lim[i, 1]}]")
