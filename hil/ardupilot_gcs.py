"""The MAVLink client that takes ArduPilot Rover SITL from boot to steering a heading.

ArduPilot's SERIAL0 connects out to our TCP listener (``--serial0
tcpclient:127.0.0.1:PORT``, :mod:`hil.ardupilot_firmware`); everything here is driven by the run
loop's *simulated* time: :meth:`ArduPilotGcs.update` is called with ``t_sim`` (for example
once per lockstep frame), reads what has arrived without blocking, advances the phases and
sends what is due.  No threads, no wall-clock timers (ArduPilot's own timeouts run on the
same simulated clock in lockstep).

Phases (:attr:`ArduPilotGcs.phase`):

1. ``wait_ekf``: send HEARTBEAT (1 Hz) and SET_MESSAGE_INTERVAL for EKF_STATUS_REPORT,
   SYS_STATUS and ATTITUDE; wait until the EKF uses GPS -- EKF_STATUS_REPORT with
   ``EKF_POS_HORIZ_ABS`` and without ``EKF_CONST_POS_MODE`` -- and SYS_STATUS reports the
   pre-arm checks healthy (``MAV_SYS_STATUS_PREARM_CHECK``).  Arming earlier ends in an EKF
   failsafe (HOLD).
2. ``set_mode``: MAV_CMD_DO_SET_MODE (custom mode 15, GUIDED), then wait for its COMMAND_ACK:
   ``MAV_RESULT_ACCEPTED`` is sent by ArduPilot only once the mode has changed
   (``GCS_MAVLINK::handle_command_do_set_mode`` -> ``_set_mode_common``); a refusal, or no
   ACK within ``retry_s``, sends it again.  The phase moves on when the HEARTBEAT says GUIDED.
3. ``arm``: MAV_CMD_COMPONENT_ARM_DISARM (param1 = 1), then wait for its COMMAND_ACK in the
   same way (``ACCEPTED`` only once ``AP_Arming::arm`` has armed; refusals also arrive as
   STATUSTEXT and are kept).  The phase moves on when the HEARTBEAT (1 Hz) says armed.
4. ``steer``: SET_ATTITUDE_TARGET every ``target_period_s``: the heading as a yaw-only
   quaternion (NED), ``type_mask`` = ignore body rates (7) so that Rover takes the heading
   from the quaternion, ``thrust`` = target speed / WP_SPEED (> 0: at zero commanded speed
   Rover may reverse its steering).  GUIDED stops the boat after 3 s without a target, so
   the default period (0.2 s) refreshes it 15 times inside that.

While a mode or arm command waits for its ACK, :attr:`ArduPilotGcs.awaiting` is true and the
source reads the link on every frame (instead of every ``gcs_every``), so the ACK is seen on
the frame after ArduPilot sent it.

The simulated time of each milestone is kept in :attr:`ArduPilotGcs.milestones`
(``gps_detected``, ``ekf_origin``, ``ekf_using_gps``, ``prearm_ok``, ``guided_sent``,
``guided_ack``, ``guided`` (HEARTBEAT), ``arm_sent``, ``armed_ack``, ``armed`` (HEARTBEAT)).  Repeatability (``docs/ardupilot.md``,
"Repeatable runs"): everything here runs on ArduPilot's simulated clock, and what ArduPilot
reads from the link, and when, is fixed by the lockstep (:mod:`hil.ardupilot_firmware`).
"""

from __future__ import annotations

import math
import select
import socket
import sys
import time
from dataclasses import dataclass
from typing import TextIO

from pymavlink.dialects.v20 import ardupilotmega as apm

from odrc.errors import ConfigError, check_range

from .link import LinkClosed, LinkStats, MavlinkLink, TlogWriter

ROVER_MODE_GUIDED = 15
#: SET_ATTITUDE_TARGET.type_mask: ignore roll, pitch and yaw rate (use the quaternion and thrust).
ATT_IGNORE_BODY_RATES = 0b111
PHASES = ("wait_ekf", "set_mode", "arm", "steer")


