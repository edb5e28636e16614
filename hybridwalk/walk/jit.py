"""Compiling CasADi functions to machine code at run time, cached by the hash of their C source.

The simulator's plant step (RK4 over the generated dynamics, contact, sensors) is a few thousand
SX instructions; CasADi's virtual machine evaluates it in ~80 us, the compiled C in ~12 us. The
C source comes from CasADi's code generator, is compiled with the system compiler into
``<cache>/<sha256>.so`` (written under a temporary name, then renamed) and loaded with
``casadi.external``; an identical function later finds the library in the cache. The cache is
``$HYBRIDWALK_CACHE`` or ``$XDG_CACHE_HOME/hybridwalk`` (default ``~/.cache/hybridwalk``), never
the derivations folder. A cached library is content-addressed by its source, not trusted:
:func:`compile_function` and :func:`native_function` evaluate it once at a fixed pseudo-random
input against CasADi's virtual machine and recompile it if they differ (:data:`CHECK_TOLERANCE`),
so a corrupted or replaced file cannot change results silently. :class:`BufferedFunction` calls a function in the virtual
machine on the same kind of buffers (no compiler; the same numbers as a plain call).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Any, Callable

import casadi as ca
import numpy as np

from hybridwalk.errors import ArtifactError
from hybridwalk.walk.artifacts import FunctionBuffer

__all__ = ["CHECK_TOLERANCE", "BufferedFunction", "cache_directory", "compile_function", "NativeFunction",
           "native_function"]

#: Relative agreement (to the output's largest magnitude, at least 1) a loaded library must show
#: with the virtual machine at the check input (the compiled C rounds differently, ~1e-15).
CHECK_TOLERANCE = 1e-9


def cache_directory() -> Path:
    """Where compiled functions are kept (see the module doc)."""
    env = os.environ.get("HYBRIDWALK_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "hybridwalk"


def compile_function(f: ca.Function, *, cache: Path | None = None, cc: str = "gcc",
                     flags: tuple[str, ...] = ("-O1",)) -> ca.Function:
    """``f`` compiled to a shared library (cached) and loaded back; same inputs and outputs. A
    cached library that does not compute ``f`` is compiled again (:func:`_load_checked`)."""
    def outputs(g: ca.Function, args: list[np.ndarray]) -> list[np.ndarray]:
        return [np.array(o, dtype=float) for o in (g(*args) if g.n_out() > 1 else [g(*args)])]
    return _load_checked(f, cache, cc, flags, lambda lib: ca.external(f.name(), str(lib)), outputs)


def _library(f: ca.Function, cache: Path | None, cc: str, flags: tuple[str, ...],
             rebuild: bool = False) -> tuple[Path, Path]:
    """(library, loadable): the cached shared library of ``f``, compiled if missing; with
    ``rebuild`` compiled again to a fresh file (loadable: a process that loaded the old file under
    the library's name would get that back), which replaces the library."""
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
        if lib.is_file() and not rebuild:
            return lib, lib
        cache.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(prefix=f".{lib.name}.", suffix=".tmp", dir=cache)
        os.close(fd)
        partial = Path(name)
        done = subprocess.run([compiler, *flags, "-shared", "-fPIC", str(Path(tmp, f"{f.name()}.c")), "-o",
                               str(partial)], capture_output=True, text=True)
        if done.returncode != 0:
            partial.unlink(missing_ok=True)
            raise ArtifactError(f"compiling {f.name()} failed: {done.stderr.strip()[-300:]}")
        if not rebuild:
            os.replace(partial, lib)
            return lib, lib
        return lib, partial


class _Buffers:
    """A CasADi function evaluated on preallocated numpy buffers (inputs and outputs must be
    dense); each call returns the outputs as fresh arrays of their shapes, :meth:`call_views` as
    views of the buffers. Subclasses say how it is evaluated (``_evaluate``)."""

    def __init__(self, f: ca.Function):
        for i in range(f.n_in()):
            if not f.sparsity_in(i).is_dense():
                raise ArtifactError(f"{f.name()}: input {i} is not dense")
        for i in range(f.n_out()):
            if not f.sparsity_out(i).is_dense():
                raise ArtifactError(f"{f.name()}: output {i} is not dense")
        self.name = f.name()
        self._in = [np.zeros(f.nnz_in(i)) for i in range(f.n_in())]
        self._out = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
        self._views = [o.reshape(f.size_out(i), order="F") for i, o in enumerate(self._out)]

    def _evaluate(self) -> None:
        raise NotImplementedError

    def _rebind(self, i: int) -> None:
        raise NotImplementedError

    def share(self, i: int, array: np.ndarray) -> None:
        """Make ``array`` (float64, contiguous, input i's size) input i's buffer: a call given
        that very array copies nothing (its owner changes it in place, never rebinds it)."""
        if not (array.dtype == np.float64 and array.flags.c_contiguous and array.size == self._in[i].size):
            raise ArtifactError(f"{self.name}: input {i} can only share a contiguous float64 array of its size")
        self._in[i] = array
        self._rebind(i)

    def __call__(self, *args) -> list[np.ndarray]:
        return [o.copy() for o in self.call_views(*args)]

    def call_views(self, *args) -> list[np.ndarray]:
        """Like a call, but the outputs are views of the function's own buffers, overwritten by
        its next call (copy what is kept)."""
        for buf, a in zip(self._in, args, strict=True):
            if a is not buf:
                buf[:] = a if isinstance(a, np.ndarray) and a.ndim == 1 else np.ravel(a, order="F")
        self._evaluate()
        return self._views


class BufferedFunction(_Buffers):
    """A CasADi function in its virtual machine on preallocated numpy buffers
    (:class:`hybridwalk.walk.artifacts.FunctionBuffer`), with the calls of :class:`_Buffers`: the
    same numbers as ``f(...)``, without the conversions of arguments and results (a 14-site
    Jacobian in ~3 us instead of ~130 us)."""

    def __init__(self, f: ca.Function):
        super().__init__(f)
        self._f = f
        self._rebind(0)

    def _rebind(self, i: int) -> None:
        self._buffer = FunctionBuffer(self._f, self._in)
        self._out = self._buffer.res
        self._views = [o.reshape(self._f.size_out(j), order="F") for j, o in enumerate(self._out)]

    def _evaluate(self) -> None:
        self._buffer()


class NativeFunction(_Buffers):
    """A compiled CasADi function called through ctypes on preallocated numpy buffers: the same
    numbers as ``f``, without CasADi's per-call conversions of arguments and results (about 10x
    less overhead)."""

    def __init__(self, f: ca.Function, library: Path):
        super().__init__(f)
        self._lib = ctypes.CDLL(str(library))
        self._call = getattr(self._lib, self.name)
        sizes = [ctypes.c_longlong() for _ in range(4)]
        getattr(self._lib, f"{self.name}_work")(*(ctypes.byref(v) for v in sizes))
        n_arg, n_res, n_iw, n_w = (max(1, v.value) for v in sizes)
        self._iw = np.zeros(n_iw, dtype=np.int64)
        self._w = np.zeros(n_w)
        ptr = ctypes.c_void_p
        self._arg = (ptr * n_arg)(*[a.ctypes.data for a in self._in])
        self._res = (ptr * n_res)(*[a.ctypes.data for a in self._out])
        self._call.argtypes = [ptr, ptr, ptr, ptr, ctypes.c_int]
        self._call.restype = ctypes.c_int
        self._ptrs = (ctypes.cast(self._arg, ptr), ctypes.cast(self._res, ptr), ptr(self._iw.ctypes.data),
                      ptr(self._w.ctypes.data))

    def _rebind(self, i: int) -> None:
        self._arg[i] = self._in[i].ctypes.data

    def _evaluate(self) -> None:
        if self._call(*self._ptrs, 0) != 0:
            raise ArtifactError(f"{self.name}: the compiled function failed")


def _agrees(outputs: list[np.ndarray], f: ca.Function, args: list[np.ndarray]) -> bool:
    """Are ``outputs`` those of ``f`` at ``args``, within :data:`CHECK_TOLERANCE`, nan where ``f``
    has nan?"""
    for got, want in zip(outputs, f(*args) if f.n_out() > 1 else [f(*args)]):
        want = np.array(want, dtype=float).reshape(got.shape)
        finite = np.isfinite(want)
        scale = max(1.0, float(np.abs(want[finite]).max(initial=0.0)))
        if not (np.array_equal(finite, np.isfinite(got))
                and np.all(np.abs(got[finite] - want[finite]) <= CHECK_TOLERANCE * scale)):
            return False
    return True


def _load_checked(f: ca.Function, cache: Path | None, cc: str, flags: tuple[str, ...],
                  load: Callable[[Path], Any], outputs: Callable[[Any, list[np.ndarray]], list[np.ndarray]]):
    """``load`` of ``f``'s cached library (compiled if missing), checked: the loaded function's
    ``outputs`` at one fixed pseudo-random input (entries in [-0.5, 0.5]) must be ``f``'s
    (:func:`_agrees`); otherwise the library is compiled again, and an error raised if the new one
    does not compute ``f`` either."""
    rng = np.random.default_rng(20261217)
    args = [rng.uniform(-0.5, 0.5, f.nnz_in(i)) for i in range(f.n_in())]
    loaded = load(_library(f, cache, cc, flags)[0])
    if _agrees(outputs(loaded, args), f, args):
        return loaded
    lib, fresh = _library(f, cache, cc, flags, rebuild=True)
    try:
        loaded = load(fresh)
        if not _agrees(outputs(loaded, args), f, args):
            raise ArtifactError(f"{f.name()}: the compiled library does not compute the function")
        os.replace(fresh, lib)
    finally:
        fresh.unlink(missing_ok=True)
    return loaded


def native_function(f: ca.Function, *, cache: Path | None = None, cc: str = "gcc",
                    flags: tuple[str, ...] = ("-O1",)) -> NativeFunction:
    """``f`` compiled (cached like :func:`compile_function`) and called through ctypes; a cached
    library that does not compute ``f`` (module docstring) is compiled again, and an error raised
    if the new one does not either (:func:`_load_checked`)."""
    return _load_checked(f, cache, cc, flags, lambda lib: NativeFunction(f, lib), lambda g, args: g(*args))
