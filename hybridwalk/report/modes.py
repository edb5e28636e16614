"""The per-mode part of the report: Theorems 1 and 2 per mode and box, the figures of alpha,
the margins and regulation, the reading of the paper's Table II, the gains.

The certificate's per-mode records hold verdicts (:mod:`hybridwalk.verdicts`) and numbers; the
sentences are composed here, from those records only (:func:`theorem_reasons` is also what
``hybridwalk certify`` prints)."""

from __future__ import annotations

import numpy as np

from hybridwalk.report.markup import Block, fmt, grouped_bars, pyplot, save_png

__all__ = ["a_prime_text", "condition_a_text", "condition_a_reason", "theorem_verdict", "theorem_reasons",
           "figure_alpha", "figure_margins", "figure_regulation", "mode_blocks", "mode_text_blocks", "gains_blocks"]

#: How condition (a)'s verdict reads: it holds, fails (no valid alpha exists) or is undecided.
CONDITION_A_TEXT = {"certified": "holds", "refuted": "fails", "not_found": "undecided"}
#: How the theorem's verdict reads (its conditions are sufficient only: never "refuted").
THEOREM_TEXT = {"certified": "certified", "not_found": "not certified"}
CONDITION_LABEL = {"a": "(a)", "a_prime": "(a')", "b": "(b)"}


def a_prime_text(r: dict) -> str:
    """Condition (a') in a table cell, from its record."""
    if r["verdict"] == "refuted":
        return f"refuted: lambda_min = {fmt(r['upper'])} < 0 at the witness"
    return f"{r['verdict']}: lambda_min >= {fmt(r['lower'])}"


def condition_a_text(verdict: str) -> str:
    """Condition (a)'s verdict as a word: holds, fails, undecided."""
    return CONDITION_A_TEXT.get(verdict, verdict)


def condition_a_reason(a: dict, lambda_min_T: float, alpha: dict) -> str:
    """Why condition (a) has its verdict: lambda_min(T) against the alpha record's bracket."""
    if a["verdict"] == "certified":
        return f"lambda_min(T) = {lambda_min_T:.6g} > alpha_upper = {alpha['upper']:.6g}"
    if a["verdict"] == "refuted":
        return (f"lambda_min(T) = {lambda_min_T:.6g} <= ||d tau_g/dq(witness)|| = {alpha['lower']:.6g}: "
                "no valid alpha exists")
    return f"alpha_lower = {alpha['lower']:.6g} < lambda_min(T) = {lambda_min_T:.6g} <= alpha_upper"


def theorem_verdict(theorem: dict, *, with_via: bool = True) -> str:
    """The theorem's verdict as read: "certified via (a) and (b)", "not certified", ..."""
    text = THEOREM_TEXT.get(theorem["verdict"], theorem["verdict"])
    if with_via and theorem["via"]:
        text += " via " + " and ".join(CONDITION_LABEL[c] for c in theorem["via"])
        if "a" not in theorem["via"] and "a" in theorem["unmet"]:
            text += "; (a) alone does not hold"
    return text


def theorem_reasons(m: dict, box: str) -> list[str]:
    """One line per condition of the theorem that did not hold on ``box``, from the mode's record
    ``m`` (an entry of the certificate's ``modes``)."""
    r = m["boxes"][box]
    lines = []
    for c in r["theorem"]["unmet"]:
        if c == "b":
            lines.append(f"(b) fails: lambda_min(sym R) = {m['margins']['lambda_min_sym_R']['value']:.6g} <= 0")
        elif c == "a":
            a = r["condition_a"]
            lines.append(f"(a) {condition_a_text(a['verdict'])}: "
                         + condition_a_reason(a, m["margins"]["lambda_min_T"]["value"], r["alpha"]))
        else:
            ap = r["condition_a_prime"]
            lines.append(f"(a') {ap['verdict']}: {ap['message']}")
    return lines


