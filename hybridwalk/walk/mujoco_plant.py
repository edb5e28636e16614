"""MuJoCo as a physical plant of the walk (:class:`~hybridwalk.walk.physical.PhysicalPlant`).

The robot is the MJCF of :func:`hybridwalk.walk.mjcf.biped_mjcf`; MuJoCo integrates it with its own
soft contact model (no welded feet, no formula for the forces). The plant maps MuJoCo's state to
the biped's coordinates by joint name: q = [x, z, pitch, q_phys] from the root and link hinges,
theta from the rotor hinges (physical joint order).

The ground reaction on each foot (:meth:`MujocoPlant.sample`) is the sum over MuJoCo's active
contacts of that foot's heel and toe spheres: ``mj_contactForce`` gives each contact's force in
its contact frame (normal first), rotated to the world with the contact frame and signed so that
it acts on the robot; F_x, F_z are the sums, the centre of pressure is the x of the contact
points weighted by their normal forces (nan without load). The contact state says which sole
points carry load: both "flat", only the heel "heel", only the toe "toe", none "air". A foot is
``slipping`` when its friction force is at the cone, |F_t| >= (1 - 1e-6) mu F_n at a loaded
contact.
"""

from __future__ import annotations

import math

import numpy as np

from hybridwalk.errors import OptionError
from hybridwalk.model.biped import SIDES, PlanarBiped
from hybridwalk.walk.mjcf import MjcfOptions, biped_mjcf, rotor_name, sole_geom_name
from hybridwalk.walk.physical import CONTACT_STATES, FOOT_FIELDS, PlantSample, sample_of

__all__ = ["MujocoPlant", "import_mujoco"]

#: A contact carries load when its normal force exceeds this (N).
LOADED_N = 1e-6
_SLIP = 1.0 - 1e-6
#: (heel loaded, toe loaded) -> index of the contact state in CONTACT_STATES
_STATE_INDEX = {(True, True): CONTACT_STATES.index("flat"), (True, False): CONTACT_STATES.index("heel"),
                (False, True): CONTACT_STATES.index("toe"), (False, False): CONTACT_STATES.index("air")}


def import_mujoco():
    """The ``mujoco`` module, or an :class:`OptionError` saying how to install it."""
    try:
        import mujoco
    except ImportError as e:  # pragma: no cover - the test environment has it
        raise OptionError(f"the MuJoCo plant needs the Python package mujoco (pip install mujoco==4.1.0): {e}") from None
    return mujoco


