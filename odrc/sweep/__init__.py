"""Sea-state sweeps: a grid of runs over wave height and direction, current and seeds.

* :mod:`.grid` -- the grid (:class:`Grid`, :func:`parse_values`) and its runs (:class:`RunSpec`).
* :mod:`.point` -- :func:`run_point`, the per-run function every backend calls, and the CSV
  columns of its row.
* :mod:`.results` -- the CSV: rows appended and flushed as runs finish, read back for ``--resume``.
* :mod:`.local` -- the default backend, local processes (``concurrent.futures``).
* :mod:`.cluster` -- the Dask backend, a local or remote ``distributed`` cluster.
* :mod:`.engine` -- :func:`run_sweep`: backend + CSV + progress bar + interruption.
* :mod:`.plots` -- heat maps over (H1/3, wave direction) and the paired controller difference.
"""

from .grid import Grid, RunSpec, parse_values
from .point import COLUMNS, run_point
from .engine import SweepOutcome, run_sweep

__all__ = ["COLUMNS", "Grid", "RunSpec", "SweepOutcome", "parse_values", "run_point", "run_sweep"]
