"""The ``hybridwalk`` command line (docs/design.md §8). The only module that prints or exits.

Every input error (bad model, gain file or option) is one line on stderr naming the field, exit
status 2, no traceback, and nothing half-written. Options are checked before any work: numbers
against the documented ranges in their help (finite, NaN and infinity refused), ``--out`` must be
a folder (or not exist yet) and ``-o`` a file, and the output paths below ``--out``
(:func:`hybridwalk.files.output_path`) before anything is computed. Generated files that do not
match their manifest are exit status 1 (:class:`hybridwalk.errors.ArtifactError`).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

from hybridwalk.errors import ArtifactError, HybridwalkError, OptionError
from hybridwalk.files import check_file_option, check_folder_option, output_path, write_file
from hybridwalk.model.chain import builtin_models, load_model
from hybridwalk.verdicts import HOLDS
from hybridwalk.model.limits import MAX_LINKS_PER_MODE
from hybridwalk.walk import DS_REFERENCES, MAX_DURATION_S, SIMULATION_BYTES_PER_SECOND

__all__ = ["main", "build_parser"]


class _Parser(argparse.ArgumentParser):
    """argparse, with usage errors as one line and exit status 2."""

    def error(self, message: str):  # pragma: no cover - exercised through main()
        self.exit(2, f"hybridwalk: error: {message}\n")


def _model_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--model", default="coman", metavar="coman|FILE",
                   help=f"built-in model ({', '.join(builtin_models())}) or a model TOML file (default: coman)")
    p.add_argument("--max-links", type=_integer(1, MAX_LINKS_RAISED), default=MAX_LINKS_PER_MODE, metavar="N",
                   help=f"links per mode a model file may give (default {MAX_LINKS_PER_MODE}, at most "
                        f"{MAX_LINKS_RAISED}); the derivation grows steeply with the chain (20 links take ~36 s)")


def _load(args: argparse.Namespace):
    """The model of ``--model``, with the link limit of ``--max-links``."""
    return load_model(args.model, max_links=args.max_links)


def cmd_derive(args: argparse.Namespace) -> int:
    from hybridwalk.pipeline import derive_model

    check_folder_option(args.out, "--out")
    print(derive_model(_load(args), args.out, check=args.check).summary())
    return 0


def cmd_export_urdf(args: argparse.Namespace) -> int:
    from hybridwalk.model.urdf import mode_urdf

    check_file_option(args.output, "-o/--output")
    model = _load(args)
    text = mode_urdf(model, args.mode)
    write_file(Path(args.output), text)
    print(f"{args.output}: URDF of {model.name} mode {args.mode} ({model.mode(args.mode).n_joints} joints)")
    return 0


def cmd_import_urdf(args: argparse.Namespace) -> int:
    from hybridwalk.model.drive_table import load_drive_table
    from hybridwalk.model.urdf_import import ImportOptions, import_urdf, parse_assignments
    from hybridwalk.model.urdf_tree import read_urdf

    check_file_option(args.output, "-o/--output")
    options = ImportOptions(joints=parse_assignments(args.joints, "--joints"),
                            posture=parse_assignments(args.posture, "--posture", float),
                            drop=tuple(d.strip() for d in (args.drop or "").split(",") if d.strip()),
                            total_mass=args.total_mass, name=args.name)
    imported = import_urdf(read_urdf(args.urdf), load_drive_table(args.drives), options)
    write_file(Path(args.output), imported.text)
    m = imported.model
    print(f"{args.output}: model {m.name} from {Path(args.urdf).name} (modes {', '.join(m.mode_names)}; "
          f"{sum(s.mass for s in imported.segments.values()):.6g} kg)")
    return 0


def _progress_bars():
    """The one progress-bar factory: label -> callback(boxes processed, best value, open boxes),
    the branch and bounds' progress (:mod:`hybridwalk.bounds.alpha`), drawn with tqdm on stderr
    when stderr is a terminal (else None: no bars in logs). A new label closes the previous bar."""
    if not sys.stderr.isatty():
        return None
    from tqdm import tqdm

    bars: list = []

    def factory(label: str):
        while bars:
            bars.pop().close()
        bars.append(bar := tqdm(desc=label, unit=" boxes", leave=False, file=sys.stderr, delay=1.0, mininterval=0.5))

        def update(boxes: int, best: float, open_boxes: int) -> None:
            bar.update(boxes - bar.n)
            bar.set_postfix_str(f"open {open_boxes}, best {best:.6g}", refresh=False)
        return update
    return factory


#: The side file of ``certify``'s stage timings, beside certificate.json (not in it: the
#: certificate stays deterministic; git ignores the side file).
TIMINGS_FILE = "timings.json"


class _TimedLog:
    """Progress lines of the long steps on stderr, with the seconds since ``t0`` (on a terminal and
    in logs alike: CI and ``make report`` show where the time goes), and their timings."""

    def __init__(self, t0: float):
        self.t0, self.lines = t0, []

    def __call__(self, msg: str) -> None:
        t = time.perf_counter() - self.t0
        self.lines.append((t, msg))
        print(f"  [{t:6.1f} s] {msg}", file=sys.stderr, flush=True)

    def timings(self) -> str:
        """The steps as JSON: each line's start and the seconds until the next line (or now)."""
        end = time.perf_counter() - self.t0
        steps = [{"step": msg, "start_s": round(t, 3), "seconds": round(nxt - t, 3)}
                 for (t, msg), nxt in zip(self.lines, [t for t, _ in self.lines[1:]] + [end])]
        return json.dumps({"total_s": round(end, 3), "steps": steps}, indent=1) + "\n"



