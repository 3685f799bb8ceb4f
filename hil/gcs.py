"""The autopilot's ground-station link: MAVLink 2 over UDP, for MAVProxy or QGroundControl.

Like PX4 SITL, the autopilot binds a UDP socket on ``bind_host`` (127.0.0.1 by default, any
port) and sends to the GCS at ``target`` (127.0.0.1:14550, where QGroundControl listens and
where ``mavproxy.py --master udp:127.0.0.1:14550`` listens); it also answers whichever
address last sent it a packet.  Sent at wall-clock rates (a GCS lives in real time, the
simulation may run faster): HEARTBEAT 1 Hz (MAV_TYPE_SUBMARINE), ATTITUDE 10 Hz,
GLOBAL_POSITION_INT 5 Hz, VFR_HUD 4 Hz.

Commands (COMMAND_LONG, each answered with COMMAND_ACK):

* MAV_CMD_COMPONENT_ARM_DISARM (400): param1 = 1 arm, 0 disarm;
* MAV_CMD_CONDITION_YAW (115): param1 target heading (deg), param3 direction (-1 = counter
  clockwise, 1 = clockwise; only for relative), param4 = 0 absolute, 1 relative.  The new
  heading replaces the scenario's reference from then on;
* anything else: MAV_RESULT_UNSUPPORTED.
"""

from __future__ import annotations

import math
import socket
import time
from dataclasses import dataclass
from typing import Callable

from pymavlink.dialects.v20 import common as mavlink2

from odrc.errors import ConfigError

from .link import LinkStats, MavParser, is_loopback

RATES_HZ = {"heartbeat": 1.0, "attitude": 10.0, "position": 5.0, "vfr_hud": 4.0}


@dataclass
class Telemetry:
    """What the GCS is shown (NED, rad, m, m/s)."""

    t: float = 0.0
    roll: float = 0.0
    pitch: float = 0.0
    psi: float = 0.0
    p: float = 0.0
    q: float = 0.0
    r: float = 0.0
    lat_e7: int = 0
    lon_e7: int = 0
    alt_mm: int = 0
    depth_m: float = 0.0
    vn: float = 0.0
    ve: float = 0.0
    vd: float = 0.0
    throttle: float = 0.0


