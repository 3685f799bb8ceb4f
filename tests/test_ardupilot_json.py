"""ArduPilot's SITL JSON protocol (hil.ardupilot_json), the firmware launcher (hil.ardupilot_firmware) and
the GUIDED client (hil.ardupilot_gcs).

The codec and lockstep tests use the real MuJoCo plant and a fake ArduPilot that speaks the
real packet format over UDP on 127.0.0.1.  The flight test runs the real ``ardurover``
binary named by ``ODRC_ARDUPILOT_ROVER`` against the real plant, through the one run loop
(:func:`hil.ardupilot_source.run_ardupilot`, what ``odrc run --controller ardupilot`` calls).
"""

from __future__ import annotations

import dataclasses
import math
import os
import signal
import socket
import threading
import time

import numpy as np
import pytest

from firmware_builds import ardupilot_rover_or_skip
from hil.ardupilot_gcs import GcsConfig, yaw_quaternion
from hil.ardupilot_source import ArduPilotJsonSource, ArduPilotSource, run_ardupilot
from hil.ardupilot_json import (MAGIC_16, MAGIC_32, ArduPilotJson, JsonConfig, LockstepTimeout, PwmMap,
                                ServoPacketError, decode_state, encode_servo_packet, encode_state,
                                parse_servo_packet)
from hil.ardupilot_firmware import BOAT_PARAMS, ENV_VAR, ArduRover, find_ardurover
from hil.frames import quat_to_dcm, quat_to_euler
from odrc.errors import ConfigError
from odrc.plant import Plant
from odrc.recorder import read_log
from odrc.runner import prepare_run
from odrc.scenario import load_scenario

DT = 0.004


@pytest.fixture(scope="module")
def calm():
    """The calm scenario's run set-up (coefficient model: a positive rudder turns to port)."""
    return prepare_run(load_scenario("calm"))


# -- codec ------------------------------------------------------------------------------------
@pytest.mark.parametrize("magic, n", [(MAGIC_16, 16), (MAGIC_32, 32)])
def test_servo_packet_round_trip(magic, n):
    pwm = [1000 + 37 * i for i in range(n)]
    data = encode_servo_packet(123456, pwm, frame_rate=250, magic=magic)
    assert len(data) == 8 + 2 * n
    pkt = parse_servo_packet(data)
    assert (pkt.magic, pkt.frame_rate, pkt.frame_count, list(pkt.pwm)) == (magic, 250, 123456, pwm)


@pytest.mark.parametrize("data, kind", [
    (b"", "bad_length"),
    (b"\x1a\x48\xfa\x00", "bad_length"),                                   # half a header
    (encode_servo_packet(1, [1500] * 16)[:-2], "bad_length"),               # one channel short
    (encode_servo_packet(1, [1500] * 16) + b"\x00\x00", "bad_length"),      # one channel long
    (encode_servo_packet(1, [1500] * 16, magic=MAGIC_32)[:40], "bad_length"),  # 32-channel magic, 16 channels
    (b"\x34\x12" + encode_servo_packet(1, [1500] * 16)[2:], "bad_magic"),
    (encode_servo_packet(1, [1500] * 16, frame_rate=0), "bad_frame_rate"),
])
def test_garbage_is_refused_by_kind(data, kind):
    with pytest.raises(ServoPacketError) as info:
        parse_servo_packet(data)
    assert info.value.kind == kind


def test_pwm_map():
    pm = PwmMap()
    assert [pm.normalise(p) for p in (1000, 1250, 1500, 1750, 2000)] == [-1.0, -0.5, 0.0, 0.5, 1.0]
    assert pm.normalise(0) == 0.0                       # no output yet: neutral
    assert pm.normalise(2150) == 1.0 and pm.normalise(850) == -1.0   # clipped inside the accepted range
    pkt = parse_servo_packet(encode_servo_packet(0, [1750, 1500, 1600]))
    assert pm.steering(pkt) == 0.5 and pm.throttle(pkt) == pytest.approx(0.2)
    assert PwmMap(steering_reversed=True).steering(pkt) == -0.5
    pm.check(pkt)
    with pytest.raises(ServoPacketError, match="SERVO1") as info:
        pm.check(parse_servo_packet(encode_servo_packet(0, [3000, 1500, 1500])))
    assert info.value.kind == "pwm_out_of_range"


