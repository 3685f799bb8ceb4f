"""PX4 SITL as the run loop's rudder source: firmware + the HIL bridge + an offboard client.

``odrc run --controller px4``.  A :class:`hil.firmware_source.FirmwareSource` (the child's life,
CPU pinning, warm-up, exit reason, metrics) with the bridge (:class:`hil.bridge.HilBridge`,
PX4's simulator protocol on TCP 127.0.0.1:4560+N) as its link and :class:`Px4Offboard` as its
client.  ``prepare`` finds the build and claims an instance N, ``start`` starts ``bin/px4``
(:class:`hil.px4_firmware.Px4Sitl`, the project's airframe) and waits for its connection, and
``warmup`` runs PX4's start-up in lockstep before the scenario's t = 0 (the run loop then resets
the plant; PX4's clock and position stay continuous: the step number goes on, and PX4's world is
turned and shifted so that the hull is where, and heads where, PX4 last saw it: :class:`_Moved`).

Heading.  PX4's Ackermann rover stack (v1.16) supports Offboard with a *position* or a
*velocity* set-point (``AckermannOffboardMode``: velocity -> speed = |v_NE| and yaw
set-point = atan2(v_E, v_N), followed by its yaw -> yaw-rate -> steering cascade); it has no
attitude set-point input over MAVLink and its missions steer along lines, not to headings.
So :class:`Px4Offboard` streams ``SET_POSITION_TARGET_LOCAL_NED`` with velocity only:
``U (cos psi_ref, sin psi_ref)``, U = the hull's surge speed, every ``setpoint_period_s`` of
simulated time (PX4 drops Offboard after ``COM_OF_LOSS_T`` = 1 s without one), sets
Offboard (``MAV_CMD_DO_SET_MODE``, main mode 6) and arms (``MAV_CMD_COMPONENT_ARM_DISARM``).

Throttle.  PX4's speed loop turns that speed set-point into throttle (controls[1]); the
plant's surge is a speed hold at the model's speed (its matrices are linearised there), so
the throttle is logged (``throttle``) but not applied: PX4 is asked for the speed the hull
has, and its speed loop sees what it asks for.

Lockstep and repeatability (docs/px4.md, "Repeatable runs": the same build, scenario and seed
give a byte-identical log).  The bridge is in strict lockstep on PX4's 10 ms controller timer
(``HilBridge(tick_us=PX4_ROVER_TICK_US)``): each answer PX4 computes is waited for before the
next HIL_SENSOR.  PX4 sends HIL_ACTUATOR_CONTROLS only while armed, so during the warm-up each
step *settles* instead: the next goes only once no thread of PX4 or of its start-up script runs
(:meth:`Px4Source._settle`; behind it, PX4's own clock, the ``time_boot_ms`` of its GCS
telemetry, within ``window_s`` of the step).  The client's messages go on PX4's clock and are
taken before the next step (:meth:`Px4Offboard.barrier`); Offboard and arming go on a grid and
are taken on the frame of PX4's COMMAND_ACK.  PX4 and this process share one CPU (``one_cpu``).
"""

from __future__ import annotations

import math
import os
import select
import socket
import sys
import time
from pathlib import Path
from typing import Any, TextIO

from pymavlink.dialects.v20 import common as mavlink2

from odrc.errors import ConfigError, check_range

from .bridge import EXTRA_COLUMNS as BRIDGE_COLUMNS
from .bridge import BridgeConfig, HilBridge
from .firmware_source import FirmwareSource, run_source
from .link import LinkClosed, LinkStats, MavParser, new_mavlink
from .px4_firmware import GCS_PORT_BASE, SIM_PORT_BASE, Px4Sitl, find_px4
from .sensors import SensorNoise

#: PX4 main mode numbers (px4_custom_mode.h): custom_mode = main << 16 | sub << 24.
PX4_MAIN_OFFBOARD = 6
#: PX4's rover control runs on a 10 ms timer (``ScheduleOnInterval(10_ms)`` in
#: ``src/modules/rover_ackermann/RoverAckermann.cpp``): one HIL_ACTUATOR_CONTROLS per tick.
PX4_ROVER_TICK_US = 10_000
#: SET_POSITION_TARGET_LOCAL_NED type_mask: use vx, vy, vz only.
VELOCITY_ONLY_MASK = (1 | 2 | 4) | (64 | 128 | 256) | 1024 | 2048