class GcsLink:
    """UDP MAVLink to a ground station (module docstring).

    Parameters
    ----------
    target : (host, port)
    bind_host : str
    allow_remote : bool
        A non-loopback target or bind address needs it.
    on_arm : callable (bool) -> bool
        Arm (True) / disarm (False); returns whether accepted.
    on_heading : callable (psi_rad) -> None
    current_heading : callable () -> psi_rad (for relative CONDITION_YAW)
    """

    def __init__(self, target: tuple[str, int], *, bind_host: str = "127.0.0.1", bind_port: int = 0,
                 allow_remote: bool = False, system_id: int = 1, component_id: int = 1,
                 on_arm: Callable[[bool], bool], on_heading: Callable[[float], None],
                 current_heading: Callable[[], float]) -> None:
        for name, host in (("--gcs", target[0]), ("--gcs-bind", bind_host)):
            if not is_loopback(host) and not allow_remote:
                raise ConfigError(f"{name} address {host!r} is not a loopback address; pass --allow-remote "
                                  "to talk to a ground station on another machine")
        self.target = (target[0], int(target[1]))
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((bind_host, bind_port))
        self.sock.setblocking(False)
        self.mav = mavlink2.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self.mav.robust_parsing = True
        self.stats = LinkStats()
        self._parser = MavParser(self.mav, self.stats)
        self.peer: tuple[str, int] | None = None
        self.on_arm, self.on_heading, self.current_heading = on_arm, on_heading, current_heading
        self._next = {k: 0.0 for k in RATES_HZ}
        self.commands: dict[str, int] = {}
        self.sysid = system_id

    @property
    def address(self) -> tuple[str, int]:
        return self.sock.getsockname()[:2]

    def _send(self, msg) -> None:
        data = msg.pack(self.mav)
        dests = {self.target}
        if self.peer is not None:
            dests.add(self.peer)
        for d in dests:
            try:
                self.sock.sendto(data, d)
            except OSError:
                pass
        self.stats.messages_sent += 1

    def poll(self) -> None:
        """Read and handle every datagram waiting."""
        while True:
            try:
                data, addr = self.sock.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            self.peer = addr[:2]
            for m in self._parser.feed(data):
                if m.get_type() == "COMMAND_LONG":
                    self._command(m)

    def _ack(self, cmd: int, result: int, src) -> None:
        self._send(self.mav.command_ack_encode(cmd, result, 0, 0, src.get_srcSystem(), src.get_srcComponent()))

    def _command(self, m) -> None:
        if m.target_system not in (0, self.sysid):
            return
        c = int(m.command)
        ok = mavlink2.MAV_RESULT_ACCEPTED
        if c == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM:
            accepted = self.on_arm(bool(round(m.param1)))
            self.commands["arm_disarm"] = self.commands.get("arm_disarm", 0) + 1
            self._ack(c, ok if accepted else mavlink2.MAV_RESULT_DENIED, m)
        elif c == mavlink2.MAV_CMD_CONDITION_YAW:
            angle, direction, relative = float(m.param1), float(m.param3), float(m.param4)
            if not (math.isfinite(angle) and math.isfinite(direction)):
                self._ack(c, mavlink2.MAV_RESULT_DENIED, m)
                return
            if relative:
                target = self.current_heading() + math.radians(angle) * (-1.0 if direction < 0 else 1.0)
            else:
                target = math.radians(angle)
            self.on_heading(math.remainder(target, 2 * math.pi))
            self.commands["condition_yaw"] = self.commands.get("condition_yaw", 0) + 1
            self._ack(c, ok, m)
        else:
            self.commands["unsupported"] = self.commands.get("unsupported", 0) + 1
            self._ack(c, mavlink2.MAV_RESULT_UNSUPPORTED, m)

    def telemetry(self, tm: Telemetry, armed: bool, guided: bool) -> None:
        """Send whatever is due now (wall-clock rates)."""
        now = time.monotonic()
        due = [k for k, t in self._next.items() if now >= t]
        for k in due:
            self._next[k] = now + 1.0 / RATES_HZ[k]
        ms = int(max(0.0, tm.t) * 1000) & 0xFFFFFFFF
        if "heartbeat" in due:
            mode = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink2.MAV_MODE_FLAG_AUTO_ENABLED
            if guided:
                mode |= mavlink2.MAV_MODE_FLAG_GUIDED_ENABLED
            if armed:
                mode |= mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
            self._send(self.mav.heartbeat_encode(mavlink2.MAV_TYPE_SUBMARINE, mavlink2.MAV_AUTOPILOT_GENERIC, mode, 0,
                                                 mavlink2.MAV_STATE_ACTIVE if armed else mavlink2.MAV_STATE_STANDBY))
        if "attitude" in due:
            self._send(self.mav.attitude_encode(ms, tm.roll, tm.pitch, tm.psi, tm.p, tm.q, tm.r))
        hdg_cdeg = int(round(math.degrees(tm.psi) * 100)) % 36000
        if "position" in due:
            c16 = lambda x: int(max(-32768, min(32767, round(x * 100))))  # noqa: E731
            self._send(self.mav.global_position_int_encode(ms, tm.lat_e7, tm.lon_e7, tm.alt_mm,
                                                           int(round(-tm.depth_m * 1000)), c16(tm.vn), c16(tm.ve),
                                                           c16(tm.vd), hdg_cdeg))
        if "vfr_hud" in due:
            gs = math.hypot(tm.vn, tm.ve)
            self._send(self.mav.vfr_hud_encode(gs, gs, hdg_cdeg // 100, int(round(100 * abs(tm.throttle))),
                                               -tm.depth_m, -tm.vd))

    def close(self) -> None:
        self.sock.close()
