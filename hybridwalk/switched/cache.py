"""A content-addressed cache of SDP answers: re-verification instead of re-solving (issue 12, item 3).

Every SDP of the switched searches is solved by :func:`hybridwalk.switched.sdp.solve`. With a
cache in use (:func:`using`), ``solve`` first looks the problem up, before cvxpy compiles it:

* **key**: sha256 over :data:`CACHE_FORMAT`, hybridwalk's version, the solver's name and options
  and the versions of cvxpy, Clarabel, SCS and numpy, then the problem's expression tree node by
  node (:func:`problem_key`): each atom's type, shape and own data (an index, an axis), each
  variable's place in ``problem.variables()`` and its flags (symmetric, nonneg, ...), each
  constant's and parameter's value as little-endian float64 bytes (sparse ones in sorted CSC
  form). cvxpy compiles a tree to the solver's data deterministically, so equal keys mean the
  solver would be given the same numbers; walking the tree costs about 1 % of compiling it.
* **value**: the solver's status (cvxpy's word) and the values of the problem's variables in
  ``problem.variables()`` order, as little-endian float64 (base64 in a JSON object).

A cached answer is never trusted. A hit sets the variables as a fresh solve would, and the
caller re-verifies it exactly as a fresh answer (:func:`hybridwalk.switched.check.verify`, float
and exact). :func:`fresh_if_rejected` wraps a solver attempt: when an attempt built on a cached
answer returned values that failed the check, the entry is dropped for this run and the attempt
is solved anew. A cached "infeasible" (no values) counts, like a fresh one, only as "not
certified": it can lower no claim's strength it would not lower fresh. An entry that does not
parse, or whose sizes do not match the problem's variables, is a miss.

The folder (``hybridwalk certify --cache DIR``) holds one ``<key>.json`` per answer; it is read
before the run and rewritten after it (:meth:`SolveCache.files`, one folder replaced at once)
with exactly the answers the run used, so an unchanged re-run reads every answer from it and
solves nothing. Entries are at most :data:`MAX_ENTRY_BYTES`, the folder at most
:data:`MAX_ENTRIES` entries; the rest is ignored (a miss).
"""

from __future__ import annotations

import base64
import contextlib
import contextvars
import hashlib
import json
import re
from collections.abc import Callable, Iterator
from importlib.metadata import version
from pathlib import Path
from typing import Any, TypeVar

import cvxpy as cp
import numpy as np
import scipy.sparse
from cvxpy.constraints.constraint import Constraint

from hybridwalk.version import __version__

__all__ = ["CACHE_FORMAT", "MAX_ENTRY_BYTES", "MAX_ENTRIES", "ENTRY_NAME", "SolveCache", "using", "current",
           "fresh_if_rejected", "problem_key", "CacheMiss", "hits_only", "solving_refused"]

#: Changes when the key or the entry layout changes (old entries are then misses).
CACHE_FORMAT = "hybridwalk-sdp-cache-2"
#: Bytes of one entry file (the COMAN robust dwell answers are about 50 kB).
MAX_ENTRY_BYTES = 16 << 20
#: Entries read from one folder.
MAX_ENTRIES = 4096
#: The solver statuses an entry may hold (cvxpy's words; anything else is a miss).
STATUSES = frozenset({"optimal", "optimal_inaccurate", "infeasible", "infeasible_inaccurate", "unbounded",
                      "unbounded_inaccurate", "user_limit", "solver_error"})
#: The name of an entry: its key and ``.json``.
ENTRY_NAME = re.compile(r"[0-9a-f]{64}\.json")

_CURRENT: contextvars.ContextVar[SolveCache | None] = contextvars.ContextVar("hybridwalk_sdp_cache", default=None)
A = TypeVar("A")


def _versions() -> str:
    return ";".join(f"{p}={version(p)}" for p in ("cvxpy", "clarabel", "scs", "numpy"))


def _array_bytes(x: Any) -> bytes:
    if scipy.sparse.issparse(x):
        m = scipy.sparse.csc_array(x, dtype=float)
        m.sum_duplicates()
        m.sort_indices()
        return b"csc" + np.asarray(m.shape, "<i8").tobytes() + m.indptr.astype("<i8").tobytes() \
            + m.indices.astype("<i8").tobytes() + m.data.astype("<f8").tobytes()
    a = np.asarray(x, "<f8")
    return b"arr" + np.asarray(a.shape, "<i8").tobytes() + a.tobytes()


