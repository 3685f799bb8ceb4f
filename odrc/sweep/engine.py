"""Run a sweep: pick a backend, skip what the CSV already holds, write rows as runs finish.

Ctrl-C or SIGTERM stops the sweep: the rows written so far stay, the workers are ended and
:func:`run_sweep` returns with status ``interrupted``; ``resume=True`` later runs only what is
missing.
"""

from __future__ import annotations

import functools
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

from ..errors import ConfigError
from .grid import Grid
from .point import FINAL_STATUSES, run_point
from .results import ResultsFile

BACKENDS: tuple[str, ...] = ("local", "dask")


def make_backend(name: str, workers: int, address: str | None = None):
    """The backend object for ``name`` (a context manager with ``map_unordered``)."""
    if name == "local":
        if address:
            raise ConfigError(f"--address = {address!r}: only used with --backend dask")
        from .local import LocalBackend

        return LocalBackend(workers)
    if name == "dask":
        from .cluster import DaskBackend

        return DaskBackend(workers, address)
    raise ConfigError(f"--backend = {name!r}: expected one of {', '.join(BACKENDS)}")


class ProgressBar:
    """``[#####     ]  57/200  28 %  1.9 runs/min  ETA 1:15`` on a terminal; a line every
    ``interval_s`` otherwise (logs, CI)."""

    def __init__(self, total: int, stream: TextIO | None = None, enabled: bool = True,
                 interval_s: float = 10.0, skipped: int = 0) -> None:
        self.total, self.skipped = total, skipped
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.interval_s = interval_s
        self.start = time.monotonic()
        self.last = -float("inf")
        self.done_n = self.errors = 0

    def line(self) -> str:
        elapsed = time.monotonic() - self.start
        frac = self.done_n / self.total if self.total else 1.0
        rate = self.done_n / elapsed * 60 if elapsed > 0 else 0.0
        left = (self.total - self.done_n) / (self.done_n / elapsed) if self.done_n and elapsed > 0 else None
        eta = "--:--" if left is None else _clock(left)
        bar = "#" * int(24 * frac)
        extra = (f", {self.skipped} kept from before" if self.skipped else "") + \
                (f", {self.errors} errors" if self.errors else "")
        return (f"[{bar:<24}] {self.done_n:>5}/{self.total} {100 * frac:3.0f} %  {rate:6.1f} runs/min  "
                f"elapsed {_clock(elapsed)}  ETA {eta}{extra}")

    def update(self, row: dict) -> None:
        self.done_n += 1
        self.errors += row.get("status") == "error"
        if not self.enabled:
            return
        now = time.monotonic()
        if self.tty:
            self.stream.write("\r" + self.line() + " ")
            self.stream.flush()
        elif now - self.last >= self.interval_s or self.done_n == self.total:
            self.last = now
            self.stream.write(self.line() + "\n")
            self.stream.flush()

    def close(self) -> None:
        if self.enabled and self.tty:
            self.stream.write("\n")
            self.stream.flush()


def _clock(s: float) -> str:
    s = int(round(s))
    h, rem = divmod(s, 3600)
    return f"{h}:{rem // 60:02d}:{rem % 60:02d}" if h else f"{rem // 60}:{rem % 60:02d}"


@dataclass(frozen=True)
class SweepOutcome:
    """How a sweep ended: ``status`` completed | interrupted; counts of this invocation."""

    status: str
    csv_path: Path
    total: int
    skipped: int
    done: int
    errors: int
    wall_s: float
    backend: str
    workers: int

    @property
    def runs_per_minute(self) -> float:
        return 60.0 * self.done / self.wall_s if self.wall_s > 0 else float("nan")


def run_sweep(grid: Grid, base, out_csv: str | Path, *, backend: str = "local", workers: int = 1,
              address: str | None = None, resume: bool = False, overwrite: bool = False,
              retry_errors: bool = False, progress: bool = True, stream: TextIO | None = None,
              runners: dict | None = None) -> SweepOutcome:
    """Run every point of ``grid`` on ``base`` (a loaded Scenario) not yet in ``out_csv``.

    Each finished run is one row of ``out_csv`` (:data:`~odrc.sweep.point.COLUMNS`), written
    and flushed when it arrives.  See :class:`~odrc.sweep.results.ResultsFile` for
    ``resume``, ``overwrite`` and ``retry_errors``.  ``runners``: the external pilots by name
    (:func:`~odrc.sweep.point.run_point`).
    """
    from ..stop import Terminated, signals_raise

    specs = grid.specs()
    be = make_backend(backend, workers, address)
    t0 = time.monotonic()
    results = ResultsFile(out_csv, resume=resume, overwrite=overwrite, retry_errors=retry_errors)
    todo = [s for s in specs if s.run_id not in results.finished]
    bar = ProgressBar(len(todo), stream, progress, skipped=len(specs) - len(todo))
    status, done, errors = "completed", 0, 0
    try:
        with signals_raise():
            try:
                with be:
                    for row in be.map_unordered(functools.partial(run_point, base=base, runners=runners or None), todo):
                        if row.get("status") not in FINAL_STATUSES:
                            continue  # a worker's run was interrupted: not a result
                        results.append(row)
                        done += 1
                        errors += row.get("status") == "error"
                        bar.update(row)
            except (KeyboardInterrupt, Terminated):
                status = "interrupted"
    finally:
        results.close()
        bar.close()
    if status == "completed" and done < len(todo):
        status = "interrupted"
    return SweepOutcome(status, Path(out_csv), len(specs), len(specs) - len(todo), done, errors,
                        time.monotonic() - t0, be.name, be.workers)
