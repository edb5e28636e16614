"""certificate.json -> report.md, report.html and PNG figures (``hybridwalk report``).

The report is rendered from the certificate file alone (never from live objects), so anyone can
rebuild it. Both documents come from one list of blocks (headings, paragraphs, tables, figures);
figures are matplotlib PNGs written with fixed size, dpi and no timestamp, so regenerating gives
identical files.
"""

from __future__ import annotations

import html
import io
from dataclasses import dataclass
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["render_report"]

_PNG = {"format": "png", "dpi": 110, "metadata": {"Software": None}}


@dataclass(frozen=True)
class _Block:
    kind: str  # "h1", "h2", "h3", "p", "table", "figure", "code"
    content: Any


def _fmt(x: Any, digits: int = 6) -> str:
    if x is None:
        return "–"
    if isinstance(x, float):
        return f"{x:.{digits}g}"
    return str(x)


def _a_prime_text(r: dict) -> str:
    if r["status"] == "refuted":
        return f"refuted: lambda_min = {_fmt(r['upper'])} < 0 at the witness"
    return f"{r['status']}: lambda_min >= {_fmt(r['lower'])}"


def _save(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, **_PNG)
    plt.close(fig)
    return buf.getvalue()


def _grouped_bars(ax, labels: list[str], series: list[tuple[list[float], str]], ylabel: str, title: str,
                  *, fontsize: int = 8) -> None:
    """One group of bars per label, one bar per series (values, legend label), side by side."""
    x = np.arange(len(labels))
    width = 0.8 / len(series)
    for k, (values, label) in enumerate(series):
        ax.bar(x + (k - (len(series) - 1) / 2) * width, values, width, label=label)
    ax.set_xticks(x, labels, fontsize=fontsize)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(fontsize=8)
    ax.grid(True, axis="y", alpha=0.3)


def _figure_alpha(cert: dict) -> bytes:
    """Left: boxes still open against boxes processed (the branch and bound has certified the
    bound when none is open). Right: the certified interval [lower, upper] of alpha per mode/box."""
    modes = cert["modes"]
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    ax = axes[0]
    for name, m in modes.items():
        for box, style in (("limits", "-"), ("torus", "--")):
            h = np.array(m["boxes"][box]["alpha"]["history"], dtype=float).reshape(-1, 3)
            if len(h):
                ax.plot(np.maximum(h[:, 0], 1), np.maximum(h[:, 2], 0.8), style, marker="o", ms=3,
                        label=f"{name} {box}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("boxes processed")
    ax.set_ylabel("boxes still open (0 shown as 0.8)")
    ax.set_title("alpha: branch and bound to upper/lower <= 1 + tol")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    ax = axes[1]
    labels, lows, ups = [], [], []
    for name, m in modes.items():
        for box in ("torus", "limits"):
            al = m["boxes"][box]["alpha"]
            labels.append(f"{name}\n{box}")
            lows.append(al["lower"])
            ups.append(al["upper"])
    _grouped_bars(ax, labels, [(lows, "lower (attained at the witness)"), (ups, "upper (rigorous)")],
                  "alpha (Nm/rad)", "certified alpha per mode and box")
    fig.tight_layout()
    return _save(fig)


def _figure_margins(cert: dict) -> bytes:
    modes = cert["modes"]
    names = list(modes)
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))

    def per_mode(f):
        return [f(modes[n]) for n in names]
    _grouped_bars(axes[0], names, [(per_mode(lambda m: m["margins"]["lambda_min_T"]["value"]), "lambda_min(T)"),
                                   (per_mode(lambda m: m["boxes"]["torus"]["alpha"]["upper"]), "alpha (torus)"),
                                   (per_mode(lambda m: m["boxes"]["limits"]["alpha"]["upper"]), "alpha (limits)")],
                  "Nm/rad", "condition (a): lambda_min(T) > alpha", fontsize=10)
    _grouped_bars(axes[1], names,
                  [(per_mode(lambda m: m["boxes"]["torus"]["condition_a_prime"]["lower"]),
                    "min lambda_min(T - blkdiag(H, 0)), torus"),
                   (per_mode(lambda m: m["boxes"]["limits"]["condition_a_prime"]["lower"]), "same, joint box")],
                  "certified lower bound (Nm/rad)", "condition (a'): T - blkdiag(d tau_g/dq, 0) > 0", fontsize=10)
    axes[1].axhline(0.0, color="k", lw=0.8)
    fig.tight_layout()
    return _save(fig)


