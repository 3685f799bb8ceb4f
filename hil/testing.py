"""Test doubles for the bridge: a fake PX4 written from PX4's source, a raw client, a bridge thread.

:class:`FakePx4` behaves like PX4 SITL's ``simulator_mavlink`` with a Rover-Ackermann
airframe (``SimulatorMavlink.cpp``, PX4 2023-10 tree, see ``hil/README.md``):

* it is the TCP client; each connect attempt uses a new socket with ``TCP_NODELAY`` and,
  on failure, sleeps 500 us and tries again (``run()`` L1120-1147);
* once connected it sends one HEARTBEAT (type 0, autopilot 12 = PX4, base_mode 0; L1050-1058)
  and one COMMAND_LONG SET_MESSAGE_INTERVAL(HIL_STATE_QUATERNION, 5000 us) with target 0/0
  (L1039-1048); nothing is signed;
* its clock is ``HIL_SENSOR.time_usec`` of id 0 (lockstep, L476-486);
* it sends no HIL_ACTUATOR_CONTROLS while booting; then its rover controller runs every
  10 ms of lockstep time (``RoverAckermann`` ``ScheduleOnInterval(10_ms)``), each run
  publishing one HIL_ACTUATOR_CONTROLS with ``time_usec`` = lockstep time,
  ``mode`` = 1 (disarmed, all controls 0) or 129 (armed), ``flags`` = 1 (lockstep),
  steering in controls[0] and throttle in controls[1] (``PWM_MAIN_FUNC1`` = 201,
  ``PWM_MAIN_FUNC2`` = 101 of airframe 10045);
* the "controller" is a P law on heading from HIL_STATE_QUATERNION (the ground truth; a
  stand-in for PX4's EKF2 + rover heading control), positive steering = turn right.
"""

from __future__ import annotations

import math
import socket
import threading
import time
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from .frames import quat_to_euler


def ssa(a: float) -> float:
    return math.remainder(a, 2 * math.pi)


@dataclass
class FakePx4Log:
    """What a :class:`FakePx4` saw and did."""

    connect_attempts: int = 0
    sensor_time_usec: list = field(default_factory=list)
    actuators_sent: int = 0
    armed_at_usec: int | None = None
    state_quaternions: int = 0
    gps: int = 0
    acks: list = field(default_factory=list)
    headings: list = field(default_factory=list)
    other: dict = field(default_factory=dict)


class FakePx4(threading.Thread):
    """PX4 SITL's simulator_mavlink with a P heading controller (module docstring).

    Parameters
    ----------
    port : int
        Bridge port on 127.0.0.1.
    psi_ref_rad : float
        Heading to steer to.
    kp : float
        Steering per rad of heading error.
    boot_s, arm_after_s : float
        Lockstep seconds without actuator messages, then seconds disarmed (mode 1) before arming.
    rate_hz : float
        Rover controller rate (100 Hz in PX4).
    """

    def __init__(self, port: int, *, psi_ref_rad: float, kp: float = 2.0, boot_s: float = 0.5,
                 arm_after_s: float = 0.5, rate_hz: float = 100.0, connect_timeout_s: float = 30.0,
                 throttle: float = 0.5) -> None:
        super().__init__(daemon=True, name="fake-px4")
        self.port = port
        self.psi_ref = psi_ref_rad
        self.kp = kp
        self.boot_us = int(boot_s * 1e6)
        self.arm_us = int((boot_s + arm_after_s) * 1e6)
        self.period_us = int(round(1e6 / rate_hz))
        self.connect_timeout_s = connect_timeout_s
        self.throttle = throttle
        self.log = FakePx4Log()
        self.error: BaseException | None = None
        self._halt = threading.Event()

    def stop(self) -> None:
        self._halt.set()

    def _connect(self) -> socket.socket:
        deadline = time.monotonic() + self.connect_timeout_s
        while not self._halt.is_set():
            s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self.log.connect_attempts += 1
            try:
                s.connect(("127.0.0.1", self.port))
                return s
            except OSError:
                s.close()
                if time.monotonic() > deadline:
                    raise
                time.sleep(500e-6)
        raise ConnectionError("stopped")

    def run(self) -> None:
        try:
            self._run()
        except (ConnectionResetError, BrokenPipeError):
            pass                      # the bridge finished and closed the link
        except BaseException as exc:  # reported to the test
            self.error = exc

    def _run(self) -> None:
        s = self._connect()
        mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
        mav.robust_parsing = True
        s.sendall(mav.heartbeat_encode(0, 12, 0, 0, 0).pack(mav))
        s.sendall(mav.command_long_encode(0, 0, 511, 0, 115.0, 5000.0, 0, 0, 0, 0, 0).pack(mav))
        s.settimeout(0.5)
        psi = None
        next_run = None
        while not self._halt.is_set():
            try:
                data = s.recv(65536)
            except socket.timeout:
                continue
            if not data:
                break
            for m in mav.parse_buffer(data) or []:
                t = m.get_type()
                if t == "HIL_STATE_QUATERNION":
                    psi = quat_to_euler(m.attitude_quaternion)[2]
                    self.log.state_quaternions += 1
                elif t == "HIL_GPS":
                    self.log.gps += 1
                elif t == "COMMAND_ACK":
                    self.log.acks.append((m.command, m.result))
                elif t == "HIL_SENSOR" and m.id == 0:
                    now = int(m.time_usec)
                    self.log.sensor_time_usec.append(now)
                    if now < self.boot_us + self.log.sensor_time_usec[0]:
                        continue
                    if next_run is None:
                        next_run = now
                    if now < next_run:
                        continue
                    next_run += self.period_us
                    armed = now >= self.arm_us + self.log.sensor_time_usec[0]
                    controls = [0.0] * 16
                    if armed:
                        if self.log.armed_at_usec is None:
                            self.log.armed_at_usec = now
                        e = ssa(self.psi_ref - psi) if psi is not None else 0.0
                        controls[0] = max(-1.0, min(1.0, self.kp * e))
                        controls[1] = self.throttle
                        if psi is not None:
                            self.log.headings.append((now, psi))
                    mode = 1 | (128 if armed else 0)
                    s.sendall(mav.hil_actuator_controls_encode(now, controls, mode, 1).pack(mav))
                    self.log.actuators_sent += 1
                else:
                    self.log.other[t] = self.log.other.get(t, 0) + 1
        s.close()


