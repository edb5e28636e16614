"""Feasibility study for the certified tube (issue 14): how much contraction a time-varying
quadratic metric gives along COMAN's walk, sampled and as the rigorous interval bound would see it.

    python benchmarks/study_tube.py [--window-ms 2] [--stride 20]

Nothing here is a certificate, and nothing in the package uses it. It takes the middle RSS phase
of the default 10 s chain walk (shipped gains) and the closed loop's Jacobian A(t) along the
simulated states (CasADi, the generated functions, the continuous-time law). The metric P(t)
comes from the backward Lyapunov differential equation -P' = (A + lam I)^T P + P (A + lam I) + Q
(lam = 2.5 1/s, Q = diag(1 on angles, 1e-4 on rates)), integrated at 0.05 ms. Per window of
``--window-ms`` (every ``--stride``-th window), with P linear between the window's ends and the
state in the window's box widened by r on angles and 10 r on rates, it reports the contraction
rate c = max lambda_max(L^-1 (P' + J^T P + P J) L^-T) / 2 (P = L L^T):

* sampled: J at the window's own states and at 12 random points of the box (a lower estimate of
  the worst c; not rigorous);
* majorant: J's entrywise hull from the same points, c at its centre plus the spectral norm of
  |L^-1| (R^T |P| + |P| R) |L^-T| / 2, what an entrywise interval enclosure gives at best.

A negative c means the metric contracts. The table goes to benchmarks/results/study_tube.md.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import scipy.linalg as sl

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from _results import Run, Table  # noqa: E402
from hybridwalk.model.chain import load_model  # noqa: E402
from hybridwalk.model.gains import load_gains  # noqa: E402
from hybridwalk.model.modes import embedding  # noqa: E402
from hybridwalk.walk.artifacts import open_artifacts  # noqa: E402
from hybridwalk.walk.gait import default_walk  # noqa: E402
from hybridwalk.walk.sim import simulate  # noqa: E402

LAM = 2.5
RADII = (0.0, 0.003, 0.01)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--window-ms", type=int, default=2)
    ap.add_argument("--stride", type=int, default=20)
    args = ap.parse_args()
    run = Run("study_tube", ("numpy", "casadi", "scipy"))
    model = load_model("coman")
    artifacts, gains = open_artifacts(model, ROOT / "derivations" / "coman"), load_gains(None, model)
    result = simulate(artifacts, gains, default_walk(artifacts))
    segments = [s for s in result.segments() if s[0] == "rss"]
    mode, a, b = segments[len(segments) // 2]
    g = gains.mode(mode)
    x, qd = ca.SX.sym("x", 24), ca.SX.sym("qd", 6)
    u = artifacts.function(mode, "control")(qd, x[0:6], x[6:12], x[12:18], x[18:24], g.K1, g.K2, g.K3)
    jac = ca.Function("J", [x, qd], [ca.jacobian(artifacts.function(mode, "forward_dynamics")(x, u), x)])
    i0, i1 = np.searchsorted(result.t, a - 1e-9), np.searchsorted(result.t, b - 1e-9)
    X = result.x[i0:i1] @ np.linalg.pinv(embedding(model, mode)).T
    QD = result.q_d[i0:i1] @ np.linalg.pinv(model.embedding(mode)).T
    dt, K = float(result.t[1] - result.t[0]), len(X)
    A = np.array([np.array(jac(X[k], QD[k])) for k in range(K)])
    Q = np.diag(np.concatenate([np.ones(12), 1e-4 * np.ones(12)]))
    shift = LAM * np.eye(24)
    P = sl.solve_continuous_lyapunov((A[-1] + shift).T, -Q)
    Ps = [P] * K
    for k in range(K - 1, 0, -1):
        for _ in range(20):
            P = P + dt / 20 * ((A[k] + shift).T @ P + P @ (A[k] + shift) + Q)
        Ps[k - 1] = P
    rng = np.random.default_rng(0)
    h = args.window_ms
    rows = []
    for r in RADII:
        sampled = majorant = -np.inf
        for k0 in range(0, K - h - 1, args.stride):
            P0, P1 = Ps[k0], Ps[k0 + h]
            dP = (P1 - P0) / (h * dt)
            pad = np.concatenate([r * np.ones(12), 10 * r * np.ones(12)])
            lo, hi = X[k0:k0 + h + 1].min(0) - pad, X[k0:k0 + h + 1].max(0) + pad
            points = [X[k0 + j] for j in range(h + 1)] + [lo + (hi - lo) * rng.random(24) for _ in range(12)]
            Js = np.array([np.array(jac(p, QD[k0])) for p in points])
            Jc, R = (Js.max(0) + Js.min(0)) / 2, (Js.max(0) - Js.min(0)) / 2
            for Pk in (P0, P1):
                Li = np.linalg.inv(np.linalg.cholesky(Pk))
                rate = lambda J: np.linalg.eigvalsh(Li @ (dP + J.T @ Pk + Pk @ J) @ Li.T).max() / 2  # noqa: E731
                sampled = max(sampled, max(rate(J) for J in Js))
                spread = np.abs(Li) @ (R.T @ np.abs(Pk) + np.abs(Pk) @ R) @ np.abs(Li.T)
                majorant = max(majorant, rate(Jc) + np.linalg.norm(spread, 2) / 2)
        rows.append((f"{r:g}", f"{sampled:+.3g}", f"{majorant:+.3g}"))
        print(rows[-1], flush=True)
    cond = max(np.linalg.cond(Ps[k]) for k in range(0, K, 100))
    run.write([Table(f"Contraction rate c (1/s) of the Lyapunov-DE metric along COMAN's {mode.upper()} phase "
                     f"{a:.3f}-{b:.3f} s ({h} ms windows, every {args.stride}th; cond(P) up to {cond:.2g})",
                     ("tube pad r (rad; 10 r on rates)", "sampled (not rigorous)", "entrywise interval majorant"),
                     rows, notes=("Negative: the metric contracts. A feasibility study, not a certificate "
                                  "(docs/switched.md; issue 14).",))])


if __name__ == "__main__":
    main()
