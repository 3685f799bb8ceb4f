"""The headless runtime loop: scenario -> plant + controller -> log, metrics and figures.

One control period: read the plant's measurement, ask the controller for a rudder command,
log the row (flushed), step the physics ``control_dt / physics_dt`` times.  The loop stops
cleanly on Ctrl-C or SIGTERM, between two complete rows (status ``interrupted``) and on a numerical blow-up (status
``diverged``); in every case the log up to that moment, the metrics and the figures are kept.
"""

from __future__ import annotations

import math
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any, Iterator, TextIO

from threadpoolctl import threadpool_limits

from .scenario_objects import build_design, build_plant_config, build_sea, exosystem_state_of, run_seeds
from .errors import ConfigError, SimulationError
from .recorder import RunRecorder
from .scenario import Scenario
from .stop import Stopped, StopRequest

#: A state beyond these bounds is a blow-up: |v| (m/s), |r| (rad/s), depth (m).
RUNAWAY_SWAY_M_S = 50.0
RUNAWAY_YAW_RATE_RAD_S = 10.0
#: Runs expected to take longer than this (s of wall time) show progress.
PROGRESS_AFTER_S = 3.0


@dataclass(frozen=True)
class RunResult:
    """What :func:`run_scenario` leaves: the output folder, the metrics and how it ended."""

    out_dir: Path
    metrics: dict
    status: str
    message: str = ""

    @property
    def log_path(self) -> Path:
        return self.out_dir / "log.csv"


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


def heading_reference(sc: Scenario) -> list[tuple[float, float]]:
    """The scenario's heading reference as (t_s, psi_rad) steps."""
    ref = sc.sections["reference"]
    if ref["steps"]:
        steps = [(t, math.radians(h)) for t, h in ref["steps"]]
        if steps[0][0] > 0.0:
            steps.insert(0, (0.0, math.radians(ref["heading_deg"])))
        return steps
    return [(0.0, math.radians(ref["heading_deg"]))]


def default_out_dir(sc: Scenario, controller: str) -> Path:
    """``runs/<scenario>-<controller>-<timestamp>`` in the working directory."""
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    return Path("runs") / f"{sc.name}-{controller}-{stamp}"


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
        self.start = time.monotonic()
        self.last = self.start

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
        if getattr(self, "shown", False):
            self.stream.write("\n")
            self.stream.flush()


@dataclass(frozen=True)
class RunSetup:
    """Everything a run builds from its scenario before the loop starts (see :func:`prepare_run`)."""

    duration_s: float
    seeds: dict
    sea: Any
    design: Any
    plant: Any
    control_dt_s: float
    reference: Any


def prepare_run(sc: Scenario, *, seed: int | None = None, duration_s: float | None = None) -> RunSetup:
    """Check the duration and build the sea, the design, the plant config and the reference.

    Shared by :func:`run_scenario`, the MAVLink bridge and the viewer, so that all three run
    the same thing for the same scenario and seed.
    """
    from .controllers.heading_reference import HeadingReference

    duration = sc.sections["run"]["duration_s"] if duration_s is None else float(duration_s)
    if not (math.isfinite(duration) and duration > 0):
        raise ConfigError(f"duration = {duration_s!r}: expected a number of seconds > 0")
    seeds = run_seeds(seed)
    sea = build_sea(sc, seeds["wave"])
    design = build_design(sc, sea=sea)
    pcfg = build_plant_config(sc, seed, sea=sea)
    return RunSetup(duration, seeds, sea, design, pcfg, sc.sections["plant"]["control_dt_s"],
                    HeadingReference(heading_reference(sc)))


def run_metrics(setup: RunSetup, sim_s: float, wall_s: float, **labels: Any) -> dict:
    """The run-level entries of ``metrics.json``: time, steps, rates and the given labels."""
    dt = setup.plant.physics_dt_s
    return {"sim_s": sim_s, "wall_s": wall_s, "steps": int(round(sim_s / dt)), "control_dt_s": setup.control_dt_s,
            "rtf": sim_s / wall_s if wall_s > 0 else None, **labels}


