"""Regulation to a fixed posture q_d with desired gravity compensation (q* = q_d), one mode at a
time: the closed loop of eqs. (1)-(4) with (7)/(8) or (11)/(12), built from the generated CasADi
functions (:mod:`hybridwalk.derivation.codegen`), its linearisation at the equilibrium
(q_d, theta_d, 0, 0), and simulations from perturbed initial states.

This is the numerical confirmation beside the proofs of Theorems 1 and 2: it checks the same
closed loop by integration, independently of the Lyapunov argument.
"""

from __future__ import annotations

from dataclasses import dataclass
from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

from hybridwalk.records import as_lists

from hybridwalk.derivation.codegen import mode_functions
from hybridwalk.derivation.symbolic import Derivation, derive_all
from hybridwalk.model.chain import Mode, Model
from hybridwalk.model.gains import ModeGains
from hybridwalk.verdicts import Verdict

#: Error norms are capped here; a run that reaches the cap (or whose integration fails) diverged.
DIVERGED = 1e6

__all__ = ["ClosedLoop", "closed_loop", "derive_closed_loops", "equilibrium", "EquilibriumResidual", "regulation_runs",
           "equilibrium_residual", "Regulation", "simulate_regulation"]


@dataclass(frozen=True)
class ClosedLoop:
    """CasADi functions of one mode's closed loop, gains and q_d as parameters.

    rhs(x, q_d, K1, K2, K3)      -> xdot, x = [q; theta; dq; dtheta]
    jacobian(x, q_d, K1, K2, K3) -> d xdot / d x
    theta_d(q_d)                 -> motor equilibrium (10)/(14)
    """

    mode: Mode
    rhs: ca.Function
    jacobian: ca.Function
    theta_d: ca.Function
    voltage: ca.Function

    @property
    def n_state(self) -> int:
        return 2 * (self.mode.n_joints + self.mode.n_drives)


def closed_loop(mode: Mode, functions: dict[str, ca.Function]) -> ClosedLoop:
    """Compose the generated ``control`` and ``forward_dynamics`` of a mode into its closed loop."""
    j, n = mode.n_joints, mode.n_drives
    x = ca.MX.sym("x", 2 * (j + n))
    q_d = ca.MX.sym("q_d", j)
    K1, K2, K3 = ca.MX.sym("K1", n), ca.MX.sym("K2", n), ca.MX.sym("K3", n)
    q, theta, dq, dtheta = x[:j], x[j:j + n], x[j + n:2 * j + n], x[2 * j + n:]
    u = functions["control"](q_d, q, theta, dq, dtheta, K1, K2, K3)
    xdot = functions["forward_dynamics"](x, u)
    args, names = [x, q_d, K1, K2, K3], ["x", "q_d", "K1", "K2", "K3"]
    rhs = ca.Function(f"{mode.name}_closed_loop", args, [xdot], names, ["xdot"])
    jac = ca.Function(f"{mode.name}_closed_loop_jacobian", args, [ca.jacobian(xdot, x)], names, ["A"])
    volt = ca.Function(f"{mode.name}_closed_loop_voltage", args, [u], names, ["u"])
    return ClosedLoop(mode, rhs, jac, functions["theta_d"], volt)


def equilibrium(loop: ClosedLoop, q_d: np.ndarray) -> np.ndarray:
    """x_eq = (q_d, theta_d(q_d), 0, 0), the equilibrium of Theorems 1/2."""
    j, n = loop.mode.n_joints, loop.mode.n_drives
    th = np.asarray(loop.theta_d(q_d), float).ravel()
    return np.concatenate([np.asarray(q_d, float), th, np.zeros(j + n)])




@dataclass(frozen=True, eq=False)
class EquilibriumResidual:
    """The closed loop (17)/(29) evaluated at its equilibrium x_eq = (q_d, theta_d(q_d), 0, 0):
    ``residual`` = max |xdot(x_eq)| (float evaluation; zero up to rounding when theta_d solves
    the static equations (10)/(14)). A number, not a claim: no verdict."""

    q_d: np.ndarray
    theta_d: np.ndarray
    residual: float

    def to_record(self) -> dict[str, Any]:
        return {"q_d": as_lists(self.q_d), "theta_d": as_lists(self.theta_d), "residual": self.residual}


