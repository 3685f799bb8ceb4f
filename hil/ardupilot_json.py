"""ArduPilot's SITL JSON backend as a bridge protocol: servo packets in, JSON state out.

ArduPilot SITL started with ``--model JSON:127.0.0.1`` is the UDP *client*: each frame it
sends one servo packet to the physics (port 9002 + 10 x instance, or ``--sim-port-out``)
and blocks until the physics answers to the packet's source address
(``libraries/SITL/SIM_JSON.cpp``).  We are the physics.

Servo packet (little-endian)::

    uint16 magic        18458 (16 channels) or 29569 (32 channels, SERVO_32_ENABLE = 1)
    uint16 frame_rate   Hz, SIM_RATE_HZ (``ardurover --rate``)
    uint32 frame_count  +1 for every answer ArduPilot parsed; reset to 0 by a restart
    uint16 pwm[16|32]   us; 0 on channels without an output function

Answer: one JSON object between newlines (``"\\n{...}\\n"``: ArduPilot parses the last
complete line of its buffer, so the leading newline makes the very first answer parse),
compact separators (its parser is ``strstr`` + ``sscanf`` and skips exactly two characters
after a key), keys (all SI, ArduPilot's frames):

=================== ======= ================================================================
key                 unit    what (converted at this boundary by :mod:`hil.frames`)
=================== ======= ================================================================
timestamp           s       physics time; strictly increasing (see *Clock* below)
imu.gyro            rad/s   body rates, FRD (MuJoCo gyro, FLU)
imu.accel_body      m/s^2   specific force, FRD, [0, 0, -9.81] at rest (MuJoCo accel, FLU)
position            m       NED from the origin at the sea surface (MuJoCo framepos, NWU);
                            down = depth below the surface
velocity            m/s     NED over ground (MuJoCo framelinvel, NWU)
quaternion          1       body FRD to NED, [w, x, y, z] (MuJoCo framequat FLU in NWU)
=================== ======= ================================================================

SITL synthesises GPS, magnetometer and barometer itself from this state and ``--home``.

Lockstep (strict, on ``frame_count``).  :meth:`ArduPilotJson.exchange` is called once per
physics step with the measurement *after* the previous step; it answers the frame it
holds with that measurement, then waits for the next *new* frame and returns its rudder:

* a repeated ``frame_count`` never steps the physics.  ArduPilot re-sends a frame after
  ~1.1 s (wall) of waiting, so a repeat means our answer was late or lost.  A repeat that
  was already queued when we sent the answer was sent *before* the answer and is dropped
  (``stale_repeats``): answering it again would put a second answer in ArduPilot's buffer,
  which it would take as the answer to its *next* frame, leaving it one frame behind for
  the rest of the run (measured: ``frames`` = physics steps + 2 on a loaded machine).  A
  repeat that arrives after the answer went out means the answer was lost: it is answered
  again with the same state (``repeated_frames``);
* a jump forward counts the missing frames (``skipped_frames``) and steps one frame;
* a jump backward is a restarted ArduPilot (``peer_restarts``): accepted, and the physics
  goes on;
* anything that is not a servo packet -- wrong length, wrong magic, a zero frame rate, a
  mapped PWM outside [``pwm_accept_min``, ``pwm_accept_max``] -- is counted by kind and never
  reaches the plant.

Frame rate.  One frame advances the plant by ``steps_per_frame`` physics steps: the
configured number (:attr:`JsonConfig.steps_per_frame`), or else ``1 / (frame_rate x
physics_dt)`` when that is a whole number, otherwise 1 (``frame_rate_mismatch`` counts
those frames; the very first packet carries the compiled default 1200 Hz before the
parameters load).  ArduPilot's SITL takes its frame time from the timestamps we send
(``adjust_frame_time(1 / deltat)``, measured: with ``--rate`` 50, 125 or 250 its packets
say 250 Hz once we step 4 ms per frame), so in effect *we* choose the frame rate:
physics rate / ``steps_per_frame``; :class:`hil.ardupilot_firmware.ArduRover` passes the same
value as ``--rate``.

Clock.  ``timestamp = plant time + offset`` and ``position = plant position + offset``;
both offsets are 0 unless the plant's time goes back (the plant reset to its initial
state after the start-up phase, or a new plant under the same ArduPilot).  Then they are
chosen so that ArduPilot's clock goes on by one frame and its position by one frame at the
last velocity, instead of a physics reset and a jump of the GPS position
(``timestamp_resets``; attitude and velocity are the plant's own, so a reset to the same
initial heading and speed is seamless).

Steering.  SERVO1 (steering, function 26) and SERVO3 (throttle, function 70) by default,
1000..2000 us, 1500 neutral (:class:`PwmMap`).  ``steering = (pwm - trim) / half-range`` in
[-1, 1]: positive = PWM above trim = ArduPilot's positive steering = a turn to starboard
(heading increasing, ``AP_MotorsUGV`` with ``SERVO1_REVERSED 0``), the same convention as
:class:`hil.protocol.ActuatorCommand`.  The rudder is ``steering_sign x steering x
rudder_limit`` with ``steering_sign`` from :func:`hil.protocol.steering_sign` (the model's
rudder sign); checked against the real firmware in ``tests/test_ardupilot_json.py``.
Throttle is decoded and reported (``last.throttle``) but the plant keeps its own surge
speed.
"""

