"""Compiling CasADi functions to machine code at run time, cached by the hash of their C source.

The simulator's plant step (RK4 over the generated dynamics, contact, sensors) is a few thousand
SX instructions; CasADi's virtual machine evaluates it in ~80 us, the compiled C in ~12 us. The
C source comes from CasADi's code generator, is compiled with the system compiler into
``<cache>/<sha256>.so`` (written under a temporary name, then renamed) and loaded with
``casadi.external``; an identical function later finds the library in the cache. The cache is
``$HYBRIDWALK_CACHE`` or ``$XDG_CACHE_HOME/hybridwalk`` (default ``~/.cache/hybridwalk``), never
the derivations folder.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca

from hybridwalk.errors import ArtifactError

__all__ = ["cache_directory", "compile_function"]


def cache_directory() -> Path:
    """Where compiled functions are kept (see the module doc)."""
    env = os.environ.get("HYBRIDWALK_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "hybridwalk"


def compile_function(f: ca.Function, *, cache: Path | None = None, cc: str = "gcc",
                     flags: tuple[str, ...] = ("-O1",)) -> ca.Function:
    """``f`` compiled to a shared library (cached) and loaded back; same inputs and outputs."""
    compiler = shutil.which(cc)
    if compiler is None:
        raise ArtifactError(f"C compiler {cc!r} not found (needed to compile {f.name()})")
    cache = Path(cache) if cache is not None else cache_directory()
    with tempfile.TemporaryDirectory() as tmp:
        gen = ca.CodeGenerator(f"{f.name()}.c")
        gen.add(f)
        gen.generate(tmp + os.sep)
        source = Path(tmp, f"{f.name()}.c").read_bytes()
        key = hashlib.sha256(source + " ".join((cc, *flags)).encode()).hexdigest()[:32]
        lib = cache / f"{f.name()}-{key}.so"
        if not lib.is_file():
            cache.mkdir(parents=True, exist_ok=True)
            partial = cache / f".{lib.name}.{os.getpid()}.tmp"
            done = subprocess.run([compiler, *flags, "-shared", "-fPIC", str(Path(tmp, f"{f.name()}.c")), "-o",
                                   str(partial)], capture_output=True, text=True)
            if done.returncode != 0:
                partial.unlink(missing_ok=True)
                raise ArtifactError(f"compiling {f.name()} failed: {done.stderr.strip()[-300:]}")
            os.replace(partial, lib)
    return ca.external(f.name(), str(lib))