@pytest.mark.parametrize("kwargs, field", [
    (dict(port=70000), "port"), (dict(steering_sign=0), "steering_sign"), (dict(host="10.1.2.3"), "10.1.2.3"),
    (dict(frame_timeout_s=0.0), "frame_timeout_s"), (dict(rudder_limit_rad=-1.0), "rudder_limit_rad"),
    (dict(steps_per_frame=0), "steps_per_frame"),
])
def test_config_errors_name_the_field(kwargs, field):
    with pytest.raises(ConfigError, match=field):
        JsonConfig(**kwargs)


def test_pwm_map_errors():
    with pytest.raises(ConfigError, match="throttle_channel"):
        PwmMap(throttle_channel=0)
    with pytest.raises(ConfigError, match="pwm_min/trim/max"):
        PwmMap(pwm_trim=2500)


def test_state_is_compact_json_in_ardupilots_frames(calm):
    """What ArduPilot's strstr/sscanf parser needs, and frames consistent with each other."""
    with Plant(calm.plant) as plant:
        plant.step(0.2, n_steps=500)                    # a turn: non-zero rates, heading, sway
        m = plant.measurement()
    data = encode_state(m, m.t)
    assert data.startswith(b"\n{") and data.endswith(b"}\n")
    assert b": " not in data and b", " not in data     # the parser skips exactly 2 chars after a key
    s = decode_state(data)
    assert s["timestamp"] == m.t
    q = np.array(s["quaternion"])
    roll, pitch, yaw = quat_to_euler(q)
    assert yaw == pytest.approx(m.psi, abs=1e-9) and roll == pytest.approx(m.roll, abs=1e-9)
    assert pitch == pytest.approx(m.pitch, abs=1e-9)
    assert s["imu"]["gyro"][2] == pytest.approx(m.r, abs=1e-9)  # FRD yaw rate = the plant's r
    assert abs(m.r) > 1e-3
    R = quat_to_dcm(q)
    # velocity NED = R (body velocity over ground, FRD); position down = depth
    assert np.allclose(R @ [m.u_abs, m.v_abs, m.w_abs], s["velocity"], atol=1e-9)
    assert s["position"][:2] == pytest.approx([m.x, m.y], abs=1e-9) and s["position"][2] == pytest.approx(m.z)
    # specific force: gravity seen in the body is R^T (0, 0, -g) plus the turn's centripetal part
    acc = np.array(s["imu"]["accel_body"])
    assert acc[2] == pytest.approx(-9.81, abs=0.05) and np.linalg.norm(acc) > 9.7
    with pytest.raises(ValueError):
        encode_state(dataclasses.replace(m, gyro=np.array([math.nan, 0.0, 0.0])), m.t)


