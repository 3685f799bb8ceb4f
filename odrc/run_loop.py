"""The one run loop: a plant, a *rudder source* and a recorder, for every kind of run.

"Who computes the rudder" is a part (:class:`RudderSource`): an in-process controller
(:class:`odrc.runner.ControllerSource`) or a peer on a link (:class:`hil.bridge.HilBridge`,
PX4's simulator protocol; ArduPilot's JSON protocol plugs in the same way).  The loop owns
what every run shares: the plant, ``log.csv`` / ``metrics.json`` / the figures
(:class:`odrc.recorder.RunRecorder`), the heading-error integral that index J uses, the
blow-up check, the progress meter, Ctrl-C / SIGTERM and how the run ended.

One exchange k (simulated time k x ``Cadence.exchange_dt_s``):

1. stop cleanly if a stop was asked for (between two complete rows);
2. read the plant's measurement and check it (:func:`check_state`);
3. ask the source for the rudder (:meth:`RudderSource.exchange`; the last exchange only
   reports, the plant is not stepped after it);
4. every ``Cadence.log_every`` exchanges, and at the last one, log a row;
5. step the plant ``Cadence.steps_per_exchange`` physics steps with that rudder.

Whatever ends the run (its end, a stop, a blow-up, an error), the log up to that moment,
the metrics and the figures are kept.
"""

from __future__ import annotations

import math
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, Protocol, TextIO

from .errors import SimulationError
from .recorder import RunRecorder
from .stop import Stopped, StopRequest

#: A state beyond these bounds is a blow-up: |v| (m/s), |r| (rad/s), depth (m).
RUNAWAY_SWAY_M_S = 50.0
RUNAWAY_YAW_RATE_RAD_S = 10.0
#: Runs expected to take longer than this (s of wall time) show progress.
PROGRESS_AFTER_S = 3.0


@dataclass(frozen=True)
class RunSetup:
    """Everything a run builds from its scenario before the loop starts (:func:`odrc.runner.prepare_run`)."""

    duration_s: float
    seeds: dict
    sea: Any
    design: Any
    plant: Any
    control_dt_s: float
    reference: Any


@dataclass(frozen=True)
class RunResult:
    """What a run leaves: the output folder, the metrics and how it ended."""

    out_dir: Path
    metrics: dict
    status: str
    message: str = ""

    @property
    def log_path(self) -> Path:
        return self.out_dir / "log.csv"


@dataclass(frozen=True)
class Cadence:
    """How a rudder source meets the plant.

    Attributes
    ----------
    exchange_dt_s : float
        Simulated time between two exchanges (s); the run has ``round(duration / exchange_dt_s)``
        exchanges after exchange 0.
    steps_per_exchange : int
        Physics steps the plant advances with each rudder (``exchange_dt_s / physics_dt``).
    log_every : int
        A log row every this many exchanges (and at the last one).
    """

    exchange_dt_s: float
    steps_per_exchange: int
    log_every: int = 1


class RudderSource(Protocol):
    """Who computes the rudder; the loop calls, in order:

    ``prepare`` once the plant exists (before any file is written, so bad input leaves
    nothing behind), ``start`` inside the run (a peer is waited for here; the run's wall
    time starts after it), ``exchange`` once per exchange and ``row`` for each logged one,
    then ``metrics`` and ``finish`` however the run ended.

    Optional: ``warmup(plant, stop) -> float``, for a firmware that needs simulated time
    before it steers (ArduPilot's EKF, arming).  The loop calls it after ``start``; it steps
    the plant in lockstep and returns the simulated seconds it took (its own metrics report
    them).  The loop then resets the plant (:meth:`odrc.plant.Plant.reset`), so the
    scenario's t = 0 and its metrics begin with the firmware already steering.
    """

    #: Columns logged after :data:`odrc.recorder.LOG_COLUMNS`.
    extra_columns: tuple[str, ...]
    #: Exceptions that end the run with status ``error`` without propagating.
    swallowed: tuple[type[BaseException], ...]

    def prepare(self, plant: Any, setup: RunSetup) -> Cadence:
        """Build what needs the plant (a controller, a bound port); returns the cadence."""

    def start(self, out_dir: Path, stop: StopRequest) -> Cadence | None:
        """Start the exchanges (open a link's files, wait for a peer, checking ``stop``).

        May return a new cadence, for a peer that states its rate only once connected."""

    def exchange(self, meas: Any, k: int, last: bool) -> float:
        """The rudder command (rad) for exchange ``k`` from the measurement ``meas`` (the
        state after the previous exchange); on the ``last`` one the plant is not stepped
        again and the value is only logged."""

    def row(self, meas: Any) -> tuple[float, dict[str, float]]:
        """What a logged row adds to the plant's state: psi_ref (rad) and the extra columns."""

    def metrics(self, wall_s: float) -> dict[str, Any]:
        """Entries of ``metrics.json`` of this source (``wall_s``: the run's wall time)."""

    def finish(self, status: str, message: str) -> None:
        """Release everything (links, files) and say how it ended; safe after a failed ``prepare``."""