def _figure_regulation(cert: dict) -> bytes:
    modes = cert["modes"]
    fig, axes = plt.subplots(1, len(modes), figsize=(3.4 * len(modes), 3.2), sharey=True)
    axes = np.atleast_1d(axes)
    for ax, (name, m) in zip(axes, modes.items()):
        reg = m["regulation"]
        t = np.array(reg["t"])
        for e in reg["error_norm"]:
            ax.semilogy(t, np.maximum(e, 1e-16), lw=0.8)
        ax.axhline(reg["tolerance"], color="k", ls=":", lw=0.8)
        ax.set_title(f"{name}: {reg['runs']} runs")
        ax.set_xlabel("t (s)")
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel("||x(t) - x_eq||")
    fig.tight_layout()
    return _save(fig)


def _figure_switched(cert: dict) -> bytes:
    """Left: certified dwell times (and every bisection trial) against the gait's phase
    durations. Right: tracking-error bounds per physical joint."""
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
    if u["verdict"] == "certified":
        bars.append(("uniform T* (linearisations)", max(u["dwell"].values())))
    for m, r in sw["dwell_time"]["ds_given_single_support"].items():
        if r["verdict"] == "certified":
            bars.append((f"{m} | SS at gait (linearisations)", r["dwell"][m]))
    for box, label in (("joint_box", "joint box"), ("walk_envelope", "walk envelope")):
        r = sw["robust_dwell"].get(box, {}).get("ds_dwell")
        if r is not None:
            trials += [(h["dwell"], h["outcome"] == "certified") for h in r["history"]]
            if r["verdict"] == "certified":
                bars.append((f"{r['mode']} | SS at gait (LDI, {label})", r["dwell"][r["mode"]]))
    for T, ok in trials:
        ax.plot(T, 0, "o" if ok else "x", color="tab:green" if ok else "tab:red", ms=5)
    for k, (lab, T) in enumerate(bars):
        ax.barh(k + 1, max(T, 1e-4), color="tab:green", alpha=0.7)
        ax.text(max(T, 1e-4), k + 1, f" {T:.3g} s", va="center", fontsize=8)
    ax.set_yticks([0] + [k + 1 for k in range(len(bars))], ["bisection trials"] + [lab for lab, _ in bars], fontsize=8)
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
    if s["verdict"] == "certified":
        ax.plot(x, s["physical"]["combined"], "k_", ms=14, label="certified across switches")
        ax.set_yscale("log")
    ax.set_xticks(x, names, rotation=20, fontsize=8)
    ax.set_ylabel("rad")
    ax.set_title("joint tracking-error bounds")
    ax.legend(fontsize=7)
    ax.grid(True, axis="y", alpha=0.3)
    fig.tight_layout()
    return _save(fig)