EXTRA_COLUMNS_PX4 = ("px4_armed", "px4_offboard", "px4_yaw", "px4_roll", "px4_pitch", "px4_time_s")
class Px4Offboard:
    """The GCS side of PX4: heartbeats, arming, Offboard, velocity set-points (module docstring).

    Talks MAVLink 2 over UDP from 127.0.0.1 (a free port) to PX4's GCS link on
    127.0.0.1:18570+N; PX4 answers to the address it last heard from.
    """

    def __init__(self, instance: int, speed_m_s: float, *, setpoint_period_s: float = 0.05,
                 retry_s: float = 0.5, barrier_timeout_s: float = 1.0, ack_grace_s: float = 0.1,
                 stream: TextIO | None = None) -> None:
        check_range("setpoint_period_s", setpoint_period_s, 0.0, 0.5, low_open=True)
        self.target = ("127.0.0.1", GCS_PORT_BASE + instance)
        self.target_system = instance + 1                  # rcS: MAV_SYS_ID = instance + 1
        self.speed = float(speed_m_s)
        self.setpoint_period_s, self.retry_s = setpoint_period_s, retry_s
        self.barrier_timeout_s, self.ack_grace_s = barrier_timeout_s, ack_grace_s
        self.stream = stream if stream is not None else sys.stderr
        self.stats = LinkStats()
        self.mav = new_mavlink(255, 190)
        self.parser = MavParser(self.mav, self.stats)
        self.sock: socket.socket | None = None
        self.heading_rad = 0.0
        self.armed = False
        self.main_mode: int | None = None
        self.heartbeats = 0
        self.px4_time_us: int | None = None               # PX4's lockstep clock, from time_boot_ms
        self.yaw: float | None = None
        self.roll: float | None = None
        self.pitch: float | None = None
        self.statustext: list[tuple[float, str]] = []
        self._chunks: tuple[int, list[str]] | None = None   # a STATUSTEXT in pieces: (id, texts so far)
        self.acks: list[tuple[int, int]] = []
        self.last_ack: dict[int, int] = {}                 # command -> its last MAV_RESULT
        self.prearm_ok: bool | None = None                 # SYS_STATUS: MAV_SYS_STATUS_PREARM_CHECK healthy
        self.milestones: dict[str, float] = {}
        self.setpoints_sent = 0
        self.commands_sent = {"arm": 0, "offboard": 0}
        self.max_setpoint_gap_s = 0.0
        self.disarms = 0
        self._last_sp: float | None = None
        self._next = {"heartbeat": -math.inf, "setpoint": -math.inf, "arm": 0.0, "mode": 0.0}
        self._step_s = 0.004                               # the physics step (set by Px4Source)
        self.pending: tuple[int, float] | None = None      # (command, simulated time sent) awaiting its ACK
        self._acked_at = -math.inf                         # simulated time of the last accepted command
        self.barriers = 0
        self.barrier_timeouts = 0
        self._marker = 0
        self._echo = 0

    @property
    def offboard(self) -> bool:
        return self.main_mode == PX4_MAIN_OFFBOARD

    @property
    def steering(self) -> bool:
        return self.armed and self.offboard

    def open(self) -> None:
        if self.sock is None:
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind(("127.0.0.1", 0))
            s.setblocking(False)
            self.sock = s

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close()
            self.sock = None

    def _send(self, msg) -> None:
        try:
            self.sock.sendto(msg.pack(self.mav), self.target)
        except OSError:
            pass                                           # PX4 not listening yet / gone: retried

    def set_heading(self, psi_rad: float) -> None:
        self.heading_rad = float(psi_rad)

    def poll(self, t_sim: float, timeout_s: float = 0.0) -> None:
        """Read everything PX4 sent (waiting at most ``timeout_s`` for the first datagram)."""
        if self.sock is None:
            return
        if timeout_s > 0:
            r, _, _ = select.select([self.sock], [], [], timeout_s)
            if not r:
                return
        while True:
            try:
                data = self.sock.recv(65536)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:                                # ICMP port unreachable: PX4 not up yet
                return
            for m in self.parser.feed(data):
                self._handle(m, t_sim)

    def _handle(self, m, t_sim: float) -> None:
        if m.get_srcSystem() != self.target_system:
            return
        t = m.get_type()
        tb = getattr(m, "time_boot_ms", None)
        if tb is not None and tb > 0:
            us = int(tb) * 1000
            if self.px4_time_us is None or us > self.px4_time_us:
                self.px4_time_us = us
        if t == "HEARTBEAT" and m.get_srcComponent() == 1:
            self.heartbeats += 1
            self.milestones.setdefault("heartbeat_s", t_sim)
            armed = bool(m.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED)
            mode = (int(m.custom_mode) >> 16) & 0xFF
            if t_sim - self._acked_at < self.ack_grace_s - 1e-9:
                # a heartbeat PX4 composed before the state its ACK reported had been published
                armed, mode = armed or self.armed, mode if mode == PX4_MAIN_OFFBOARD else self.main_mode
            if self.armed and not armed:
                self.disarms += 1
                self._say(f"PX4 disarmed at t = {t_sim:.2f} s")
            self.armed = armed
            self.main_mode = mode
            if armed:
                self.milestones.setdefault("armed_s", t_sim)
            if self.offboard:
                self.milestones.setdefault("offboard_s", t_sim)
        elif t == "ATTITUDE":                             # EKF2 publishes an attitude once tilt-aligned
            self.yaw, self.roll, self.pitch = float(m.yaw), float(m.roll), float(m.pitch)
            self.milestones.setdefault("attitude_s", t_sim)
        elif t == "HOME_POSITION":                        # commander sets home from a valid global position
            self.milestones.setdefault("home_s", t_sim)
        elif t == "SYS_STATUS":
            self.prearm_ok = bool(m.onboard_control_sensors_health & mavlink2.MAV_SYS_STATUS_PREARM_CHECK)
        elif t == "STATUSTEXT":
            self._statustext(m, t_sim)
        elif t == "COMMAND_ACK":
            self.acks.append((int(m.command), int(m.result)))
            self.last_ack[int(m.command)] = int(m.result)
            del self.acks[:-50]
            self._ack(int(m.command), int(m.result), t_sim)
        elif t == "TIMESYNC":
            if int(m.tc1) != 0 and 0 < int(m.ts1) <= self._marker:
                self._echo = max(self._echo, int(m.ts1))

    def _ack(self, command: int, result: int, t_sim: float) -> None:
        """PX4's COMMAND_ACK of the pending command: accepted means taken (commander acks
        DO_SET_MODE and ARM_DISARM once the transition is made), so the state is set from it on
        the frame it came, not from a later heartbeat."""
        if self.pending is None or command != self.pending[0]:
            return
        self.pending = None
        if result != mavlink2.MAV_RESULT_ACCEPTED:
            return
        self._acked_at = t_sim
        if command == mavlink2.MAV_CMD_DO_SET_MODE:
            self.main_mode = PX4_MAIN_OFFBOARD
            self.milestones.setdefault("offboard_ack_s", t_sim)
            self.milestones.setdefault("offboard_s", t_sim)
        elif command == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM:
            self.armed = True
            self.milestones.setdefault("armed_ack_s", t_sim)
            self.milestones.setdefault("armed_s", t_sim)

    def _grid(self, t_sim: float) -> float:
        """The next point of the command grid (multiples of ``retry_s``) after ``t_sim``."""
        return (math.floor(t_sim / self.retry_s + 1e-9) + 1) * self.retry_s

    def _on_grid(self, t_sim: float) -> bool:
        """``t_sim`` is the first step at or after a multiple of ``retry_s`` (steps of 4 ms):
        commands go on a grid of PX4's clock, not on the step a heartbeat happened to be read."""
        n = math.floor(t_sim / self.retry_s + 1e-9)
        return n >= 1 and t_sim - n * self.retry_s < self._step_s - 1e-9

    def barrier(self, t_sim: float) -> bool:
        """Wait (wall bound ``barrier_timeout_s``, counted in ``barrier_timeouts``) until PX4's
        MAVLink receiver has handled everything sent so far: a TIMESYNC request (tc1 = 0, ts1 = a
        marker) is answered by that thread as it reads it (``MavlinkTimesync::handle_message``),
        after the messages before it, whose uORB topics it has then published."""
        if self.sock is None:
            return False
        self._marker += 1
        self.barriers += 1
        self._send(self.mav.timesync_encode(0, self._marker))
        deadline = time.monotonic() + self.barrier_timeout_s
        while self._echo < self._marker:
            left = deadline - time.monotonic()
            if left <= 0:
                self.barrier_timeouts += 1
                return False
            self.poll(t_sim, min(left, 0.05))
        return True

    def _statustext(self, m, t_sim: float) -> None:
        """One STATUSTEXT; a long text comes in 50-character pieces with the same ``id``
        (``chunk_seq`` 0, 1, ...), the last one shorter (PX4: "Arming denied: Resolve system
        health failures firs" + "t"); PX4 ends the texts of its events with a tab."""
        raw = m.text if isinstance(m.text, str) else m.text.decode("ascii", "replace")
        piece = raw.split("\x00", 1)[0]
        ident = int(getattr(m, "id", 0) or 0)
        if self._chunks is not None and (ident != self._chunks[0] or int(m.chunk_seq) == 0):
            self._add_text(t_sim, "".join(self._chunks[1]))       # an unfinished one: keep what came
            self._chunks = None
        if ident == 0:
            self._add_text(t_sim, piece)
            return
        parts = self._chunks[1] if self._chunks is not None else []
        parts.append(piece)
        self._chunks = (ident, parts)
        if len(piece) < 50:                                        # the last piece
            self._add_text(t_sim, "".join(parts))
            self._chunks = None

    def _add_text(self, t_sim: float, text: str) -> None:
        text = text.strip()
        if text and (not self.statustext or self.statustext[-1][1] != text):
            self.statustext.append((t_sim, text))
            del self.statustext[:-50]

    def last_texts(self, n: int = 2) -> list[str]:
        """PX4's last ``n`` different status texts, the newest last."""
        out: list[str] = []
        for _, text in reversed(self.statustext):
            if text not in out:
                out.append(text)
            if len(out) == n:
                break
        return out[::-1]

    def stage(self) -> tuple[list[str], str, str]:
        """How far PX4's start-up got, from what it sent on its GCS link: the stages reached
        (simulator connected; heartbeats on the GCS link; EKF aligned: ATTITUDE, which EKF2
        publishes once its tilt is aligned; home position set: HOME_POSITION, which the commander
        sets from a valid global position; the pre-arm bit of SYS_STATUS; in Offboard), and the
        stage not reached (``not armed``, ``not in Offboard``) and what was asked of PX4 for it,
        with its last answer."""
        ms = self.milestones
        done = ["connected"]
        if not self.heartbeats:
            done.append(f"no heartbeat on its GCS link (UDP {self.target[0]}:{self.target[1]})")
        else:
            done.append("GCS link up")
        if "attitude_s" in ms:
            done.append("EKF aligned")
        if "home_s" in ms:
            done.append("home position set")
        if self.prearm_ok is not None:
            done.append("pre-arm checks passed" if self.prearm_ok else "pre-arm checks failing")
        if self.offboard:
            done.append("in Offboard")
            what, cmd, command = "armed", "arm", mavlink2.MAV_CMD_COMPONENT_ARM_DISARM
        else:
            what, cmd, command = "in Offboard", "offboard", mavlink2.MAV_CMD_DO_SET_MODE
        sent = self.commands_sent[cmd]
        asked = f"{sent} {'arm' if cmd == 'arm' else 'Offboard'} command{'s' if sent != 1 else ''}"
        if sent:
            r = self.last_ack.get(command)
            if r is None:
                asked += ", none answered"
            else:
                entry = mavlink2.enums["MAV_RESULT"].get(r)
                asked += f", last answer {entry.name.removeprefix('MAV_RESULT_') if entry else r}"
        if cmd == "arm" and self.disarms:
            asked += f"; disarmed {self.disarms} time{'s' if self.disarms != 1 else ''}, not re-armed"
        return done, f"not {what}", asked

    def update(self, t_sim: float) -> bool:
        """Poll, then send what is due at simulated time ``t_sim``, all on simulated time: the
        heartbeat every 1 s, the set-point every ``setpoint_period_s``, Offboard and arming
        on a ``retry_s`` grid, one command at a time (the next only after PX4's ACK of the last,
        :meth:`_ack`).  Once PX4's GCS link is up, what was sent is followed by a
        :meth:`barrier`, so PX4 has taken it before the next physics step.  Returns whether
        anything was sent."""
        self.poll(t_sim)
        nxt = self._next
        sent = False
        if t_sim >= nxt["heartbeat"]:
            nxt["heartbeat"] = t_sim + 1.0
            sent = True
            self._send(self.mav.heartbeat_encode(mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0,
                                                 mavlink2.MAV_STATE_ACTIVE))
        if t_sim >= nxt["setpoint"]:
            nxt["setpoint"] = t_sim + self.setpoint_period_s
            if self._last_sp is not None:
                self.max_setpoint_gap_s = max(self.max_setpoint_gap_s, t_sim - self._last_sp)
            self._last_sp = t_sim
            psi = self.heading_rad
            self._send(self.mav.set_position_target_local_ned_encode(
                int(max(0.0, t_sim) * 1000) & 0xFFFFFFFF, self.target_system, 1, mavlink2.MAV_FRAME_LOCAL_NED,
                VELOCITY_ONLY_MASK, 0.0, 0.0, 0.0, self.speed * math.cos(psi), self.speed * math.sin(psi), 0.0,
                0.0, 0.0, 0.0, 0.0, 0.0))
            self.setpoints_sent += 1
            sent = True
        if self.pending is not None and t_sim - self.pending[1] > self.retry_s:
            self.pending = None                            # never answered: asked again on the grid
        if self.heartbeats and self.setpoints_sent >= 10 and self.pending is None and self._on_grid(t_sim):
            if not self.offboard and t_sim >= nxt["mode"]:
                nxt["mode"] = self._grid(t_sim)
                self.commands_sent["offboard"] += 1
                self.pending = (mavlink2.MAV_CMD_DO_SET_MODE, t_sim)
                self._send(self.mav.command_long_encode(self.target_system, 1, mavlink2.MAV_CMD_DO_SET_MODE, 0,
                                                        mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                                        PX4_MAIN_OFFBOARD, 0, 0, 0, 0, 0))
                sent = True
            elif self.offboard and not self.armed and t_sim >= nxt["arm"] and self.disarms == 0:
                nxt["arm"] = self._grid(t_sim)
                self.commands_sent["arm"] += 1
                self.pending = (mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, t_sim)
                self._send(self.mav.command_long_encode(self.target_system, 1,
                                                        mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
                sent = True
        if sent and self.heartbeats:
            self.barrier(t_sim)
        return sent

    def _say(self, text: str) -> None:
        print(f"odrc px4: {text}", file=self.stream, flush=True)

    def summary(self) -> dict:
        return {"armed": self.armed, "main_mode": self.main_mode, "heartbeats": self.heartbeats,
                "milestones": dict(self.milestones), "setpoints_sent": self.setpoints_sent,
                "max_setpoint_gap_s": self.max_setpoint_gap_s, "commands_sent": dict(self.commands_sent),
                "disarms": self.disarms, "acks": [list(a) for a in self.acks[-10:]], "prearm_ok": self.prearm_ok,
                "barriers": self.barriers, "barrier_timeouts": self.barrier_timeouts,
                "statustext": [[round(t, 3), s] for t, s in self.statustext[-10:]],
                "link": self.stats.as_dict()}


class _Moved:
    """A measurement as PX4 sees it after a plant reset: position, velocity and attitude (the raw
    NWU ``pos``, ``linvel``, ``quat``) turned about the vertical by ``a`` (rad, NWU) and
    shifted by ``o`` (m, NWU), so that PX4's world goes on where the start-up left it.  The
    body-frame sensors (gyro, accelerometer) are unchanged; the bridge's compass is computed
    from ``quat``, so it turns with it."""

    __slots__ = ("_m", "pos", "linvel", "quat")

    def __init__(self, meas, a: float, o: tuple[float, float]) -> None:
        import numpy as np

        self._m = meas
        c, s = math.cos(a), math.sin(a)
        p, v, q = meas.pos, meas.linvel, meas.quat
        self.pos = np.array([c * p[0] - s * p[1] + o[0], s * p[0] + c * p[1] + o[1], p[2]])
        self.linvel = np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])
        hw, hz = math.cos(a / 2), math.sin(a / 2)          # (hw, 0, 0, hz) x q: a turn about z first
        self.quat = np.array([hw * q[0] - hz * q[3], hw * q[1] - hz * q[2], hw * q[2] + hz * q[1],
                              hw * q[3] + hz * q[0]])

    def __getattr__(self, name):
        return getattr(self._m, name)


