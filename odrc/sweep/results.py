"""The sweep's CSV: one row per finished run, appended and flushed as it arrives.

A sweep stopped at any moment keeps every row it had written.  ``--resume`` reads the file
back, keeps the rows of finished runs (status in :data:`~odrc.sweep.point.FINAL_STATUSES`),
drops anything else (a line cut short by a kill, a duplicate, optionally the ``error`` rows
to retry them) by rewriting the file atomically, and the sweep skips the runs it kept.
Floats are written with ``repr``, so they read back bit for bit.
"""

from __future__ import annotations

import csv
import math
import os
from pathlib import Path
from typing import Any, Iterable

from ..errors import ConfigError
from .point import COLUMNS, FINAL_STATUSES

_INT_COLUMNS = ("seed", "steps", "rows", "controller_replans", "controller_safeguard_events")
_TEXT_COLUMNS = ("run_id", "scenario", "controller", "status", "message", "extra")


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ""
    return str(v)


def _parse(col: str, text: str) -> Any:
    if col in _TEXT_COLUMNS:
        return text
    if text == "":
        return None
    if col in _INT_COLUMNS:
        try:
            return int(text)
        except ValueError:
            return float(text)
    return float(text)


def _scan(path: Path) -> tuple[list[str] | None, list[list[str]], int]:
    """Header, well-formed rows of finished runs (first of duplicates), and how many were dropped."""
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        header = next(reader, None)
        kept, seen, dropped = [], set(), 0
        status_i = COLUMNS.index("status")
        for row in reader:
            if len(row) != len(COLUMNS) or not row[0] or row[status_i] not in FINAL_STATUSES or row[0] in seen:
                dropped += 1
                continue
            seen.add(row[0])
            kept.append(row)
    return header, kept, dropped


def read_rows(path: str | Path) -> list[dict[str, Any]]:
    """The finished rows of a sweep CSV as dicts with typed values (None for empty cells)."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: no such file; expected a sweep CSV")
    header, rows, _ = _scan(path)
    if header != list(COLUMNS):
        raise ConfigError(f"{path}: the header is not a sweep CSV's; expected columns {', '.join(COLUMNS)}")
    return [{c: _parse(c, v) for c, v in zip(COLUMNS, r)} for r in rows]


class ResultsFile:
    """Append-only CSV of a sweep.

    Parameters
    ----------
    path : path
    resume : bool
        Keep the finished rows of an existing file (see the module docstring).
    overwrite : bool
        Start afresh over an existing file.  Without ``resume`` or ``overwrite`` an existing
        non-empty file is refused (:class:`ConfigError`), so that no results are lost.
    retry_errors : bool
        With ``resume``: drop the ``error`` rows so that those runs are tried again.
    """

    def __init__(self, path: str | Path, *, resume: bool = False, overwrite: bool = False,
                 retry_errors: bool = False) -> None:
        self.path = Path(path)
        self.finished: set[str] = set()
        self.dropped = 0
        exists = self.path.is_file() and self.path.stat().st_size > 0
        if exists and not (resume or overwrite):
            raise ConfigError(f"--out = {str(self.path)!r}: the file exists; expected --resume to continue it "
                              f"or --overwrite to start again")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if exists and resume:
            header, rows, dropped = _scan(self.path)
            if header != list(COLUMNS):
                raise ConfigError(f"--resume: {self.path} has columns {', '.join(header or [])}; expected a sweep "
                                  f"CSV with columns {', '.join(COLUMNS)}")
            if retry_errors:
                n = len(rows)
                rows = [r for r in rows if r[COLUMNS.index("status")] != "error"]
                dropped += n - len(rows)
            self.dropped = dropped
            if dropped:
                self._rewrite(rows)
            self.finished = {r[0] for r in rows}
            self._fh = open(self.path, "a", newline="", encoding="utf-8")
            self._csv = csv.writer(self._fh)
        else:
            self._fh = open(self.path, "w", newline="", encoding="utf-8")
            self._csv = csv.writer(self._fh)
            self._csv.writerow(COLUMNS)
            self._fh.flush()

    def _rewrite(self, rows: Iterable[list[str]]) -> None:
        tmp = self.path.with_name(self.path.name + ".tmp")
        with open(tmp, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(COLUMNS)
            w.writerows(rows)
            fh.flush()
            os.fsync(fh.fileno())
        tmp.replace(self.path)

    def append(self, row: dict[str, Any]) -> None:
        """Write one row and flush it to the operating system."""
        self._csv.writerow([_cell(row.get(c)) for c in COLUMNS])
        self._fh.flush()
        self.finished.add(row["run_id"])

    def close(self) -> None:
        if not self._fh.closed:
            self._fh.flush()
            self._fh.close()

    def __enter__(self) -> "ResultsFile":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