def _switched_blocks(cert: dict) -> list[_Block]:
    sw = cert["switched"]
    b = [_Block("h2", "Switched system: DS, LSS and RSS together"),
         _Block("p", "Beyond the paper, whose proofs hold one mode at a time. Two systems are certified. "
                     f"(1) The linearisations: {sw['claims']['linearisation']} (2) The gravity LDI: "
                     f"{sw['claims']['gravity_ldi']}"
                     + " Every verdict below comes from the independent re-check of the returned matrices "
                       "(float margins, and the exact rational / arb check when it ran), never from the solver's "
                       "status; the matrices are in certificate.json (`switched`).")]
    rows = [["result", "system", "verdict", "value", "solver (status)", "check"]]

    def row(what, system, r, value):
        check = "–"
        if r["verdict"] == "certified":
            check = "float + exact" if r.get("exact") else "float only"
        rows.append([what, system, r["verdict"], value, f"{r.get('solver') or '–'} ({r.get('solver_status') or '–'})",
                     check])
    c = sw["common"]
    row("common quadratic Lyapunov function", "linearisations, resets", c["linearisation"],
        _fmt(c["linearisation"]["decay_rate"]) + " 1/s" if c["linearisation"]["verdict"] == "certified" else "none")
    dual = c.get("linearisation_dual")
    if dual is not None:
        rows.append(["no common quadratic Lyapunov function (dual certificate)", "linearisations, resets",
                     dual["verdict"], f"lambda_min(M) > {dual['min_eigenvalue_M']:.3g}"
                     if dual.get("min_eigenvalue_M") is not None else "–",
                     f"{dual.get('solver') or '–'} ({dual.get('solver_status') or '–'})",
                     ("exact" if dual.get("exact") else "float only") if dual["verdict"] == "certified_infeasible" else "–"])
    row("common quadratic Lyapunov function", "gravity LDI, resets", c["gravity_ldi"],
        "none" if c["gravity_ldi"]["verdict"] != "certified" else _fmt(c["gravity_ldi"].get("decay_rate")))
    for key, where in (("gravity_ldi", "joint box"), ("gravity_ldi_walk_envelope", "walk envelope")):
        for m, r in (sw["mode_wise"].get(key) or {}).items():
            row(f"{m} alone: quadratic Lyapunov function", f"gravity LDI over the {where}", r,
                f"decay rate {_fmt(r['decay_rate'], 4)} 1/s" if r["verdict"] == "certified" else "–")
    d = sw["dwell_time"]
    stays = sw["gait"]["shortest_stay"]
    row("uniform dwell time T*", "linearisations, resets", d["uniform"],
        f"{_fmt(max(d['uniform']['dwell'].values()), 4)} s" if d["uniform"]["verdict"] == "certified" else "–")
    for m, r in d["ds_given_single_support"].items():
        row(f"{m} dwell time, single support at the gait", "linearisations, resets", r,
            f"{_fmt(r['dwell'][m], 4)} s" if r["verdict"] == "certified" else "–")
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
                    "resets", r2, f"{_fmt(r2['dwell'][r2['mode']], 4)} s" if r2["verdict"] == "certified" else "–")
    if "verdict" in rb and rb["verdict"] == "not_run":
        row("robust dwell-time certificate at the gait", "gravity LDI, resets", rb, "–")
    b.append(_Block("table", rows))
    notes = [("common (linearisations)", c["linearisation"]), ("common (gravity LDI)", c["gravity_ldi"])]
    notes += [(f"robust dwell, {box.replace('_', ' ')}, {k.replace('_', ' ')}", rb[box][k])
              for box in ("walk_envelope", "joint_box") if box in rb for k in ("at_gait", "ds_dwell") if k in rb[box]]
    for label, r in notes:
        if r["verdict"] != "certified":
            b.append(_Block("p", f"{label}: {r['message']}"))
    if dual is not None:
        b.append(_Block("p", f"Dual certificate: {dual['proves']} (M = {dual['adjoint']})."))
    worst = {}
    for label, r in [("uniform dwell", d["uniform"]), ("at the gait", d["at_gait"])] + \
            [(f"{m} LDI", r) for m, r in sw["mode_wise"]["gravity_ldi"].items()]:
        if r["verdict"] == "certified" and r["margins"]:
            worst[label] = max(r["margins"].items(), key=lambda kv: kv[1])
    if worst:
        b.append(_Block("p", "Float margins (the largest eigenvalue, in the certificate's own units, of the least "
                             "negative LMI block of each certificate; every block must be negative, and the exact "
                             "check is the rigorous one): " + "; ".join(f"{k}: {v[0]} = {v[1]:.3g}"
                                                                        for k, v in worst.items()) + "."))
    g = sw["gait_comparison"]
    b.append(_Block("h3", "Against the walk"))
    b.append(_Block("p", g["statement"] + f" Phase durations: {sw['gait']['source']}."))
    rows = [["question", "certified", "against (shortest stay)", "covers the walk"]]
    for r in g["rows"]:
        val = r["certified_s"]
        rows.append([r["what"], "–" if val is None else f"{val:.4g} s", r["against"], "yes" if r["covers"] else "no"])
    b.append(_Block("table", rows))
    if "retune" in sw:
        b.extend(_retune_blocks(sw))
    tr = sw["tracking"]
    b.append(_Block("h3", "Tracking-error bound"))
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
            f"{sw['options']['reference_radius']:g} rad of the crouch on each joint: ")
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
    if s["verdict"] == "certified":
        comb = s["max"]["combined"]
        text += (f" Across switches, with the dwell-time certificate at the gait's durations, the certified bound is "
                 f"{comb:.4g} rad (rate alone {s['max']['rate']:.4g}, jumps alone {s['max']['jumps']:.4g}).")
        if comb > 10 * max(per, 1e-12):
            text += (" That bound is sound but not informative: it is far above the per-mode bounds because the "
                     "Lyapunov matrices that certify the dwell times are shaped by the fast, stiff modes and amplify "
                     "the disturbances when measured in radians; the per-mode bounds and the jump sizes are the "
                     "informative numbers.")
    else:
        text += f" Across switches no bound was certified: {s['message']}."
    b.append(_Block("p", text))
    rows = [["physical joint", "within one mode (rad)"] + (["across switches (rad)"] if s["verdict"] == "certified" else [])]
    names = sw["physical_state"][:len(tr["per_mode_physical"])]
    for k, name in enumerate(names):
        rows.append([name, _fmt(tr["per_mode_physical"][k], 4)]
                    + ([_fmt(s["physical"]["combined"][k], 4)] if s["verdict"] == "certified" else []))
    b.append(_Block("table", rows))
    b.append(_Block("p", "switched.png: left, the certified dwell times (bars) and every trial of the bisection "
                         "(green: verified certificate, red: infeasible or undecided) against the shortest single "
                         "and double support of the walk (dashed; planned and simulated); right, the per-mode tracking bound and the "
                         "equilibrium jump per physical joint."))
    b.append(_Block("figure", ("switched.png", "Switched system: dwell times vs the gait, tracking bounds")))
    return b


