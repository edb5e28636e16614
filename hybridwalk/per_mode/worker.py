"""The per-mode certificate in a second process (issue 12: ``hybridwalk certify`` on two cores).

:func:`hybridwalk.per_mode.modes.certify_modes` does not depend on the switched certificate nor the
switched certificate on it; only the walk boxes (:func:`hybridwalk.per_mode.modes.walk_boxes`) come
from the caller's simulated walk. :class:`PerModeProcess` starts the process at once with the
model's closed loops (:func:`hybridwalk.per_mode.regulation.derive_closed_loops`, derived once by
the caller); the process computes the per-mode certificate, the walk boxes received
(:meth:`PerModeProcess.send_walk_boxes`) when it first needs one (its regulation runs and first
``torus`` and ``limits`` boxes go on before, ``walk_later`` of
:func:`hybridwalk.per_mode.modes.certify_modes`), while the caller simulates the walk and computes
the switched certificate (:func:`hybridwalk.pipeline.certify`).

The process is forked where the platform can (:data:`START_METHOD`): it starts with the caller's
modules and closed loops in memory, where a fresh interpreter (``spawn``, elsewhere) would import
them again and receive the closed loops pickled (about 1.5 s of CPU more, which on a busy 2-core
machine is wall time). The caller starts it before opening a thread pool, a solver or a MuJoCo
model of its own (:func:`hybridwalk.pipeline.certify`); it only computes, and ends when its record
is taken or the caller leaves the context.

What comes back (:meth:`PerModeProcess.record`) is ``certify_modes(...).to_record()``, the
``modes`` and ``paper`` sections of certificate.json: the same code on the same arguments (every
random draw seeded from the options) as in the caller's process, handed back pickled (floats
exactly), so certificate.json is the same byte for byte with one process or two
(tests/test_per_mode_worker.py). No progress bars from that process (they would interleave with
the caller's lines).
"""

from __future__ import annotations

import traceback
from multiprocessing import get_all_start_methods, get_context
from typing import Any

import numpy as np

from hybridwalk.errors import HybridwalkError
from hybridwalk.model.chain import Model
from hybridwalk.model.gains import Gains
from hybridwalk.per_mode.modes import CertifyOptions, certify_modes
from hybridwalk.per_mode.regulation import derive_closed_loops

__all__ = ["START_METHOD", "PerModeProcess", "PerModeProcessError"]

#: How the process starts: ``fork`` where the platform has it (module docstring), else ``spawn``.
START_METHOD = "fork" if "fork" in get_all_start_methods() else "spawn"


class PerModeProcessError(HybridwalkError, RuntimeError):
    """The per-mode process failed (its traceback in the message) or ended without a result."""


def _serve(conn, model: Model, gains: Gains, options: CertifyOptions, closed_loops) -> None:
    """The second process: the per-mode record (the walk boxes received when they are first
    needed) sent back as ``("record", record)``; a failure as ``("error", exception, traceback)``."""
    try:
        derivations, loops = closed_loops if closed_loops is not None else derive_closed_loops(model)
        record = certify_modes(model, derivations, loops, gains, options, walk_later=conn.recv).to_record()
        conn.send(("record", record))
    except BaseException as exc:       # handed to the caller, who raises it
        text = traceback.format_exc()
        try:
            conn.send(("error", exc, text))
        except Exception:              # an exception that does not pickle: its text alone
            conn.send(("error", None, text))
    finally:
        conn.close()


class PerModeProcess:
    """:func:`hybridwalk.per_mode.modes.certify_modes` of ``model`` with ``gains`` and ``options``
    in a second process, started at once (module docstring); ``closed_loops``: the model's
    (derivations, loops) of :func:`hybridwalk.per_mode.regulation.derive_closed_loops` (None: the
    process derives them). Use as a context manager: leaving it ends the process (terminated when
    its record was not taken, e.g. the caller failed)."""

    def __init__(self, model: Model, gains: Gains, options: CertifyOptions = CertifyOptions(),
                 closed_loops: tuple[dict, dict] | None = None):
        ctx = get_context(START_METHOD)
        self._conn, child = ctx.Pipe()
        self._process = ctx.Process(target=_serve, args=(child, model, gains, options, closed_loops),
                                    name=f"per-mode certificate {model.name}", daemon=True)
        self._process.start()
        child.close()
        self._sent = False

    @property
    def sent(self) -> bool:
        """Were the walk boxes sent (:meth:`send_walk_boxes`)?"""
        return self._sent

    @property
    def running(self) -> bool:
        """Is the process still running?"""
        return self._process.is_alive()

    def send_walk_boxes(self, walk_boxes: dict[str, np.ndarray] | None, walk_source: str = "") -> None:
        """The walk boxes (mode -> (n, 2) box, :func:`hybridwalk.per_mode.modes.walk_boxes`; None:
        no ``walk`` box) and the walk they were read off, for the process to take when it first
        needs one. A process that failed already is not an error here: :meth:`record` says why."""
        if self._sent:
            raise PerModeProcessError("the walk boxes were sent already")
        self._sent = True
        try:
            self._conn.send((walk_boxes, walk_source))
        except OSError:                  # it ended (its error is in the pipe, or it died: record())
            pass

    def record(self) -> dict[str, Any]:
        """The per-mode record (``certify_modes(...).to_record()``), waiting for it; the process's
        exception re-raised here (with its traceback as a note). Without walk boxes sent: none."""
        if not self._sent:
            self.send_walk_boxes(None)
        try:
            kind, *payload = self._conn.recv()
        except EOFError:
            self._process.join()
            raise PerModeProcessError(f"the per-mode process ended without a result (exit code "
                                      f"{self._process.exitcode})") from None
        self._process.join()
        if kind == "record":
            return payload[0]
        exc, text = payload
        if exc is None:
            raise PerModeProcessError(f"the per-mode process failed:\n{text}")
        exc.add_note(f"in the per-mode process:\n{text}")
        raise exc

    def close(self) -> None:
        """End the process (terminated if still running) and close the pipe."""
        if self._process.is_alive():
            self._process.terminate()
        self._process.join()
        self._conn.close()

    def __enter__(self) -> PerModeProcess:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()