def figure_alpha(cert: dict) -> bytes:
    """Left: boxes still open against boxes processed (the branch and bound has certified the
    bound when none is open). Right: the certified interval [lower, upper] of alpha per mode/box."""
    plt = pyplot()
    modes = cert["modes"]
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    ax = axes[0]
    for name, m in modes.items():
        for box, style in (("limits", "-"), ("torus", "--"), ("walk", ":")):
            if box not in m["boxes"]:
                continue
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
        for box in m["boxes"]:
            al = m["boxes"][box]["alpha"]
            labels.append(f"{name}\n{box}")
            lows.append(al["lower"])
            ups.append(al["upper"])
    grouped_bars(ax, labels, [(lows, "lower (attained at the witness)"), (ups, "upper (rigorous)")],
                  "alpha (Nm/rad)", "certified alpha per mode and box")
    fig.tight_layout()
    return save_png(fig)


def figure_margins(cert: dict) -> bytes:
    plt = pyplot()
    modes = cert["modes"]
    names = list(modes)
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))

    def per_mode(f):
        return [f(modes[n]) for n in names]
    grouped_bars(axes[0], names, [(per_mode(lambda m: m["margins"]["lambda_min_T"]["value"]), "lambda_min(T)"),
                                   (per_mode(lambda m: m["boxes"]["torus"]["alpha"]["upper"]), "alpha (torus)"),
                                   (per_mode(lambda m: m["boxes"]["limits"]["alpha"]["upper"]), "alpha (limits)")],
                  "Nm/rad", "condition (a): lambda_min(T) > alpha", fontsize=10)
    grouped_bars(axes[1], names,
                  [(per_mode(lambda m: m["boxes"]["torus"]["condition_a_prime"]["lower"]),
                    "min lambda_min(T - blkdiag(H, 0)), torus"),
                   (per_mode(lambda m: m["boxes"]["limits"]["condition_a_prime"]["lower"]), "same, joint box")],
                  "certified lower bound (Nm/rad)", "condition (a'): T - blkdiag(d tau_g/dq, 0) > 0", fontsize=10)
    axes[1].axhline(0.0, color="k", lw=0.8)
    fig.tight_layout()
    return save_png(fig)


def figure_regulation(cert: dict) -> bytes:
    plt = pyplot()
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
    return save_png(fig)


def mode_blocks(cert: dict) -> tuple[list[Block], dict[str, bytes]]:
    """The per-mode part of the report (:func:`mode_text_blocks`) and its figures."""
    figs = {"alpha_bounds.png": figure_alpha(cert), "margins.png": figure_margins(cert),
            "regulation.png": figure_regulation(cert)}
    return mode_text_blocks(cert), figs


