"""The ``switched`` section of certificate.json: DS / LSS / RSS certified together (DESIGN §7).

What each entry proves, and about which system (:mod:`hybridwalk.switched.error_dynamics` builds them):

* ``common.linearisation``: a common quadratic Lyapunov function of the linearisations at the
  walking posture, in the physical 24-dimensional state (DS embedded, V_DS = x^T Phi^T P Phi x),
  resets included (G^T P_j G <= P_i): exponential stability under *arbitrary* switching. When the
  solver reports the LMIs infeasible, that is only the solver's word; ``common.linearisation_dual``
  then carries a certificate of infeasibility (dual matrices Z_i >= 0 per mode, W_ij >= 0 per
  reset with M = sum_i Phi_i (A_i Z_i + Z_i A_i^T) Phi_i^T + sum_ij (Phi_j G W G^T Phi_j^T -
  Phi_i W Phi_i^T) positive definite, :func:`hybridwalk.switched.dual.common_infeasibility`), re-checked in
  floating point and exactly: it proves that no P >= 0, P != 0, satisfies He(P_i A_i) <= 0 in
  every mode and the reset inequalities, and the messages say "proved infeasible" only when it
  passed. ``common.gravity_ldi``: the same for the gravity LDI over the joint box; the
  linearisations belong to the LDI, so if they have no common function the LDI has none.
* ``mode_wise.gravity_ldi``: for each mode alone, one quadratic function for the whole gravity
  LDI over the joint box (S-procedure): the mode's error dynamics with the gravity stiffness any
  time-varying element of its hull over the box (inertia frozen at the posture, Coriolis term
  dropped) decay exponentially at the certified rate; ``mode_wise.gravity_ldi_walk_envelope``: the
  same over the envelope of the simulated default walk (q and q_d, widened by
  ``options.envelope_margin``). ``mode_wise.linearisation``: eigenvalues.
* ``dwell_time``: Geromel-Colaneri certificates for the linearisations with the resets: every
  switching signal that stays at least T_i in mode i is exponentially stable. ``uniform``: the
  smallest T* found by bisection (the same for every mode); ``ds_given_single_support``: the
  smallest DS dwell when single support lasts at least the gait's single support;
  ``at_gait``: the certificate at the gait's shortest stays. The stays are those of the default
  walk (:class:`hybridwalk.walk.gait.GaitTiming`: planned by the trajectory generator and simulated
  by the closed loop, the shorter of the two per mode).
* ``robust_dwell`` (optional, ``options.robust_segments``): piecewise-linear Lyapunov functions
  for the gravity LDIs (``walk_envelope`` and ``joint_box``) at the gait's shortest stays (robust
  version of ``at_gait``); where that fails, ``ds_dwell``: the shortest certified DS dwell with
  single support at the gait (bisection, :func:`hybridwalk.switched.dwell.robust_min_dwell`): how close it gets.
* ``tracking``: per mode, two bounds on each joint's error while the mode lasts, for a reference
  moving at |q_d'| <= r from zero error: an invariant ellipsoid (``ellipsoid``) and the exact
  worst case, the peak-to-peak gain r sum_l int |h_kl| rigorously enclosed (``l1``,
  :mod:`hybridwalk.switched.peak`; ``l1_lower_bound`` is a rigorous lower bound on it, so the worst case
  lies between); ``bound`` is joint by joint the smaller verified one (``bound_source``). Then
  the equilibrium jumps at the switches (rigorous
  enclosure over a box of references); and their combination across switches with the
  ``at_gait`` certificate (:mod:`hybridwalk.switched.tracking`), for the linearisations.
* ``gait_comparison``: the certified dwell times against the walk's shortest stays, row by row,
  and a plain statement; ``covered`` says whether the linearisations' certificate holds there.

Every result carries its verdict from the independent re-check (float margins; exact rational /
arb checks when ``options.exact``), the solver and its status, and every matrix the check needs,
so a third party can redo it with numpy (README, "Switched-system certificates"). No wall times.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

import numpy as np

from hybridwalk.bounds.exact import ARB_PREC
from hybridwalk.switched import peak, tracking
from hybridwalk.switched.check import FLOAT_MARGIN, verify
from hybridwalk.switched.dual import DualResult, common_infeasibility
from hybridwalk.switched.dwell import DWELL_EPS, dwell_certificate, dwell_time, min_dwell, robust_dwell, robust_min_dwell
from hybridwalk.switched.ellipsoid import RateEllipsoid, rate_ellipsoid, rate_ellipsoid_exact
from hybridwalk.switched.lyapunov import LmiResult, common_lyapunov, mode_lyapunov
from hybridwalk.switched.sdp import SCS_OPTIONS
from hybridwalk.switched.systems import SwitchedSystem, orbit, representatives
from hybridwalk.model.gains import Gains
from hybridwalk.model.chain import Model
from hybridwalk.per_mode.regulation import ClosedLoop
from hybridwalk.switched.error_dynamics import SwitchedOptions, error_dynamics, gravity_ldi, jump_enclosure, nominal_system
from hybridwalk.walk.gait import GaitTiming, planned_gait
from hybridwalk.model.modes import double_support_modes, state_names
from hybridwalk.derivation.symbolic import Derivation

__all__ = ["certify_switched", "gains_comparison", "infeasibility_note", "RATE_ALPHAS", "L1_OPTIONS"]

#: Decay rates tried for the per-mode rate ellipsoids, as multiples of the spectral abscissa. One
#: trial: the ellipsoids are the cross-check of the exact worst case (:mod:`hybridwalk.switched.peak`),
#: which is the reported bound, so a second SDP per mode would only refine a figure not used.
RATE_ALPHAS = (1.5,)
#: Settings of the per-mode peak-to-peak gains (:func:`hybridwalk.switched.peak.l1_gain`).
L1_OPTIONS = {"step": 2.0 ** -9, "refine": 2, "tail_tol": 1e-6}


def _arr(x) -> Any:
    return np.asarray(x, dtype=float).tolist()


def _key(t: tuple[str, str]) -> str:
    return f"{t[0]}->{t[1]}"


def infeasibility_note(dual: DualResult | None) -> str:
    """How firmly "no common quadratic Lyapunov function" is established: proved only by a dual
    certificate that passed its check (exactly, or in floating point only)."""
    if dual is not None and dual.certified:
        return ("proved infeasible (dual certificate verified, exact)" if dual.exact else
                "proved infeasible (dual certificate verified in floating point; exact check not run)")
    why = "" if dual is None else f"; {dual.message}"
    return f"reported infeasible by the solver, not independently proved{why}"


def _common(nominal: SwitchedSystem, ldi: SwitchedSystem, options: SwitchedOptions,
            say: Callable[[str], None]) -> tuple[dict[str, Any], DualResult | None]:
    """The ``common`` section: CQLF of the linearisations, its dual certificate when the solver
    reports the LMIs infeasible, and the gravity LDI's (implied, or searched)."""
    ex = options.exact
    say("switched: common quadratic Lyapunov function (linearisations)")
    lin = common_lyapunov(nominal, beta_tol=options.beta_tol, exact=ex, progress=say, solvers=options.solvers)
    out: dict[str, Any] = {"linearisation": lin.to_record()}
    dual = None
    if lin.verdict == "not_found" and lin.solver_status == "infeasible":
        say("switched: certificate of infeasibility of the common function (dual, linearisations)")
        dual = common_infeasibility(nominal, exact=ex, solvers=options.solvers)
        note = infeasibility_note(dual)
        out["linearisation"]["message"] += f"; {note}"
        out["linearisation_dual"] = dual.to_record()
        out["gravity_ldi"] = {"verdict": "not_found", "solver": lin.solver, "solver_status": lin.solver_status,
                              "message": "implied: the linearisations at the posture belong to the gravity LDI, "
                                         f"and they admit no common quadratic function ({note})"}
    else:
        say("switched: common quadratic Lyapunov function (gravity LDI)")
        out["gravity_ldi"] = common_lyapunov(ldi, beta_tol=options.beta_tol, exact=ex, progress=say,
                                             solvers=options.solvers).to_record()
    return out, dual


