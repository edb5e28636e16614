"""What a physical plant is: the interface both physical simulators of the walk implement.

hybridwalk's mode plant (:mod:`hybridwalk.walk.plant`) integrates the paper's welded-foot chains
and computes the foot forces by formula. A *physical* plant instead simulates the whole robot of
:mod:`hybridwalk.model.biped` (floating base, both legs, series-elastic drives) on the ground, and
the foot forces are what its contact model produces. Two implement this interface:

* hybridwalk's own constrained-dynamics plant (rigid flat, heel or toe contact as holonomic
  constraints, Lagrange multipliers as the ground reaction, rigid impacts at touchdown);
* MuJoCo (an independent simulator, soft contacts), from an MJCF generated from the same biped.

The closed loop drives either through :class:`PhysicalPlant`: every control period it reads a
:class:`PlantSample`, gives the controller runtime (q_phys, theta, q_phys', theta', F_L, F_R) and
applies its voltages for one period (zero-order hold). Coordinates are the biped's:
q = [x, z, pitch, q_phys] (9), theta the six motor angles, physical joint order and signs.

The closed loop reads the same numbers in place (:func:`sampler`): a plant may implement
``sample_into(state, feet) -> t``, writing the state [q; theta; q'; theta'] (:func:`state_size`)
and each foot's row (:data:`FOOT_FIELDS`) into preallocated arrays, which saves the objects of a
:class:`PlantSample` at every control period; for a plant that only has ``sample()``,
:func:`sampler` adapts it (:func:`write_sample`). :func:`sample_of` is the way back.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Protocol

import numpy as np

from hybridwalk.model.biped import PlanarBiped

__all__ = ["CONTACT_STATES", "FOOT_FIELDS", "FootContact", "PlantSample", "PhysicalPlant", "state_size",
           "split_state", "write_sample", "sample_of", "sample_by", "sampler"]

#: How a foot touches the ground: flat on it, on its heel or toe edge only, or not at all.
CONTACT_STATES = ("flat", "heel", "toe", "air")
#: The columns of a foot's row in ``sample_into``'s ``feet`` (2, 5; left, right): the
#: :class:`FootContact` fields, the state as its index in CONTACT_STATES, slipping as 0 or 1.
FOOT_FIELDS = ("F_x", "F_z", "cop", "state", "slipping")


@dataclass(frozen=True)
class FootContact:
    """The ground reaction on one foot, world frame, acting on the robot.

    F_x, F_z : N (F_z > 0 pushes the robot up); cop : x of the centre of pressure (m, world; nan
    when F_z = 0); state : one of CONTACT_STATES; slipping : the foot slides, its friction force on
    the cone (|F_x| = mu F_z): on MuJoCo at the cone within 1e-6, on hybridwalk's rigid plant a
    foot in its Coulomb sliding state (:mod:`hybridwalk.walk.rigid_plant`)."""

    state: str
    F_x: float
    F_z: float
    cop: float
    slipping: bool = False


@dataclass(frozen=True)
class PlantSample:
    """The plant's state at one control sample, and its contact reactions."""

    t: float
    q: np.ndarray        # (9) [x, z, pitch, q_phys]
    dq: np.ndarray       # (9)
    theta: np.ndarray    # (6) motor angles, physical order
    dtheta: np.ndarray   # (6)
    left: FootContact
    right: FootContact

    @property
    def q_phys(self) -> np.ndarray:
        return self.q[3:]

    @property
    def dq_phys(self) -> np.ndarray:
        return self.dq[3:]


class PhysicalPlant(Protocol):
    """A simulator of the physical biped (see the module docstring)."""

    biped: PlanarBiped

    def reset(self, q: np.ndarray, dq: np.ndarray, theta: np.ndarray, dtheta: np.ndarray, t: float = 0.0) -> None:
        """Start at this state; the feet whose soles touch the ground (within the plant's
        tolerance) are in contact."""
        ...

    def step(self, u: np.ndarray, dt: float) -> None:
        """Advance dt seconds with the motor voltages u (6, physical order) held."""
        ...

    def sample(self) -> PlantSample:
        """The current state and contact reactions."""
        ...


def state_size(biped: PlanarBiped) -> int:
    """Length of the in-place state [q; theta; q'; theta'] (2 (n_q + n_joints))."""
    return 2 * (biped.n_q + len(biped.joints))


def write_sample(s: PlantSample, state: np.ndarray, feet: np.ndarray) -> float:
    """Write ``s`` into ``state`` ([q; theta; q'; theta']) and ``feet`` (2, :data:`FOOT_FIELDS`);
    returns s.t."""
    state[:] = np.concatenate((s.q, s.theta, s.dq, s.dtheta))
    feet[:] = [(f.F_x, f.F_z, f.cop, CONTACT_STATES.index(f.state), f.slipping) for f in (s.left, s.right)]
    return s.t


def split_state(state: np.ndarray, n_q: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(q, theta, q', theta'), views of the in-place state [q; theta; q'; theta'] along its last axis
    (one sample, or a series of them)."""
    n_j = (state.shape[-1] - 2 * n_q) // 2
    q, theta, dq, dtheta = np.split(state, np.cumsum([n_q, n_j, n_q]), axis=-1)
    return q, theta, dq, dtheta


def sample_of(t: float, state: np.ndarray, feet: np.ndarray, n_q: int) -> PlantSample:
    """The :class:`PlantSample` of the in-place arrays (copies; the inverse of :func:`write_sample`)."""
    q, theta, dq, dtheta = split_state(np.array(state, dtype=float), n_q)
    left, right = (FootContact(CONTACT_STATES[int(state_index)], F_x, F_z, cop, bool(slipping))
                   for F_x, F_z, cop, state_index, slipping in np.asarray(feet).tolist())
    return PlantSample(float(t), q, dq, theta, dtheta, left, right)


def sample_by(sample_into: Callable[[np.ndarray, np.ndarray], float], biped: PlanarBiped) -> PlantSample:
    """A plant's ``sample()`` from its ``sample_into``: fresh arrays filled, then :func:`sample_of`."""
    state, feet = np.empty(state_size(biped)), np.empty((2, len(FOOT_FIELDS)))
    return sample_of(sample_into(state, feet), state, feet, biped.n_q)


def sampler(plant: PhysicalPlant) -> Callable[[np.ndarray, np.ndarray], float]:
    """The plant's ``sample_into(state, feet) -> t`` (see the module docstring), or, for a plant
    without one, :func:`write_sample` of its ``sample()``."""
    fast = getattr(plant, "sample_into", None)
    return fast if fast is not None else (lambda state, feet: write_sample(plant.sample(), state, feet))
