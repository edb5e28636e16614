"""The rigorous funnel (hybridwalk.tube.funnel) on COMAN's right-support phase: what closes and
what does not (issue 14). A measurement, not a certificate.

    python benchmarks/study_funnel.py [--start 5.41] [--ms 20] [--per-ms 10] [--radii 1e-5,3e-5,1e-4,3e-4]
                                      [--decay 2]

Model: the RSS mode chain (support foot held), the paper's PDD law with gravity compensation at
the planned reference q_d(t) (the Hermite spline through the default walk's 1 ms samples), no
voltage saturation, one phase, no switching. Nominal: RK4 from the motor equilibrium at q_d(start)
(q' = q_d', motor rates = link rates), one step per window of 1/``--per-ms`` ms. Metric: the
backward Lyapunov DE with decay ``--decay`` in z = (q, s delta, tau q', tau s delta'). For each box
half-width r (every coordinate of z), over the ``--ms`` ms:

* the rate bound c (1/s, max over windows), rigorous (:func:`hybridwalk.tube.funnel.window_bounds`),
  against the largest rate sampled at 10 random points of each of 20 windows' boxes;
* the defect bound omega (metric units per s, max over windows), rigorous, against the defect
  sampled at 5 points of each of those windows;
* the half-width factor (max of sqrt((P^-1)_ii)), the funnel's verdict from its largest start
  set, and the gap: the defect bound times the half-width factor over -c, divided by r (the
  funnel's equilibrium half-width against the box; below 1 is needed, with a contracting c).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from _results import Run, Table  # noqa: E402
from hybridwalk.model.chain import load_model  # noqa: E402
from hybridwalk.model.gains import load_gains  # noqa: E402
from hybridwalk.tube import funnel as fu  # noqa: E402
from hybridwalk.tube.closed_loop import ModeLoop  # noqa: E402
from hybridwalk.tube.nominal import HermiteNominal  # noqa: E402
from hybridwalk.walk.artifacts import open_artifacts  # noqa: E402
from hybridwalk.walk.gait import default_walk  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--start", type=float, default=5.41)
    ap.add_argument("--ms", type=int, default=20)
    ap.add_argument("--per-ms", type=int, default=10)
    ap.add_argument("--radii", default="1e-5,3e-5,1e-4,3e-4")
    ap.add_argument("--decay", type=float, default=2.0)
    ap.add_argument("--defect-pieces", type=int, default=100)
    args = ap.parse_args()
    run = Run("study_funnel", ("numpy", "casadi", "scipy"))
    model = load_model("coman")
    artifacts = open_artifacts(model, ROOT / "derivations" / "coman")
    walk = default_walk(artifacts)
    mode, gains = model.mode("rss"), load_gains(None, model).mode("rss")
    i0 = int(np.searchsorted(walk.t, args.start - 1e-9))
    tr, qr = walk.t[i0 - 2:i0 + args.ms + 3], walk.reference("rss")[i0 - 2:i0 + args.ms + 3]
    reference = HermiteNominal(tr, qr, np.gradient(qr, tr, axis=0))
    loop = ModeLoop(artifacts, mode, gains, reference)
    T, Ti = fu.deflection_scaling(mode, gains)
    theta = np.array(artifacts.function("rss", "theta_d")(qr[2])).ravel()
    y0 = np.concatenate([qr[2], theta - qr[2], reference.m[2], np.zeros(6)])
    nominal = fu.nominal_along(loop, y0, fu.refined_nodes(reference, 2, 2 + args.ms, args.per_ms))
    A = np.einsum("ij,njk,kl->nil", Ti, loop.jacobian_float(nominal.x.T), T)
    P = fu.lyapunov_metric(A, nominal.t, args.decay)
    K, h = len(nominal.t) - 1, np.diff(nominal.t)
    probe = np.linspace(0, K - 1, 20).astype(int)
    rng = np.random.default_rng(0)
    true_defect = _sampled_defect(loop, nominal, P, Ti, probe, rng)
    rows = []
    for r in (float(v) for v in args.radii.split(",")):
        radius = np.full(24, r)
        start = time.perf_counter()
        parts = [fu.window_bounds(loop, reference, nominal, T, Ti, P, radius, np.arange(c, min(c + 100, K)),
                                  args.defect_pieces)
                 for c in range(0, K, 100)]
        took = time.perf_counter() - start
        b = fu.WindowBounds.joined(parts)
        F = fu.check_funnel(b, h, fu.largest_start(b, h), args.decay)
        print("rho0", F.rho0, "max link half-width", F.half_widths[:, :6].max() if F.rho0 > 0 else None, flush=True)
        sampled = _sampled_rate(loop, nominal, P, T, Ti, radius, probe, rng)
        c = float(b.rate.max())
        gap = f"{float(b.defect.max()) * float(b.half_width.max()) / -c / r:.3g}" if c < 0 else "no contraction"
        rows.append((f"{r:g}", f"{c:+.3g}", f"{sampled:+.3g}", f"{float(b.defect.max()):.3g}", f"{true_defect:.3g}",
                     f"{float(b.half_width.max()):.3g}", F.verdict, gap, f"{1e3 * took / K:.1f}"))
        print(rows[-1], flush=True)
    run.write([Table(f"COMAN RSS, {args.start:g}-{args.start + args.ms / 1000:g} s of the default walk's reference: "
                     f"{K} windows of {1 / args.per_ms:g} ms, decay {args.decay:g} 1/s (rigorous bounds against "
                     "sampled values)",
                     ("box half-width r (z)", "rate bound c (1/s)", "sampled rate (1/s)", "defect bound (metric/s)",
                      "sampled defect (metric/s)", "half-width factor", "funnel verdict", "gap (need < 1)",
                      "ms per window"),
                     rows, notes=("The rate bound is the centred form with the preconditioned second derivatives "
                                  "(hybridwalk.tube.closed_loop); the defect bound is first order in the window "
                                  "(|w| <= (h/2) |w'| over the window). A funnel needs c < 0 and a gap below 1. "
                                  "Nothing here is a certificate for COMAN's walk (issue 14).",))])


def _sampled_rate(loop, nominal, P, T, Ti, radius, probe, rng) -> float:
    worst = -np.inf
    for k in probe:
        h = nominal.t[k + 1] - nominal.t[k]
        Pdot = (P[k + 1] - P[k]) / h
        for _ in range(10):
            y = nominal(np.array([nominal.t[k] + h * rng.uniform()]))[0] + T @ (radius * rng.uniform(-1, 1, len(radius)))
            Jz = Ti @ loop.jacobian_float(y[:, None])[0] @ T
            for Pe in (P[k], P[k + 1]):
                Li = np.linalg.inv(np.linalg.cholesky(Pe))
                worst = max(worst, np.linalg.eigvalsh(Li @ (Pdot + Jz.T @ Pe + Pe @ Jz) @ Li.T).max() / 2)
    return float(worst)


def _sampled_defect(loop, nominal, P, Ti, probe, rng) -> float:
    worst = 0.0
    for k in probe:
        h = nominal.t[k + 1] - nominal.t[k]
        for u in h * rng.uniform(size=5):
            t = nominal.t[k] + u
            _, _, dp, _ = nominal.over(k, u, u)
            w = Ti @ (loop.f(t, nominal(np.array([t]))[0]) - dp.lo)
            worst = max(worst, float(np.sqrt(w @ P[k] @ w)))
    return worst


if __name__ == "__main__":
    main()