def _mode_ldi(system: SwitchedSystem, mode: str, exact: bool, done: dict[str, LmiResult],
              solvers: tuple[str, ...]) -> LmiResult:
    """One mode's LDI certificate; a mirror image reuses its source's (mapped), re-verified."""
    sym = system.symmetry
    src = sym.modes[mode] if sym is not None else mode
    if src == mode or src not in done or not done[src].certified:
        return mode_lyapunov(system, mode, exact=exact, solvers=solvers)
    r = done[src]
    S = sym.maps[src]
    P = {mode: S @ r.P[src] @ S.T}
    mult = {k.replace(f"[{src}]", f"[{mode}]"): v for k, v in r.multipliers.items()}
    sub = SwitchedSystem({mode: system.A[mode]}, {}, {mode: system.uncertainty[mode]})
    check = verify(sub, P, decay_rate=r.decay_rate, multipliers=mult, exact=exact)
    return LmiResult("mode", "certified" if check.ok else "check_failed", r.solver, r.solver_status, P,
                     r.decay_rate, None, check.margins, check.exact,
                     f"mirror image of the {src} certificate: {check.message}", multipliers=mult)


def _envelope_box(model: Model, gait: GaitTiming, mode: str, margin: float) -> np.ndarray:
    """The walk's envelope of a mode (q, q_d and the crouch) widened by ``margin``, inside the joint limits."""
    lim, env = model.mode(mode).limits, gait.envelope[mode]
    return np.column_stack([np.maximum(lim[:, 0], env[:, 0] - margin), np.minimum(lim[:, 1], env[:, 1] + margin)])


