"""The ``hybridwalk`` command line (DESIGN §8). The only module that prints or exits.

Every input error (bad model, gain file or option) is one line on stderr naming the field, exit
status 2, no traceback, and nothing half-written.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from .errors import ArtifactError, HybridwalkError
from .model import builtin_models, load_model

__all__ = ["main", "build_parser"]


class _Parser(argparse.ArgumentParser):
    """argparse, with usage errors as one line and exit status 2."""

    def error(self, message: str):  # pragma: no cover - exercised through main()
        self.exit(2, f"hybridwalk: error: {message}\n")


def _model_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--model", default="coman", metavar="coman|FILE",
                   help=f"built-in model ({', '.join(builtin_models())}) or a model TOML file (default: coman)")


def cmd_derive(args: argparse.Namespace) -> int:
    from .codegen import check_artifacts, generate, write_artifacts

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
    from .files import write_file
    from .urdf import mode_urdf

    model = load_model(args.model)
    text = mode_urdf(model, args.mode)
    write_file(Path(args.output), text)
    print(f"{args.output}: URDF of {model.name} mode {args.mode} ({model.mode(args.mode).n_joints} joints)")
    return 0


def cmd_simulate(args: argparse.Namespace) -> int:
    import math

    from .artifacts import open_artifacts
    from .errors import OptionError
    from .files import write_directory
    from .gains import load_gains
    from .outputs import simulation_files
    from .plant import PlantOptions
    from .sim import SimOptions, simulate, summarize
    from .trajectory import WalkOptions, plan_walk

    if not (math.isfinite(args.duration) and args.duration > 0):
        raise OptionError(f"--duration must be a finite number of seconds > 0, got {args.duration!r}")
    model = load_model(args.model)
    gains = load_gains(args.gains, model)
    artifacts = open_artifacts(model, Path(args.derivations) / model.name)
    walk = plan_walk(artifacts, WalkOptions.for_duration(args.duration))
    options = SimOptions(plant=PlantOptions(compile=not args.no_compile), ds_reference=args.ds_reference)
    result = simulate(artifacts, gains, walk, options)
    out = Path(args.out) / model.name
    write_directory(out, simulation_files(result, walk, model))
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

    p = sub.add_parser("simulate", help="walk the model: ZMP-preview trajectory, force-driven FSM, switched closed "
                       "loop; time series, summary and figures")
    _model_arg(p)
    p.add_argument("--duration", type=float, default=10.0, metavar="S",
                   help="seconds to simulate; the walk takes as many steps as fit (default: 10)")
    p.add_argument("--out", default="simulation", help="parent folder; files go to OUT/<model>/ (default: simulation)")
    p.add_argument("--gains", default=None, metavar="FILE", help="gain file (default: the gains shipped for the model)")
    p.add_argument("--derivations", default="derivations", metavar="DIR",
                   help="parent folder of the generated functions, DIR/<model>/ (default: derivations)")
    p.add_argument("--ds-reference", choices=("average", "per_leg"), default="average",
                   help="DS reference of the drives: the legs' average (paper eq. (11), default) or each leg's own")
    p.add_argument("--no-compile", action="store_true", help="evaluate the plant in CasADi's VM instead of compiled C")
    p.set_defaults(func=cmd_simulate)
    return parser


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