class RunOutcome:
    """How a run ended, set by :meth:`catching` around the loop; read in the ``finally``.

    Stops (Ctrl-C, SIGTERM) and blow-ups end the run with status ``interrupted`` or
    ``diverged`` and are swallowed; any other exception sets ``error`` and propagates, so the
    caller's ``finally`` still writes the metrics of the partial run.
    """

    def __init__(self) -> None:
        self.status, self.message = "completed", ""

    @contextmanager
    def catching(self, *swallowed: type[BaseException]) -> Iterator["RunOutcome"]:
        """``swallowed``: further exception types that end the run with status ``error``."""
        try:
            yield self
        except (Stopped, KeyboardInterrupt) as exc:
            self.status = "interrupted"
            self.message = f"stopped by {'Ctrl-C' if isinstance(exc, KeyboardInterrupt) else exc}"
        except SimulationError as exc:
            self.status, self.message = "diverged", str(exc)
        except swallowed as exc:
            self.status, self.message = "error", str(exc)
        except Exception as exc:
            self.status, self.message = "error", f"{type(exc).__name__}: {exc}"
            raise


class ErrorIntegral:
    """The true integral of the heading error, psi_I = int psi_e dt (trapezoid), for the log.

    psi_e is wrapped to [-pi, pi); each step integrates its continuous continuation across
    +-pi.  Controllers keep their own (anti-windup) integrals; this one is the state x4 of (6)
    that index J (16) is evaluated on, the same whatever the controller.
    """

    def __init__(self) -> None:
        self.value = 0.0
        self._last: tuple[float, float] | None = None

    def update(self, t: float, psi_e: float) -> float:
        if self._last is not None:
            e0, t0 = self._last
            self.value += 0.5 * (2.0 * e0 + math.remainder(psi_e - e0, 2.0 * math.pi)) * (t - t0)
        self._last = (psi_e, t)
        return self.value


def check_state(meas: Any) -> None:
    """Raise :class:`SimulationError` on NaN or a runaway state."""
    vals = (meas.psi, meas.v, meas.r, meas.x, meas.y, meas.z, meas.rudder)
    if not all(math.isfinite(v) for v in vals):
        raise SimulationError(f"non-finite state at t = {meas.t:.3f} s (v = {meas.v}, r = {meas.r})")
    if abs(meas.v) > RUNAWAY_SWAY_M_S or abs(meas.r) > RUNAWAY_YAW_RATE_RAD_S:
        raise SimulationError(f"runaway state at t = {meas.t:.3f} s: |v| = {abs(meas.v):.3g} m/s "
                              f"(limit {RUNAWAY_SWAY_M_S:g}), |r| = {abs(meas.r):.3g} rad/s "
                              f"(limit {RUNAWAY_YAW_RATE_RAD_S:g})")


class Progress:
    """A one-line progress meter on a terminal stream, shown only for runs that take a while."""

    def __init__(self, total_s: float, stream: TextIO | None, enabled: bool | None) -> None:
        self.total = total_s
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.shown = False
        self.restart()

    def restart(self) -> None:
        """Count the wall time from now (after a wait for a peer, for instance)."""
        self.start = self.last = time.monotonic()

    def update(self, sim_t: float) -> None:
        now = time.monotonic()
        if self.enabled is False or now - self.last < 0.5:
            return
        elapsed = now - self.start
        if self.enabled is None and sim_t > 0:
            expected = elapsed * self.total / sim_t
            if expected < PROGRESS_AFTER_S:
                return
        self.last = now
        frac = min(1.0, sim_t / self.total)
        eta = elapsed * (1 - frac) / frac if frac > 0 else float("nan")
        bar = "#" * int(30 * frac)
        self.stream.write(f"\r  [{bar:<30}] {100 * frac:5.1f}%  t = {sim_t:7.1f} s  ETA {eta:5.1f} s ")
        self.stream.flush()
        self.shown = True

    def done(self) -> None:
        if self.shown:
            self.stream.write("\n")
            self.stream.flush()


