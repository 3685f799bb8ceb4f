"""The HIL bridge: the MuJoCo plant served to PX4 (or our autopilot) over PX4's simulator protocol.

The bridge is the TCP *server* (PX4's ``simulator_mavlink`` is the client and retries its
connect every 500 us).  One physics step k (t = k dt):

1. accept a new client if one is waiting (the newest client replaces the old one: PX4
   never reconnects, so a new connection is a restarted PX4);
2. synthesise the sensors (:mod:`hil.sensors`) and send, in one ``sendall``: the
   ground-truth streams (HIL_STATE_QUATERNION every step by default; DEBUG_FLOAT_ARRAY
   "odrc_truth" when asked for with SET_MESSAGE_INTERVAL), HIL_GPS on GPS steps,
   and HIL_SENSOR last, stamped ``time_usec = TIME_OFFSET_US + k dt_us``;
3. wait for the answer, according to the lockstep mode (below), handling every message
   that arrives;
4. choose the rudder: ``steering_sign * steering * rudder_limit`` from the last valid
   command; neutral while disarmed or before any command; the failsafe once no valid
   command has arrived for ``failsafe_timeout_s`` of simulated time;
5. the run loop (:func:`odrc.run_loop.run_loop`) logs the row every ``log_every`` steps and
   steps the plant: the bridge is a :class:`odrc.run_loop.RudderSource` that exchanges
   every physics step.

Lockstep modes (an *answer* to step k is a valid HIL_ACTUATOR_CONTROLS whose
``time_usec >= time_usec(k)``, or any new one from a peer without the lockstep flag):

* ``strict``: wait for the answer, at most ``strict_timeout_s`` (wall) per step; on timeout
  hold the last command and count ``lockstep_timeouts``.  For peers that answer every
  HIL_SENSOR (our autopilot; PX4 multicopter/UUV allocation runs at the gyro rate), or, with
  ``HilBridge(tick_us=...)``, for a peer that answers on its own timer (PX4's rover, 10 ms): then
  only the steps an answer is due on are waited for (:meth:`HilBridge.next_answer_after_us`'s
  reasoning on the timer's known period), each until the answer comes; the bound is a hang guard.
* ``bounded``: wait at most ``min(bounded_wait_s, max(bounded_wait_min_s, 5 x the mean answer
  latency))`` (``bounded_wait_min_s`` = 0.5 ms by default),
  then hold the last command.  For PX4's Rover-Ackermann, whose controller runs at 100 Hz and
  so answers only about every 2.5th 250 Hz step.  Once a few answers have come, a step earlier
  than the answer period (the shortest usual interval between answers, ``answer_period_us``)
  after the last answer is not waited on at all
  (``steps_not_waited``); ``steps_without_answer`` counts the waits that ended without one
  (normal there).  A fault is a gap: no answer for ``answer_gap_s`` of simulated time while
  the peer is answering (``answer_gaps``, once per gap).  In bounded mode a peer that answered
  but has been silent for ``failsafe_timeout_s`` (PX4 after a disarm: it sends HIL_ACTUATOR_CONTROLS only
  while armed) is not waited for, and its ``armed`` column reads 0.
* ``off``: never wait; the simulation runs at ``speed_factor`` x real time and uses whatever
  command has arrived.

Before a client's first actuator message (PX4 sends none until its outputs are up, early in
boot) the bridge free-wheels: it waits at most ``first_actuator_wait_s`` for it and
otherwise runs at ``speed_factor`` x real time, like Gazebo, so a booting PX4 is not flooded.
With no client at all it runs at the same pace (after the first client, unless
``wait_for_peer`` is off) until one connects.

Faults (random bytes, bad CRCs, truncated frames, bad signatures, NaN/inf or out-of-range
actuators, unknown or unexpected messages, a silent client, a disconnect, a replaced client,
lockstep timeouts) never stop the bridge and never reach the plant; each kind is counted in
``metrics.json`` (``faults``) and printed at exit.
"""

from __future__ import annotations

import math
import select
from collections import deque
import socket
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, TextIO

from odrc.errors import ConfigError, check_range
from odrc.run_loop import Cadence, RunResult, RunSetup
from odrc.stop import StopRequest

from . import protocol as P
from .frames import GeoOrigin
from .link import (LINK_ID_BRIDGE, LinkClosed, LinkStats, MavlinkLink, TlogWriter, is_loopback, new_mavlink,
                   tcp_listen)
from .sensors import MagneticField, SensorNoise, SensorRates, SensorSuite, mag_field_for

from . import bridge_defaults as D
from .bridge_defaults import FAILSAFES, LOCKSTEP_MODES  # noqa: F401  (re-exported)
#: Extra log columns of a bridged run (after odrc.recorder.LOG_COLUMNS).
EXTRA_COLUMNS = ("psi_i_ctrl", "steering", "throttle", "armed", "failsafe", "peer_connected", "time_usec", "act_time_usec")