from __future__ import annotations

import json
import math
import select
import socket
import struct
import sys
import time
from dataclasses import asdict, dataclass, field
from typing import Callable, TextIO

from odrc.errors import ConfigError, check_range

from .frames import flu_to_frd, nwu_to_ned, quat_nwu_flu_to_ned_frd
from .link import LinkClosed, is_loopback

MAGIC_16 = 18458
MAGIC_32 = 29569
HEADER = struct.Struct("<HHI")
#: Packet length by magic: header + 16 or 32 uint16.
PACKET_LENGTH = {MAGIC_16: HEADER.size + 2 * 16, MAGIC_32: HEADER.size + 2 * 32}
#: ArduPilot's default JSON port (+ 10 x instance).
DEFAULT_PORT = 9002


class ServoPacketError(ValueError):
    """A datagram that is not a usable servo packet; ``kind`` names the fault counter."""

    def __init__(self, kind: str, text: str) -> None:
        super().__init__(text)
        self.kind = kind


class LockstepTimeout(LinkClosed):
    """ArduPilot sent no new servo packet within the timeout (or its process ended)."""


@dataclass(frozen=True)
class ServoPacket:
    """One decoded servo packet."""

    magic: int
    frame_rate: int
    frame_count: int
    pwm: tuple[int, ...]


def parse_servo_packet(data: bytes) -> ServoPacket:
    """Decode a servo packet; raises :class:`ServoPacketError` (kind ``bad_length``,
    ``bad_magic`` or ``bad_frame_rate``) on anything else."""
    if len(data) < HEADER.size:
        raise ServoPacketError("bad_length", f"{len(data)} bytes: shorter than the {HEADER.size}-byte header")
    magic, rate, count = HEADER.unpack_from(data)
    want = PACKET_LENGTH.get(magic)
    if want is None:
        raise ServoPacketError("bad_magic", f"magic {magic}: expected {MAGIC_16} or {MAGIC_32}")
    if len(data) != want:
        raise ServoPacketError("bad_length", f"{len(data)} bytes with magic {magic}: expected {want}")
    if rate == 0:
        raise ServoPacketError("bad_frame_rate", "frame_rate 0: expected a rate in Hz > 0")
    n = (want - HEADER.size) // 2
    return ServoPacket(magic, rate, count, struct.unpack_from(f"<{n}H", data, HEADER.size))


def encode_servo_packet(frame_count: int, pwm, *, frame_rate: int = 250, magic: int = MAGIC_16) -> bytes:
    """A servo packet as ArduPilot sends it (for tests and fake peers); ``pwm`` is padded with 0."""
    n = (PACKET_LENGTH[magic] - HEADER.size) // 2
    vals = [int(p) for p in pwm][:n]
    vals += [0] * (n - len(vals))
    return HEADER.pack(magic, int(frame_rate), int(frame_count) & 0xFFFFFFFF) + struct.pack(f"<{n}H", *vals)