def certify_switched(model: Model, derivations: dict[str, Derivation], loops: dict[str, ClosedLoop], gains: Gains,
                     options: SwitchedOptions = SwitchedOptions(), progress: Callable[[str], None] | None = None,
                     *, gait: GaitTiming | None = None,
                     compare: tuple[Gains, GaitTiming, str] | None = None) -> dict[str, Any]:
    """The ``switched`` section of certificate.json (module docstring); deterministic.

    ``gait``: the phase durations to read the certificates against (:func:`hybridwalk.walk.gait.walk_gait`
    for the planned and simulated default walk); default the planned gait alone. ``compare``:
    other gains (e.g. from ``hybridwalk tune --switched``), their own walk's timing and where they
    come from, judged the same way over the joint box (:func:`gains_comparison`), in ``retune``."""
    say = progress or (lambda _msg: None)
    ex = options.exact
    if gait is None:
        gait = GaitTiming(planned_gait(model), None, "planned: hybridwalk.walk.trajectory.WalkOptions() (not simulated)")
    stays = gait.shortest()
    dyn = {m: error_dynamics(model, derivations[m], loops[m], gains) for m in model.mode_names}
    nominal, ldi = nominal_system(model, dyn), gravity_ldi(model, dyn)
    boxes = {"joint_box": (dyn, ldi)}
    if gait.envelope is not None and options.envelope_margin is not None:
        dyn_w = {m: error_dynamics(model, derivations[m], loops[m], gains,
                                   box=_envelope_box(model, gait, m, options.envelope_margin)) for m in model.mode_names}
        boxes["walk_envelope"] = (dyn_w, gravity_ldi(model, dyn_w))

    common, dual = _common(nominal, ldi, options, say)

    mode_ldi: dict[str, dict[str, LmiResult]] = {}
    for box, (_, system) in boxes.items():
        mode_ldi[box] = {}
        for m in model.mode_names:
            say(f"switched: {m} alone over the {box.replace('_', ' ')} (gravity LDI)")
            mode_ldi[box][m] = _mode_ldi(system, m, ex, mode_ldi[box], options.solvers)

    say("switched: uniform dwell time")
    uniform = dwell_time(nominal, T_max=options.T_max, tol=options.dwell_tol, mode_dependent=False, exact=ex,
                         progress=say, solvers=options.solvers)
    ds = double_support_modes(model)
    ss_fixed = {m: t for m, t in stays.items() if m not in ds}
    ds_given = {m: min_dwell(nominal, m, ss_fixed, T_max=options.T_max, tol=options.dwell_tol, exact=ex,
                             progress=say, solvers=options.solvers) for m in ds}
    say("switched: dwell-time certificate at the gait's shortest stays")
    at_gait = dwell_certificate(nominal, stays, exact=ex, solvers=options.solvers)
    robust: dict[str, Any] = {"verdict": "not_run",
                              "message": "robust dwell check not requested (options.robust_segments = 0)"}
    if options.robust_segments > 0:
        robust = _robust(boxes, stays, ds, options, say)

    say("switched: tracking bound")
    track = _tracking(model, derivations, dyn, nominal, at_gait, stays, options)
    out = {
        "description": "DS, LSS and RSS certified together: common and mode-wise Lyapunov functions, dwell "
                       "times, tracking bound (DESIGN §7; hybridwalk.switched.certificate).",
        "claims": _CLAIMS,
        "options": {k: getattr(options, k) for k in ("T_max", "dwell_tol", "beta_tol", "reference_rate",
                                                     "reference_radius", "robust_segments", "robust_tol",
                                                     "envelope_margin", "exact")}
        | {"float_margin": FLOAT_MARGIN, "dwell_eps": DWELL_EPS, "arb_prec": ARB_PREC,
           "solvers": list(options.solvers), "scs_options": dict(SCS_OPTIONS),
           "tracking_inflation": tracking.INFLATE, "rate_alphas": list(RATE_ALPHAS),
           "l1": dict(L1_OPTIONS, decay_fractions=list(peak.DECAY_FRACTIONS))},
        "gait": {"planned": gait.planned, "simulated": gait.simulated, "shortest_stay": stays, "source": gait.source,
                 "envelope": None if gait.envelope is None else {m: _arr(v) for m, v in gait.envelope.items()}},
        "physical_state": state_names(model),
        "modes": {m: _mode_record(model, e, {b: d[m] for b, (d, _) in boxes.items() if b != "joint_box"})
                  for m, e in dyn.items()},
        "resets": {_key(t): {"G": _arr(G), "kind": ("leg average (projection: the legs' difference is discarded)"
                                                     if t[1] in ds else "exact embedding (equal legs)")}
                   for t, G in nominal.resets.items()},
        "symmetry": None if nominal.symmetry is None else {
            "modes": nominal.symmetry.modes, "maps": {m: _arr(S) for m, S in nominal.symmetry.maps.items()},
            "common": _arr(nominal.symmetry.common)},
        "common": common,
        "mode_wise": {
            "linearisation": {m: {"hurwitz": bool(np.linalg.eigvals(e.A).real.max() < 0),
                                  "spectral_abscissa": float(np.linalg.eigvals(e.A).real.max()),
                                  "min_abs_eigenvalue": float(np.abs(np.linalg.eigvals(e.A)).min()),
                                  "max_abs_eigenvalue": float(np.abs(np.linalg.eigvals(e.A)).max())}
                              for m, e in dyn.items()},
            "gravity_ldi": {m: r.to_record() for m, r in mode_ldi["joint_box"].items()},
            "gravity_ldi_walk_envelope": ({m: r.to_record() for m, r in mode_ldi["walk_envelope"].items()}
                                          if "walk_envelope" in mode_ldi else None)},
        "dwell_time": {"uniform": uniform.to_record(),
                       "ds_given_single_support": {m: r.to_record() for m, r in ds_given.items()},
                       "at_gait": at_gait.to_record()},
        "robust_dwell": robust,
        "tracking": track,
    }
    out["gait_comparison"] = _gait_comparison(out, gait, stays, dual)
    if compare is not None:
        out["retune"] = gains_comparison(model, derivations, loops, *compare, options, say,
                                         baseline=(mode_ldi["joint_box"], robust.get("joint_box")))
    return out