@dataclass(frozen=True)
class BridgeConfig:
    """Options of :class:`HilBridge` (all times in s; ``*_wait_s``/``*_timeout_s`` are wall time
    except ``failsafe_timeout_s``, which is simulated time).

    Attributes
    ----------
    host, port : where to listen; port 0 picks a free one (see ``HilBridge.port``).
    allow_remote : listening on a non-loopback address needs this (and prints a warning).
    lockstep : "strict" | "bounded" | "off" (module docstring).
    strict_timeout_s : bound of one strict wait.
    bounded_wait_s : upper bound of one bounded wait (10 ms, Gazebo-classic HEAD's value).
    bounded_wait_min_s : lower bound of the adaptive bounded wait (5 x the mean answer latency),
        (0, 3600] s, 0.5 ms by default (``bounded_wait_s`` caps it).  A peer that can stall for longer than this
        (a thread in the bridge's own process) needs a larger one, or the stall costs answers.
    first_actuator_wait_s : bound of the wait for a client's first actuator message per step.
    failsafe_timeout_s : simulated time without a valid command before the failsafe.
    failsafe : "neutral" (rudder 0) or "hold" (keep the last valid rudder).
    speed_factor : pace of the free-running phases, x real time; inf = as fast as possible.
    wait_for_peer : start the physics only when the first client connects.
    connect_timeout_s : give up waiting for the first client after this long (None: never).
    handshake_wait_s : after the first client connects, wait this long at most for its HEARTBEAT
        (and handle the SET_MESSAGE_INTERVAL requests sent with it) before step 0.
    channels : steering / throttle channel mapping.
    log_period_s : a log row every this much simulated time (None: the scenario's control period).
    noise, rates, mag_field, origin : sensor synthesis (:mod:`hil.sensors`).  ``mag_field`` None (the
        default) is the field PX4's EKF2 expects at ``origin``: PX4's own world-magnetic-model table
        there (:func:`hil.sensors.px4_table_field`); a :class:`MagneticField` is sent as given.
    px4_fifo_rounding : send the gyro and accelerometer moved half a step of PX4's int16 FIFO
        away from zero, so that PX4's truncation into it rounds (:func:`hil.protocol.hil_sensor`;
        default on: the peer of this bridge is PX4; off for a peer that reads the floats).
    signing_key : 32-byte MAVLink 2 key; then everything sent is signed and unsigned input refused.
    tlog : write ``link.tlog`` in the output folder.
    system_id, component_id : our MAVLink address (Gazebo-classic uses 1/200).
    spin_s : poll the socket without blocking this long before sleeping in a lockstep wait
        (:class:`hil.link.MavlinkLink`); 0 = never.
    baro : "height" (the barometer reads the ISA air pressure of altitude -depth, so a
        firmware's baro altitude is the hull's height) or "water" (hydrostatic pressure);
        :mod:`hil.sensors`.
    answer_gap_s : simulated time without an answer, while answers are flowing, that counts
        as one ``answer_gaps`` fault (PX4's rover answers every ~10 ms: steps without an
        answer are normal; a gap of several periods is not).
    """

    host: str = "127.0.0.1"
    port: int = D.PX4_SIM_PORT
    allow_remote: bool = False
    lockstep: str = D.LOCKSTEP
    strict_timeout_s: float = D.STRICT_TIMEOUT_S
    bounded_wait_s: float = D.BOUNDED_WAIT_S
    bounded_wait_min_s: float = 0.0005
    first_actuator_wait_s: float = D.FIRST_ACTUATOR_WAIT_S
    failsafe_timeout_s: float = D.FAILSAFE_TIMEOUT_S
    failsafe: str = D.FAILSAFE
    speed_factor: float = D.SPEED_FACTOR
    wait_for_peer: bool = True
    connect_timeout_s: float | None = None
    handshake_wait_s: float = 1.0
    channels: P.ChannelMap = field(default_factory=P.ChannelMap)
    log_period_s: float | None = None
    noise: SensorNoise = field(default_factory=SensorNoise)
    rates: SensorRates = field(default_factory=SensorRates)
    mag_field: MagneticField | str | None = None
    px4_fifo_rounding: bool = True
    origin: GeoOrigin = field(default_factory=GeoOrigin)
    signing_key: bytes | None = None
    tlog: bool = True
    system_id: int = 1
    component_id: int = 200
    spin_s: float = 0.0
    baro: str = "height"
    answer_gap_s: float = 0.05

    def __post_init__(self) -> None:
        if self.lockstep not in LOCKSTEP_MODES:
            raise ConfigError(f"lockstep = {self.lockstep!r}: expected one of {', '.join(LOCKSTEP_MODES)}")
        if self.failsafe not in FAILSAFES:
            raise ConfigError(f"failsafe = {self.failsafe!r}: expected one of {', '.join(FAILSAFES)}")
        if not is_loopback(self.host) and not self.allow_remote:
            raise ConfigError(f"listen address {self.host!r} is not a loopback address; pass --allow-remote "
                              "to accept simulator clients from other machines")
        if not (isinstance(self.port, int) and 0 <= self.port <= 65535):
            raise ConfigError(f"port = {self.port!r}: expected 0..65535")
        for k in ("strict_timeout_s", "bounded_wait_s", "failsafe_timeout_s"):
            check_range(k, getattr(self, k), 0.0, 3600.0, low_open=True)
        check_range("first_actuator_wait_s", self.first_actuator_wait_s, 0.0, 3600.0)
        check_range("bounded_wait_min_s", self.bounded_wait_min_s, 0.0, 3600.0, low_open=True)
        check_range("answer_gap_s", self.answer_gap_s, 0.0, 3600.0, low_open=True)
        if self.baro not in ("height", "water"):
            raise ConfigError(f"baro = {self.baro!r}: expected height or water")
        if not (self.speed_factor > 0):
            raise ConfigError(f"speed_factor = {self.speed_factor!r}: expected a number > 0 (inf = unpaced)")
        if self.log_period_s is not None:
            check_range("log_period_s", self.log_period_s, 0.0, 3600.0, low_open=True)
        if self.mag_field is not None:       # "px4", "wmm", "N,E,D" or a MagneticField: checked here
            object.__setattr__(self, "mag_field", mag_field_for(self.mag_field, self.origin))