class BridgeThread(threading.Thread):
    """:func:`hil.bridge.run_bridge` in a thread; ``port`` is set once it listens.

    Keywords go to :func:`~hil.bridge.run_bridge`; pass ``listener=hil.link.reserve_tcp_port()``
    to know the port before the bridge listens (a client that must be refused first).
    """

    def __init__(self, sc, config, *, duration_s: float, out_dir, seed: int | None = None, plots: bool = False,
                 **kw: Any) -> None:
        super().__init__(daemon=True, name="hil-bridge")
        self.args = (sc, config)
        self.kw = dict(duration_s=duration_s, out_dir=out_dir, seed=seed, plots=plots, progress=False, **kw)
        self.port: int | None = None
        self.ready = threading.Event()
        self.result = None
        self.error: BaseException | None = None

    def _opened(self, port: int) -> None:
        self.port = port
        self.ready.set()

    def run(self) -> None:
        from .bridge import run_bridge

        try:
            self.result = run_bridge(*self.args, on_open=self._opened, **self.kw)
        except BaseException as exc:
            self.error = exc
        finally:
            self.ready.set()

    def wait_port(self, timeout: float = 30.0) -> int:
        if not self.ready.wait(timeout) or self.port is None:
            raise RuntimeError(f"bridge did not open its port: {self.error!r}")
        return self.port

    def finish(self, timeout: float = 120.0):
        self.join(timeout)
        if self.is_alive():
            raise RuntimeError("bridge thread did not finish")
        if self.error is not None:
            raise self.error
        return self.result


class RawClient:
    """A bare TCP client for fault tests: send raw bytes or messages, read what comes back."""

    def __init__(self, port: int, *, signing_key: bytes | None = None, timeout_s: float = 10.0) -> None:
        from .link import new_mavlink

        deadline = time.monotonic() + timeout_s
        while True:
            try:
                self.sock = socket.create_connection(("127.0.0.1", port), timeout=2.0)
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.01)
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.mav = new_mavlink(1, 1, signing_key=signing_key)

    def send_bytes(self, data: bytes) -> None:
        self.sock.sendall(data)

    def pack(self, msg) -> bytes:
        return msg.pack(self.mav)

    def send(self, *msgs) -> None:
        self.sock.sendall(b"".join(m.pack(self.mav) for m in msgs))

    def read(self, timeout_s: float = 1.0) -> list:
        """Messages that arrive within ``timeout_s`` (stops early at the first HIL_SENSOR batch)."""
        self.sock.settimeout(timeout_s)
        try:
            data = self.sock.recv(65536)
        except socket.timeout:
            return []
        if not data:
            raise ConnectionError("bridge closed the connection")
        return [m for m in (self.mav.parse_buffer(data) or []) if m.get_type() != "BAD_DATA"]

    def next_sensor(self, timeout_s: float = 5.0):
        """Read until a HIL_SENSOR arrives; returns it (and keeps the other messages in ``seen``)."""
        deadline = time.monotonic() + timeout_s
        self.seen = getattr(self, "seen", [])
        while time.monotonic() < deadline:
            for m in self.read(max(0.01, deadline - time.monotonic())):
                self.seen.append(m)
                if m.get_type() == "HIL_SENSOR":
                    return m
        raise TimeoutError("no HIL_SENSOR")

    def answer(self, sensor, steering: float, *, armed: bool = True, extra: list | None = None) -> None:
        controls = [0.0] * 16
        controls[0] = steering
        msg = self.mav.hil_actuator_controls_encode(sensor.time_usec, controls, 129 if armed else 1, 1)
        self.send(*(extra or []), msg)

    def close(self) -> None:
        self.sock.close()


def actuator_frame(mav, time_usec: int, steering: float, mode: int = 129, flags: int = 1) -> bytes:
    """A packed HIL_ACTUATOR_CONTROLS (steering may be NaN or inf: pymavlink packs it as is)."""
    controls = [0.0] * 16
    controls[0] = steering
    return mav.hil_actuator_controls_encode(time_usec, controls, mode, flags).pack(mav)


def unknown_frame(msg_id: int = 60000, payload: bytes = b"\x01\x02\x03", seq: int = 0) -> bytes:
    """A well-formed MAVLink 2 frame with a message id the common dialect does not know
    (its CRC has no CRC_EXTRA byte, since none is defined for an unknown id)."""
    import struct

    from pymavlink.generator.mavcrc import x25crc

    hdr = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, seq & 0xFF, 1, 1, msg_id & 0xFFFF, msg_id >> 16)
    crc = x25crc(hdr[1:] + payload)
    return hdr + payload + struct.pack("<H", crc.crc)