@dataclass(frozen=True)
class PwmMap:
    """Where steering and throttle sit in the servo packet and how PWM maps to [-1, 1].

    Attributes
    ----------
    steering_channel, throttle_channel : int
        0-based indices (SERVO1 -> 0, SERVO3 -> 2); throttle -1 for none.
    pwm_min, pwm_trim, pwm_max : int
        us; SERVOn_MIN / _TRIM / _MAX of the boat parameters (1000 / 1500 / 2000).
    pwm_accept_min, pwm_accept_max : int
        A mapped channel outside this range is a fault; inside it, PWM beyond
        [pwm_min, pwm_max] is clipped.  0 means "no output yet" and reads as neutral.
    steering_reversed : bool
        Negate the steering (like SERVO1_REVERSED 1).
    """

    steering_channel: int = 0
    throttle_channel: int = 2
    pwm_min: int = 1000
    pwm_trim: int = 1500
    pwm_max: int = 2000
    pwm_accept_min: int = 800
    pwm_accept_max: int = 2200
    steering_reversed: bool = False

    def __post_init__(self) -> None:
        if not (isinstance(self.steering_channel, int) and 0 <= self.steering_channel <= 31):
            raise ConfigError(f"steering_channel = {self.steering_channel!r}: expected an index 0..31")
        if not (isinstance(self.throttle_channel, int) and -1 <= self.throttle_channel <= 31) \
                or self.throttle_channel == self.steering_channel:
            raise ConfigError(f"throttle_channel = {self.throttle_channel!r}: expected an index 0..31 other than "
                              f"the steering channel ({self.steering_channel}), or -1 for none")
        if not (0 < self.pwm_accept_min <= self.pwm_min < self.pwm_trim < self.pwm_max <= self.pwm_accept_max
                <= 65535):
            raise ConfigError(f"pwm_min/trim/max = {self.pwm_min}/{self.pwm_trim}/{self.pwm_max}: expected "
                              f"pwm_accept_min ({self.pwm_accept_min}) <= min < trim < max <= pwm_accept_max "
                              f"({self.pwm_accept_max})")

    def normalise(self, pwm: int) -> float:
        """PWM (us) -> [-1, 1], 0 at trim, each side scaled to its own half range; 0 us -> 0."""
        if pwm == 0:
            return 0.0
        p = min(max(pwm, self.pwm_min), self.pwm_max)
        if p >= self.pwm_trim:
            return (p - self.pwm_trim) / (self.pwm_max - self.pwm_trim)
        return (p - self.pwm_trim) / (self.pwm_trim - self.pwm_min)

    def check(self, pkt: ServoPacket) -> None:
        """Raise :class:`ServoPacketError` ``pwm_out_of_range`` if a mapped channel is unusable."""
        for name, ch in (("steering", self.steering_channel), ("throttle", self.throttle_channel)):
            if ch < 0:
                continue
            if ch >= len(pkt.pwm):
                raise ServoPacketError("pwm_out_of_range", f"{name} channel {ch + 1} not in a "
                                       f"{len(pkt.pwm)}-channel packet")
            p = pkt.pwm[ch]
            if p != 0 and not (self.pwm_accept_min <= p <= self.pwm_accept_max):
                raise ServoPacketError("pwm_out_of_range", f"{name} PWM {p} us on SERVO{ch + 1}: expected 0 or "
                                       f"{self.pwm_accept_min}..{self.pwm_accept_max}")

    def steering(self, pkt: ServoPacket) -> float:
        s = self.normalise(pkt.pwm[self.steering_channel])
        return -s if self.steering_reversed else s

    def throttle(self, pkt: ServoPacket) -> float:
        return 0.0 if self.throttle_channel < 0 else self.normalise(pkt.pwm[self.throttle_channel])


# -- the state, in ArduPilot's frames ---------------------------------------------------------
def gyro_frd(meas) -> list[float]:
    """Body rates (rad/s) FRD from the MuJoCo gyro (FLU)."""
    return flu_to_frd(meas.gyro).tolist()


def accel_frd(meas) -> list[float]:
    """Specific force (m/s^2) FRD from the MuJoCo accelerometer (FLU): [0, 0, -g] at rest."""
    return flu_to_frd(meas.accel).tolist()


def position_ned(meas) -> list[float]:
    """Position (m) NED from the origin at the surface; down = depth (MuJoCo framepos, NWU)."""
    return nwu_to_ned(meas.pos).tolist()