@dataclass
class FaultCounters:
    """What went wrong on the link, by kind (see ``hil/README.md``)."""

    nonfinite_actuator: int = 0
    out_of_range_actuator: int = 0
    unexpected_messages: int = 0
    unsupported_commands: int = 0
    stale_actuators: int = 0
    lockstep_timeouts: int = 0
    answer_gaps: int = 0
    connections: int = 0
    disconnects: int = 0
    peers_replaced: int = 0
    silent_peers: int = 0
    failsafe_entries: int = 0
    failsafe_steps: int = 0
    unexpected_types: dict = field(default_factory=dict)


class Pacer:
    """Keeps simulated time at ``speed`` x wall time while active; re-anchors when resumed."""

    def __init__(self, speed: float) -> None:
        self.speed = float(speed)
        self._anchor: tuple[float, float] | None = None

    def reset(self) -> None:
        self._anchor = None

    def delay(self, sim_t: float) -> float:
        """Seconds to wait now so that ``sim_t`` is not ahead of the pace."""
        if not math.isfinite(self.speed):
            return 0.0
        now = time.monotonic()
        if self._anchor is None:
            self._anchor = (now, sim_t)
            return 0.0
        w0, s0 = self._anchor
        return max(0.0, w0 + (sim_t - s0) / self.speed - now)