def _cache_folder(option: str | None, name: str) -> Path | None:
    """The SDP cache folder ``--cache``/``name`` (checked: a folder, the name kept under it), or None."""
    if option is None:
        return None
    check_folder_option(option, "--cache")
    return output_path(option, name)


def cmd_certify(args: argparse.Namespace) -> int:
    from hybridwalk.model.gains import load_gains
    from hybridwalk.per_mode.modes import CertifyOptions
    from hybridwalk.pipeline import CertifyRun, certificate_path, certify, write_certificate

    if args.compare_gains is not None and (args.no_walk or not args.switched):
        raise OptionError("--compare-gains needs --switched and the simulated walk (not --no-walk)")
    check_folder_option(args.out, "--out")
    t0, model = time.perf_counter(), _load(args)
    certificate_path(args.out, model)  # refused now, not after the computation
    gains = load_gains(args.gains, model)
    other = load_gains(args.compare_gains, model) if args.compare_gains is not None else None
    switched = None
    if args.switched:  # the SDP layer is imported only when asked for
        from hybridwalk.switched.error_dynamics import SwitchedOptions

        switched = SwitchedOptions(robust_segments=args.robust_dwell, reference_rate=args.reference_rate,
                                   exact=not args.no_exact)
    if args.cache is not None and not args.switched:
        raise OptionError("--cache needs --switched (it holds the switched searches' SDP answers)")
    cache = _cache_folder(args.cache, model.name)
    run = CertifyRun(switched=switched, derivations=Path(args.derivations) / model.name, walk=not args.no_walk,
                     compare_gains=other, compare_label=f"{args.compare_gains} ({other.source})" if other else "",
                     cache=cache, previous=certificate_path(args.out, model))
    log = _TimedLog(t0)
    cert = certify(model, gains, CertifyOptions(tol=args.tol), run, progress=_progress_bars(), say=log)
    path = write_certificate(args.out, model, cert)
    write_file(path.parent / TIMINGS_FILE, log.timings())
    print(f"{path}: certificate for {model.name} in {time.perf_counter() - t0:.1f} s")
    _print_certificate(cert, switched_asked=args.switched)
    return 0