def gains_comparison(model: Model, derivations: dict[str, Derivation], loops: dict[str, ClosedLoop], gains: Gains,
                     gait: GaitTiming, source: str, options: SwitchedOptions = SwitchedOptions(),
                     progress: Callable[[str], None] | None = None, *, baseline=None) -> dict[str, Any]:
    """Other gains judged like the certified ones over the joint box: each mode's certified LDI
    decay rate and, with ``options.robust_segments``, the robust certificate at their own walk's
    shortest stays and the shortest certified DS dwell (how close they get to covering it).
    ``baseline``: the certified gains' (mode-wise LDI results, joint-box robust record), for the
    statement."""
    say = progress or (lambda _msg: None)
    dyn = {m: error_dynamics(model, derivations[m], loops[m], gains) for m in model.mode_names}
    ldi = gravity_ldi(model, dyn)
    done: dict[str, LmiResult] = {}
    for m in model.mode_names:
        say(f"switched, compared gains: {m} alone over the joint box (gravity LDI)")
        done[m] = _mode_ldi(ldi, m, options.exact, done, options.solvers)
    stays = gait.shortest()
    ds = double_support_modes(model)
    out: dict[str, Any] = {
        "source": source,
        "gains": {m: {"K1": _arr(g.K1), "K2": _arr(g.K2), "K3": _arr(g.K3)} for m, g in gains.modes.items()},
        "gait": {"planned": gait.planned, "simulated": gait.simulated, "shortest_stay": stays, "source": gait.source},
        "mode_wise": {m: {"verdict": r.verdict, "decay_rate": r.decay_rate, "exact": r.exact} for m, r in done.items()},
        "robust_dwell": {"verdict": "not_run", "message": "options.robust_segments = 0"}}
    if options.robust_segments > 0:
        out["robust_dwell"] = _robust({"joint_box": (dyn, ldi)}, stays, ds, options, say)
    out["statement"] = _comparison_statement(out, ds, baseline)
    return out


