"""The ``hybridwalk`` command line (docs/design.md §8). The only module that prints or exits.

Every input error (bad model, gain file or option) is one line on stderr naming the field, exit
status 2, no traceback, and nothing half-written.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from hybridwalk.errors import ArtifactError, HybridwalkError, OptionError
from hybridwalk.model.chain import builtin_models, load_model

__all__ = ["main", "build_parser"]


class _Parser(argparse.ArgumentParser):
    """argparse, with usage errors as one line and exit status 2."""

    def error(self, message: str):  # pragma: no cover - exercised through main()
        self.exit(2, f"hybridwalk: error: {message}\n")


def _model_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--model", default="coman", metavar="coman|FILE",
                   help=f"built-in model ({', '.join(builtin_models())}) or a model TOML file (default: coman)")


def cmd_derive(args: argparse.Namespace) -> int:
    from hybridwalk.derivation.codegen import check_artifacts, generate, write_artifacts

    model = load_model(args.model)
    out = Path(args.out) / model.name
    t0 = time.perf_counter()
    artifacts = generate(model)
    seconds = time.perf_counter() - t0
    if args.check:
        problems = check_artifacts(artifacts, out)
        if problems:
            raise ArtifactError(
                f"{out}: {len(problems)} file(s) differ from what the code generates now: "
                f"{', '.join(problems[:5])}{' ...' if len(problems) > 5 else ''}; run `hybridwalk derive`"
            )
        print(f"{out}: {len(artifacts.files)} files up to date (model digest {model.digest[:12]}, {seconds:.2f} s)")
        return 0
    write_artifacts(artifacts, out)
    print(f"{out}: wrote {len(artifacts.files)} files for modes {', '.join(model.mode_names)} in {seconds:.2f} s")
    return 0


def cmd_export_urdf(args: argparse.Namespace) -> int:
    from hybridwalk.files import write_file
    from hybridwalk.model.urdf import mode_urdf

    model = load_model(args.model)
    text = mode_urdf(model, args.mode)
    write_file(Path(args.output), text)
    print(f"{args.output}: URDF of {model.name} mode {args.mode} ({model.mode(args.mode).n_joints} joints)")
    return 0


def _progress(enabled: bool):
    """A tqdm progress-bar factory (stderr) for long runs, or None."""
    if not enabled:
        return None
    from tqdm import tqdm

    def factory(label: str):
        bar = tqdm(desc=label, unit="box", leave=False, file=sys.stderr, delay=1.0, mininterval=0.5)

        def update(n: int, lower: float, upper: float) -> None:
            bar.n = n
            bar.set_postfix_str(f"[{lower:.6g}, {upper:.6g}]", refresh=False)
            bar.refresh()
        return update
    return factory


def cmd_certify(args: argparse.Namespace) -> int:
    from hybridwalk.per_mode.modes import CertifyOptions
    from hybridwalk.files import write_file
    from hybridwalk.model.gains import load_gains
    from hybridwalk.pipeline import CertifyRun, certificate_bytes, certify

    if args.compare_gains is not None and (args.no_walk or not args.switched):
        raise OptionError("--compare-gains needs --switched and the simulated walk (not --no-walk)")
    model = load_model(args.model)
    gains = load_gains(args.gains, model)
    other = load_gains(args.compare_gains, model) if args.compare_gains is not None else None
    switched = None
    if args.switched:
        from hybridwalk.switched.error_dynamics import SwitchedOptions

        switched = SwitchedOptions(robust_segments=args.robust_dwell, reference_rate=args.reference_rate,
                                   exact=not args.no_exact)
    run = CertifyRun(switched=switched, derivations=Path(args.derivations) / model.name, walk=not args.no_walk,
                     compare_gains=other, compare_label=f"{args.compare_gains} ({other.source})" if other else "")
    t0 = time.perf_counter()
    tty = sys.stderr.isatty()

    def say(msg: str) -> None:
        if tty:
            print(f"  [{time.perf_counter() - t0:6.1f} s] {msg}", file=sys.stderr)
    cert = certify(model, gains, CertifyOptions(tol=args.tol), run, progress=_progress(tty), say=say)
    path = write_file(Path(args.out) / model.name / "certificate.json", certificate_bytes(cert))
    print(f"{path}: certificate for {model.name} in {time.perf_counter() - t0:.1f} s")
    _print_certificate(cert, switched_asked=args.switched)
    return 0


def _print_certificate(cert: dict, *, switched_asked: bool) -> None:
    for name, m in cert["modes"].items():
        for box, r in m["boxes"].items():
            al = r["alpha"]
            print(f"  {name:4s} {box:6s} alpha in [{al['lower']:.6g}, {al['upper']:.6g}]  "
                  f"lambda_min(T) = {m['margins']['lambda_min_T']['value']:.6g}  {r['theorem']['verdict']}")
            if r["theorem"]["verdict"] != "certified":
                for why in r["theorem"]["reasons"]:
                    print(f"       {why}")
    if "switched" in cert:
        sw = cert["switched"]
        c = sw["common"]["linearisation"]
        print(f"  switched: common quadratic Lyapunov function: {c['verdict']} ({c['solver']}: {c['solver_status']})")
        u = sw["dwell_time"]["uniform"]
        if u["verdict"] == "certified":
            print(f"  switched: uniform dwell time T* = {max(u['dwell'].values()):.4g} s ({u['message']})")
        else:
            print(f"  switched: no uniform dwell time: {u['message']}")
        print(f"  switched: {sw['gait_comparison']['statement']}")
        if "retune" in sw:
            print(f"  switched, compared: {sw['retune']['statement']}")
    elif switched_asked:
        print("  switched: not applicable (the model has no transitions between modes)")


def cmd_report(args: argparse.Namespace) -> int:
    import json

    from hybridwalk.files import write_file
    from hybridwalk.pipeline import read_certificate, walk_directory
    from hybridwalk.report.render import render_report

    model = load_model(args.model)
    folder = Path(args.out) / model.name
    cert = read_certificate(folder, model)
    walk_dir = walk_directory(args.out, model)
    walk = json.loads((walk_dir / "summary.json").read_text()) if (walk_dir / "summary.json").is_file() else None
    files = render_report(cert, walk=walk, walk_dir=f"../walk/{model.name}")
    for name, data in files.items():
        write_file(folder / name, data)
    print(f"{folder}: wrote {', '.join(sorted(files))}")
    return 0


def cmd_tune(args: argparse.Namespace) -> int:
    from hybridwalk.files import write_file
    from hybridwalk.model.gains import gains_to_toml
    from hybridwalk.synthesis.tuning import TuningOptions, options_dict, synthesize

    model = load_model(args.model)
    options = TuningOptions(alpha_margin=args.alpha_margin, voltage_limit=args.voltage_limit)
    if args.switched:
        return _tune_switched(args, model, options)
    if args.gains is not None or args.max_evaluations is not None:
        raise OptionError("--gains and --max-evaluations belong to `tune --switched`")
    gains, results, alphas = synthesize(model, options)
    header = (f"Gains for model {model.name} (digest {model.digest[:16]}), produced by `hybridwalk tune`;\n"
              "do not edit by hand: rerun the synthesis instead (hybridwalk/synthesis/tuning.py).\n"
              f"options: {options_dict(options)}\n"
              + "\n".join(f"{r.mode}: decay rate {r.decay_rate:.6g} 1/s, lambda_min(T) {r.lambda_min_T:.6g} > "
                          f"(1 + margin) alpha_torus = {(1 + options.alpha_margin) * r.alpha:.6g}, "
                          f"lambda_min(sym R) {r.lambda_min_sym_R:.6g}, voltage budget {r.voltage_budget_used:.4g} V"
                          for r in results.values()))
    write_file(Path(args.output), gains_to_toml(gains, header=header))
    print(f"{args.output}: gains for {', '.join(model.mode_names)}")
    print(header)
    return 0


def _tune_switched(args: argparse.Namespace, model, options) -> int:
    from hybridwalk.files import write_file
    from hybridwalk.model.gains import gains_to_toml, load_gains
    from hybridwalk.model.modes import transitions
    from hybridwalk.synthesis.switched import SwitchedTuningOptions, synthesize_switched
    from hybridwalk.synthesis.tuning import options_dict

    if not transitions(model):
        raise OptionError(f"--switched: model {model.name!r} has no transitions between modes")
    base = load_gains(args.gains, model)
    budget = 120 if args.max_evaluations is None else args.max_evaluations
    sw_options = SwitchedTuningOptions(max_evaluations=budget, conditions=options)
    gains, results = synthesize_switched(model, base, sw_options)

    def rate(x):
        return "none" if x is None else f"{x:.6g} 1/s"
    header = (f"Gains for model {model.name} (digest {model.digest[:16]}), produced by `hybridwalk tune --switched` "
              f"from {args.gains or 'the shipped gains'};\ndo not edit by hand: rerun the synthesis instead "
              "(hybridwalk/synthesis/switched.py).\n"
              f"options: {options_dict(options)}, max_evaluations {budget}\n"
              + "\n".join(f"{r.mode}: certified gravity-LDI decay rate over the joint box {rate(r.decay_before)} -> "
                          f"{rate(r.decay_after)} ({r.evaluations} evaluations); K1 {r.after.K1[0]:.6g}, "
                          f"K2 {r.after.K2[0]:.6g}, K3 {r.after.K3[0]:.6g}; condition margins "
                          + ", ".join(f"{c:.4g}" for c in r.conditions) for r in results.values())
              + "\njudged by their dwell times: hybridwalk certify --switched --robust-dwell 4 --compare-gains FILE "
                "(or --gains FILE)")
    write_file(Path(args.output), gains_to_toml(gains, header=header))
    print(f"{args.output}: gains for {', '.join(model.mode_names)}")
    print(header)
    return 0


def cmd_bound(args: argparse.Namespace) -> int:
    import json

    from tqdm import tqdm

    from hybridwalk.bounds.alpha import alpha_bound
    from hybridwalk.derivation.symbolic import derive, derive_all

    model = load_model(args.model)
    if args.mode == "all":
        derivations = derive_all(model)
    else:
        model.mode(args.mode)                              # a one-line error for an unknown mode
        derivations = {args.mode: derive(model, args.mode)}
    results = []
    for name, d in derivations.items():
        with tqdm(desc=f"alpha {name} {args.box}", unit=" boxes", delay=1.0, file=sys.stderr, leave=False) as bar:
            def progress(boxes: int, lower: float, open_boxes: int, bar=bar) -> None:
                bar.update(boxes - bar.n)
                bar.set_postfix_str(f"open {open_boxes}, lower {lower:.6g}", refresh=False)

            results.append(alpha_bound(d, args.box, tol=args.tol, max_boxes=args.max_boxes,
                                       max_seconds=args.max_seconds, progress=progress))
    if args.json:
        print(json.dumps([r.to_dict() for r in results], indent=2))
    else:
        print(f"alpha = sup ||d tau_g/dq||_2 for model {model.name}, box {args.box}, tol {args.tol:g}")
        print(f"{'mode':<6}{'lower':>14}{'upper':>14}{'upper/lower-1':>15}{'boxes':>9}{'seconds':>9}  status")
        for r in results:
            print(f"{r.mode:<6}{r.lower:>14.6f}{r.upper:>14.6f}{r.gap:>15.2e}{r.boxes_processed:>9d}"
                  f"{r.seconds:>9.2f}  {r.status}")
        print(f"upper: {results[0].method} (rigorous); lower: attained at the witness (rad):")
        for r in results:
            print(f"  {r.mode:<6}[{', '.join(f'{v:.4f}' for v in r.witness)}]")
    return 0 if all(r.status == "converged" for r in results) else 1

def cmd_simulate(args: argparse.Namespace) -> int:
    import math

    from hybridwalk.walk.artifacts import open_artifacts
    from hybridwalk.errors import OptionError
    from hybridwalk.files import write_directory
    from hybridwalk.model.gains import load_gains
    from hybridwalk.pipeline import walk_directory
    from hybridwalk.walk.outputs import simulation_files
    from hybridwalk.walk.plant import PlantOptions
    from hybridwalk.walk.sim import SimOptions, simulate, summarize
    from hybridwalk.walk.trajectory import WalkOptions, plan_walk

    if not (math.isfinite(args.duration) and args.duration > 0):
        raise OptionError(f"--duration must be a finite number of seconds > 0, got {args.duration!r}")
    model = load_model(args.model)
    gains = load_gains(args.gains, model)
    artifacts = open_artifacts(model, Path(args.derivations) / model.name)
    walk = plan_walk(artifacts, WalkOptions.for_duration(args.duration))
    options = SimOptions(plant=PlantOptions(compile=not args.no_compile), ds_reference=args.ds_reference)
    result = simulate(artifacts, gains, walk, options)
    out = walk_directory(args.out, model)
    write_directory(out, simulation_files(result, walk, model, timeseries=not args.no_timeseries))
    s = summarize(result, walk, model)
    seq = " ".join(m.upper() for m in s["mode_sequence"])
    durations = ", ".join(f"{m.upper()} {d['count']} x {d['mean']:.3f} s" for m, d in s["phase_durations"].items() if d["count"])
    print(f"{out}: {s['status']} ({s['message']}), {walk.options.n_steps} steps planned")
    print(f"  modes: {seq}")
    print(f"  phases (mean): {durations}")
    print(f"  tracking error, active mode: max {s['tracking_error_rad']['active_mode_max']:.4f} rad; "
          f"CoM max {s['com_error_m']['max']:.4f} m; max |u| {s['voltage']['max_abs_V']:.1f} V")
    print(f"  real-time factor {s['real_time_factor']:.1f} (loop {s['wall_seconds']:.2f} s, setup {s['setup_seconds']:.2f} s)")
    return 0 if result.status == "completed" else 1


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="hybridwalk", description="Symbolic derivation and certificates for switched "
                     "walking controllers of compliant bipeds.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("derive", help="derive tau_g, its Jacobian, M, C; emit CasADi functions and C code")
    _model_arg(p)
    p.add_argument("--out", default="derivations", help="parent folder; files go to OUT/<model>/ (default: derivations)")
    p.add_argument("--check", action="store_true", help="fail if the files in OUT/<model>/ differ from a fresh derivation")
    p.set_defaults(func=cmd_derive)

    p = sub.add_parser("export-urdf", help="write a fixed-base planar URDF of one mode's chain")
    _model_arg(p)
    p.add_argument("--mode", required=True, help="mode name (coman: ds, lss, rss)")
    p.add_argument("-o", "--output", required=True, help="URDF file to write")
    p.set_defaults(func=cmd_export_urdf)

    p = sub.add_parser("certify", help="check Theorems 1 and 2 per mode; write certificates/<model>/certificate.json")
    _model_arg(p)
    p.add_argument("--gains", default=None, help="gain file (default: the model's shipped gains)")
    p.add_argument("--out", default="certificates", help="parent folder (default: certificates)")
    p.add_argument("--tol", type=_positive_float, default=1e-3, help="relative gap of the alpha bounds (default 1e-3)")
    p.add_argument("--switched", action="store_true",
                   help="also certify DS/LSS/RSS together (common Lyapunov function, dwell times, tracking bound)")
    p.add_argument("--robust-dwell", type=_nonneg_int, default=0, metavar="K",
                   help="with --switched: check the gravity LDIs (walk envelope, joint box) at the gait's shortest "
                        "stays with K-segment piecewise-linear Lyapunov functions, and bisect the DS dwell where "
                        "that fails (large SDPs, minutes; default 0: not run)")
    p.add_argument("--reference-rate", type=_positive_float, default=1.0, metavar="R",
                   help="with --switched: bound on |dq_d/dt| in rad/s for the tracking bound (default 1)")
    p.add_argument("--no-exact", action="store_true", help="with --switched: float checks only (no rational / arb)")
    p.add_argument("--derivations", default="derivations", metavar="DIR",
                   help="with --switched: generated functions for simulating the default walk (default: derivations)")
    p.add_argument("--compare-gains", default=None, metavar="FILE",
                   help="with --switched: judge another gain file the same way over the joint box, with its own "
                        "simulated walk (e.g. from `hybridwalk tune --switched`); written to switched.retune")
    p.add_argument("--no-walk", action="store_true",
                   help="with --switched: do not simulate the default walk (compare with the planned gait only)")
    p.set_defaults(func=cmd_certify)

    p = sub.add_parser("report", help="render certificates/<model>/certificate.json as report.md, report.html, PNGs")
    _model_arg(p)
    p.add_argument("--out", default="certificates", help="parent folder (default: certificates)")
    p.set_defaults(func=cmd_report)

    p = sub.add_parser("tune", help="synthesise per-mode gains (maximal decay rate under the theorems' conditions)")
    _model_arg(p)
    p.add_argument("-o", "--output", required=True, help="gain file to write")
    p.add_argument("--alpha-margin", type=_positive_float, default=0.10,
                   help="require lambda_min(T) >= (1 + margin) alpha_torus (default 0.10)")
    p.add_argument("--voltage-limit", type=_positive_float, default=24.0, help="motor voltage budget in V (default 24)")
    p.add_argument("--switched", action="store_true",
                   help="retune the double-support gains for the switched certificate: maximise the certified decay "
                        "rate of the gravity LDI over the joint box, starting from --gains, within the same conditions")
    p.add_argument("--gains", default=None, help="with --switched: starting gain file (default: the shipped gains)")
    p.add_argument("--max-evaluations", type=_positive_int, default=None, metavar="N",
                   help="with --switched: Nelder-Mead budget per mode (default 120)")
    p.set_defaults(func=cmd_tune)

    from hybridwalk.bounds.alpha import DEFAULTS

    p = sub.add_parser("bound", help="certify alpha >= ||d tau_g/dq||_2 over a box (exit 1 if a budget runs out)")
    _model_arg(p)
    p.add_argument("--mode", default="all", help="mode name (coman: ds, lss, rss) or all (default)")
    p.add_argument("--box", default="limits", choices=["limits", "torus"],
                   help="joint-limit box or the whole torus [-pi, pi]^n (default: limits)")
    p.add_argument("--tol", type=float, default=DEFAULTS["tol"], help="target upper/lower - 1 (default: %(default)g)")
    p.add_argument("--max-boxes", type=int, default=DEFAULTS["max_boxes"], help="branch-and-bound budget (default: %(default)d)")
    p.add_argument("--max-seconds", type=float, default=DEFAULTS["max_seconds"], help="time budget per mode (default: %(default)g)")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.set_defaults(func=cmd_bound)

    p = sub.add_parser("simulate", help="walk the model: ZMP-preview trajectory, force-driven FSM, switched closed "
                       "loop; time series, summary and figures")
    _model_arg(p)
    p.add_argument("--duration", type=float, default=10.0, metavar="S",
                   help="seconds to simulate; the walk takes as many steps as fit (default: 10)")
    p.add_argument("--out", default="certificates",
                   help="parent folder; files go to OUT/walk/<model>/, where `report --out OUT` finds them "
                        "(default: certificates)")
    p.add_argument("--gains", default=None, metavar="FILE", help="gain file (default: the gains shipped for the model)")
    p.add_argument("--derivations", default="derivations", metavar="DIR",
                   help="parent folder of the generated functions, DIR/<model>/ (default: derivations)")
    p.add_argument("--ds-reference", choices=("average", "per_leg"), default="average",
                   help="DS reference of the drives: the legs' average (paper eq. (11), default) or each leg's own")
    p.add_argument("--no-compile", action="store_true", help="evaluate the plant in CasADi's VM instead of compiled C")
    p.add_argument("--no-timeseries", action="store_true",
                   help="write only the summary, switches and figures (no timeseries.npz / .csv)")
    p.set_defaults(func=cmd_simulate)
    return parser


def _int_at_least(low: int):
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
        if v < low:
            raise argparse.ArgumentTypeError(f"must be >= {low}, got {v}")
        return v
    return parse


_nonneg_int, _positive_int = _int_at_least(0), _int_at_least(1)


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not (v > 0 and v < float("inf")):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return v


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except HybridwalkError as exc:
        print(f"hybridwalk: error: {exc}", file=sys.stderr)
        return 2 if not isinstance(exc, ArtifactError) else 1
    except KeyboardInterrupt:
        print("hybridwalk: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