class MujocoPlant:
    """The biped on MuJoCo (see the module docstring). ``model`` and ``data`` are MuJoCo's."""

    def __init__(self, biped: PlanarBiped, options: MjcfOptions = MjcfOptions()):
        mj = import_mujoco()
        self._mj = mj
        self.biped, self.options = biped, options
        self.mjcf = biped_mjcf(biped, options)
        self.model = mj.MjModel.from_xml_string(self.mjcf)
        self.data = mj.MjData(self.model)
        m = self.model

        def joint(name: str) -> int:
            return mj.mj_name2id(m, mj.mjtObj.mjOBJ_JOINT, name)
        links = [joint(n) for n in biped.coordinate_names]
        rotors = [joint(rotor_name(j)) for j in biped.joints]
        self._qpos = np.array([m.jnt_qposadr[i] for i in links])
        self._qvel = np.array([m.jnt_dofadr[i] for i in links])
        self._rpos = np.array([m.jnt_qposadr[i] for i in rotors])
        self._rvel = np.array([m.jnt_dofadr[i] for i in rotors])
        self._pos_index = np.concatenate([self._qpos, self._rpos])   # [q; theta] out of qpos
        self._vel_index = np.concatenate([self._qvel, self._rvel])
        self._elliptic = options.cone == "elliptic"
        self._nq = biped.n_q
        self._n_state = len(self._pos_index)    # n_q + n_joints
        self._ctrl = np.array([mj.mj_name2id(m, mj.mjtObj.mjOBJ_ACTUATOR, rotor_name(j)) for j in biped.joints])
        # geom id -> (foot: 0 left / 1 right, sole point: 0 heel / 1 toe), None for other geoms
        self._sole: list[tuple[int, int] | None] = [None] * m.ngeom
        for k, side in enumerate(SIDES):
            for p, point in enumerate(("heel", "toe")):
                self._sole[mj.mj_name2id(m, mj.mjtObj.mjOBJ_GEOM, sole_geom_name(biped.foot_body(side), point))] = (k, p)
        self._force = np.zeros(6)
        # views of MjData's fixed arrays (its buffer is allocated once; mj_resetData keeps it)
        self._qpos_data, self._qvel_data, self._ctrl_data = self.data.qpos, self.data.qvel, self.data.ctrl
        self._hold = (math.nan, 0)   # the last hold dt and its number of MuJoCo steps
        if not np.array_equal(self._ctrl, np.arange(m.nu)):
            raise OptionError("the MJCF's actuators must be the drives in physical joint order")

    @property
    def timestep(self) -> float:
        return float(self.model.opt.timestep)

    def reset(self, q: np.ndarray, dq: np.ndarray, theta: np.ndarray, dtheta: np.ndarray, t: float = 0.0) -> None:
        """Set the state (biped coordinates) and time, and evaluate MuJoCo's forward dynamics."""
        n, nj = self.biped.n_q, len(self.biped.joints)
        for name, v, size in (("q", q, n), ("dq", dq, n), ("theta", theta, nj), ("dtheta", dtheta, nj)):
            if np.shape(v) != (size,) or not np.all(np.isfinite(v)):
                raise OptionError(f"MujocoPlant.reset: {name} must be {size} finite numbers, got shape {np.shape(v)}")
        d = self.data
        self._mj.mj_resetData(self.model, d)
        d.qpos[self._qpos] = q
        d.qvel[self._qvel] = dq
        d.qpos[self._rpos] = theta
        d.qvel[self._rvel] = dtheta
        d.time = float(t)
        self._mj.mj_forward(self.model, d)

    def steps_per(self, dt: float) -> int:
        """MuJoCo steps in a hold of dt seconds (dt must be a multiple of the timestep)."""
        if dt == self._hold[0]:
            return self._hold[1]
        n = round(dt / self.timestep)
        if n < 1 or abs(n * self.timestep - dt) > 1e-9 * max(dt, 1.0):
            raise OptionError(f"the hold dt = {dt} s must be a positive multiple of MuJoCo's timestep {self.timestep} s")
        self._hold = (dt, n)
        return n

    def step(self, u: np.ndarray, dt: float) -> None:
        """Hold the voltages u (physical motor order) for dt seconds (dt / timestep MuJoCo steps)."""
        self._ctrl_data[:] = u
        self._mj.mj_step(self.model, self.data, self.steps_per(dt))

    def sample_into(self, state: np.ndarray, feet: np.ndarray) -> float:
        """Write the state [q; theta; q'; theta'] (biped coordinates) into ``state`` and each foot's
        ground reaction (see the module docstring) into ``feet`` (2, :data:`~hybridwalk.walk.physical.FOOT_FIELDS`);
        returns the time. One pass of Python over MuJoCo's (at most four) contacts: at that size
        numpy's per-call cost exceeds the loop's (measured: 40 us against 8 us per sample)."""
        d = self.data
        n = self._n_state
        state[:n] = self._qpos_data[self._pos_index]
        state[n:] = self._qvel_data[self._vel_index]
        # per foot: world F_x, F_z on the robot, sum of F_n, sum of F_n x, loaded heel/toe, slipping
        acc = [[0.0, 0.0, 0.0, 0.0, False, False, False], [0.0, 0.0, 0.0, 0.0, False, False, False]]
        ncon = d.ncon
        if ncon:
            con = d.contact
            geoms, frame_rows = con.geom.tolist(), con.frame.tolist()
            points, friction = con.pos.tolist(), con.friction.tolist()
            if self._elliptic:  # the constraint forces of an elliptic contact are its contact-frame forces
                efc, address = d.efc_force.tolist(), con.efc_address.tolist()
            else:
                mj, m, f = self._mj, self.model, self._force
            sole_of = self._sole
            for i in range(ncon):
                g1, g2 = geoms[i]
                sole = sole_of[g1]
                sign = -1.0                    # contact forces act on geom2: the robot's is geom1
                if sole is None:
                    sole, sign = sole_of[g2], 1.0
                    if sole is None:
                        continue
                if self._elliptic:
                    k = address[i]
                    fn, ft1, ft2 = efc[k:k + 3]
                else:
                    mj.mj_contactForce(m, d, i, f)
                    fn, ft1, ft2 = f.tolist()[:3]
                r = frame_rows[i]              # rows: normal, tangent 1, tangent 2 (world)
                a = acc[sole[0]]
                a[0] += sign * (fn * r[0] + ft1 * r[3] + ft2 * r[6])
                a[1] += sign * (fn * r[2] + ft1 * r[5] + ft2 * r[8])
                if fn > LOADED_N:
                    a[2] += fn
                    a[3] += fn * points[i][0]
                    a[4 + sole[1]] = True
                    if math.hypot(ft1, ft2) >= _SLIP * friction[i][0] * fn:
                        a[6] = True
        feet[:] = [(F_x, F_z, wx / w if w > 0 else math.nan, _STATE_INDEX[heel, toe], slipping)
                   for F_x, F_z, w, wx, heel, toe, slipping in acc]
        return d.time

    def sample(self) -> PlantSample:
        """The state in biped coordinates and each foot's ground reaction (see the module docstring),
        as :meth:`sample_into` writes them."""
        state, feet = np.empty(2 * self._n_state), np.empty((2, len(FOOT_FIELDS)))
        t = self.sample_into(state, feet)
        return sample_of(t, state, feet, self._nq)