def velocity_ned(meas) -> list[float]:
    """Velocity over ground (m/s) NED (MuJoCo framelinvel, NWU)."""
    return nwu_to_ned(meas.linvel).tolist()


def quaternion_ned_frd(meas) -> list[float]:
    """Attitude FRD -> NED as [w, x, y, z] (MuJoCo framequat, FLU in NWU)."""
    return quat_nwu_flu_to_ned_frd(meas.quat).tolist()


def state_object(meas, timestamp_s: float, position_offset_ned=None) -> dict:
    """The JSON object ArduPilot reads for one frame (module table); ``position_offset_ned``
    (m) is added to the position (see *Clock* in the module docstring)."""
    pos = position_ned(meas)
    if position_offset_ned is not None:
        pos = [p + o for p, o in zip(pos, position_offset_ned)]
    return {"timestamp": float(timestamp_s),
            "imu": {"gyro": gyro_frd(meas), "accel_body": accel_frd(meas)},
            "position": pos, "velocity": velocity_ned(meas),
            "quaternion": quaternion_ned_frd(meas)}


def encode_state(meas, timestamp_s: float, position_offset_ned=None) -> bytes:
    """One answer datagram: ``\\n`` + compact JSON + ``\\n``.  Refuses non-finite values
    (ArduPilot's ``atof`` would take ``NaN`` as a number)."""
    return b"\n" + json.dumps(state_object(meas, timestamp_s, position_offset_ned), separators=(",", ":"),
                              allow_nan=False).encode() + b"\n"


def decode_state(data: bytes) -> dict:
    """The last JSON object of an answer datagram (for tests and fake peers)."""
    lines = [ln for ln in data.split(b"\n") if ln.strip()]
    if not lines:
        raise ValueError("no JSON line in the datagram")
    return json.loads(lines[-1])


# -- the protocol --------------------------------------------------------------------------
@dataclass(frozen=True)
class JsonConfig:
    """Options of :class:`ArduPilotJson` (wall-clock times in s).

    Attributes
    ----------
    host, port : where to listen (UDP); port 0 picks a free one (pass it to ArduPilot
        with ``--sim-port-out``).
    allow_remote : a non-loopback ``host`` needs it.
    first_frame_timeout_s : bound of the wait for ArduPilot's first servo packet (boot).
    frame_timeout_s : bound of the wait for each later new frame; ArduPilot re-sends after
        1 s without an answer, so anything above ~2 s only fires on a dead peer.
    pwm : the PWM map.
    rudder_limit_rad : rudder at full steering.
    steering_sign : +1 if a positive rudder turns to starboard (:func:`hil.protocol.steering_sign`).
    steps_per_frame : physics steps per frame; None = ``1 / (frame_rate x physics_dt)`` from the
        packets (1 when that is not a whole number).  ArduPilot's SITL takes its frame time
        from our timestamps (``adjust_frame_time(1 / deltat)``), so a fixed value here sets
        its frame rate, whatever ``--rate`` said at boot.
    """

    host: str = "127.0.0.1"
    port: int = DEFAULT_PORT
    allow_remote: bool = False
    first_frame_timeout_s: float = 60.0
    frame_timeout_s: float = 5.0
    pwm: PwmMap = field(default_factory=PwmMap)
    rudder_limit_rad: float = math.radians(30.0)
    steering_sign: int = 1
    steps_per_frame: int | None = None

    def __post_init__(self) -> None:
        if self.steps_per_frame is not None and not (isinstance(self.steps_per_frame, int)
                                                     and 1 <= self.steps_per_frame <= 1000):
            raise ConfigError(f"steps_per_frame = {self.steps_per_frame!r}: expected a whole number in 1..1000 "
                              "or None (from the packets' frame_rate)")
        if not is_loopback(self.host) and not self.allow_remote:
            raise ConfigError(f"listen address {self.host!r} is not a loopback address; pass --allow-remote "
                              "to accept ArduPilot from other machines")
        if not (isinstance(self.port, int) and 0 <= self.port <= 65535):
            raise ConfigError(f"port = {self.port!r}: expected 0..65535")
        check_range("first_frame_timeout_s", self.first_frame_timeout_s, 0.0, 3600.0, low_open=True)
        check_range("frame_timeout_s", self.frame_timeout_s, 0.0, 3600.0, low_open=True)
        check_range("rudder_limit_rad", self.rudder_limit_rad, 0.0, math.pi / 2, low_open=True)
        if self.steering_sign not in (1, -1):
            raise ConfigError(f"steering_sign = {self.steering_sign!r}: expected +1 or -1")