def _comparison_statement(out: dict, ds: tuple[str, ...], baseline) -> str:
    parts = [f"Gains from {out['source']}:"]
    base_ldi, base_robust = baseline if baseline is not None else ({}, None)
    for m, r in out["mode_wise"].items():
        if m in ds or not any(k for k in out["mode_wise"] if k != m and k in ds):
            b = base_ldi.get(m)
            was = f" (certified gains: {b.decay_rate:.4g} 1/s)" if b is not None and b.certified else ""
            parts.append(f"{m.upper()} LDI decay rate over the joint box "
                         + (f"{r['decay_rate']:.4g} 1/s{was};" if r["verdict"] == "certified" else "not certified;"))
    stays = out["gait"]["shortest_stay"]
    parts.append(f"their walk's shortest stays {_fmt(stays)}.")
    rb = out["robust_dwell"].get("joint_box")
    if rb is not None:
        ok = rb["at_gait"]["verdict"] == "certified"
        text = f"Over the joint box the switched gravity LDI is {'certified' if ok else 'NOT certified'} at those stays"
        d = rb.get("ds_dwell")
        if d is not None and d["verdict"] == "certified":
            m = d["mode"]
            text += f"; the shortest certified {m.upper()} dwell is {d['dwell'][m]:.3g} s against their walk's {stays[m]:.3g} s"
            bd = (base_robust or {}).get("ds_dwell")
            if bd is not None and bd["verdict"] == "certified":
                text += f" (certified gains: {bd['dwell'][m]:.3g} s)"
        parts.append(text + ".")
    return " ".join(parts)


def _robust(boxes: dict, stays: dict[str, float], ds: tuple[str, ...], options: SwitchedOptions,
            say: Callable[[str], None]) -> dict[str, Any]:
    """Piecewise-linear certificates of the gravity LDIs at the gait's shortest stays, per box; on
    the joint box, when that fails, the shortest certified DS dwell with single support at the gait."""
    K, ex = options.robust_segments, options.exact
    out: dict[str, Any] = {"segments": K}
    for box, (_, system) in boxes.items():
        say(f"switched: robust dwell check at the gait, {box.replace('_', ' ')} ({K} segments)")
        r = robust_dwell(system, stays, segments=K, exact=ex, solvers=options.solvers)
        rec: dict[str, Any] = {"at_gait": r.to_record()}
        if not r.certified and ds:
            m = ds[0]
            fixed = {k: t for k, t in stays.items() if k not in ds}
            hi = max(fixed.values())
            r2 = robust_min_dwell(system, m, fixed, stays[m], hi, segments=K, tol=options.robust_tol, exact=ex,
                                  progress=say, solvers=options.solvers)
            rec["ds_dwell"] = r2.to_record() | {"mode": m, "single_support": fixed}
        out[box] = rec
    ok = [b for b in boxes if out[b]["at_gait"]["verdict"] == "certified"]
    out["verdict"] = "certified" if ok else "not_found"
    out["message"] = (f"certified at the gait's shortest stays over: {', '.join(ok)}" if ok else
                      "not certified at the gait's shortest stays over any box")
    return out


