"""The one run loop: a plant, a *rudder source* and a recorder, for every kind of run.

"Who computes the rudder" is a part (:class:`RudderSource`): an in-process controller
(:class:`odrc.runner.ControllerSource`), a peer on a link (:class:`hil.bridge.HilBridge`,
PX4's simulator protocol; ArduPilot's JSON protocol plugs in the same way) or a policy that
pulls the exchanges one at a time (:class:`odrc.gym_env.HeadingControlEnv`).  The loop owns
what every run shares: the plant, ``log.csv`` / ``metrics.json`` / the figures, or the same
rows in memory (:class:`odrc.recorder.RunRecorder`), the heading-error integral that index J
uses, the blow-up check, the progress meter, Ctrl-C / SIGTERM and how the run ended.

The body of the loop is :class:`Run`, a steppable object: ``open``, ``start``, one
``exchange`` per call, ``close``.  :func:`run_loop` pushes: it calls ``exchange`` until the
run ends.  A Gymnasium environment pulls: it calls ``exchange`` once per ``env.step``.  Both
run the same code, so a run is the same run whichever drives it.

One exchange k (simulated time k x ``Cadence.exchange_dt_s``):

1. stop cleanly if a stop was asked for (between two complete rows);
2. read the plant's measurement and check it (:func:`check_state`);
3. ask the source for the rudder (:meth:`RudderSource.exchange`; the last exchange only
   reports, the plant is not stepped after it);
4. every ``Cadence.log_every`` exchanges, and at the last one, log a row;
5. step the plant ``Cadence.steps_per_exchange`` physics steps with that rudder.

(:class:`Run` does 1-2 of exchange k + 1 at the end of exchange k, so that the state the next
command is computed from is known when ``exchange`` returns: the same operations in the same
order.)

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

import numpy as np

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
    """What a run leaves: the output folder, the metrics and how it ended.

    Attributes
    ----------
    out_dir : Path or None
        The folder of ``log.csv``, ``metrics.json`` and the figures; None for a run kept in
        memory (``out_dir=None``), which writes no file.
    metrics : dict
        What ``metrics.json`` holds (also for a run in memory).
    status : str
        ``completed``, ``interrupted``, ``diverged`` or ``error``.
    message : str
        How it ended, when not completed.
    columns : dict of str to ndarray, or None
        The log, ``{column: array}`` (float64, the values logged), for a run in memory; None
        for a run with files (read ``log.csv`` with :func:`odrc.recorder.read_log`).
    """

    out_dir: Path | None
    metrics: dict
    status: str
    message: str = ""
    columns: dict[str, np.ndarray] | None = None

    @property
    def log_path(self) -> Path | None:
        """``out_dir / "log.csv"``; None for a run in memory."""
        return None if self.out_dir is None else self.out_dir / "log.csv"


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

    ``warmup`` is optional (declared below; the loop looks it up on the source).
    """

    #: Columns logged after :data:`odrc.recorder.LOG_COLUMNS`.
    extra_columns: tuple[str, ...]
    #: Exceptions that end the run with status ``error`` without propagating.
    swallowed: tuple[type[BaseException], ...]

    def prepare(self, plant: Any, setup: RunSetup) -> Cadence:
        """Build what needs the plant (a controller, a bound port); returns the cadence."""

    def start(self, out_dir: Path | None, stop: StopRequest) -> Cadence | None:
        """Start the exchanges (open a link's files, wait for a peer, checking ``stop``).

        ``out_dir`` is None for a run kept in memory (a source that writes files of its own,
        a link's log, cannot run so and should refuse with :class:`odrc.errors.ConfigError`).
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

    def warmup(self, plant: Any, stop: StopRequest) -> float:
        """Optional: the simulated seconds a firmware needs before it steers (EKF, arming).

        The loop calls it after ``start``; it steps the plant in lockstep and returns the
        simulated seconds it took (its own metrics report them).  The loop then resets the
        plant (:meth:`odrc.plant.Plant.reset`), so the scenario's t = 0 and its metrics begin
        with the firmware already steering.  Default, for a source without it: no warm-up, no
        reset; the scenario starts at once (:class:`hil.firmware_source.FirmwareSource` has one).
        """


class RunOutcome:
    """How a run ended, set by :meth:`catching` around the loop; read in the ``finally``.

    Stops (Ctrl-C, SIGTERM) and blow-ups end the run with status ``interrupted`` or
    ``diverged`` and are swallowed; any other exception sets ``error`` and propagates, so the
    caller's ``finally`` still writes the metrics of the partial run.
    """

    def __init__(self) -> None:
        self.status, self.message = "completed", ""

    def absorb(self, exc: BaseException, swallowed: tuple[type[BaseException], ...] = ()) -> bool:
        """Record how ``exc`` ends the run; True if the run swallows it, False if it propagates.

        ``swallowed``: further exception types that end the run with status ``error``.  An
        exception that is not an :class:`Exception` (``SystemExit``) leaves the status as it was.
        """
        if isinstance(exc, (Stopped, KeyboardInterrupt)):
            self.status = "interrupted"
            self.message = f"stopped by {'Ctrl-C' if isinstance(exc, KeyboardInterrupt) else exc}"
            return True
        if isinstance(exc, SimulationError):
            self.status, self.message = "diverged", str(exc)
            return True
        if swallowed and isinstance(exc, swallowed):
            self.status, self.message = "error", str(exc)
            return True
        if isinstance(exc, Exception):
            self.status, self.message = "error", f"{type(exc).__name__}: {exc}"
        return False

    @contextmanager
    def catching(self, *swallowed: type[BaseException]) -> Iterator["RunOutcome"]:
        """``swallowed``: further exception types that end the run with status ``error``."""
        try:
            yield self
        except BaseException as exc:
            if not self.absorb(exc, swallowed):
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

    def peek(self, t: float, psi_e: float) -> float:
        """The value :meth:`update` would return for ``(t, psi_e)``, without taking the step."""
        if self._last is None:
            return self.value
        e0, t0 = self._last
        return self.value + 0.5 * (2.0 * e0 + math.remainder(psi_e - e0, 2.0 * math.pi)) * (t - t0)

    def update(self, t: float, psi_e: float) -> float:
        """Integrate up to ``t``, where the error is ``psi_e`` (rad); returns psi_I (rad s)."""
        self.value = self.peek(t, psi_e)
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


class Run:
    """One run as a steppable object: the body of :func:`run_loop`, one exchange per call.

    Parameters
    ----------
    setup : RunSetup
    source : RudderSource
    out_dir : path or None
        Where ``log.csv``, ``metrics.json`` and the figures go (created); None: the rows are
        kept in memory (:class:`odrc.recorder.RunRecorder` with ``out_dir=None``), no file is
        written and :attr:`RunResult.columns` holds the log.
    title : str
        Figure titles.
    labels : dict
        Entries of ``metrics.json`` that name the run (scenario, controller, seed).
    plots : bool
        Figures or not (never for a run in memory).
    progress, stream
        The progress meter forced on / off (None: only for long runs) and its stream (stderr).
    signals : bool
        True (:func:`run_loop`): from :meth:`start` to :meth:`close`, SIGINT and SIGTERM only
        ask for a stop, which ends the run cleanly (status ``interrupted``) at the next
        exchange.  False (a caller that owns the process's signals, a Gymnasium
        environment): no handler is installed, and a ``KeyboardInterrupt`` raised in an
        exchange ends the run with status ``interrupted`` and propagates.

    Examples
    --------
    The life of a run (what :func:`run_loop` does)::

        with Run(setup, source, out_dir=None, title="t", labels={}) as run:   # open()
            if run.start():                  # the source starts; the first measurement
                while run.exchange():        # the rudder, a row, the plant steps
                    pass
        result = run.result                  # close() on leaving the block

    Notes
    -----
    States: ``new`` -> :meth:`open` -> ``open`` -> :meth:`start` -> ``running`` ->
    (the last exchange, a stop, a blow-up, an error) ``ended`` -> :meth:`close` -> ``closed``.
    A run closed while still ``running`` ends with status ``interrupted``.  Stops and blow-ups
    end the run without propagating (``start`` / ``exchange`` return False); any other
    exception ends it with status ``error`` and propagates, and :meth:`close` (the ``with``
    block) still writes the metrics of the partial run.
    """

    def __init__(self, setup: RunSetup, source: RudderSource, *, out_dir: str | Path | None, title: str,
                 labels: dict[str, Any], plots: bool = True, progress: bool | None = None,
                 stream: TextIO | None = None, signals: bool = True) -> None:
        self.setup = setup
        self.source = source
        self.out_dir = None if out_dir is None else Path(out_dir)
        self.title = title
        self.labels = dict(labels)
        self.plots = plots
        self.signals = signals
        self._progress, self._stream = progress, stream
        self.state = "new"
        self.outcome = RunOutcome()
        self.plant: Any = None
        self.recorder: RunRecorder | None = None
        self.cadence: Cadence | None = None
        #: The measurement exchange :attr:`k` is made from (read and checked at the end of the
        #: previous exchange); after a blow-up, the state that failed the check.
        self.measurement: Any = None
        #: The next exchange; the run has exchanges 0 .. :attr:`n` (the last only reports).
        self.k = 0
        self.n: int | None = None
        #: Exchanges whose command |rudder| exceeded the plant's limit (the plant clips it).
        self.clipped_steps = 0
        self.result: RunResult | None = None
        self._plant_cm: Any = None
        self._stop = StopRequest()
        self._stop_entered = False
        self._in_startup = False

    # -- the life of a run ------------------------------------------------------------------
    def open(self) -> "Run":
        """Build the plant (entered), let the source prepare, open the recorder.

        Bad input (the source's ``prepare``, an unwritable ``out_dir``) raises here and
        leaves no file behind; the source is told ``finish("error", "")``.
        """
        if self.state != "new":
            raise RuntimeError(f"Run.open: the run is already {self.state}")
        from .plant import Plant

        setup, source = self.setup, self.source
        pcfg = setup.plant
        try:
            plant_cm = Plant(pcfg)
            plant = plant_cm.__enter__()
        except BaseException:
            source.finish("error", "")     # a port the source was handed, for instance
            raise
        try:
            cadence = source.prepare(plant, setup)
            rec = RunRecorder(self.out_dir, Q=setup.design.Q, R=float(setup.design.R[0, 0]),
                              rudder_limit_rad=pcfg.rudder_limit_rad, physics_dt_s=pcfg.physics_dt_s,
                              title=self.title, extra_columns=source.extra_columns)
        except BaseException:
            try:
                source.finish("error", "")
            finally:
                plant_cm.__exit__(None, None, None)
            raise
        self._plant_cm, self.plant, self.cadence, self.recorder = plant_cm, plant, cadence, rec
        self._limit = pcfg.rudder_limit_rad
        self._meter = Progress(setup.duration_s, self._stream, self._progress)
        self._integral = ErrorIntegral()
        self._wall0 = time.monotonic()
        self.state = "open"
        return self

    def start(self) -> bool:
        """Start the source (a peer is waited for here), run its warm-up, read the first state.

        Returns
        -------
        bool
            True if the run goes on; False if starting ended it (a stop, a blow-up, one of
            the source's ``swallowed`` errors: see :attr:`status`).
        """
        if self.state != "open":
            raise RuntimeError(f"Run.start: the run is {self.state}; expected an open run (call open() first)")
        self.state = "running"
        stop, source, plant = self._stop, self.source, self.plant
        try:
            if self.signals:
                stop.__enter__()
                self._stop_entered = True
            cadence = source.start(self.out_dir, stop) or self.cadence
            warmup = getattr(source, "warmup", None)
            if warmup is not None:
                # a firmware's start-up (EKF, arming) in lockstep on the plant, before t = 0;
                # then the scenario starts from its initial state, out of the metrics
                startup_wall = time.monotonic()
                self._in_startup = True
                warmup(plant, stop)
                plant.reset()
                self._in_startup = False
                self.labels = {**self.labels, "startup_wall_s": time.monotonic() - startup_wall}
            self.cadence = cadence
            self.n = int(round(self.setup.duration_s / cadence.exchange_dt_s))
            self.recorder.reserve(self.n // cadence.log_every + 2)
            self._meter.restart()
            self._wall0 = self._meter.start
            self._measure()
        except BaseException as exc:
            if not self._absorb(exc):
                raise
            return False
        return True

    def exchange(self) -> bool:
        """Exchange :attr:`k`: the rudder from the source, its row, the plant's steps, the next state.

        Returns
        -------
        bool
            True while exchanges remain; False once the run has ended (its last exchange,
            a stop, a blow-up: see :attr:`status`), also when called again after that.
        """
        if self.state != "running":
            if self.state == "ended":
                return False
            raise RuntimeError(f"Run.exchange: the run is {self.state}; expected a started run")
        source, meas, k = self.source, self.measurement, self.k
        cadence = self.cadence
        last = k == self.n
        try:
            rudder = source.exchange(meas, k, last)
            if last or k % cadence.log_every == 0:
                psi_ref, extra = source.row(meas)
                psi_i = self._integral.update(meas.t, math.remainder(psi_ref - meas.psi, 2 * math.pi))
                self.recorder.record(meas, psi_ref=psi_ref, psi_i=psi_i, rudder_cmd=rudder, extra=extra)
            if last:
                self.state = "ended"
                return False
            if abs(rudder) > self._limit:
                self.clipped_steps += 1
            self.plant.step(rudder, cadence.steps_per_exchange)
            self._meter.update(self.plant.time)
            self.k = k + 1
            self._measure()
        except BaseException as exc:
            if not self._absorb(exc):
                raise
            return False
        return True

    def close(self) -> RunResult:
        """End the run: the source's metrics and ``finish``, ``metrics.json`` and the figures
        (or the metrics alone, in memory), and leave the plant.  Returns :attr:`result`.

        Safe to call more than once; a run closed while still running ends ``interrupted``.
        """
        if self.state == "closed":
            return self.result          # None only if the first close failed
        if self.state == "new":
            raise RuntimeError("Run.close: the run was never opened")
        if self.state in ("open", "running") and self.outcome.status == "completed":
            self.outcome.status = "interrupted"
            self.outcome.message = f"closed at t = {self.plant.time:.3f} s, before the end of the run"
        self.state = "closed"
        setup, source, rec = self.setup, self.source, self.recorder
        try:
            if self._stop_entered:
                self._stop_entered = False
                self._stop.__exit__(None, None, None)
            self._meter.done()
            wall = time.monotonic() - self._wall0
            status, message = self.outcome.status, self.outcome.message
            # a run stopped during a firmware's start-up has simulated none of the scenario
            extra_metrics = run_metrics(setup, 0.0 if self._in_startup else self.plant.time, wall, **self.labels,
                                        message=message)
            extra_metrics["rudder_clipped_steps"] = self.clipped_steps
            try:
                extra_metrics.update(source.metrics(wall))
            finally:
                source.finish(status, message)
                metrics = rec.close(status=status, extra_metrics=extra_metrics, plots=self.plots)
        finally:
            cm, self._plant_cm = self._plant_cm, None
            cm.__exit__(None, None, None)
        columns = rec.columns_as_arrays() if rec.in_memory else None
        self.result = RunResult(self.out_dir, metrics, status, message, columns)
        return self.result

    def __enter__(self) -> "Run":
        return self.open()

    def __exit__(self, exc_type, exc, tb) -> None:
        if self.state != "closed":
            self.close()

    # -- what a puller reads ----------------------------------------------------------------
    @property
    def status(self) -> str:
        """How the run ended so far: ``completed`` (also while it runs), ``interrupted``,
        ``diverged`` or ``error``."""
        return self.outcome.status

    @property
    def message(self) -> str:
        return self.outcome.message

    @property
    def ended(self) -> bool:
        """No exchange remains (the last was made, or a stop, a blow-up or an error ended it)."""
        return self.state in ("ended", "closed")

    def psi_i_at(self, t: float, psi_e: float) -> float:
        """psi_I (rad s) that a row logged now at ``(t, psi_e)`` would carry (the integral of
        index J; :meth:`ErrorIntegral.peek`): for a puller that needs the next row's state
        before its exchange is made."""
        return self._integral.peek(t, psi_e)

    # -- inside -----------------------------------------------------------------------------
    def _measure(self) -> None:
        """Steps 1-2 of an exchange: a stop asked for, the plant's measurement, its check."""
        self._stop.check()  # Ctrl-C / SIGTERM: stop between two complete rows
        meas = self.plant.measurement()
        self.measurement = meas
        check_state(meas)

    def _absorb(self, exc: BaseException) -> bool:
        """End the run on ``exc``; True if the run swallows it (see :class:`RunOutcome`)."""
        self.state = "ended"
        absorbed = self.outcome.absorb(exc, self.source.swallowed)
        return absorbed and (self.signals or not isinstance(exc, KeyboardInterrupt))


def run_loop(setup: RunSetup, source: RudderSource, *, out_dir: str | Path | None, title: str,
             labels: dict[str, Any], plots: bool = True, progress: bool | None = None,
             stream: TextIO | None = None) -> RunResult:
    """Run ``setup``'s plant with the rudder from ``source``; see the module docstring.

    Parameters
    ----------
    setup : RunSetup
    source : RudderSource
    out_dir : path or None
        Where ``log.csv``, ``metrics.json`` and the figures go (created); None: nothing is
        written, the log comes back in :attr:`RunResult.columns` and the metrics in
        :attr:`RunResult.metrics`.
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
    with Run(setup, source, out_dir=out_dir, title=title, labels=labels, plots=plots, progress=progress,
             stream=stream) as run:
        if run.start():
            while run.exchange():
                pass
    return run.result
