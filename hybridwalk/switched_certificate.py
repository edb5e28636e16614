"""The ``switched`` section of certificate.json: DS / LSS / RSS certified together (DESIGN §7).

What each entry proves, and about which system (:mod:`hybridwalk.switched` builds them):

* ``common.linearisation``: a common quadratic Lyapunov function of the linearisations at the
  walking posture, in the physical 24-dimensional state (DS embedded, V_DS = x^T Phi^T P Phi x),
  resets included (G^T P_j G <= P_i): exponential stability under *arbitrary* switching. When the
  solver proves the LMIs infeasible, none exists (up to the solver's accuracy; nothing is
  claimed from it). ``common.gravity_ldi``: the same for the gravity LDI over the joint box; the
  linearisations belong to the LDI, so if they have no common function the LDI has none.
* ``mode_wise.gravity_ldi``: for each mode alone, one quadratic function for the whole gravity
  LDI over the joint box (S-procedure): the mode's error dynamics with the gravity stiffness any
  time-varying element of its hull over the box (inertia frozen at the posture, Coriolis term
  dropped) decay exponentially at the certified rate. ``mode_wise.linearisation``: eigenvalues.
* ``dwell_time``: Geromel-Colaneri certificates for the linearisations with the resets: every
  switching signal that stays at least T_i in mode i is exponentially stable. ``uniform``: the
  smallest T* found by bisection (the same for every mode); ``ds_given_single_support``: the
  smallest DS dwell when single support lasts at least the gait's single support;
  ``at_gait``: the certificate at the gait's shortest phases.
* ``robust_dwell`` (optional): piecewise-linear Lyapunov functions for the gravity LDIs at the
  gait's durations (robust version of ``at_gait``).
* ``tracking``: per mode, two bounds on each joint's error while the mode lasts, for a reference
  moving at |q_d'| <= r from zero error: an invariant ellipsoid (``ellipsoid``) and the exact
  worst case, the peak-to-peak gain r sum_l int |h_kl| rigorously enclosed (``l1``,
  :mod:`hybridwalk.peak`; ``l1_lower_bound`` is a rigorous lower bound on it, so the worst case
  lies between); ``bound`` is joint by joint the smaller verified one (``bound_source``). Then
  the equilibrium jumps at the switches (rigorous
  enclosure over a box of references); and their combination across switches with the
  ``at_gait`` certificate (:mod:`hybridwalk.tracking`), for the linearisations.
* ``gait_comparison``: the certified dwell times against the gait's phase durations.

Every result carries its verdict from the independent re-check (float margins; exact rational /
arb checks when ``options.exact``), the solver and its status, and every matrix the check needs,
so a third party can redo it with numpy (README, "Switched-system certificates"). No wall times.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

import numpy as np

from . import lmi, peak, tracking
from .lmi_check import ARB_PREC, FLOAT_MARGIN
from .gains import Gains
from .model import Model
from .regulation import ClosedLoop
from .switched import (GAIT_DOUBLE_SUPPORT, GAIT_SINGLE_SUPPORT, GAIT_SOURCE, SwitchedOptions, double_support_modes,
                       error_dynamics, gait_dwell, gravity_ldi, jump_enclosure, nominal_system, state_names)
from .symbolic import Derivation

__all__ = ["certify_switched", "lmi_record", "RATE_ALPHAS", "L1_OPTIONS"]

#: Decay rates tried for the per-mode rate ellipsoids, as multiples of the spectral abscissa.
RATE_ALPHAS = (1.0, 1.5)
#: Settings of the per-mode peak-to-peak gains (:func:`hybridwalk.peak.l1_gain`).
L1_OPTIONS = {"step": 2.0 ** -9, "refine": 2, "tail_tol": 1e-6}


def _arr(x) -> Any:
    return np.asarray(x, dtype=float).tolist()


def _key(t: tuple[str, str]) -> str:
    return f"{t[0]}->{t[1]}"


def lmi_record(r: lmi.LmiResult) -> dict[str, Any]:
    """An :class:`hybridwalk.lmi.LmiResult` as plain data (every matrix of the certificate)."""
    return {
        "kind": r.kind, "verdict": r.verdict, "solver": r.solver, "solver_status": r.solver_status,
        "message": r.message, "decay_rate": r.decay_rate, "dwell": r.dwell, "exact": r.exact,
        "margins": r.margins,
        "P": {m: _arr(P) for m, P in r.P.items()},
        "P_common": None if r.P_common is None else _arr(r.P_common),
        "P_nodes": None if r.P_nodes is None else {m: [_arr(X) for X in v] for m, v in r.P_nodes.items()},
        "multipliers": {k: _arr(v) for k, v in r.multipliers.items()},
        "history": [dict(h) for h in r.history],
    }


def _mode_ldi(system: lmi.SwitchedSystem, mode: str, exact: bool, done: dict[str, lmi.LmiResult]) -> lmi.LmiResult:
    """One mode's LDI certificate; a mirror image reuses its source's (mapped), re-verified."""
    sym = system.symmetry
    src = sym.modes[mode] if sym is not None else mode
    if src == mode or src not in done or not done[src].certified:
        return lmi.mode_lyapunov(system, mode, exact=exact)
    r = done[src]
    S = sym.maps[src]
    P = {mode: S @ r.P[src] @ S.T}
    mult = {k.replace(f"[{src}]", f"[{mode}]"): v for k, v in r.multipliers.items()}
    sub = lmi.SwitchedSystem({mode: system.A[mode]}, {}, {mode: system.uncertainty[mode]})
    ok, margins, ex, msg = lmi.verify(sub, P, decay_rate=r.decay_rate, multipliers=mult, exact=exact)
    return lmi.LmiResult("mode", "certified" if ok else "check_failed", r.solver, r.solver_status, P,
                         r.decay_rate, None, margins, ex, f"mirror image of the {src} certificate: {msg}",
                         multipliers=mult)


def certify_switched(model: Model, derivations: dict[str, Derivation], loops: dict[str, ClosedLoop], gains: Gains,
                     options: SwitchedOptions = SwitchedOptions(),
                     progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """The ``switched`` section of certificate.json (module docstring); deterministic."""
    say = progress or (lambda _msg: None)
    ex = options.exact
    dyn = {m: error_dynamics(model, derivations[m], loops[m], gains) for m in model.mode_names}
    nominal, ldi = nominal_system(model, dyn), gravity_ldi(model, dyn)
    gait = gait_dwell(model)

    say("switched: common quadratic Lyapunov function (linearisations)")
    common_lin = lmi.common_lyapunov(nominal, beta_tol=options.beta_tol, exact=ex, progress=say)
    if common_lin.verdict == "not_found" and common_lin.solver_status == "infeasible":
        common_ldi = {"verdict": "not_found", "solver": common_lin.solver, "solver_status": common_lin.solver_status,
                      "message": "implied: the linearisations at the posture belong to the gravity LDI, and "
                                 f"they admit no common quadratic function ({common_lin.message})"}
    else:
        say("switched: common quadratic Lyapunov function (gravity LDI)")
        common_ldi = lmi_record(lmi.common_lyapunov(ldi, beta_tol=options.beta_tol, exact=ex, progress=say))

    mode_ldi: dict[str, lmi.LmiResult] = {}
    for m in model.mode_names:
        say(f"switched: {m} alone over the joint box (gravity LDI)")
        mode_ldi[m] = _mode_ldi(ldi, m, ex, mode_ldi)

    say("switched: uniform dwell time")
    uniform = lmi.dwell_time(nominal, T_max=options.T_max, tol=options.dwell_tol, mode_dependent=False, exact=ex,
                             progress=say)
    ds = double_support_modes(model)
    ss_fixed = {m: t for m, t in gait.items() if m not in ds}
    ds_given = {m: lmi.min_dwell(nominal, m, ss_fixed, T_max=options.T_max, tol=options.dwell_tol, exact=ex,
                                 progress=say) for m in ds}
    say("switched: dwell-time certificate at the gait's phase durations")
    at_gait = lmi.dwell_certificate(nominal, gait, exact=ex)
    robust = {"verdict": "not_run", "message": "robust dwell check not requested (options.robust_segments = 0)"}
    if options.robust_segments > 0:
        K = options.robust_segments
        say(f"switched: robust dwell check at the gait ({K} segments)")
        r = lmi.robust_dwell(ldi, gait, segments=K, exact=ex)
        robust = lmi_record(r) | {"at_gait": True}
        if not r.certified:
            slow = dict.fromkeys(gait, GAIT_SINGLE_SUPPORT)
            say(f"switched: robust dwell check, every stay >= {GAIT_SINGLE_SUPPORT} s ({K} segments)")
            r2 = lmi.robust_dwell(ldi, slow, segments=K, exact=ex)
            robust["uniform_single_support"] = lmi_record(r2)

    say("switched: tracking bound")
    track = _tracking(model, derivations, dyn, nominal, at_gait, gait, options)
    out = {
        "description": "DS, LSS and RSS certified together: common and mode-wise Lyapunov functions, dwell "
                       "times, tracking bound (DESIGN §7; hybridwalk.switched_certificate).",
        "claims": _CLAIMS,
        "options": {k: getattr(options, k) for k in ("T_max", "dwell_tol", "beta_tol", "reference_rate",
                                                     "reference_radius", "robust_segments", "exact")}
        | {"float_margin": FLOAT_MARGIN, "dwell_eps": lmi.DWELL_EPS, "arb_prec": ARB_PREC,
           "solvers": list(lmi._solvers()), "scs_options": dict(lmi.SCS_OPTIONS),
           "tracking_inflation": tracking.INFLATE, "rate_alphas": list(RATE_ALPHAS),
           "l1": dict(L1_OPTIONS, decay_fractions=list(peak.DECAY_FRACTIONS))},
        "gait": {"single_support": GAIT_SINGLE_SUPPORT, "double_support": list(GAIT_DOUBLE_SUPPORT),
                 "shortest_stay": gait, "source": GAIT_SOURCE, "simulated_durations": None,
                 "simulated_note": "not yet compared with the durations of hybridwalk.sim"},
        "physical_state": state_names(model),
        "modes": {m: _mode_record(model, e) for m, e in dyn.items()},
        "resets": {_key(t): {"G": _arr(G), "kind": ("leg average (projection: the legs' difference is discarded)"
                                                     if t[1] in ds else "exact embedding (equal legs)")}
                   for t, G in nominal.resets.items()},
        "symmetry": None if nominal.symmetry is None else {
            "modes": nominal.symmetry.modes, "maps": {m: _arr(S) for m, S in nominal.symmetry.maps.items()},
            "common": _arr(nominal.symmetry.common)},
        "common": {"linearisation": lmi_record(common_lin), "gravity_ldi": common_ldi},
        "mode_wise": {
            "linearisation": {m: {"hurwitz": bool(np.linalg.eigvals(e.A).real.max() < 0),
                                  "spectral_abscissa": float(np.linalg.eigvals(e.A).real.max()),
                                  "min_abs_eigenvalue": float(np.abs(np.linalg.eigvals(e.A)).min()),
                                  "max_abs_eigenvalue": float(np.abs(np.linalg.eigvals(e.A)).max())}
                              for m, e in dyn.items()},
            "gravity_ldi": {m: lmi_record(r) for m, r in mode_ldi.items()}},
        "dwell_time": {"uniform": lmi_record(uniform),
                       "ds_given_single_support": {m: lmi_record(r) for m, r in ds_given.items()},
                       "at_gait": lmi_record(at_gait)},
        "robust_dwell": robust,
        "tracking": track,
    }
    out["gait_comparison"] = _gait_comparison(out, gait, ds)
    return out


_CLAIMS = {
    "linearisation": "x' = A_i x: the closed loop linearised at the equilibrium (q_d, theta_d, 0, 0) of each mode at "
                     "the walking crouch, shipped gains, desired gravity compensation; resets x_j = G_ij x_i.",
    "gravity_ldi": "x' = (A_center + B diag(delta) C) x, |delta_k| <= 1 time-varying: the error dynamics with the "
                   "gravity stiffness anywhere in its (rigorous) hull over the joint-limit box, exact for the "
                   "gravity nonlinearity by the mean-value theorem while q and q_d stay in the box; inertia frozen "
                   "at M(q_d), the Coriolis term (quadratic in the rates) dropped.",
    "common": "V = X^T P X (physical state) decreases in every mode and does not increase at resets: stable under "
              "arbitrary switching.",
    "dwell_time": "V_i = x^T P_i x (Geromel and Colaneri 2006 with resets): stable for every switching signal with "
                  "stays >= T_i in mode i.",
    "tracking": "first order at the crouch: bounds on the joint errors for |q_d'| <= r and the equilibrium jumps.",
}


def _mode_record(model: Model, e) -> dict[str, Any]:
    return {"coordinates": state_names(model, e.mode), "q_d": _arr(e.q_d), "x_eq": _arr(e.x_eq), "A": _arr(e.A),
            "embedding": _arr(e.embedding), "M": _arr(e.M), "K": _arr(e.K), "R": _arr(e.R),
            "ldi": {"box": _arr(e.box), "w_interval": _arr(e.w_box), "A_center": _arr(e.A_center), "B": _arr(e.B),
                    "C": _arr(e.C), "inertia": "frozen at M(q_d)",
                    "vertices": int(2 ** e.B.shape[1])},
            "rate_input": _arr(e.rate_input)}


def _tracking(model, derivations, dyn, nominal, at_gait, gait, options) -> dict[str, Any]:
    r = options.reference_rate
    per_mode = {}
    reps, _ = lmi._representatives(nominal)
    for m in model.mode_names:
        src = m if nominal.symmetry is None else next(k for k in reps if m in lmi._orbit(nominal, k))
        if src != m and src in per_mode:
            per_mode[m] = dict(per_mode[src], mirror_of=src)
            continue
        e = dyn[m]
        abscissa = -float(np.linalg.eigvals(e.A).real.max())
        trials = [lmi.rate_ellipsoid(e.A, e.rate_input, len(e.q_d), alpha=f * abscissa, blocks=(e.n // 2, e.n // 2))
                  for f in RATE_ALPHAS]
        ok = [t for t in trials if t.verified] or trials
        el = min(ok, key=lambda t: float(t.bound.max()))
        if options.exact and el.verified:
            ok_exact = lmi.rate_ellipsoid_exact(e.A, e.rate_input, el.Q, el.alpha, el.mu)
            el = dataclasses.replace(el, exact=ok_exact, verified=ok_exact,
                                     message=el.message + ("; exact check passed" if ok_exact else "; exact check FAILED"))
        l1 = peak.l1_gain(e.A, e.rate_input, np.eye(e.n)[:len(e.q_d)], **L1_OPTIONS)
        per_mode[m] = _per_mode_bound(el, l1, r) | {
            "constant_rate_lag": _arr(np.abs(np.linalg.solve(e.A, e.rate_input @ np.ones(len(e.q_d)))[:len(e.q_d)]))}
    crouch = np.array(nominal_crouch(model, dyn))
    box = np.column_stack([crouch - options.reference_radius, crouch + options.reference_radius])
    point = np.column_stack([crouch, crouch])
    jumps, jump_rec = {}, {}
    for t in nominal.resets:
        J = jump_enclosure(model, derivations, t, box)
        J0 = jump_enclosure(model, derivations, t, point, splits=1)
        jumps[t] = J
        nj = model.mode(t[1]).n_joints
        rec = {}
        for name, enc in (("at_crouch", J0), ("over_reference_box", J)):
            lo, hi = enc.hull()
            mag = np.maximum(-lo, hi)
            rec[name] = {"lo": _arr(lo), "hi": _arr(hi), "max_joint": float(mag[:nj].max()),
                         "max_motor": float(mag[nj:nj + model.mode(t[1]).n_drives].max())}
        jump_rec[_key(t)] = rec
    switched = {"verdict": "not_run", "message": f"no dwell-time certificate at the gait ({at_gait.message})"}
    if at_gait.certified:
        tb = tracking.tracking_bound(nominal, at_gait.P, at_gait.dwell, {m: e.rate_input for m, e in dyn.items()},
                                     jumps, r, {m: model.embedding(m) for m in dyn}, exact=options.exact)
        switched = {"verdict": "certified" if tb.verified else "not_found", "message": tb.message,
                    "exact": tb.exact, "dwell": tb.dwell, "c": tb.c, "alpha": tb.alpha,
                    "mu": {m: _arr(v) for m, v in tb.mu.items()}, "ellipsoid_margin": tb.margin,
                    "kappa": {_key(k): v for k, v in tb.kappa.items()}, "gamma": {_key(k): v for k, v in tb.gamma.items()},
                    "delta": {_key(k): v for k, v in tb.delta.items()}, "s": tb.s,
                    "physical": {k: _arr(v) for k, v in tb.physical.items()},
                    "max": {k: float(v.max()) for k, v in tb.physical.items()}}
    physical = np.zeros(len(model.physical_joints))
    for m, rec in per_mode.items():
        physical = np.maximum(physical, np.abs(model.embedding(m)) @ np.array(rec["bound"]))
    return {"reference_rate": r, "reference_box": _arr(box), "per_mode": per_mode,
            "per_mode_physical": _arr(physical), "per_mode_max": float(physical.max()),
            "jumps": jump_rec, "switched": switched}


def _per_mode_bound(el: lmi.RateEllipsoid, l1: peak.PeakGain, r: float) -> dict[str, Any]:
    """One mode's joint-error bounds for |q_d'| <= r: the invariant ellipsoid's and the exact
    worst case (peak-to-peak gain, rigorously enclosed); ``bound`` is, joint by joint, the
    smaller of the verified ones (``bound_source`` says which)."""
    valid = {name: np.asarray(b, float) for name, b, ok in (("l1", l1.upper, l1.verified),
                                                              ("ellipsoid", el.bound, el.verified)) if ok}
    if valid:
        names = list(valid)
        stack = np.array([valid[k] for k in names])
        best, source = stack.min(axis=0), [names[i] for i in stack.argmin(axis=0)]
    else:
        best, source = np.full(len(el.bound), np.inf), ["none"] * len(el.bound)
    return {"verified": bool(valid), "exact": bool(valid) and all(l1.verified if k == "l1" else bool(el.exact)
                                                                  for k in set(source)),
            "bound_per_rate": _arr(best), "bound": _arr(best * r), "bound_source": source,
            "l1_bound_per_rate": _arr(l1.upper), "l1_bound": _arr(l1.upper * r),
            "l1_lower_bound": _arr(l1.lower * r),
            "l1": {"verified": l1.verified, "message": l1.message, "lyapunov": l1.lyapunov, "decay_rate": l1.decay_rate,
                   "P": _arr(l1.P), "horizon": l1.horizon, "step": l1.step, "refine": l1.refine,
                   "undecided": l1.undecided, "lower_per_rate": _arr(l1.lower), "tail_per_rate": _arr(l1.tail),
                   "entry_upper_per_rate": _arr(l1.entry_upper)},
            "ellipsoid": {"verified": el.verified, "exact": el.exact, "message": el.message,
                          "solver_status": el.solver_status, "alpha": el.alpha, "mu": _arr(el.mu), "Q": _arr(el.Q),
                          "relative_margin": el.margin, "bound_per_rate": _arr(el.bound), "bound": _arr(el.bound * r)}}


def nominal_crouch(model: Model, dyn) -> np.ndarray:
    """The physical posture of the linearisation (the same for every mode: checked)."""
    qs = [model.embedding(m) @ e.q_d for m, e in dyn.items()]
    if any(not np.allclose(q, qs[0]) for q in qs):
        raise ValueError("the modes' walking postures differ in physical coordinates")
    return qs[0]


def _gait_comparison(out: dict, gait: dict[str, float], ds: tuple[str, ...]) -> dict[str, Any]:
    rows = []
    u = out["dwell_time"]["uniform"]
    ss_min, ds_min = GAIT_SINGLE_SUPPORT, GAIT_DOUBLE_SUPPORT[0]
    covered = False
    if u["verdict"] == "certified":
        T = max(u["dwell"].values())
        covered = T <= min(ss_min, ds_min)
        rows.append({"what": "uniform dwell time T* (linearisations)", "certified": T,
                     "gait": f"SS {ss_min} s, DS {GAIT_DOUBLE_SUPPORT[0]}-{GAIT_DOUBLE_SUPPORT[1]} s",
                     "covers": covered})
    else:
        rows.append({"what": "uniform dwell time T* (linearisations)", "certified": None, "gait": "", "covers": False})
    for m, r in out["dwell_time"]["ds_given_single_support"].items():
        T = r["dwell"][m] if r["verdict"] == "certified" else None
        rows.append({"what": f"{m} dwell time when single support lasts >= {ss_min} s", "certified": T,
                     "gait": f"DS {ds_min} s", "covers": T is not None and T <= ds_min})
    g = out["dwell_time"]["at_gait"]
    rows.append({"what": "certificate at the gait's shortest phases (linearisations)",
                 "certified": g["verdict"] == "certified", "gait": str(gait), "covers": g["verdict"] == "certified"})
    rb = out["robust_dwell"]
    rows.append({"what": "robust certificate at the gait (gravity LDI over the joint box)", "certified": rb["verdict"],
                 "gait": str(gait), "covers": rb["verdict"] == "certified"})
    if "uniform_single_support" in rb:
        r2 = rb["uniform_single_support"]
        rows.append({"what": f"robust certificate, every stay >= {ss_min} s (gravity LDI over the joint box)",
                     "certified": r2["verdict"], "gait": f"DS {ds_min} s", "covers": False})
    if covered:
        T = max(u["dwell"].values())
        statement = (f"The certified dwell times cover the walk: for the linearisations at the crouch every switching "
                     f"signal that stays at least T* = {T:.3g} s in each mode is exponentially stable, and the gait "
                     f"stays {ss_min} s in single support and {ds_min}-{GAIT_DOUBLE_SUPPORT[1]} s in double "
                     "support. No common quadratic Lyapunov function exists, so this dwell time is needed: switching "
                     "faster than the modes settle is not covered.")
    else:
        statement = ("The certified dwell times do NOT cover the walk's phase durations for the linearisations; "
                     "see the rows for how close they get.")
    lone = all(r["verdict"] == "certified" for r in out["mode_wise"]["gravity_ldi"].values())
    if rb["verdict"] != "certified":
        statement += (f" Over the joint box (gravity LDI) each mode alone is {'' if lone else 'not all '}certified; "
                      "the switched gravity LDI is not certified at the gait: "
                      + ("the robust dwell check was not run (--robust-dwell)." if rb["verdict"] == "not_run" else
                         f"the robust dwell check at the gait's durations failed ({rb.get('message', '')})."))
        r2 = rb.get("uniform_single_support")
        if r2 is not None:
            statement += (f" With every stay >= {ss_min} s it is {'certified' if r2['verdict'] == 'certified' else 'not certified either'}"
                          f" ({r2['message']}).")
    else:
        statement += " The switched gravity LDI over the joint box is certified at the gait's durations as well."
    return {"covered": covered, "rows": rows, "statement": statement,
            "simulated": "not yet compared with the durations of hybridwalk.sim"}
