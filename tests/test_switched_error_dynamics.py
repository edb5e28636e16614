"""Switched COMAN: the error dynamics against the mechanics, the resets against the embeddings,
the jump enclosure against samples, mode-wise results against the per-mode theorems, the
committed certificate against a numpy-only re-check (docs/switched.md's), and its tampered copy."""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import jsonschema
import numpy as np
import pytest

from hybridwalk.switched.dwell import dwell_certificate
from hybridwalk.switched.lyapunov import common_lyapunov, mode_lyapunov
from hybridwalk.cli import main
from hybridwalk.report.recheck import recheck
from hybridwalk.bounds.enclosure import ChainHessian
from hybridwalk.model.gains import load_gains
from hybridwalk.per_mode.regulation import closed_loop, equilibrium
from hybridwalk.switched.error_dynamics import error_dynamics, gravity_ldi, jump_enclosure, mirror_symmetry, nominal_system
from hybridwalk.walk.gait import completed_stays, planned_gait, walk_gait
from hybridwalk.model.modes import pseudo_inverse, reset_maps, switching_graph

ROOT = Path(__file__).resolve().parents[1]
CERT = ROOT / "certificates" / "coman" / "certificate.json"
SCHEMA = json.loads((ROOT / "hybridwalk" / "schemas" / "certificate.schema.json").read_text())


@pytest.fixture(scope="module")
def dyn(coman, coman_derivations, coman_functions):
    gains = load_gains(None, coman)
    loops = {m: closed_loop(coman_derivations[m].mode, coman_functions[m]) for m in coman.mode_names}
    return {m: error_dynamics(coman, coman_derivations[m], loops[m], gains) for m in coman.mode_names}


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["rss", "lss", "ds"])
def test_linearisation_is_the_mechanics(mode, dyn, coman_derivations):
    """The CasADi Jacobian equals [[0, I], [-Mb^-1 (T - blkdiag(H, 0)), -Mb^-1 R]], and the LDI at
    delta = delta(q_d) reproduces it: the LDI contains the linearisation at the posture."""
    e = dyn[mode]
    j = len(e.q_d)
    n = e.n // 2
    Mb = np.zeros((n, n))
    Mb[:j, :j] = e.M
    Mb[j:, j:] = np.diag(coman_derivations[mode].mode.J)
    top = np.hstack([np.zeros((n, n)), np.eye(n)])
    formula = np.vstack([top, np.hstack([-np.linalg.solve(Mb, e.K), -np.linalg.solve(Mb, e.R)])])
    np.testing.assert_allclose(e.A, formula, rtol=1e-12, atol=1e-9 * np.abs(e.A).max())
    h = ChainHessian(coman_derivations[mode])
    phi = h._phi(e.q_d)
    w = h.g * (h.A * np.cos(phi) - h.B * np.sin(phi))
    lo, hi = e.w_box.T
    assert np.all((lo <= w) & (w <= hi))
    delta = (w - (lo + hi) / 2) / ((hi - lo) / 2)
    np.testing.assert_allclose(e.A_center + e.B @ np.diag(delta) @ e.C, e.A, rtol=1e-12,
                               atol=1e-9 * np.abs(e.A).max())


def test_rate_input_is_the_derivative_of_the_equilibrium(coman, dyn, coman_derivations, coman_functions):
    for m, e in dyn.items():
        loop = closed_loop(coman_derivations[m].mode, coman_functions[m])
        h = 1e-6
        fd = np.column_stack([(equilibrium(loop, e.q_d + h * u) - equilibrium(loop, e.q_d - h * u)) / (2 * h)
                              for u in np.eye(len(e.q_d))])
        np.testing.assert_allclose(-e.rate_input, fd, atol=1e-7)


def test_resets_keep_the_physical_state(coman, dyn, rng):
    """DS -> SS is exact; SS -> DS is the orthogonal projection onto equal legs."""
    G = reset_maps(coman)
    assert set(G) == set(switching_graph(coman)) == {("ds", "rss"), ("ds", "lss"), ("rss", "ds"), ("lss", "ds")}
    for (i, j), Gij in G.items():
        Phi_i, Phi_j = dyn[i].embedding, dyn[j].embedding
        x = rng.normal(size=Phi_i.shape[1])
        if i == "ds":
            np.testing.assert_allclose(Phi_j @ (Gij @ x), Phi_i @ x, atol=1e-15)
        else:
            Pi = Phi_j @ pseudo_inverse(Phi_j)
            np.testing.assert_allclose(Pi @ Pi, Pi, atol=1e-15)
            np.testing.assert_allclose(Phi_j @ (Gij @ x), Pi @ (Phi_i @ x), atol=1e-15)
    assert mirror_symmetry(coman) is not None and nominal_system(coman, dyn).symmetry is not None