# -- lockstep against a fake peer on 127.0.0.1 ------------------------------------------------------
class Peer:
    """A raw UDP socket playing ArduPilot, one datagram at a time (single-threaded tests)."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(5.0)
        self.to = ("127.0.0.1", port)

    def send(self, data: bytes) -> None:
        self.sock.sendto(data, self.to)

    def frame(self, n: int, steer_pwm: int = 1500, rate: int = 250) -> None:
        self.send(encode_servo_packet(n, [steer_pwm, 1500, 1600], frame_rate=rate))

    def answer(self) -> dict:
        return decode_state(self.sock.recvfrom(4096)[0])

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def proto_peer(calm):
    proto = ArduPilotJson(JsonConfig(port=0, frame_timeout_s=5.0, first_frame_timeout_s=5.0,
                                     rudder_limit_rad=calm.plant.rudder_limit_rad, steering_sign=-1), DT)
    _, port = proto.open()
    peer = Peer(port)
    yield proto, peer
    peer.close()
    proto.close()


def test_lockstep_repeats_skips_garbage_and_restart(calm, proto_peer):
    proto, peer = proto_peer
    lim = calm.plant.rudder_limit_rad
    with Plant(calm.plant) as plant:
        peer.frame(0, 1750)
        r0 = proto.exchange(plant.measurement(), 0)
        assert r0 == pytest.approx(-0.5 * lim)          # steering +0.5 with steering_sign -1
        plant.step(r0)
        # frame 0 again, sent before our answer (stale: dropped), garbage of every kind ...
        peer.frame(0, 1750)
        for junk in (b"", b"\x1a\x48" + os.urandom(15), b"\x34\x12" + bytes(38),
                     encode_servo_packet(1, [1500] * 16, frame_rate=0),
                     encode_servo_packet(1, [1500] * 16, magic=MAGIC_32)[:40], encode_servo_packet(1, [2900, 1500])):
            peer.send(junk)
        # ... then, once we wait, frame 0 once more (now the answer was "lost") and frame 1
        def later():
            while not proto.waiting:
                time.sleep(0.001)
            peer.frame(0, 1750)
            peer.frame(1, 1250)
        th = threading.Thread(target=later)
        th.start()
        m1 = plant.measurement()
        r1 = proto.exchange(m1, 1)
        th.join()
        assert r1 == pytest.approx(0.5 * lim)           # garbage never reached the rudder
        a, b = peer.answer(), peer.answer()             # the answer to frame 0, and once more for the lost one
        assert a == b and a["timestamp"] == pytest.approx(m1.t) == pytest.approx(DT)
        plant.step(r1)
        peer.frame(3)                                   # frame 2 never came
        proto.exchange(plant.measurement(), 2)
        assert peer.answer()["timestamp"] == pytest.approx(2 * DT)
        plant.step(0.0)
        peer.frame(0)                                   # a restarted ArduPilot
        proto.exchange(plant.measurement(), 3)
        assert peer.answer()["timestamp"] == pytest.approx(3 * DT)
    c = proto.summary()["counters"]
    assert (c["frames"], c["repeated_frames"], c["stale_repeats"], c["skipped_frames"], c["peer_restarts"]) \
        == (4, 1, 1, 1, 1)
    assert (c["bad_length"], c["bad_magic"], c["bad_frame_rate"], c["pwm_out_of_range"]) == (3, 1, 1, 1)
    assert c["answers"] == 4                            # 3 answers + 1 repeat


def test_plant_reset_keeps_ardupilots_clock_and_position_going(calm, proto_peer):
    """A plant back at t = 0 (reset after start-up): ArduPilot sees one more frame of the same
    straight run, neither a physics reset nor a jump of its GPS position."""
    proto, peer = proto_peer
    stamps, north = [], []
    for _ in range(2):                                  # two plants, each from t = 0 at the origin
        with Plant(calm.plant) as plant:
            for _k in range(3):
                peer.frame(proto.counters.frames)
                r = proto.exchange(plant.measurement())
                if proto.counters.frames > 1:
                    s = peer.answer()
                    stamps.append(s["timestamp"])
                    north.append(s["position"][0])
                plant.step(r)
    assert np.allclose(np.diff(stamps), DT), stamps
    assert np.allclose(np.diff(north), calm.plant.speed_m_s * DT, rtol=1e-3), north   # 2 m/s due north
    assert proto.counters.timestamp_resets == 1


def test_frame_rate_sets_steps_per_frame(calm, proto_peer):
    """At 125 Hz one frame is two physics steps: the second step holds the command, no I/O."""
    proto, peer = proto_peer
    with Plant(calm.plant) as plant:
        peer.frame(0, 2000, rate=125)
        proto.exchange(plant.measurement())
        plant.step(proto.last.rudder_rad)
        assert proto.exchange(plant.measurement()) == proto.last.rudder_rad   # held, nothing sent
        plant.step(proto.last.rudder_rad)
        peer.frame(1, 1500, rate=125)
        assert proto.exchange(plant.measurement()) == 0.0
        assert peer.answer()["timestamp"] == pytest.approx(2 * DT)
        for _ in range(2):
            plant.step(0.0)
            if _ == 0:
                assert proto.exchange(plant.measurement()) == 0.0
        peer.frame(2, 1500, rate=300)                   # 300 Hz is no whole number of 4 ms steps
        proto.exchange(plant.measurement())
        assert peer.answer()["timestamp"] == pytest.approx(4 * DT)
    assert proto.steps_per_frame == 1 and proto.counters.frame_rate_mismatch == 1


def test_configured_steps_per_frame_wins_over_the_packets_rate(calm):
    """ArduPilot's frame time follows our timestamps, so a fixed frame of 2 steps is honoured
    whatever frame_rate the packets claim (1200 Hz at boot)."""
    proto = ArduPilotJson(JsonConfig(port=0, steps_per_frame=2), DT)
    peer = Peer(proto.port)
    try:
        with Plant(calm.plant) as plant:
            for n in range(3):
                peer.frame(n, rate=1200)
                proto.exchange(plant.measurement())
                if n:
                    assert peer.answer()["timestamp"] == pytest.approx(2 * n * DT)
                plant.step(proto.last.rudder_rad)
                proto.exchange(plant.measurement())     # the frame's second step: held
                plant.step(proto.last.rudder_rad)
        assert proto.steps_per_frame == 2 and proto.counters.frame_rate_mismatch == 0
    finally:
        peer.close()
        proto.close()


def test_silent_or_dead_peer_ends_the_wait(calm):
    proto = ArduPilotJson(JsonConfig(port=0, first_frame_timeout_s=0.3), DT)
    with proto, Plant(calm.plant) as plant:
        with pytest.raises(LockstepTimeout, match="no new servo packet"):
            proto.exchange(plant.measurement())
        proto.watch = lambda: "ardurover killed by signal 9"
        proto.cfg = dataclasses.replace(proto.cfg, first_frame_timeout_s=600.0)
        with pytest.raises(LockstepTimeout, match="signal 9"):
            proto.exchange(plant.measurement())


class FakeArduPilot(threading.Thread):
    """ArduPilot's side of the JSON loop as SIM_JSON.cpp runs it: send frame n, wait for the
    answer (re-send frame n after 1 s without one), n += 1; garbage before every 7th frame and
    one answer ignored (as if lost) at frame ``drop_at``."""

    def __init__(self, port: int, n_frames: int, drop_at: int = 50, waiting=lambda: True) -> None:
        super().__init__(daemon=True)
        self.waiting = waiting
        self.peer = Peer(port)
        self.n_frames, self.drop_at = n_frames, drop_at
        self.stamps: list[float] = []
        self.garbage = 0
        self.error: BaseException | None = None

    def pwm(self, n: int) -> int:
        return 1000 + (n * 37) % 1001

    def run(self) -> None:
        try:
            dropped = False
            for n in range(self.n_frames + 1):
                if n % 7 == 0:
                    self.peer.send(os.urandom(1 + n % 60))
                    self.garbage += 1
                self.peer.frame(n, self.pwm(n))
                if n == self.n_frames:
                    break                                # the last frame is never answered
                s = self.peer.answer()
                if n == self.drop_at and not dropped:
                    dropped = True
                    while not self.waiting():            # ArduPilot re-sends only after its wait
                        time.sleep(0.001)
                    self.peer.frame(n, self.pwm(n))      # "lost": ask again with the same frame_count
                    s = self.peer.answer()
                self.stamps.append(s["timestamp"])
        except BaseException as exc:  # noqa: BLE001 - reported by the test
            self.error = exc
        finally:
            self.peer.close()


def test_fake_ardupilot_in_lockstep_with_the_plant(calm):
    n = 400
    proto = ArduPilotJson(JsonConfig(port=0, rudder_limit_rad=calm.plant.rudder_limit_rad, steering_sign=-1), DT)
    with proto, Plant(calm.plant) as plant:
        fake = FakeArduPilot(proto.port, n, waiting=lambda: proto.waiting)
        fake.start()
        rudders = []
        for k in range(n + 1):
            r = proto.exchange(plant.measurement(), k)
            rudders.append(r)
            if k < n:
                plant.step(r)
        fake.join(10)
    assert fake.error is None, fake.error
    assert len(fake.stamps) == n and np.allclose(np.diff(fake.stamps), DT) and fake.stamps[0] == pytest.approx(DT)
    lim = calm.plant.rudder_limit_rad
    want = [-PwmMap().normalise(fake.pwm(k)) * lim for k in range(n + 1)]
    assert np.allclose(rudders, want)                    # every rudder is its own frame's PWM
    c = proto.summary()["counters"]
    assert c["frames"] == n + 1 and c["repeated_frames"] == 1 and c["skipped_frames"] == 0
    # random bytes: any length but 40/72, or 40 with a wrong magic (~1/65536 it is right)
    assert c["bad_length"] + c["bad_magic"] == fake.garbage


def test_json_source_for_a_user_started_ardupilot(calm):
    """The run loop's part for ``odrc hil --protocol ardupilot-json``, driven as the loop drives it."""
    n = 200
    src = ArduPilotJsonSource(JsonConfig(port=0))
    with Plant(calm.plant) as plant:
        try:
            cadence = src.prepare(plant, calm)
            assert (cadence.steps_per_exchange, cadence.log_every) == (1, 10)
            fake = FakeArduPilot(src.proto.port, n - 1, waiting=lambda: src.proto.waiting)  # frames 0..n-1
            fake.start()
            src.start(None)
            rows = []
            for k in range(n + 1):
                meas = plant.measurement()
                rudder = src.exchange(meas, k, k == n)
                if k % cadence.log_every == 0 or k == n:
                    rows.append(src.row(meas)[1])
                if k < n:
                    plant.step(rudder)
            fake.join(10)
            m = src.metrics(1.0)
        finally:
            src.finish("completed", "")
    assert fake.error is None, fake.error
    assert len(fake.stamps) == n - 1                 # the last exchange only logs: frame n-1 unanswered
    assert m["ardupilot"]["json"]["counters"]["frames"] == n
    assert rows[-1]["frame_count"] == n - 1 and rows[1]["pwm_steering"] == fake.pwm(10)


