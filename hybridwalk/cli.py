"""The ``hybridwalk`` command line (docs/design.md §8): the argument parser and :func:`main`; what
each subcommand does is in :mod:`hybridwalk.commands`. The only modules that print or exit.

Every input error (bad model, gain file or option) is one line on stderr naming the field, exit
status 2, no traceback, and nothing half-written. Options are checked before any work: numbers
against the documented ranges in their help (finite, NaN and infinity refused), ``--out`` must be
a folder (or not exist yet) and ``-o`` a file, and the output paths below ``--out``
(:func:`hybridwalk.files.output_path`) before anything is computed. Generated files that do not
match their manifest are exit status 1 (:class:`hybridwalk.errors.ArtifactError`).
"""

from __future__ import annotations

import argparse
import math
import sys

from hybridwalk.commands import (cmd_bound, cmd_campaign, cmd_certify, cmd_derive, cmd_export_urdf, cmd_import_urdf,
                                 cmd_report, cmd_robust, cmd_simulate, cmd_tube, cmd_tune)
from hybridwalk.errors import ArtifactError, HybridwalkError
from hybridwalk.model.chain import builtin_models
from hybridwalk.model.gains import FEEDFORWARDS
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
    p.add_argument("--workers", type=_integer(1, 16), default=2,
                   help="with --switched: processes; 2 or more: the per-mode certificate in a second process beside "
                        "the walk and the switched certificate, and the robust dwell searches to solve in that many; "
                        "1: all in this one (the certificate does not depend on it; default 2)")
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
    p.add_argument("--feedforward", choices=FEEDFORWARDS, default="none",
                   help="reference-rate feedforward (beyond the paper): none (the paper's law, default), motor "
                        "(K2 theta_d': the motor-rate term acts on theta' - theta_d') or rates (also K3 S q_d': "
                        "both rate terms act on the rate errors); zero along a still reference")
    p.add_argument("--plant", choices=("chain", "mujoco", "rigid"), default="chain",
                   help="the simulated robot: the paper's mode chains (default), or the whole biped on MuJoCo or "
                        "on hybridwalk's rigid-contact plant (summary, figures and time series in "
                        "OUT/walk-<plant>-<ds reference>/<model>/, with -ff-<feedforward> after the reference "
                        "for a --feedforward other than none)")
    p.add_argument("--step-length", type=_number(0, 2, "m"), default=None, metavar="M",
                   help="distance between footprints (default: the paper's 0.12 m scaled by the model's leg, "
                        "hybridwalk.walk.trajectory.scaled_options)")
    p.add_argument("--swing-height", type=_number(0, 1, "m"), default=None, metavar="M",
                   help="peak sole clearance of the swing foot (default: the paper's 0.04 m scaled so)")
    p.add_argument("--knee-bend", type=_number(0, 2, "rad"), default=None, metavar="RAD",
                   help="knee flexion of the standing posture that sets the CoM height (default: 0.7)")
    p.add_argument("--no-compile", action="store_true", help="evaluate the plant in CasADi's VM instead of compiled C")
    p.add_argument("--no-timeseries", action="store_true",
                   help="write only the summary, switches and figures (no timeseries.npz / .csv)")
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("tube", help="the rigorous funnel along a stretch of the walk's single support "
                       "(issue 14): OUT/<model>/tube.json (with --compare-gains, one per gain set: "
                       "OUT/<model>/tube-gains.json); exit 1 when it is not certified")
    _model_arg(p)
    p.add_argument("--gains", default=None, metavar="FILE", help="gain file (default: the gains shipped for the model)")
    p.add_argument("--derivations", default="derivations", metavar="DIR",
                   help="parent folder of the generated functions, DIR/<model>/ (default: derivations)")
    p.add_argument("--out", default="certificates", help="parent folder; OUT/<model>/tube.json (default: certificates)")
    p.add_argument("--mode", default="rss", help="the mode of the stretch: a single support, or ds (default: rss)")
    p.add_argument("--at", type=_number(0, 2, "s", with_low=True), default=0.1, metavar="S",
                   help="start of the stretch after the middle phase of MODE starts (default: 0.1)")
    p.add_argument("--duration", type=_number(0, 1.2, "s"), default=0.02, metavar="S",
                   help="length of the stretch, to at most 50 ms past the chain walk's switch out of the phase "
                        "(default: 0.02; about 1 s of bounds per ms of stretch on one core)")
    p.add_argument("--radius", type=_number(0, 0.1), default=2e-3, metavar="R",
                   help="the box's largest half-width in scaled coordinates, in (0, 0.1] (default: 2e-3)")
    p.add_argument("--box", choices=("fitted", "uniform"), default="fitted",
                   help="the box's shape: fitted to the metric's ellipsoids (each coordinate's half-width in "
                        "proportion to theirs) or uniform (every coordinate RADIUS) (default: fitted)")
    p.add_argument("--decay", type=_number(0, 100, "1/s", with_low=True), default=2.0, metavar="L",
                   help="decay of the Lyapunov-DE metric (default: 2)")
    p.add_argument("--per-ms", type=_integer(1, 100), default=10, help="windows per millisecond (default: 10)")
    p.add_argument("--defect-pieces", type=_integer(1, 1000), default=4,
                   help="sub-intervals of each window for the defect bound (default: 4)")
    p.add_argument("--law", choices=("sampled", "continuous"), default="sampled",
                   help="the controller: sampled at the walk's 1 ms control instants with the voltage held "
                        "between (as the walk's), or continuous in time (default: sampled)")
    p.add_argument("--jump-weight", choices=("drift", "sample"), default="drift",
                   help="with the sampled law: what the metric weighs at each sample besides the error, the "
                        "drift since the sample or the held sample itself (default: drift)")
    p.add_argument("--feedforward", choices=FEEDFORWARDS, default="none",
                   help="with the sampled law: the reference-rate feedforward added to the PDD law (beyond the "
                        "paper): none (the paper's law), motor (K2 theta_d') or rates (K2 theta_d' + K3 q_d'); the "
                        "chain walk that gives the start runs the same law (default: none)")
    p.add_argument("--workers", type=_integer(1, 16), default=1,
                   help="processes for the windows' bounds, or with --compare-gains for the gain sets' funnels "
                        "(the result does not depend on it; default 1)")
    p.add_argument("--compare-gains", action="store_true",
                   help="instead, the same stretch's funnel for each gain set (shipped, the paper's Table II K1, "
                        "and OUT/<model>/gains-switched.toml, gains-robust.toml, gains-tube.toml when there): "
                        "OUT/<model>/tube-gains.json; exit 1 when one is not certified (not with --gains)")
    p.add_argument("--synthesise", action="store_true",
                   help="choose MODE's uniform gains (from --gains, within the per-mode theorems' conditions and the "
                        "drive limit) that minimise the funnel's certified tracking bound (--objective; "
                        "hybridwalk.tube_tuning): writes OUT/<model>/gains-tube.toml and gains-tube.json (with "
                        "--feedforward F: gains-tube-F.toml and .json), not tube.json")
    p.add_argument("--through-switch", action="store_true",
                   help="continue the single-support stretch through its proved switch to DS (hybridwalk.tube_switch): "
                        "the DS funnels from the switching instants and the reset image of the funnel inside them; "
                        "writes OUT/<model>/tube-switch.json, not tube.json; exit 1 when not certified")
    p.add_argument("--ds-radius", type=_number(0, 0.1), default=None, metavar="R",
                   help="with --through-switch: the DS funnels' box, largest half-width (default: 7e-4)")
    p.add_argument("--ds-duration", type=_number(0, 0.5, "s"), default=None, metavar="S",
                   help="with --through-switch: the DS funnels' end, S after the switching window opens (default: 0.2; "
                        "the exit from DS is proved only when they reach past it)")
    p.add_argument("--ds-per-ms", type=_integer(1, 100), default=None, metavar="N",
                   help="with --through-switch: the DS funnels' windows per millisecond (default: 4)")
    p.add_argument("--ds-starts", choices=("each", "window"), default=None,
                   help="with --through-switch: one DS funnel from each switching instant or one from the window's "
                        "first (default: each)")
    p.add_argument("--objective", choices=("tracking", "start"), default=None,
                   help="with --synthesise: minimise the largest certified tracking bound |q - q_d| (tracking) or "
                        "maximise the smallest certified start half-width (start) (default: tracking)")
    p.add_argument("--search-duration", type=_number(0, 1.2, "s"), default=None, metavar="S",
                   help="with --synthesise: the stretch each search evaluation certifies, from the same start, at "
                        "most --duration (default 0.005); the winner is then certified over --duration")
    p.add_argument("--max-evaluations", type=_integer(1, 200), default=None, metavar="N",
                   help="with --synthesise: Nelder-Mead budget, in [1, 200] (default 40)")
    p.set_defaults(func=cmd_tube)

    p = sub.add_parser("campaign", help="sample the parameter box: per-mode certificates and a short walk per "
                       "sample, on Dask; OUT/campaign/<model>/ (samples.csv, summary.json, certified_fraction.png)")
    _model_arg(p)
    p.add_argument("--parameter-box", default=None, metavar="coman|FILE",
                   help="intervals applied on top of the model (default: the model file's own intervals)")
    p.add_argument("--gains", default=None, metavar="FILE", help="gain file (default: the gains shipped for the model)")
    p.add_argument("--samples", type=_integer(1, 100_000), default=20, metavar="N", help="samples (default 20)")
    p.add_argument("--seed", type=_integer(0, 2**32 - 1), default=0, help="sample k is drawn from the seed [SEED, k]")
    p.add_argument("--walk-seconds", type=_number(0, 60, "s", with_low=True), default=4.0, metavar="S",
                   help="the simulated walk per sample, 0 (none) or in [3, 60] s (default 4)")
    p.add_argument("--plant", choices=("mujoco", "chain"), default="mujoco",
                   help="the walk's plant: MuJoCo (the whole biped with contacts, default) or the mode chains")
    p.add_argument("--gain-spread", type=_number(0, 0.9, with_low=True), default=0.0, metavar="R",
                   help="also sample each mode's K1, K2, K3 by factors in [1 - R, 1 + R], R in [0, 0.9] (default 0)")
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


def _number(low: float, high: float, unit: str = "", *, with_low: bool = False):
    """An argparse type: a finite number in (low, high], or [low, high] ``with_low`` (NaN and
    infinity refused); ``.range`` is the interval as the help and the messages show it."""
    shown = f"{'[' if with_low else '('}{low:g}, {high:g}]" + (f" {unit}" if unit else "")

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            v = math.nan
        if not (low <= v <= high if with_low else low < v <= high):  # False for NaN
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