@dataclass(frozen=True)
class GcsConfig:
    """Options of :class:`ArduPilotGcs` (``*_s`` in simulated seconds unless marked wall).

    Attributes
    ----------
    host, port : our TCP listener (port 0 = a free one).
    system_id, component_id : our MAVLink address (a GCS: 255 / 190, as MAVProxy).
    target_system, target_component : ArduPilot's (1 / 1).
    heartbeat_period_s : our HEARTBEAT period.
    retry_s : repeat a mode or arm command this often until it takes.
    target_period_s : SET_ATTITUDE_TARGET refresh (GUIDED's timeout is 3 s).
    thrust : SET_ATTITUDE_TARGET.thrust, a fraction of WP_SPEED, in (0, 1].
    auto_arm : go on from ``wait_ekf`` to GUIDED and arming by itself.
    accept_timeout_wall_s : bound of :meth:`ArduPilotGcs.accept`, a blocking wait for
        ArduPilot's connection (wall).
    connect_max_s : bound of the wait for ArduPilot's connection in simulated seconds, when
        the source polls for it frame by frame (:meth:`ArduPilotGcs.poll_accept`): ArduPilot
        opens its SERIAL1 while it boots, which takes physics frames.
    """

    host: str = "127.0.0.1"
    port: int = 0
    system_id: int = 255
    component_id: int = 190
    target_system: int = 1
    target_component: int = 1
    heartbeat_period_s: float = 1.0
    retry_s: float = 1.0
    target_period_s: float = 0.2
    thrust: float = 1.0
    auto_arm: bool = True
    accept_timeout_wall_s: float = 30.0
    connect_max_s: float = 30.0

    def __post_init__(self) -> None:
        check_range("target_period_s", self.target_period_s, 0.0, 2.5, low_open=True)
        check_range("thrust", self.thrust, 0.0, 1.0, low_open=True)
        check_range("retry_s", self.retry_s, 0.0, 60.0, low_open=True)
        check_range("heartbeat_period_s", self.heartbeat_period_s, 0.0, 60.0, low_open=True)
        check_range("accept_timeout_wall_s", self.accept_timeout_wall_s, 0.0, 3600.0, low_open=True)
        check_range("connect_max_s", self.connect_max_s, 0.0, 3600.0, low_open=True)
        if not (isinstance(self.port, int) and 0 <= self.port <= 65535):
            raise ConfigError(f"port = {self.port!r}: expected 0..65535")


def yaw_quaternion(psi_rad: float) -> list[float]:
    """[w, x, y, z] of a rotation by ``psi_rad`` about NED's down axis (heading, positive to starboard)."""
    return [math.cos(psi_rad / 2.0), 0.0, 0.0, math.sin(psi_rad / 2.0)]