def mode_text_blocks(cert: dict) -> list[Block]:
    """Verdicts per mode and box with the reasons, the figures' captions, Table II beside ours."""
    model = cert["model"]
    modes = cert["modes"]
    b: list[Block] = [
        Block("h1", f"Certificate report: {model['name']}"),
        Block("p", f"Model digest `{model['digest']}`; gains from `{cert['gains_source']}`; "
                    f"hybridwalk {cert['versions']['hybridwalk']}. Rendered from `certificate.json` by "
                    "`hybridwalk report`; every number below is in that file with its method."),
        Block("h2", "What is proved, and what is not"),
        Block("p", "Proved, each on the model and region its section names: the paper's Theorems 1 and 2 per "
                    "mode (regulation of each mode's compliant chain to a fixed posture, on the torus, the joint box "
                    "and the box the simulated walk visits; over the parameter box where the report has that "
                    "section) and, when certified, the switched certificates (the "
                    "closed loops linearised at one crouch posture, and a gravity LDI with the inertia frozen and "
                    "the Coriolis term dropped). Not proved: that the walking robot tracks its moving reference. No "
                    "certificate here is about the nonlinear hybrid closed loop along the walk's reference, with its "
                    "switching and impacts (a certified tube around the gait is hybridwalk's open issue 14); where "
                    "this report has a funnel section, that funnel covers a stretch of one single-support phase of "
                    "the mode chain only. The walks below, on the mode chains and on the physical plants, are "
                    "simulations."),
        Block("h2", "Verdicts"),
        Block("p", "Theorems 1 and 2 of the paper: the equilibrium (q_d, theta_d, 0, 0) under desired gravity "
                    "compensation is unique and asymptotically stable if (a) lambda_min(T) > alpha and (b) the "
                    "symmetric part of the dissipation matrix R is positive definite; (a') T - blkdiag(d tau_g/dq(q), 0) "
                    "> 0 for all q is weaker than (a) and enough for the same proof. On the torus the result is "
                    "global (the paper's claim); on the joint box it is regional."
                    + (" The walk box is the range of the simulated walk's q and q_d in that mode, widened by "
                       f"{fmt(cert['options']['walk_margin'])} rad: where the walk goes (the theorem there is regional "
                       "like the joint box's; the box is read off a simulation, nothing proves the walk stays in it)"
                       + "".join(f"; walk read: {src}" for src in sorted({m["boxes"]["walk"].get("box_source", "")
                                                                           for m in modes.values() if "walk" in m["boxes"]})
                                 if src) + "."
                       if any("walk" in m["boxes"] for m in modes.values()) else "")),
    ]
    rows = [["mode", "box", "alpha lower", "alpha upper", "gap", "lambda_min(T)", "(a)", "(a') min eig",
             "(b) lambda_min(sym R)", "verdict"]]
    for name, m in modes.items():
        for box, r in m["boxes"].items():
            al = r["alpha"]
            rows.append([name, box, fmt(al["lower"]), fmt(al["upper"]), fmt(al["gap"], 3),
                         fmt(m["margins"]["lambda_min_T"]["value"]), condition_a_text(r["condition_a"]["verdict"]),
                         a_prime_text(r["condition_a_prime"]),
                         fmt(m["margins"]["lambda_min_sym_R"]["value"]), theorem_verdict(r["theorem"])])
    b.append(Block("table", rows))
    for name, m in modes.items():
        for box in m["boxes"]:
            for why in theorem_reasons(m, box):
                b.append(Block("p", f"{name} / {box}: {why}"))
    b += [Block("h2", "How to read the figures"),
          Block("p", "alpha_bounds.png: left, the boxes the branch and bound still has to decide against the boxes "
                      "processed (a box closes once it is certified below (1 + tol) times the best lower bound; the "
                      "bound is certified when none is open; a run closed at the root box shows one point); right, "
                      "the certified interval of alpha per mode and box. margins.png: left, lambda_min(T) against the certified alpha of each "
                      "box (condition (a) needs the first bar above the others); right, the certified smallest "
                      "eigenvalue of T - blkdiag(d tau_g/dq(q), 0) over each box (condition (a') needs it above 0). "
                      "regulation.png: the distance to the equilibrium of closed-loop simulations from random "
                      "initial states (numerical confirmation, independent of the proofs)."),
          Block("figure", ("alpha_bounds.png", "alpha: certified upper and sampled lower bounds")),
          Block("figure", ("margins.png", "Eigenvalue margins per mode")),
          Block("figure", ("regulation.png", "Convergence to (q_d, theta_d) from random initial states"))]

    b.append(Block("h2", "Beside the paper's Table II"))
    b.append(Block("p", "The paper's column holds the values the paper publishes for COMAN; for another robot it "
                        "is a scale of reference, not that robot's values."))
    paper = cert["paper"]
    t2 = paper["table_ii"]
    rows = [["quantity", "paper", "ours", "how ours was computed"]]
    for name, m in modes.items():
        if m["mirror_of"]:
            continue
        key = "ds" if m["n_joints"] != m["n_drives"] else "ss"
        ref = t2[key]
        label = "DS" if key == "ds" else "LSS, RSS"
        rows.append([f"alpha, {label}", fmt(ref["alpha"]),
                     f"{fmt(m['boxes']['torus']['alpha']['upper'])} (torus), "
                     f"{fmt(m['boxes']['limits']['alpha']['upper'])} (joint box)"
                     + (f", {fmt(m['boxes']['walk']['alpha']['upper'])} (walk box)" if "walk" in m["boxes"] else ""),
                     "certified upper bound, interval branch and bound"])
        rows.append([f"lambda_min(T), {label}", fmt(ref["lambda_min_T"]), fmt(m["margins"]["lambda_min_T"]["value"]),
                     "our gains; certified by exact rational LDL^T"])
        if key == "ss":
            g = m["margins"]["gamma"]
            rows.append([f"lambda_min(gamma) (15), {label}", fmt(ref["lambda_min_gamma"]), fmt(g["lambda_min"]),
                         g["form"]])
        g0 = m["margins"]["gamma_0"]
        rows.append([f"lambda_min(gamma_0), {label}", fmt(ref["lambda_min_gamma"]) if key == "ds" else "–",
                     fmt(g0["lambda_min"]), g0["form"]])
    b.append(Block("table", rows))
    b.append(Block("p", "The paper's gamma_0 (16) multiplies the j x j matrix N0 by the n x n matrix D + V K2 and is "
                         "not defined for double support (j = 3, n = 6). Condition (b) is exactly the positive "
                         "definiteness of the Schur complement gamma_0 = N0 - 1/4 S^T (V K3)^2 (D + V K2)^-1 S; in "
                         "single support the paper's gamma (15) equals gamma_0 (D + V K2) per joint, with the same "
                         "sign, so both are reported there. The paper gives neither its parameters nor its gains: "
                         "equality with Table II is not expected."))
    walk = any("condition_a_prime_walk" in r for r in paper["recovered"].values())
    rows = [["Table II entry", "uniform K1 it implies (V/rad)", "(a) on the torus", "(a) on the joint box",
             "(a') on the joint box"] + (["(a) on the walk box", "(a') on the walk box"] if walk else [])]
    for key, r in paper["recovered"].items():
        rows.append([f"lambda_min(T) = {fmt(r['lambda_min_T_table_ii'])} ({r['mode']})", fmt(r["uniform_K1"]),
                     condition_a_text(r["condition_a"]["torus"]["verdict"]),
                     condition_a_text(r["condition_a"]["limits"]["verdict"]),
                     a_prime_text(r["condition_a_prime_limits"])]
                    + ([condition_a_text(r["condition_a"]["walk"]["verdict"]),
                        a_prime_text(r["condition_a_prime_walk"])] if "condition_a_prime_walk" in r else
                       ["–", "–"] if walk else []))
    b.append(Block("h3", "The gains behind Table II"))
    b.append(Block("p", "Assuming uniform gains per mode, the K1 that gives the paper's lambda_min(T) on our model "
                         "(a check that our T matrices are the paper's: T depends only on P, V and K1), and whether "
                         "the paper's own conditions then hold with our certified alpha:"))
    b.append(Block("table", rows))
    for key, r in paper["recovered"].items():
        for box in r["condition_a"]:
            why = condition_a_reason(r["condition_a"][box], r["lambda_min_T_table_ii"],
                                     modes[r["mode"]]["boxes"][box]["alpha"])
            b.append(Block("p", f"{r['mode']} with the Table II gain, {box}: {why}"))
    return b