# -- firmware launcher ----------------------------------------------------------------------------
def test_find_ardurover_errors(tmp_path, monkeypatch):
    monkeypatch.delenv(ENV_VAR, raising=False)
    with pytest.raises(ConfigError, match=ENV_VAR):
        find_ardurover()
    with pytest.raises(ConfigError, match="no such file"):
        find_ardurover(tmp_path / "nope")
    f = tmp_path / "ardurover"
    f.write_text("#!/bin/sh\n")
    f.chmod(0o644)
    with pytest.raises(ConfigError, match="not executable"):
        find_ardurover(f)
    f.chmod(0o755)
    monkeypatch.setenv(ENV_VAR, str(f))
    assert find_ardurover() == f.resolve()


def test_boat_parameters_say_why():
    lines = BOAT_PARAMS.read_text().splitlines()
    params = {}
    for i, ln in enumerate(lines):
        if ln.strip() and not ln.startswith("#"):
            name, value = ln.split()
            params[name] = float(value)
            j = i - 1                                   # up through its block of parameter lines ...
            while j >= 0 and lines[j].strip() and not lines[j].startswith("#"):
                j -= 1
            assert j >= 0 and lines[j].startswith("#"), f"{name}: no comment says why"   # ... to its comment
    assert params["FRAME_CLASS"] == 2 and params["SERVO1_FUNCTION"] == 26 and params["SERVO3_FUNCTION"] == 70
    # The steering gains follow from the Nomoto K (0.41 1/s) identified on zigzag10: FF = 1 / (K x
    # rudder limit x Rover's speed scaling 1 m/s / 2 m/s); the heading loop's damping ~0.8.
    a = 0.41 * math.radians(35.0) * 0.5
    assert params["ATC_STR_RAT_FF"] == pytest.approx(1 / a, rel=0.02)
    lag = 2.0 / (1 + a * params["ATC_STR_RAT_P"])
    assert 0.7 <= 1 / (2 * math.sqrt(params["ATC_STR_ANG_P"] * lag)) <= 0.9


