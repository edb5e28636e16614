"""Feasibility study for the certified tube (issue 14): how much contraction a time-varying
quadratic metric gives along COMAN's walk, and what the SDP-designed metric of hybridwalk.tube
gives on one phase.

    python benchmarks/study_tube.py [--window-ms 2] [--stride 20] [--part 0.1,0.13] [--tube-window-ms 5]
                                    [--radii 0.0005,0.001,0.002,0.005] [--decays 2,8] [--tau 0.01]
                                    [--solvers CLARABEL] [--initial 0.125]

Nothing here is a certificate, and nothing in the package uses it.

**Part 1, the Lyapunov-DE metric.** It takes the middle RSS phase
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

A negative c means the metric contracts.

**Part 2, the SDP-designed metric** (:func:`hybridwalk.tube.design.design_tube`) on a part of
the same phase (``--part``, seconds after the phase starts), model: the chain plant's RSS mode
dynamics with the unsaturated control law, one phase, no switching, the FSM not involved. The
nominal is the continuous-time closed loop (RK4 at 0.1 ms) from the simulated state at the part's
start (the simulation holds the voltage over each 1 ms step: a forcing of about 2 rad/s^2 on the
motor rates against the continuous law), as the cubic Hermite spline through its 1 ms samples
(slopes f(t_k, x_k)), q_d(t) linear between the 1 ms samples. Coordinates (the physical scaling, every
window's box the cube |zeta_i| <= r): zeta = (q, s (theta - q), tau q', tau s (theta' - q'))
for the deviations, link angles in rad, the spring deflection theta - q scaled by
s = P / (V K1) (a unit of deflection makes the spring torque the position loop makes from 1 rad
of error), rates times the time constant tau (``--tau``). The enclosures are **sampled**, not
rigorous: the Jacobian's entrywise hull over the window's simulated states and 48 random points
of the box (24 of them corners), the defect f(t, p(t)) - p'(t) at three points inside each 1 ms piece; so the
verdict is at best "numerical" even when the LMIs pass the exact check. For each r: the verdict
(the best decay lam over ``--decays``, lam the decay margin of V in 1/s: V' <= -lam (V - 1)),
the largest half-width of the link angles and of any coordinate over the part (rad, zeta
units), the largest eigenvalue of the normalised flow blocks, the Jacobian spread (row sums of
A_r, 1/s) and the defect. A "solver_error" is Clarabel's NumericalError: no answer either way. The last row drops the
Jacobian's spread (A = the mean of its values at the window's nominal states): the
clock-dependent metric of the nominal's linear time-varying part alone, for comparison.
The tables go to benchmarks/results/study_tube.md.
"""

from __future__ import annotations

import argparse
import sys
import time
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
from hybridwalk.tube.design import design_tube  # noqa: E402
from hybridwalk.tube.enclosure import WindowEnclosure  # noqa: E402
from hybridwalk.tube.nominal import HermiteNominal  # noqa: E402
from hybridwalk.walk.sim import simulate  # noqa: E402

LAM = 2.5
RADII = (0.0, 0.003, 0.01)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--window-ms", type=int, default=2)
    ap.add_argument("--stride", type=int, default=20)
    ap.add_argument("--part", default="0.1,0.13")
    ap.add_argument("--tube-window-ms", type=int, default=5)
    ap.add_argument("--radii", default="0.0005,0.001,0.002,0.005")
    ap.add_argument("--decays", default="2,8")
    ap.add_argument("--tau", type=float, default=0.01)
    ap.add_argument("--solvers", default="CLARABEL")
    ap.add_argument("--initial", type=float, default=0.125)
    args = ap.parse_args()
    run = Run("study_tube", ("numpy", "casadi", "scipy", "cvxpy", "clarabel"))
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
    part = tuple(float(v) for v in args.part.split(","))
    sdp = sdp_table(model, gains, mode, result, a, part, args)
    run.write([Table(f"Contraction rate c (1/s) of the Lyapunov-DE metric along COMAN's {mode.upper()} phase "
                     f"{a:.3f}-{b:.3f} s ({h} ms windows, every {args.stride}th; cond(P) up to {cond:.2g})",
                     ("tube pad r (rad; 10 r on rates)", "sampled (not rigorous)", "entrywise interval majorant"),
                     rows, notes=("Negative: the metric contracts. A feasibility study, not a certificate "
                                  "(docs/switched.md; issue 14).",)), sdp])


