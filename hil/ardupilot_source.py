"""ArduPilot Rover SITL as the run loop's rudder source: firmware + JSON physics link + GUIDED client.

A :class:`odrc.run_loop.RudderSource` (the protocol of the one run loop): the loop calls
``prepare`` (binds both sockets, finds the binary: bad input fails before any file is
written), ``start`` (starts ``ardurover`` in ``<out_dir>/ardurover/`` and waits for its
MAVLink connection), then ``exchange`` once per *physics step* (cadence 1: ArduPilot runs in
lockstep at the physics rate), ``row``, ``metrics`` and ``finish``.

Start-up.  ArduPilot needs ~43 s of simulated time before it steers (EKF using GPS ~42 s,
then GUIDED and armed).  :meth:`ArduPilotSource.warmup` runs that phase in lockstep on the
plant (rudder from ArduPilot, neutral while disarmed) and returns its length; a loop that
then resets the plant to its initial state starts the scenario at t = 0 with ArduPilot
already steering (:class:`hil.ardupilot_json.ArduPilotJson` keeps ArduPilot's clock and
position continuous across the reset).  Without a warm-up the start-up happens inside the
run, and the heading targets go out from the moment GUIDED is set.

Heading targets: the scenario's reference at the plant's time, sent by
:class:`hil.ardupilot_gcs.ArduPilotGcs` every 0.2 s of simulated time.

:class:`ArduPilotJsonSource` is the part for an ArduPilot the user starts and commands
himself (``sim_vehicle.py -v Rover --model JSON`` with MAVProxy): the JSON link only, on
udp:127.0.0.1:9002 by default (``odrc hil --protocol ardupilot-json``).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any, Callable, TextIO

from odrc.errors import ConfigError

from .ardupilot_gcs import ArduPilotGcs, GcsConfig
from .ardupilot_json import ArduPilotJson, JsonConfig, PwmMap
from .ardupilot_firmware import ArduRover, Home, find_ardurover
from .firmware_source import FirmwareSource, run_source
from .link import LinkClosed
from .protocol import steering_sign

#: Columns logged after odrc.recorder.LOG_COLUMNS.
EXTRA_COLUMNS = ("steering", "throttle", "pwm_steering", "pwm_throttle", "armed", "guided", "ap_yaw",
                 "frame_count")


def servo_columns(cmd) -> dict[str, float]:
    """The log columns of the last servo packet ``cmd`` (a :class:`hil.ardupilot_json.ServoCommand`
    or None before the first): steering and throttle (-1..1), their PWM (us), frame_count."""
    nan = math.nan
    return {"steering": cmd.steering if cmd else 0.0, "throttle": cmd.throttle if cmd else 0.0,
            "pwm_steering": float(cmd.pwm_steering) if cmd else nan,
            "pwm_throttle": float(cmd.pwm_throttle) if cmd else nan,
            "frame_count": float(cmd.frame_count) if cmd else nan}


class ArduPilotJsonSource:
    """The JSON physics link alone, for an ArduPilot started by the user (module docstring);
    the link of :class:`ArduPilotSource` too.

    A :class:`odrc.run_loop.RudderSource` with cadence 1: ``start`` waits (wall,
    ``config.first_frame_timeout_s``) for the first servo packet, ``exchange`` runs the
    lockstep, ``row`` logs the scenario's reference (the user commands ArduPilot; the
    reference is what the heading metrics compare with).  ``announce``: print where it waits.
    """

    extra_columns = ("steering", "throttle", "pwm_steering", "pwm_throttle", "frame_count")
    swallowed: tuple[type[BaseException], ...] = (LinkClosed,)

    def __init__(self, config: JsonConfig = JsonConfig(), *, announce: bool = True,
                 stream: TextIO | None = None) -> None:
        self.config = config
        self.announce = announce
        self.stream = stream if stream is not None else sys.stderr
        self.proto: ArduPilotJson | None = None
        self.reference: Callable[[float], float] | None = None

    def prepare(self, plant: Any, setup: Any):
        from dataclasses import replace

        from odrc.run_loop import Cadence

        pc = setup.plant
        cfg = replace(self.config, rudder_limit_rad=pc.rudder_limit_rad,
                      steering_sign=steering_sign(setup.design.model))
        self.reference = setup.reference
        self.proto = ArduPilotJson(cfg, pc.physics_dt_s, stream=self.stream)
        host, port = self.proto.open()                     # a port in use is bad input: before any file
        if self.announce:
            print(f"odrc ardupilot-json: waiting for ArduPilot's servo packets on udp:{host}:{port}",
                  file=self.stream, flush=True)
        return Cadence(pc.physics_dt_s, 1, max(1, int(round(setup.control_dt_s / pc.physics_dt_s))))

    def start(self, out_dir: Path, stop: Any = None) -> None:
        self.proto.stop = stop                             # the first exchange waits for the first frame

    def held(self, last: bool) -> bool:
        """The ``last`` exchange, once a frame came: the held rudder, no I/O."""
        return last and self.proto.last is not None

    def exchange(self, meas: Any, k: int, last: bool) -> float:
        if self.held(last):
            return self.proto.last.rudder_rad
        return self.proto.exchange(meas, k)

    def row(self, meas: Any) -> tuple[float, dict[str, float]]:
        return self.reference(meas.t), servo_columns(self.proto.last)

    def metrics(self, wall_s: float) -> dict[str, Any]:
        return {"ardupilot": {"json": self.proto.summary() if self.proto else None}}

    def finish(self, status: str, message: str) -> None:
        if self.proto is not None:
            self.proto.close()


class ArduPilotSource(FirmwareSource):
    """ArduPilot Rover SITL as a rudder source (module docstring): the JSON link
    (:class:`ArduPilotJsonSource`) and the GUIDED client (:class:`hil.ardupilot_gcs.ArduPilotGcs`)
    on a :class:`hil.firmware_source.FirmwareSource` (the child's life, warm-up, metrics).

    Parameters
    ----------
    firmware : path of ardurover, or None for ``$ODRC_ARDUPILOT_ROVER``.
    gcs_every : run the MAVLink client every this many frames (5 = 50 Hz at 250 Hz physics,
        Rover's loop rate; its sockets are read without blocking).
    speedup : ``ardurover --speedup``.
    home : ``--home`` (heading from the plant's initial heading when None).
    pwm : the PWM map (SERVO1 steering, SERVO3 throttle).
    gcs : options of the GUIDED client.
    extra_defaults : parameter files loaded after ArduPilot's rover defaults and before the
        project's boat file (:class:`hil.ardupilot_firmware.ArduRover`).
    one_cpu : run this thread and ardurover on one CPU (:func:`hil.placement.shared_cpu`) from
        ``start`` to ``finish``: in lockstep they never compute at once, and a hand-off on one
        CPU is a plain context switch.  Measured on the 2-CPU VM (calm, 71 s simulated):
        23.5-28x real time pinned against 16-17x unpinned.
    frame_rate_hz : JSON frames per simulated second (``ardurover --rate`` and the
        protocol's ``steps_per_frame``); None = the physics rate, one frame per physics step.
        A divisor of the physics rate gives several physics steps per frame, the rudder held
        between frames.  It must stay >= 1.8 x Rover's 50 Hz loop: at 50 Hz pre-arm refuses
        for ever ("Gyro 0 rate 54Hz < loop ratex1.8 90Hz", measured); 125 Hz works.
    startup_max_s : simulated seconds ArduPilot gets to be armed in GUIDED (:meth:`warmup`).
    stream : where the few messages go (stderr).
    """

    name = "ArduPilot"
    steering_mode = "GUIDED"
    metrics_key = "ardupilot"
    link_kind = "ardupilot-json"
    link_closes_first = False                  # ardurover exits on SIGTERM only while its frames are answered
    extra_columns = EXTRA_COLUMNS

    def __init__(self, firmware: str | Path | None = None, *, gcs_every: int = 5, speedup: float = 1000.0,
                 home: Home | None = None, pwm: PwmMap = PwmMap(), gcs: GcsConfig = GcsConfig(),
                 extra_defaults: tuple[str | Path, ...] = (), frame_rate_hz: int | None = None,
                 one_cpu: bool = True, startup_max_s: float = 300.0, stream: TextIO | None = None) -> None:
        if not (isinstance(gcs_every, int) and 1 <= gcs_every <= 1000):
            raise ConfigError(f"gcs_every = {gcs_every!r}: expected a whole number of frames in 1..1000")
        super().__init__(one_cpu=one_cpu, startup_max_s=startup_max_s, stream=stream)
        self.firmware_path = firmware
        self.frame_rate_hz = frame_rate_hz
        self.extra_defaults = tuple(Path(p) for p in extra_defaults)
        self.gcs_every, self.speedup, self.home = gcs_every, float(speedup), home
        self.gcs = ArduPilotGcs(gcs, stream=self.stream)
        self.link = ArduPilotJsonSource(JsonConfig(port=0, pwm=pwm), announce=False, stream=self.stream)
        self._binary: Path | None = None
        self._k_gcs = 0
        #: ArduPilot's clock (s) when its MAVLink connection came
        self.connected_s: float | None = None

    @property
    def proto(self) -> ArduPilotJson | None:
        """The JSON protocol (the link's)."""
        return self.link.proto

    # -- RudderSource ------------------------------------------------------------------------
    def prepare(self, plant: Any, setup: Any):
        """Find the binary, bind the JSON (UDP) and MAVLink (TCP) sockets; cadence 1 step."""
        from dataclasses import replace

        self._binary = find_ardurover(self.firmware_path)
        pc = setup.plant
        rate = 1.0 / pc.physics_dt_s
        if abs(rate - round(rate)) > 1e-6:
            raise ConfigError(f"plant.physics_dt_s = {pc.physics_dt_s!r}: ArduPilot needs a whole number of Hz "
                              "(ardurover --rate)")
        if self.frame_rate_hz is not None:
            n = rate / self.frame_rate_hz
            if not (isinstance(self.frame_rate_hz, int) and self.frame_rate_hz > 0 and abs(n - round(n)) < 1e-9):
                raise ConfigError(f"frame_rate_hz = {self.frame_rate_hz!r}: expected a whole divisor of the physics "
                                  f"rate ({rate:g} Hz)")
        self.reference = setup.reference
        spf = None if self.frame_rate_hz is None else int(round(rate / self.frame_rate_hz))
        self.link.config = replace(self.link.config, steps_per_frame=spf)
        cadence = self.link.prepare(plant, setup)
        self.gcs.open()
        if self.home is None:
            self.home = Home(heading_deg=math.degrees(getattr(pc, "psi0_rad", 0.0)))
        return cadence

    def make_firmware(self, out_dir: Path) -> ArduRover:
        proto = self.proto
        return ArduRover(self._binary, out_dir / "ardurover", json_port=proto.port, mavlink_port=self.gcs.open(),
                         rate_hz=self.frame_rate_hz or int(round(1.0 / proto.dt)), home=self.home,
                         speedup=self.speedup, extra_defaults=self.extra_defaults)

    def connect(self, out_dir: Path, stop: Any) -> None:
        """The JSON link watches ardurover.  Its MAVLink connection (SERIAL1, opened while it
        boots, in lockstep) is taken by the exchanges, on the frame it comes (:meth:`_gcs`)."""
        self.link.start(out_dir, stop)
        self.proto.watch = self.firmware.exit_reason
        self.gcs.set_heading(self.reference(0.0))

    def _gcs(self, meas) -> None:
        """The GUIDED client on the lockstep: ArduPilot's connection taken on the frame it comes,
        then the client run every ``gcs_every`` frames, and on every frame while a command waits
        for its ACK (module docstring, "Repeatable runs" in docs/ardupilot.md)."""
        if self.gcs.link is None:
            if not self.gcs.poll_accept():
                if self.proto.clock_s > self.gcs.cfg.connect_max_s:
                    raise LinkClosed(f"ArduPilot did not connect its MAVLink port (SERIAL1) within "
                                     f"{self.gcs.cfg.connect_max_s:g} s of simulated time")
                return
            self.connected_s = self.proto.clock_s
            self._k_gcs = self.gcs_every - 1
        self._k_gcs += 1
        if self._k_gcs >= self.gcs_every or self.gcs.awaiting:
            self._k_gcs = 0
            self.gcs.set_heading(self.reference(max(0.0, float(meas.t))))
            self.gcs.update(self.proto.clock_s)           # ArduPilot's clock: continuous across a reset

    def exchange(self, meas: Any, k: int, last: bool) -> float:
        """The rudder for the next physics step; on the ``last`` one the held rudder (no I/O)."""
        if self.link.held(last):
            return self.link.exchange(meas, k, last)
        try:
            rudder = self.link.exchange(meas, k, last)
            self._gcs(meas)
        except LinkClosed as exc:
            why = self.gone(2.0)
            raise (exc if why is None else LinkClosed(f"ardurover {why} ({exc})")) from exc
        return rudder

    def steering(self) -> bool:
        return self.gcs.steering

    def statustext(self) -> list[tuple[float, str]]:
        return self.gcs.statustext

    def row(self, meas: Any) -> tuple[float, dict[str, float]]:
        psi_ref, cols = self.link.row(meas)
        att = self.gcs.attitude
        return psi_ref, {**cols, "armed": float(self.gcs.armed), "guided": float(self.gcs.custom_mode == 15),
                         "ap_yaw": att[2] if att else math.nan}

    def link_faults(self) -> dict[str, Any] | None:
        return (self.proto.summary().get("faults") or {}) if self.proto else {}

    def source_metrics(self) -> dict[str, Any]:
        return {"cpu": self.cpu, "json": self.proto.summary() if self.proto else None,
                "gcs": {**self.gcs.summary(), "connected_s": self.connected_s}}

    def firmware_metrics(self) -> dict[str, Any]:
        fw = self.firmware
        return {"binary": str(fw.binary), "run_dir": str(fw.run_dir), "logs": str(fw.run_dir / "logs"),
                "exit": fw.exit_reason()}

    def firmware_stop_options(self) -> dict[str, Any]:
        proto = self.proto
        return {"keep_alive": proto.keep_alive if proto is not None and proto.sock is not None else None}

    def close_client(self) -> None:
        self.gcs.close()


def run_ardupilot(sc, *, firmware: str | Path | None = None, duration_s: float | None = None,
                  out_dir: str | Path | None = None, seed: int | None = None, plots: bool = True,
                  progress: bool | None = None, stream: TextIO | None = None):
    """``odrc run --controller ardupilot``: scenario ``sc`` flown by ArduPilot Rover SITL.

    Starts ``ardurover`` (``firmware``, default ``$ODRC_ARDUPILOT_ROVER``) in
    ``<out>/ardurover/``, runs its start-up in lockstep before the scenario's t = 0
    (:meth:`ArduPilotSource.warmup`; its length is ``startup_s`` in ``metrics.json``), then
    the scenario through :func:`odrc.run_loop.run_loop` with the heading targets of the
    scenario's reference.  Returns an :class:`odrc.run_loop.RunResult`; a missing binary is a
    one-line :class:`ConfigError` before anything is written.
    """
    return run_source(sc, ArduPilotSource(firmware, stream=stream), "ardupilot", duration_s=duration_s,
                      out_dir=out_dir, seed=seed, plots=plots, progress=progress, stream=stream)


def run_ardupilot_case(sc, *, duration_s: float | None = None, seed: int | None = None,
                       out_dir: str | Path | None = None, plots: bool = False, progress: bool | None = False,
                       firmware: str | Path | None = None):
    """A headless ardupilot run for ``odrc compare``, ``regress`` and ``sweep`` (the ``run_case`` of
    :data:`hil.cli.ARDUPILOT_PILOT`): :func:`run_ardupilot` with the firmware's chatter in
    ``<out>/ardupilot.txt`` instead of stderr.  Every call starts its own ardurover (its own
    instance number and ports), so parallel workers run separate firmware instances."""
    out = Path(out_dir) if out_dir is not None else None
    if out is None:
        from odrc.runner import default_out_dir

        out = default_out_dir(sc, "ardupilot")
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "ardupilot.txt", "w", encoding="utf-8") as chatter:
        return run_ardupilot(sc, firmware=firmware, duration_s=duration_s, out_dir=out, seed=seed, plots=plots,
                             progress=progress, stream=chatter)
