"""What each ``hybridwalk`` subcommand does (stage 10, beside :mod:`hybridwalk.cli`).

One function per subcommand, ``cmd_<name>(args) -> exit status``, called by :func:`hybridwalk.cli.main`
with the parsed options; each checks its output paths before any computation and delegates the
work to :mod:`hybridwalk.pipeline`, :mod:`hybridwalk.walks`, :mod:`hybridwalk.campaign` and the
stages. Errors are raised (:class:`hybridwalk.errors.HybridwalkError`), never printed here:
:func:`hybridwalk.cli.main` turns them into one line and the exit status.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from hybridwalk.errors import OptionError
from hybridwalk.files import check_file_option, check_folder_option, output_path, write_file
from hybridwalk.model.chain import load_model
from hybridwalk.verdicts import HOLDS

__all__ = ["cmd_derive", "cmd_export_urdf", "cmd_import_urdf", "import_options", "cmd_certify", "cmd_report", "cmd_tune", "cmd_bound",
           "cmd_robust", "cmd_simulate", "cmd_campaign", "cmd_tube", "TIMINGS_FILE"]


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


def import_options(args: argparse.Namespace):
    """The :class:`hybridwalk.model.urdf_import.ImportOptions` of parsed ``import-urdf`` options."""
    from hybridwalk.model.urdf_import import ImportOptions, parse_assignments

    return ImportOptions(joints=parse_assignments(args.joints, "--joints"),
                         posture=parse_assignments(args.posture, "--posture", float),
                         drop=tuple(d.strip() for d in (args.drop or "").split(",") if d.strip()),
                         total_mass=args.total_mass, name=args.name)


def cmd_import_urdf(args: argparse.Namespace) -> int:
    from hybridwalk.model.drive_table import load_drive_table
    from hybridwalk.model.urdf_import import import_urdf
    from hybridwalk.model.urdf_tree import read_urdf

    check_file_option(args.output, "-o/--output")
    options = import_options(args)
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
                                   exact=not args.no_exact, workers=args.workers)
    if args.cache is not None and not args.switched:
        raise OptionError("--cache needs --switched (it holds the switched searches' SDP answers)")
    cache = _cache_folder(args.cache, model.name)
    run = CertifyRun(switched=switched, derivations=Path(args.derivations) / model.name, walk=not args.no_walk,
                     compare_gains=other, compare_label=f"{args.compare_gains} ({other.source})" if other else "",
                     cache=cache, previous=certificate_path(args.out, model), workers=args.workers)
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
    from hybridwalk.walks import simulate_walk
    from hybridwalk.walk.sim import summary_text

    from hybridwalk.model.drives import load_drive_limits, shipped_drive_limits

    check_folder_option(args.out, "--out")
    model = _load(args)
    walk = {k: v for k in ("step_length", "swing_height", "knee_bend") if (v := getattr(args, k)) is not None}
    drives = None if args.drive_limits is None else (
        shipped_drive_limits(model) if args.drive_limits == "shipped" else load_drive_limits(args.drive_limits, model))
    if args.plant != "chain":  # a physical plant: files in OUT/walk-<plant>-<ds reference>[-ff-<kind>]/<model>
        from hybridwalk.walks import simulate_physical_walk
        from hybridwalk.walk.closed_loop import physical_summary_text
        folder, summary = simulate_physical_walk(model, load_gains(args.gains, model), args.duration, plant=args.plant,
                                                 out=args.out, derivations=args.derivations,
                                                 ds_reference=args.ds_reference, drives=drives, gc_ramp=args.gc_ramp,
                                                 timeseries=not args.no_timeseries, walk_fields=walk,
                                                 feedforward=args.feedforward)
        print(physical_summary_text(summary, str(folder)))
        return 0 if summary["status"] == "completed" else 1
    run = simulate_walk(model, load_gains(args.gains, model), args.duration, out=args.out,
                        derivations=args.derivations, compile=not args.no_compile, ds_reference=args.ds_reference,
                        timeseries=not args.no_timeseries, drives=drives, gc_ramp=args.gc_ramp, walk_fields=walk,
                        feedforward=args.feedforward)
    print(summary_text(run.summary, str(run.directory)))
    return 0 if run.completed else 1


def cmd_tube(args: argparse.Namespace) -> int:
    """``hybridwalk tube``: the rigorous funnel along a stretch of the walk (:mod:`hybridwalk.tubes`);
    exit 0 when certified, 1 when not (the record says why)."""
    from hybridwalk.model.gains import load_gains
    from hybridwalk.tubes import FunnelOptions, TUBE_FILE, funnel_along_walk, write_funnel
    from hybridwalk.walk.artifacts import open_artifacts

    check_folder_option(args.out, "--out")
    if args.compare_gains and args.gains is not None:
        raise OptionError("tube: --compare-gains compares the listed gain sets (shipped, the paper's Table II K1, "
                          "the gain files in OUT/<model>); --gains does not go with it")
    if args.compare_gains and args.synthesise:
        raise OptionError("tube: --compare-gains and --synthesise are two different runs; give one")
    model = _load(args)
    if not args.synthesise and (args.search_duration, args.max_evaluations, args.objective) != (None, None, None):
        raise OptionError("--search-duration, --max-evaluations and --objective belong to `tube --synthesise`")
    if not (args.synthesise or args.compare_gains):           # (theirs are checked by their own runs)
        output_path(args.out, model.name, TUBE_FILE)
    options = FunnelOptions(mode=args.mode, at=args.at, duration=args.duration, radius=args.radius,
                            decay=args.decay, per_ms=args.per_ms, defect_pieces=args.defect_pieces,
                            law=args.law, box=args.box, jump_weight=args.jump_weight, feedforward=args.feedforward)
    if args.compare_gains and args.feedforward != "none":
        raise OptionError("tube: --compare-gains compares the paper's law and, for the shipped and synthesised gains, "
                          "the rate feedforward; --feedforward does not go with it")
    ds = (args.ds_radius, args.ds_duration, args.ds_starts, args.ds_per_ms)
    if not args.through_switch and ds != (None, None, None, None):
        raise OptionError("--ds-radius, --ds-duration, --ds-starts and --ds-per-ms belong to `tube --through-switch`")
    if args.through_switch and (args.synthesise or args.compare_gains):
        raise OptionError("tube: --through-switch is a run of its own; not with --synthesise or --compare-gains")
    if args.synthesise:
        return _tube_synthesis(args, model, options)
    artifacts = open_artifacts(model, Path(args.derivations) / model.name)
    start = time.perf_counter()
    if args.through_switch:
        return _tube_through_switch(args, model, artifacts, options, start)
    if args.compare_gains:
        return _compare_gains(args, model, artifacts, options, start)
    run = funnel_along_walk(model, load_gains(args.gains, model), artifacts, options, workers=args.workers)
    path = write_funnel(model, run, args.out)
    r = run.record
    print(f"{path}: {r['verdict']} over {r['t0']:.3f}-{r['t1']:.3f} s ({r['windows']} windows, "
          f"{time.perf_counter() - start:.1f} s)\n  {r['claim']}")
    return 0 if r["verdict"] == "certified" else 1


def _tube_through_switch(args: argparse.Namespace, model, artifacts, options, start: float) -> int:
    """``hybridwalk tube --through-switch``: :func:`hybridwalk.tube_switch.funnel_through_switch`,
    OUT/<model>/tube-switch.json."""
    from hybridwalk.model.gains import load_gains
    from hybridwalk.tube_switch import SWITCH_FILE, SwitchOptions, funnel_through_switch, switch_bytes

    defaults = SwitchOptions()
    so = SwitchOptions(stretch=options, ds_radius=args.ds_radius or defaults.ds_radius,
                       ds_duration=args.ds_duration or defaults.ds_duration, ds_starts=args.ds_starts or defaults.ds_starts,
                       ds_per_ms=args.ds_per_ms or defaults.ds_per_ms)
    path = output_path(args.out, model.name, SWITCH_FILE)
    r = funnel_through_switch(model, load_gains(args.gains, model), artifacts, so, workers=args.workers).record
    write_file(path, switch_bytes(r))
    print(f"{path}: {r['verdict']} ({r['message']}; {time.perf_counter() - start:.1f} s)\n  {r['claim']}")
    return 0 if r["verdict"] == "certified" else 1


def _tube_synthesis(args: argparse.Namespace, model, options) -> int:
    """``hybridwalk tube --synthesise`` (:mod:`hybridwalk.tube_tuning`): exit 0 when the gains
    written are certified over the full stretch, 1 when not (the record says why)."""
    from hybridwalk.model.gains import load_gains
    from hybridwalk.tube_tuning import TubeTuningOptions, synthesise_tube_gains, tuning_files
    from hybridwalk.walk.artifacts import open_artifacts

    paths = [output_path(args.out, model.name, name) for name in tuning_files(options.feedforward)]
    given = {"search_duration": args.search_duration, "max_evaluations": args.max_evaluations,
             "objective": args.objective}
    tuning = TubeTuningOptions(options, **{k: v for k, v in given.items() if v is not None})
    start = load_gains(args.gains, model)
    artifacts = open_artifacts(model, Path(args.derivations) / model.name)
    t0 = time.perf_counter()
    result = synthesise_tube_gains(model, start, artifacts, tuning, workers=args.workers, say=_TimedLog(t0))
    write_file(paths[0], result.gain_file())
    write_file(paths[1], result.record_text())
    r = result.record
    kept = r[r["chosen"]]
    print(f"{paths[0]}: the {r['chosen']}'s gains for {r['tuned_mode']} (K1 {kept['K1']:.6g}, K2 {kept['K2']:.6g}, "
          f"K3 {kept['K3']:.6g}) in {time.perf_counter() - t0:.1f} s ({len(r['search']['evaluations'])} funnels "
          f"searched over {r['search_duration']:g} s)\n  {r['objective'].split(',')[0]}, over "
          f"{options.duration:g} s: start {r['start']['objective']:.4g} rad, winner {r['winner']['objective']:.4g} rad"
          + "".join(f"\n  {k}: {r[k]['verdict']}, tracking bound up to {max(r[k]['tracking_bound_max']):.4g} rad, "
                    f"|u| up to {max(r[k]['voltage_max']):.4g} V" for k in ("start", "winner")
                    if "tracking_bound_max" in r[k]))
    return 0 if kept["verdict"] == "certified" else 1


def _compare_gains(args: argparse.Namespace, model, artifacts, options, start: float) -> int:
    """``hybridwalk tube --compare-gains`` (:mod:`hybridwalk.tube_gains`): exit 0 when every gain
    set's funnel is certified, 1 when one is not (the record says why)."""
    from hybridwalk.tube.gain_sets import gain_sets
    from hybridwalk.tube_gains import TUBE_GAINS_FILE, compare_gains, write_compared

    folder = output_path(args.out, model.name)
    output_path(args.out, model.name, TUBE_GAINS_FILE)
    record = compare_gains(model, artifacts, gain_sets(model, folder), options, workers=args.workers)
    path = write_compared(model, record, args.out)
    print(f"{path}: {len(record['compared'])} gain sets ({time.perf_counter() - start:.1f} s)")
    for entry in record["compared"]:
        print(f"  {entry['label']}: {entry['funnel']['verdict']}: {entry['funnel']['claim'][:160]}")
    return 0 if all(e["funnel"]["verdict"] == "certified" for e in record["compared"]) else 1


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