def gains_blocks(cert: dict) -> list[Block]:
    """Gains, equilibrium residuals and regulation per mode, and the certificate's assumptions."""
    modes = cert["modes"]
    b: list[Block] = []
    b.append(Block("h2", "Gains and matrices"))
    for name, m in modes.items():
        g = m["gains"]
        b.append(Block("p", f"{name}: K1 = {fmt(g['K1'][0])}, K2 = {fmt(g['K2'][0])}, K3 = {fmt(g['K3'][0])} "
                             f"(V/rad, V s/rad; uniform over the {m['n_drives']} drives"
                             + (f"; mirror of {m['mirror_of']}" if m["mirror_of"] else "") + ")."
                             f" Equilibrium residual of (17)/(29) at the nominal postures: "
                             f"max |xdot| = {fmt(max(e['residual'] for e in m['equilibrium']), 3)}. Regulation: "
                             f"{m['regulation']['runs']} runs, final error <= {fmt(m['regulation']['final_error_max'], 3)} "
                             f"(tolerance {m['regulation']['tolerance']}): "
                             + ("converged" if m["regulation"]["verdict"] == "numerical" else "NOT converged") + "."))
    b.append(Block("p", "T, R and S of every mode are in certificate.json (`modes.<mode>.matrices`), so the "
                         "eigenvalue conditions can be re-checked with numpy alone."))
    b.append(Block("h2", "Assumptions"))
    for a in cert["assumptions"]:
        b.append(Block("p", a))
    return b