def run_metrics(setup: RunSetup, sim_s: float, wall_s: float, **labels: Any) -> dict:
    """The run-level entries of ``metrics.json``: time, steps, rates and the given labels."""
    dt = setup.plant.physics_dt_s
    return {"sim_s": sim_s, "wall_s": wall_s, "steps": int(round(sim_s / dt)), "control_dt_s": setup.control_dt_s,
            "rtf": sim_s / wall_s if wall_s > 0 else None, **labels}


def run_loop(setup: RunSetup, source: RudderSource, *, out_dir: Path, title: str, labels: dict[str, Any],
             plots: bool = True, progress: bool | None = None, stream: TextIO | None = None) -> RunResult:
    """Run ``setup``'s plant with the rudder from ``source``; see the module docstring.

    Parameters
    ----------
    setup : RunSetup
    source : RudderSource
    out_dir : path
        Where ``log.csv``, ``metrics.json`` and the figures go (created).
    title : str
        Figure titles.
    labels : dict
        Entries of ``metrics.json`` that name the run (scenario, controller, seed).
    plots, progress, stream
        Figures or not; the progress meter forced on / off (None: only for long runs) and
        its stream (stderr).

    Returns
    -------
    RunResult
        ``status`` is ``completed``, ``interrupted``, ``diverged`` or (for the source's
        ``swallowed`` exceptions) ``error``; other exceptions propagate after the files are
        written.
    """
    from .plant import Plant

    pcfg = setup.plant
    try:
        plant_cm = Plant(pcfg)
    except BaseException:
        source.finish("error", "")     # a port the source was handed, for instance
        raise
    with plant_cm as plant:
        try:
            cadence = source.prepare(plant, setup)
            rec = RunRecorder(out_dir, Q=setup.design.Q, R=float(setup.design.R[0, 0]),
                              rudder_limit_rad=pcfg.rudder_limit_rad, physics_dt_s=pcfg.physics_dt_s,
                              title=title, extra_columns=source.extra_columns)
        except BaseException:
            source.finish("error", "")
            raise
        meter = Progress(setup.duration_s, stream, progress)
        in_startup = False
        outcome = RunOutcome()
        integral = ErrorIntegral()
        wall0 = time.monotonic()
        try:
            with outcome.catching(*source.swallowed), StopRequest() as stop:
                cadence = source.start(Path(out_dir), stop) or cadence
                warmup = getattr(source, "warmup", None)
                if warmup is not None:
                    # a firmware's start-up (EKF, arming) in lockstep on the plant, before t = 0;
                    # then the scenario starts from its initial state, out of the metrics
                    startup_wall = time.monotonic()
                    in_startup = True
                    warmup(plant, stop)
                    plant.reset()
                    in_startup = False
                    labels = {**labels, "startup_wall_s": time.monotonic() - startup_wall}
                n = int(round(setup.duration_s / cadence.exchange_dt_s))
                meter.restart()
                wall0 = meter.start
                for k in range(n + 1):
                    stop.check()  # Ctrl-C / SIGTERM: stop between two complete rows
                    meas = plant.measurement()
                    check_state(meas)
                    last = k == n
                    rudder = source.exchange(meas, k, last)
                    if last or k % cadence.log_every == 0:
                        psi_ref, extra = source.row(meas)
                        psi_i = integral.update(meas.t, math.remainder(psi_ref - meas.psi, 2 * math.pi))
                        rec.record(meas, psi_ref=psi_ref, psi_i=psi_i, rudder_cmd=rudder, extra=extra)
                    if last:
                        break
                    plant.step(rudder, cadence.steps_per_exchange)
                    meter.update(plant.time)
        finally:
            meter.done()
            wall = time.monotonic() - wall0
            status, message = outcome.status, outcome.message
            # a run stopped during a firmware's start-up has simulated none of the scenario
            extra_metrics = run_metrics(setup, 0.0 if in_startup else plant.time, wall, **labels, message=message)
            try:
                extra_metrics.update(source.metrics(wall))
            finally:
                source.finish(status, message)
                metrics = rec.close(status=status, extra_metrics=extra_metrics, plots=plots)
    return RunResult(Path(out_dir), metrics, status, message)