def test_parallel_runs_get_different_instances(tmp_path):
    a, b = ArduRover.claim_instance(), ArduRover.claim_instance()
    try:
        assert a.n != b.n
    finally:
        a.release()
        b.release()
    c = ArduRover.claim_instance(a.n)                           # released numbers are free again
    assert c.n == a.n
    c.release()
    fw = ArduRover(tmp_path / "ardurover", tmp_path, json_port=9002, mavlink_port=5760, rate_hz=250)
    cmd = fw.command(3)
    assert cmd[cmd.index("-I") + 1] == "3" and cmd[cmd.index("--sim-port-out") + 1] == "9002"
    # the ground-station link on SERIAL1; SERIAL0 unconnected (SITL's wait_clock watches
    # SERIAL0's TCP queue on the wall clock: hil.ardupilot_firmware)
    assert cmd[cmd.index("--serial0") + 1] == "none"
    assert cmd[cmd.index("--serial1") + 1] == "tcpclient:127.0.0.1:5760"
    assert cmd[cmd.index("--defaults") + 1].endswith(str(BOAT_PARAMS))
    with pytest.raises(ConfigError, match="rate_hz"):
        ArduRover(tmp_path, tmp_path, json_port=1, mavlink_port=1, rate_hz=250.5)


def test_source_and_gcs_options_are_checked():
    with pytest.raises(ConfigError, match="gcs_every"):
        ArduPilotSource(gcs_every=0)
    with pytest.raises(ConfigError, match="target_period_s"):
        GcsConfig(target_period_s=3.0)                  # GUIDED gives up after 3 s
    with pytest.raises(ConfigError, match="thrust"):
        GcsConfig(thrust=0.0)                           # zero speed: Rover may reverse its steering


