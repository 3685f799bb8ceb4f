"""The default sweep backend: local worker processes (:func:`odrc.process_pool.process_pool`).

Ctrl-C or SIGTERM ends the workers at once; only the parent decides what to do with the rows
written so far.
"""

from __future__ import annotations

from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any, Callable, Iterable, Iterator

from ..process_pool import process_pool

#: The per-run module the workers need besides the run loop.
PRELOAD = ("odrc.sweep.point",)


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
        self._cm = process_pool(self.workers, PRELOAD)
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
