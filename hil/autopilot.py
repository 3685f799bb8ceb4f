"""Our heading autopilot over MAVLink: plays PX4's side of the simulator protocol.

It is the TCP client of the bridge (``odrc hil``), as PX4's ``simulator_mavlink`` is:

1. connect, retrying every ``retry_interval_s`` until ``connect_timeout_s`` (PX4 retries every
   500 us, forever), with ``TCP_NODELAY``;
2. ask for the streams it needs with COMMAND_LONG SET_MESSAGE_INTERVAL, then send one HEARTBEAT
   (PX4 sends one HEARTBEAT and one SET_MESSAGE_INTERVAL for HIL_STATE_QUATERNION);
3. answer *every* HIL_SENSOR with a HIL_ACTUATOR_CONTROLS stamped with that sensor's
   ``time_usec`` (lockstep flag set; mode 1, or 129 when armed), steering in
   ``controls[steering]``; the controller itself runs every control period of the scenario
   (``plant.control_dt_s``) and its command is held in between, so the answer to a sensor
   message between two control instants repeats the held command.  At each control instant
   it also sends NAMED_VALUE_FLOAT ``psi_ref`` and ``psi_i`` for the bridge's log.

What the controller sees (``state``):

* ``truth``: heading and yaw rate from HIL_STATE_QUATERNION; sway relative to the water, the
  plant's measured v_dot and r_dot and the rudder angle from the DEBUG_FLOAT_ARRAY
  "odrc_truth" (:func:`hil.protocol.odrc_truth`), both asked for with SET_MESSAGE_INTERVAL at
  the control period (the controller reads them only at the control instants)
  (HIL_STATE_QUATERNION's own velocities are int16 cm/s, too coarse for a sway of a few
  cm/s, and no standard message carries the rest).  The controller then sees what it sees
  in process, rounded to float32.
* ``estimated``: only HIL_SENSOR and HIL_GPS, through :mod:`hil.estimator`; the rudder
  angle is the autopilot's own command passed through a model of the servo's rate limit.

A ground-station link (:mod:`hil.gcs`) shows the vehicle to MAVProxy / QGroundControl and
takes arming and heading commands.

Steering sign: ``steering = steering_sign * rudder / rudder_limit`` with the sign of
:func:`hil.protocol.steering_sign`, so positive steering always turns to starboard, as for
PX4; the bridge applies the inverse.
"""

from __future__ import annotations

import math
import os
import select
import socket
import sys
import time
from dataclasses import dataclass, field
from typing import Any, TextIO

from odrc.controllers.base import ControllerError, checked_command
from odrc.controllers.registry import AUTOPILOT_NAMES, check_name
from odrc.errors import ConfigError

from . import protocol as P
from .bridge_defaults import AUTOPILOT_STATES
from .estimator import ControllerMeasurement, EstimatorGains, HeadingSwayEstimator
from .frames import quat_to_euler
from .gcs import GcsLink, Telemetry
from .link import LINK_ID_AUTOPILOT, LinkClosed, LinkStats, MavlinkLink, is_loopback, new_mavlink
from .sensors import EARTH_FIELD, MAG_BITS, MagneticField

STATES = AUTOPILOT_STATES
AUTOPILOT_CONTROLLERS = AUTOPILOT_NAMES  # the registry's on_autopilot entries

EXIT_OK, EXIT_FAILED, EXIT_INTERRUPTED = 0, 1, 130


@dataclass(frozen=True)
class AutopilotConfig:
    """Options of :class:`MavlinkAutopilot` (times in s of wall time)."""

    host: str = "127.0.0.1"
    port: int = 4560
    allow_remote: bool = False
    controller: str = "odrc"
    state: str = "truth"
    auto_arm: bool = True
    connect_timeout_s: float = 60.0
    retry_interval_s: float = 0.01
    idle_timeout_s: float = 10.0
    gcs: tuple[str, int] | None = ("127.0.0.1", 14550)
    gcs_bind: str = "127.0.0.1"
    signing_key: bytes | None = None
    channels: P.ChannelMap = field(default_factory=P.ChannelMap)
    mag_field: MagneticField = EARTH_FIELD
    gains: EstimatorGains = field(default_factory=EstimatorGains)
    system_id: int = 1
    component_id: int = 1
    spin_s: float = 0.0

    def __post_init__(self) -> None:
        if self.state not in STATES:
            raise ConfigError(f"state = {self.state!r}: expected one of {', '.join(STATES)}")
        check_name("controller", self.controller, AUTOPILOT_CONTROLLERS)
        if not is_loopback(self.host) and not self.allow_remote:
            raise ConfigError(f"--connect address {self.host!r} is not a loopback address; pass --allow-remote "
                              "to connect to a simulator on another machine")
        for name, host in (("--gcs", self.gcs[0] if self.gcs else "127.0.0.1"), ("--gcs-bind", self.gcs_bind)):
            if not is_loopback(host) and not self.allow_remote:
                raise ConfigError(f"{name} address {host!r} is not a loopback address; pass --allow-remote "
                                  "to talk to a ground station on another machine")