@dataclass
class JsonCounters:
    """What happened on the link, by kind (all counts)."""

    datagrams: int = 0
    frames: int = 0
    answers: int = 0
    repeated_frames: int = 0
    stale_repeats: int = 0
    skipped_frames: int = 0
    peer_restarts: int = 0
    peer_changes: int = 0
    bad_length: int = 0
    bad_magic: int = 0
    bad_frame_rate: int = 0
    pwm_out_of_range: int = 0
    frame_rate_mismatch: int = 0
    timestamp_resets: int = 0
    send_errors: int = 0


@dataclass(frozen=True)
class ServoCommand:
    """The last accepted frame, decoded."""

    frame_count: int
    frame_rate: int
    steering: float          # [-1, 1], positive = turn to starboard
    throttle: float          # [-1, 1]
    rudder_rad: float
    pwm_steering: int
    pwm_throttle: int


class ArduPilotJson:
    """The physics side of ArduPilot's JSON SITL backend (module docstring).

    Use: :meth:`open` -> address; per physics step ``rudder = exchange(meas, k)`` then
    ``plant.step(rudder)``; :meth:`summary`; :meth:`close`.

    Parameters
    ----------
    config : JsonConfig
    physics_dt_s : float
        The plant's step (s).
    watch : callable () -> str or None, optional
        Called while waiting; a string (why the peer is gone, e.g. "ardurover exited with
        code -9") ends the wait with :class:`LockstepTimeout` at once.
    stream : text stream for the few messages (stderr by default).
    """

    def __init__(self, config: JsonConfig, physics_dt_s: float, *, watch: Callable[[], str | None] | None = None,
                 stream: TextIO | None = None) -> None:
        self.cfg = config
        self.dt = check_range("physics_dt_s", physics_dt_s, 0.0, 1.0, low_open=True)
        self.watch = watch
        #: the run's stop request (odrc.stop.StopRequest), checked while a wait blocks, so that
        #: Ctrl-C / SIGTERM end a wait for ArduPilot as "interrupted" at once (set by the source)
        self.stop = None
        self.stream = stream if stream is not None else sys.stderr
        self.counters = JsonCounters()
        self.sock: socket.socket | None = None
        self.peer: tuple[str, int] | None = None
        self.last: ServoCommand | None = None
        self.steps_per_frame = 1
        self._pending = False             # a frame is held whose answer is due
        self._steps_left = 0              # physics steps of the held frame still to run
        self._offset = 0.0                # timestamp = plant time + offset
        self._pos_offset = [0.0, 0.0, 0.0]  # position sent = plant position + offset (NED)
        self._last_pos = [0.0, 0.0, 0.0]
        self._last_vel = [0.0, 0.0, 0.0]
        self._last_ts: float | None = None
        self._last_answer: bytes | None = None
        self._rate_seen: int | None = None
        self.wait_wall_s = 0.0
        self.wall_start: float | None = None
        #: True while blocked waiting for ArduPilot (everything queued before has been read).
        self.waiting = False

    # -- socket ------------------------------------------------------------------------
    def open(self) -> tuple[str, int]:
        """Bind the UDP socket; returns the bound (host, port)."""
        if self.sock is None:
            s = socket.socket(socket.AF_INET6 if ":" in self.cfg.host else socket.AF_INET, socket.SOCK_DGRAM)
            try:
                s.bind((self.cfg.host, self.cfg.port))
            except OSError as exc:
                s.close()
                raise ConfigError(f"--listen udp:{self.cfg.host}:{self.cfg.port}: cannot bind ({exc.strerror})") \
                    from None
            s.setblocking(False)
            self.sock = s
        return tuple(self.sock.getsockname()[:2])  # type: ignore[return-value]

    @property
    def port(self) -> int:
        return int(self.open()[1])

    @property
    def clock_s(self) -> float:
        """ArduPilot's simulated time: the last timestamp sent (0 before the first answer)."""
        return 0.0 if self._last_ts is None else self._last_ts

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close()
            self.sock = None

    def __enter__(self) -> "ArduPilotJson":
        self.open()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _say(self, text: str) -> None:
        print(f"odrc ardupilot-json: {text}", file=self.stream, flush=True)

    # -- receiving -------------------------------------------------------------------------
    def _accept(self, data: bytes, addr, queued: bool = False) -> ServoPacket | None:
        """Validate one datagram; the packet if it is a *new* frame, None otherwise (faults
        counted; a repeat is answered again unless it was ``queued`` before our answer went out)."""
        c = self.counters
        c.datagrams += 1
        try:
            pkt = parse_servo_packet(data)
            self.cfg.pwm.check(pkt)
        except ServoPacketError as exc:
            setattr(c, exc.kind, getattr(c, exc.kind) + 1)
            return None
        addr = tuple(addr[:2])
        last = self.last
        if last is not None and addr == self.peer and pkt.frame_count == last.frame_count:
            if queued or self._last_answer is None:
                c.stale_repeats += 1         # sent before our answer: the answer is on its way
            else:
                c.repeated_frames += 1       # sent after it: the answer was lost, send it again
                self._send(self._last_answer)
            return None
        if last is not None and pkt.frame_count < last.frame_count:
            c.peer_restarts += 1
            self._say(f"frame_count went back {last.frame_count} -> {pkt.frame_count}: ArduPilot restarted")
        elif last is not None and pkt.frame_count > last.frame_count + 1:
            c.skipped_frames += pkt.frame_count - last.frame_count - 1
        if self.peer is not None and addr != self.peer:
            c.peer_changes += 1
        self.peer = addr
        return pkt

    def _wait_frame(self, timeout_s: float) -> ServoPacket:
        """Block until a new valid frame arrives; :class:`LockstepTimeout` after ``timeout_s``."""
        sock = self.sock
        if sock is None:
            raise LinkClosed("socket not open")
        start = time.monotonic()
        deadline = start + timeout_s
        next_watch = start + 0.2
        queued = True                        # what we read before blocking was sent before the answer
        try:
            while True:
                try:
                    data, addr = sock.recvfrom(2048)
                except (BlockingIOError, InterruptedError):
                    queued = False
                    self.waiting = True
                    now = time.monotonic()
                    if now >= deadline:
                        raise LockstepTimeout(self._timeout_text(timeout_s)) from None
                    if self.stop is not None:
                        self.stop.check()
                    if self.watch is not None and now >= next_watch:
                        next_watch = now + 0.2
                        why = self.watch()
                        if why:
                            raise LockstepTimeout(f"ArduPilot gone: {why}") from None
                    select.select([sock], [], [], min(0.2, deadline - now))
                    continue
                except OSError:
                    continue                  # ICMP port unreachable from a gone peer, etc.
                pkt = self._accept(data, addr, queued)
                if pkt is not None:
                    return pkt
        finally:
            self.waiting = False
            self.wait_wall_s += time.monotonic() - start

    def _timeout_text(self, timeout_s: float) -> str:
        last = "none yet" if self.last is None else str(self.last.frame_count)
        return f"no new servo packet from ArduPilot for {timeout_s:g} s (wall); last frame_count {last}"

    def _send(self, data: bytes) -> None:
        try:
            self.sock.sendto(data, self.peer)          # type: ignore[union-attr]
            self.counters.answers += 1
        except OSError:
            self.counters.send_errors += 1

    # -- the step ----------------------------------------------------------------------
    def _rebase(self, meas) -> float:
        """The timestamp for ``meas``; on a plant reset, new clock and position offsets."""
        t = float(meas.t)
        ts = t + self._offset
        if self._last_ts is not None and ts <= self._last_ts:
            # the plant went back (reset after start-up, or a new plant): keep ArduPilot's
            # clock and position going by one frame at the last velocity, so that its EKF
            # sees neither a physics reset nor a position jump
            self.counters.timestamp_resets += 1
            h = self.steps_per_frame * self.dt
            self._offset = self._last_ts + h - t
            ts = t + self._offset
            want = [p + v * h for p, v in zip(self._last_pos, self._last_vel)]
            self._pos_offset = [w - p for w, p in zip(want, position_ned(meas))]
        return ts

    def _frames_steps(self, rate: int) -> int:
        n = round(1.0 / (rate * self.dt))
        if n >= 1 and abs(n * rate * self.dt - 1.0) < 1e-6:
            return n
        return 0

    def exchange(self, meas, k: int | None = None) -> float:
        """Answer the held frame with ``meas`` (the state after the last step) and return the
        rudder (rad) for the next physics step; see the module docstring.

        ``k`` (the physics step number) is accepted for the run loop's uniform interface.
        Raises :class:`LockstepTimeout` when ArduPilot stops sending.
        """
        if self.wall_start is None:
            self.wall_start = time.monotonic()
        if self._pending and self._steps_left > 0:
            self._steps_left -= 1          # inside a multi-step frame: hold the command
            return self.last.rudder_rad    # type: ignore[union-attr]
        if self._pending:
            ts = self._rebase(meas)
            ans = encode_state(meas, ts, self._pos_offset)
            self._last_ts = ts
            self._last_pos = [p + o for p, o in zip(position_ned(meas), self._pos_offset)]
            self._last_vel = velocity_ned(meas)
            self._last_answer = ans
            self._send(ans)
            self._pending = False
        timeout = self.cfg.frame_timeout_s if self.last is not None else self.cfg.first_frame_timeout_s
        pkt = self._wait_frame(timeout)
        return self._take(pkt)

    def keep_alive(self, wait_s: float = 0.1) -> bool:
        """Answer the held frame with the last state, its clock one frame on, and wait up to
        ``wait_s`` for the next frame; whether one came.  For a clean stop: ArduPilot acts on
        SIGTERM only between frames, so it exits (code 0, within ~3 frames, measured) only
        while the physics keeps answering."""
        if self._pending and self._last_answer is not None and self.peer is not None:
            self._last_ts = (self._last_ts or 0.0) + self.steps_per_frame * self.dt
            obj = json.loads(self._last_answer)
            obj["timestamp"] = self._last_ts
            self._last_answer = b"\n" + json.dumps(obj, separators=(",", ":")).encode() + b"\n"
            self._send(self._last_answer)
            self._pending = False
        try:
            self._take(self._wait_frame(wait_s))
        except LockstepTimeout:
            return False
        return True

    def _take(self, pkt: ServoPacket) -> float:
        c = self.counters
        c.frames += 1
        if self.cfg.steps_per_frame is not None:
            n = self.cfg.steps_per_frame     # our choice; ArduPilot's rate follows our timestamps
        else:
            n = self._frames_steps(pkt.frame_rate)
            if n == 0:
                c.frame_rate_mismatch += 1
                n = 1
        if pkt.frame_rate != self._rate_seen:
            if self._rate_seen is not None or n * pkt.frame_rate * self.dt != 1.0:
                self._say(f"frame_rate {pkt.frame_rate} Hz with physics at {1.0 / self.dt:g} Hz: "
                          f"{n} physics step(s) per frame")
            self._rate_seen = pkt.frame_rate
        self.steps_per_frame = n
        pm = self.cfg.pwm
        steer, thr = pm.steering(pkt), pm.throttle(pkt)
        rudder = self.cfg.steering_sign * steer * self.cfg.rudder_limit_rad
        self.last = ServoCommand(pkt.frame_count, pkt.frame_rate, steer, thr, rudder,
                                 pkt.pwm[pm.steering_channel],
                                 pkt.pwm[pm.throttle_channel] if pm.throttle_channel >= 0 else 0)
        self._pending = True
        self._steps_left = n - 1
        return rudder

    def summary(self) -> dict:
        """Counters, the frame rate and the lockstep speed (frames per second of wall time)."""
        c = asdict(self.counters)
        wall = time.monotonic() - self.wall_start if self.wall_start is not None else 0.0
        return {"protocol": "ardupilot-json", "counters": c,
                "faults": {k: c[k] for k in ("bad_length", "bad_magic", "bad_frame_rate", "pwm_out_of_range",
                                             "repeated_frames", "skipped_frames", "peer_restarts",
                                             "peer_changes", "send_errors")},
                "frame_rate_hz": self._rate_seen, "steps_per_frame": self.steps_per_frame,
                "peer": None if self.peer is None else f"{self.peer[0]}:{self.peer[1]}",
                "wall_s": wall, "frames_per_s": c["frames"] / wall if wall > 0 else None,
                "wait_wall_s": self.wait_wall_s}
