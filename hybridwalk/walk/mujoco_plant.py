"""MuJoCo as a physical plant of the walk (:class:`~hybridwalk.walk.physical.PhysicalPlant`).

The robot is the MJCF of :func:`hybridwalk.walk.mjcf.biped_mjcf`; MuJoCo integrates it with its own
soft contact model (no welded feet, no formula for the forces). The plant maps MuJoCo's state to
the biped's coordinates by joint name: q = [x, z, pitch, q_phys] from the root and link hinges,
theta from the rotor hinges (physical joint order).

The ground reaction on each foot (:meth:`MujocoPlant.sample_into`) is the sum over MuJoCo's
contacts of that foot's heel and toe spheres with the floor, read from the MJCF's contact sensors
(one per sphere, :func:`hybridwalk.walk.mjcf.contact_sensor_name`; MuJoCo fills them in the forward
pass that makes the contacts): each contact's force in its contact frame (``mj_contactForce``:
normal, tangent 1, tangent 2; on the sphere, as the sensor's geom2), rotated to the world with the
frame (normal n, tangent t1, tangent 2 = n x t1, as MuJoCo builds it); F_x, F_z are the sums, the
centre of pressure is the x of the contact points weighted by their normal forces (nan without
load). The contact state says which sole points carry load: both "flat", only the heel "heel",
only the toe "toe", none "air". A foot is ``slipping`` when its friction force is at the cone,
|F_t| >= (1 - 1e-6) mu F_n at a loaded contact (mu the soles' and the floor's friction).

The numbers are those of a pass over MuJoCo's contact list (``d.contact``, the previous
implementation, kept as the reference in tests/test_walk_mujoco_plant.py, which checks equality to
the last bit on flat, heel, toe, air and sliding contacts, both cones); the sensors save reading
that list's arrays at every sample. Per sample the plant is a few microseconds of Python (the
state two fancy-indexed copies of qpos and qvel, the feet one ``tolist`` of ``sensordata`` and a
loop over the four spheres): numpy over at most four contacts costs more than that loop
(measured: 40 us against 8 us per sample).

Note the timing of MuJoCo's step: the contacts and forces a sample reads are those of the forward
pass at the start of the last step (the state one timestep earlier), the state the integrated one.
"""

from __future__ import annotations

import math

import numpy as np

from hybridwalk.errors import OptionError
from hybridwalk.model.biped import SIDES, PlanarBiped
from hybridwalk.walk.mjcf import (CONTACT_SENSOR_SIZE, FLOOR, MjcfOptions, biped_mjcf, contact_sensor_name, rotor_name,
                                  sole_geom_name)
from hybridwalk.walk.physical import CONTACT_STATES, PlantSample, sample_by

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
        self._nq = biped.n_q
        self._n_state = len(self._pos_index)    # n_q + n_joints
        self._ctrl = np.array([mj.mj_name2id(m, mj.mjtObj.mjOBJ_ACTUATOR, rotor_name(j)) for j in biped.joints])
        # per foot (left, right), per sole sphere: (its sensor's address in sensordata, point: 0 heel / 1 toe,
        # friction mu of its contact: the floor's and the sphere's are equal, so MuJoCo's mix of them is it)
        floor = m.geom_friction[mj.mj_name2id(m, mj.mjtObj.mjOBJ_GEOM, FLOOR), 0]
        self._soles = []
        for side in SIDES:
            foot, spheres = biped.foot_body(side), []
            for p, point in enumerate(("heel", "toe")):
                mu = m.geom_friction[mj.mj_name2id(m, mj.mjtObj.mjOBJ_GEOM, sole_geom_name(foot, point)), 0]
                sensor = mj.mj_name2id(m, mj.mjtObj.mjOBJ_SENSOR, contact_sensor_name(foot, point))
                if mu != floor or m.sensor_dim[sensor] != CONTACT_SENSOR_SIZE:
                    raise OptionError("the MJCF's soles and floor must have one friction, each sole one contact sensor")
                spheres.append((int(m.sensor_adr[sensor]), p, float(mu)))
            self._soles.append(tuple(spheres))
        # views of MjData's fixed arrays (its buffer is allocated once; mj_resetData keeps it)
        self._qpos_data, self._qvel_data, self._ctrl_data = self.data.qpos, self.data.qvel, self.data.ctrl
        self._sensor_data = self.data.sensordata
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
        returns the time."""
        d = self.data
        n = self._n_state
        self._qpos_data.take(self._pos_index, out=state[:n])
        self._qvel_data.take(self._vel_index, out=state[n:])
        v = self._sensor_data.tolist()
        rows = []
        for spheres in self._soles:            # per foot: F_x, F_z on the robot, sum F_n, sum F_n x, ...
            F_x = F_z = w = wx = 0.0
            loaded, slipping = [False, False], False   # heel, toe carry load; a loaded sphere slides
            for i, point, mu in spheres:
                if v[i]:                       # found: the sphere touches the floor
                    fn, ft1, ft2, x, _, _, nx, ny, nz, t1x, t1y, t1z = v[i + 1:i + CONTACT_SENSOR_SIZE]
                    # world force: fn n + ft1 t1 + ft2 t2, tangent 2 = n x t1
                    F_x += fn * nx + ft1 * t1x + ft2 * (ny * t1z - nz * t1y)
                    F_z += fn * nz + ft1 * t1z + ft2 * (nx * t1y - ny * t1x)
                    if fn > LOADED_N:
                        w += fn
                        wx += fn * x
                        loaded[point] = True
                        if math.hypot(ft1, ft2) >= _SLIP * mu * fn:
                            slipping = True
            rows.append((F_x, F_z, wx / w if w > 0 else math.nan, _STATE_INDEX[loaded[0], loaded[1]], slipping))
        feet[:] = rows
        return d.time

    def sample(self) -> PlantSample:
        """The state in biped coordinates and each foot's ground reaction (see the module docstring),
        as :meth:`sample_into` writes them."""
        return sample_by(self.sample_into, self.biped)