def test_yaw_quaternion():
    assert quat_to_euler(yaw_quaternion(math.radians(-135.0)))[2] == pytest.approx(math.radians(-135.0))


# -- the real ardurover flies the real plant -------------------------------------------------------
def _binary():
    return find_ardurover(ardupilot_rover_or_skip())


STEP_DEG = 30.0
HOLD_S, STEP_S = 3.0, 25.0


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    """``odrc run --controller ardupilot`` (hil.ardupilot_source.run_ardupilot, the one run loop)
    on the calm scenario with a heading schedule 0 -> +30 deg (t = 3 s) -> -30 deg (t = 28 s):
    ArduPilot's start-up runs in lockstep before t = 0, then the plant is reset."""
    binary = _binary()
    sc = load_scenario("calm").with_overrides({
        "reference": {"heading_deg": 0.0, "steps": [[HOLD_S, STEP_DEG], [HOLD_S + STEP_S, -STEP_DEG]]},
        "run": {"duration_s": HOLD_S + 2 * STEP_S}})
    out = tmp_path_factory.mktemp("ardupilot-run")
    result = run_ardupilot(sc, firmware=binary, out_dir=out, plots=False)
    log = read_log(result.log_path)
    m = result.metrics
    print(f"\nardurover through the run loop: {m['sim_s']:.1f} s simulated in {m['wall_s']:.2f} s wall "
          f"({m['rtf']:.1f}x real time), start-up {m['startup_s']:.2f} s simulated in {m['startup_wall_s']:.2f} s; "
          f"milestones {m['ardupilot']['gcs']['milestones']}")
    return log, result


def test_ardurover_starts_up_in_lockstep_before_the_scenario(flight):
    log, result = flight
    m = result.metrics
    assert result.status == "completed", result.message
    gcs, proto = m["ardupilot"]["gcs"], m["ardupilot"]["json"]
    ms = gcs["milestones"]
    assert ms["ekf_using_gps"] <= ms["guided"] <= ms["armed"] <= m["startup_s"]
    assert gcs["armed"] and gcs["custom_mode"] == 15
    # the scenario starts at t = 0 after the reset, with ArduPilot already armed in GUIDED
    assert log["t"][0] == 0.0 and np.all(log["armed"] == 1.0) and np.all(log["guided"] == 1.0)
    assert m["sim_s"] == pytest.approx(HOLD_S + 2 * STEP_S)
    # one new frame per physics step (start-up and scenario), none lost, no fault of any kind
    steps = int(round((m["startup_s"] + m["sim_s"]) / DT))
    assert proto["counters"]["frames"] in (steps, steps + 1)      # + the frame that ends the run
    assert all(v == 0 for v in proto["faults"].values()), proto["faults"]
    assert proto["counters"]["frame_rate_mismatch"] <= 1          # only the boot frame (compiled default 1200 Hz)
    assert proto["frame_rate_hz"] == 250
    # GUIDED never timed out: the targets kept coming well inside its 3 s
    assert gcs["max_target_gap_s"] < 0.25
    assert gcs["mode_changes"][-1][2] == 15
    assert m["ardupilot"]["firmware"]["exit"] is not None          # stopped at the end of the run


