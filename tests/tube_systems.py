"""Textbook systems for the tube tests (hybridwalk.tube): each written once, evaluated on float
arrays (simulation, a trailing axis of samples allowed) and on intervals (enclosures)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from hybridwalk.tube.nominal import cos, sin, stack


@dataclass(frozen=True)
class Oscillator:
    """y'' + 2 zeta omega y' + omega^2 y = a sin(W t), x = (y, y')."""

    omega: float = 2 * np.pi
    zeta: float = 0.2
    a: float = 1.0
    W: float = 3.0
    n: int = 2

    @property
    def A(self) -> np.ndarray:
        return np.array([[0.0, 1.0], [-self.omega ** 2, -2 * self.zeta * self.omega]])

    def f(self, t, x):
        return stack([x[1], x[0] * (-self.omega ** 2) + x[1] * (-2 * self.zeta * self.omega) + sin(t * self.W) * self.a])

    def jacobian(self, t, x):
        return stack([stack([x[0] * 0.0, x[0] * 0.0 + 1.0]),
                      stack([x[0] * 0.0 - self.omega ** 2, x[0] * 0.0 - 2 * self.zeta * self.omega])])

    def dfdt(self, t, x):
        return stack([x[0] * 0.0, cos(t * self.W) * (self.a * self.W)])

    def exact(self, t: np.ndarray, x0: np.ndarray) -> np.ndarray:
        """x(t) from x(0) = x0 (columns of x0: several initial states), closed form: the
        particular solution x_p(t) = (c sin Wt + s cos Wt, ...) plus expm(A t) (x0 - x_p(0))."""
        w2, c2, W = self.omega ** 2, 2 * self.zeta * self.omega, self.W
        den = (w2 - W ** 2) ** 2 + (c2 * W) ** 2
        cs, cc = self.a * (w2 - W ** 2) / den, -self.a * c2 * W / den   # y_p = cs sin Wt + cc cos Wt
        yp = lambda s: np.array([cs * np.sin(W * s) + cc * np.cos(W * s), W * (cs * np.cos(W * s) - cc * np.sin(W * s))])  # noqa: E731
        x0 = np.asarray(x0, float).reshape(2, -1)
        out = [yp(s)[:, None] + scipy.linalg.expm(self.A * s) @ (x0 - yp(0.0)[:, None]) for s in np.atleast_1d(t)]
        return np.array(out)                                            # (len(t), 2, samples)


@dataclass(frozen=True)
class Pendulum:
    """theta'' = -(g/l) sin theta + u, u = -kp (theta - ref) - kd (theta' - ref') + ref'' + (g/l) sin ref,
    ref(t) = amp sin(W t): PD tracking with a feedforward that is exact on the reference."""

    g_over_l: float = 9.81
    kp: float = 25.0
    kd: float = 8.0
    amp: float = 0.5
    W: float = 2.0
    n: int = 2

    def ref(self, t):
        return sin(t * self.W) * self.amp, cos(t * self.W) * (self.amp * self.W), sin(t * self.W) * (-self.amp * self.W ** 2)

    def f(self, t, x):
        r, dr, ddr = self.ref(t)
        u = (x[0] - r) * (-self.kp) + (x[1] - dr) * (-self.kd) + ddr + sin(r) * self.g_over_l
        return stack([x[1], sin(x[0]) * (-self.g_over_l) + u])

    def jacobian(self, t, x):
        z = x[0] * 0.0
        return stack([stack([z, z + 1.0]), stack([cos(x[0]) * (-self.g_over_l) - self.kp, z - self.kd])])

    def dfdt(self, t, x):
        W, a = self.W, self.amp
        dr, ddr, dddr = cos(t * W) * (a * W), sin(t * W) * (-a * W ** 2), cos(t * W) * (-a * W ** 3)
        r = sin(t * W) * a
        return stack([x[0] * 0.0, dr * self.kp + ddr * self.kd + dddr + cos(r) * dr * self.g_over_l])


def rk4(system, t: np.ndarray, x0: np.ndarray, substeps: int = 10) -> np.ndarray:
    """Fixed-step RK4 from x0 (n, samples) over the grid t; states at the grid, (len(t), n, samples)."""
    x, out = np.asarray(x0, float), [np.asarray(x0, float)]
    for t0, t1 in zip(t[:-1], t[1:]):
        h = (t1 - t0) / substeps
        for j in range(substeps):
            s = t0 + j * h
            k1 = system.f(s, x)
            k2 = system.f(s + h / 2, x + h / 2 * k1)
            k3 = system.f(s + h / 2, x + h / 2 * k2)
            k4 = system.f(s + h, x + h * k3)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(x)
    return np.array(out)


SOFT = {"format": "hybridwalk-model", "format_version": 1, "name": "softpend", "gravity": 9.81,
        "description": "A pendulum on a soft series-elastic drive (test model).",
        "modes": {"ss": {"links": [{"name": "rod", "joint": "pivot", "length": 1.0, "mass": 1.0, "com_along": 0.5,
                                    "com_across": 0.0, "inertia": 0.02, "limits": [-1.5, 1.5], "N": 0.2}],
                         "drives": [{"name": "m", "joint": "pivot", "P": 20.0, "J": 0.14, "D": 2.0, "V": 6.0}]}}}


def soft_pendulum(folder, law: str = "continuous"):
    """(loop, reference, nominal, T, Ti) of the soft series-elastic pendulum tracking 0.3 sin(2 t)
    over 0.2 s: the ModeLoop from its generated functions (written under ``folder``), 0.01 s
    reference pieces of 10 windows; the nominal of the continuous law, or with law="sampled" of
    the law sampled at the reference's nodes (then a sixth item: the sample nodes)."""
    from hybridwalk.derivation.codegen import generate, write_artifacts
    from hybridwalk.model.chain import model_from_dict
    from hybridwalk.model.gains import ModeGains
    from hybridwalk.tube import funnel as fu
    from hybridwalk.tube.closed_loop import ModeLoop
    from hybridwalk.tube.nominal import HermiteNominal
    from hybridwalk.tube.sampled import held_nominal
    from hybridwalk.walk.artifacts import open_artifacts
    model = model_from_dict(SOFT)
    write_artifacts(generate(model), folder / "softpend")
    mode, gains = model.mode("ss"), ModeGains(np.array([2.0]), np.array([0.3]), np.array([0.3]))
    t = np.arange(0.0, 0.2 + 1e-9, 0.01)
    reference = HermiteNominal(t, 0.3 * np.sin(2 * t)[:, None], 0.6 * np.cos(2 * t)[:, None])
    loop = ModeLoop(open_artifacts(model, folder / "softpend"), mode, gains, reference)
    T, Ti = fu.deflection_scaling(mode, gains)
    nodes, y0 = fu.refined_nodes(reference, 0, len(t) - 1, 10), np.array([0.0, 0.0, 0.6, 0.0])
    if law == "continuous":
        return loop, reference, fu.nominal_along(loop, y0, nodes), T, Ti
    samples = np.isin(nodes, reference.t)
    return loop, reference, held_nominal(loop, reference, y0, nodes, samples), T, Ti, samples
