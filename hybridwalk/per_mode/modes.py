"""The per-mode certificate of a model and gain set: every number of docs/design.md §4-§5 with its method,
witness and verdict, as plain data for ``certificates/<model>/certificate.json``.

For each mode and each box (``torus``: the paper's global statement; ``limits``: regional, valid
on the largest sublevel set of the Lyapunov function (22) inside the joint box):

* alpha: sampled lower bound with witness, certified upper bound (:mod:`hybridwalk.bounds.alpha`);
* (a)  lambda_min(T) > alpha: holds when the certified lambda_min(T) exceeds the certified upper
  bound, fails when it does not exceed the attained lower bound (then no valid alpha exists),
  undecided in between;
* (a') T - blkdiag(d tau_g/dq(q), 0) > 0 on the box, certified or refuted with a witness;
* (b)  sym(R) > 0 (equivalently gamma_0 > 0; gamma > 0 in single support), certified exactly;
* the theorem's verdict: "certified" when (b) and (a) or (a') hold, else "not certified" with
  the reasons.

Plus the equilibrium residual of (17)/(29) at the nominal postures, the numerical confirmation
by simulation (:mod:`hybridwalk.per_mode.regulation`), and the reading of the paper's Table II. Wall
times are not part of the certificate (so regenerating it gives the same file).

A mirror mode (LSS, ``mirror_of = "rss"``) is the same chain in its own coordinates: its alpha
bounds, (a') and regulation runs are those of its source and are taken over, not recomputed
(listed in its record's ``reused_from_source``; see :func:`certify_modes`).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from hybridwalk.bounds import alpha as bounds
from hybridwalk.model.gains import Gains
from hybridwalk.model.chain import Model
from hybridwalk.per_mode.regulation import ClosedLoop, equilibrium, simulate_regulation
from hybridwalk.per_mode.theorems import (dissipation_matrix, stiffness_matrix, theorem_margins, uniform_K1_for_lambda)
from hybridwalk.derivation.symbolic import Derivation
from hybridwalk.model.postures import nominal_postures

__all__ = ["CertifyOptions", "TABLE_II", "certify_modes", "BOXES"]

BOXES = ("torus", "limits")
REGION = {"torus": "global (the torus [-pi, pi]^n, the paper's statement)",
          "limits": "regional (the joint-limit box: valid on the largest sublevel set of V (22) inside it)"}

#: The paper's Table II (docs/design.md §4).
TABLE_II = {
    "ds": {"alpha": 68.0360, "lambda_min_T": 128.400, "lambda_min_gamma": 1.0540},
    "ss": {"alpha": 51.2735, "lambda_min_T": 74.6880, "lambda_min_gamma": 0.5931},
}


@dataclass(frozen=True)
class CertifyOptions:
    """Tolerances and budgets; all written into certificate.json beside the numbers."""

    tol: float = 1e-3
    eig_tol: float = 1e-2  # (a') only needs lower >= 0; its margin is bracketed to 1 %
    max_boxes: int = 200_000
    max_seconds: float = 1e9  # no wall-clock budget by default: results stay deterministic
    seed: int = 0
    regulation_runs: int = 20
    regulation_duration: float = 6.0
    regulation_tolerance: float = 1e-3


def _arr(x) -> Any:
    return np.asarray(x, dtype=float).tolist()


def _alpha_record(r: bounds.AlphaBound, history: list[list[float]]) -> dict[str, Any]:
    """``history``: [boxes processed, best lower bound, boxes still open] after each round of the
    branch and bound (the last entry: the end of the run, 0 open when converged)."""
    return {"lower": r.lower, "upper": r.upper, "witness": _arr(r.witness), "method": r.method,
            "tol": r.tol, "gap": r.gap, "status": r.status, "message": r.message,
            "boxes_processed": r.boxes_processed, "box_bounds": _arr(r.box_bounds), "history": history}


def _eig_record(r: bounds.EigenCertificate) -> dict[str, Any]:
    return {"c": r.c, "lower": r.lower, "upper": r.upper, "margin": r.margin, "witness": _arr(r.witness),
            "method": r.method, "status": r.status, "message": r.message, "boxes_processed": r.boxes_processed}


def _condition_a(lam_T: float, alpha: bounds.AlphaBound) -> dict[str, Any]:
    if lam_T > alpha.upper:
        verdict, why = "holds", f"lambda_min(T) = {lam_T:.6g} > alpha_upper = {alpha.upper:.6g}"
    elif lam_T <= alpha.lower:
        verdict, why = "fails", (f"lambda_min(T) = {lam_T:.6g} <= ||d tau_g/dq(witness)|| = {alpha.lower:.6g}: "
                                 "no valid alpha exists")
    else:
        verdict, why = "undecided", f"alpha_lower = {alpha.lower:.6g} < lambda_min(T) = {lam_T:.6g} <= alpha_upper"
    return {"verdict": verdict, "margin": lam_T - alpha.upper, "relative_margin": lam_T / alpha.upper - 1,
            "reason": why}


def _theorem(a: dict, a_prime: dict, b_holds: bool, lam_R: float) -> dict[str, Any]:
    reasons = []
    if not b_holds:
        reasons.append(f"(b) fails: lambda_min(sym R) = {lam_R:.6g} <= 0")
    if a["verdict"] != "holds":
        reasons.append(f"(a) {a['verdict']}: {a['reason']}")
    if a_prime["status"] != "certified":
        reasons.append(f"(a') {a_prime['status']}: {a_prime['message']}")
    if b_holds and (a["verdict"] == "holds" or a_prime["status"] == "certified"):
        via = "(a) and (b)" if a["verdict"] == "holds" else "(a') and (b); (a) alone does not hold"
        return {"verdict": "certified", "via": via, "reasons": reasons}
    return {"verdict": "not certified", "via": None, "reasons": reasons}


def _alpha(d: Derivation, box: str, options: CertifyOptions, progress) -> tuple[bounds.AlphaBound, list]:
    """alpha on one box with its branch-and-bound history (see :func:`_alpha_record`)."""
    history: list[list[float]] = []
    user_cb = progress(f"alpha {d.mode.name} {box}") if progress else None

    def cb(n, lo, n_open):
        history.append([int(n), float(lo), int(n_open)])
        if user_cb:
            user_cb(n, lo, n_open)

    alpha = bounds.alpha_bound(d, box, tol=options.tol, max_boxes=options.max_boxes,
                               max_seconds=options.max_seconds, seed=options.seed, progress=cb)
    if not history or history[-1][0] != alpha.boxes_processed:
        history.append([int(alpha.boxes_processed), float(alpha.lower), 0])
    return alpha, history


def _a_prime(d: Derivation, T: np.ndarray, box: str, options: CertifyOptions, progress) -> dict[str, Any]:
    """Condition (a') on one box, as its certificate record."""
    user_cb = progress(f"(a') {d.mode.name} {box}") if progress else None
    return _eig_record(bounds.certify_min_eigenvalue(d, T, c=0.0, box=box, tol=options.eig_tol,
                                                     max_boxes=options.max_boxes, max_seconds=options.max_seconds,
                                                     seed=options.seed, progress=user_cb))


def _regulation(loop: ClosedLoop, g, q_d: np.ndarray, options: CertifyOptions) -> dict[str, Any]:
    """The simulated regulation runs to ``q_d``, as their certificate record."""
    reg = simulate_regulation(loop, g, q_d, runs=options.regulation_runs, duration=options.regulation_duration,
                              tolerance=options.regulation_tolerance, seed=options.seed)
    step = max(1, len(reg.t) // 60)
    return {
        "q_d": _arr(reg.q_d), "runs": int(len(reg.final_error)), "duration": float(reg.t[-1]),
        "tolerance": reg.tolerance, "converged": reg.converged,
        "initial_error_max": float(reg.initial_error.max()), "final_error_max": float(reg.final_error.max()),
        "t": _arr(reg.t[::step]), "error_norm": _arr(reg.error_norm[:, ::step]),
    }


#: What a mirror mode takes over from its source's computation (``reused_from_source``).
REUSABLE = ("alpha", "condition_a_prime", "regulation")


def certify_modes(model: Model, derivations: dict[str, Derivation], loops: dict[str, ClosedLoop],
                  gains: Gains, options: CertifyOptions = CertifyOptions(),
                  progress: Callable[[str], Callable[[int, float, float], None] | None] | None = None,
                  *, reuse_mirrors: bool = True) -> dict[str, Any]:
    """The ``modes`` and ``paper`` sections of certificate.json (see the JSON Schema).

    A mirror mode (``mirror_of``) is its source's chain re-labelled, in its own coordinates the same
    equations: its alpha bounds are the source's, and so are condition (a') and the regulation runs
    when its gains (and its regulation target in its own coordinates) are the source's. Those are
    taken over instead of computed again, listed in the record's ``reused_from_source``; everything
    else (T, R, margins, equilibria, verdicts) is computed for the mode itself. ``reuse_mirrors=False``
    computes every mode from scratch (the same numbers).
    """
    modes: dict[str, Any] = {}
    alphas: dict[tuple[str, str], bounds.AlphaBound] = {}
    parts: dict[str, dict[str, Any]] = {}  # per computed mode: what a mirror of it may take over
    for mode in sorted(model.modes, key=lambda m: m.mirror_of is not None):  # sources before mirrors
        d = derivations[mode.name]
        g = gains.mode(mode.name)
        T = stiffness_matrix(mode, g.K1)
        R = dissipation_matrix(mode, g.K2, g.K3)
        margins = theorem_margins(mode, g.K1, g.K2, g.K3)
        b_holds = margins.lambda_min_sym_R > 0
        postures = nominal_postures(model, mode.name)
        src = parts.get(mode.mirror_of) if reuse_mirrors and mode.mirror_of else None
        same_gains = src is not None and all(np.array_equal(getattr(g, k), getattr(src["gains"], k))
                                             for k in ("K1", "K2", "K3"))
        reused = set()
        per_box, own = {}, {"gains": g, "q_reg": postures[1], "alpha": {}, "a_prime": {}}
        for box in BOXES:
            if src is not None:
                alpha, history = src["alpha"][box]
                reused.add("alpha")
            else:
                alpha, history = _alpha(d, box, options, progress)
            if same_gains:
                ap = src["a_prime"][box]
                reused.add("condition_a_prime")
            else:
                ap = _a_prime(d, T, box, options, progress)
            alphas[(mode.name, box)] = alpha
            own["alpha"][box], own["a_prime"][box] = (alpha, history), ap
            a = _condition_a(margins.lambda_min_T, alpha)
            per_box[box] = {"region": REGION[box], "alpha": _alpha_record(alpha, copy.deepcopy(history)),
                            "condition_a": a, "condition_a_prime": copy.deepcopy(ap),
                            "theorem": _theorem(a, ap, b_holds, margins.lambda_min_sym_R)}
        loop = loops[mode.name]
        residuals = []
        for q in postures:
            x = equilibrium(loop, q)
            xdot = np.asarray(loop.rhs(x, q, g.K1, g.K2, g.K3)).ravel()
            residuals.append({"q_d": _arr(q), "theta_d": _arr(x[mode.n_joints:mode.n_joints + mode.n_drives]),
                              "residual": float(np.abs(xdot).max())})
        if same_gains and np.array_equal(postures[1], src["q_reg"]):
            regulation = src["regulation"]
            reused.add("regulation")
        else:
            regulation = _regulation(loop, g, postures[1], options)
        own["regulation"] = regulation
        parts[mode.name] = own
        modes[mode.name] = {
            "n_joints": mode.n_joints, "n_drives": mode.n_drives, "joints": list(mode.joint_names),
            "mirror_of": mode.mirror_of,
            **({"reused_from_source": [k for k in REUSABLE if k in reused]} if mode.mirror_of and reuse_mirrors
               else {}),
            "gains": {"K1": _arr(g.K1), "K2": _arr(g.K2), "K3": _arr(g.K3)},
            "matrices": {"S": _arr(mode.S), "T": _arr(T), "R": _arr(R)},
            "margins": {
                "lambda_min_T": {"value": margins.lambda_min_T, "method": "exact rational LDL^T of T - c I"},
                "lambda_min_sym_R": {"value": margins.lambda_min_sym_R, "method": "exact rational LDL^T"},
                "gamma": None if margins.gamma is None else {
                    "values": _arr(margins.gamma), "lambda_min": margins.lambda_min_gamma,
                    "form": "paper (15): N (D + V K2) - (V K3)^2 / 4"},
                "gamma_0": {"values": _arr(margins.gamma_0), "lambda_min": margins.lambda_min_gamma_0,
                            "form": "exact Schur complement: N0 - 1/4 S^T (V K3)^2 (D + V K2)^-1 S"},
                "condition_b": "holds" if b_holds else "fails",
            },
            "boxes": per_box,
            "equilibrium": residuals,
            "regulation": copy.deepcopy(regulation),
        }
    modes = {m.name: modes[m.name] for m in model.modes}  # the model's order
    return {"modes": modes, "paper": _paper_reading(model, gains, alphas, derivations, options)}


def _paper_reading(model: Model, gains: Gains, alphas, derivations, options: CertifyOptions) -> dict[str, Any]:
    """Table II beside ours, and the uniform K1 the paper's lambda_min(T) values imply."""
    out: dict[str, Any] = {"table_ii": TABLE_II, "recovered": {}}
    for mode in model.modes:
        if mode.mirror_of is not None:
            continue
        key = "ds" if mode.S.shape[0] != mode.S.shape[1] else "ss"
        if key in out["recovered"]:
            continue
        lam = TABLE_II[key]["lambda_min_T"]
        K1 = uniform_K1_for_lambda(mode, lam)
        T = stiffness_matrix(mode, np.full(mode.n_drives, K1))
        ours = {box: alphas[(mode.name, box)] for box in BOXES}
        a_prime = bounds.certify_min_eigenvalue(derivations[mode.name], T, c=0.0, box="limits", tol=options.eig_tol,
                                                max_boxes=options.max_boxes, max_seconds=options.max_seconds,
                                                seed=options.seed)
        out["recovered"][key] = {
            "mode": mode.name, "lambda_min_T_table_ii": lam, "uniform_K1": K1,
            "method": "brentq on lambda_min(T(K1 * ones)) = Table II value",
            "condition_a": {box: _condition_a(lam, r) for box, r in ours.items()},
            "condition_a_prime_limits": _eig_record(a_prime),
        }
    return out
