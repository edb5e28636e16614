"""Shared fixtures: seeded randomness and the COMAN model derived once per session."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hybridwalk.derivation.codegen import mode_functions
from hybridwalk.model import load_model
from hybridwalk.derivation.symbolic import derive_all

ROOT = Path(__file__).resolve().parents[1]
COMAN_MODES = ("rss", "lss", "ds")


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(0)


@pytest.fixture(scope="session")
def coman():
    return load_model("coman")


@pytest.fixture(scope="session")
def coman_derivations(coman):
    return derive_all(coman)


@pytest.fixture(scope="session")
def coman_functions(coman_derivations):
    """CasADi functions built in memory from the derivations (not the committed files)."""
    return {name: mode_functions(d) for name, d in coman_derivations.items()}


# ------------------------------------------------- switched pairs (tests/test_switched_*.py)

# Both Hurwitz (eigenvalues -0.1 +- i sqrt(2)), but switching between them can diverge.
A1 = np.array([[-0.1, -1.0], [2.0, -0.1]])
A2 = np.array([[-0.1, -2.0], [1.0, -0.1]])


def monodromy_radius(period: float) -> float:
    """Spectral radius of exp(A2 p) exp(A1 p): periodic switching with stays p diverges when > 1."""
    import scipy.linalg
    return max(abs(np.linalg.eigvals(scipy.linalg.expm(A2 * period) @ scipy.linalg.expm(A1 * period))))


def growth_under_switching(period: float, cycles: int = 200) -> float:
    """|x| after ``cycles`` periods of switching A1 -> A2 with stays ``period``, from x = (1, 0)."""
    import scipy.linalg
    x = np.array([1.0, 0.0])
    for _ in range(cycles):
        x = scipy.linalg.expm(A2 * period) @ scipy.linalg.expm(A1 * period) @ x
    return float(np.linalg.norm(x))


def box_sample(mode, rng, count):
    """Uniform samples from a mode's joint-limit box, shape (count, n)."""
    lim = mode.limits
    return rng.uniform(lim[:, 0], lim[:, 1], size=(count, len(lim)))


def sympy_hessian(d):
    """d tau_g/dq from the symbolic Jacobian, independently of hybridwalk's enclosures."""
    import sympy as sp

    f = sp.lambdify([d.q], d.dtau_g_dq, "numpy")
    return lambda q: np.asarray(f(np.asarray(q, dtype=float)), dtype=float)


def sympy_hessians(d):
    """Vectorised: (B, n) -> (B, n, n), from the symbolic Jacobian (every entry depends on q)."""
    import sympy as sp

    f = sp.lambdify([d.q], d.dtau_g_dq, "numpy")
    return lambda Q: np.moveaxis(np.asarray(f(np.asarray(Q, dtype=float).T), dtype=float), -1, 0)


# ------------------------------------------------------------------ closed loop


def stability_gains(model, lam_ss=150.0, lam_ds=400.0, K2=0.5, k3_fraction=0.5):
    """Gains computed from the stability conditions, not typed in: K1 (equal over the drives) by
    bisection so that lambda_min(T) equals the target (SS 150 > alpha_SS ~ 118, DS 400 > alpha_DS
    ~ 65; the DS target is high so that the whole-body weight shift is tracked), K2 given, K3 a
    fraction of the largest value condition (b) allows: N_i > 1/4 sum_k (V_k K3)^2 / (D_k + V_k K2)."""
    from hybridwalk.model.gains import gains_from_dict
    from hybridwalk.per_mode.theorems import uniform_K1_for_lambda

    modes = {}
    for name, target in (("rss", lam_ss), ("ds", lam_ds)):
        mode = model.mode(name)
        m = mode.n_drives
        k1 = uniform_K1_for_lambda(mode, target)
        K2v = np.full(m, K2)
        per_drive = mode.V ** 2 / (mode.D + mode.V * K2v)
        k3_limit = np.sqrt(4 * mode.N / (mode.S.T @ per_drive))       # per joint
        modes[name] = {"K1": [k1] * m, "K2": K2v.tolist(), "K3": (k3_fraction * (mode.S @ k3_limit)).tolist()}
    modes["lss"] = {"mirror_of": "rss"}
    return gains_from_dict({"format": "hybridwalk-gains", "format_version": 1, "model": model.name, "modes": modes},
                           model, label="stability_gains")


