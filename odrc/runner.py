"""Headless runs of a scenario with an in-process controller: scenario -> setup -> the run loop.

:func:`prepare_run` builds what every kind of run needs from a scenario (sea, design, plant
config, heading reference); :func:`run_scenario` runs it with a controller of
:mod:`odrc.controllers` through :func:`odrc.run_loop.run_loop`: one command per control
period, a log row per period, ``control_dt / physics_dt`` physics steps in between.  Ctrl-C,
SIGTERM and blow-ups end the run cleanly with everything logged so far kept.
"""

from __future__ import annotations

import math
from datetime import datetime
from pathlib import Path
from typing import Any, TextIO

from threadpoolctl import threadpool_limits

from .controllers.base import ControllerError, checked_command
from .controllers.registry import file_stem
from .errors import ConfigError
from .metrics import TRACKING_KEYS
from .run_loop import Cadence, RunResult, RunSetup, run_loop
from .scenario import Scenario
from .scenario_objects import build_design, build_plant_config, build_sea, exosystem_state_of, run_seeds
from .stop import StopRequest

__all__ = ["ControllerError", "ControllerSource", "RunResult", "default_out_dir", "heading_reference", "prepare_run", "run_scenario",
           "summary_table"]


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


class ControllerSource:
    """The rudder from an in-process controller (:func:`odrc.controllers.make_controller`).

    A :class:`odrc.run_loop.RudderSource`: one command per control period, held for
    ``control_dt / physics_dt`` physics steps, a log row every period; the last row logs the
    command the plant holds.  A controller that raises or returns NaN / inf ends the run with
    status ``error`` (:class:`ControllerError`).

    ``controller`` is anything :func:`odrc.controllers.factory.controller_spec` takes: a name,
    ``MODULE:ATTR``, a spec, or a Controller class, builder or instance.
    """

    extra_columns = ("psi_i_ctrl",)
    swallowed: tuple[type[BaseException], ...] = (ControllerError,)

    def __init__(self, controller: Any, options: dict | None = None) -> None:
        from .controllers.factory import controller_spec

        self.spec = controller_spec(controller)
        self.name = self.spec.name
        self.options = dict(options or {})
        self.ctrl: Any = None

    def prepare(self, plant: Any, setup: RunSetup) -> Cadence:
        from .controllers import make_controller

        pcfg, dt = setup.plant, setup.control_dt_s
        self.reference = setup.reference
        self.ctrl = make_controller(self.spec, setup.design, dt=dt, reference=setup.reference,
                                    wave_state=exosystem_state_of(plant, setup.sea),
                                    rudder_limit_rad=pcfg.rudder_limit_rad, rudder_rate_rad_s=pcfg.rudder_rate_rad_s,
                                    **self.options)
        return Cadence(dt, int(round(dt / pcfg.physics_dt_s)))

    def start(self, out_dir: Path, stop: StopRequest) -> None:
        return None

    def exchange(self, meas: Any, k: int, last: bool) -> float:
        if last:
            return float(meas.rudder_cmd)
        return checked_command(self.ctrl, meas.t, meas, self.name)

    def row(self, meas: Any) -> tuple[float, dict[str, float]]:
        return self.reference(meas.t), {"psi_i_ctrl": getattr(self.ctrl, "psi_I", float("nan"))}

    def metrics(self, wall_s: float) -> dict[str, Any]:
        return _controller_stats(self.ctrl)

    def finish(self, status: str, message: str) -> None:
        pass


def run_scenario(sc: Scenario, *, controller: Any = None, duration_s: float | None = None,
                 seed: int | None = None, out_dir: str | Path | None = None, plots: bool = True,
                 progress: bool | None = None, controller_options: dict | None = None,
                 stream: TextIO | None = None, in_memory: bool = False) -> RunResult:
    """Run a scenario headless and write ``log.csv``, ``metrics.json`` and the figures.

    Parameters
    ----------
    sc : Scenario
    controller : str or object, optional
        A name of :func:`odrc.controllers.make_controller` (shipped, a plug-in's or
        ``MODULE:ATTR``) or a Controller class, builder or instance; default the scenario's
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

    in_memory : bool
        Write no file: the log is kept in memory (``RunResult.columns``) and ``out_dir`` is
        ignored (:func:`odrc.simulate`).
    controller_options : dict, optional
        Options (keyword arguments) of the controller; default the scenario's
        ``[controller]`` table for it (:meth:`odrc.scenario.Scenario.controller_options`).

    Returns
    -------
    RunResult
        ``status`` is ``completed``, ``interrupted``, ``diverged`` or ``error`` (the
        controller raised or returned NaN / inf).
    """
    source = controller_source(sc, controller, controller_options)
    name = source.name
    setup = prepare_run(sc, seed=seed, duration_s=duration_s)
    if in_memory:
        out = None
    else:
        out = Path(out_dir) if out_dir is not None else default_out_dir(sc, file_stem(name))
    # The loop's matrices are 4x4 to 20x20: BLAS threads only add overhead (25 % here) and
    # oversubscribe the cores when sweeps run one process per core.
    with threadpool_limits(limits=1, user_api="blas"):
        return run_loop(setup, source, out_dir=out, title=f"{sc.name} / {name}",
                        labels={"scenario": sc.name, "controller": name, "seed": seed}, plots=plots,
                        progress=progress, stream=stream)


def controller_source(sc: Scenario, controller: Any = None, options: dict | None = None) -> ControllerSource:
    """The rudder source of ``controller`` (default the scenario's ``run.controller``) with
    ``options`` (default the scenario's ``[controller]`` options for it).  Raises
    :class:`ConfigError` for a plug-in that does not import or is not a controller."""
    source = ControllerSource(sc.sections["run"]["controller"] if controller is None else controller)
    if options is None:    # a Python object is named by its class or .name: no table is its
        options = {} if source.spec.origin == "object" else sc.controller_options(source.name)
    source.options = dict(options)
    return source



#: Entries of ``metrics.json`` that the run itself writes: a controller's ``metrics()`` may not
#: replace them (its own entry of such a name is written as ``controller_<name>``).
RUN_METRIC_KEYS = frozenset(TRACKING_KEYS) | {
    "status", "message", "rows", "physics_dt_s", "sim_s", "wall_s", "steps", "control_dt_s", "rtf", "scenario",
    "controller", "seed", "rudder_clipped_steps", "startup_wall_s"}


def _controller_stats(ctrl: Any) -> dict:
    """The controller's own ``metrics.json`` entries (its ``metrics()``; e.g. the replan
    statistics of receding-horizon ODRC), none for a controller without them.  A name the
    run writes itself is prefixed ``controller_``; a ``metrics()`` that raises or returns no
    mapping is reported as ``controller_metrics_error``, the run's own metrics kept."""
    metrics = getattr(ctrl, "metrics", None)
    if not callable(metrics):
        return {}
    try:
        values = dict(metrics())
    except Exception as exc:  # noqa: BLE001 - a user's controller may raise anything
        first = (str(exc).strip().splitlines() or [""])[0]
        return {"controller_metrics_error": f"metrics() raised {type(exc).__name__}: {first}"}
    return {(f"controller_{k}" if k in RUN_METRIC_KEYS else str(k)): v for k, v in values.items()}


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
    lines.append(f"  output: {result.out_dir if result.out_dir is not None else '(in memory, no files)'}")
    return "\n".join(lines)