def problem_key(problem: cp.Problem, solver: str, options: dict[str, Any]) -> str:
    """The sha256 key of ``problem`` for ``solver`` with ``options`` (module docstring): its
    expression tree, leaf by leaf, before cvxpy compiles it (compiling is what a hit saves)."""
    h = hashlib.sha256()
    head = {"format": CACHE_FORMAT, "hybridwalk": __version__, "solver": solver, "options": options,
            "versions": _versions()}
    h.update(json.dumps(head, sort_keys=True).encode())
    variables = {v.id: i for i, v in enumerate(problem.variables())}
    parameters = {q.id: i for i, q in enumerate(problem.parameters())}
    seen: dict[int, int] = {}

    def walk(e) -> None:
        if id(e) in seen:                       # a shared subexpression: the same node again
            h.update(b"@%d" % seen[id(e)])
            return
        seen[id(e)] = len(seen)
        h.update(type(e).__name__.encode() + repr(tuple(getattr(e, "shape", ()))).encode())
        if isinstance(e, cp.Variable):
            flags = sorted(k for k, v in e.attributes.items() if v is True)
            h.update(b"v%d" % variables[e.id] + repr(flags).encode())
        elif isinstance(e, (cp.Parameter, cp.Constant)):
            h.update(b"p%d" % parameters[e.id] if isinstance(e, cp.Parameter) else b"c")
            h.update(_array_bytes(e.value))
        else:
            if not isinstance(e, Constraint):     # a constraint's own data is its id
                h.update(repr(e.get_data()).encode())
            h.update(b"(")
            for a in e.args:
                walk(a)
            h.update(b")")
    walk(problem.objective)
    for c in problem.constraints:
        walk(c)
    return h.hexdigest()


def _encode(status: str, values: list[np.ndarray | None]) -> bytes:
    vals = [None if v is None else {"shape": list(np.shape(v)),
                                    "f8": base64.b64encode(np.asarray(v, "<f8").tobytes()).decode()}
            for v in values]
    return (json.dumps({"format": CACHE_FORMAT, "status": status, "values": vals}, sort_keys=True) + "\n").encode()


def _decode(raw: bytes, shapes: list[tuple[int, ...]]) -> tuple[str, list[np.ndarray | None]] | None:
    """(status, values) of an entry, or None unless it is well formed and fits ``shapes``."""
    try:
        entry = json.loads(raw)
        if not isinstance(entry, dict) or entry.get("format") != CACHE_FORMAT or entry.get("status") not in STATUSES:
            return None
        vals = entry["values"]
        if not isinstance(vals, list) or len(vals) != len(shapes):
            return None
        out: list[np.ndarray | None] = []
        for v, shape in zip(vals, shapes):
            if v is None:
                out.append(None)
                continue
            if tuple(v["shape"]) != tuple(shape):
                return None
            a = np.frombuffer(base64.b64decode(v["f8"], validate=True), "<f8").reshape(shape)
            if not np.all(np.isfinite(a)):
                return None
            out.append(a.astype(float))
        return entry["status"], out
    except (ValueError, TypeError, KeyError, AttributeError):
        return None