def _retune_blocks(sw: dict) -> list[_Block]:
    """The gains of ``hybridwalk tune --switched`` judged like the certified ones (``switched.retune``)."""
    rt = sw["retune"]
    rows = [["", "certified gains", "retuned gains"]]
    for m, r in rt["mode_wise"].items():
        base = sw["mode_wise"]["gravity_ldi"].get(m, {})
        rows.append([f"{m} LDI decay rate over the joint box (1/s)", _fmt(base.get("decay_rate"), 4),
                     _fmt(r["decay_rate"], 4)])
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
            elif key == "ds_dwell" and r["verdict"] == "certified":
                cells.append(f"{r['dwell'][r['mode']]:.4g} s")
            else:
                cells.append(r["verdict"])
        rows.append([label] + cells)
    gains = "; ".join(f"{m}: K1 {g['K1'][0]:.4g}, K2 {g['K2'][0]:.4g}, K3 {g['K3'][0]:.4g}" for m, g in rt["gains"].items())
    return [_Block("h3", "Retuned gains (hybridwalk tune --switched)"),
            _Block("p", rt["statement"] + f" Retuned gains: {gains}."),
            _Block("table", rows)]


def _blocks(cert: dict) -> tuple[list[_Block], dict[str, bytes]]:
    model = cert["model"]
    modes = cert["modes"]
    figs = {"alpha_bounds.png": _figure_alpha(cert), "margins.png": _figure_margins(cert),
            "regulation.png": _figure_regulation(cert)}
    b: list[_Block] = [
        _Block("h1", f"Certificate report: {model['name']}"),
        _Block("p", f"Model digest `{model['digest']}`; gains from `{cert['gains_source']}`; "
                    f"hybridwalk {cert['versions']['hybridwalk']}. Rendered from `certificate.json` by "
                    "`hybridwalk report`; every number below is in that file with its method."),
        _Block("h2", "Verdicts"),
        _Block("p", "Theorems 1 and 2 of the paper: the equilibrium (q_d, theta_d, 0, 0) under desired gravity "
                    "compensation is unique and asymptotically stable if (a) lambda_min(T) > alpha and (b) the "
                    "symmetric part of the dissipation matrix R is positive definite; (a') T - blkdiag(d tau_g/dq(q), 0) "
                    "> 0 for all q is weaker than (a) and enough for the same proof. On the torus the result is "
                    "global (the paper's claim); on the joint box it is regional."),
    ]
    rows = [["mode", "box", "alpha lower", "alpha upper", "gap", "lambda_min(T)", "(a)", "(a') min eig",
             "(b) lambda_min(sym R)", "verdict"]]
    for name, m in modes.items():
        for box, r in m["boxes"].items():
            al = r["alpha"]
            rows.append([name, box, _fmt(al["lower"]), _fmt(al["upper"]), _fmt(al["gap"], 3),
                         _fmt(m["margins"]["lambda_min_T"]["value"]), r["condition_a"]["verdict"],
                         _a_prime_text(r["condition_a_prime"]),
                         _fmt(m["margins"]["lambda_min_sym_R"]["value"]),
                         r["theorem"]["verdict"] + (f" via {r['theorem']['via']}" if r["theorem"]["via"] else "")])
    b.append(_Block("table", rows))
    for name, m in modes.items():
        for box, r in m["boxes"].items():
            for why in r["theorem"]["reasons"]:
                b.append(_Block("p", f"{name} / {box}: {why}"))
    b += [_Block("h2", "How to read the figures"),
          _Block("p", "alpha_bounds.png: left, the boxes the branch and bound still has to decide against the boxes "
                      "processed (a box closes once it is certified below (1 + tol) times the best lower bound; the "
                      "bound is certified when none is open; a run closed at the root box shows one point); right, "
                      "the certified interval of alpha per mode and box. margins.png: left, lambda_min(T) against the certified alpha of each "
                      "box (condition (a) needs the first bar above the others); right, the certified smallest "
                      "eigenvalue of T - blkdiag(d tau_g/dq(q), 0) over each box (condition (a') needs it above 0). "
                      "regulation.png: the distance to the equilibrium of closed-loop simulations from random "
                      "initial states (numerical confirmation, independent of the proofs)."),
          _Block("figure", ("alpha_bounds.png", "alpha: certified upper and sampled lower bounds")),
          _Block("figure", ("margins.png", "Eigenvalue margins per mode")),
          _Block("figure", ("regulation.png", "Convergence to (q_d, theta_d) from random initial states"))]

    b.append(_Block("h2", "Beside the paper's Table II"))
    paper = cert["paper"]
    t2 = paper["table_ii"]
    rows = [["quantity", "paper", "ours", "how ours was computed"]]
    for name, m in modes.items():
        if m["mirror_of"]:
            continue
        key = "ds" if m["n_joints"] != m["n_drives"] else "ss"
        ref = t2[key]
        label = "DS" if key == "ds" else "LSS, RSS"
        rows.append([f"alpha, {label}", _fmt(ref["alpha"]),
                     f"{_fmt(m['boxes']['torus']['alpha']['upper'])} (torus), "
                     f"{_fmt(m['boxes']['limits']['alpha']['upper'])} (joint box)",
                     "certified upper bound, interval branch and bound"])
        rows.append([f"lambda_min(T), {label}", _fmt(ref["lambda_min_T"]), _fmt(m["margins"]["lambda_min_T"]["value"]),
                     "our gains; certified by exact rational LDL^T"])
        if key == "ss":
            g = m["margins"]["gamma"]
            rows.append([f"lambda_min(gamma) (15), {label}", _fmt(ref["lambda_min_gamma"]), _fmt(g["lambda_min"]),
                         g["form"]])
        g0 = m["margins"]["gamma_0"]
        rows.append([f"lambda_min(gamma_0), {label}", _fmt(ref["lambda_min_gamma"]) if key == "ds" else "–",
                     _fmt(g0["lambda_min"]), g0["form"]])
    b.append(_Block("table", rows))
    b.append(_Block("p", "The paper's gamma_0 (16) multiplies the j x j matrix N0 by the n x n matrix D + V K2 and is "
                         "not defined for double support (j = 3, n = 6). Condition (b) is exactly the positive "
                         "definiteness of the Schur complement gamma_0 = N0 - 1/4 S^T (V K3)^2 (D + V K2)^-1 S; in "
                         "single support the paper's gamma (15) equals gamma_0 (D + V K2) per joint, with the same "
                         "sign, so both are reported there. The paper gives neither its parameters nor its gains: "
                         "equality with Table II is not expected."))
    rows = [["Table II entry", "uniform K1 it implies (V/rad)", "(a) on the torus", "(a) on the joint box",
             "(a') on the joint box"]]
    for key, r in paper["recovered"].items():
        rows.append([f"lambda_min(T) = {_fmt(r['lambda_min_T_table_ii'])} ({r['mode']})", _fmt(r["uniform_K1"]),
                     r["condition_a"]["torus"]["verdict"], r["condition_a"]["limits"]["verdict"],
                     _a_prime_text(r["condition_a_prime_limits"])])
    b.append(_Block("h3", "The gains behind Table II"))
    b.append(_Block("p", "Assuming uniform gains per mode, the K1 that gives the paper's lambda_min(T) on our model "
                         "(a check that our T matrices are the paper's: T depends only on P, V and K1), and whether "
                         "the paper's own conditions then hold with our certified alpha:"))
    b.append(_Block("table", rows))
    for key, r in paper["recovered"].items():
        for box in ("torus", "limits"):
            b.append(_Block("p", f"{r['mode']} with the Table II gain, {box}: {r['condition_a'][box]['reason']}"))

    if "switched" in cert:
        figs["switched.png"] = _figure_switched(cert)
        b += _switched_blocks(cert)

    b.append(_Block("h2", "Gains and matrices"))
    for name, m in modes.items():
        g = m["gains"]
        b.append(_Block("p", f"{name}: K1 = {_fmt(g['K1'][0])}, K2 = {_fmt(g['K2'][0])}, K3 = {_fmt(g['K3'][0])} "
                             f"(V/rad, V s/rad; uniform over the {m['n_drives']} drives"
                             + (f"; mirror of {m['mirror_of']}" if m["mirror_of"] else "") + ")."
                             f" Equilibrium residual of (17)/(29) at the nominal postures: "
                             f"max |xdot| = {_fmt(max(e['residual'] for e in m['equilibrium']), 3)}. Regulation: "
                             f"{m['regulation']['runs']} runs, final error <= {_fmt(m['regulation']['final_error_max'], 3)} "
                             f"(tolerance {m['regulation']['tolerance']}): "
                             + ("converged" if m["regulation"]["converged"] else "NOT converged") + "."))
    b.append(_Block("p", "T, R and S of every mode are in certificate.json (`modes.<mode>.matrices`), so the "
                         "eigenvalue conditions can be re-checked with numpy alone."))
    b.append(_Block("h2", "Assumptions"))
    for a in cert["assumptions"]:
        b.append(_Block("p", a))
    return b, figs