def _window(log, t0, t1):
    sel = (log["t"] >= t0) & (log["t"] < t1)
    return {k: v[sel] for k, v in log.items()}


def test_positive_heading_command_turns_to_starboard(flight):
    log, _ = flight
    w = _window(log, HOLD_S, HOLD_S + STEP_S)
    early = _window(log, HOLD_S + 0.1, HOLD_S + 3.0)
    assert early["steering"].mean() > 0.2               # ArduPilot steers to starboard (PWM above 1500)
    assert np.degrees(w["psi"]).max() > 0.7 * STEP_DEG   # and the hull's heading went up
    assert np.degrees(w["psi"][-1]) > 0.5 * STEP_DEG
    # ArduPilot's own yaw follows the true heading (frames: a mirrored quaternion would flip it)
    assert abs(np.degrees(w["ap_yaw"][-1] - w["psi"][-1])) < 5.0


def test_negative_heading_command_turns_to_port(flight):
    log, _ = flight
    t0 = HOLD_S + STEP_S
    w = _window(log, t0, t0 + STEP_S)
    early = _window(log, t0 + 0.1, t0 + 3.0)
    assert early["steering"].mean() < -0.2
    assert np.degrees(w["psi"]).min() < -0.7 * STEP_DEG
    assert abs(np.degrees(w["ap_yaw"][-1] - w["psi"][-1])) < 5.0


def test_firmware_killed_mid_run_ends_it_with_a_reason_and_keeps_every_row(tmp_path):
    """SIGKILL to ardurover during the scenario: status error naming the signal, every logged
    row kept in log.csv and counted in metrics.json."""
    binary = _binary()
    sc = load_scenario("calm").with_overrides({"run": {"duration_s": 200.0}})
    out = tmp_path / "run"
    started = threading.Event()

    def kill_when_flying():
        deadline = time.monotonic() + 600.0          # hang guard only: the run takes seconds
        while time.monotonic() < deadline:
            log = out / "log.csv"
            if log.exists() and log.read_text().count("\n") > 50:     # 2 s of the scenario logged
                started.set()
                os.killpg(_ardurover_pid(out), signal.SIGKILL)   # it leads its own process group
                return
            time.sleep(0.01)

    killer = threading.Thread(target=kill_when_flying, daemon=True)
    killer.start()
    result = run_ardupilot(sc, firmware=binary, out_dir=out, plots=False)
    killer.join(60)
    assert started.is_set()
    assert result.status == "error" and "signal 9" in result.message, result.message
    rows = read_log(result.log_path)
    assert result.metrics["rows"] == rows["t"].size >= 50      # the killer saw 50 rows (and the header)
    assert 0.0 < result.metrics["sim_s"] < 200.0
    assert "signal 9" in result.metrics["ardupilot"]["firmware"]["exit"]


def _ardurover_pid(out):
    """The pid of the ardurover running in ``out/ardurover`` (from /proc: its working directory)."""
    want = str((out / "ardurover").resolve())
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                if os.readlink(f"/proc/{entry}/cwd") == want:
                    return int(entry)
            except OSError:
                continue
    raise AssertionError(f"no ardurover process running in {want}")


