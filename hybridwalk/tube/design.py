"""The tube SDP: a clock-dependent quadratic Lyapunov function along the windows, and the result.

**Claim.** Given the windows' enclosures (:mod:`hybridwalk.tube.enclosure`: for t in window k and
|d_i| < r_i, d' in {A d + w} with A, w in interval boxes), find P_0, ..., P_K > 0 with
P(t) = (1 - s) P_k + s P_{k+1}, s = (t - t_k)/(t_{k+1} - t_k) inside window k, such that

1. (flow) the block of :func:`hybridwalk.tube.blocks.flow_block` is negative definite at both
   ends of every window, with multipliers of each end (interpolated linearly inside);
2. (box) {d^T P_k d <= 1} and {d^T P_{k+1} d <= 1} lie in the open box |d_i| < r_i of window k;
3. (initial) the initial set lies in {d^T P_0 d <= 1}; optionally (periodic) P_K > P_0.

*Why the two ends suffice.* Inside a window the enclosure data are constant and P(t), Pdot and
the multipliers are affine in t, so the flow block and the box conditions ([[P, e_i], [e_i^T,
r_i^2]] >= 0) are affine in t: a convex combination of the two ends' matrices, negative
(positive) definite when both are.

*Why this is a tube.* The flow block gives V' <= -lam (V - 1) for V = d^T P(t) d at every
(t, d) where the enclosure holds, i.e. in the window's box. Start with d(t_0) in the initial set
(V <= 1). As long as d stays in the box, V <= 1 (comparison), so d lies in the ellipsoid, which
lies in the *open* box: the first exit time from the box cannot exist (at it d would be on the
box's boundary and inside the open box). At t_k the next window's box contains the same
ellipsoid (condition 2 at both ends). So d(t) stays in {d^T P(t) d <= 1} on [t_0, t_K], and the
tube half-widths are rho_i(t) = sqrt((P(t)^-1)_ii), reported at the nodes. The claim is about
the system the enclosures were computed for (its model, its time interval, its box), and about
nothing else; with sampled enclosures (``rigorous=False``) the verdict is at best "numerical".

**Search.** For each decay lam in ``decays`` (the block is bilinear in lam and P), cvxpy with
Clarabel (then SCS, :func:`hybridwalk.switched.sdp.first_verified`), minimising sum_k sum_i
Z_k[i,i] / r_i^2 with [[P_k, I], [I, Z_k]] >= 0 (Z_k >= P_k^-1, so diag Z_k bounds the squared
half-widths); the best verified answer is kept. Every answer is re-checked
(:func:`hybridwalk.tube.check.check_tube`): float, then ball arithmetic.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Sequence

import cvxpy as cp
import numpy as np

from hybridwalk.records import as_lists
from hybridwalk.switched.sdp import SOLVERS, Attempt, exhausted_verdict, first_verified, solve
from hybridwalk.tube.blocks import CVXPY, Grouping, flow_block, forcing_columns, group_weights
from hybridwalk.tube.check import TubeCheck, check_tube
from hybridwalk.tube.enclosure import WindowEnclosure, enclose_window
from hybridwalk.tube.nominal import HermiteNominal, IntervalSystem
from hybridwalk.verdicts import Verdict

__all__ = ["Tube", "design_tube", "recheck_record"]

#: Relative margins the SDP keeps so that the rounded answer passes the strict checks.
FLOW_MARGIN = 1e-6
BOX_MARGIN = 1e-5


@dataclass(frozen=True)
class Tube:
    """A tube search's outcome; ``nodes`` (P_k), ``multipliers`` (per window: sigma_start,
    sigma_end, mu_start, mu_end), ``radii`` (K+1, n: the proved half-widths rho_i at the nodes)
    are empty unless an answer passed the check."""

    verdict: Verdict
    message: str
    windows: tuple[WindowEnclosure, ...]
    grouping: Grouping
    decay: float = 0.0
    nodes: tuple[np.ndarray, ...] = ()
    multipliers: tuple[dict[str, np.ndarray], ...] = ()
    radii: np.ndarray | None = None
    initial_ellipsoid: np.ndarray | None = None
    initial_box: np.ndarray | None = None
    periodic: bool = False
    solver: str = ""
    solver_status: str = ""
    check: TubeCheck | None = None

    def arguments(self) -> tuple[tuple, dict[str, Any]]:
        """The arguments of :func:`hybridwalk.tube.check.check_tube` for this tube."""
        return ((self.windows, self.nodes, self.multipliers, self.decay, self.grouping, self.radii),
                dict(initial_ellipsoid=self.initial_ellipsoid, initial_box=self.initial_box, periodic=self.periodic))

    def to_record(self) -> dict[str, Any]:
        opt = lambda x: None if x is None else as_lists(x)  # noqa: E731
        return {"kind": "tube", "verdict": self.verdict, "message": self.message, "solver": self.solver,
                "solver_status": self.solver_status, "grouping": self.grouping, "decay": self.decay,
                "periodic": self.periodic, "initial_ellipsoid": opt(self.initial_ellipsoid),
                "initial_box": opt(self.initial_box), "windows": [w.to_record() for w in self.windows],
                "P": [as_lists(P) for P in self.nodes],
                "multipliers": [{k: as_lists(v) for k, v in m.items()} for m in self.multipliers],
                "radii": opt(self.radii)}

    @staticmethod
    def from_record(rec: dict[str, Any]) -> "Tube":
        opt = lambda x: None if x is None else np.asarray(x, float)  # noqa: E731
        return Tube(rec["verdict"], rec["message"], tuple(WindowEnclosure.from_record(w) for w in rec["windows"]),
                    rec["grouping"], float(rec["decay"]), tuple(np.asarray(P, float) for P in rec["P"]),
                    tuple({k: np.asarray(v, float) for k, v in m.items()} for m in rec["multipliers"]),
                    opt(rec["radii"]), opt(rec["initial_ellipsoid"]), opt(rec["initial_box"]), bool(rec["periodic"]),
                    rec["solver"], rec["solver_status"])


def _problem(windows: Sequence[WindowEnclosure], decay: float, grouping: Grouping, initial_ellipsoid, initial_box,
             periodic: bool):
    """The SDP in the unknowns P~_k = s^2 P_k, s the power of 2 nearest the largest box radius (so
    the unknowns are of order 1; P = P~ / s^2 is exact); returns the problem, the P_k and the
    multipliers."""
    n, K = windows[0].A_c.shape[0], len(windows)
    s2 = float(2.0 ** np.round(np.log2(max(float(np.max(w.radius)) for w in windows)))) ** 2
    Pt = [cp.Variable((n, n), symmetric=True) for _ in range(K + 1)]
    Zt = [cp.Variable((n, n), symmetric=True) for _ in range(K + 1)]
    P = [X / s2 for X in Pt]
    mult, cons = [], []
    weight = s2 / np.max([w.radius for w in windows], axis=0) ** 2
    for k, W in enumerate(windows):
        h = W.t1 - W.t0
        Pdot = (P[k + 1] - P[k]) / h
        E, Wg = group_weights(W.A_r, grouping)
        E, F = np.array(E, float).reshape(n, -1), forcing_columns(W.w_r)
        Wg = np.array(Wg, float).reshape(E.shape[1], n)
        m = {f"{v}_{end}": cp.Variable(size, nonneg=True) if size else np.zeros(0) for end in ("start", "end")
             for v, size in (("sigma", E.shape[1]), ("mu", F.shape[1]))}
        scale = (np.abs(W.A_c).max() + 1.0 / h + decay) / s2   # of the (d, q) rows; the (v, 1) rows are of order lam
        D = np.concatenate([np.full(n + E.shape[1], scale ** -0.5), np.full(F.shape[1] + 1, max(decay, 1e-9) ** -0.5)])
        for end, node in (("start", k), ("end", k + 1)):
            sig, mu = m[f"sigma_{end}"], m[f"mu_{end}"]
            blk = flow_block(W.A_c, P[node], Pdot, decay, E, Wg.T @ sig if E.shape[1] else np.zeros(n), sig, F,
                             np.asarray(W.w_c, float).reshape(-1, 1), mu, CVXPY)
            blk = cp.multiply(np.outer(D, D), blk)       # D blk D: the same definiteness, rows of one order
            cons.append((blk + blk.T) / 2 << -FLOW_MARGIN * np.eye(blk.shape[0]))
            cons.append(cp.diag(Zt[node]) <= (1 - BOX_MARGIN) * W.radius ** 2 / s2)
        mult.append(m)
    for k in range(K + 1):   # [[P~, I], [I, Z~]] >= 0: Z~ >= P~^-1, s^2 diag Z~ bounds the squared half-widths
        cons.append(cp.bmat([[Pt[k], np.eye(n)], [np.eye(n), Zt[k]]]) >> 0)
    if initial_ellipsoid is not None:
        S0 = s2 * np.asarray(initial_ellipsoid, float)
        cons.append(S0 - Pt[0] >> FLOW_MARGIN * np.linalg.norm(S0, 2) * np.eye(n))
    if initial_box is not None:
        for signs in np.array(np.meshgrid(*[(-1.0, 1.0)] * n)).reshape(n, -1).T:
            v = signs * np.asarray(initial_box, float) / np.sqrt(s2)
            cons.append(cp.quad_form(v, Pt[0]) <= 1 - FLOW_MARGIN)
    if periodic:
        cons.append(Pt[-1] - Pt[0] >> FLOW_MARGIN * np.eye(n))
    objective = cp.Minimize(sum(cp.sum(cp.multiply(weight, cp.diag(Zk))) for Zk in Zt))
    return cp.Problem(objective, cons), P, mult


def design_tube(windows: Sequence[WindowEnclosure], *, decays: Sequence[float], grouping: Grouping = "row",
                initial_ellipsoid: np.ndarray | None = None, initial_box: np.ndarray | None = None,
                periodic: bool = False, solvers: tuple[str, ...] = SOLVERS, exact: bool = True) -> Tube:
    """Search the tube (module docstring) over ``decays``; the best (smallest half-widths)
    verified answer, or the reason there is none: "refuted" when the initial set leaves the first
    box, else "not_found" if a solver reports some decay infeasible, "solver_error" or
    "check_failed" when every decay ended so, with each decay's outcome in the message."""
    windows = tuple(windows)
    if initial_box is not None and len(initial_box) > 12:
        raise ValueError("initial_box: the vertex test is for n <= 12; use initial_ellipsoid")
    base = Tube("not_found", "", windows, grouping, initial_ellipsoid=initial_ellipsoid, initial_box=initial_box,
                periodic=periodic)
    outside = _initial_outside(windows[0].radius, initial_ellipsoid, initial_box)
    if outside:
        return replace(base, verdict="refuted", message=outside)
    best: Tube | None = None
    reasons = []
    for decay in decays:
        problem, P, mult = _problem(windows, decay, grouping, initial_ellipsoid, initial_box, periodic)

        def attempt(solver: str) -> Attempt:
            status = solve(problem, solver)
            if status not in ("solved", "inaccurate") or any(X.value is None for X in P):
                return Attempt(solver, status, False)
            nodes = tuple((X.value + X.value.T) / 2 for X in P)
            ms = tuple({k: np.maximum(np.asarray(v.value, float).ravel(), 0.0) if v.size else np.zeros(0)
                        for k, v in m.items()} for m in mult)
            try:
                radii = np.array([np.sqrt(np.maximum(np.diag(np.linalg.inv(X)), 0.0)) for X in nodes]) * (1 + 1e-7)
            except np.linalg.LinAlgError:
                return Attempt(solver, status, True)
            tube = replace(base, decay=float(decay), nodes=nodes, multipliers=ms, radii=radii, solver=solver,
                           solver_status=status)
            args, kw = tube.arguments()
            check = check_tube(*args, **kw, exact=exact)
            return Attempt(solver, status, True, replace(tube, check=check) if check.ok else None)

        attempts = first_verified(attempt, solvers)
        last = attempts[-1]
        if last.certificate is None:
            reasons.append(f"lam={decay:g}: {exhausted_verdict(attempts)} ({last.solver} {last.status})")
            continue
        t = last.certificate
        if best is None or t.radii.sum() < best.radii.sum():
            best = t
    if best is None:
        verdicts = {r.split(": ", 1)[1].split(" ")[0] for r in reasons}   # per decay
        verdict = "not_found" if "not_found" in verdicts else verdicts.pop() if len(verdicts) == 1 else "check_failed"
        return replace(base, verdict=verdict, message="no tube: " + "; ".join(reasons))
    return _judged(best)