def run_scenario(sc: Scenario, *, controller: str | None = None, duration_s: float | None = None,
                 seed: int | None = None, out_dir: str | Path | None = None, plots: bool = True,
                 progress: bool | None = None, controller_options: dict | None = None,
                 stream: TextIO | None = None) -> RunResult:
    """Run a scenario headless and write ``log.csv``, ``metrics.json`` and the figures.

    Parameters
    ----------
    sc : Scenario
    controller : str, optional
        A name of :func:`odrc.controllers.make_controller`; default the scenario's
        ``run.controller``.
    duration_s : float, optional
        Simulated time (s); default the scenario's ``run.duration_s``.
    seed : int, optional
        Run seed: replaces the scenario's wave, current and sensor seeds (see
        :func:`odrc.scenario_objects.run_seeds`).  Runs with the same seed are bit-for-bit repeatable.
    out_dir : path, optional
        Default :func:`default_out_dir`.
    progress : bool, optional
        Force the progress meter on or off; default: on for runs that take more than a few
        seconds.

    Returns
    -------
    RunResult
        ``status`` is ``completed``, ``interrupted`` or ``diverged``.
    """
    from .controllers import make_controller
    from .plant import Plant

    name = controller or sc.sections["run"]["controller"]
    setup = prepare_run(sc, seed=seed, duration_s=duration_s)
    design, pcfg, control_dt, reference = setup.design, setup.plant, setup.control_dt_s, setup.reference
    duration = setup.duration_s
    n_sub = int(round(control_dt / pcfg.physics_dt_s))
    steps_total = int(round(duration / control_dt))
    out = Path(out_dir) if out_dir is not None else default_out_dir(sc, name)

    # The loop's matrices are 4x4 to 20x20: BLAS threads only add overhead (25 % here) and
    # oversubscribe the cores when sweeps run one process per core.
    with threadpool_limits(limits=1, user_api="blas"), Plant(pcfg) as plant:
        ctrl = make_controller(name, design, dt=control_dt, reference=reference,
                               wave_state=exosystem_state_of(plant, setup.sea),
                               rudder_limit_rad=pcfg.rudder_limit_rad, **(controller_options or {}))
        rec = RunRecorder(out, Q=design.Q, R=float(design.R[0, 0]), rudder_limit_rad=pcfg.rudder_limit_rad,
                          physics_dt_s=pcfg.physics_dt_s, title=f"{sc.name} / {name}",
                          extra_columns=("psi_i_ctrl",))
        meter = Progress(duration, stream, progress)
        outcome = RunOutcome()
        integral = ErrorIntegral()
        wall0 = time.monotonic()
        try:
            with outcome.catching(), StopRequest() as stop:
                for k in range(steps_total + 1):
                    stop.check()  # Ctrl-C / SIGTERM: stop between two complete rows
                    meas = plant.measurement()
                    check_state(meas)
                    psi_ref = reference(meas.t)
                    cmd = float(ctrl.update(meas.t, meas)) if k < steps_total else float(meas.rudder_cmd)
                    psi_i = integral.update(meas.t, math.remainder(psi_ref - meas.psi, 2 * math.pi))
                    rec.record(meas, psi_ref=psi_ref, psi_i=psi_i, rudder_cmd=cmd,
                               extra={"psi_i_ctrl": getattr(ctrl, "psi_I", float("nan"))})
                    if k == steps_total:
                        break
                    plant.step(cmd, n_sub)
                    meter.update(plant.time)
        finally:
            meter.done()
            wall = time.monotonic() - wall0
            status, message = outcome.status, outcome.message
            extra = run_metrics(setup, plant.time, wall, scenario=sc.name, controller=name, seed=seed,
                                message=message)
            extra.update(_controller_stats(ctrl))
            metrics = rec.close(status=status, extra_metrics=extra, plots=plots)
    return RunResult(out, metrics, status, message)


def _controller_stats(ctrl: Any) -> dict:
    stats = getattr(ctrl, "stats", None)
    if stats is None:
        return {}
    out = {}
    for key in ("replans", "safeguard_events", "wall_s_mean"):
        val = getattr(stats, key, None)
        if isinstance(val, (int, float)):
            out[f"controller_{key}"] = val
    return out


SUMMARY_ROWS = (("rms_psi_e", "rms heading error", "deg", 180 / math.pi),
                ("max_abs_psi_e", "max |heading error|", "deg", 180 / math.pi),
                ("iae_psi_e", "IAE heading error", "deg s", 180 / math.pi),
                ("rms_rudder", "rms rudder", "deg", 180 / math.pi),
                ("rms_rudder_rate", "rms rudder rate", "deg/s", 180 / math.pi),
                ("saturated_fraction", "rudder saturated", "%", 100.0),
                ("settling_time_s", "settling time (2 deg)", "s", 1.0),
                ("J", "index J (16)", "", 1.0),
                ("rtf", "real-time factor", "x", 1.0))


def summary_table(result: RunResult) -> str:
    """A short human-readable table of a run's metrics (degrees at this edge)."""
    m = result.metrics
    lines = [f"run {m.get('scenario')} / {m.get('controller')}: {result.status}"
             + (f" ({result.message})" if result.message else ""),
             f"  simulated {m.get('sim_s', 0):.1f} s in {m.get('wall_s', 0):.2f} s wall, "
             f"{m.get('steps', 0)} physics steps of {1e3 * m.get('physics_dt_s', 0):g} ms"]
    for key, label, unit, scale in SUMMARY_ROWS:
        val = m.get(key)
        text = "n/a" if val is None else f"{val * scale:.4g}"
        lines.append(f"  {label:<24} {text:>10} {unit}")
    lines.append(f"  output: {result.out_dir}")
    return "\n".join(lines)