def test_clean_stop_keeps_the_frames_going_until_ardurover_exits(tmp_path, calm):
    """SIGTERM ends ardurover cleanly (code 0) because the physics answers until it has gone."""
    src = ArduPilotSource(_binary())
    with Plant(calm.plant) as plant:
        try:
            src.prepare(plant, calm)
            src.start(tmp_path)
            for k in range(500):                        # 2 s simulated: booted, frames flowing
                plant.step(src.exchange(plant.measurement(), k, False))
            metrics = src.metrics(1.0)                  # as the run loop does: metrics, then finish
            assert metrics["ardupilot"]["firmware"]["exit"] is None
        finally:
            src.finish("completed", "")
    assert src.firmware.proc.returncode == 0, src.firmware.exit_reason()
    assert metrics["ardupilot"]["firmware"]["exit"] == "ardurover exited with code 0 (last stderr line: Exitting)"
    assert (tmp_path / "ardurover" / "ardurover.out").read_text().count("JSON received") >= 1


def test_odrc_hil_serves_ardupilots_json_protocol(tmp_path):
    """``odrc hil --protocol ardupilot-json`` for a user-started ArduPilot: the CLI binds UDP on
    127.0.0.1, says where, and runs the scenario in lockstep with whoever sends servo packets."""
    import re
    import subprocess
    import sys

    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "odrc", "hil", "--protocol", "ardupilot-json", "--listen",
                             "udp:127.0.0.1:0", "--scenario", "calm", "--duration", "2", "--out", str(out),
                             "--quiet", "--no-plots"], stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stderr.readline()
        port = int(re.search(r"udp:127\.0\.0\.1:(\d+)", line).group(1))
        fake = FakeArduPilot(port, 600, drop_at=10**9)
        fake.start()
        rc = proc.wait(120)                     # hang guard only: the run takes about a second
        fake.join(10)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.stderr.close()
    assert rc == 0
    rows = read_log(out / "log.csv")
    assert rows["t"][-1] == pytest.approx(2.0) and rows["frame_count"][-1] == 499   # frames 0..499: 2 s at 250 Hz
    import json

    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "completed" and m["ardupilot"]["json"]["counters"]["skipped_frames"] == 0
    assert m["ardupilot"]["json"]["counters"]["bad_length"] + m["ardupilot"]["json"]["counters"]["bad_magic"] > 0


@pytest.mark.parametrize("extra, message", [
    (["--listen", "tcp:127.0.0.1:9002"],
     "odrc: error: --listen = 'tcp:127.0.0.1:9002': expected a udp: address for --protocol ardupilot-json"),
    (["--lockstep", "strict"], "odrc: error: --lockstep: applies to --protocol px4 only (ArduPilot's JSON backend "
                               "synthesises its sensors itself and runs in strict lockstep on frame_count)"),
    (["--noise", "0"], "odrc: error: --noise: applies to --protocol px4 only"),
    (["--no-px4-fifo-rounding"], "odrc: error: --no-px4-fifo-rounding: applies to --protocol px4 only"),
])
def test_odrc_hil_json_refuses_what_it_cannot_honour(extra, message, tmp_path):
    import subprocess
    import sys

    out = tmp_path / "run"
    res = subprocess.run([sys.executable, "-m", "odrc", "hil", "--protocol", "ardupilot-json", "--scenario", "calm",
                          "--out", str(out), *extra], capture_output=True, text=True, timeout=120)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(message)
    assert not out.exists()                     # refused before anything was written


def test_ctrl_c_while_waiting_for_ardupilot_ends_the_run_interrupted(tmp_path):
    """SIGINT while ``odrc hil --protocol ardupilot-json`` waits for the first servo packet:
    status interrupted, exit code 130, the run's files written (not a 60 s wait, then error)."""
    import json
    import subprocess
    import sys

    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "odrc", "hil", "--protocol", "ardupilot-json", "--listen",
                             "udp:127.0.0.1:0", "--scenario", "calm", "--duration", "2", "--out", str(out),
                             "--quiet", "--no-plots"], stderr=subprocess.PIPE, text=True)
    try:
        assert "waiting for ArduPilot's servo packets" in proc.stderr.readline()
        time.sleep(0.5)                          # into the blocking wait (it polls the stop every 0.2 s)
        proc.send_signal(signal.SIGINT)
        rc = proc.wait(30)                       # hang guard only: the first-frame timeout is 60 s
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.stderr.close()
    assert rc == 130
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "interrupted" and m["rows"] == 0
