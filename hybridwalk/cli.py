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


def cmd_bound(args: argparse.Namespace) -> int:
    import json

    from tqdm import tqdm

    from .bounds import alpha_bound
    from .symbolic import derive, derive_all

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

    from .bounds import DEFAULTS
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