class Px4Source(FirmwareSource):
    """PX4 SITL as a rudder source (module docstring): the bridge (:class:`hil.bridge.HilBridge`,
    the link) and the Offboard client (:class:`Px4Offboard`) on a
    :class:`hil.firmware_source.FirmwareSource` (the child's life, warm-up, metrics).

    Parameters
    ----------
    firmware : PX4 build folder, or None for ``$ODRC_PX4_DIR``.
    ulog : keep PX4's ULog (``SDLOG_MODE`` 2: from boot) in ``<out>/px4/work/log``; False: ``SDLOG_MODE -1``.
    config : bridge options (host and port are set here: 127.0.0.1, 4560 + instance).
    window_s : how far (simulated s) the plant may run ahead of PX4's clock.
    window_wait_s : wall bound of one wait for PX4's clock; then the step goes anyway.
    startup_max_s : simulated seconds PX4 gets to be armed in Offboard.
    extra_params : ``param set-default`` values appended to the run's airframe copy.
    one_cpu : run this thread and PX4 (all its threads inherit the mask) on one CPU from
        ``start`` to ``finish`` (:func:`hil.placement.shared_cpu`; default on): in lockstep
        they mostly take turns (``bench/px4_speed.py`` measures both ways), and on one CPU the
        threads one HIL_SENSOR wakes in PX4 run in the same order every run (on two, runs part
        after a few seconds: docs/px4.md, "Repeatable runs").
    settle : after which steps to wait until every PX4 thread waits
        (:meth:`hil.px4_firmware.Px4Sitl.runnable_threads` is 0) before the next: ``"warmup"``
        (default: the boot, whose start-up script runs on the wall clock, and the commands),
        ``"always"`` (every step of the run too), ``"off"``.
    settle_timeout_s : wall bound of one such wait (a timeout is counted, ``settle_timeouts``).
    """

    name = "PX4"
    steering_mode = "Offboard"
    metrics_key = "px4"
    link_kind = "px4-sim"
    extra_columns = BRIDGE_COLUMNS + EXTRA_COLUMNS_PX4
    swallowed: tuple[type[BaseException], ...] = (ConfigError, LinkClosed)

    def __init__(self, firmware: str | Path | None = None, *, ulog: bool = True, config: BridgeConfig | None = None,
                 window_s: float = 0.06, window_wait_s: float = 2.0, startup_max_s: float = 120.0,
                 extra_params: dict | None = None, one_cpu: bool = True, settle: str = "warmup",
                 settle_timeout_s: float = 1.0, stream: TextIO | None = None) -> None:
        from dataclasses import replace

        super().__init__(one_cpu=one_cpu, startup_max_s=startup_max_s, stream=stream)
        base = config if config is not None else BridgeConfig(noise=SensorNoise())
        # strict lockstep on PX4's 10 ms controller timer (HilBridge at_ticks): each answer PX4
        # computes is waited for before the next HIL_SENSOR; the bound is a hang guard
        self.bridge_config = replace(base, host="127.0.0.1", port=0, allow_remote=False, wait_for_peer=True,
                                     connect_timeout_s=base.connect_timeout_s or 60.0, speed_factor=math.inf,
                                     lockstep="off" if base.lockstep == "off" else "strict")
        if settle not in ("warmup", "always", "off"):
            raise ConfigError(f"settle = {settle!r}: expected warmup, always or off")
        check_range("settle_timeout_s", settle_timeout_s, 0.0, 60.0)
        self.settle, self.settle_timeout_s = settle, settle_timeout_s
        #: how long PX4 must stay quiet: a thread our message or PX4's new time wakes shows as
        #: runnable only once the kernel has delivered the wake-up (loopback TCP: a softirq)
        self.settle_quiet_s = 0.0003
        self.settles = 0
        self.settle_timeouts = 0
        self._warming = True
        check_range("window_s", window_s, 0.0, 10.0, low_open=True)
        check_range("window_wait_s", window_wait_s, 0.0, 60.0, low_open=True)
        self.firmware_path = firmware
        self.ulog = ulog
        self.window_us = int(window_s * 1e6)
        self.window_wait_s = window_wait_s
        self.extra_params = dict(extra_params or {})
        self.build: Path | None = None
        self.offb: Px4Offboard | None = None
        self.window_waits = 0
        self.window_timeouts = 0
        self._k0 = 0
        self._turn = 0.0                                   # PX4's frame = plant's turned by this (NWU, rad)
        self._offset = (0.0, 0.0)                          # ... and shifted by this (NWU, m)
        self.reset_heading_jump_deg: float | None = None
        self._instance = None
        self._cpu0: float | None = None

    @property
    def px4(self) -> Px4Sitl | None:
        """The PX4 process (the firmware)."""
        return self.firmware

    # -- RudderSource ------------------------------------------------------------------------
    def prepare(self, plant, setup):
        self.build = find_px4(self.firmware_path)
        holder: dict[str, socket.socket] = {}

        def usable(n: int) -> bool:
            s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                s.bind(("127.0.0.1", SIM_PORT_BASE + n))
            except OSError:
                s.close()
                return False
            holder["sock"] = s
            return True

        self._instance = Px4Sitl.claim_instance(usable=usable)
        self.link = HilBridge(self.bridge_config, stream=self.stream, listener=holder["sock"],
                              neutral_when=self._disarmed, tick_us=PX4_ROVER_TICK_US)
        self.reference = setup.reference
        self.offb = Px4Offboard(self._instance.n, setup.plant.speed_m_s, stream=self.stream)
        self.offb._step_s = setup.plant.physics_dt_s
        return self.link.prepare(plant, setup)

    def make_firmware(self, out_dir: Path) -> Px4Sitl:
        fw = Px4Sitl(self.build, out_dir / "px4", self._instance, ulog=self.ulog, extra_params=self.extra_params)
        self._instance = None                              # the firmware releases it
        self.offb.open()
        self._cpu0 = time.process_time()
        return fw

    def connect(self, out_dir: Path, stop) -> None:
        """Wait for PX4's simulator connection."""
        try:
            self.link.start(out_dir, stop)
        except ConfigError as exc:
            why = self.gone()
            raise LinkClosed(f"{exc}" + (f"; {why}" if why else "")) from None
        self.offb.set_heading(self.reference(0.0))

    def _disarmed(self) -> bool:
        """PX4 says (HEARTBEAT) it is disarmed: the rudder is neutral, whatever its last actuator message."""
        return self.offb is not None and bool(self.offb.heartbeats) and not self.offb.armed

    def _px4_step(self, meas, k: int, last: bool) -> float:
        ob, bridge = self.offb, self.link
        t_usec = bridge.time_usec(k + self._k0)
        if ob.px4_time_us is not None and bridge.link is not None:
            if t_usec - ob.px4_time_us > self.window_us:
                self.window_waits += 1
                deadline = time.monotonic() + self.window_wait_s
                while t_usec - ob.px4_time_us > self.window_us and bridge.link is not None:
                    left = deadline - time.monotonic()
                    if left <= 0:
                        self.window_timeouts += 1
                        break
                    ob.poll(meas.t, min(left, 0.05))
                    self._check_alive()
        if bridge.link is None:
            self.gone(2.0)                                 # a closed link is usually PX4 gone: say how
            self._check_alive()
            why = self.gone()
            raise LinkClosed("PX4's simulator connection closed" + (f" ({why})" if why else ""))
        shifted = _Moved(meas, self._turn, self._offset) if (self._turn, self._offset) != (0.0, (0.0, 0.0)) else meas
        rudder = bridge.exchange(shifted, k + self._k0, last)
        bridge.answers_expected = ob.armed                 # PX4 answers from its arming on: wait for the first
        settle = self.settle == "always" or (self.settle == "warmup" and self._warming)
        if settle:
            self._settle()
        if ob.update((t_usec - 1_000_000) * 1e-6) and settle:   # PX4's time: continuous across the reset
            self._settle()
        return rudder

    def _settle(self) -> None:
        """Wait until every PX4 thread waits (module docstring of :mod:`hil.px4_firmware`:
        :meth:`~hil.px4_firmware.Px4Sitl.runnable_threads`), at most ``settle_timeout_s``: what
        this step's time and messages woke in PX4 has run before the next step."""
        fw = self.firmware
        if fw is None:
            return
        self.settles += 1
        start = time.monotonic()
        deadline = start + self.settle_timeout_s
        quiet_since = None
        while True:
            now = time.monotonic()
            if fw.runnable_threads():
                quiet_since = None
            elif quiet_since is None:
                quiet_since = now
            elif now - quiet_since >= self.settle_quiet_s:
                return                                     # quiet for settle_quiet_s: a wake-up in flight has shown
            if now >= deadline:
                self.settle_timeouts += 1
                return
            os.sched_yield()

    def _check_alive(self) -> None:
        why = self.gone()
        if why is not None:
            raise LinkClosed(f"PX4 stopped: {why}")

    def exchange(self, meas, k: int, last: bool) -> float:
        self.offb.set_heading(self.reference(max(0.0, float(meas.t))) - self._turn)
        return self._px4_step(meas, k, last)

    # -- the warm-up ---------------------------------------------------------------------------
    def steering(self) -> bool:
        return self.offb.steering

    def statustext(self) -> list[tuple[float, str]]:
        return self.offb.statustext

    def not_steering(self) -> str:
        """The warm-up's error: the stage PX4 reached (:meth:`Px4Offboard.stage`), the one it did
        not, the bound, and PX4's last status texts, on one line."""
        done, missing, asked = self.offb.stage()
        texts = self.offb.last_texts(2)
        said = ("PX4's last status texts: " + "; ".join(f'"{t}"' for t in texts)) if texts else "PX4 sent no status text"
        return (f"PX4 {', '.join(done)}, {missing} after {self.startup_max_s:g} s of simulated time "
                f"(startup_max_s; {asked}); {said}")

    def warmup_exchange(self, meas, k: int) -> float:
        self.offb.set_heading(self.reference(0.0) - self._turn)
        return self._px4_step(meas, k, False)

    def warmed_up(self, start, end, steps: int) -> None:
        """PX4's clock goes on (the step count); its world is turned and shifted for the reset."""
        self._k0 += steps
        self._warming = False
        # The run loop now resets the plant to ``start``: turn and shift PX4's world so that the
        # hull is where, and heads where, PX4 last saw it (without this, PX4 saw the heading jump
        # back at t = 0 by what the sea turned the hull during the start-up: 0.2-3.8 deg measured,
        # ``reset_heading_jump_deg``; a jump its EKF, trusting the gyro, took tens of seconds to follow).
        seen = _Moved(end, self._turn, self._offset)
        self.reset_heading_jump_deg = math.degrees(math.remainder(end.psi - start.psi, 2 * math.pi))
        self._turn -= math.remainder(end.psi - start.psi, 2 * math.pi)          # NWU yaw = -NED heading
        c, s = math.cos(self._turn), math.sin(self._turn)
        p = start.pos
        self._offset = (seen.pos[0] - (c * p[0] - s * p[1]), seen.pos[1] - (s * p[0] + c * p[1]))

    def row(self, meas):
        psi_ref, extra = self.link.row(meas)
        ob = self.offb
        extra["armed"] = float(ob.armed) if ob.heartbeats else extra["armed"]
        extra.update({"px4_armed": float(ob.armed), "px4_offboard": float(ob.offboard),
                      "px4_yaw": math.remainder(ob.yaw + self._turn, 2 * math.pi) if ob.yaw is not None else math.nan,
                      "px4_roll": ob.roll if ob.roll is not None else math.nan,
                      "px4_pitch": ob.pitch if ob.pitch is not None else math.nan,
                      "px4_time_s": (ob.px4_time_us - 1_000_000) * 1e-6 if ob.px4_time_us else math.nan})
        return psi_ref, extra

    # -- metrics and the end ---------------------------------------------------------------------
    def metrics(self, wall_s: float):
        self._bridge_metrics = self.link.metrics(wall_s) if self.link is not None else {}
        return super().metrics(wall_s)

    def link_faults(self):
        return self._bridge_metrics.get("faults") or {}

    def own_timeouts(self) -> int:
        # every wall-clock bound that let the run go on without PX4: the clock window, a
        # settle (the boot stepped before PX4 was idle) and a barrier (a command or set-point
        # stepped past before PX4 read it); each makes the run depend on the machine's load
        barrier = self.offb.barrier_timeouts if self.offb is not None else 0
        return self.window_timeouts + self.settle_timeouts + barrier

    def extra_metrics(self):
        return {"bridge": self._bridge_metrics}

    def source_metrics(self):
        fw = self.firmware
        return {"offboard": self.offb.summary() if self.offb else None,
                "reset_heading_jump_deg": self.reset_heading_jump_deg,
                "window_waits": self.window_waits, "window_timeouts": self.window_timeouts,
                "settle": self.settle, "settles": self.settles, "settle_timeouts": self.settle_timeouts,
                "instance": fw.n if fw else None, "shared_cpu": self.cpu,
                "cpu_s": {"px4": fw.cpu_s() if fw else None,
                          "odrc": time.process_time() - self._cpu0 if self._cpu0 is not None else None}}

    def firmware_metrics(self):
        fw = self.firmware
        return {"build": str(fw.build), "run_dir": str(fw.run_dir), "console": str(fw.stdout_path),
                "ulog": "on" if fw.ulog else "off (SDLOG_MODE -1)", "log_dir": str(fw.log_dir),
                "ulogs": fw.ulogs(), "exit": fw.exit_reason()}

    def firmware_exit(self):
        return {"exit": self.firmware.exit_reason(), "ulogs": self.firmware.ulogs()}

    def close_client(self) -> None:
        if self.offb is not None:
            self.offb.close()
        if self._instance is not None:
            self._instance.release()
            self._instance = None