class SteerableReference:
    """psi_ref(t): the scenario's schedule until a ground station sets a heading."""

    def __init__(self, base) -> None:
        self.base = base
        self.override: float | None = None

    def __call__(self, t: float) -> float:
        return self.base(t) if self.override is None else self.override


class MavlinkAutopilot:
    """See the module docstring.  ``run()`` returns a process exit code."""

    def __init__(self, sc, config: AutopilotConfig, *, seed: int | None = None, stream: TextIO | None = None) -> None:
        from odrc.controllers import make_controller
        from odrc.runner import prepare_run

        self.cfg = config
        self.stream = stream if stream is not None else sys.stderr
        setup = prepare_run(sc, seed=seed)  # the same design, plant and reference as the bridge's
        design, pcfg = setup.design, setup.plant
        self.limit = pcfg.rudder_limit_rad
        self.rate = pcfg.rudder_rate_rad_s
        self.sign = P.steering_sign(design.model)
        self.control_dt = sc.sections["plant"]["control_dt_s"]
        self.ctrl_us = int(round(self.control_dt * 1e6))
        self.reference = SteerableReference(setup.reference)
        self.ctrl = make_controller(config.controller, design, dt=self.control_dt, reference=self.reference,
                                    rudder_limit_rad=self.limit, rudder_rate_rad_s=self.rate,
                                    **sc.controller_options(config.controller))
        self.estimator = HeadingSwayEstimator(config.mag_field, pcfg.speed_m_s, config.gains)
        self.stats = LinkStats()
        self.link: MavlinkLink | None = None
        self.gcs: GcsLink | None = None
        self.armed = False
        self.guided = False
        self.rudder_cmd = 0.0
        self.rudder_model = 0.0
        self.steering = 0.0
        self._next_us: int | None = None
        self._t_last: float | None = None
        self._gps_t: float | None = None
        self._truth: dict[str, Any] = {}
        self.sensor_messages = 0
        self.updates = 0
        self.telemetry = Telemetry()

    # -- helpers ---------------------------------------------------------------------------
    def _say(self, text: str) -> None:
        print(f"odrc autopilot: {text}", file=self.stream, flush=True)

    def arm(self, on: bool) -> bool:
        if on and not self.armed:
            self.ctrl.reset()
            self._next_us = None
        self.armed = bool(on)
        self._say("armed" if on else "disarmed")
        return True

    def set_heading(self, psi: float) -> None:
        self.reference.override = float(psi)
        self.guided = True
        self._say(f"heading reference set to {math.degrees(psi):.1f} deg by the ground station")

    def connect(self) -> socket.socket:
        cfg = self.cfg
        deadline = time.monotonic() + cfg.connect_timeout_s
        announced = False
        while True:
            s = socket.socket(socket.AF_INET6 if ":" in cfg.host else socket.AF_INET, socket.SOCK_STREAM)
            s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            try:
                s.connect((cfg.host, cfg.port))
                self._say(f"simulator connected on tcp:{cfg.host}:{cfg.port}")
                return s
            except OSError:
                s.close()
            if not announced:
                self._say(f"waiting for the simulator to accept a connection on tcp:{cfg.host}:{cfg.port}")
                announced = True
            if time.monotonic() >= deadline:
                raise ConnectionError(f"no simulator on tcp:{cfg.host}:{cfg.port} within {cfg.connect_timeout_s:g} s")
            time.sleep(cfg.retry_interval_s)

    def _handshake(self) -> None:
        mav = self.link.mav
        m2 = P.mavlink2
        # truth is needed at the control instants only: ask for it at the control period
        period = float(self.ctrl_us)
        want = {P.MSG_HIL_STATE_QUATERNION: period if self.cfg.state == "truth" else -1.0}
        if self.cfg.state == "truth":
            want[P.MSG_DEBUG_FLOAT_ARRAY] = period
        msgs = [mav.command_long_encode(0, 0, m2.MAV_CMD_SET_MESSAGE_INTERVAL, 0, float(mid), interval, 0, 0, 0, 0, 0)
                for mid, interval in want.items()]
        msgs.append(mav.heartbeat_encode(m2.MAV_TYPE_SUBMARINE, m2.MAV_AUTOPILOT_GENERIC,
                                         m2.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0, 0, 0))
        self.link.send(msgs)

    # -- the measurement -------------------------------------------------------------------
    def _truth_state(self, t: float) -> ControllerMeasurement | None:
        tr = self._truth
        if "q" not in tr:
            return None
        roll, pitch, psi = quat_to_euler(tr["q"])
        extra = tr.get("extra")
        if extra is None:                     # no odrc_truth: HIL_STATE_QUATERNION's cm/s velocity
            vn, ve = tr.get("vel_ned", (0.0, 0.0))
            v = -math.sin(psi) * vn + math.cos(psi) * ve
            return ControllerMeasurement(t=t, psi=psi, r=tr["r"], v=v, rudder=self.rudder_model, roll=roll, pitch=pitch)
        return ControllerMeasurement(t=t, psi=psi, r=tr["r"], v=extra["v"], rudder=extra["rudder"], roll=roll, pitch=pitch,
                          v_dot=extra["v_dot"], r_dot=extra["r_dot"])

    def _measurement(self, t: float):
        if self.cfg.state == "truth":
            return self._truth_state(t)
        if not self.estimator.ready:
            return None
        return self.estimator.state(t, self.rudder_model)

    # -- message handling ------------------------------------------------------------------
    def _on_sensor(self, msg) -> list:
        t_us = int(msg.time_usec)
        t = P.sim_time_s(t_us)
        self.sensor_messages += 1
        if self._t_last is not None and t < self._t_last:
            self._say(f"simulation time went back from {self._t_last:.3f} s to {t:.3f} s: restarting the controller")
            self.ctrl.reset()
            self.estimator.reset()
            self._next_us = None
        h = 0.0 if self._t_last is None else max(0.0, t - self._t_last)
        self._t_last = t
        step = max(-self.rate * h, min(self.rate * h, self.rudder_cmd - self.rudder_model)) if h else 0.0
        self.rudder_model += step
        if self.cfg.state == "estimated":
            mag = (msg.xmag, msg.ymag, msg.zmag) if (msg.fields_updated & MAG_BITS) == MAG_BITS else None
            self.estimator.update_imu(t, (msg.xgyro, msg.ygyro, msg.zgyro), (msg.xacc, msg.yacc, msg.zacc), mag)
        out = []
        mav = self.link.mav
        rel = t_us - P.TIME_OFFSET_US
        if self._next_us is None:          # control instants on the grid t = j control_dt
            self._next_us = -(-rel // self.ctrl_us) * self.ctrl_us
        if rel >= self._next_us:
            self._next_us = (rel // self.ctrl_us + 1) * self.ctrl_us
            meas = self._measurement(t)
            if self.armed and meas is not None:
                # as in process: a controller that raises or returns NaN / inf ends the run
                self.rudder_cmd = checked_command(self.ctrl, t, meas, self.cfg.controller)
                self.updates += 1
                ms = int(t * 1000) & 0xFFFFFFFF
                out.append(mav.named_value_float_encode(ms, b"psi_ref", float(self.reference(t))))
                psi_i = getattr(self.ctrl, "psi_I", None)
                if psi_i is not None:
                    out.append(mav.named_value_float_encode(ms, b"psi_i", float(psi_i)))
            else:
                self.rudder_cmd = 0.0
            self.steering = max(-1.0, min(1.0, self.sign * self.rudder_cmd / self.limit))
            if meas is not None:
                self._update_telemetry(meas)
        controls = [0.0] * 16
        if self.armed:
            controls[self.cfg.channels.steering] = -self.steering if self.cfg.channels.steering_reversed else self.steering
        mode = P.MODE_FLAG_CUSTOM_MODE_ENABLED | (P.MODE_FLAG_SAFETY_ARMED if self.armed else 0)
        out.append(mav.hil_actuator_controls_encode(t_us, controls, mode, P.ACTUATOR_FLAG_LOCKSTEP))
        return out

    def _update_telemetry(self, meas) -> None:
        tm = self.telemetry
        tm.t, tm.psi, tm.r = meas.t, meas.psi, meas.r
        tm.roll, tm.pitch = getattr(meas, "roll", 0.0), getattr(meas, "pitch", 0.0)

    def _handle(self, msg) -> list:
        mid = msg.get_msgId()
        if mid == P.MSG_HIL_SENSOR:
            if int(msg.id) != 0:
                return []
            return self._on_sensor(msg)
        tr = self._truth
        if mid == P.MSG_HIL_STATE_QUATERNION:
            if self.cfg.state == "truth":
                tr["q"] = tuple(msg.attitude_quaternion)
                tr["r"] = float(msg.yawspeed)
                tr["vel_ned"] = (msg.vx / 100.0, msg.vy / 100.0)
            tm = self.telemetry
            tm.lat_e7, tm.lon_e7, tm.alt_mm = msg.lat, msg.lon, msg.alt
            tm.vn, tm.ve, tm.vd = msg.vx / 100.0, msg.vy / 100.0, msg.vz / 100.0
            tm.depth_m = -msg.alt / 1000.0
        elif mid == P.MSG_DEBUG_FLOAT_ARRAY:
            if self.cfg.state == "truth":
                extra = P.decode_truth(msg)
                if extra is not None:
                    tr["extra"] = extra
        elif mid == P.MSG_HIL_GPS:
            t = self._t_last if self._t_last is not None else 0.0
            vn, ve = msg.vn / 100.0, msg.ve / 100.0
            if self.cfg.state == "estimated":
                dt = 0.2 if self._gps_t is None else max(1e-3, t - self._gps_t)
                self.estimator.update_gps(vn, ve, dt)
                tm = self.telemetry
                tm.lat_e7, tm.lon_e7, tm.alt_mm = msg.lat, msg.lon, msg.alt
                tm.vn, tm.ve, tm.vd = vn, ve, msg.vd / 100.0
                tm.depth_m = -msg.alt / 1000.0
            self._gps_t = t
        return []

    # -- main loop -------------------------------------------------------------------------
    def run(self) -> int:
        cfg = self.cfg
        from odrc.stop import Terminated, signals_raise

        code = EXIT_OK
        fatal = None
        try:
            with signals_raise():
                if cfg.gcs is not None:
                    self.gcs = GcsLink(cfg.gcs, bind_host=cfg.gcs_bind, allow_remote=cfg.allow_remote,
                                       system_id=cfg.system_id, component_id=cfg.component_id,
                                       on_arm=self.arm, on_heading=self.set_heading,
                                       current_heading=lambda: self.telemetry.psi)
                    self._say(f"ground station link: udp {self.gcs.address[0]}:{self.gcs.address[1]} -> "
                              f"{cfg.gcs[0]}:{cfg.gcs[1]}")
                if hasattr(os, "sched_getaffinity"):
                    self._say(f"running on CPUs {sorted(os.sched_getaffinity(0))}")
                sock = self.connect()
                mav = new_mavlink(cfg.system_id, cfg.component_id, signing_key=cfg.signing_key,
                                  link_id=LINK_ID_AUTOPILOT)
                self.link = MavlinkLink(sock, mav, self.stats, spin_s=cfg.spin_s)
                if cfg.auto_arm:
                    self.arm(True)
                self._handshake()
                code = self._loop()
        except (KeyboardInterrupt, Terminated) as exc:
            self._say(f"stopped by {'Ctrl-C' if isinstance(exc, KeyboardInterrupt) else exc}")
            code = EXIT_INTERRUPTED
        except ConnectionError as exc:
            self._say(str(exc))
            code = EXIT_FAILED
        except ControllerError as exc:
            fatal = f"error: {exc}"
            code = EXIT_FAILED
        finally:
            if self.link is not None:
                self.link.close()
            if self.gcs is not None:
                self.gcs.close()
            self._say(f"{self.sensor_messages} sensor messages answered, {self.updates} control updates; "
                      f"link: {self.stats.messages_received} received, {self.stats.parse_faults} parse faults, "
                      f"{self.stats.bad_signature + self.stats.unsigned_rejected} signature faults")
            if fatal is not None:
                self._say(fatal)        # last: the bridge reports the child's last line as why it ended
        return code

    def _loop(self) -> int:
        link, gcs = self.link, self.gcs
        socks = [link.sock] + ([gcs.sock] if gcs is not None else [])
        last_rx = time.monotonic()
        while True:
            try:
                msgs = link.receive(self.cfg.spin_s)          # spins at most spin_s, never blocks
                r = [link.sock] if msgs else []
                if not msgs:
                    r, _, _ = select.select(socks, [], [], 0.1)
                    if link.sock in r:
                        msgs = link.receive(0.0)
            except LinkClosed as exc:
                self._say(f"simulator link closed ({exc})")
                return EXIT_OK
            now = time.monotonic()
            if msgs:
                last_rx = now
                out = []
                for m in msgs:
                    out.extend(self._handle(m))
                if out:
                    try:
                        link.send(out)
                    except LinkClosed as exc:
                        self._say(f"simulator link closed ({exc})")
                        return EXIT_OK
            elif now - last_rx > self.cfg.idle_timeout_s:
                self._say(f"nothing from the simulator for {self.cfg.idle_timeout_s:g} s; giving up")
                return EXIT_FAILED
            if gcs is not None:
                if gcs.sock in r:
                    gcs.poll()
                gcs.telemetry(self.telemetry, self.armed, self.guided)