def _print_certificate(cert: dict, *, switched_asked: bool) -> None:
    from hybridwalk.report.modes import theorem_reasons, theorem_verdict

    for name, m in cert["modes"].items():
        for box, r in m["boxes"].items():
            al = r["alpha"]
            print(f"  {name:4s} {box:6s} alpha in [{al['lower']:.6g}, {al['upper']:.6g}]  "
                  f"lambda_min(T) = {m['margins']['lambda_min_T']['value']:.6g}  "
                  f"{theorem_verdict(r['theorem'], with_via=False)}")
            if r["theorem"]["verdict"] != "certified":
                for why in theorem_reasons(m, box):
                    print(f"       {why}")
    if "switched" in cert:
        sw = cert["switched"]
        c = sw["common"]["linearisation"]
        print(f"  switched: common quadratic Lyapunov function: {c['verdict']} ({c['solver']}: {c['solver_status']})")
        u = sw["dwell_time"]["uniform"]
        if u["verdict"] in HOLDS:
            print(f"  switched: uniform dwell time T* = {max(u['dwell'].values()):.4g} s ({u['message']})")
        else:
            print(f"  switched: no uniform dwell time: {u['message']}")
        from hybridwalk.report.switched import summary_lines

        for line in summary_lines(sw):
            print(f"  {line}")
    elif switched_asked:
        print("  switched: not applicable (the model has no transitions between modes)")


def cmd_report(args: argparse.Namespace) -> int:
    from hybridwalk.pipeline import write_report

    check_folder_option(args.out, "--out")
    written = write_report(_load(args), args.out)
    print(f"{written.directory}: wrote {', '.join(written.files)}")
    return 0


def cmd_tune(args: argparse.Namespace) -> int:
    from hybridwalk.synthesis.tuning import TuningOptions, synthesize

    check_file_option(args.output, "-o/--output")
    model = _load(args)
    options = TuningOptions(alpha_margin=args.alpha_margin, voltage_limit=args.voltage_limit)
    if args.switched:
        return _tune_switched(args, model, options)
    if args.gains is not None or args.max_evaluations is not None or args.cache is not None:
        raise OptionError("--gains, --max-evaluations and --cache belong to `tune --switched`")
    synthesis = synthesize(model, options)
    write_file(Path(args.output), synthesis.gain_file())
    print(f"{args.output}: gains for {', '.join(model.mode_names)}")
    print(synthesis.header)
    return 0


def _tune_switched(args: argparse.Namespace, model, options) -> int:
    from hybridwalk.model.gains import gains_to_toml, load_gains
    from hybridwalk.model.modes import switching_graph
    from hybridwalk.synthesis.switched import SwitchedTuningOptions, switched_gain_file_header, synthesize_switched

    if not switching_graph(model):
        raise OptionError(f"--switched: model {model.name!r} has no transitions between modes")
    from hybridwalk.pipeline import sdp_cache

    base = load_gains(args.gains, model)
    budget = 120 if args.max_evaluations is None else args.max_evaluations
    sw_options = SwitchedTuningOptions(max_evaluations=budget, conditions=options)
    with sdp_cache(_cache_folder(args.cache, f"{model.name}-tune")):
        gains, results = synthesize_switched(model, base, sw_options)
    header = switched_gain_file_header(model, args.gains or "the shipped gains", sw_options, results)
    write_file(Path(args.output), gains_to_toml(gains, header=header))
    print(f"{args.output}: gains for {', '.join(model.mode_names)}")
    print(header)
    return 0


def cmd_bound(args: argparse.Namespace) -> int:
    import json

    from hybridwalk.pipeline import alpha_table, bound_alphas

    model = _load(args)
    results = bound_alphas(model, args.mode, args.box, tol=args.tol, max_boxes=args.max_boxes,
                           max_seconds=args.max_seconds, progress=_progress_bars())
    if args.json:
        print(json.dumps([r.to_dict() for r in results], indent=2))
    else:
        print(alpha_table(model, args.box, args.tol, results))
    return 0 if all(r.status == "converged" for r in results) else 1