def test_jump_enclosure_contains_sampled_jumps(coman, coman_derivations, coman_functions, rng):
    crouch = np.array([-0.2, 0.4, -0.2, -0.2, 0.4, -0.2])
    box = np.column_stack([crouch - 0.1, crouch + 0.1])
    loops = {m: closed_loop(coman_derivations[m].mode, coman_functions[m]) for m in coman.mode_names}
    for t in (("ds", "rss"), ("lss", "ds")):
        J = jump_enclosure(coman, coman_derivations, t, box)
        lo, hi = J.hull()
        G = reset_maps(coman)[t]
        for _ in range(40):
            q = rng.uniform(box[:, 0], box[:, 1])
            xi = equilibrium(loops[t[0]], pseudo_inverse(coman.embedding(t[0])) @ q)
            xj = equilibrium(loops[t[1]], pseudo_inverse(coman.embedding(t[1])) @ q)
            D = G @ xi - xj
            assert np.all((lo <= D) & (D <= hi))
        assert np.max(hi - lo) < 0.5                       # and it is not vacuous


@pytest.mark.slow
def test_mode_wise_results_agree_with_the_per_mode_theorems(coman, dyn):
    """Every mode the per-mode certificate proves stable (Theorems 1/2, committed certificate) is
    Hurwitz at the crouch and has a verified quadratic Lyapunov function for its gravity LDI over
    the joint box (LSS by the mirror map of RSS)."""
    per_mode = json.loads(CERT.read_text())["modes"]
    ldi = gravity_ldi(coman, dyn)
    for m, e in dyn.items():
        assert per_mode[m]["boxes"]["limits"]["theorem"]["verdict"] == "certified"
        assert np.linalg.eigvals(e.A).real.max() < 0
    for m in ("rss", "ds"):
        r = mode_lyapunov(ldi, m, exact=(m == "ds"))
        assert r.verdict == "certified" and r.decay_rate > 0, r.message


@pytest.mark.slow
def test_planned_gait_is_the_trajectory_generators(coman, coman_artifacts):
    """The planned stays equal the phases hybridwalk.walk.trajectory plans for the default walk (its
    shortest DS and SS stretches, read off the planned phase list)."""
    from hybridwalk.walk.trajectory import WalkOptions, plan_walk

    walk = plan_walk(coman_artifacts, WalkOptions.for_duration(10.0))
    shortest = {}
    for m, a, b in walk.phases:
        shortest[m] = min(shortest.get(m, np.inf), b - a)
    assert planned_gait(coman) == pytest.approx(shortest, abs=1e-9)
    assert planned_gait(coman) == {"rss": 1.0, "lss": 1.0, "ds": 0.25}


@pytest.mark.slow
def test_walk_gait_reads_the_simulated_switches(coman, coman_artifacts):
    """Shortest completed stays from the switch times of an independent run of the same walk;
    the envelope holds every sample of q and q_d (mode coordinates) and the crouch."""
    from hybridwalk.walk.sim import simulate
    from hybridwalk.walk.trajectory import WalkOptions, plan_walk

    gains = load_gains(None, coman)
    g = walk_gait(coman_artifacts, gains)
    result = simulate(coman_artifacts, gains, plan_walk(coman_artifacts, WalkOptions.for_duration(10.0)))
    times = [0.0] + [s.t for s in result.switches]
    modes = ["ds"] + [s.target for s in result.switches]
    stays = {}
    for m, a, b in zip(modes, times, times[1:]):
        stays[m] = min(stays.get(m, np.inf), b - a)
    assert g.simulated == pytest.approx(stays, abs=2e-3)
    assert g.shortest() == {m: min(g.planned[m], g.simulated[m]) for m in g.planned}
    n = len(coman.physical_joints)
    for k, m in enumerate(("ds", "lss", "rss")):
        sel = result.mode == k
        q = result.x[sel, :n] @ pseudo_inverse(coman.embedding(m)).T
        env = g.envelope[m]
        assert np.all(q >= env[:, 0] - 1e-12) and np.all(q <= env[:, 1] + 1e-12)
        assert np.all(coman.mode(m).limits[:, 0] <= env[:, 0]) and np.all(env[:, 1] <= coman.mode(m).limits[:, 1])
    assert completed_stays([("ds", 0.0, 1.0), ("rss", 1.0, 2.0), ("ds", 2.0, 2.1)]) == {"ds": 1.0, "rss": 1.0}


@pytest.mark.slow
def test_dwell_certificate_at_the_gait(coman, dyn):
    nominal = nominal_system(coman, dyn)
    gait = planned_gait(coman)
    r = dwell_certificate(nominal, gait, exact=True)
    assert r.verdict == "certified" and r.exact is True
    np.testing.assert_allclose(r.P["lss"], r.P["rss"])


@pytest.mark.slow
def test_no_common_lyapunov_function_for_the_linearisations(coman, dyn):
    r = common_lyapunov(nominal_system(coman, dyn))
    assert r.verdict == "not_found" and r.solver_status == "infeasible" and not r.P


# ---------------------------------------------------------------- the committed certificate


def _readme_check() -> str:
    text = (ROOT / "docs" / "switched.md").read_text()
    section = text[text.index("## Re-checking it with numpy alone"):]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def _run_readme(folder: Path, capsys) -> str:
    cwd = os.getcwd()
    os.chdir(folder)
    try:
        exec(compile(_readme_check(), "docs/switched.md", "exec"), {})
    finally:
        os.chdir(cwd)
    return capsys.readouterr().out