class HilBridge:
    """Serves a plant over PX4's simulator protocol; see the module docstring.

    The rudder source of a bridged run (:class:`odrc.run_loop.RudderSource`): give it to
    :func:`odrc.run_loop.run_loop`, or use :func:`run_bridge`, which does that for a
    scenario.  :meth:`open` binds the port (``prepare`` does it at the latest), :meth:`close`
    releases the sockets.

    Parameters
    ----------
    config : BridgeConfig
    stream : text stream for the bridge's messages (stderr by default).
    listener : socket.socket, optional
        A TCP socket already bound (for instance to port 0, so that no other process can take
        the port between choosing and listening); the bridge listens on it instead of
        binding ``config.host:config.port``.
    on_open : callable (port) -> None, optional
        Called once the port is bound and the run's files are open, before waiting for a
        client (so a caller can start the client process).
    neutral_when : callable () -> bool, optional
        While it returns True the rudder is neutral, whatever the last actuator message (a
        firmware that says on another link that it is disarmed: PX4's heartbeats).
    tick_us : int, optional
        Strict lockstep on the peer's own controller timer of this period (PX4's rover: 10 ms,
        :class:`hil.px4_source.Px4Source`): in ``strict`` mode, wait (up to ``strict_timeout_s``,
        a hang guard: a timeout is counted in ``lockstep_timeouts``) only on the steps an answer
        is due on (:meth:`next_answer_after_us`, from the first answer on), and not for a peer
        silent for ``failsafe_timeout_s`` (PX4 disarmed), as in ``bounded`` mode; every other
        step goes on at once.
    """

    extra_columns = EXTRA_COLUMNS
    swallowed: tuple[type[BaseException], ...] = (ConfigError,)

    def __init__(self, config: BridgeConfig, *, stream: TextIO | None = None, listener: socket.socket | None = None,
                 on_open: Callable[[int], None] | None = None,
                 neutral_when: Callable[[], bool] | None = None, tick_us: int | None = None) -> None:
        self.cfg = config
        self.neutral_when = neutral_when
        self.tick_us = int(tick_us) if tick_us else None
        #: set by the caller when it knows answers are coming before the first one has (PX4 acked
        #: its arming): the first one is then waited for too (as while the timer is being placed)
        self.answers_expected = False
        self.stream = stream if stream is not None else sys.stderr
        self.stats = LinkStats()
        self.faults = FaultCounters()
        self._bound = listener
        self.on_open = on_open
        self.listener: socket.socket | None = None
        self.link: MavlinkLink | None = None
        self.tlog: TlogWriter | None = None
        self.port = config.port
        # per-peer state
        self._first_actuator = False
        self._streams: dict[int, int] = dict(P.STREAM_DEFAULTS)
        self._stream_us: dict[int, int] = {}     # asked-for intervals (us) of streams not sent every step
        self.bounded_misses = 0                  # steps without an answer within the bound (normal for PX4's rover)
        self.steps_not_waited = 0                # steps on which no answer was due, so none was waited for
        self._period_us: int | None = None       # the peer's answer period (_note_interval)
        self._intervals: deque = deque()
        self._answers: deque = deque()           # time_usec of the last answers
        self._timer_us: int | None = None
        self._last_answer_us: int | None = None
        self._in_gap = False
        self._latency = 0.0
        self._named: dict[str, float] = {}
        self.peer_heartbeat: dict[str, int] | None = None
        self.peer_lockstep_flag: bool | None = None
        # command state
        self.cmd: P.ActuatorCommand | None = None
        self._cmd_t: float = -math.inf
        self._last_rudder = 0.0
        self.in_failsafe = False
        self.round_trips = 0
        self.lockstep_wall_s = 0.0
        self._dt_us = 4000                    # set from the plant by prepare()
        self.stop = StopRequest()             # the run loop's, from start()
        self._started = False

    # -- sockets ---------------------------------------------------------------------------
    def open(self, out_dir: str | Path | None = None) -> int:
        """Bind the listening socket (unless bound already) and open the tlog; returns the port."""
        if self.listener is None:
            if self.cfg.allow_remote and not is_loopback(self.cfg.host):
                self._say(f"WARNING: listening on {self.cfg.host}:{self.cfg.port}, reachable from other machines; "
                          "anyone who can connect can steer the simulated vehicle"
                          + ("" if self.cfg.signing_key else " (no --signing-key)"))
            self.listener = tcp_listen(self.cfg.host, self.cfg.port, bound=self._bound)
            self._bound = None
            self.port = int(self.listener.getsockname()[1])
        if self.cfg.tlog and out_dir is not None and self.tlog is None:
            self.tlog = TlogWriter(Path(out_dir) / "link.tlog")
        return self.port

    def close(self) -> None:
        self._drop_peer(reason=None)
        for sock in (self.listener, self._bound):   # a socket handed over and not yet listening too
            if sock is not None:
                sock.close()
        self.listener = self._bound = None
        if self.tlog is not None:
            self.tlog.close()
            self.tlog = None

    def _say(self, text: str) -> None:
        print(f"odrc hil: {text}", file=self.stream, flush=True)

    def _accept_pending(self, timeout_s: float = 0.0) -> bool:
        """Accept a waiting client (within ``timeout_s``); returns whether one was accepted."""
        if self.listener is None:
            return False
        r, _, _ = select.select([self.listener], [], [], max(0.0, timeout_s))
        if not r:
            return False
        try:
            sock, addr = self.listener.accept()
        except (BlockingIOError, InterruptedError):
            return False
        if self.link is not None:
            self.faults.peers_replaced += 1
            self._drop_peer(reason="replaced by a new connection")
        mav = new_mavlink(self.cfg.system_id, self.cfg.component_id, signing_key=self.cfg.signing_key,
                          link_id=LINK_ID_BRIDGE)
        self.link = MavlinkLink(sock, mav, self.stats, self.tlog, spin_s=self.cfg.spin_s)
        self.faults.connections += 1
        self._first_actuator = False
        self._streams = dict(P.STREAM_DEFAULTS)
        self._stream_us = {}
        self._period_us = self._last_answer_us = None
        self._intervals = deque()
        self._answers = deque()
        self._timer_us = None
        self._in_gap = False
        self._named = {}
        self._latency = 0.0
        self._say(f"simulator client connected from {addr[0]}:{addr[1]}")
        return True

    def _drop_peer(self, reason: str | None) -> None:
        link, self.link = self.link, None
        if link is None:
            return
        if not link.received_any:
            self.faults.silent_peers += 1
        link.close()
        if reason is not None:
            self._say(f"simulator client {link.peer} gone: {reason}")

    def wait_for_client(self) -> bool:
        """Block until the first client connects (``connect_timeout_s``); False on timeout."""
        self._say(f"waiting for a simulator client on tcp:{self.cfg.host}:{self.port}")
        deadline = None if self.cfg.connect_timeout_s is None else time.monotonic() + self.cfg.connect_timeout_s
        while True:
            self.stop.check()
            wait = 0.2 if deadline is None else min(0.2, deadline - time.monotonic())
            if wait <= 0:
                return False
            if self._accept_pending(wait):
                end = time.monotonic() + self.cfg.handshake_wait_s
                while self.link is not None and self.peer_heartbeat is None and time.monotonic() < end:
                    self._receive(end - time.monotonic(), 0.0, 0)
                return True

    # -- messages --------------------------------------------------------------------------
    def _handle(self, msg, t_sim: float, t_usec: int) -> bool:
        """Handle one message; True if it is the answer to the sensor sent at ``t_usec``."""
        mid = msg.get_msgId()
        if mid == P.MSG_HIL_ACTUATOR_CONTROLS:
            cmd, fault = P.validate_actuators(msg, self.cfg.channels)
            if fault is not None:
                setattr(self.faults, fault, getattr(self.faults, fault) + 1)
                return False
            self._first_actuator = True
            self.peer_lockstep_flag = cmd.lockstep
            if cmd.lockstep and (self.cmd is None or cmd.time_usec > self.cmd.time_usec):
                if self._last_answer_us is not None:
                    self._note_interval(cmd.time_usec - self._last_answer_us)
                self._last_answer_us = cmd.time_usec
                self._answers.append(cmd.time_usec)
                if len(self._answers) > 16:
                    self._answers.popleft()
                self._in_gap = False
            self.cmd, self._cmd_t = cmd, t_sim
            if not cmd.lockstep or cmd.time_usec >= t_usec:
                return True
            self.faults.stale_actuators += 1
            return False
        if mid == P.MSG_HEARTBEAT:
            self.peer_heartbeat = {"type": int(msg.type), "autopilot": int(msg.autopilot),
                                   "base_mode": int(msg.base_mode)}
            return False
        if mid == P.mavlink2.MAVLINK_MSG_ID_COMMAND_LONG:
            self._command(msg)
            return False
        if mid == P.mavlink2.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT:
            name = msg.name.decode("ascii", "replace") if isinstance(msg.name, bytes) else str(msg.name)
            name = name.rstrip("\x00")
            if name in ("psi_ref", "psi_i") and math.isfinite(msg.value):
                self._named[name] = float(msg.value)
            return False
        if msg.get_type().startswith("UNKNOWN_"):
            return False                               # counted by the link
        self.faults.unexpected_messages += 1
        t = msg.get_type()
        self.faults.unexpected_types[t] = self.faults.unexpected_types.get(t, 0) + 1
        return False

    def _command(self, msg) -> None:
        m2 = P.mavlink2
        result = m2.MAV_RESULT_UNSUPPORTED
        if msg.command == m2.MAV_CMD_SET_MESSAGE_INTERVAL:
            mid, interval = int(msg.param1), float(msg.param2)
            if mid in self._streams and math.isfinite(interval):
                self._stream_us.pop(mid, None)
                if interval < 0:
                    self._streams[mid] = 0
                elif interval <= self._dt_us:
                    self._streams[mid] = 1                # 0 = the default rate: every step
                else:
                    self._streams[mid] = -1               # by time: the first step at or after each interval
                    self._stream_us[mid] = int(round(interval))
                result = m2.MAV_RESULT_ACCEPTED
            else:
                result = m2.MAV_RESULT_DENIED
        else:
            self.faults.unsupported_commands += 1
        if self.link is not None:
            try:
                self.link.send([self.link.mav.command_ack_encode(msg.command, result)])
            except LinkClosed as exc:
                self._drop_peer(str(exc))

    def _receive(self, timeout_s: float, t_sim: float, t_usec: int) -> bool:
        """One receive; True if the answer to ``t_usec`` came."""
        link = self.link
        if link is None:
            return False
        try:
            msgs = link.receive(timeout_s)
        except LinkClosed as exc:
            self.faults.disconnects += 1
            self._drop_peer(str(exc))
            return False
        answered = False
        for m in msgs:
            answered |= self._handle(m, t_sim, t_usec)
        return answered

    def _note_interval(self, gap_us: int) -> None:
        """The answer period: the shortest interval between answers that makes up at least 10 %
        of the last 64 (PX4's 100 Hz rover on 4 ms steps: 8 and 12 ms alternate, a rare 4 ms)."""
        if gap_us <= 0:
            return
        win = self._intervals
        win.append(gap_us)
        if len(win) > 64:
            win.popleft()
        if len(win) < 8:
            self._period_us = None
            return
        counts: dict[int, int] = {}
        for g in win:
            counts[g] = counts.get(g, 0) + 1
        self._period_us = min(g for g, c in counts.items() if c >= 0.1 * len(win))
        # the peer's own period (PX4: a 10 ms timer), from the mean interval, to 0.5 ms
        self._timer_us = int(round(sum(win) / len(win) / 500.0)) * 500

    def _peer_silent(self, t_sim: float) -> bool:
        """The peer sent actuators, but none for ``failsafe_timeout_s``: disarmed (PX4 sends
        HIL_ACTUATOR_CONTROLS only while armed) or hung; waiting for it would only slow the run."""
        return (self._timed() and self.cmd is not None
                and t_sim - self._cmd_t > self.cfg.failsafe_timeout_s + 1e-9)

    def _timed(self) -> bool:
        """Waits follow the peer's answer timer: bounded lockstep, or strict with ``tick_us``."""
        return self.cfg.lockstep == "bounded" or (self.tick_us is not None and self.cfg.lockstep == "strict")

    def _answer_due(self, t_usec: int) -> bool:
        """Whether an answer can come for the sensor at ``t_usec``: not before the shortest
        interval between two of the peer's answers has passed since the last one (minus one
        physics step), so the steps between PX4's 100 Hz answers are not waited on."""
        if not self._timed() or self._last_answer_us is None:
            return True
        if self._ticking():
            nxt = self._next_tick_us()
            return True if nxt is None else t_usec >= nxt
        if self._period_us is None:
            return True
        return t_usec >= self.next_answer_after_us()

    def _ticking(self) -> bool:
        return self.tick_us is not None and self.cfg.lockstep == "strict"

    def _next_tick_us(self) -> int | None:
        """With a known timer (``tick_us``): the earliest sensor time the next answer can come
        for, from the last answers that came one period apart (each places the tick within a
        step), or None while fewer than two have (PX4's first answer comes on arming, off its
        timer): every step is then waited on, up to 0.1 s (or ``bounded_wait_s`` if longer),
        a miss counted in ``steps_without_answer``, not as a fault."""
        dt, P_ = self._dt_us, self.tick_us
        ans = list(self._answers)
        tail = ans[-1:]
        for a in reversed(ans[:-1]):
            if abs(tail[0] - a - P_) >= dt:
                break
            tail.insert(0, a)
        if len(tail) < 2:
            return None
        n = len(tail)
        return max(a - dt + 1 + (n - i) * P_ for i, a in enumerate(tail))

    def next_answer_after_us(self) -> int:
        """The earliest sensor time an answer can come for.

        A peer whose controller runs on its own timer of period P (PX4's rover: 10 ms) answers
        the first sensor at or after each tick, so each answer a_i bounds its tick to
        (a_i - dt, a_i]; the next tick is after max_i(a_i - dt + n_i P), n_i = the ticks from
        answer i to the next one.  Used while the last 16 answers are each one period apart
        (within a step); otherwise the last answer plus the usual shortest interval."""
        dt, last = self._dt_us, self._last_answer_us
        P_ = self._timer_us
        ans = self._answers
        if P_ and len(ans) >= 8:
            prev = None
            regular = True
            for a in ans:
                if prev is not None and abs(a - prev - P_) >= dt:
                    regular = False
                    break
                prev = a
            if regular:
                n = len(ans)
                return max(a - dt + 1 + (n - i) * P_ for i, a in enumerate(ans))
        return last + self._period_us - dt // 2

    def _await_answer(self, t_sim: float, t_usec: int, pacer: Pacer) -> None:
        cfg = self.cfg
        if (self.link is not None and self._last_answer_us is not None and not self._in_gap
                and t_usec - self._last_answer_us > cfg.answer_gap_s * 1e6 and not self._peer_silent(t_sim)):
            self._in_gap = True
            self.faults.answer_gaps += 1
        if (self.link is not None and (self._first_actuator or self.answers_expected) and cfg.lockstep != "off"
                and not self._peer_silent(t_sim)):
            if not self._answer_due(t_usec):
                self.steps_not_waited += 1
                self._receive(0.0, t_sim, t_usec)
                return
            pacer.reset()
            start = time.monotonic()
            placing = self._ticking() and self._next_tick_us() is None     # the timer's phase not known yet
            guard = cfg.lockstep == "strict" and not placing
            if guard:
                bound = cfg.strict_timeout_s
            elif placing:
                bound = max(cfg.bounded_wait_s, 0.1)      # a miss costs this once or twice, just after arming
            else:
                bound = (min(cfg.bounded_wait_s, max(cfg.bounded_wait_min_s, 5.0 * self._latency))
                         if self._latency else cfg.bounded_wait_s)
            deadline = start + bound
            while self.link is not None:
                if self._receive(max(0.0, deadline - time.monotonic()), t_sim, t_usec):
                    lat = time.monotonic() - start
                    self._latency = lat if not self._latency else 0.9 * self._latency + 0.1 * lat
                    self.round_trips += 1
                    break
                if time.monotonic() >= deadline:
                    if guard:
                        self.faults.lockstep_timeouts += 1
                    else:
                        self.bounded_misses += 1
                    break
            self.lockstep_wall_s += time.monotonic() - start
            return
        # free-running: no client, a client without actuators yet, or lockstep off
        if self.link is not None and not self._first_actuator and cfg.first_actuator_wait_s > 0:
            deadline = time.monotonic() + cfg.first_actuator_wait_s
            while self.link is not None and not self._first_actuator:
                if self._receive(max(0.0, deadline - time.monotonic()), t_sim, t_usec):
                    return
                if time.monotonic() >= deadline:
                    break
            if self._first_actuator:
                return
        if self.link is not None:
            self._receive(0.0, t_sim, t_usec)
        delay = pacer.delay(t_sim)
        while delay > 0:
            if self.link is not None:
                self._receive(min(delay, 0.05), t_sim, t_usec)
            elif self._accept_pending(min(delay, 0.05)):
                pass
            delay = pacer.delay(t_sim)

    # -- the step --------------------------------------------------------------------------
    def rudder(self, t_sim: float, limit_rad: float, sign: int) -> float:
        """The rudder (rad) to apply now (step 4 of the module docstring)."""
        if self.neutral_when is not None and self.neutral_when():
            return 0.0
        cmd = self.cmd
        if cmd is None:
            return 0.0
        if t_sim - self._cmd_t > self.cfg.failsafe_timeout_s + 1e-9:
            if not self.in_failsafe:
                self.in_failsafe = True
                self.faults.failsafe_entries += 1
                self._say(f"failsafe ({self.cfg.failsafe}) at t = {t_sim:.3f} s: no valid actuator command "
                          f"for {t_sim - self._cmd_t:.3f} s")
            self.faults.failsafe_steps += 1
            return 0.0 if self.cfg.failsafe == "neutral" else self._last_rudder
        if self.in_failsafe:
            self.in_failsafe = False
            self._say(f"valid commands again at t = {t_sim:.3f} s; failsafe cleared")
        self._last_rudder = sign * cmd.steering * limit_rad
        return self._last_rudder

    def due_streams(self, k: int, t_usec: int) -> list[int]:
        """The ground-truth streams due at step ``k`` (``time_usec`` ``t_usec``): every n-th step,
        or, for an interval asked for in microseconds, the first step at or after each multiple."""
        due = []
        for mid, every in self._streams.items():
            if every < 0:
                iv = self._stream_us[mid]
                t = t_usec - P.TIME_OFFSET_US
                if k == 0 or t // iv > (t - self._dt_us) // iv:
                    due.append(mid)
            elif every and k % every == 0:
                due.append(mid)
        return due

    def step_messages(self, sample, t_usec: int, k: int, meas) -> list:
        """The messages of step ``k`` (step 2 of the module docstring)."""
        mav = self.link.mav
        out = []
        for mid in self.due_streams(k, t_usec):
            if mid == P.MSG_HIL_STATE_QUATERNION:
                out.append(P.hil_state_quaternion(mav, t_usec, sample))
            elif mid == P.MSG_DEBUG_FLOAT_ARRAY:
                out.append(P.odrc_truth(mav, t_usec, meas))
        if sample.gps is not None:
            out.append(P.hil_gps(mav, t_usec, sample))
        out.append(P.hil_sensor(mav, t_usec, sample, px4_fifo_rounding=self.cfg.px4_fifo_rounding))
        return out

    # -- the run loop's rudder source ----------------------------------------------------------
    def prepare(self, plant, setup: RunSetup) -> Cadence:
        """Check the physics step, build the sensors and bind the port: bad input ends here,
        before any file is written.  The bridge exchanges every physics step."""
        pcfg = setup.plant
        self._dt_us = P.physics_dt_us(plant.dt)
        self._limit = pcfg.rudder_limit_rad
        self._sign = P.steering_sign(setup.design.model)
        self._reference = setup.reference
        cfg, seed = self.cfg, setup.seeds["sensors"]
        self.mag_field = mag_field_for(cfg.mag_field, cfg.origin)
        self.sensors = SensorSuite(pcfg.physics_dt_s, noise=cfg.noise, rates=cfg.rates, mag_field=self.mag_field,
                                   origin=cfg.origin, seed=0 if seed is None else seed, baro=cfg.baro)
        log_period = cfg.log_period_s or setup.control_dt_s
        self.open()
        return Cadence(plant.dt, 1, max(1, int(round(log_period / pcfg.physics_dt_s))))

    def start(self, out_dir: Path, stop: StopRequest) -> None:
        """Open the tlog, call ``on_open(port)``, wait for the first client (``wait_for_peer``)."""
        self.stop = stop
        self._started = True
        self.open(out_dir)
        if self.on_open is not None:
            self.on_open(self.port)
        self._pacer = Pacer(self.cfg.speed_factor)
        if self.cfg.wait_for_peer and not self.wait_for_client():
            raise ConfigError(f"no simulator client connected to tcp:{self.cfg.host}:{self.port} within "
                              f"{self.cfg.connect_timeout_s:g} s")

    def exchange(self, meas, k: int, last: bool) -> float:
        """Physics step ``k``: sensors out, the answer in (not waited for on the ``last``), the rudder."""
        self._accept_pending(0.0)
        t_usec = self.time_usec(k)
        self._t_usec = t_usec
        sample = self.sensors.sample(meas, k)
        if self.link is not None:
            try:
                self.link.send(self.step_messages(sample, t_usec, k, meas))
            except LinkClosed as exc:
                self.faults.disconnects += 1
                self._drop_peer(str(exc))
        if not last:
            self._await_answer(meas.t, t_usec, self._pacer)
        return self.rudder(meas.t, self._limit, self._sign)

    def time_usec(self, k: int) -> int:
        """``time_usec`` of physics step ``k`` (the peer's lockstep clock)."""
        return P.TIME_OFFSET_US + k * self._dt_us

    def row(self, meas) -> tuple[float, dict[str, float]]:
        """psi_ref (the peer's, if it sends one) and the link's columns of :data:`EXTRA_COLUMNS`."""
        cmd = self.cmd
        return self._named.get("psi_ref", self._reference(meas.t)), {
            "psi_i_ctrl": self._named.get("psi_i", float("nan")),
            "steering": cmd.steering if cmd else 0.0,
            "throttle": cmd.throttle if cmd else 0.0,
            "armed": float(bool(cmd and cmd.armed and not self._peer_silent(meas.t))),
            "failsafe": float(self.in_failsafe),
            "peer_connected": float(self.link is not None),
            "time_usec": float(self._t_usec),
            "act_time_usec": float(cmd.time_usec) if cmd else float("nan")}

    def metrics(self, wall_s: float) -> dict[str, Any]:
        """The bridge's entries of ``metrics.json``: configuration, link statistics, faults."""
        cfg = self.cfg
        summary = self.summary()
        field_ = getattr(self, "mag_field", None) or mag_field_for(cfg.mag_field, cfg.origin)
        return {"lockstep": cfg.lockstep, "steering_sign": getattr(self, "_sign", None),
                "round_trips_per_s": summary["round_trips"] / wall_s if wall_s > 0 else None,
                "mag_field_ned_gauss": list(field_.ned_gauss), "mag_field_source": field_.source,
                "origin": {"lat_deg": cfg.origin.lat_deg, "lon_deg": cfg.origin.lon_deg, "name": cfg.origin.name},
                "signing": cfg.signing_key is not None, **summary}

    def finish(self, status: str, message: str) -> None:
        """Close the sockets and the tlog; once a run has started, print how it ended and its faults."""
        self.close()
        if self._started:
            self._started = False
            print(f"odrc hil: {status}{(': ' + message) if message else ''}; faults:\n{self.fault_report()}",
                  file=self.stream, flush=True)

    def summary(self) -> dict:
        f = self.faults
        faults = {k: v for k, v in vars(f).items() if k != "unexpected_types"}
        faults.update({k: v for k, v in self.stats.as_dict().items()
                       if k in ("bad_crc", "bad_bytes", "bad_bytes_total", "bad_signature", "unsigned_rejected",
                                "bad_data_other", "unknown_messages")})
        faults["unexpected_types"] = dict(f.unexpected_types)
        wall = self.lockstep_wall_s
        return {"faults": faults, "link": self.stats.as_dict(), "round_trips": self.round_trips,
                "steps_without_answer": self.bounded_misses, "steps_not_waited": self.steps_not_waited,
                "answer_period_us": self._period_us,
                "stream_intervals_us": {str(mid): (self._stream_us[mid] if every < 0 else every * self._dt_us)
                                        for mid, every in self._streams.items()},
                "round_trips_per_s_waiting": self.round_trips / wall if wall > 0 else None,
                "peer_heartbeat": self.peer_heartbeat, "peer_lockstep_flag": self.peer_lockstep_flag,
                "tlog_packets": self.tlog.packets if self.tlog else 0}

    def fault_report(self) -> str:
        """One line per fault kind that happened (for the exit message)."""
        s = self.summary()["faults"]
        lines = []
        for k, v in s.items():
            if k in ("connections", "unexpected_types") or not v:
                continue
            lines.append(f"  {k:<24} {v}")
        if s["unexpected_types"]:
            lines.append("  unexpected message types: " + ", ".join(f"{k} x{v}" for k, v in s["unexpected_types"].items()))
        return "\n".join(lines) if lines else "  none"


