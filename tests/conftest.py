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


# ------------------------------------------------- a switched pair (test_lmi, test_lmi_dual)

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
