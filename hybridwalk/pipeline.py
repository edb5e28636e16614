"""The pipeline: the stages joined into the main job (what ``make report`` and the CLI run).

    model -> derive -> per-mode certificate (certify) -> walk (simulate) -> switched certificate
          -> certificate.json -> report

Each function here calls the stages' own functions and passes plain values between them; no
stage imports this module. The CLI (:mod:`hybridwalk.cli`) delegates to it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from hybridwalk.per_mode.modes import CertifyOptions, certify_modes
from hybridwalk.per_mode.regulation import derive_closed_loops
from hybridwalk.errors import ArtifactError
from hybridwalk.model.chain import Model
from hybridwalk.model.gains import Gains
from hybridwalk.model.modes import switching_graph
from hybridwalk.version import __version__

__all__ = ["certificate_header", "build_certificate", "certify", "certificate_bytes", "read_certificate",
           "WALK_FOLDER", "walk_directory", "CertifyRun"]

#: Where a walk's files live below an output folder: ``OUT/walk/<model>`` (``simulate`` writes
#: there, ``report`` reads from there).
WALK_FOLDER = "walk"


def walk_directory(out: str | Path, model: Model) -> Path:
    """The folder of a model's simulated walk below ``out``: ``out/walk/<model>``."""
    return Path(out) / WALK_FOLDER / model.name


def certificate_header(model: Model, gains: Gains, options: CertifyOptions) -> dict[str, Any]:
    """Format, model digest, gain source, library versions, options and assumptions."""
    import casadi
    import cvxpy
    import scipy
    import sympy

    return {
        "format": "hybridwalk-certificate", "format_version": 1,
        "model": {"name": model.name, "digest": model.digest, "description": model.description},
        "gains_source": gains.source,
        "versions": {"hybridwalk": __version__, "numpy": np.__version__, "scipy": scipy.__version__,
                     "sympy": sympy.__version__, "casadi": casadi.__version__, "cvxpy": cvxpy.__version__},
        "options": {"tol": options.tol, "eig_tol": options.eig_tol, "max_boxes": options.max_boxes, "seed": options.seed,
                    "regulation_runs": options.regulation_runs, "regulation_duration": options.regulation_duration,
                    "regulation_tolerance": options.regulation_tolerance},
        "assumptions": [
            "Gains are diagonal; desired gravity compensation q* = q_d (Theorems 1 and 2).",
            "DS model: both legs move together (left and right joint angles equal), as in the paper.",
            "lambda_min values are certified lower bounds (exact rational LDL^T); alpha upper bounds are "
            "rigorous (outward-rounded interval branch and bound).",
        ],
    }


def build_certificate(model: Model, gains: Gains, options: CertifyOptions = CertifyOptions(),
                      progress=None, *, switched=None, switched_progress=None, gait=None,
                      compare=None) -> dict[str, Any]:
    """The whole certificate.json content (deterministic for a given model, gains and options).

    ``switched``: a :class:`hybridwalk.switched.error_dynamics.SwitchedOptions` to add the
    ``switched`` section (DS, LSS, RSS certified together, :mod:`hybridwalk.switched.certificate`);
    models without transitions between modes have none. ``gait``: the
    :class:`hybridwalk.walk.gait.GaitTiming` to read it against (default: the planned gait only);
    ``compare``: (gains, their GaitTiming, source) judged the same way (``switched.retune``).
    """
    derivations, loops = derive_closed_loops(model)
    cert = certificate_header(model, gains, options) | certify_modes(model, derivations, loops, gains, options,
                                                                      progress)
    if switched is not None and switching_graph(model):
        from hybridwalk.switched.certificate import certify_switched

        cert["switched"] = certify_switched(model, derivations, loops, gains, switched, switched_progress,
                                            gait=gait, compare=compare).to_record()
    return cert


def certificate_bytes(cert: dict[str, Any]) -> bytes:
    """certificate.json as written: indented JSON, no NaN or infinity, a final newline."""
    return (json.dumps(cert, indent=1, sort_keys=False, allow_nan=False) + "\n").encode()


def read_certificate(folder: Path, model: Model) -> dict[str, Any]:
    """``folder/certificate.json``, refused when missing or made for another model version."""
    path = Path(folder) / "certificate.json"
    if not path.is_file():
        raise ArtifactError(f"{path}: missing; run `hybridwalk certify` first")
    cert = json.loads(path.read_text())
    if cert.get("model", {}).get("digest") != model.digest:
        raise ArtifactError(f"{path}: made for another version of model {model.name!r}; run `hybridwalk certify`")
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
    """

    switched: Any = None
    derivations: Path | None = None
    walk: bool = True
    compare_gains: Gains | None = None
    compare_label: str = ""


def certify(model: Model, gains: Gains, options: CertifyOptions = CertifyOptions(), run: CertifyRun = CertifyRun(),
            *, progress=None, say: Callable[[str], None] | None = None) -> dict[str, Any]:
    """The certificate of ``model`` with ``gains``: per mode and, with ``run.switched``, switched,
    read against the default walk simulated on the generated functions in ``run.derivations``."""
    gait = compare = None
    if run.switched is not None and switching_graph(model) and run.walk:
        from hybridwalk.walk.artifacts import open_artifacts
        from hybridwalk.walk.gait import default_walk, walk_gait

        artifacts = open_artifacts(model, run.derivations)
        walk = default_walk(artifacts)
        gait = walk_gait(artifacts, gains, walk=walk)
        if run.compare_gains is not None:
            compare = (run.compare_gains, walk_gait(artifacts, run.compare_gains, walk=walk), run.compare_label)
    return build_certificate(model, gains, options, progress=progress, switched=run.switched, switched_progress=say,
                             gait=gait, compare=compare)