def cmd_robust(args: argparse.Namespace) -> int:
    from hybridwalk.model.gains import load_gains
    from hybridwalk.per_mode.modes import CertifyOptions
    from hybridwalk.pipeline import ROBUST_FILE, certificate_directory, write_robust
    from hybridwalk.synthesis.robust import summary_text

    check_folder_option(args.out, "--out")
    model = _load(args)
    study = write_robust(model, load_gains(args.gains, model), args.parameter_box, args.out, tune=args.tune,
                         options=CertifyOptions(tol=args.tol))
    print(f"{certificate_directory(args.out, model) / ROBUST_FILE}: {model.name} over {study.parameter_box}")
    print(summary_text(study.to_record()))
    return 0


def cmd_simulate(args: argparse.Namespace) -> int:
    from hybridwalk.model.gains import load_gains
    from hybridwalk.pipeline import simulate_walk
    from hybridwalk.walk.sim import summary_text

    from hybridwalk.model.drives import load_drive_limits, shipped_drive_limits

    check_folder_option(args.out, "--out")
    model = _load(args)
    drives = None if args.drive_limits is None else (
        shipped_drive_limits(model) if args.drive_limits == "shipped" else load_drive_limits(args.drive_limits, model))
    if args.plant != "chain":  # a physical plant: files in OUT/walk-<plant>-<ds reference>/<model>
        from hybridwalk.walks import simulate_physical_walk
        from hybridwalk.walk.closed_loop import physical_summary_text
        folder, summary = simulate_physical_walk(model, load_gains(args.gains, model), args.duration, plant=args.plant,
                                                 out=args.out, derivations=args.derivations,
                                                 ds_reference=args.ds_reference, drives=drives, gc_ramp=args.gc_ramp,
                                                 timeseries=not args.no_timeseries)
        print(physical_summary_text(summary, str(folder)))
        return 0 if summary["status"] == "completed" else 1
    run = simulate_walk(model, load_gains(args.gains, model), args.duration, out=args.out,
                        derivations=args.derivations, compile=not args.no_compile, ds_reference=args.ds_reference,
                        timeseries=not args.no_timeseries, drives=drives, gc_ramp=args.gc_ramp)
    print(summary_text(run.summary, str(run.directory)))
    return 0 if run.completed else 1


