"""The record of a run: ``log.csv`` (flushed row by row), ``metrics.json`` and the figures.

Used by every run (:func:`odrc.run_loop.run_loop`), so that every run leaves the same files.
The CSV is written and flushed one row at a time: a run stopped by Ctrl-C, a signal or a
numerical blow-up keeps every row it had logged, and :meth:`RunRecorder.close` still writes
the metrics and figures of that partial run with its ``status``.

Memory does not grow with the run: no row is kept.  At :meth:`RunRecorder.close` the metrics
are computed from the columns they need, read back from ``log.csv`` (each value is written
as ``repr(float)``, which reads back to the same bits, so the metrics are those of the
values logged), and the figures are drawn from the log in chunks (:mod:`odrc.plots`).

In memory (``out_dir=None``: :func:`odrc.simulate`, the Gymnasium environment) no file is
written: the rows are kept in a float64 array that grows by doubling, holding the values
themselves (``float(v)``, which is what ``repr(float(v))`` reads back to), and
:meth:`RunRecorder.close` computes the same metrics (:func:`odrc.metrics.tracking_metrics`)
from them.
"""

from __future__ import annotations

import csv
import json
import math
from itertools import islice
from pathlib import Path
from typing import Any, Iterator, Sequence

import numpy as np

from .errors import ConfigError
from .metrics import METRIC_COLUMNS, tracking_metrics

#: Columns of ``log.csv``, SI units and radians.  ``v``, ``r`` are body-frame sway and yaw
#: rate relative to the water; ``psi_i`` is the integral of psi_e over the run (the state
#: x4 of (6) that index J uses, whatever a controller's own anti-windup integral did); ``rudder`` is the actual joint angle; ``current_u``,
#: ``current_v`` the current's components along the body x (forward) and y (starboard) axes;
#: ``current_n``, ``current_e`` the same current in the NED frame; ``z`` the depth (m, down);
#: ``w``, ``p``, ``q`` the heave speed relative to the water (m/s, down), roll and pitch rates
#: (rad/s, FRD): with six degrees of freedom they carry the wave-induced heave, roll and pitch.
LOG_COLUMNS: tuple[str, ...] = ("t", "x", "y", "z", "roll", "pitch", "psi", "psi_ref", "psi_e", "psi_i",
                                "u", "v", "r", "rudder_cmd", "rudder", "wave_d", "current_u", "current_v",
                                "current_n", "current_e", "w", "p", "q")

STATUSES = ("completed", "interrupted", "diverged", "error")
#: Rows parsed at a time when a log is read back (a few MB of text).
CHUNK_ROWS = 8192


def wrap_to_pi(a: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _jsonable(v: Any) -> Any:
    if isinstance(v, (np.floating, float)):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple, np.ndarray)):
        return [_jsonable(x) for x in v]
    return v