def run_bridge(sc, config: BridgeConfig, *, duration_s: float | None = None, out_dir: str | Path | None = None,
               seed: int | None = None, plots: bool = True, progress: bool | None = None,
               controller_label: str = "hil", on_open: Callable[[int], None] | None = None,
               stream: TextIO | None = None, listener: socket.socket | None = None) -> RunResult:
    """Run scenario ``sc`` behind the bridge; returns an :class:`odrc.run_loop.RunResult`.

    Writes ``log.csv``, ``metrics.json`` and figures like ``odrc run`` (the same run loop)
    plus ``link.tlog``.  Ctrl-C and SIGTERM end the run with status ``interrupted``, keeping
    everything logged so far.

    ``on_open(port)`` is called once the port is bound, before waiting for a client (so a
    caller can start the client process); ``listener``: see :class:`HilBridge`.

    Raises
    ------
    ConfigError
        Bad input (a port in use: nothing written), or no client within ``connect_timeout_s``
        (the run's files are written first, with status ``error``).
    """
    from .firmware_source import run_source

    stream = stream if stream is not None else sys.stderr
    bridge = HilBridge(config, stream=stream, listener=listener, on_open=on_open)
    return raise_no_client(run_source(sc, bridge, controller_label, duration_s=duration_s, out_dir=out_dir,
                                      seed=seed, plots=plots, progress=progress, stream=stream))


def raise_no_client(result: RunResult) -> RunResult:
    """``result``, or the :class:`ConfigError` of a run no simulator client connected to."""
    if result.status == "error" and result.message.startswith("no simulator client"):
        raise ConfigError(result.message)
    return result
