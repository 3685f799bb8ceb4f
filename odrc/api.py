"""The Python API: run a scenario with any controller and get its metrics and log as arrays.

>>> import odrc
>>> result = odrc.simulate("paper", "lqr", duration_s=20.0, seed=1)     # doctest: +SKIP
>>> result.metrics["J"], result["psi_e"].max()                          # doctest: +SKIP

The run is the one ``odrc run`` makes (:func:`odrc.runner.run_scenario`, the one run loop):
same plant, sea, seeds, controller construction, metrics.  Nothing is written unless
``out_dir`` is given.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ConfigError, check_range

__all__ = ["Simulation", "simulate"]


@dataclass(frozen=True)
class Simulation:
    """What :func:`simulate` returns.

    Attributes
    ----------
    metrics : dict
        What ``metrics.json`` holds (J, rms_psi_e, rudder_clipped_steps, status, ...).
    columns : dict of str to ndarray
        Every logged column (:data:`odrc.recorder.LOG_COLUMNS` and the source's extra ones),
        one float64 array each, SI units and radians.  ``result["psi_e"]`` is
        ``result.columns["psi_e"]``.
    status : str
        ``completed``, ``interrupted``, ``diverged`` or ``error`` (the controller raised or
        returned NaN / inf; ``message`` says what).
    message : str
    out_dir : Path or None
        Where the files went (``out_dir`` given), else None.
    """

    metrics: dict
    columns: dict[str, np.ndarray]
    status: str
    message: str = ""
    out_dir: Path | None = None

    def __getitem__(self, column: str) -> np.ndarray:
        try:
            return self.columns[column]
        except KeyError:
            raise KeyError(f"{column!r}: no such column; the log has {', '.join(self.columns)}") from None


def simulate(scenario: Any, controller: Any = None, *, duration_s: float | None = None, seed: int | None = None,
             out_dir: str | Path | None = None, options: dict | None = None, plots: bool = True,
             progress: bool | None = False) -> Simulation:
    """Run ``scenario`` with ``controller`` headless.

    Parameters
    ----------
    scenario : str, path or Scenario
        A shipped scenario's name, a TOML file, or a loaded :class:`odrc.scenario.Scenario`.
    controller : str or object, optional
        A controller name (``odrc controllers`` lists them; ``MODULE:ATTR`` too), a Controller
        class, a builder returning a Controller, or a Controller instance (reset before the
        run).  Default: the scenario's ``run.controller``.  What a class or builder is given
        is in :data:`odrc.controllers.plugins.GIVEN_ARGUMENTS`.
    duration_s : float, optional
        Simulated seconds; default the scenario's ``run.duration_s``.
    seed : int, optional
        Run seed (waves, current, sensors); equal seeds give bit-identical runs.
    out_dir : path, optional
        Also write ``log.csv``, ``metrics.json`` (and the figures, with ``plots``) there.
        Default: write nothing.
    options : dict, optional
        The controller's options (keyword arguments); default the scenario's ``[controller]``
        table for it.
    plots : bool
        With ``out_dir``: draw the figures.
    progress : bool or None
        Show the progress meter (None: only for long runs).

    Returns
    -------
    Simulation

    Raises
    ------
    ConfigError
        A bad scenario, duration, seed, controller or option (one line naming it).
    """
    from .recorder import read_log
    from .runner import run_scenario
    from .scenario import Scenario, load_scenario

    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    if duration_s is not None:
        check_range("duration_s", duration_s, 0.0, None, low_open=True)
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0):
        raise ConfigError(f"seed = {seed!r}: expected an integer >= 0")
    in_memory = out_dir is None
    res = run_scenario(sc, controller=controller, duration_s=duration_s, seed=None if seed is None else int(seed),
                       out_dir=out_dir, plots=plots and not in_memory, progress=progress,
                       controller_options=options, in_memory=in_memory)
    columns = res.columns if in_memory else read_log(Path(out_dir) / "log.csv")
    return Simulation(dict(res.metrics), dict(columns), res.status, res.message, None if in_memory else Path(out_dir))