_CLAIMS = {
    "linearisation": "x' = A_i x: the closed loop linearised at the equilibrium (q_d, theta_d, 0, 0) of each mode at "
                     "the walking crouch, shipped gains, desired gravity compensation; resets x_j = G_ij x_i.",
    "gravity_ldi": "x' = (A_center + B diag(delta) C) x, |delta_k| <= 1 time-varying: the error dynamics with the "
                   "gravity stiffness anywhere in its (rigorous) hull over a box of joint angles, exact for the "
                   "gravity nonlinearity by the mean-value theorem while q and q_d stay in the box; inertia frozen "
                   "at M(q_d), the Coriolis term (quadratic in the rates) dropped. Two boxes: the joint-limit box "
                   "(modes.<m>.ldi) and the simulated default walk's envelope of q and q_d widened by "
                   "options.envelope_margin (modes.<m>.ldi_walk_envelope; valid while the walk stays inside it).",
    "common": "V = X^T P X (physical state) decreases in every mode and does not increase at resets: stable under "
              "arbitrary switching.",
    "common_dual": "dual matrices Z_i, W_ij >= 0 with the adjoint matrix M positive definite: no P >= 0, P != 0, has "
                   "He(P_i A_i) <= 0 in every mode and G^T P_j G <= P_i at every reset, so no common quadratic "
                   "Lyapunov function exists for the linearisations.",
    "dwell_time": "V_i = x^T P_i x (Geromel and Colaneri 2006 with resets): stable for every switching signal with "
                  "stays >= T_i in mode i.",
    "tracking": "first order at the crouch: bounds on the joint errors for |q_d'| <= r and the equilibrium jumps.",
}


def _ldi_record(e) -> dict[str, Any]:
    return {"box": _arr(e.box), "w_interval": _arr(e.w_box), "A_center": _arr(e.A_center), "B": _arr(e.B),
            "C": _arr(e.C), "inertia": "frozen at M(q_d)", "vertices": int(2 ** e.B.shape[1])}


def _mode_record(model: Model, e, other_boxes: dict) -> dict[str, Any]:
    return {"coordinates": state_names(model, e.mode), "q_d": _arr(e.q_d), "x_eq": _arr(e.x_eq), "A": _arr(e.A),
            "embedding": _arr(e.embedding), "M": _arr(e.M), "K": _arr(e.K), "R": _arr(e.R),
            "ldi": _ldi_record(e), **{f"ldi_{b}": _ldi_record(o) for b, o in other_boxes.items()},
            "rate_input": _arr(e.rate_input)}


