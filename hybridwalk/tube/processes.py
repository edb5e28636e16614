"""Worker processes for the funnel's independent pieces (issue 14): the windows' bounds of a
stretch (:func:`hybridwalk.tube.funnel.stretch_bounds`), the funnels of several gain sets and
their re-checks (:mod:`hybridwalk.tube_gains`), with BLAS single-threaded in each.
"""

from __future__ import annotations

__all__ = ["in_processes", "single_threaded_blas"]


def in_processes(fn, shared: tuple, jobs: list, workers: int) -> list:
    """[fn(shared, job) for job in jobs], in up to ``workers`` spawned processes, each with
    ``shared`` unpickled once (a loop rebuilt once) and its BLAS single-threaded for good
    (:func:`single_threaded_blas`); in this process when one is enough. ``fn`` must be a module's
    function (it is pickled by name)."""
    if workers <= 1 or len(jobs) <= 1:
        return [fn(shared, job) for job in jobs]
    import concurrent.futures
    import multiprocessing
    with concurrent.futures.ProcessPoolExecutor(min(workers, len(jobs)), mp_context=multiprocessing.get_context("spawn"),
                                                initializer=_hold, initargs=(fn, shared)) as pool:
        return list(pool.map(_held, jobs))


_HELD: tuple = ()
_LIMITS = None


def _hold(fn, shared: tuple) -> None:
    """A worker process of :func:`in_processes`: its function and shared arguments, and its BLAS
    single-threaded for good."""
    global _HELD, _LIMITS
    _HELD = (fn, shared)
    _LIMITS = single_threaded_blas()


def _held(job):
    fn, shared = _HELD
    return fn(shared, job)


def single_threaded_blas():
    """BLAS limited to one thread (threadpoolctl; a context manager, or in effect while the
    returned object lives): the window bounds make many small batched eigh calls, and OpenBLAS's
    threads made them up to 70x slower on a shared 2-core machine (hybridwalk tube 42.6 s -> 16.9 s
    on 2026-12-17, tube.json byte-identical)."""
    from threadpoolctl import threadpool_limits
    return threadpool_limits(1, user_api="blas")