def run_px4(sc, *, firmware: str | Path | None = None, duration_s: float | None = None,
            out_dir: str | Path | None = None, seed: int | None = None, plots: bool = True,
            progress: bool | None = None, ulog: bool = True, extra_params: dict | None = None,
            one_cpu: bool = True, startup_max_s: float = 120.0, settle: str = "warmup",
            stream: TextIO | None = None):
    """``odrc run --controller px4``: scenario ``sc`` flown by PX4 SITL in Offboard.

    Starts PX4 (``firmware``, default ``$ODRC_PX4_DIR``) in ``<out>/px4/``, runs its start-up in
    lockstep before the scenario's t = 0 (``startup_s`` in ``metrics.json``), then the scenario
    with the reference as PX4's heading set-point.  A PX4 that is not armed in Offboard after
    ``startup_max_s`` simulated seconds ends the run with status ``error`` and the stage it reached
    (:meth:`Px4Source.not_steering`).  Returns an :class:`odrc.run_loop.RunResult`.
    """
    src = Px4Source(firmware, ulog=ulog, extra_params=extra_params, one_cpu=one_cpu, startup_max_s=startup_max_s,
                    settle=settle, stream=stream)
    return run_source(sc, src, "px4", duration_s=duration_s, out_dir=out_dir, seed=seed, plots=plots,
                      progress=progress, stream=stream)