def cmd_campaign(args: argparse.Namespace) -> int:
    from hybridwalk.campaign import (CAMPAIGN_FILES, CAMPAIGN_FOLDER, CampaignOptions, check_scheduler_address,
                                     run_campaign, write_campaign)
    from hybridwalk.files import check_replaceable
    from hybridwalk.model.gains import load_gains
    from hybridwalk.model.parameter_box import load_parameter_box

    check_folder_option(args.out, "--out")
    if args.scheduler is not None:
        check_scheduler_address(args.scheduler)
    nominal = _load(args)
    check_replaceable(output_path(args.out, CAMPAIGN_FOLDER, nominal.name), CAMPAIGN_FILES)  # before the work
    model = load_parameter_box(args.parameter_box, nominal) if args.parameter_box else nominal
    options = CampaignOptions(samples=args.samples, seed=args.seed, walk_seconds=args.walk_seconds, plant=args.plant,
                              gain_spread=args.gain_spread, interval=args.interval)
    from tqdm import tqdm
    bars: list = []    # drawn from the first finished sample on (an input refused before has no bar)

    def progress(n: int, total: int) -> None:
        if not bars:
            bars.append(tqdm(total=total, desc="campaign", unit=" samples", file=sys.stderr, mininterval=1.0))
        bars[0].update(n - bars[0].n)
    try:
        result = run_campaign(model, load_gains(args.gains, nominal), options, scheduler=args.scheduler,
                              workers=args.workers, progress=progress)
    finally:
        for bar in bars:
            bar.close()
    folder = write_campaign(args.out, result)
    r = result.to_record()
    print(f"{folder}: {r['samples']} samples ({result.where}, {result.seconds:.1f} s); every mode's theorem holds "
          f"in {r['certified']}, per mode {r['per_mode_certified']}; walks passed: {r['walks_passed']}; "
          f"agreement with the interval certificate: {r['agreement']}")
    return 1 if result.agreement == "check_failed" else 0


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

    p = sub.add_parser("import-urdf", help="lump a 3D biped URDF into a sagittal model file (RSS, LSS, DS)")
    p.add_argument("urdf", help="the robot's URDF file (read safely; meshes are never opened)")
    p.add_argument("--drives", required=True, help="drive table TOML (P, J, D, V, N per joint; docs/model-format.md)")
    p.add_argument("-o", "--output", required=True, help="model file to write")
    p.add_argument("--joints", help="leg pitch joints by role, e.g. l_hip=LHipSag,r_knee=RKneeSag (default: by axis)")
    p.add_argument("--posture", help="locked joints' angles (rad), e.g. WaistLat=0.1 (default: 0)")
    p.add_argument("--drop", help="links removed with their subtrees, comma-separated")
    p.add_argument("--total-mass", type=_number(0, 1e4, "kg"), default=None, help="scale the trunk so the robot weighs this (kg; an estimate)")
    p.add_argument("--name", default=None, help="model name (default: the URDF robot name)")
    p.set_defaults(func=cmd_import_urdf)

    p = sub.add_parser("certify", help="check Theorems 1 and 2 per mode; write certificates/<model>/certificate.json")
    _model_arg(p)
    p.add_argument("--gains", default=None, help="gain file (default: the model's shipped gains)")
    p.add_argument("--out", default="certificates", help="parent folder (default: certificates)")
    p.add_argument("--tol", type=_TOL, default=1e-3, help=f"relative gap of the alpha bounds, in {_TOL.range} "
                   "(default 1e-3)")
    p.add_argument("--switched", action="store_true",
                   help="also certify DS/LSS/RSS together (common Lyapunov function, dwell times, tracking bound)")
    p.add_argument("--robust-dwell", type=_integer(0, 16), default=0, metavar="K",
                   help="with --switched: check the gravity LDIs (walk envelope, joint box) at the gait's shortest "
                        "stays with K-segment piecewise-linear Lyapunov functions, and bisect the DS dwell where "
                        "that fails (large SDPs, minutes; K in [0, 16], default 0: not run)")
    p.add_argument("--reference-rate", type=_number(0, 100, "rad/s"), default=1.0, metavar="R",
                   help="with --switched: bound on |dq_d/dt| in rad/s for the tracking bound, in (0, 100] "
                        "(default 1)")
    p.add_argument("--no-exact", action="store_true", help="with --switched: float checks only (no rational / arb)")
    p.add_argument("--derivations", default="derivations", metavar="DIR",
                   help="with --switched: generated functions for simulating the default walk (default: derivations)")
    p.add_argument("--cache", default=None, metavar="DIR",
                   help="with --switched: SDP answers cached in DIR/<model>/, re-verified like fresh ones "
                        "(a failed check is re-solved); the folder is rewritten with this run's answers")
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
    p.add_argument("--alpha-margin", type=_number(0, 10), default=0.10,
                   help="require lambda_min(T) >= (1 + margin) alpha_torus, margin in (0, 10] (default 0.10)")
    p.add_argument("--voltage-limit", type=_number(0, 1000, "V"), default=24.0,
                   help="motor voltage budget in V, in (0, 1000] (default 24)")
    p.add_argument("--switched", action="store_true",
                   help="retune the double-support gains for the switched certificate: maximise the certified decay "
                        "rate of the gravity LDI over the joint box, starting from --gains, within the same conditions")
    p.add_argument("--gains", default=None, help="with --switched: starting gain file (default: the shipped gains)")
    p.add_argument("--cache", default=None, metavar="DIR",
                   help="with --switched: SDP answers cached in DIR/<model>-tune/, re-verified like fresh ones")
    p.add_argument("--max-evaluations", type=_integer(1, 10_000), default=None, metavar="N",
                   help="with --switched: Nelder-Mead budget per mode, in [1, 10000] (default 120)")
    p.set_defaults(func=cmd_tune)

    from hybridwalk.bounds.budgets import DEFAULTS

    p = sub.add_parser("bound", help="certify alpha >= ||d tau_g/dq||_2 over a box (exit 1 if a budget runs out)")
    _model_arg(p)
    p.add_argument("--mode", default="all", help="mode name (coman: ds, lss, rss) or all (default)")
    p.add_argument("--box", default="limits", choices=["limits", "torus"],
                   help="joint-limit box or the whole torus [-pi, pi]^n (default: limits)")
    p.add_argument("--tol", type=_TOL, default=DEFAULTS["tol"],
                   help=f"target upper/lower - 1, in {_TOL.range} (default: %(default)g)")
    p.add_argument("--max-boxes", type=_integer(1, 10_000_000), default=DEFAULTS["max_boxes"],
                   help="branch-and-bound budget, in [1, 10000000] (default: %(default)d)")
    p.add_argument("--max-seconds", type=_number(0, 86_400, "s"), default=DEFAULTS["max_seconds"],
                   help="time budget per mode in seconds, in (0, 86400] (default: %(default)g)")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.set_defaults(func=cmd_bound)

    p = sub.add_parser("robust", help="conditions (a), (a'), (b) over a parameter box; robust gains with --tune")
    _model_arg(p)
    p.add_argument("--parameter-box", default=None, metavar="coman|FILE",
                   help="parameter-box file applied on top of the model (default: the model file's own intervals)")
    p.add_argument("--gains", default=None, help="gain file (default: the model's shipped gains)")
    p.add_argument("--tune", action="store_true", help="also synthesise gains valid over the whole box, and certify them")
    p.add_argument("--out", default="robust", help="parent folder; OUT/<model>/robust.json (default: robust)")
    p.add_argument("--tol", type=_TOL, default=1e-3, help=f"relative gap of the alpha bounds, in {_TOL.range}")
    p.set_defaults(func=cmd_robust)

    p = sub.add_parser("simulate", help="walk the model: ZMP-preview trajectory, force-driven FSM, switched closed "
                       "loop; time series, summary and figures")
    _model_arg(p)
    p.add_argument("--duration", type=_number(0, MAX_DURATION_S, "s"), default=10.0, metavar="S",
                   help=f"seconds to simulate, in (0, {MAX_DURATION_S:g}]: the run keeps its time series in memory, "
                        f"about {SIMULATION_BYTES_PER_SECOND / 1e6:g} MB per simulated second; the walk takes as "
                        "many steps as fit (default: 10)")
    p.add_argument("--out", default="certificates",
                   help="parent folder; files go to OUT/walk/<model>/, where `report --out OUT` finds them "
                        "(default: certificates)")
    p.add_argument("--gains", default=None, metavar="FILE", help="gain file (default: the gains shipped for the model)")
    p.add_argument("--derivations", default="derivations", metavar="DIR",
                   help="parent folder of the generated functions, DIR/<model>/ (default: derivations)")
    p.add_argument("--ds-reference", choices=DS_REFERENCES, default="average",
                   help="DS reference of the drives: the legs' average (paper eq. (11), default) or each leg's own")
    p.add_argument("--drive-limits", default=None, metavar="FILE",
                   help="the drives' voltage and current limits (a hybridwalk-drive-limits file, or 'shipped' for "
                        "the model's own, hybridwalk/data/drives/<model>.toml), applied by the controller and the "
                        "plant (default: the simulator's 100 V clamp alone, as the certificates' walk)")
    p.add_argument("--gc-ramp", type=_number(0, 1, "s"), default=0.0, metavar="S",
                   help="bumpless transfer: fade the gravity-compensation step at each switch out over S seconds, "
                        "in (0, 1] (default: off, the paper's law)")
    p.add_argument("--plant", choices=("chain", "mujoco", "rigid"), default="chain",
                   help="the simulated robot: the paper's mode chains (default), or the whole biped on MuJoCo or "
                        "on hybridwalk's rigid-contact plant (summary, figures and time series in "
                        "OUT/walk-<plant>-<ds reference>/<model>/)")
    p.add_argument("--no-compile", action="store_true", help="evaluate the plant in CasADi's VM instead of compiled C")
    p.add_argument("--no-timeseries", action="store_true",
                   help="write only the summary, switches and figures (no timeseries.npz / .csv)")
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("campaign", help="sample the parameter box: per-mode certificates and a short walk per "
                       "sample, on Dask; OUT/campaign/<model>/ (samples.csv, summary.json, certified_fraction.png)")
    _model_arg(p)
    p.add_argument("--parameter-box", default=None, metavar="coman|FILE",
                   help="intervals applied on top of the model (default: the model file's own intervals)")
    p.add_argument("--gains", default=None, metavar="FILE", help="gain file (default: the gains shipped for the model)")
    p.add_argument("--samples", type=_integer(1, 100_000), default=20, metavar="N", help="samples (default 20)")
    p.add_argument("--seed", type=_integer(0, 2**32 - 1), default=0, help="sample k is drawn from the seed [SEED, k]")
    p.add_argument("--walk-seconds", type=float, default=4.0, metavar="S",
                   help="the simulated walk per sample, 0 (none) or in [3, 60] s (default 4)")
    p.add_argument("--plant", choices=("mujoco", "chain"), default="mujoco",
                   help="the walk's plant: MuJoCo (the whole biped with contacts, default) or the mode chains")
    p.add_argument("--gain-spread", type=float, default=0.0, metavar="R",
                   help="also sample each mode's K1, K2, K3 by factors in [1 - R, 1 + R], R in [0, 1) (default 0)")
    p.add_argument("--interval", action="store_true",
                   help="also certify each mode over the whole box and check that no sample contradicts it")
    p.add_argument("--workers", type=_integer(0, 64), default=2,
                   help="worker processes of a distributed.LocalCluster (0: in this process; default 2)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="an existing Dask cluster's scheduler, e.g. tcp://127.0.0.1:8786 (instead of a LocalCluster)")
    p.add_argument("--out", default="certificates", help="parent folder (default: certificates)")
    p.set_defaults(func=cmd_campaign)
    return parser


#: The most links per mode ``--max-links`` may allow (the derivation of 200 links does not finish).
MAX_LINKS_RAISED = 100


def _integer(low: int, high: int):
    """An argparse type: an integer in [low, high] (the range is part of the option's help)."""
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            v = None
        if v is None or not low <= v <= high:
            raise argparse.ArgumentTypeError(f"must be an integer in [{low}, {high}], got {text!r}")
        return v
    return parse


def _number(low: float, high: float, unit: str = ""):
    """An argparse type: a finite number in (low, high] (NaN and infinity refused); ``.range``
    is the interval as the help and the messages show it."""
    shown = f"({low:g}, {high:g}]" + (f" {unit}" if unit else "")

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            v = math.nan
        if not low < v <= high:  # False for NaN
            raise argparse.ArgumentTypeError(f"must be a finite number in {shown}, got {text!r}")
        return v
    parse.range = shown
    return parse


_TOL = _number(0, 1)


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
