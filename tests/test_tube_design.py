"""The tube certificate on textbook systems (issue 14 asks for these first): a forced linear
oscillator whose exact reachable set is known in closed form, a pendulum under PD tracking
(nonlinear), deliberately small tubes, and tampering of the stored matrices."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest
import scipy.linalg

from hybridwalk.tube.design import Tube, design_tube, recheck_record
from hybridwalk.tube.enclosure import enclose_windows
from hybridwalk.tube.nominal import HermiteNominal
from tests.tube_systems import Oscillator, Pendulum, rk4

#: The oscillator's initial deviations: the ellipsoid d0^T S0 d0 <= 1 (0.05 m, 0.3 m/s).
S0 = np.diag([1 / 0.05 ** 2, 1 / 0.3 ** 2])
#: The measured factor of the oscillator's tube to its exact reachable set is 2.11 (T = 2 s,
#: 40 windows, lam = 0.05; 1.09 at t = 0, 1.24 at t = 1 s): the defect enclosure (6e-3 m/s^2)
#: and the piecewise-linear P.
OSCILLATOR_FACTOR = 2.5


def _interpolated(tube: Tube, t: np.ndarray) -> np.ndarray:
    """P(t) at the times t (linear between the nodes)."""
    nodes = np.array([w.t0 for w in tube.windows] + [tube.windows[-1].t1])
    k = np.clip(np.searchsorted(nodes, t, side="right") - 1, 0, len(nodes) - 2)
    s = (t - nodes[k]) / (nodes[k + 1] - nodes[k])
    P = np.array(tube.nodes)
    return (1 - s)[:, None, None] * P[k] + s[:, None, None] * P[k + 1]


@pytest.fixture(scope="module")
def oscillator():
    osc = Oscillator()
    t = np.linspace(0.0, 2.0, 41)
    x_nom0 = np.array([0.1, 0.0])
    nominal = HermiteNominal.of_system(osc, t, osc.exact(t, x_nom0)[:, :, 0])
    windows = enclose_windows(osc, nominal, np.array([0.2, 1.2]), subdivisions=32)
    return osc, nominal, x_nom0, design_tube(windows, decays=[0.05], initial_ellipsoid=S0)


def test_oscillator_tube_is_certified(oscillator):
    *_, tube = oscillator
    assert tube.verdict == "certified", tube.message
    assert tube.check.exact is True


def test_oscillator_tube_contains_the_exact_reachable_set(oscillator):
    osc, nominal, x_nom0, tube = oscillator
    rng = np.random.default_rng(1)
    u = rng.normal(size=(2, 400))
    u /= np.linalg.norm(u, axis=0) * rng.uniform(0, 1, 400) ** -0.5 * (1 + 1e-9)
    u[:, :40] /= np.linalg.norm(u[:, :40], axis=0)  # some on the boundary of the initial ellipsoid
    d0 = np.linalg.inv(np.linalg.cholesky(S0)).T @ u  # d0^T S0 d0 <= 1
    t = np.linspace(0.0, 2.0, 401)
    x = osc.exact(t, x_nom0[:, None] + d0)             # closed form (len(t), 2, 400)
    d = x - nominal(t)[:, :, None]
    V = np.einsum("tis,tij,tjs->ts", d, _interpolated(tube, t), d)
    assert V.max() <= 1.0


def test_oscillator_tube_within_a_factor_of_the_exact_set(oscillator):
    osc, nominal, x_nom0, tube = oscillator
    t = np.array([w.t0 for w in tube.windows] + [tube.windows[-1].t1])
    Phi = [scipy.linalg.expm(osc.A * s) for s in t]
    exact = np.array([np.sqrt(np.diag(F @ np.linalg.inv(S0) @ F.T)) for F in Phi])  # bounding box of Phi E0
    offset = np.abs(osc.exact(t, x_nom0)[:, :, 0] - nominal(t))                      # spline vs exact nominal
    factor = (tube.radii / (exact + offset)).max()
    assert 1.0 <= factor <= OSCILLATOR_FACTOR, factor
    assert np.all(tube.radii >= exact - 1e-12)


@pytest.fixture(scope="module")
def pendulum():
    pend = Pendulum()
    t = np.linspace(0.0, 3.0, 31)
    r, dr, _ = pend.ref(t)
    nominal = HermiteNominal.of_system(pend, t, np.stack([r, dr], 1))   # the reference is a trajectory
    windows = enclose_windows(pend, nominal, np.array([0.2, 0.6]), subdivisions=16)
    return pend, nominal, design_tube(windows, decays=[0.5, 2.0], initial_box=np.array([0.1, 0.1]))


def test_pendulum_tube_contains_200_simulated_trajectories(pendulum):
    pend, nominal, tube = pendulum
    assert tube.verdict == "certified", tube.message
    assert tube.radii[:, 0].max() < 0.2                       # inside the enclosure box, as checked
    rng = np.random.default_rng(2)
    d0 = rng.uniform(-1, 1, (2, 200)) * np.array([[0.1], [0.1]])
    d0[:, :4] = np.array([[0.1, 0.1, -0.1, -0.1], [0.1, -0.1, 0.1, -0.1]])  # the corners
    t = np.linspace(0.0, 3.0, 301)
    x = rk4(pend, t, nominal(np.array([0.0])).T + d0, substeps=4)
    d = x - nominal(t)[:, :, None]
    V = np.einsum("tis,tij,tjs->ts", d, _interpolated(tube, t), d)
    assert V.max() <= 1.0
    assert np.all(np.abs(d).max(axis=2) <= tube.radii.max(0) + 1e-12)


def test_a_box_too_small_for_the_initial_set_is_refuted(pendulum):
    pend, nominal, _ = pendulum
    windows = enclose_windows(pend, nominal, np.array([0.09, 0.6]), subdivisions=16)
    tube = design_tube(windows, decays=[0.5, 2.0], initial_box=np.array([0.1, 0.1]))
    assert tube.verdict == "refuted"
    assert "initial box" in tube.message and not tube.nodes
    # the corner d0 = (0.1, 0.1) of the initial set starts outside the box |d_0| < 0.09: it leaves at once


class BiasedPendulum(Pendulum):
    """The pendulum with a constant torque 2 rad/s^2 the feedforward does not know: the
    reference is no longer a trajectory, the state is pushed off it by ~bias / kp = 0.08 rad."""

    def f(self, t, x):
        return super().f(t, x) + np.array([0.0, 2.0]).reshape((2,) + (1,) * (np.ndim(x[0]) if not hasattr(x, "lo") else 0))


def test_a_small_tube_against_the_forcing_is_not_found_and_a_state_leaves_it():
    pend = BiasedPendulum()
    t = np.linspace(0.0, 3.0, 31)
    r, dr, _ = pend.ref(t)
    nominal = HermiteNominal(t, np.stack([r, dr], 1), np.stack([dr, pend.ref(t)[2]], 1))   # centred on the reference
    windows = enclose_windows(pend, nominal, np.array([0.05, 0.3]), subdivisions=16)
    tube = design_tube(windows, decays=[0.5, 2.0], initial_box=np.array([0.01, 0.01]))
    assert tube.verdict == "not_found", tube.message
    # No false negative: a state started in the initial set (on the reference) leaves the box.
    ts = np.linspace(0.0, 3.0, 301)
    x = rk4(pend, ts, nominal(np.array([0.0])).T, substeps=4)[:, :, 0]
    assert np.abs(x[:, 0] - nominal(ts)[:, 0]).max() > 0.05


# ---------------------------------------------------------------------------------- tampering

def _tampered(record: dict, key: str, change) -> dict:
    rec = copy.deepcopy(record)
    change(rec, key)
    return rec


def _flip_P(rec, key):      # P_3 off-diagonal: rotates the ellipsoid
    P = np.array(rec["P"][3])
    P[0, 1] = P[1, 0] = P[0, 1] + 0.5 * np.sqrt(P[0, 0] * P[1, 1])
    rec["P"][3] = P.tolist()


def _scale_P(rec, key):     # P_0 diagonal halved: the ellipsoid grows out of its box
    rec["P"][0][0][0] *= 0.5


def _zero_sigma(rec, key):
    rec["multipliers"][2]["sigma_start"][0] = 0.0


def _negative_mu(rec, key):
    rec["multipliers"][1]["mu_end"][0] = -1e-3


def _shift_A_c(rec, key):
    rec["windows"][4]["A_c"][1][0] += 0.05


def _shrink_A_r(rec, key):
    rec["windows"][4]["A_r"][1][0] *= 0.5


def _shift_w_c(rec, key):
    rec["windows"][5]["w_c"][1] += 1e-2


def _shrink_box(rec, key):  # the box below the ellipsoid's half-width at the window's start
    rec["windows"][6]["radius"][0] = 0.9 * rec["radii"][6][0]


def _shrink_radius(rec, key):
    rec["radii"][7][0] *= 0.9


def _decay(rec, key):
    rec["decay"] *= 20.0


def _widen_initial(rec, key):
    rec["initial_box"][0] *= 1.5


TAMPERINGS = [_flip_P, _scale_P, _zero_sigma, _negative_mu, _shift_A_c, _shrink_A_r, _shift_w_c, _shrink_box,
              _shrink_radius, _decay, _widen_initial]


def test_the_untouched_record_rechecks(pendulum):
    pend, nominal, tube = pendulum
    record = json.loads(json.dumps(tube.to_record()))     # as certificate.json would hold it
    again = recheck_record(record, pend, nominal, subdivisions=16)
    assert again.verdict == "certified", again.message
    assert recheck_record(record).verdict == "certified"   # the matrices alone, without the system


@pytest.mark.parametrize("change", TAMPERINGS, ids=lambda f: f.__name__.strip("_"))
def test_tampering_breaks_the_recheck(pendulum, change):
    pend, nominal, tube = pendulum
    again = recheck_record(_tampered(tube.to_record(), "", change), pend, nominal, subdivisions=16)
    assert again.verdict == "check_failed", (change.__name__, again.message)