def _markdown(blocks: list[_Block]) -> str:
    out = []
    for blk in blocks:
        if blk.kind in ("h1", "h2", "h3"):
            out.append("#" * int(blk.kind[1]) + " " + blk.content)
        elif blk.kind == "p":
            out.append(blk.content)
        elif blk.kind == "table":
            head, *rows = blk.content
            out.append("| " + " | ".join(head) + " |")
            out.append("|" + "---|" * len(head))
            out += ["| " + " | ".join(r) + " |" for r in rows]
        elif blk.kind == "figure":
            path, caption = blk.content
            out.append(f"![{caption}]({path})")
        out.append("")
    return "\n".join(out)


def _html(blocks: list[_Block], title: str) -> str:
    out = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">', f"<title>{html.escape(title)}</title>",
           "<style>body{font-family:sans-serif;max-width:1100px;margin:2em auto;line-height:1.45}"
           "table{border-collapse:collapse;font-size:0.9em}td,th{border:1px solid #bbb;padding:3px 7px}"
           "th{background:#eee}img{max-width:100%}</style></head><body>"]
    for blk in blocks:
        if blk.kind in ("h1", "h2", "h3"):
            out.append(f"<{blk.kind}>{html.escape(blk.content)}</{blk.kind}>")
        elif blk.kind == "p":
            out.append(f"<p>{html.escape(blk.content).replace('`', '')}</p>")
        elif blk.kind == "table":
            head, *rows = blk.content
            out.append("<table><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in head) + "</tr>")
            out += ["<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>" for r in rows]
            out.append("</table>")
        elif blk.kind == "figure":
            path, caption = blk.content
            out.append(f'<figure><img src="{html.escape(path)}" alt="{html.escape(caption)}">'
                       f"<figcaption>{html.escape(caption)}</figcaption></figure>")
    out.append("</body></html>")
    return "\n".join(out) + "\n"


def _walk_blocks(walk: dict, walk_dir: str) -> list[_Block]:
    """The simulated walk (``hybridwalk simulate``): its summary and figures, by reference."""
    seq = " ".join(m.upper() for m in walk["mode_sequence"])
    te, com, volt = walk["tracking_error_rad"], walk["com_error_m"], walk["voltage"]
    rows = [["phase", "count", "mean (s)", "min (s)", "max (s)"]]
    for m, d in walk["phase_durations"].items():
        if d["count"]:
            rows.append([m.upper(), str(d["count"]), _fmt(d["mean"], 4), _fmt(d["min"], 4), _fmt(d["max"], 4)])
    b = [_Block("h2", "The switched closed loop: a simulated walk"),
         _Block("p", f"`hybridwalk simulate` with the same gains: {walk['steps_planned']} steps planned, "
                     f"{walk['status']} ({walk['message']}). Mode sequence driven by the simulated foot forces: {seq}. "
                     f"Tracking error in the active mode's coordinates: max {_fmt(te['active_mode_max'], 4)} rad; "
                     f"CoM error max {_fmt(com['max'], 3)} m; largest |u| {_fmt(volt['max_abs_V'], 4)} V."),
         _Block("table", rows)]
    for name, caption in (("fig5_joint_tracking.png", "Joint tracking (paper Fig. 5)"),
                          ("fig6_com_feet.png", "CoM and feet (paper Fig. 6)"),
                          ("fig7_foot_forces.png", "Foot forces with the FSM phases shaded (paper Fig. 7)"),
                          ("fig8_voltages.png", "Control voltages (paper Fig. 8)"),
                          ("fig_modes.png", "Mode sequence, planned and driven by the forces")):
        b.append(_Block("figure", (f"{walk_dir}/{name}", caption)))
    return b


def render_report(cert: dict, *, walk: dict | None = None, walk_dir: str = "walk") -> dict[str, bytes]:
    """report.md, report.html and the figures, as file name -> bytes (the walk's figures are
    referenced from ``walk_dir``, relative to the report, when a walk summary is given)."""
    blocks, figs = _blocks(cert)
    if walk is not None:
        at = next(i for i, blk in enumerate(blocks) if blk.kind == "h2" and blk.content == "Gains and matrices")
        blocks[at:at] = _walk_blocks(walk, walk_dir)
    files = dict(figs)
    files["report.md"] = _markdown(blocks).encode()
    files["report.html"] = _html(blocks, f"hybridwalk certificate: {cert['model']['name']}").encode()
    return files
