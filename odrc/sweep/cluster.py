"""The cluster backend: the same per-run function on a Dask ``distributed`` cluster.

``DaskBackend(workers)`` starts a local cluster of ``workers`` single-threaded worker
processes (MuJoCo and the controllers hold the GIL, so one thread per process);
``DaskBackend(address="tcp://scheduler:8786")`` connects to a running scheduler instead and
uses whatever workers it has.  Every worker must be able to import the same odrc (and the
same numpy, scipy and MuJoCo) as the machine that submits: tasks are pickled by reference
to :func:`odrc.sweep.point.run_point`.

Needs ``pip install "dask[distributed]"``; imported only when this backend is chosen.
"""

from __future__ import annotations

import logging
from typing import Any, Callable, Iterable, Iterator

from ..errors import ConfigError

_INSTALL = 'pip install "dask[distributed]"'


def _distributed():
    try:
        import distributed
    except ImportError:
        raise ConfigError(f"--backend dask: the dask.distributed package is not installed; expected it "
                          f"installed ({_INSTALL})") from None
    return distributed


class DaskBackend:
    """Tasks on a Dask cluster: a new local one, or an existing one at ``address``.

    Parameters
    ----------
    workers : int
        Worker processes of the local cluster (ignored with ``address``).
    address : str, optional
        Scheduler address, e.g. ``tcp://10.0.0.5:8786``.
    timeout_s : float
        How long to wait for the scheduler.
    """

    name = "dask"

    def __init__(self, workers: int = 1, address: str | None = None, timeout_s: float = 30.0) -> None:
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ConfigError(f"--workers = {workers!r}: expected an integer >= 1")
        self.workers = workers
        self.address = address
        self.timeout_s = timeout_s
        self.cluster = None
        self.client = None
        self._futures: list = []

    def __enter__(self) -> "DaskBackend":
        distributed = _distributed()
        if self.address:
            try:
                self.client = distributed.Client(self.address, timeout=f"{self.timeout_s}s")
            except (OSError, TimeoutError) as exc:
                raise ConfigError(f"--address = {self.address!r}: cannot reach a Dask scheduler there "
                                  f"({type(exc).__name__}: {exc})".splitlines()[0]) from None
            self.workers = max(1, sum(self.client.nthreads().values()))
        else:
            self.cluster = distributed.LocalCluster(n_workers=self.workers, threads_per_worker=1, processes=True,
                                                    dashboard_address=None, silence_logs=logging.ERROR)
            self.client = distributed.Client(self.cluster)
        return self

    def __exit__(self, *exc) -> bool:
        try:
            if self.client is not None and self._futures:
                self.client.cancel(self._futures)
        finally:
            if self.client is not None:
                self.client.close()
            if self.cluster is not None:
                self.cluster.close()
        return False

    def map_unordered(self, fn: Callable[[Any], Any], items: Iterable[Any]) -> Iterator[Any]:
        """Results of ``fn(item)`` in the order they finish; all items are submitted at once."""
        distributed = _distributed()
        items = list(items)
        if not items:
            return
        self._futures = self.client.map(fn, items, pure=False)
        for fut in distributed.as_completed(self._futures):
            yield fut.result()
            fut.release()
