"""The switched part of the report: the ``switched`` section of certificate.json in words,
tables and one figure. Every sentence is composed here, from the record's numbers, verdicts and
codes (:mod:`hybridwalk.switched.certificate` writes no prose); :func:`summary_lines` gives the
one-line summaries ``hybridwalk certify`` prints."""

from __future__ import annotations

import numpy as np

from hybridwalk.report.markup import Block, fmt, pyplot, save_png
from hybridwalk.verdicts import HOLDS

__all__ = ["CLAIMS", "figure_switched", "switched_blocks", "retune_blocks", "infeasibility_note", "graph_note",
           "gait_statement", "retune_statement", "summary_lines"]

#: What each system and certificate of the section claims.
CLAIMS = {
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
BOX_LABELS = {"walk_envelope": "the walk's envelope", "joint_box": "the joint-limit box"}


def _stays(stays: dict[str, float] | None) -> str:
    return "-" if stays is None else ", ".join(f"{m.upper()} {t:.4g} s" for m, t in stays.items())


def _held(verdict: str) -> str:
    """How a verdict reads after "is": certified, certified in floating point only, NOT certified."""
    return {"certified": "certified", "numerical": "certified in floating point only (exact check not run)"}.get(
        verdict, "NOT certified")


def _arrows(keys) -> str:
    return ", ".join(k.upper().replace("->", " -> ") for k in keys)


def infeasibility_note(common: dict) -> str:
    """How firmly "no common quadratic Lyapunov function" is established (``switched.common``):
    proved only by a dual certificate that passed its check (exactly, or in floating point only)."""
    dual = common.get("linearisation_dual")
    if dual is not None and dual["verdict"] in HOLDS:
        return ("proved infeasible (dual certificate verified, exact)" if dual["verdict"] == "certified" else
                "proved infeasible (dual certificate verified in floating point; exact check not run)")
    why = "" if dual is None else f"; {dual['message']}"
    return f"reported infeasible by the solver, not independently proved{why}"


def _why_dwell(common: dict) -> str:
    """Whether the dwell time is needed: only a verified dual certificate says so."""
    if common["linearisation"]["verdict"] in HOLDS:
        return "A common quadratic Lyapunov function exists too: any switching is stable for the linearisations."
    dual = common.get("linearisation_dual")
    if dual is not None and dual["verdict"] in HOLDS:
        return (f"No common quadratic Lyapunov function exists ({infeasibility_note(common)}), so this dwell time is "
                "needed: switching faster than the modes settle is not covered.")
    why = infeasibility_note(common) if dual is not None else "no verified one, see common.linearisation"
    return (f"No common quadratic Lyapunov function was found ({why}): switching faster than the modes settle is "
            "not covered.")


def graph_note(sw: dict) -> str:
    """Which switching graph the certificates are about, and the FSM's transitions they leave out."""
    g = sw["switching_graph"]
    text = f"Every switched claim is about the switching graph {_arrows(g['transitions'])}"
    if g["excluded_fsm_transitions"]:
        text += (f"; the FSM's direct transitions {_arrows(g['excluded_fsm_transitions'])} are not covered (the "
                 "dwell-time certificates say nothing about a walk that takes them)")
    return text + "."


def _common_message(common: dict, key: str) -> str:
    """Why a common function is not certified, for the notes under the table."""
    r = common[key]
    if key == "gravity_ldi" and r.get("implied_by") == "linearisation":
        return ("implied: the linearisations at the posture belong to the gravity LDI, and they admit no common "
                f"quadratic function ({infeasibility_note(common)})")
    if key == "linearisation" and "linearisation_dual" in common:
        return f"{r['message']}; {infeasibility_note(common)}"
    return r["message"]


def gait_statement(sw: dict) -> str:
    """The certificates against the walk, in plain words (``switched.gait_comparison``)."""
    gait, rows = sw["gait"], sw["gait_comparison"]["rows"]
    parts = [f"The default walk stays at least {_stays(gait['planned'])} as planned"
             + (f" and {_stays(gait['simulated'])} as simulated" if gait["simulated"] else "") + "."]
    u = next(r for r in rows if r["question"] == "uniform_dwell")
    if u["certified_s"] is not None:
        parts.append(f"Every switching signal that stays at least T* = {u['certified_s']:.3g} s in each mode is "
                     "exponentially stable for the linearisations at the crouch"
                     + ("" if u["verdict"] == "certified" else " (float check only)") + ": "
                     + f"the walk's stays {'are' if u['covers'] else 'are NOT'} that long (a statement about those "
                     "linear models switched as the walk switches, not about the walking robot).")
    parts.append(_why_dwell(sw["common"]))
    stays = gait["shortest_stay"]
    for box in ("walk_envelope", "joint_box"):
        r = sw["robust_dwell"].get(box)
        if r is None:
            continue
        text = (f"Over {BOX_LABELS[box]} (gravity LDI, inertia frozen) the switched system is "
                f"{_held(r['at_gait']['verdict'])} at the gait's shortest stays")
        d = r.get("ds_dwell")
        if d is not None:
            m = d["mode"]
            text += (f"; the shortest certified {m.upper()} dwell there is {d['dwell'][m]:.3g} s against the gait's "
                     f"{stays[m]:.3g} s" if d["verdict"] in HOLDS else
                     f"; no {m.upper()} dwell up to single support's is certified there ({d['message']})")
        parts.append(text + ".")
    parts.append(graph_note(sw))
    return " ".join(parts)


def retune_statement(sw: dict) -> str:
    """The compared gains (``switched.retune``) against the certified ones, in plain words."""
    rt = sw["retune"]
    ds = set(sw["dwell_time"]["ds_given_single_support"])
    base_ldi, base_robust = sw["mode_wise"]["gravity_ldi"], sw["robust_dwell"].get("joint_box") or {}
    parts = [f"Gains from {rt['source']}:"]
    for m, r in rt["mode_wise"].items():
        if m in ds or not any(k in ds for k in rt["mode_wise"] if k != m):
            b = base_ldi.get(m)
            was = f" (certified gains: {b['decay_rate']:.4g} 1/s)" if b is not None and b["verdict"] in HOLDS else ""
            parts.append(f"{m.upper()} LDI decay rate over the joint box "
                         + (f"{r['decay_rate']:.4g} 1/s{was};" if r["verdict"] in HOLDS else "not certified;"))
    stays = rt["gait"]["shortest_stay"]
    parts.append(f"their walk's shortest stays {_stays(stays)}.")
    rb = rt["robust_dwell"].get("joint_box")
    if rb is not None:
        text = f"Over the joint box the switched gravity LDI is {_held(rb['at_gait']['verdict'])} at those stays"
        d = rb.get("ds_dwell")
        if d is not None and d["verdict"] in HOLDS:
            m = d["mode"]
            text += (f"; the shortest certified {m.upper()} dwell is {d['dwell'][m]:.3g} s against their walk's "
                     f"{stays[m]:.3g} s")
            bd = base_robust.get("ds_dwell")
            if bd is not None and bd["verdict"] in HOLDS:
                text += f" (certified gains: {bd['dwell'][m]:.3g} s)"
        parts.append(text + ".")
    return " ".join(parts)


def summary_lines(sw: dict) -> list[str]:
    """The one-line summaries of the section (``hybridwalk certify`` prints them)."""
    lines = [f"switched: {gait_statement(sw)}"]
    if "retune" in sw:
        lines.append(f"switched, compared: {retune_statement(sw)}")
    return lines


def _row_text(row: dict) -> tuple[str, str]:
    """(question, against) of a ``gait_comparison`` row, in words."""
    q, m = row["question"], (row["mode"] or "").upper()
    over = BOX_LABELS.get(row["box"] or "", "")
    what = {"uniform_dwell": "uniform dwell time T* (linearisations)",
            "ds_dwell": f"{m} dwell time with single support >= its gait stay (linearisations)",
            "at_gait": "certificate at the gait's shortest stays (linearisations)",
            "robust_at_gait": f"robust certificate at the gait (gravity LDI over {over})",
            "robust_ds_dwell": f"robust {m} dwell time with single support at the gait (gravity LDI over {over})"}[q]
    if q == "uniform_dwell":
        against = f"shortest stay {min(row['against_s'].values()):.4g} s"
    else:
        against = _stays(row["against_s"])
    return what, against


def figure_switched(cert: dict) -> bytes:
    """Left: certified dwell times (and the trials that decide each search) against the gait's phase
    durations. Right: tracking-error bounds per physical joint."""
    plt = pyplot()
    sw = cert["switched"]
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    ax = axes[0]
    stays = sw["gait"]["shortest_stay"]
    ds = list(sw["dwell_time"]["ds_given_single_support"])
    ss_stay = min(t for m, t in stays.items() if m not in ds)
    ds_stay = min([stays[m] for m in ds] or [ss_stay])
    ax.axvline(ds_stay, color="tab:orange", ls="--", label=f"gait: shortest double support {ds_stay:.3g} s")
    ax.axvline(ss_stay, color="tab:blue", ls="--", label=f"gait: shortest single support {ss_stay:.3g} s")
    bars = []
    u = sw["dwell_time"]["uniform"]
    trials = [(max(h["dwell"].values()), h["outcome"] == "verified") for h in u["history"]]
    if u["verdict"] in HOLDS:
        bars.append(("uniform T* (linearisations)", max(u["dwell"].values())))
    for m, r in sw["dwell_time"]["ds_given_single_support"].items():
        if r["verdict"] in HOLDS:
            bars.append((f"{m} | SS at gait (linearisations)", r["dwell"][m]))
    for box, label in (("joint_box", "joint box"), ("walk_envelope", "walk envelope")):
        r = sw["robust_dwell"].get(box, {}).get("ds_dwell")
        if r is not None:
            trials += [(h["dwell"], h["outcome"] == "certified") for h in r["history"]]
            if r["verdict"] in HOLDS:
                bars.append((f"{r['mode']} | SS at gait (LDI, {label})", r["dwell"][r["mode"]]))
    for T, ok in trials:
        ax.plot(T, 0, "o" if ok else "x", color="tab:green" if ok else "tab:red", ms=5)
    for k, (lab, T) in enumerate(bars):
        ax.barh(k + 1, max(T, 1e-4), color="tab:green", alpha=0.7)
        ax.text(max(T, 1e-4), k + 1, f" {T:.3g} s", va="center", fontsize=8)
    ax.set_yticks([0] + [k + 1 for k in range(len(bars))], ["deciding trials"] + [lab for lab, _ in bars], fontsize=8)
    ax.set_xlim(0, 1.15 * max([ss_stay, ds_stay] + [T for _, T in bars] + [T for T, _ in trials]))
    ax.set_xlabel("dwell time (s)")
    ax.set_title("certified dwell times vs the walk")
    ax.legend(fontsize=7, loc="center right")
    ax.grid(True, axis="x", alpha=0.3)
    ax = axes[1]
    tr = sw["tracking"]
    names = cert.get("physical_joints") or [n for n in sw["physical_state"][:len(tr["per_mode_physical"])]]
    x = np.arange(len(names))
    ax.bar(x - 0.2, tr["per_mode_physical"], 0.4, label=f"within one mode, |q_d'| <= {tr['reference_rate']:g} rad/s")
    jump = np.zeros(len(names))
    for t, rec in tr["jumps"].items():
        nj = len(sw["modes"][t.split("->")[1]]["q_d"])
        lo, hi = np.array(rec["over_reference_box"]["lo"][:nj]), np.array(rec["over_reference_box"]["hi"][:nj])
        E = np.abs(np.array(sw["modes"][t.split("->")[1]]["embedding"]))[:len(names), :nj]
        jump = np.maximum(jump, E @ np.maximum(-lo, hi))
    ax.bar(x + 0.2, jump, 0.4, label="equilibrium jump at a switch (reference box)")
    s = tr["switched"]
    if s["verdict"] in HOLDS:
        ax.plot(x, s["physical"]["combined"], "k_", ms=14, label="certified across switches")
        ax.set_yscale("log")
    ax.set_xticks(x, names, rotation=20, fontsize=8)
    ax.set_ylabel("rad")
    ax.set_title("joint tracking-error bounds")
    ax.legend(fontsize=7)
    ax.grid(True, axis="y", alpha=0.3)
    fig.tight_layout()
    return save_png(fig)


def switched_blocks(cert: dict) -> list[Block]:
    sw = cert["switched"]
    b = [Block("h2", "Switched system: DS, LSS and RSS together"),
         Block("p", "Beyond the paper, whose proofs hold one mode at a time. Two systems are certified. "
                     f"(1) The linearisations: {CLAIMS['linearisation']} (2) The gravity LDI: "
                     f"{CLAIMS['gravity_ldi']}"
                     + " Every verdict below comes from the independent re-check of the returned matrices "
                       "(float margins, and the rigorous ball-arithmetic / rational check when it ran), never from the solver's "
                       "status; the matrices are in certificate.json (`switched`).")]
    rows = [["result", "system", "verdict", "value", "solver (status)", "check"]]

    def row(what, system, r, value):
        check = "–"
        if r["verdict"] in HOLDS:
            check = "float + exact" if r["verdict"] == "certified" else "float only"
        rows.append([what, system, r["verdict"], value, f"{r.get('solver') or '–'} ({r.get('solver_status') or '–'})",
                     check])
    c = sw["common"]
    row("common quadratic Lyapunov function", "linearisations, resets", c["linearisation"],
        fmt(c["linearisation"]["decay_rate"]) + " 1/s" if c["linearisation"]["verdict"] in HOLDS else "none")
    dual = c.get("linearisation_dual")
    if dual is not None:
        rows.append(["no common quadratic Lyapunov function (dual certificate)", "linearisations, resets",
                     dual["verdict"], f"lambda_min(M) > {dual['min_eigenvalue_M']:.3g}"
                     if dual.get("min_eigenvalue_M") is not None else "–",
                     f"{dual.get('solver') or '–'} ({dual.get('solver_status') or '–'})",
                     ("exact" if dual["verdict"] == "certified" else "float only") if dual["verdict"] in HOLDS else "–"])
    row("common quadratic Lyapunov function", "gravity LDI, resets", c["gravity_ldi"],
        "none" if c["gravity_ldi"]["verdict"] not in HOLDS else fmt(c["gravity_ldi"].get("decay_rate")))
    for key, where in (("gravity_ldi", "joint box"), ("gravity_ldi_walk_envelope", "walk envelope")):
        for m, r in (sw["mode_wise"].get(key) or {}).items():
            row(f"{m} alone: quadratic Lyapunov function", f"gravity LDI over the {where}", r,
                f"decay rate {fmt(r['decay_rate'], 4)} 1/s" if r["verdict"] in HOLDS else "–")
    d = sw["dwell_time"]
    stays = sw["gait"]["shortest_stay"]
    row("uniform dwell time T*", "linearisations, resets", d["uniform"],
        f"{fmt(max(d['uniform']['dwell'].values()), 4)} s" if d["uniform"]["verdict"] in HOLDS else "–")
    for m, r in d["ds_given_single_support"].items():
        row(f"{m} dwell time, single support at the gait", "linearisations, resets", r,
            f"{fmt(r['dwell'][m], 4)} s" if r["verdict"] in HOLDS else "–")
    row("dwell-time certificate at the gait's shortest stays", "linearisations, resets", d["at_gait"],
        ", ".join(f"{m} {v:.4g} s" for m, v in stays.items()))
    rb = sw["robust_dwell"]
    for box, where in (("walk_envelope", "walk envelope"), ("joint_box", "joint box")):
        if box in rb:
            row("robust dwell-time certificate at the gait's shortest stays", f"gravity LDI over the {where}, resets",
                rb[box]["at_gait"], ", ".join(f"{m} {v:.4g} s" for m, v in stays.items()))
            r2 = rb[box].get("ds_dwell")
            if r2 is not None:
                row(f"robust {r2['mode']} dwell time, single support at the gait", f"gravity LDI over the {where}, "
                    "resets", r2, f"{fmt(r2['dwell'][r2['mode']], 4)} s" if r2["verdict"] in HOLDS else "–")
    if "verdict" in rb and rb["verdict"] == "not_run":
        row("robust dwell-time certificate at the gait", "gravity LDI, resets", rb, "–")
    b.append(Block("table", rows))
    for label, key in (("common (linearisations)", "linearisation"), ("common (gravity LDI)", "gravity_ldi")):
        if c[key]["verdict"] != "certified":
            b.append(Block("p", f"{label}: {_common_message(c, key)}"))
    notes = [(f"robust dwell, {box.replace('_', ' ')}, {k.replace('_', ' ')}", rb[box][k])
             for box in ("walk_envelope", "joint_box") if box in rb for k in ("at_gait", "ds_dwell") if k in rb[box]]
    for label, r in notes:
        if r["verdict"] != "certified":
            b.append(Block("p", f"{label}: {r['message']}"))
    if dual is not None:
        b.append(Block("p", f"Dual certificate: {dual['proves']} (M = {dual['adjoint']})."))
    worst = {}
    for label, r in [("uniform dwell", d["uniform"]), ("at the gait", d["at_gait"])] + \
            [(f"{m} LDI", r) for m, r in sw["mode_wise"]["gravity_ldi"].items()]:
        if r["verdict"] in HOLDS and r["margins"]:
            worst[label] = max(r["margins"].items(), key=lambda kv: kv[1])
    if worst:
        b.append(Block("p", "Float margins (the largest eigenvalue, in the certificate's own units, of the least "
                             "negative LMI block of each certificate; every block must be negative, and the exact "
                             "check is the rigorous one): " + "; ".join(f"{k}: {v[0]} = {v[1]:.3g}"
                                                                        for k, v in worst.items()) + "."))
    g = sw["gait_comparison"]
    b.append(Block("h3", "Against the walk"))
    b.append(Block("p", gait_statement(sw) + f" Phase durations: {sw['gait']['source']}."))
    rows = [["question", "certified", "against (shortest stay)", "the walk's stays long enough"]]
    for r in g["rows"]:
        val = r["certified_s"]
        what, against = _row_text(r)
        rows.append([what, "–" if val is None else f"{val:.4g} s", against, "yes" if r["covers"] else "no"])
    b.append(Block("table", rows))
    if "retune" in sw:
        b.extend(retune_blocks(sw))
    tr = sw["tracking"]
    b.append(Block("h3", "Tracking-error bound"))
    per = tr["per_mode_max"]
    s = tr["switched"]
    l1_used = all(src == "l1" for v in tr["per_mode"].values() for src in v.get("bound_source", []))
    l1_low = max((max(v["l1_lower_bound"]) for v in tr["per_mode"].values() if "l1_lower_bound" in v), default=0.0)
    ells = [max(v["ellipsoid"]["bound"]) for v in tr["per_mode"].values() if v.get("ellipsoid", {}).get("verified")]
    ell_max = max(ells) if ells else None
    text = (f"For a reference moving at |q_d'| <= {tr['reference_rate']:g} rad/s on every joint (linearisations at the "
            f"crouch, from zero error): within one mode the joint errors stay below {per:.3g} rad, "
            + ("the exact worst case (the peak-to-peak gain, enclosed rigorously: lower bound "
               f"{l1_low:.4g} rad)" if l1_used else "from the invariant ellipsoids")
            + (", all checked exactly" if all(v.get("exact") for v in tr["per_mode"].values()) else "")
            + (f"; the invariant ellipsoids give {ell_max:.3g} rad" if ell_max is not None else "") + ". The equilibrium "
            "jumps at a switch, bounded rigorously over the references within "
            f"{sw['options']['reference_radius']:g} rad of the crouch on each joint"
            + {True: " and over the walk's reference range (the simulated walk's envelope of q and q_d in every mode, "
                     f"mapped to the physical joints and widened by {sw['options']['envelope_margin'] or 0:g} rad)",
               False: " only, which does not cover the walk's references",
               None: " (no walk was simulated: whether they cover the walk's references is not known)"}[
                tr.get("covers_walk_references")] + ": ")
    def small(x):
        return "0" if x < 1e-12 else f"{x:.3g}"
    text += "; ".join(f"{k}: joints {small(v['over_reference_box']['max_joint'])} rad, motors "
                      f"{small(v['over_reference_box']['max_motor'])} rad (at the crouch itself: joints "
                      f"{small(v['at_crouch']['max_joint'])}, motors {small(v['at_crouch']['max_motor'])} rad, "
                      "the gravity split)" for k, v in tr["jumps"].items()) + "."
    lag = max(max(v["constant_rate_lag"]) for v in tr["per_mode"].values()) * tr["reference_rate"]
    text += (f" For scale: a constant rate of {tr['reference_rate']:g} rad/s on every joint settles to a lag of at "
             f"most {lag:.3g} rad; the worst case over all rate signals within the limit is larger (the L1 gain), "
             "and the ellipsoids larger still.")
    if s["verdict"] in HOLDS:
        comb = s["max"]["combined"]
        text += (f" Across switches, with the dwell-time certificate at the gait's durations, the certified bound is "
                 f"{comb:.4g} rad (rate alone {s['max']['rate']:.4g}, jumps alone {s['max']['jumps']:.4g}).")
        if comb > 10 * max(per, 1e-12):
            text += (" That bound is sound but not informative: it is far above the per-mode bounds because the "
                     "Lyapunov matrices that certify the dwell times are shaped by the fast, stiff modes and amplify "
                     "the disturbances when measured in radians; the per-mode bounds and the jump sizes are the "
                     "informative numbers.")
    elif s["verdict"] == "not_run":
        text += (" Across switches no bound was certified: no dwell-time certificate at the gait "
                 f"({d['at_gait']['message']}).")
    else:
        text += f" Across switches no bound was certified: {s['message']}."
    b.append(Block("p", text))
    across = s["verdict"] in HOLDS
    rows = [["physical joint", "within one mode (rad)"] + (["across switches (rad)"] if across else [])]
    names = sw["physical_state"][:len(tr["per_mode_physical"])]
    for k, name in enumerate(names):
        rows.append([name, fmt(tr["per_mode_physical"][k], 4)]
                    + ([fmt(s["physical"]["combined"][k], 4)] if across else []))
    b.append(Block("table", rows))
    b.append(Block("p", "switched.png: left, the certified dwell times (bars) and the trials that decide each search "
                         "(green: verified certificate, red: infeasible or undecided) against the shortest single "
                         "and double support of the walk (dashed; planned and simulated); right, the per-mode tracking bound and the "
                         "equilibrium jump per physical joint."))
    b.append(Block("figure", ("switched.png", "Switched system: dwell times vs the gait, tracking bounds")))
    return b


def retune_blocks(sw: dict) -> list[Block]:
    """The gains of ``hybridwalk tune --switched`` judged like the certified ones (``switched.retune``)."""
    rt = sw["retune"]
    rows = [["", "certified gains", "retuned gains"]]
    for m, r in rt["mode_wise"].items():
        base = sw["mode_wise"]["gravity_ldi"].get(m, {})
        rows.append([f"{m} LDI decay rate over the joint box (1/s)", fmt(base.get("decay_rate"), 4),
                     fmt(r["decay_rate"], 4)])
    rows.append(["shortest stays of their walk", ", ".join(f"{m} {v:.4g} s" for m, v in sw["gait"]["shortest_stay"].items()),
                 ", ".join(f"{m} {v:.4g} s" for m, v in rt["gait"]["shortest_stay"].items())])
    mine, theirs = sw["robust_dwell"].get("joint_box", {}), rt["robust_dwell"].get("joint_box", {})
    for key, label in (("at_gait", "robust certificate at those stays (joint box)"),
                       ("ds_dwell", "shortest certified DS dwell (joint box)")):
        cells = []
        for rec in (mine, theirs):
            r = rec.get(key)
            if r is None:
                cells.append("–")
            elif key == "ds_dwell" and r["verdict"] in HOLDS:
                cells.append(f"{r['dwell'][r['mode']]:.4g} s")
            else:
                cells.append(r["verdict"])
        rows.append([label] + cells)
    gains = "; ".join(f"{m}: K1 {g['K1'][0]:.4g}, K2 {g['K2'][0]:.4g}, K3 {g['K3'][0]:.4g}" for m, g in rt["gains"].items())
    return [Block("h3", "Retuned gains (hybridwalk tune --switched)"),
            Block("p", retune_statement(sw) + f" Retuned gains: {gains}."),
            Block("table", rows)]
