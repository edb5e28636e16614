"""The pipeline in Python: model -> derivation -> alpha -> per-mode certificate -> switched
certificate -> report, on COMAN with cheap options (docs/walkthrough.md).

    python examples/walkthrough.py [OUT_DIR]        (default: walkthrough-out)

Writes OUT_DIR/certificate.json (the same format as ``hybridwalk certify``, with fewer regulation
runs and coarser dwell-time bisections, and no walk simulated) and the report rendered from it
(report.md, report.html, PNG figures), and prints one line per verdict. Every verdict is a word of
``hybridwalk.verdicts.VERDICTS``; only "certified" (and "refuted") are proofs.
"""

from __future__ import annotations

import sys
from pathlib import Path

import hybridwalk as hw
from hybridwalk.files import write_file


def main(out: Path) -> None:
    # 1. The model: data, validated once (docs/model-format.md), and the gains shipped with it.
    model = hw.load_model("coman")
    gains = hw.load_gains(None, model)
    print(f"model {model.name}: modes {', '.join(model.mode_names)}")

    # 2. The derivation of one mode: tau_g(q) = -(dU_g/dq)^T, its Jacobian, M(q), C(q, dq) (sympy).
    rss = hw.derive(model, "rss")
    print(f"rss: {rss.n} joints, tau_g(0) = {hw.gravity_torque(rss, [0.0] * rss.n).round(3).tolist()} Nm")

    # 3. alpha >= sup ||d tau_g/dq||_2 on the torus: attained lower bound, rigorous upper bound.
    alpha = hw.alpha_bound(rss, box="torus")
    print(f"alpha(rss, torus) in [{alpha.lower:.4f}, {alpha.upper:.4f}] ({alpha.method})")

    # 4. Theorems 1 and 2 for that mode: condition (a) lambda_min(T) > alpha, (b) sym(R) > 0.
    g = gains.mode("rss")
    margins = hw.theorem_margins(model.mode("rss"), g.K1, g.K2, g.K3)
    holds_a, holds_b = margins.lambda_min_T > alpha.upper, margins.lambda_min_sym_R > 0
    print(f"rss: lambda_min(T) = {margins.lambda_min_T:.4f} > alpha: {holds_a}; "
          f"lambda_min(sym R) = {margins.lambda_min_sym_R:.4g} > 0: {holds_b}")

    #    The per-mode certificate of every mode and box (alpha, (a), (a'), (b), equilibria, runs).
    derivations, loops = hw.derive_closed_loops(model)
    options = hw.CertifyOptions(regulation_runs=1, regulation_duration=1.0)
    per_mode = hw.certify_modes(model, derivations, loops, gains, options)   # typed results
    for name, mode in per_mode.modes.items():
        for box, result in mode.boxes.items():
            print(f"per-mode {name} {box}: {result.theorem.verdict}")

    # 5. The switched certificate: DS, LSS, RSS together, read against the planned gait.
    switched_options = hw.SwitchedOptions(envelope_margin=None, dwell_tol=0.3, T_max=1.0)
    switched = hw.certify_switched(model, derivations, loops, gains, switched_options).to_record()   # plain data
    print(f"switched common (linearisations): {switched['common']['linearisation']['verdict']}")
    for name, result in switched["mode_wise"]["gravity_ldi"].items():
        print(f"switched {name} alone (gravity LDI, joint box): {result['verdict']}")
    for key in ("uniform", "at_gait"):
        print(f"switched dwell time {key}: {switched['dwell_time'][key]['verdict']}")

    # 6. certificate.json and the report rendered from it alone.
    cert = hw.certificate_header(model, gains, options) | per_mode.to_record() | {"switched": switched}
    write_file(out / "certificate.json", hw.certificate_bytes(cert))
    for name, data in sorted(hw.render_report(cert).items()):
        write_file(out / name, data)
    print(f"wrote {out}/certificate.json and the report ({out}/report.md)")


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "walkthrough-out"))