def _tracking(model, derivations, dyn, nominal, at_gait, stays, options) -> dict[str, Any]:
    r = options.reference_rate
    per_mode = {}
    reps, _ = representatives(nominal)
    for m in model.mode_names:
        src = m if nominal.symmetry is None else next(k for k in reps if m in orbit(nominal, k))
        if src != m and src in per_mode:
            per_mode[m] = dict(per_mode[src], mirror_of=src)
            continue
        e = dyn[m]
        abscissa = -float(np.linalg.eigvals(e.A).real.max())
        trials = [rate_ellipsoid(e.A, e.rate_input, len(e.q_d), alpha=f * abscissa, blocks=(e.n // 2, e.n // 2),
                                 solvers=options.solvers)
                  for f in RATE_ALPHAS]
        ok = [t for t in trials if t.verified] or trials
        el = min(ok, key=lambda t: float(t.bound.max()))
        if options.exact and el.verified:
            ok_exact = rate_ellipsoid_exact(e.A, e.rate_input, el.Q, el.alpha, el.mu)
            el = dataclasses.replace(el, exact=ok_exact, verdict="certified" if ok_exact else "check_failed",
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


def _per_mode_bound(el: RateEllipsoid, l1: peak.PeakGain, r: float) -> dict[str, Any]:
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
            "ellipsoid": el.to_record(r)}


def nominal_crouch(model: Model, dyn) -> np.ndarray:
    """The physical posture of the linearisation (the same for every mode: checked)."""
    qs = [model.embedding(m) @ e.q_d for m, e in dyn.items()]
    if any(not np.allclose(q, qs[0]) for q in qs):
        raise ValueError("the modes' walking postures differ in physical coordinates")
    return qs[0]


def _why_dwell(common_verdict: str, dual: DualResult | None) -> str:
    """Whether the dwell time is needed: only a verified dual certificate says so."""
    if common_verdict == "certified":
        return "A common quadratic Lyapunov function exists too: any switching is stable for the linearisations."
    if dual is not None and dual.certified:
        return (f"No common quadratic Lyapunov function exists ({infeasibility_note(dual)}), so this dwell time is "
                "needed: switching faster than the modes settle is not covered.")
    why = infeasibility_note(dual) if dual is not None else "no verified one, see common.linearisation"
    return (f"No common quadratic Lyapunov function was found ({why}): switching faster than the modes settle is "
            "not covered.")


def _fmt(stays: dict[str, float] | None) -> str:
    return "-" if stays is None else ", ".join(f"{m.upper()} {t:.4g} s" for m, t in stays.items())


def _gait_comparison(out: dict, gait: GaitTiming, stays: dict[str, float],
                     dual: DualResult | None) -> dict[str, Any]:
    """Rows (what is certified, against which stays, does it cover them) and a plain statement."""
    rows = []
    shortest = min(stays.values())
    u = out["dwell_time"]["uniform"]
    T_u = max(u["dwell"].values()) if u["verdict"] == "certified" else None
    rows.append({"what": "uniform dwell time T* (linearisations)", "certified_s": T_u,
                 "against": f"shortest stay {shortest:.4g} s", "covers": T_u is not None and T_u <= shortest})
    for m, r in out["dwell_time"]["ds_given_single_support"].items():
        T = r["dwell"][m] if r["verdict"] == "certified" else None
        rows.append({"what": f"{m.upper()} dwell time with single support >= its gait stay (linearisations)",
                     "certified_s": T, "against": f"{m.upper()} {stays[m]:.4g} s", "covers": T is not None and T <= stays[m]})
    g = out["dwell_time"]["at_gait"]
    rows.append({"what": "certificate at the gait's shortest stays (linearisations)", "certified_s": None,
                 "against": _fmt(stays), "covers": g["verdict"] == "certified"})
    rb = out["robust_dwell"]
    labels = {"walk_envelope": "the walk's envelope", "joint_box": "the joint-limit box"}
    for box in ("walk_envelope", "joint_box"):
        if box not in rb:
            continue
        r = rb[box]
        rows.append({"what": f"robust certificate at the gait (gravity LDI over {labels[box]})", "certified_s": None,
                     "against": _fmt(stays), "covers": r["at_gait"]["verdict"] == "certified"})
        if "ds_dwell" in r:
            d = r["ds_dwell"]
            m = d["mode"]
            T = d["dwell"][m] if d["verdict"] == "certified" else None
            rows.append({"what": f"robust {m.upper()} dwell time with single support at the gait (gravity LDI over "
                                 f"{labels[box]})", "certified_s": T, "against": f"{m.upper()} {stays[m]:.4g} s",
                         "covers": T is not None and T <= stays[m]})
    covered = g["verdict"] == "certified"
    walk = (f"The default walk stays at least {_fmt(gait.planned)} as planned"
            + (f" and {_fmt(gait.simulated)} as simulated" if gait.simulated else "") + ".")
    parts = [walk]
    if T_u is not None:
        parts.append(f"Every switching signal that stays at least T* = {T_u:.3g} s in each mode is exponentially "
                     f"stable for the linearisations at the crouch: "
                     f"{'this covers' if T_u <= shortest else 'this does NOT cover'} the walk.")
    parts.append(_why_dwell(out["common"]["linearisation"]["verdict"], dual))
    for box in ("walk_envelope", "joint_box"):
        if box not in rb:
            continue
        r = rb[box]
        ok = r["at_gait"]["verdict"] == "certified"
        text = (f"Over {labels[box]} (gravity LDI, inertia frozen) the switched system is "
                f"{'certified' if ok else 'NOT certified'} at the gait's shortest stays")
        if "ds_dwell" in r:
            d = r["ds_dwell"]
            m = d["mode"]
            text += (f"; the shortest certified {m.upper()} dwell there is {d['dwell'][m]:.3g} s against the gait's "
                     f"{stays[m]:.3g} s" if d["verdict"] == "certified" else
                     f"; no {m.upper()} dwell up to single support's is certified there ({d['message']})")
        parts.append(text + ".")
    return {"covered": bool(covered), "rows": rows, "statement": " ".join(parts)}