def equilibrium_residual(loop: ClosedLoop, gains: ModeGains, q_d: np.ndarray) -> EquilibriumResidual:
    """max |xdot| of the closed loop with ``gains`` at (q_d, theta_d(q_d), 0, 0)."""
    j, n = loop.mode.n_joints, loop.mode.n_drives
    x = equilibrium(loop, q_d)
    xdot = np.asarray(loop.rhs(x, q_d, gains.K1, gains.K2, gains.K3)).ravel()
    return EquilibriumResidual(np.asarray(q_d, float), x[j:j + n], float(np.abs(xdot).max()))


@dataclass(frozen=True, eq=False)
class Regulation:
    """Simulations of one mode regulating to q_d from perturbed initial states.

    t            : (k,) sample times
    error_norm   : (runs, k) ||x(t) - x_eq|| (link, motor angles and rates together)
    final_error  : (runs,) ||x(T) - x_eq||
    initial_error: (runs,)
    verdict      : "numerical" when every run ends within ``tolerance`` of x_eq (evidence from
                   integration, not a proof), else "not_found" (some run did not converge: the
                   simulation gives no evidence of stability)
    """

    mode: str
    q_d: np.ndarray
    t: np.ndarray
    error_norm: np.ndarray
    initial_error: np.ndarray
    final_error: np.ndarray
    verdict: Verdict
    tolerance: float

    #: Time samples kept in the record (about; every k-th sample).
    RECORD_SAMPLES = 60

    def to_record(self) -> dict[str, Any]:
        """The certificate.json record: maxima of the errors and every run's error norm on about
        ``RECORD_SAMPLES`` of the time samples."""
        step = max(1, len(self.t) // self.RECORD_SAMPLES)
        return {
            "q_d": as_lists(self.q_d), "runs": int(len(self.final_error)), "duration": float(self.t[-1]),
            "tolerance": self.tolerance, "verdict": self.verdict,
            "initial_error_max": float(self.initial_error.max()), "final_error_max": float(self.final_error.max()),
            "t": as_lists(self.t[::step]), "error_norm": as_lists(self.error_norm[:, ::step]),
        }


def _integrator(loop: ClosedLoop, t_eval: np.ndarray) -> ca.Function:
    """CVODES (BDF, the loop is stiff: |eigenvalues| from ~2 to ~400 1/s) on the output grid."""
    mode = loop.mode
    j, n = mode.n_joints, mode.n_drives
    x = ca.MX.sym("x", loop.n_state)
    p = ca.MX.sym("p", j + 3 * n)
    q_d, K1, K2, K3 = p[:j], p[j:j + n], p[j + n:j + 2 * n], p[j + 2 * n:]
    dae = {"x": x, "p": p, "ode": loop.rhs(x, q_d, K1, K2, K3)}
    return ca.integrator(f"{mode.name}_regulation", "cvodes", dae, float(t_eval[0]), list(t_eval[1:]),
                         {"abstol": 1e-10, "reltol": 1e-8})


#: Threads the regulation runs are integrated on (CasADi ``map``; the results do not depend on it).
REGULATION_THREADS = 2


def simulate_regulation(loop: ClosedLoop, gains: ModeGains, q_d: np.ndarray, *, runs: int = 20,
                        duration: float = 6.0, samples: int = 121, spread: float = 0.3,
                        rate_spread: float = 0.5, tolerance: float = 1e-3, seed: int = 0) -> Regulation:
    """Integrate the closed loop from ``runs`` random initial states around x_eq.

    Runs that diverge are recorded with their error capped at ``DIVERGED``. Initial link angles are drawn uniformly within ``spread`` rad of q_d and clipped to the
    joint-limit box; motor angles within ``spread`` of theta_d; rates within ``rate_spread``
    rad/s. Converged (verdict "numerical") when every run ends within ``tolerance`` of the
    equilibrium, else verdict "not_found".
    """
    return regulation_runs(loop, gains, q_d, runs=runs, duration=duration, samples=samples, spread=spread,
                           rate_spread=rate_spread, tolerance=tolerance, seed=seed)()


def regulation_runs(loop: ClosedLoop, gains: ModeGains, q_d: np.ndarray, *, runs: int = 20,
                    duration: float = 6.0, samples: int = 121, spread: float = 0.3,
                    rate_spread: float = 0.5, tolerance: float = 1e-3, seed: int = 0) -> Callable[[], Regulation]:
    """:func:`simulate_regulation` in two steps: this call builds the integrator and draws the
    initial states (CasADi's symbolic objects are built here, in the caller's thread); the
    returned function integrates the runs and returns the :class:`Regulation`. It only evaluates
    CasADi functions (which release the GIL), so it may run on another thread while this one goes
    on (:func:`hybridwalk.per_mode.modes.certify_modes` does); the numbers are the same."""
    mode = loop.mode
    rng = np.random.default_rng(seed)
    j, n = mode.n_joints, mode.n_drives
    x_eq = equilibrium(loop, q_d)
    t_eval = np.linspace(0.0, duration, samples)
    integrate = _integrator(loop, t_eval)
    params = np.concatenate([q_d, gains.K1, gains.K2, gains.K3])
    lim = mode.limits
    starts = []
    for _ in range(runs):
        q0 = np.clip(q_d + rng.uniform(-spread, spread, j), lim[:, 0], lim[:, 1])
        th0 = x_eq[j:j + n] + rng.uniform(-spread, spread, n)
        rates = rng.uniform(-rate_spread, rate_spread, j + n)
        starts.append(np.concatenate([q0, th0, rates]))
    try:
        batch = integrate.map(runs, "thread", REGULATION_THREADS)
    except RuntimeError:
        batch = None
    extra = [np.zeros((integrate.size1_in(i), runs * integrate.size2_in(i))) for i in range(2, integrate.n_in())]
    x0s, ps = np.column_stack(starts), np.tile(params[:, None], (1, runs))

    def run() -> Regulation:
        try:   # every run at once, on REGULATION_THREADS threads (the same numbers as one by one)
            if batch is None:
                raise RuntimeError("no batch")
            out = np.asarray(batch(x0s, ps, *extra)[0])
            trajs = [out[:, r * (samples - 1):(r + 1) * (samples - 1)].T for r in range(runs)]
        except RuntimeError:   # some run made the integrator give up: integrate them one by one
            trajs = [None] * runs
        errors, initial, final = [], [], []
        for x0, traj in zip(starts, trajs):
            if traj is None:
                try:
                    traj = np.asarray(integrate(x0=x0, p=params)["xf"]).T  # (samples - 1, n_state)
                except RuntimeError:  # the integrator gave up: the run diverged (or is too stiff to follow)
                    traj = np.full((samples - 1, x0.size), np.inf)
            traj = np.vstack([x0, traj])
            e = np.minimum(np.nan_to_num(np.linalg.norm(traj - x_eq, axis=1), nan=DIVERGED), DIVERGED)
            errors.append(e)
            initial.append(e[0])
            final.append(e[-1])
        final = np.array(final)
        return Regulation(mode.name, np.asarray(q_d, float), t_eval, np.array(errors), np.array(initial), final,
                          "numerical" if np.all(final < tolerance) else "not_found", tolerance)

    return run


def derive_closed_loops(model: Model) -> tuple[dict[str, Derivation], dict[str, ClosedLoop]]:
    """Derivations and closed loops of every mode, from in-memory generated CasADi functions
    (the same code that writes derivations/, so any model file works without a derive step)."""
    derivations = derive_all(model)
    loops = {name: closed_loop(d.mode, mode_functions(d)) for name, d in derivations.items()}
    return derivations, loops
