"""The pipeline: the stages joined into the main job (what ``make report`` and the CLI run).

    model -> derive -> per-mode certificate (certify) -> walk (simulate) -> switched certificate
          -> certificate.json -> report

Each function here calls the stages' own functions and passes plain values between them; no
stage imports this module. The CLI (:mod:`hybridwalk.cli`) delegates to it, one function per
command: :func:`derive_model`, :func:`certify` and :func:`write_certificate`, :func:`write_report`,
:func:`bound_alphas`; the walks are :mod:`hybridwalk.walks` (:func:`hybridwalk.walks.simulate_walk`).

Where the files meet (``OUT`` a parent folder, ``certificates`` by default):

    OUT/<model>/certificate.json     certify writes, report reads (report.md, report.html, PNGs beside it)
    OUT/walk/<model>/summary.json    simulate writes (with its figures), report reads and links
    OUT/<model>/manifest.json        derive writes (OUT = derivations), with the generated files

Every one of these paths is built by :func:`hybridwalk.files.output_path` (plain names, no link,
under OUT) and checked before any computation; a folder is replaced only when it holds the
writer's own files (:func:`hybridwalk.files.write_directory`).
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Iterator
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

from hybridwalk.per_mode.modes import CertifyOptions, certify_modes, walk_boxes
from hybridwalk.per_mode.regulation import derive_closed_loops
from hybridwalk.per_mode.worker import PerModeProcess
from hybridwalk.errors import ArtifactError, OptionError, OutputError
from hybridwalk.files import check_replaceable, output_path
from hybridwalk.model.chain import Model
from hybridwalk.model.gains import Gains
from hybridwalk.model.modes import switching_graph
from hybridwalk.report.certdata import CERTIFICATE_FORMAT_VERSION
from hybridwalk.version import __version__
from hybridwalk.walks import walk_directory

if TYPE_CHECKING:  # the stages' result types, imported where they are used (the CLI stays quick to start)
    from hybridwalk.bounds.alpha import AlphaBound

__all__ = ["certificate_header", "build_certificate", "certify", "certificate_bytes", "read_certificate",
           "write_certificate", "certificate_directory", "certificate_path", "CertifyRun",
           "DeriveResult", "derive_model", "ReportResult", "write_report", "bound_alphas", "alpha_table",
           "sdp_cache", "previous_hints", "ROBUST_FILE", "ROBUST_GAINS_FILE", "write_robust"]

def certificate_directory(out: str | Path, model: Model) -> Path:
    """The folder of a model's certificate and report (or of its generated files, for ``derive``)
    below ``out``: ``out/<model>`` (checked by :func:`hybridwalk.files.output_path`)."""
    return output_path(out, model.name)


def certificate_path(out: str | Path, model: Model) -> Path:
    """``out/<model>/certificate.json``, refused (:class:`OutputError`) when it cannot be written:
    called before the certificate is computed, and again when it is written."""
    path = output_path(out, model.name, "certificate.json")
    if path.is_dir() and not path.is_symlink():
        raise OutputError(f"{path}: is a folder, not a file")
    return path


@dataclass(frozen=True)
class DeriveResult:
    """What :func:`derive_model` did.

    directory : the model's folder of generated files, ``OUT/<model>``
    files     : the names of the generated files
    modes     : the model's modes
    digest    : the model digest the files were generated for
    seconds   : how long the generation took
    checked   : True when the files on disk were only compared (``check``), False when written
    """

    directory: Path
    files: tuple[str, ...]
    modes: tuple[str, ...]
    digest: str
    seconds: float
    checked: bool

    def summary(self) -> str:
        """One line: what was written or found up to date."""
        if self.checked:
            return (f"{self.directory}: {len(self.files)} files up to date (model digest {self.digest[:12]}, "
                    f"{self.seconds:.2f} s)")
        return f"{self.directory}: wrote {len(self.files)} files for modes {', '.join(self.modes)} in {self.seconds:.2f} s"


def derive_model(model: Model, out: str | Path = "derivations", *, check: bool = False) -> DeriveResult:
    """Generate the model's CasADi functions, C sources, manifest and derivation
    (:func:`hybridwalk.derivation.codegen.generate`) and write them to ``out/<model>`` at once;
    with ``check``, write nothing and raise :class:`ArtifactError` naming the files that differ."""
    from hybridwalk.derivation.codegen import check_artifacts, generate, write_artifacts
    from hybridwalk.derivation.layout import is_generated_name

    directory = certificate_directory(out, model)
    if not check:  # before the derivation: a folder that write_artifacts would refuse to replace
        check_replaceable(directory, lambda name: is_generated_name(model.name, name))
    t0 = time.perf_counter()
    artifacts = generate(model)
    seconds = time.perf_counter() - t0
    if check:
        problems = check_artifacts(artifacts, directory)
        if problems:
            raise ArtifactError(
                f"{directory}: {len(problems)} file(s) differ from what the code generates now: "
                f"{', '.join(problems[:5])}{' ...' if len(problems) > 5 else ''}; run `hybridwalk derive`"
            )
    else:
        write_artifacts(artifacts, directory)
    return DeriveResult(directory, tuple(sorted(artifacts.files)), tuple(model.mode_names), model.digest, seconds,
                        check)


def certificate_header(model: Model, gains: Gains, options: CertifyOptions) -> dict[str, Any]:
    """Format, the model (name, digest, description and its numbers: ``model.data`` is
    :meth:`hybridwalk.model.chain.Model.to_dict`, the canonical form whose sorted JSON's sha256 is
    the digest, from which ``report`` rebuilds the model), gain source, library versions, options
    and assumptions."""
    import casadi
    import cvxpy
    import scipy
    import sympy

    return {
        "format": "hybridwalk-certificate", "format_version": CERTIFICATE_FORMAT_VERSION,
        "model": {"name": model.name, "digest": model.digest, "description": model.description,
                  "data": model.to_dict()},
        "gains_source": gains.source,
        "versions": {"hybridwalk": __version__, "numpy": np.__version__, "scipy": scipy.__version__,
                     "sympy": sympy.__version__, "casadi": casadi.__version__, "cvxpy": cvxpy.__version__},
        "options": options.to_record(),
        "assumptions": [
            "Gains are diagonal; desired gravity compensation q* = q_d (Theorems 1 and 2).",
            "DS model: both legs move together (left and right joint angles equal), as in the paper.",
            "lambda_min values are certified lower bounds (exact rational LDL^T); alpha upper bounds are "
            "rigorous (outward-rounded interval branch and bound).",
        ],
    }


def build_certificate(model: Model, gains: Gains, options: CertifyOptions = CertifyOptions(),
                      progress=None, *, switched=None, switched_progress=None, gait=None,
                      compare=None, hints: dict[str, float] | None = None, visited=None,
                      per_mode: PerModeProcess | None = None, closed_loops=None) -> dict[str, Any]:
    """The whole certificate.json content (deterministic for a given model, gains and options).

    ``switched``: a :class:`hybridwalk.switched.error_dynamics.SwitchedOptions` to add the
    ``switched`` section (DS, LSS, RSS certified together, :mod:`hybridwalk.switched.certificate`);
    models without transitions between modes have none. ``gait``: the
    :class:`hybridwalk.walk.gait.GaitTiming` to read it against (default: the planned gait only);
    ``compare``: (gains, their GaitTiming, source) judged the same way (``switched.retune``);
    ``hints``: where the switched searches start (:func:`previous_hints`; the content does not
    depend on them when the searches' outcomes are monotone, :mod:`hybridwalk.switched.bisection`).
    ``visited``: (source, mode -> range) of the walk whose configurations give each mode its
    per-mode ``walk`` box (:func:`hybridwalk.per_mode.modes.walk_boxes`); None: the simulated ``gait``'s, if any.
    ``per_mode``: a :class:`hybridwalk.per_mode.worker.PerModeProcess` (same model, gains, options)
    computing the per-mode sections in a second process while this one computes the switched
    section (the same content; sent the walk boxes here unless it has them); None: both here.
    ``closed_loops``: :func:`hybridwalk.per_mode.regulation.derive_closed_loops` of the model, if known."""
    boxes, source = walk_boxes(options.walk_margin, gait, visited)
    if per_mode is not None and not per_mode.sent:
        per_mode.send_walk_boxes(boxes, source)
    derivations, loops = closed_loops if closed_loops is not None else derive_closed_loops(model)
    cert = certificate_header(model, gains, options)
    if per_mode is None:
        cert |= certify_modes(model, derivations, loops, gains, options, progress, walk_boxes=boxes,
                              walk_source=source).to_record()
    section = None
    if switched is not None and switching_graph(model):
        from hybridwalk.switched.certificate import certify_switched

        section = certify_switched(model, derivations, loops, gains, switched, switched_progress,
                                   gait=gait, compare=compare, hints=hints).to_record()
    if per_mode is not None:
        cert |= per_mode.record()
    if section is not None:
        cert["switched"] = section
    return cert


def certificate_bytes(cert: dict[str, Any]) -> bytes:
    """certificate.json as written: indented JSON, no NaN or infinity, a final newline."""
    return (json.dumps(cert, indent=1, sort_keys=False, allow_nan=False) + "\n").encode()


def write_certificate(out: str | Path, model: Model, cert: dict[str, Any]) -> Path:
    """Write ``out/<model>/certificate.json`` (atomically) and return its path."""
    from hybridwalk.files import write_file

    return write_file(certificate_path(out, model), certificate_bytes(cert))


def read_certificate(folder: Path, model: Model, *, recheck: bool = True) -> dict[str, Any]:
    """``folder/certificate.json`` read safely and validated against the shipped JSON Schema
    (:func:`hybridwalk.report.recheck.load_certificate`: a malformed file is
    :class:`hybridwalk.report.recheck.CertificateError`), refused when missing or made for another
    model version (:class:`ArtifactError`), and with ``recheck`` every verdict its numbers decide
    recomputed (:func:`hybridwalk.report.recheck.recheck`: one that does not follow is
    :class:`hybridwalk.report.recheck.VerdictMismatch`, an :class:`ArtifactError`)."""
    from hybridwalk.report.recheck import load_certificate, recheck as recheck_certificate

    path = Path(folder) / "certificate.json"
    if not path.is_file():
        raise ArtifactError(f"{path}: missing; run `hybridwalk certify` first")
    cert = load_certificate(path)
    if cert["model"]["digest"] != model.digest:
        raise ArtifactError(f"{path}: made for another version of model {model.name!r}; run `hybridwalk certify`")
    if recheck:
        recheck_certificate(cert, path)
    return cert


@dataclass(frozen=True)
class CertifyRun:
    """What ``hybridwalk certify`` asks for, beside the model and the gains.

    switched      : a :class:`hybridwalk.switched.error_dynamics.SwitchedOptions`, or None for the
                    per-mode certificate only
    derivations   : folder of the generated functions (``derivations/<model>``) the walk runs on
    walk          : simulate the default walk and read the switched certificate against it
    compare_gains : other gains judged like the certified ones (with their own simulated walk)
    compare_label : how the compared gains are named in certificate.json
    cache         : folder of cached SDP answers (:mod:`hybridwalk.switched.cache`): read before,
                    rewritten after the run with the answers it used; None: no cache
    previous      : a previous certificate.json (e.g. the one this run replaces): when it is one
                    of the same model (digest), its switched searches' answers are the hints
                    where this run's searches start (:func:`previous_hints`); None: no hints
    workers       : with ``switched`` (and a model with switches), 2 or more: the per-mode
                    certificate in a second process beside the walk and the switched certificate
                    (:class:`hybridwalk.per_mode.worker.PerModeProcess`); 1: all in this process.
                    certificate.json does not depend on it
    """

    switched: Any = None
    derivations: Path | None = None
    walk: bool = True
    compare_gains: Gains | None = None
    compare_label: str = ""
    cache: Path | None = None
    previous: Path | None = None
    workers: int = 2


def previous_hints(path: Path | None, model: Model) -> dict[str, float]:
    """The hints of a previous certificate.json (:func:`hybridwalk.switched.certificate.hints_from_record`):
    none when the file is missing, larger than a certificate may be, not JSON or made for another
    model digest. Neither validated nor re-checked (that takes seconds): a hint is never trusted,
    it only orders the trials of a search whose every claimed value is verified."""
    from hybridwalk.report.recheck import MAX_CERTIFICATE_BYTES
    from hybridwalk.switched.certificate import hints_from_record

    try:
        with open(path, "rb") as stream:
            cert = json.loads(stream.read(MAX_CERTIFICATE_BYTES + 1))
    except (TypeError, OSError, ValueError, RecursionError):
        return {}
    if not isinstance(cert, dict) or not isinstance(cert.get("model"), dict) \
            or cert["model"].get("digest") != model.digest or not isinstance(cert.get("switched"), dict):
        return {}
    return hints_from_record(cert["switched"])


def certify(model: Model, gains: Gains, options: CertifyOptions = CertifyOptions(), run: CertifyRun = CertifyRun(),
            *, progress=None, say: Callable[[str], None] | None = None) -> dict[str, Any]:
    """The certificate of ``model`` with ``gains``: per mode and, with ``run.switched``, switched,
    read against the default walk simulated on the generated functions in ``run.derivations``."""
    walking = run.switched is not None and bool(switching_graph(model)) and run.walk
    if walking:
        from hybridwalk.walk.artifacts import open_artifacts
        from hybridwalk.walk.gait import default_walk, walk_gait
        from hybridwalk.walks import physical_visited

        artifacts = open_artifacts(model, run.derivations)   # a refused file before any work
    beside = run.workers > 1 and run.switched is not None and bool(switching_graph(model))
    loops = derive_closed_loops(model)          # once, for both certificates (and both processes)
    with PerModeProcess(model, gains, options, loops) if beside else nullcontext() as per_mode:
        if say is not None and per_mode is not None:
            say("per-mode certificate: in a second process, beside the walk and the switched certificate")
        gait = compare = visited = None
        if walking:
            walk = default_walk(artifacts)
            visited = physical_visited(model, gains, artifacts, walk, say)
            if per_mode is not None and visited is not None:   # its walk boxes: the per-mode part can start
                per_mode.send_walk_boxes(*walk_boxes(options.walk_margin, visited=visited))
            gait = walk_gait(artifacts, gains, walk=walk)
            if run.compare_gains is not None:
                compare = (run.compare_gains, walk_gait(artifacts, run.compare_gains, walk=walk), run.compare_label)
        hints = previous_hints(run.previous, model) if run.switched is not None else {}
        with sdp_cache(run.cache if run.switched is not None else None, say):
            return build_certificate(model, gains, options, progress=progress, switched=run.switched,
                                     switched_progress=say, gait=gait, compare=compare, hints=hints,
                                     visited=visited if gait is not None else None, per_mode=per_mode,
                                     closed_loops=loops)


@contextmanager
def sdp_cache(folder: Path | None, say: Callable[[str], None] | None = None) -> Iterator[None]:
    """Run a block with the SDP answers cached in ``folder`` (:mod:`hybridwalk.switched.cache`:
    read before, every answer re-verified by its caller; the folder rewritten afterwards, at once,
    with exactly the answers the block used); ``folder`` None: no cache. Nothing is written when
    the block fails."""
    if folder is None:
        yield
        return
    from hybridwalk.files import write_directory
    from hybridwalk.switched.cache import ENTRY_NAME, SolveCache, using

    cache = SolveCache(folder)
    with using(cache):
        yield
    write_directory(folder, cache.files(), recognised=lambda name: ENTRY_NAME.fullmatch(name) is not None)
    if say is not None:
        say(f"SDP cache {folder}: {cache.summary()}")


@dataclass(frozen=True)
class ReportResult:
    """What :func:`write_report` wrote: the folder, the file names, and whether the walk was in it."""

    directory: Path
    files: tuple[str, ...]
    walk_included: bool


def _walk_summary(path: Path) -> dict | None:
    """A walk's summary.json (None when there is none), read within the size limit of a
    summary; an unreadable one is an :class:`ArtifactError`."""
    from hybridwalk.model.loading import read_bytes

    if not path.is_file():
        return None
    data = read_bytes(path, ArtifactError, what="walk summary", limit=MAX_SUMMARY_BYTES)
    try:
        if len(data) > MAX_SUMMARY_BYTES:
            raise ValueError(f"larger than {MAX_SUMMARY_BYTES} bytes")
        summary = json.loads(data.decode("utf-8"))
        if not isinstance(summary, dict):
            raise ValueError("not a JSON object")
        return summary
    except ValueError as exc:  # UnicodeDecodeError and JSONDecodeError are ValueErrors
        raise ArtifactError(f"{path}: unreadable ({str(exc).splitlines()[0][:80]}); run `hybridwalk simulate`") from None


#: The largest walk summary.json ``report`` reads.
MAX_SUMMARY_BYTES = 4_000_000


def write_report(model: Model, out: str | Path = "certificates") -> ReportResult:
    """Render ``out/<model>/certificate.json`` as report.md, report.html and PNGs beside it, with
    the walk that ``simulate`` wrote to ``out/walk/<model>`` when its summary is there, the
    walks on physical plants in ``out/walk-<plant>-<ds reference>/<model>`` that are there, and the
    verdicts over the parameter box (``out/<model>/robust.json``, re-checked) when it is there."""
    from concurrent.futures import ThreadPoolExecutor
    from hybridwalk.files import write_file
    from hybridwalk.report.recheck import recheck
    from hybridwalk.report.render import render_report
    from hybridwalk.tube_gains import compared_for_report
    from hybridwalk.tube_plants import report_tube_record
    from hybridwalk.walk import DS_REFERENCES
    from hybridwalk.walk.physical_outputs import physical_walk_folder
    from hybridwalk.walks import PHYSICAL_PLANTS

    folder = certificate_directory(out, model)
    cert = read_certificate(folder, model, recheck=False)
    walk_dir = walk_directory(out, model)
    walk = _walk_summary(walk_dir / "summary.json")
    physical = {}
    for plant in PHYSICAL_PLANTS:
        for reference in DS_REFERENCES:
            name = physical_walk_folder(plant, reference)
            summary = _walk_summary(output_path(out, name, model.name) / "summary.json")
            if summary is not None:
                physical[name] = (summary, Path(os.path.relpath(output_path(out, name, model.name), folder)).as_posix())
    # the funnels' re-checks (tube.json, tube-gains.json; their processes) beside the others (issue 12)
    gains = {m: r["gains"] for m, r in cert["modes"].items()}
    with ThreadPoolExecutor(2) as beside:
        tube = beside.submit(report_tube_record, folder, model, cert)
        compared = beside.submit(compared_for_report, folder, model, gains, workers=min(2, os.cpu_count() or 1))
        recheck(cert, folder / "certificate.json")
        robust = _robust_record(folder / ROBUST_FILE, model, gains)
        try:
            files = render_report(cert, walk=walk, walk_dir=Path(os.path.relpath(walk_dir, folder)).as_posix(),
                                  physical=physical, robust=robust, tube=tube.result, voltage_limit=_voltage_limit(model),
                                  compared=compared.result)
        except (KeyError, TypeError, IndexError, AttributeError) as exc:  # a walk summary.json not as simulate writes it
            if any(f.done() and f.exception() is exc for f in (tube, compared)):   # a funnel re-check's own error
                raise
            raise ArtifactError(f"a walk summary.json under {out} is not one `hybridwalk simulate` wrote "
                                f"({type(exc).__name__}: {str(exc)[:80]}); run `hybridwalk simulate` again") from None
    for name, data in files.items():
        write_file(output_path(out, model.name, name), data)
    return ReportResult(folder, tuple(sorted(files)), walk is not None)


def _voltage_limit(model: Model) -> float | None:
    """The largest shipped drive voltage limit, or None when the model ships none."""
    from hybridwalk.model.drives import shipped_drive_limits
    from hybridwalk.errors import HybridwalkError

    try:
        return max(shipped_drive_limits(model).voltage)
    except HybridwalkError:
        return None


#: The files of ``hybridwalk robust`` below ``OUT/<model>/``: the study and, with ``--tune``, the robust gains.
ROBUST_FILE, ROBUST_GAINS_FILE = "robust.json", "gains-robust.toml"


def _robust_record(path: Path, model: Model, gains: dict) -> dict | None:
    """robust.json beside the certificate, re-checked (:func:`hybridwalk.report.robust.recheck_robust`), or None."""
    from hybridwalk.report.recheck import load_json_record
    from hybridwalk.report.robust import recheck_robust

    if not path.is_file():
        return None
    record = load_json_record(path)
    recheck_robust(record, model, certified_gains=gains)
    return record


def write_robust(model: Model, gains: Gains, parameter_box: str | None, out: str | Path, *, tune: bool = False,
                 options: CertifyOptions = CertifyOptions()):
    """``hybridwalk robust``: ``model`` with the parameter-box file ``parameter_box`` applied (None:
    the model file's own intervals), :func:`hybridwalk.synthesis.robust.robust_study`, written to
    ``OUT/<model>/robust.json`` (and the robust gains to ``gains-robust.toml``). Returns the study."""
    from hybridwalk.files import write_file
    from hybridwalk.model.parameter_box import load_parameter_box
    from hybridwalk.synthesis.robust import robust_study

    path, gains_path = output_path(out, model.name, ROBUST_FILE), output_path(out, model.name, ROBUST_GAINS_FILE)
    boxed = model if parameter_box is None else load_parameter_box(parameter_box, model)
    if not boxed.intervals:
        raise OptionError(f"model {model.name!r} gives no intervals: name a parameter-box file (--parameter-box)")
    study = robust_study(boxed, gains, parameter_box=parameter_box or model.source, tune=tune, options=options)
    write_file(path, certificate_bytes(study.to_record()))
    if study.synthesis is not None:
        write_file(gains_path, study.synthesis.gain_file())
    elif gains_path.is_file():                       # an earlier --tune's gains would now be stale
        gains_path.unlink()
    return study


def bound_alphas(model: Model, mode: str = "all", box: str = "limits", *, tol: float, max_boxes: int,
                 max_seconds: float, progress=None) -> list[AlphaBound]:
    """alpha = sup ||d tau_g/dq||_2 (eq. (6)) over ``box`` for one mode or every mode (``"all"``),
    :func:`hybridwalk.bounds.alpha.alpha_bound` on the derivation. ``progress``: a factory
    label -> callback(boxes, lower, open boxes), or None."""
    from hybridwalk.bounds.alpha import alpha_bound
    from hybridwalk.derivation.symbolic import derive, derive_all

    if mode == "all":
        derivations = derive_all(model)
    else:
        model.mode(mode)                              # a one-line error for an unknown mode
        derivations = {mode: derive(model, mode)}
    return [alpha_bound(d, box, tol=tol, max_boxes=max_boxes, max_seconds=max_seconds,
                        progress=progress(f"alpha {name} {box}") if progress else None)
            for name, d in derivations.items()]


def alpha_table(model: Model, box: str, tol: float, results: list[AlphaBound]) -> str:
    """The results of :func:`bound_alphas` as a table: bounds, gap, effort, status, witnesses."""
    lines = [f"alpha = sup ||d tau_g/dq||_2 for model {model.name}, box {box}, tol {tol:g}",
             f"{'mode':<6}{'lower':>14}{'upper':>14}{'upper/lower-1':>15}{'boxes':>9}{'seconds':>9}  status"]
    lines += [f"{r.mode:<6}{r.lower:>14.6f}{r.upper:>14.6f}{r.gap:>15.2e}{r.boxes_processed:>9d}"
              f"{r.seconds:>9.2f}  {r.status}" for r in results]
    lines.append(f"upper: {results[0].method} (rigorous); lower: attained at the witness (rad):")
    lines += [f"  {r.mode:<6}[{', '.join(f'{v:.4f}' for v in r.witness)}]" for r in results]
    return "\n".join(lines)