@pytest.mark.slow
def test_committed_switched_certificate_rechecks_with_numpy_alone(capsys):
    cert = json.loads(CERT.read_text())
    jsonschema.validate(cert, SCHEMA)
    sw = cert["switched"]
    assert sw["dwell_time"]["uniform"]["verdict"] == "certified"
    assert sw["dwell_time"]["uniform"]["exact"] is True
    recheck(cert, CERT)  # what `hybridwalk report` runs on every stored certificate
    out = _run_readme(ROOT, capsys)
    lines = out.strip().splitlines()
    assert len(lines) == 1 + len(sw["mode_wise"]["gravity_ldi"]) and all(line.endswith("True") for line in lines)


@pytest.mark.parametrize("where", ["dwell", "ldi"])
def test_a_tampered_switched_certificate_fails(where, tmp_path, capsys):
    cert = json.loads(CERT.read_text())
    sw = cert["switched"]
    if where == "dwell":
        P = sw["dwell_time"]["uniform"]["P"]["ds"]
        P[0][0] *= 0.5
    else:
        P = sw["mode_wise"]["gravity_ldi"]["ds"]["P"]["ds"]
        P[2][2] *= 0.5
    (tmp_path / "certificates" / "coman").mkdir(parents=True)
    (tmp_path / "certificates" / "coman" / "certificate.json").write_text(json.dumps(cert))
    out = _run_readme(tmp_path, capsys)
    assert "False" in out


@pytest.mark.slow
def test_switched_flag_on_a_single_mode_model(tmp_path, capsys):
    gains = tmp_path / "gains.toml"
    gains.write_text('format = "hybridwalk-gains"\nformat_version = 1\nmodel = "pendulum1"\n'
                     '[modes.ss]\nK1 = [20.0]\nK2 = [1.0]\nK3 = [0.5]\n')
    code = main(["certify", "--model", "pendulum1", "--gains", str(gains), "--out", str(tmp_path), "--switched"])
    assert code == 0
    assert "switched: not applicable" in capsys.readouterr().out
    assert "switched" not in json.loads((tmp_path / "pendulum1" / "certificate.json").read_text())


def test_the_jump_bound_is_an_upper_bound_in_exact_arithmetic(rng):
    """JumpEnclosure.bound: above the exact maximum of sqrt(v^T P v) over every box's vertices
    (vertex values in exact rationals, python-flint), and within 1e-12 relative of it, for a
    badly conditioned P (eigenvalues 1e-6 .. 1e6) where float rounding is largest."""
    import flint

    from hybridwalk.bounds.exact import to_fmpq
    from hybridwalk.switched.error_dynamics import JumpEnclosure

    n, boxes = 5, 3
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    P = Q @ np.diag(np.logspace(-6, 6, n)) @ Q.T
    P = (P + P.T) / 2
    lo = rng.normal(size=(boxes, n))
    hi = lo + rng.random((boxes, n))
    bound = JumpEnclosure(("a", "b"), np.zeros((n, 2)), lo, hi).bound(P)
    Pq = [[to_fmpq(x) for x in row] for row in P]
    best = flint.fmpq(0)
    for a, b in zip(lo, hi):
        for k in range(2 ** n):
            v = [to_fmpq(b[i] if k >> i & 1 else a[i]) for i in range(n)]
            q = sum((v[i] * Pq[i][j] * v[j] for i in range(n) for j in range(n)), flint.fmpq(0))
            best = max(best, q)
    assert to_fmpq(bound) ** 2 >= best
    assert bound <= float(best) ** 0.5 * (1 + 1e-12)


def test_the_jump_bound_skips_only_boxes_that_cannot_raise_it(rng):
    """JumpEnclosure.bound enumerates boxes by a cheap upper bound and stops when it falls below
    the best term: the same float as every box's vertices enumerated (the terms spelt out here),
    for many small boxes (most are skipped) and for wide ones, with a badly conditioned P."""
    from hybridwalk.switched.error_dynamics import JumpEnclosure

    n = 7
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    P = Q @ np.diag(np.logspace(-4, 4, n)) @ Q.T
    P = (P + P.T) / 2
    signs = np.array(np.meshgrid(*[[0, 1]] * n, indexing="ij")).reshape(n, -1).T == 1
    gamma = (2 * n + 2) * 2.0 ** -53 / (1 - (2 * n + 2) * 2.0 ** -53)
    for width in (1e-3, 1.0):
        lo = rng.normal(size=(300, n))
        hi = lo + width * rng.random((300, n))
        best = 0.0
        for a, b in zip(lo, hi):
            V = np.where(signs, b, a)
            m = np.maximum(np.abs(a), np.abs(b))
            best = max(best, float(((V @ P) * V).sum(axis=1).max()) + 2 * gamma * float(m @ np.abs(P) @ m))
        assert JumpEnclosure(("a", "b"), np.zeros((n, 2)), lo, hi).bound(P) == np.nextafter(np.sqrt(best), np.inf)
