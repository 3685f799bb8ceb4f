"""The record of a run: ``log.csv`` (flushed row by row), ``metrics.json`` and the figures.

Used by the in-process runner and by the MAVLink bridge alike, so that every run leaves the
same files.  The CSV is written and flushed one row at a time: a run stopped by Ctrl-C, a
signal or a numerical blow-up keeps every row it had logged, and :meth:`RunRecorder.close`
still writes the metrics and figures of that partial run with its ``status``.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .errors import ConfigError
from .metrics import tracking_metrics

#: Columns of ``log.csv``, SI units and radians.  ``v``, ``r`` are body-frame sway and yaw
#: rate relative to the water; ``psi_i`` is the integral of psi_e over the run (the state
#: x4 of (6) that index J uses, whatever a controller's own anti-windup integral did); ``rudder`` is the actual joint angle; ``current_u``,
#: ``current_v`` the current's components along the body x (forward) and y (starboard) axes;
#: ``current_n``, ``current_e`` the same current in the NED frame; ``z`` the depth (m, down).
LOG_COLUMNS: tuple[str, ...] = ("t", "x", "y", "z", "roll", "pitch", "psi", "psi_ref", "psi_e", "psi_i",
                                "u", "v", "r", "rudder_cmd", "rudder", "wave_d", "current_u", "current_v",
                                "current_n", "current_e")

STATUSES = ("completed", "interrupted", "diverged", "error")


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
    """Writes one run's outputs into ``out_dir``.

    Parameters
    ----------
    out_dir : path
        Created if missing.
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

    def __init__(self, out_dir: str | Path, *, Q: np.ndarray, R: float, rudder_limit_rad: float,
                 physics_dt_s: float, extra_columns: Sequence[str] = (), title: str = "") -> None:
        self.out_dir = Path(out_dir)
        try:
            self.out_dir.mkdir(parents=True, exist_ok=True)
            self._file = open(self.out_dir / "log.csv", "w", newline="", encoding="utf-8")
        except OSError as exc:
            raise ConfigError(f"out = {str(out_dir)!r}: cannot write the run's files there ({exc.strerror})") from None
        self.Q = np.asarray(Q, float)
        self.R = float(R)
        self.rudder_limit_rad = float(rudder_limit_rad)
        self.physics_dt_s = float(physics_dt_s)
        self.columns = LOG_COLUMNS + tuple(extra_columns)
        self.title = title
        self._rows: list[list[float]] = []
        self._csv = csv.writer(self._file)
        self._csv.writerow(self.columns)
        self._file.flush()
        self.metrics: dict[str, Any] | None = None

    @property
    def log_path(self) -> Path:
        return self.out_dir / "log.csv"

    @property
    def rows(self) -> int:
        return len(self._rows)

    def record(self, meas: Any, *, psi_ref: float, psi_i: float, rudder_cmd: float,
               extra: dict[str, float] | None = None) -> None:
        """Log one control period from a plant measurement (``odrc.plant.Measurement``)."""
        psi = meas.psi
        c, s = math.cos(psi), math.sin(psi)
        cn, ce = meas.current_n, meas.current_e
        row = [meas.t, meas.x, meas.y, meas.z, meas.roll, meas.pitch, psi, psi_ref, wrap_to_pi(psi_ref - psi),
               psi_i, meas.u, meas.v, meas.r, rudder_cmd, meas.rudder, meas.wave_d,
               c * cn + s * ce, -s * cn + c * ce, cn, ce]
        if len(self.columns) > len(LOG_COLUMNS):
            extra = extra or {}
            row.extend(float(extra.get(k, float("nan"))) for k in self.columns[len(LOG_COLUMNS):])
        self._rows.append(row)
        self._csv.writerow([repr(float(v)) for v in row])
        self._file.flush()

    def columns_as_arrays(self) -> dict[str, np.ndarray]:
        """The log so far as ``{column: array}``."""
        a = np.asarray(self._rows, float).reshape(-1, len(self.columns))
        return {k: a[:, i] for i, k in enumerate(self.columns)}

    def close(self, *, status: str = "completed", extra_metrics: dict[str, Any] | None = None,
              plots: bool = True) -> dict[str, Any]:
        """Close the log, write ``metrics.json`` (and the figures) and return the metrics.

        Safe to call more than once; the first call's result is kept.
        """
        if self.metrics is not None:
            return self.metrics
        if status not in STATUSES:
            raise ValueError(f"status = {status!r}: expected one of {', '.join(STATUSES)}")
        self._file.close()
        log = self.columns_as_arrays()
        metrics: dict[str, Any] = dict(tracking_metrics(log, self.Q, self.R, self.rudder_limit_rad))
        metrics.update({"status": status, "rows": self.rows, "physics_dt_s": self.physics_dt_s})
        metrics.update(extra_metrics or {})
        metrics = _jsonable(metrics)
        with open(self.out_dir / "metrics.json", "w", encoding="utf-8") as fh:
            json.dump(metrics, fh, indent=2, sort_keys=True)
            fh.write("\n")
        if plots and self.rows >= 2:
            from .plots import run_figures

            run_figures(log, self.out_dir, self.title)
        self.metrics = metrics
        return metrics

    def __enter__(self) -> "RunRecorder":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if self.metrics is None:
            status = "completed" if exc_type is None else (
                "interrupted" if issubclass(exc_type, KeyboardInterrupt) else "error")
            self.close(status=status, plots=exc_type is None or issubclass(exc_type, KeyboardInterrupt))


def read_log(path: str | Path) -> dict[str, np.ndarray]:
    """Read a ``log.csv`` back as ``{column: array}``."""
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        header = next(reader)
        rows = [[float(v) for v in row] for row in reader if row]
    a = np.asarray(rows, float).reshape(-1, len(header))
    return {k: a[:, i] for i, k in enumerate(header)}