def sdp_table(model, gains, mode: str, result, phase_start: float, part: tuple[float, float], args) -> Table:
    """Part 2 of the module docstring: the SDP-designed tube on ``part`` of the phase, per radius."""
    g = gains.mode(mode)
    x, qd = ca.SX.sym("x", 24), ca.SX.sym("qd", 6)
    artifacts = open_artifacts(model, ROOT / "derivations" / "coman")
    u = artifacts.function(mode, "control")(qd, x[0:6], x[6:12], x[12:18], x[18:24], g.K1, g.K2, g.K3)
    fx = artifacts.function(mode, "forward_dynamics")(x, u)
    F = ca.Function("F", [x, qd], [fx, ca.jacobian(fx, x)])
    E = np.linalg.pinv(embedding(model, mode))
    t_all, X_all = result.t, result.x @ E.T
    QD_all = result.q_d @ np.linalg.pinv(model.embedding(mode)).T
    i0 = int(np.searchsorted(t_all, phase_start + part[0] - 1e-9))
    i1 = int(np.searchsorted(t_all, phase_start + part[1] - 1e-9))
    step = args.tube_window_ms                       # samples (1 ms) per window
    i1 = i0 + step * ((i1 - i0) // step)
    qd_at = lambda t: np.array([np.interp(t, t_all, QD_all[:, j]) for j in range(6)])  # noqa: E731
    md = model.mode(mode)
    s = np.asarray(md.P, float) / (np.asarray(md.V, float) * np.asarray(g.K1, float))
    T = np.block([[np.eye(6), np.zeros((6, 18))], [np.eye(6), np.eye(6), np.zeros((6, 12))],
                  [np.zeros((6, 12)), np.eye(6), np.zeros((6, 6))], [np.zeros((6, 12)), np.eye(6), np.eye(6)]])
    M = T @ np.diag(np.concatenate([np.ones(6), 1 / s, np.full(6, 1 / args.tau), 1 / (args.tau * s)]))  # x = M zeta
    Mi = np.linalg.inv(M)
    nodes = t_all[i0:i1 + 1]                          # the spline's nodes: every 1 ms sample
    Xn = [X_all[i0]]                                  # the continuous-time law from the simulated state (RK4, 0.1 ms)
    for k in range(len(nodes) - 1):
        xk, dt = Xn[-1], (nodes[k + 1] - nodes[k]) / 10
        for j in range(10):
            tj = nodes[k] + j * dt
            f = lambda xx, tt: np.asarray(F(xx, qd_at(tt))[0]).ravel()  # noqa: E731
            k1 = f(xk, tj)
            k2 = f(xk + dt / 2 * k1, tj + dt / 2)
            k3 = f(xk + dt / 2 * k2, tj + dt / 2)
            xk = xk + dt / 6 * (k1 + 2 * k2 + 2 * k3 + f(xk + dt * k3, tj + dt))
        Xn.append(xk)
    Xn = np.array(Xn)
    drift = float(np.abs(Xn[:, :6] - X_all[i0:i1 + 1, :6]).max())
    slopes = np.array([np.asarray(F(Xn[k], qd_at(nodes[k]))[0]).ravel() for k in range(len(nodes))])
    nominal = HermiteNominal(nodes, Xn, slopes)
    sat = np.abs(result.u[i0:i1] - result.u_raw[i0:i1]).max()
    solvers = tuple(args.solvers.split(","))
    rng = np.random.default_rng(0)
    rows = []
    radii = [float(v) for v in args.radii.split(",")]
    for r, certain in [(r, False) for r in radii] + [(radii[0], True)]:
        windows, spread = [], 0.0
        for w in range(0, len(nodes) - 1, step):
            ts = nodes[w:w + step + 1]
            centres = Xn[w:w + step + 1]
            corners = [rng.choice([-1.0, 1.0], 24) for _ in range(24)] + [rng.uniform(-1, 1, 24) for _ in range(24)]
            pts = [(c, tc) for c, tc in zip(centres, ts)] + [(centres[j % len(ts)] + M @ (r * z), ts[j % len(ts)])
                                                             for j, z in enumerate(corners)]
            Js = np.array([Mi @ np.asarray(F(p, qd_at(tp))[1]) @ M for p, tp in pts])
            defects = [np.zeros(24)]                  # zero at the nodes (slopes f(t_k, x_k))
            for k in range(w, w + step):
                for frac in (0.25, 0.5, 0.75):
                    u = frac * (nodes[k + 1] - nodes[k])
                    _, _, dp, _ = nominal.over(k, u, u)
                    xt = nominal(np.array([nodes[k] + u]))[0]
                    defects.append(Mi @ (np.asarray(F(xt, qd_at(nodes[k] + u))[0]).ravel() - (dp.lo + dp.hi) / 2))
            defects = np.array(defects)
            Jc, Jr = (Js.max(0) + Js.min(0)) / 2, (Js.max(0) - Js.min(0)) / 2
            Jr[np.abs(Jr) < 1e-12 * np.abs(Jc).max()] = 0.0
            if certain:                                # the nominal's linearisation only (no enclosure)
                Jc, Jr = np.mean(Js[:len(ts)], axis=0), np.zeros_like(Jr)
            spread = max(spread, float(np.abs(Jr).sum(1).max()))
            windows.append(WindowEnclosure(float(ts[0]), float(ts[-1]), np.full(24, r), Jc, Jr,
                                           (defects.max(0) + defects.min(0)) / 2, (defects.max(0) - defects.min(0)) / 2,
                                           rigorous=False))
        start = time.perf_counter()
        tube = design_tube(windows, decays=[float(v) for v in args.decays.split(",")],
                           initial_ellipsoid=np.eye(24) / (args.initial * r) ** 2, grouping="row", solvers=solvers)
        took = time.perf_counter() - start
        flow = max((v for k, v in tube.check.margins.items() if k.startswith("flow")), default=np.nan) \
            if tube.check else np.nan
        joints = f"{tube.radii[:, :6].max():.3g}" if tube.radii is not None else "-"
        every = f"{tube.radii.max():.3g}" if tube.radii is not None else "-"
        rows.append((f"{r:g}" + (" (A_r = 0: the LTV part only)" if certain else ""), tube.verdict, f"{tube.decay:g}" if tube.nodes else "-", joints, every,
                     f"{flow:.2g}", f"{spread:.3g}", f"{max(w.w_r.max() for w in windows):.3g}", f"{took:.0f}",
                     tube.message[:160]))
        print(rows[-1], flush=True)
    return Table(f"The SDP-designed tube (hybridwalk.tube) on COMAN's {mode.upper()} phase, "
                 f"{part[0]:g}-{part[1]:g} s after its start ({args.tube_window_ms} ms windows, tau = {args.tau:g} s, "
                 f"sampled enclosures; voltage saturation in the part: {sat:.2g} V; nominal vs simulated link angles: "
                 f"{drift:.2g} rad)",
                 ("box r (zeta units)", "verdict", "decay lam (1/s)", "largest link-angle half-width (rad)",
                  "largest half-width (zeta)", "largest flow-block eigenvalue", "max row sum of Jacobian spread",
                  "largest defect radius", "solve + check (s)", "message"),
                 rows, notes=(f"Initial set: the ball |zeta| <= {args.initial:g} r (the continuous law's own flow takes a "
                              "ball of r/2 out of the box r within 10 ms: the transient growth in these coordinates is "
                              "about 4x). Sampled enclosures: the verdict is at most "
                              "'numerical'; nothing here is a certificate for COMAN's walk (issue 14).",))


if __name__ == "__main__":
    main()