def _initial_outside(radius: np.ndarray, initial_ellipsoid, initial_box) -> str:
    """Why no tube of this form can exist, if the initial set already leaves the first window's
    open box (the sublevel set must contain the one and lie in the other): the reason, or ""."""
    if initial_box is not None:
        bad = [i for i in range(len(radius)) if not initial_box[i] < radius[i]]
        if bad:
            i = bad[0]
            return (f"refuted: the initial box reaches |d_{i}| = {initial_box[i]:g}, not inside the window "
                    f"box's {radius[i]:g}")
    if initial_ellipsoid is not None:
        from hybridwalk.bounds.exact import arb_precision
        from hybridwalk.tube.blocks import as_arb
        import flint
        with arb_precision():
            inv = as_arb(initial_ellipsoid).inv()
            for i in range(len(radius)):
                if inv[i, i] >= flint.arb(float(radius[i])) ** 2:     # proved: half-width >= r_i
                    return (f"refuted: the initial ellipsoid's half-width in d_{i} is at least {radius[i]:g}, "
                            "the window box's")
    return ""


def _judged(tube: Tube) -> Tube:
    """The verdict of a tube whose check passed: certified only with the exact check and rigorous
    enclosures."""
    sampled = not all(w.rigorous for w in tube.windows)
    if tube.check.exact and not sampled:
        return replace(tube, verdict="certified", message=f"tube certified (lam={tube.decay:g}): {tube.check.message}")
    why = "the enclosures are sampled, not rigorous" if sampled else "the exact check did not run"
    return replace(tube, verdict="numerical", message=f"{tube.check.message}; not a certificate: {why}")


def recheck_record(record: dict[str, Any], system: IntervalSystem | None = None,
                   nominal: HermiteNominal | None = None, subdivisions: int = 8) -> Tube:
    """Re-check a stored tube from its record alone (every matrix rebuilt, float and exact); with
    ``system`` and ``nominal`` the enclosures are recomputed too and must lie inside the stored
    ones. The tube with its new verdict ("check_failed" when anything fails)."""
    tube = Tube.from_record(record)
    if not tube.nodes:
        return tube
    if system is not None and nominal is not None:
        for k, W in enumerate(tube.windows):
            if not W.contains(enclose_window(system, nominal, k, W.radius, subdivisions)):
                return replace(tube, verdict="check_failed", message=f"window {k}: the stored enclosure does not "
                                                                     "contain the recomputed one")
    args, kw = tube.arguments()
    check = check_tube(*args, **kw)
    if not check.ok:
        return replace(tube, verdict="check_failed", message=check.message, check=check)
    return _judged(replace(tube, check=check))