class SolveCache:
    """The answers of one run, seeded from a folder (module docstring).

    hits, misses, rejected : counters of this run (rejected: cached answers that failed the check)
    """

    def __init__(self, folder: str | Path | None = None):
        self.folder = None if folder is None else Path(folder)
        self.used: dict[str, bytes] = {}
        self._dropped: set[str] = set()
        self._watch: list[list[str]] = []
        self.hits = self.misses = self.rejected = 0
        self._seed: dict[str, Path] = {}
        if self.folder is not None and self.folder.is_dir():
            names = sorted(p for p in self.folder.iterdir() if ENTRY_NAME.fullmatch(p.name) and p.is_file())
            self._seed = {p.name[:-5]: p for p in names[:MAX_ENTRIES]}

    def lookup(self, key: str, shapes: list[tuple[int, ...]]) -> tuple[str, list[np.ndarray | None]] | None:
        """The cached (cvxpy status, variable values) for ``key``, or None (a miss)."""
        raw = None
        if key not in self._dropped:
            raw = self.used.get(key) or self._read_seed(key)
        found = None if raw is None else _decode(raw, shapes)
        if found is None:
            self.misses += 1
            return None
        self.hits += 1
        self.used[key] = raw
        for keys in self._watch:
            keys.append(key)
        return found

    def _read_seed(self, key: str) -> bytes | None:
        """The seed folder's entry for ``key``: at most MAX_ENTRY_BYTES are read (None if larger,
        absent or unreadable)."""
        if key not in self._seed:
            return None
        try:
            with open(self._seed[key], "rb") as stream:
                raw = stream.read(MAX_ENTRY_BYTES + 1)
        except OSError:
            return None
        return raw if len(raw) <= MAX_ENTRY_BYTES else None

    def store(self, key: str, status: str, values: list[np.ndarray | None]) -> None:
        """Keep a fresh answer (written with :meth:`files`)."""
        self._dropped.discard(key)
        self.used[key] = _encode(status, values)

    def drop(self, keys: list[str]) -> None:
        """Forget entries whose answer failed the check: the next lookup of each is a miss."""
        for k in keys:
            self.used.pop(k, None)
            self._dropped.add(k)
        self.rejected += len(keys)

    def child(self) -> SolveCache:
        """A copy for a worker process: the same seed and answers so far, counters at zero."""
        out = SolveCache.__new__(SolveCache)
        out.__dict__.update(self.__dict__)
        out.used, out._dropped, out._watch = dict(self.used), set(self._dropped), []
        out.hits = out.misses = out.rejected = 0
        return out

    def merge(self, other: SolveCache | None) -> None:
        """Take in the answers and counters of a copy used elsewhere (a worker process)."""
        if other is None:
            return
        self.used.update(other.used)
        self._dropped -= set(other.used)
        self.hits += other.hits
        self.misses += other.misses
        self.rejected += other.rejected

    @contextlib.contextmanager
    def watch(self) -> Iterator[list[str]]:
        """The keys hit inside the block."""
        keys: list[str] = []
        self._watch.append(keys)
        try:
            yield keys
        finally:
            self._watch.remove(keys)

    def files(self) -> dict[str, bytes]:
        """The folder's new content: this run's answers, ``<key>.json`` -> bytes, sorted by key."""
        return {f"{k}.json": self.used[k] for k in sorted(self.used)}

    def summary(self) -> str:
        return f"{self.hits} cached answers re-verified, {self.misses} solved, {self.rejected} rejected and re-solved"


class CacheMiss(Exception):
    """Raised by :func:`hybridwalk.switched.sdp.solve` inside :func:`hits_only` for a problem the
    cache does not hold (or whose cached answer was rejected): the caller solves it elsewhere."""


_HITS_ONLY: contextvars.ContextVar[bool] = contextvars.ContextVar("hybridwalk_sdp_hits_only", default=False)


@contextlib.contextmanager
def hits_only() -> Iterator[None]:
    """Run a block that may only re-verify cached answers: a problem that would have to be solved
    raises :class:`CacheMiss` instead (the robust dwell checks of an unchanged re-run are
    re-verified in the calling process; a miss sends the task to a worker process, solved there)."""
    token = _HITS_ONLY.set(True)
    try:
        yield
    finally:
        _HITS_ONLY.reset(token)


def solving_refused() -> bool:
    """Whether the caller is inside :func:`hits_only`."""
    return _HITS_ONLY.get()


@contextlib.contextmanager
def using(cache: SolveCache | None) -> Iterator[SolveCache | None]:
    """Run a block with ``cache`` consulted by every :func:`hybridwalk.switched.sdp.solve`."""
    token = _CURRENT.set(cache)
    try:
        yield cache
    finally:
        _CURRENT.reset(token)


def current() -> SolveCache | None:
    """The cache in use (:func:`using`), or None."""
    return _CURRENT.get()


def fresh_if_rejected(attempt: Callable[[], A]) -> A:
    """Run a solver attempt (an object with ``answered`` and ``certificate``, e.g.
    :class:`hybridwalk.switched.sdp.Attempt`); when it used cached answers, returned values and
    they failed the check (no certificate), drop those entries and run it again, solving anew."""
    cache = current()
    if cache is None:
        return attempt()
    with cache.watch() as hits:
        a = attempt()
    if hits and getattr(a, "answered", False) and getattr(a, "certificate", None) is None:
        cache.drop(hits)
        a = attempt()
    return a