class RunRecorder:
    """Writes one run's outputs into ``out_dir``, or keeps its rows in memory.

    Parameters
    ----------
    out_dir : path or None
        Created if missing.  None: nothing is written; the rows stay in memory
        (:meth:`columns_as_arrays`) and :meth:`close` returns the metrics alone.
    Q, R : weights of index (16) for the ``J`` metric.
    rudder_limit_rad : float
        For ``saturated_fraction``.
    physics_dt_s : float
        Recorded in ``metrics.json``.
    extra_columns : sequence of str
        Columns logged after :data:`LOG_COLUMNS` (pass them in ``record(extra=...)``).
    title : str
        Figure titles.
    """

    #: Rows a recorder in memory holds before it first grows (:meth:`reserve` sizes it).
    INITIAL_ROWS = 1024

    def __init__(self, out_dir: str | Path | None, *, Q: np.ndarray, R: float, rudder_limit_rad: float,
                 physics_dt_s: float, extra_columns: Sequence[str] = (), title: str = "") -> None:
        self.columns = LOG_COLUMNS + tuple(extra_columns)
        self.out_dir = None if out_dir is None else Path(out_dir)
        self._file: Any = None
        self._buf: np.ndarray | None = None
        if self.out_dir is None:
            self._buf = np.empty((self.INITIAL_ROWS, len(self.columns)))
        else:
            try:
                self.out_dir.mkdir(parents=True, exist_ok=True)
                self._file = open(self.out_dir / "log.csv", "w", newline="", encoding="utf-8")
            except OSError as exc:
                raise ConfigError(f"out = {str(out_dir)!r}: cannot write the run's files there "
                                  f"({exc.strerror})") from None
        self.Q = np.asarray(Q, float)
        self.R = float(R)
        self.rudder_limit_rad = float(rudder_limit_rad)
        self.physics_dt_s = float(physics_dt_s)
        self.title = title
        self._rows = 0
        if self._file is not None:
            self._csv = csv.writer(self._file)
            self._csv.writerow(self.columns)
            self._file.flush()
        self.metrics: dict[str, Any] | None = None

    @property
    def in_memory(self) -> bool:
        """The rows are kept in memory and no file is written (``out_dir=None``)."""
        return self._buf is not None

    @property
    def log_path(self) -> Path | None:
        """``out_dir / "log.csv"``; None in memory."""
        return None if self.out_dir is None else self.out_dir / "log.csv"

    @property
    def rows(self) -> int:
        return self._rows

    def reserve(self, rows: int) -> None:
        """Room for ``rows`` rows in all (in memory; nothing to do for a file): a run that
        knows its length allocates once."""
        buf = self._buf
        if buf is not None and rows > buf.shape[0]:
            grown = np.empty((int(rows), buf.shape[1]))
            grown[:self._rows] = buf[:self._rows]
            self._buf = grown

    def record(self, meas: Any, *, psi_ref: float, psi_i: float, rudder_cmd: float,
               extra: dict[str, float] | None = None) -> None:
        """Log one control period from a plant measurement (``odrc.plant.Measurement``)."""
        psi = meas.psi
        c, s = math.cos(psi), math.sin(psi)
        cn, ce = meas.current_n, meas.current_e
        row = [meas.t, meas.x, meas.y, meas.z, meas.roll, meas.pitch, psi, psi_ref, wrap_to_pi(psi_ref - psi),
               psi_i, meas.u, meas.v, meas.r, rudder_cmd, meas.rudder, meas.wave_d,
               c * cn + s * ce, -s * cn + c * ce, cn, ce, meas.w, meas.p, meas.q]
        if len(self.columns) > len(LOG_COLUMNS):
            extra = extra or {}
            row.extend(float(extra.get(k, float("nan"))) for k in self.columns[len(LOG_COLUMNS):])
        buf = self._buf
        if buf is not None:
            if self._rows == buf.shape[0]:
                self.reserve(2 * buf.shape[0])
                buf = self._buf
            # float(v): the float64 that the CSV's repr(float(v)) reads back to
            buf[self._rows] = [float(v) for v in row]
        else:
            self._csv.writerow([repr(float(v)) for v in row])
            self._file.flush()
        self._rows += 1

    def columns_as_arrays(self, columns: Sequence[str] | None = None) -> dict[str, np.ndarray]:
        """The log so far as ``{column: array}`` (default every column): read back from
        ``log.csv``, or copies of the rows in memory.

        Raises
        ------
        ValueError
            A column the log does not have.
        """
        names = self.columns if columns is None else columns
        if self._buf is not None:
            missing = [c for c in names if c not in self.columns]
            if missing:
                raise ValueError(f"no column {', '.join(missing)} (the log has {', '.join(self.columns)})")
            rows = self._buf[:self._rows]
            return {c: rows[:, self.columns.index(c)].copy() for c in names}
        if not self._file.closed:
            self._file.flush()
        return read_columns(self.log_path, names, rows=self._rows)

    def close(self, *, status: str = "completed", extra_metrics: dict[str, Any] | None = None,
              plots: bool = True) -> dict[str, Any]:
        """Close the log, write ``metrics.json`` (and the figures) and return the metrics.

        In memory, the metrics are computed alike and nothing is written (no figures either).
        Safe to call more than once; the first call's result is kept.
        """
        if self.metrics is not None:
            return self.metrics
        if status not in STATUSES:
            raise ValueError(f"status = {status!r}: expected one of {', '.join(STATUSES)}")
        if self._file is not None:
            self._file.close()
        log = self.columns_as_arrays(METRIC_COLUMNS)
        metrics: dict[str, Any] = dict(tracking_metrics(log, self.Q, self.R, self.rudder_limit_rad))
        del log                                   # before the figures read the log again
        metrics.update({"status": status, "rows": self.rows, "physics_dt_s": self.physics_dt_s})
        metrics.update(extra_metrics or {})
        metrics = _jsonable(metrics)
        if self.out_dir is None:                  # in memory: the metrics, no file
            self.metrics = metrics
            return metrics
        with open(self.out_dir / "metrics.json", "w", encoding="utf-8") as fh:
            json.dump(metrics, fh, indent=2, sort_keys=True)
            fh.write("\n")
        if plots and self.rows >= 2:
            from .plots import FIGURE_COLUMNS, figures_from_chunks

            figures_from_chunks(iter_log_chunks(self.log_path, FIGURE_COLUMNS), self.rows, self.out_dir, self.title)
        self.metrics = metrics
        return metrics

    def __enter__(self) -> "RunRecorder":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if self.metrics is None:
            status = "completed" if exc_type is None else (
                "interrupted" if issubclass(exc_type, KeyboardInterrupt) else "error")
            self.close(status=status, plots=exc_type is None or issubclass(exc_type, KeyboardInterrupt))


