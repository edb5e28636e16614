"""Generated functions at run time: ``derivations/<model>/`` loaded with CasADi only (no sympy).

The trajectory generator, the controller runtime and the simulator call the functions that
``hybridwalk derive`` wrote (docs/design.md §8), never the symbolic derivation. Before anything is loaded,
the folder's ``manifest.json`` must name the same model digest as the model in use, so a stale
folder is refused instead of silently simulating another robot.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from hybridwalk.derivation.layout import load_function
from hybridwalk.errors import ArtifactError
from hybridwalk.model.chain import Model

__all__ = ["Artifacts", "open_artifacts", "default_directory", "FunctionBuffer"]


def default_directory(model: Model) -> Path:
    """Where ``hybridwalk derive`` writes by default: ``derivations/<model>`` (relative to the CWD)."""
    return Path("derivations") / model.name


@dataclass(frozen=True)
class Artifacts:
    """The generated functions of one model, checked against its digest; loaded on demand."""

    model: Model
    directory: Path
    manifest: dict = field(repr=False)
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    def function(self, mode: str, name: str) -> ca.Function:
        """``<mode>_<name>`` (e.g. ``rss_forward_dynamics``), loaded once."""
        key = (mode, name)
        if key not in self._cache:
            self.model.mode(mode)  # a clear ModelError for an unknown mode
            self._cache[key] = load_function(self.directory, mode, name)
        return self._cache[key]


def open_artifacts(model: Model, directory: str | Path | None = None) -> Artifacts:
    """Open ``directory`` (default ``derivations/<model>``) after checking its manifest."""
    directory = Path(directory) if directory is not None else default_directory(model)
    path = directory / "manifest.json"
    if not path.is_file():
        raise ArtifactError(f"{path}: missing; run `hybridwalk derive --model {model.name}`")
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ArtifactError(f"{path}: unreadable ({exc})") from None
    if manifest.get("model_digest") != model.digest:
        raise ArtifactError(
            f"{path}: generated for another version of model {manifest.get('model')!r} "
            f"(digest {str(manifest.get('model_digest'))[:12]}, model in use {model.digest[:12]}); "
            "run `hybridwalk derive`"
        )
    return Artifacts(model, directory, manifest)


class FunctionBuffer:
    """A CasADi function bound to fixed numpy arrays (``Function.buffer``): one call costs about a
    microsecond instead of the tens of microseconds of converting arguments at every call.

    Write the inputs into ``self.args[i]`` (in place), call, read ``self.res[j]``.
    """

    def __init__(self, f: ca.Function, args: list[np.ndarray] | None = None):
        """``args`` may pass the input arrays (contiguous float64, one per input) to share them."""
        self.f = f
        self.args = args if args is not None else [np.zeros(f.nnz_in(i)) for i in range(f.n_in())]
        for i, a in enumerate(self.args):
            if a.dtype != np.float64 or a.shape != (f.nnz_in(i),) or not a.flags.c_contiguous:
                raise ValueError(f"{f.name()}: input {i} must be a contiguous float64 array of {f.nnz_in(i)}")
        self.res = [np.zeros(f.nnz_out(j)) for j in range(f.n_out())]
        self._buf, self._eval = f.buffer()
        for i, a in enumerate(self.args):
            self._buf.set_arg(i, memoryview(a))
        for j, r in enumerate(self.res):
            self._buf.set_res(j, memoryview(r))

    def __call__(self) -> None:
        self._eval()
