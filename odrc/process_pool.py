"""Worker processes for batches of runs (``odrc regress``, ``odrc sweep``): one pool, ended at once
on Ctrl-C or SIGTERM.

Workers are forked from a fork server that has imported odrc, MuJoCo and the controllers
once, so a worker starts in milliseconds and nothing of the parent's state (threads, open
files) leaks into it.  Each worker uses one BLAS thread (as Dask's workers do by default).
Workers ignore SIGINT: Ctrl-C reaches the whole process group, and only the parent decides
what to do with it (stop, keep the results so far, end the workers).

Neutral ground: the regression suite and the sweep backends both use it, and it imports
neither.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from typing import Iterator

#: Modules the fork server imports once, before it forks the workers: the run loop, MuJoCo and
#: SciPy (seconds).  A controller's own module loads at a worker's first run of it (~25 ms).
PRELOAD = ["odrc.runner", "odrc.plant", "odrc.controllers.factory"]


def default_workers() -> int:
    """Worker processes by default: the CPUs this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def _worker_init() -> None:
    """Ignore SIGINT (the parent handles it) and use one BLAS thread for the worker's life.

    OpenBLAS threads spin for a while after each call: with the default thread count, the
    design's Riccati and Sylvester solves leave a worker burning about a quarter of a second
    core (measured by bench/sweep_speed.py), which costs parallel workers their speed-up.
    The matrices are tiny, one thread is also the fastest.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - a dependency of odrc; guard partial installs
        return
    threadpool_limits(limits=1)


def _context(preload: list[str]):
    methods = multiprocessing.get_all_start_methods()
    if "forkserver" in methods:
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(preload)
        return ctx
    return multiprocessing.get_context("spawn")  # pragma: no cover - Windows


def _kill(pool: ProcessPoolExecutor) -> None:
    """End the pool's workers now (their runs are abandoned) and release the pool."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        try:
            p.kill()
        except (OSError, ValueError):  # pragma: no cover - already gone
            pass
    for p in procs:
        p.join(timeout=5)


@contextmanager
def process_pool(workers: int, preload: tuple[str, ...] = ()) -> Iterator[ProcessPoolExecutor]:
    """A process pool of ``workers`` that is ended at once if the block raises (Ctrl-C, SIGTERM).

    ``preload`` adds the caller's own modules (its per-run function) to :data:`PRELOAD`.  The
    fork server starts once per process, with the list of the first pool.
    """
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=_context(PRELOAD + list(preload)),
                               initializer=_worker_init)
    try:
        yield pool
    except BaseException:
        _kill(pool)
        raise
    else:
        pool.shutdown(wait=True)
