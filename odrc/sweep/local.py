"""The default sweep backend: local worker processes (``concurrent.futures.ProcessPoolExecutor``).

Workers are forked from a fork server that has imported odrc, MuJoCo and the controllers
once, so a worker starts in milliseconds and nothing of the parent's state (threads, open
files) leaks into it.  Each worker uses one BLAS thread (as Dask's workers do by default).
Workers ignore SIGINT: Ctrl-C reaches the whole process group, and
only the parent decides what to do with it (stop, keep the rows written so far, end the
workers).
"""

from __future__ import annotations

import multiprocessing
import signal
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from contextlib import contextmanager
from typing import Any, Callable, Iterable, Iterator

#: Modules the fork server imports once, before it forks the workers.
PRELOAD = ["odrc.runner", "odrc.plant", "odrc.controllers", "odrc.sweep.point", "odrc.regress"]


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


def _context():
    methods = multiprocessing.get_all_start_methods()
    if "forkserver" in methods:
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(PRELOAD)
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
def process_pool(workers: int) -> Iterator[ProcessPoolExecutor]:
    """A process pool of ``workers`` that is ended at once if the block raises (Ctrl-C, SIGTERM)."""
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=_context(), initializer=_worker_init)
    try:
        yield pool
    except BaseException:
        _kill(pool)
        raise
    else:
        pool.shutdown(wait=True)


class LocalBackend:
    """Run tasks in ``workers`` local processes, at most ``2 workers`` of them in flight.

    Keeping only a few tasks queued makes an interruption quick (nothing is left to cancel
    but the running ones) and the progress bar honest.
    """

    name = "local"

    def __init__(self, workers: int) -> None:
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            from ..errors import ConfigError

            raise ConfigError(f"--workers = {workers!r}: expected an integer >= 1")
        self.workers = workers
        self._cm = None
        self._pool: ProcessPoolExecutor | None = None

    def __enter__(self) -> "LocalBackend":
        self._cm = process_pool(self.workers)
        self._pool = self._cm.__enter__()
        return self

    def __exit__(self, *exc) -> bool:
        return bool(self._cm.__exit__(*exc))

    def map_unordered(self, fn: Callable[[Any], Any], items: Iterable[Any]) -> Iterator[Any]:
        """Results of ``fn(item)`` in the order they finish."""
        it = iter(items)
        pending: set[Future] = set()
        limit = 2 * self.workers
        for item in it:
            pending.add(self._pool.submit(fn, item))
            if len(pending) >= limit:
                break
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                nxt = next(it, _END)
                if nxt is not _END:
                    pending.add(self._pool.submit(fn, nxt))
                yield fut.result()


_END = object()
