"""Generated functions at run time: ``derivations/<model>/`` loaded with CasADi only (no sympy).

The trajectory generator, the controller runtime and the simulator call the functions that
``hybridwalk derive`` wrote (docs/design.md §8), never the symbolic derivation. Before anything is loaded,
:func:`open_artifacts` checks the folder against its ``manifest.json``:

* the manifest names the same model digest as the model in use (a stale folder is refused
  instead of silently simulating another robot) and one function file per mode of the model and
  function of :data:`hybridwalk.derivation.layout.FUNCTION_NAMES`;
* every file the manifest lists (the ``.casadi`` functions, the C sources, the derivation) is
  there and has the sha256 the manifest records, and the folder holds no other file.

Any mismatch is an :class:`hybridwalk.errors.ArtifactError` naming the file. The check reads each
file once per open (about 1 MB for COMAN, a few milliseconds).
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from hybridwalk.derivation.layout import FUNCTION_FILE, FUNCTION_NAMES, MANIFEST, load_function
from hybridwalk.errors import ArtifactError
from hybridwalk.model.chain import Model

__all__ = ["Artifacts", "open_artifacts", "manifest_hashes", "default_directory", "FunctionBuffer"]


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

    @classmethod
    def of_functions(cls, model: Model, functions: dict[tuple[str, str], ca.Function]) -> Artifacts:
        """Artifacts held in memory: ``functions`` maps (mode, name) to the generated function
        (:func:`hybridwalk.derivation.codegen.mode_functions` of each mode's derivation), one per
        mode of the model and name of :data:`FUNCTION_NAMES`. Nothing is read or written; for
        models that never get a derivations folder (a campaign's sampled robots)."""
        missing = [f"{m}_{n}" for m in model.mode_names for n in FUNCTION_NAMES if (m, n) not in functions]
        if missing:
            raise ArtifactError(f"in-memory functions of {model.name}: missing {', '.join(missing[:3])}")
        return cls(model, Path(f"<in memory: {model.name}>"), {"model_digest": model.digest}, dict(functions))

    def function(self, mode: str, name: str) -> ca.Function:
        """``<mode>_<name>`` (e.g. ``rss_forward_dynamics``), loaded once."""
        key = (mode, name)
        if key not in self._cache:
            self.model.mode(mode)  # a clear ModelError for an unknown mode
            self._cache[key] = load_function(self.directory, mode, name)
        return self._cache[key]


def open_artifacts(model: Model, directory: str | Path | None = None) -> Artifacts:
    """Open ``directory`` (default ``derivations/<model>``) after checking it against its manifest
    (the model digest, then every file's sha256; see the module docstring)."""
    directory = Path(directory) if directory is not None else default_directory(model)
    path = directory / MANIFEST
    rerun = f"run `hybridwalk derive --model {model.name}`"
    if not path.is_file():
        raise ArtifactError(f"{path}: missing; {rerun}")
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ArtifactError(f"{path}: unreadable ({str(exc).splitlines()[0][:80]}); {rerun}") from None
    if not isinstance(manifest, dict):
        raise ArtifactError(f"{path}: not a hybridwalk manifest; {rerun}")
    if manifest.get("model_digest") != model.digest:
        raise ArtifactError(
            f"{path}: generated for another version of model {str(manifest.get('model'))[:40]!r} "
            f"(digest {str(manifest.get('model_digest'))[:12]}, model in use {model.digest[:12]}); {rerun}"
        )
    hashes = manifest_hashes(manifest, model, path)
    for name, digest in sorted(hashes.items()):
        file = directory / name
        if file.is_symlink() or (file.exists() and not file.is_file()):
            raise ArtifactError(f"{file}: not a regular file; {rerun}")
        if not file.is_file():
            raise ArtifactError(f"{file}: missing (listed in {MANIFEST}); {rerun}")
        if hashlib.sha256(file.read_bytes()).hexdigest() != digest:
            raise ArtifactError(f"{file}: sha256 differs from {MANIFEST} (changed, truncated or swapped since "
                                f"`hybridwalk derive` wrote it); {rerun}")
    extra = sorted(set(os.listdir(directory)) - set(hashes) - {MANIFEST})
    if extra:
        raise ArtifactError(f"{directory / extra[0]}: not a file `hybridwalk derive` wrote (not in {MANIFEST}); "
                            f"remove it or {rerun}")
    return Artifacts(model, directory, manifest)


def manifest_hashes(manifest: dict, model: Model, path: Path) -> dict[str, str]:
    """File name -> sha256 of every file ``manifest`` lists: one function file per mode of
    ``model`` and function of FUNCTION_NAMES, and the ``files`` section (C sources, derivation);
    :class:`ArtifactError` when the manifest (read from ``path``) is not of that shape."""
    def malformed(what: str) -> ArtifactError:
        return ArtifactError(f"{path}: {what}; run `hybridwalk derive --model {model.name}`")
    functions, files = manifest.get("functions"), manifest.get("files")
    if not isinstance(functions, list) or not all(isinstance(f, dict) for f in functions):
        raise malformed("no list of functions")
    if not isinstance(files, dict):
        raise malformed("no sha256 of the C sources and the derivation (written by an older hybridwalk)")
    expected = {FUNCTION_FILE.format(mode=m, name=n) for m in model.mode_names for n in FUNCTION_NAMES}
    hashes = {f.get("file"): f.get("sha256") for f in functions}
    if set(hashes) != expected or len(functions) != len(expected):
        raise malformed(f"does not list the {len(expected)} function files of model {model.name!r}")
    hashes |= files
    for name, digest in hashes.items():
        if not (isinstance(name, str) and name == os.path.basename(name) and name not in ("", ".", "..", MANIFEST)
                and isinstance(digest, str) and len(digest) == 64):
            raise malformed(f"entry {str(name)[:40]!r} is not a plain file name with a sha256")
    return hashes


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