def iter_log_chunks(path: str | Path, columns: Sequence[str] | None = None,
                    chunk_rows: int = CHUNK_ROWS) -> Iterator[dict[str, np.ndarray]]:
    """A ``log.csv`` as successive ``{column: array}`` chunks of at most ``chunk_rows`` rows.

    Raises
    ------
    ValueError
        A column missing from the log.
    """
    with open(path, newline="", encoding="utf-8") as fh:
        header = next(csv.reader([fh.readline()]), [])
        names = list(header) if columns is None else list(columns)
        missing = [c for c in names if c not in header]
        if missing:
            raise ValueError(f"{path}: no column {', '.join(missing)} (the log has {', '.join(header)})")
        idx = [header.index(c) for c in names]
        while True:
            lines = [ln for ln in islice(fh, chunk_rows) if ln.strip()]
            if not lines:
                return
            # numpy's parser reads repr(float) text back to the same bits
            a = np.loadtxt(lines, delimiter=",", usecols=idx, ndmin=2, dtype=float, comments=None)
            yield {c: a[:, j].copy() for j, c in enumerate(names)}


def read_columns(path: str | Path, columns: Sequence[str], rows: int | None = None) -> dict[str, np.ndarray]:
    """Columns of a ``log.csv`` as contiguous arrays.

    ``rows``, the number of rows expected, sizes the arrays up front (one copy in memory
    instead of the chunks and their concatenation); the result holds the rows the file has.
    """
    if not columns:
        return {}
    chunks = iter_log_chunks(path, columns)
    if rows is None:
        parts: dict[str, list[np.ndarray]] = {c: [] for c in columns}
        for chunk in chunks:
            for c in columns:
                parts[c].append(chunk[c])
        return {c: np.concatenate(v) if v else np.empty(0) for c, v in parts.items()}
    log = {c: np.empty(rows) for c in columns}
    n = 0
    for chunk in chunks:
        m = chunk[columns[0]].size
        for c in columns:
            if n + m > log[c].size:                  # more rows than expected: grow
                log[c] = np.concatenate([log[c][:n], chunk[c]])
            else:
                log[c][n:n + m] = chunk[c]
        n += m
    return {c: a[:n] for c, a in log.items()}


def read_log(path: str | Path) -> dict[str, np.ndarray]:
    """Read a ``log.csv`` back as ``{column: array}``."""
    with open(path, newline="", encoding="utf-8") as fh:
        header = next(csv.reader([fh.readline()]), [])
    return read_columns(path, header)