class ArduPilotGcs:
    """Boot-to-GUIDED client of ArduPilot Rover (module docstring).

    Use: :meth:`open` -> port (pass it to :class:`hil.ardupilot_firmware.ArduRover`), start the firmware,
    :meth:`accept`, then :meth:`update` with the simulated time from the run loop;
    :meth:`set_heading` at any time; :meth:`close`.
    """

    def __init__(self, config: GcsConfig = GcsConfig(), *, tlog: TlogWriter | None = None,
                 stream: TextIO | None = None) -> None:
        self.cfg = config
        self.stream = stream if stream is not None else sys.stderr
        self.stats = LinkStats()
        self.tlog = tlog
        self.listener: socket.socket | None = None
        self.link: MavlinkLink | None = None
        self.phase = "wait_ekf"
        self.milestones: dict[str, float] = {}
        self.statustext: list[tuple[float, str]] = []
        self.heading_rad: float | None = None
        self.armed = False
        self.custom_mode: int | None = None
        self.ekf_flags = 0
        self.prearm_ok = False
        self.attitude: tuple[float, float, float] | None = None   # ArduPilot's roll, pitch, yaw (rad)
        self.targets_sent = 0
        self.commands_sent: dict[str, int] = {}
        self.acks: list[tuple[int, int]] = []
        self.last_update_t: float | None = None
        self.mode_changes: list[tuple[float, int | None, int]] = []
        self.max_target_gap_s = 0.0
        self._last_target_t: float | None = None
        self._next = {"heartbeat": 0.0, "retry": 0.0, "target": 0.0}
        self._requested = False
        #: the MAV_CMD sent and not acknowledged yet (mode or arm), with its phase
        self._awaiting: tuple[int, str] | None = None
        self.refusals: list[tuple[float, str, int]] = []

    # -- connection ----------------------------------------------------------------------
    def open(self) -> int:
        """Listen on ``host:port`` (127.0.0.1, a free port by default); returns the port."""
        if self.listener is None:
            s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                s.bind((self.cfg.host, self.cfg.port))
            except OSError as exc:
                s.close()
                raise ConfigError(f"ardupilot mavlink port tcp:{self.cfg.host}:{self.cfg.port}: cannot bind "
                                  f"({exc.strerror})") from None
            s.listen(1)
            self.listener = s
        return int(self.listener.getsockname()[1])

    def accept(self, watch=None, stop=None) -> None:
        """Wait (wall, ``accept_timeout_wall_s``) for ArduPilot to connect.

        ``watch`` () -> str or None: a reason string (the firmware exited) ends the wait;
        ``stop``: the run's :class:`odrc.stop.StopRequest` (Ctrl-C / SIGTERM end it too).
        Raises :class:`LinkClosed` on timeout.
        """
        if self.listener is None:
            self.open()
        deadline = time.monotonic() + self.cfg.accept_timeout_wall_s
        while True:
            if self.poll_accept(0.1):
                return
            if stop is not None:
                stop.check()
            why = watch() if watch is not None else None
            if why:
                raise LinkClosed(f"ArduPilot did not connect its MAVLink port: {why}")
            if time.monotonic() >= deadline:
                raise LinkClosed(f"ArduPilot did not connect its MAVLink port within "
                                 f"{self.cfg.accept_timeout_wall_s:g} s")

    def poll_accept(self, wait_s: float = 0.0) -> bool:
        """Take ArduPilot's connection if it is waiting (within ``wait_s``, wall); whether connected."""
        if self.link is not None:
            return True
        if self.listener is None:
            self.open()
        r, _, _ = select.select([self.listener], [], [], wait_s)
        if not r:
            return False
        sock, _ = self.listener.accept()
        mav = apm.MAVLink(None, srcSystem=self.cfg.system_id, srcComponent=self.cfg.component_id)
        mav.robust_parsing = True
        self.link = MavlinkLink(sock, mav, self.stats, self.tlog)
        return True

    def close(self) -> None:
        if self.link is not None:
            self.link.close()
            self.link = None
        if self.listener is not None:
            self.listener.close()
            self.listener = None

    def _say(self, text: str) -> None:
        print(f"odrc ardupilot-gcs: {text}", file=self.stream, flush=True)

    # -- the step ------------------------------------------------------------------------
    def set_heading(self, psi_rad: float) -> None:
        """The heading (rad, NED, from north, positive to starboard) to steer once armed."""
        if not math.isfinite(psi_rad):
            raise ConfigError(f"heading = {psi_rad!r}: expected a finite angle in rad")
        self.heading_rad = math.remainder(float(psi_rad), 2.0 * math.pi)

    @property
    def awaiting(self) -> bool:
        """A mode or arm command is out and ArduPilot has not acknowledged it yet."""
        return self._awaiting is not None

    @property
    def steering(self) -> bool:
        """Armed in GUIDED, with heading targets going out."""
        return self.phase == "steer" and self.armed and self.custom_mode == ROVER_MODE_GUIDED

    def update(self, t_sim: float) -> None:
        """Handle what has arrived, advance the phase, send what is due at ``t_sim``.

        Raises :class:`LinkClosed` if ArduPilot closed the connection.
        """
        link = self.link
        if link is None:
            raise LinkClosed("ArduPilot's MAVLink link is not connected")
        self.last_update_t = t_sim
        while True:
            msgs = link.receive(0.0)
            if not msgs:
                break
            for m in msgs:
                self._handle(m, t_sim)
        out = []
        mav = link.mav
        if t_sim >= self._next["heartbeat"]:
            self._next["heartbeat"] = t_sim + self.cfg.heartbeat_period_s
            out.append(mav.heartbeat_encode(apm.MAV_TYPE_GCS, apm.MAV_AUTOPILOT_INVALID, 0, 0, apm.MAV_STATE_ACTIVE))
        if not self._requested:
            self._requested = True
            for mid, hz in ((apm.MAVLINK_MSG_ID_EKF_STATUS_REPORT, 2.0), (apm.MAVLINK_MSG_ID_SYS_STATUS, 2.0),
                            (apm.MAVLINK_MSG_ID_ATTITUDE, 10.0)):
                out.append(self._command(apm.MAV_CMD_SET_MESSAGE_INTERVAL, mid, 1e6 / hz))
        out += self._advance(t_sim)
        if out:
            link.send(out)

    def _command(self, cmd: int, *params: float):
        name = apm.enums["MAV_CMD"][cmd].name if cmd in apm.enums["MAV_CMD"] else str(cmd)
        self.commands_sent[name] = self.commands_sent.get(name, 0) + 1
        p = list(params) + [0.0] * (7 - len(params))
        return self.link.mav.command_long_encode(self.cfg.target_system, self.cfg.target_component, cmd, 0, *p)

    def _mark(self, name: str, t_sim: float) -> None:
        if name not in self.milestones:
            self.milestones[name] = t_sim
            self._say(f"{name} at t = {t_sim:.2f} s (simulated)")

    def _advance(self, t_sim: float) -> list:
        out = []
        if self.phase == "wait_ekf":
            using_gps = (self.ekf_flags & apm.EKF_POS_HORIZ_ABS) and not (self.ekf_flags & apm.EKF_CONST_POS_MODE)
            if using_gps:
                self._mark("ekf_using_gps", t_sim)
            if self.prearm_ok:
                self._mark("prearm_ok", t_sim)
            if using_gps and self.prearm_ok and self.cfg.auto_arm:
                self.phase = "set_mode"
                self._next["retry"] = t_sim
        if self.phase == "set_mode":
            if self.custom_mode == ROVER_MODE_GUIDED:
                self._mark("guided", t_sim)
                self.phase = "arm"
                self._next["retry"] = t_sim
            elif t_sim >= self._next["retry"] and "guided_ack" not in self.milestones:   # done: the HEARTBEAT follows
                self._next["retry"] = t_sim + self.cfg.retry_s
                self._mark("guided_sent", t_sim)
                self._awaiting = (apm.MAV_CMD_DO_SET_MODE, "set_mode")
                out.append(self._command(apm.MAV_CMD_DO_SET_MODE, apm.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                         ROVER_MODE_GUIDED))
        if self.phase == "arm":
            if self.armed:
                self._mark("armed", t_sim)
                self.phase = "steer"
                self._next["target"] = t_sim
            elif t_sim >= self._next["retry"] and "armed_ack" not in self.milestones:
                self._next["retry"] = t_sim + self.cfg.retry_s
                self._mark("arm_sent", t_sim)
                self._awaiting = (apm.MAV_CMD_COMPONENT_ARM_DISARM, "arm")
                out.append(self._command(apm.MAV_CMD_COMPONENT_ARM_DISARM, 1.0))
        if self.phase in ("arm", "steer") and self.heading_rad is not None and t_sim >= self._next["target"]:
            # targets from GUIDED on, so the first armed frame already has one
            if self.custom_mode == ROVER_MODE_GUIDED:
                nxt = self._next["target"] + self.cfg.target_period_s   # on a fixed grid: no drift
                self._next["target"] = nxt if nxt > t_sim else t_sim + self.cfg.target_period_s
                if self._last_target_t is not None:
                    self.max_target_gap_s = max(self.max_target_gap_s, t_sim - self._last_target_t)
                self._last_target_t = t_sim
                out.append(self.link.mav.set_attitude_target_encode(
                    int(t_sim * 1000.0) & 0xFFFFFFFF, self.cfg.target_system, self.cfg.target_component,
                    ATT_IGNORE_BODY_RATES, yaw_quaternion(self.heading_rad), 0.0, 0.0, 0.0, self.cfg.thrust))
                self.targets_sent += 1
        return out

    def _handle(self, m, t_sim: float) -> None:
        t = m.get_type()
        if m.get_srcSystem() != self.cfg.target_system:
            return
        if t == "HEARTBEAT":
            if m.get_srcComponent() != self.cfg.target_component:
                return
            armed = bool(m.base_mode & apm.MAV_MODE_FLAG_SAFETY_ARMED)
            if m.custom_mode != self.custom_mode:
                self.mode_changes.append((t_sim, self.custom_mode, int(m.custom_mode)))
                self._say(f"mode {self.custom_mode} -> {m.custom_mode} at t = {t_sim:.2f} s")
            if self.armed and not armed:
                self._say(f"disarmed at t = {t_sim:.2f} s")
            self.armed, self.custom_mode = armed, int(m.custom_mode)
        elif t == "EKF_STATUS_REPORT":
            self.ekf_flags = int(m.flags)
        elif t == "SYS_STATUS":
            self.prearm_ok = bool(m.onboard_control_sensors_health & apm.MAV_SYS_STATUS_PREARM_CHECK)
        elif t == "ATTITUDE":
            self.attitude = (float(m.roll), float(m.pitch), float(m.yaw))
        elif t == "COMMAND_ACK":
            self.acks.append((int(m.command), int(m.result)))
            self._acked(int(m.command), int(m.result), t_sim)
        elif t == "STATUSTEXT":
            text = m.text if isinstance(m.text, str) else m.text.decode(errors="replace")
            text = text.rstrip("\x00")
            self.statustext.append((t_sim, text))
            if text.startswith("GPS 1: detected"):
                self._mark("gps_detected", t_sim)
            elif "origin set" in text:
                self._mark("ekf_origin", t_sim)
            elif "is using GPS" in text:
                self._mark("ekf_says_using_gps", t_sim)

    def _acked(self, command: int, result: int, t_sim: float) -> None:
        """ArduPilot's COMMAND_ACK of the command we wait for ends the wait: ACCEPTED means it is
        done (the mode changed, the vehicle armed; milestone ``guided_ack`` / ``armed_ack``); a
        refusal is kept and the command goes again at the next retry.  The phases still move
        on the HEARTBEAT's custom_mode and armed bit (the state the warm-up waits for), as
        before the ACKs were watched: ending the warm-up at the arm ACK, 0.94 s earlier,
        changed what the runs measure (the moderate sea's J 0.32 -> 43 with seed 1: ArduPilot's
        yaw estimate then sat 4-9 deg off the true heading; "Left to do" in docs/ardupilot.md)."""
        if self._awaiting is None or command != self._awaiting[0]:
            return
        phase = self._awaiting[1]
        self._awaiting = None
        if result != apm.MAV_RESULT_ACCEPTED:
            self.refusals.append((t_sim, phase, result))
            self._say(f"{phase} refused (MAV_RESULT {result}) at t = {t_sim:.3f} s")
            return
        self._mark({"set_mode": "guided_ack", "arm": "armed_ack"}[phase], t_sim)

    def summary(self) -> dict:
        """Phase, milestones (simulated s), commands, the last STATUSTEXTs and link counters."""
        return {"phase": self.phase, "armed": self.armed, "custom_mode": self.custom_mode,
                "milestones": dict(self.milestones), "targets_sent": self.targets_sent,
                "max_target_gap_s": self.max_target_gap_s, "mode_changes": list(self.mode_changes),
                "commands_sent": dict(self.commands_sent), "acks": list(self.acks[-20:]),
                "refusals": list(self.refusals[-20:]),
                "statustext": [f"{t:.2f} {s}" for t, s in self.statustext[-30:]],
                "link": self.stats.as_dict()}