@pytest.fixture(scope="session")
def coman_artifacts(coman):
    from hybridwalk.walk.artifacts import open_artifacts
    return open_artifacts(coman, ROOT / "derivations" / "coman")


@pytest.fixture(scope="session")
def walk_gains(coman):
    return stability_gains(coman)


# ------------------------------------ the COMAN switched certificate, cheap (test_switched_certificate, test_report_switched)


@pytest.fixture(scope="session")
def coman_switched(coman, coman_derivations, coman_functions):
    """certify_switched on COMAN with cheap options (float checks only, coarse bisections, no
    robust dwell, the planned gait), the shipped gains compared with the committed retuned ones:
    (typed result, its record)."""
    from hybridwalk.model.gains import load_gains
    from hybridwalk.per_mode.regulation import closed_loop
    from hybridwalk.switched.certificate import certify_switched
    from hybridwalk.switched.error_dynamics import SwitchedOptions
    from hybridwalk.walk.gait import GaitTiming, planned_gait

    loops = {m: closed_loop(coman_derivations[m].mode, coman_functions[m]) for m in coman.mode_names}
    other = load_gains(ROOT / "certificates" / "coman" / "gains-switched.toml", coman)
    options = SwitchedOptions(exact=False, dwell_tol=0.2, beta_tol=0.2)
    compare = (other, GaitTiming(planned_gait(coman), None, "planned"), "gains-switched.toml")
    result = certify_switched(coman, coman_derivations, loops, load_gains(None, coman), options, compare=compare)
    return result, result.to_record()
def _switched_systems():
    from hybridwalk.switched.systems import SwitchedSystem, Symmetry
    pair = SwitchedSystem({"a": (A1,), "b": (A2,)}, {("a", "b"): np.eye(2), ("b", "a"): np.eye(2)})
    # Both have symmetric part -I: P = I is a common quadratic Lyapunov function (decay rate 1).
    shared = SwitchedSystem({"a": (np.array([[-1.0, 1.0], [-1.0, -1.0]]),),
                             "b": (np.array([[-1.0, -2.0], [2.0, -1.0]]),)},
                            {("a", "b"): np.eye(2), ("b", "a"): np.eye(2)})
    # the pair is symmetric: A2 = S A1 S^T for the rotation S (then the resets map I -> -I)
    sym = SwitchedSystem({"a": (A1,), "b": (A2,)}, {("a", "b"): np.eye(2), ("b", "a"): -np.eye(2)},
                         symmetry=Symmetry({"a": "b", "b": "a"}, {"a": ROT, "b": ROT.T}))
    return pair, shared, sym


ROT = np.array([[0.0, 1.0], [-1.0, 0.0]])
UNSTABLE_PAIR, SHARED, SYM_PAIR = _switched_systems()
# A damped oscillator with an uncertain stiffness k in [1 - rho, 1 + rho]: x'' + 0.4 x' + k x = 0.
OSC = np.array([[0.0, 1.0], [-1.0, -0.4]])
B_K, C_K = np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]])


def numpy_adjoint(system, Z: dict, W: dict) -> np.ndarray:
    """M = sum_i Phi_i (A_i Z_i + Z_i A_i^T) Phi_i^T + sum_ij (Phi_j G W G^T Phi_j^T - Phi_i W Phi_i^T),
    written out again here (one vertex per mode), independently of hybridwalk.switched.dual_check."""
    Phi = system.embeddings or {m: np.eye(system.dim(m)) for m in system.modes}
    M = sum(Phi[m] @ (system.A[m][0] @ Z[f"lyapunov[{m}][0]"] + Z[f"lyapunov[{m}][0]"] @ system.A[m][0].T)
            @ Phi[m].T for m in system.modes)
    for (i, j), G in system.resets.items():
        M = M + Phi[j] @ G @ W[(i, j)] @ G.T @ Phi[j].T - Phi[i] @ W[(i, j)] @ Phi[i].T
    return M


# A 2-state mode and a 1-state mode on the first axis; the flows share P = I, but the reset into
# the small mode doubles x_1 and the reset back keeps it, so fast switching doubles it per cycle.
A_BIG, A_SMALL = np.array([[-1.0, 0.0], [1.0, -1.0]]), np.array([[-1.0]])
EMBED = {"big": np.eye(2), "small": np.array([[1.0], [0.0]])}
RESETS = {("big", "small"): np.array([[2.0, 0.0]]), ("small", "big"): np.array([[1.0], [0.0]])}
