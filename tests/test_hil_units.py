"""Frames, sensor synthesis, protocol helpers, estimator: properties against independent references."""

import math
import os
import struct

import numpy as np
import pytest

from hil import frames, protocol as P
from hil.estimator import HeadingSwayEstimator
from hil.link import TlogWriter, is_loopback, load_signing_key, parse_endpoint
from hil.sensors import (BARO_BITS, EARTH_FIELD, MAG_BITS, MJCF_FIELD, SensorNoise, SensorSuite, due_steps,
                         isa_height_m, isa_pressure_hpa, mag_body_frd, pressure_hpa)
from odrc.errors import ConfigError

RNG = np.random.default_rng(3)


def _rand_quat():
    q = RNG.normal(size=4)
    return q / np.linalg.norm(q)


# -- frames ------------------------------------------------------------------------------------
def test_conversions_are_involutions():
    v = RNG.normal(size=3)
    np.testing.assert_array_equal(frames.flu_to_frd(frames.flu_to_frd(v)), v)
    np.testing.assert_array_equal(frames.nwu_to_ned(frames.nwu_to_ned(v)), v)


@pytest.mark.parametrize("i", range(5))
def test_quaternion_conversion_rotates_like_the_vector_conversions(i):
    """R_NED<-FRD(q') v_FRD == nwu_to_ned(R_NWU<-FLU(q) flu_to_frd(v_FRD)) for any attitude."""
    q = _rand_quat()
    v = RNG.normal(size=3)
    lhs = frames.quat_to_dcm(frames.quat_nwu_flu_to_ned_frd(q)) @ v
    rhs = frames.nwu_to_ned(frames.quat_to_dcm(q) @ frames.flu_to_frd(v))
    np.testing.assert_allclose(lhs, rhs, atol=1e-12)


def test_mujoco_yaw_is_minus_the_ned_heading():
    a = 0.7
    q = [math.cos(a / 2), 0.0, 0.0, math.sin(a / 2)]          # yaw a about +z (up) in NWU
    assert frames.quat_to_euler(frames.quat_nwu_flu_to_ned_frd(q))[2] == pytest.approx(-a)


def test_euler_round_trip():
    for _ in range(10):
        rpy = (RNG.uniform(-3, 3), RNG.uniform(-1.5, 1.5), RNG.uniform(-3, 3))
        np.testing.assert_allclose(frames.quat_to_euler(frames.euler_to_quat(*rpy)), rpy, atol=1e-12)


def test_geodetic_offsets():
    o = frames.GeoOrigin()
    lat, lon, alt = o.geodetic(0.0, 0.0, 5.0)
    assert (lat, lon, alt) == (o.lat_deg, o.lon_deg, -5.0)
    lat, lon, _ = o.geodetic(1000.0, 1000.0, 0.0)
    # independent: the haversine distance on a sphere of the local mean radius
    m_r, n_r = o.radii_m()
    r = math.sqrt(m_r * n_r)
    p1, p2 = math.radians(o.lat_deg), math.radians(lat)
    dl = math.radians(lon - o.lon_deg)
    h = math.sin((p2 - p1) / 2) ** 2 + math.cos(p1) * math.cos(p2) * math.sin(dl / 2) ** 2
    assert 2 * r * math.asin(math.sqrt(h)) == pytest.approx(math.hypot(1000, 1000), rel=2e-3)


# -- sensors against the plant's own MuJoCo sensors ------------------------------------------
@pytest.fixture(scope="module")
def turning_plant():
    """The calm hull after 20 s of 10 deg rudder: turning, heading far from zero."""
    from odrc.scenario_objects import build_plant_config
    from odrc.plant import Plant
    from odrc.scenario import load_scenario

    cfg = build_plant_config(load_scenario("calm"))
    with Plant(cfg) as plant:
        plant.step(math.radians(10), n_steps=5000)
        meas = [plant.measurement()]
        for _ in range(30):
            plant.step(math.radians(10))
            meas.append(plant.measurement())
    return cfg, meas


def test_mag_equals_mujocos_magnetometer_for_the_mjcf_field(turning_plant):
    cfg, meas = turning_plant
    suite = SensorSuite(cfg.physics_dt_s, noise=SensorNoise.none(), mag_field=MJCF_FIELD)
    m = meas[0]
    assert abs(m.psi) > 0.5
    s = suite.sample(m, 0)
    # MuJoCo's <magnetometer> (tesla, FLU) with option magnetic = the MJCF field; 1 T = 1e4 gauss
    np.testing.assert_allclose(s.mag, frames.flu_to_frd(m.mag) * 1e4, atol=1e-9)


def test_imu_and_truth_against_the_plant_state(turning_plant):
    cfg, meas = turning_plant
    suite = SensorSuite(cfg.physics_dt_s, noise=SensorNoise.none())
    for k, m in enumerate(meas):
        s = suite.sample(m, k)
        assert s.gyro[2] == pytest.approx(m.r, abs=1e-12)                # FRD yaw rate = the plant's r
        assert s.accel[2] == pytest.approx(-9.81, abs=1e-3)               # specific force, level hull
        assert s.accel[1] == pytest.approx(m.v_dot + m.u_abs * m.r, abs=1e-6)   # lateral: v' + u r
        tr = s.truth
        assert frames.quat_to_euler(tr["q"])[2] == pytest.approx(m.psi, abs=1e-12)
        np.testing.assert_allclose(tr["pos"], [m.x, m.y, m.z], atol=1e-12)
        # the barometer reads the ISA air pressure of altitude -depth: a firmware's baro altitude
        # is the hull's height, 1 m of depth reads as 1 m (not ~840 m of water pressure)
        assert isa_height_m(s.abs_pressure_hpa) == pytest.approx(-m.z, abs=1e-6)
        assert s.pressure_alt_m == pytest.approx(-m.z, abs=1e-6)
    water = SensorSuite(cfg.physics_dt_s, noise=SensorNoise.none(), baro="water")
    assert water.sample(meas[0], 0).abs_pressure_hpa == pytest.approx(pressure_hpa(meas[0].z))


def test_baro_height_model_and_bad_input():
    assert isa_pressure_hpa(0.0) == pytest.approx(1013.25)
    assert isa_pressure_hpa(-5.0) == pytest.approx(1013.85, abs=0.01)     # 5 m deep: 0.6 hPa above p0
    for h in (-50.0, -6.0, -5.0, 0.0, 100.0):
        assert isa_height_m(isa_pressure_hpa(h)) == pytest.approx(h, abs=1e-6)
    # a metre of depth moves the reading by a metre, against hundreds for raw water pressure
    assert isa_height_m(isa_pressure_hpa(-6.0)) - isa_height_m(isa_pressure_hpa(-5.0)) == pytest.approx(-1.0)
    assert isa_height_m(pressure_hpa(6.0)) - isa_height_m(pressure_hpa(5.0)) < -500.0     # ~ -590 m
    with pytest.raises(ConfigError, match="baro"):
        SensorSuite(0.004, baro="air")


def test_pressure_and_field_model():
    assert pressure_hpa(0.0) == 1013.25
    assert pressure_hpa(10.0) == pytest.approx(1013.25 + 1025 * 9.81 * 10 / 100)
    assert math.degrees(EARTH_FIELD.declination_rad) == pytest.approx(12.62, abs=0.01)
    assert math.degrees(EARTH_FIELD.inclination_rad) == pytest.approx(60.36, abs=0.01)
    assert np.linalg.norm(EARTH_FIELD.ned_gauss) == pytest.approx(0.46942, abs=1e-5)
    # level, heading north: the body sees the NED field itself
    np.testing.assert_allclose(mag_body_frd([1, 0, 0, 0], EARTH_FIELD), EARTH_FIELD.ned_gauss)


def test_update_rates_and_field_bits(turning_plant):
    cfg, meas = turning_plant
    assert sum(due_steps(k, 0.004, 0.01) for k in range(2500)) == 1000
    assert sum(due_steps(k, 0.004, 0.02) for k in range(2500)) == 500
    assert sum(due_steps(k, 0.004, 0.2) for k in range(2500)) == 50
    suite = SensorSuite(cfg.physics_dt_s, noise=SensorNoise.none())
    bits = [suite.sample(meas[0], k).fields_updated for k in range(10)]
    assert all(b & 0x3F == 0x3F for b in bits)                           # accel + gyro every step
    assert [k for k, b in enumerate(bits) if b & MAG_BITS == MAG_BITS] == [0, 3, 5, 8]
    assert [k for k, b in enumerate(bits) if b & BARO_BITS == BARO_BITS] == [0, 5]
    assert all(b & 0x400 == 0 for b in bits)                             # no airspeed (diff pressure)


def test_noise_is_seeded_and_has_the_stated_spread(turning_plant):
    cfg, meas = turning_plant
    m = meas[0]
    a = [SensorSuite(cfg.physics_dt_s, seed=5).sample(m, k).gyro for k in range(3)]
    b = [SensorSuite(cfg.physics_dt_s, seed=5).sample(m, k).gyro for k in range(3)]
    c = [SensorSuite(cfg.physics_dt_s, seed=6).sample(m, k).gyro for k in range(3)]
    assert a == b and a != c
    suite = SensorSuite(cfg.physics_dt_s, seed=1, noise=SensorNoise(gyro_bias_std=0.0))
    g = np.array([suite.sample(m, k).gyro for k in range(4000)]) - frames.flu_to_frd(m.gyro)
    assert np.std(g, axis=0) == pytest.approx([1e-3] * 3, rel=0.05)
    assert np.abs(np.mean(g, axis=0)).max() < 1e-4


# -- protocol ------------------------------------------------------------------------------------
class _Act:
    def __init__(self, steer, thr=0.0, mode=129, flags=1, t=5):
        self.controls = [steer, thr] + [0.0] * 14
        self.mode, self.flags, self.time_usec = mode, flags, t


@pytest.mark.parametrize("steer,fault", [(math.nan, "nonfinite_actuator"), (math.inf, "nonfinite_actuator"),
                                         (-math.inf, "nonfinite_actuator"), (1.01, "out_of_range_actuator"),
                                         (-3.0, "out_of_range_actuator")])
def test_bad_actuator_values_are_refused(steer, fault):
    assert P.validate_actuators(_Act(steer), P.ChannelMap()) == (None, fault)


def test_actuator_decoding():
    ch = P.ChannelMap()
    cmd, f = P.validate_actuators(_Act(0.25, 0.5), ch)
    assert f is None and (cmd.steering, cmd.throttle, cmd.armed, cmd.lockstep) == (0.25, 0.5, True, True)
    cmd, _ = P.validate_actuators(_Act(0.25, 0.5, mode=1), ch)                     # disarmed -> neutral
    assert (cmd.steering, cmd.armed) == (0.0, False)
    cmd, _ = P.validate_actuators(_Act(1.00005), ch)                                 # rounding: clipped
    assert cmd.steering == 1.0
    cmd, _ = P.validate_actuators(_Act(0.25), P.ChannelMap(steering_reversed=True))
    assert cmd.steering == -0.25
    cmd, f = P.validate_actuators(_Act(0.1, math.nan), P.ChannelMap(throttle=-1))   # unmapped NaN ignored
    assert f is None
    with pytest.raises(ConfigError):
        P.ChannelMap(steering=16)
    with pytest.raises(ConfigError):
        P.ChannelMap(steering=1, throttle=1)


def test_physics_step_in_microseconds():
    assert P.physics_dt_us(0.004) == 4000 and P.physics_dt_us(0.0025) == 2500
    with pytest.raises(ConfigError, match="microseconds"):
        P.physics_dt_us(1.5e-6 + 1e-4 / 3)


def test_steering_sign_matches_the_plant_response():
    """Positive steering must increase the heading: check the sign against MuJoCo itself."""
    from odrc.scenario_objects import build_plant_config, build_model
    from odrc.plant import Plant
    from odrc.scenario import load_scenario

    for name, expected in (("paper", 1), ("calm", -1)):
        sc = load_scenario(name)
        sign = P.steering_sign(build_model(sc))
        assert sign == expected
        cfg = build_plant_config(sc)
        psi = []
        for steering in (0.0, 0.1):          # same waves and initial state; only the rudder differs
            with Plant(cfg) as plant:
                plant.step(sign * steering * cfg.rudder_limit_rad, n_steps=2500)
                psi.append(plant.measurement().psi_unwrapped)
        assert psi[1] - psi[0] > 0.02, (name, psi)


# -- link ------------------------------------------------------------------------------------------
def test_tlog_is_readable_by_mavutil(tmp_path):
    from pymavlink import mavutil
    from pymavlink.dialects.v20 import common as m2

    mav = m2.MAVLink(None, 1, 200)
    key = os.urandom(32)
    smav = m2.MAVLink(None, 1, 200)
    smav.signing.secret_key, smav.signing.sign_outgoing, smav.signing.timestamp = key, True, 1
    w = TlogWriter(tmp_path / "x.tlog")
    w.write(mav.heartbeat_encode(0, 12, 0, 0, 0).pack(mav))
    w.write(smav.hil_sensor_encode(1000, *([0.0] * 13), 0x1FFF, 0).pack(smav))
    w.close()
    raw = (tmp_path / "x.tlog").read_bytes()
    t0 = struct.unpack(">Q", raw[:8])[0]
    assert t0 & 3 == 0 and abs(t0 / 1e6 - __import__("time").time()) < 60
    conn = mavutil.mavlink_connection(str(tmp_path / "x.tlog"), dialect="common")
    assert [conn.recv_msg().get_type(), conn.recv_msg().get_type()] == ["HEARTBEAT", "HIL_SENSOR"]


def test_signing_key_files(tmp_path):
    k = os.urandom(32)
    (tmp_path / "hex").write_text(k.hex() + "\n")
    (tmp_path / "pass").write_text("correct horse battery staple\n")
    (tmp_path / "empty").write_text("  \n")
    assert load_signing_key(tmp_path / "hex") == k
    import hashlib

    assert load_signing_key(tmp_path / "pass") == hashlib.sha256(b"correct horse battery staple").digest()
    with pytest.raises(ConfigError, match="empty"):
        load_signing_key(tmp_path / "empty")
    with pytest.raises(ConfigError, match="cannot read"):
        load_signing_key(tmp_path / "missing")


def test_endpoints():
    assert parse_endpoint("tcp:127.0.0.1:4561", "tcp", "127.0.0.1", 4560, "--listen") == ("tcp", "127.0.0.1", 4561)
    assert parse_endpoint("4562", "tcp", "127.0.0.1", 4560, "--listen") == ("tcp", "127.0.0.1", 4562)
    with pytest.raises(ConfigError, match="--listen"):
        parse_endpoint("tcp:host:port:x", "tcp", "127.0.0.1", 4560, "--listen")
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.2")


def test_a_reserved_port_is_ours_and_refuses_connects_until_the_bridge_listens():
    import socket

    from hil.bridge import BridgeConfig, HilBridge
    from hil.link import reserve_tcp_port

    sock = reserve_tcp_port()
    port = sock.getsockname()[1]
    with pytest.raises(ConnectionRefusedError):
        socket.create_connection(("127.0.0.1", port), timeout=5.0).close()
    other = socket.socket()
    other.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    with pytest.raises(OSError):                   # nobody else can take it meanwhile
        other.bind(("127.0.0.1", port))
    other.close()
    bridge = HilBridge(BridgeConfig(port=0), listener=sock)
    try:
        assert bridge.open() == port
        socket.create_connection(("127.0.0.1", port), timeout=5.0).close()    # now it listens
    finally:
        bridge.close()
    assert sock.fileno() == -1                     # the bridge owned it and closed it
    unused = reserve_tcp_port()                     # handed over, never opened: closed all the same
    HilBridge(BridgeConfig(port=0), listener=unused).close()
    assert unused.fileno() == -1


# -- estimator -----------------------------------------------------------------------------------
def test_heading_filter_converges_and_removes_gyro_bias():
    psi_true, bias = 2.0, 2e-3
    est = HeadingSwayEstimator(EARTH_FIELD, speed_m_s=2.0)
    q = frames.euler_to_quat(0.0, 0.0, psi_true)
    mag = mag_body_frd(q, EARTH_FIELD)
    for k in range(250 * 120):
        t = k * 0.004
        est.update_imu(t, (0.0, 0.0, bias), (0.0, 0.0, -9.81), mag if k % 3 == 0 else None)
        if k % 50 == 0:
            est.update_gps(2.0 * math.cos(psi_true), 2.0 * math.sin(psi_true), 0.2)
    assert est.psi == pytest.approx(psi_true, abs=1e-3)
    assert est.bias == pytest.approx(bias, rel=0.05)
    assert est.r == pytest.approx(0.0, abs=1e-4) and abs(est.v) < 1e-3 and est.u == pytest.approx(2.0)


def test_heading_filter_tilt_compensation():
    """Rolled and pitched by 5 deg: the magnetic heading is still the true heading."""
    est = HeadingSwayEstimator(EARTH_FIELD)
    roll, pitch, psi = math.radians(5), math.radians(-5), -2.5
    q = frames.euler_to_quat(roll, pitch, psi)
    g_body = frames.quat_to_dcm(q).T @ np.array([0, 0, 9.81])
    est.update_imu(0.0, (0, 0, 0), -g_body, mag_body_frd(q, EARTH_FIELD))
    assert (est.roll, est.pitch) == (pytest.approx(roll), pytest.approx(pitch))
    assert est.psi == pytest.approx(psi, abs=1e-9)


# -- command line ----------------------------------------------------------------------------------
def _parse(*argv):
    import argparse

    from hil.cli import add_hil_commands

    p = argparse.ArgumentParser()
    add_hil_commands(p.add_subparsers(dest="command", required=True))
    return p.parse_args(list(argv))


def test_cli_registers_both_commands_with_handlers():
    from hil.cli import autopilot_main, bridge_config_from_args, hil_main

    a = _parse("hil", "--listen", "tcp:127.0.0.1:4561", "--lockstep", "strict", "--failsafe", "hold",
               "--steering-channel", "2", "--noise", "0")
    assert a.handler is hil_main
    cfg = bridge_config_from_args(a)
    assert (cfg.port, cfg.lockstep, cfg.failsafe, cfg.channels.steering) == (4561, "strict", "hold", 2)
    assert cfg.noise == SensorNoise.none()
    assert _parse("autopilot", "--state", "estimated").handler is autopilot_main


def test_cli_refuses_remote_addresses_without_the_flag():
    from hil.cli import autopilot_config_from_args, bridge_config_from_args
    from odrc.scenario import load_scenario

    with pytest.raises(ConfigError, match="--allow-remote"):
        bridge_config_from_args(_parse("hil", "--listen", "tcp:0.0.0.0:4560"))
    assert bridge_config_from_args(_parse("hil", "--listen", "tcp:0.0.0.0:4560", "--allow-remote")).host == "0.0.0.0"
    sc = load_scenario("paper")
    with pytest.raises(ConfigError, match="--allow-remote"):
        autopilot_config_from_args(_parse("autopilot", "--connect", "tcp:10.0.0.2:4560"), sc)
    with pytest.raises(ConfigError, match="--allow-remote"):
        autopilot_config_from_args(_parse("autopilot", "--gcs", "udp:10.0.0.9:14550"), sc)
    cfg = autopilot_config_from_args(_parse("autopilot", "--gcs", "none"), sc)
    assert cfg.gcs is None and cfg.controller == "odrc"


def test_python_m_hil_exits_2_with_one_line_on_bad_input():
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "hil", "hil", "--listen", "tcp:0.0.0.0:4560"], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0 and "--allow-remote" in r.stderr


def test_scenario_round_trips_through_json(tmp_path):
    from hil.cli import load_any_scenario, write_scenario_json
    from odrc.scenario import load_scenario

    for name in ("paper", "heading-steps", "beam-current"):
        sc = load_scenario(name)
        back = load_any_scenario(str(write_scenario_json(sc, tmp_path / f"{name}.json")))
        assert back.sections == sc.sections and back.name == sc.name


def test_bounded_wait_floor_is_checked():
    from hil.bridge import BridgeConfig
    with pytest.raises(ConfigError, match=r"^bounded_wait_min_s = 0.0: expected a number in \(0, 3600\]$"):
        BridgeConfig(bounded_wait_min_s=0.0)
    # a floor above the bound is capped by it (a --bound-ms below 0.5 ms keeps working)
    assert BridgeConfig(bounded_wait_s=1e-4).bounded_wait_min_s == 5e-4


# -- one firmware source: one definition of lockstep_faults (hil.firmware_source) ---------------
def test_lockstep_faults_is_one_named_list_per_link_and_every_name_is_a_counter_of_that_link():
    """``lockstep_faults`` counts the same kinds of event for PX4 and ArduPilot (timeouts, gaps,
    lost or restarted peers, failsafes, malformed commands) by name, never "every counter":
    statistics of a healthy lockstep and link events the lockstep does not depend on stay out."""
    from hil.ardupilot_json import ArduPilotJson, JsonConfig
    from hil.ardupilot_source import ArduPilotSource
    from hil.bridge import BridgeConfig, HilBridge
    from hil.firmware_source import LOCKSTEP_FAULTS, FirmwareSource, lockstep_faults
    from hil.px4_source import Px4Source

    bridge_faults = HilBridge(BridgeConfig(port=0)).summary()["faults"]
    json_faults = ArduPilotJson(JsonConfig(port=0), 0.004).summary()["faults"]
    assert set(LOCKSTEP_FAULTS["px4-sim"]) <= set(bridge_faults)
    assert set(LOCKSTEP_FAULTS["ardupilot-json"]) <= set(json_faults)
    assert (Px4Source.link_kind, ArduPilotSource.link_kind) == ("px4-sim", "ardupilot-json")
    # every counter at 1: only the named ones count, plus the source's own timeouts
    ones = {k: 1 for k, v in bridge_faults.items() if isinstance(v, int)}
    assert lockstep_faults("px4-sim", ones) == 6
    assert lockstep_faults("px4-sim", ones, own_timeouts=2) == 8
    for stat in ("stale_actuators", "connections", "peers_replaced", "failsafe_steps", "unexpected_messages"):
        assert lockstep_faults("px4-sim", {stat: 5}) == 0, stat
    ones = {k: 1 for k in json_faults}
    assert lockstep_faults("ardupilot-json", ones) == 7
    for stat in ("peer_changes", "send_errors", "stale_repeats"):
        assert lockstep_faults("ardupilot-json", {stat: 5}) == 0, stat
    assert lockstep_faults("ardupilot-json", None) == 0
    # one warm-up, one metrics shape for both firmwares
    assert Px4Source.warmup is ArduPilotSource.warmup is FirmwareSource.warmup
    assert Px4Source.finish is ArduPilotSource.finish is FirmwareSource.finish


def test_a_firmware_source_writes_how_the_child_ended_into_the_metrics_it_returned():
    """The shape every firmware shares: ``metrics`` gives startup_s, lockstep_faults (the one
    definition) and the firmware's entries; ``finish`` stops the child and writes its exit into
    that same dict (the loop writes metrics.json after finish), then closes the client."""
    from hil.firmware_source import FirmwareSource

    calls = []

    class Child:
        def exit_reason(self):
            return "fake exited with code 0" if "stop" in calls else None

        def stop(self, **kw):
            calls.append("stop")

    class Link:
        def finish(self, status, message):
            calls.append("link")

    class Fake(FirmwareSource):
        metrics_key, link_kind = "fake", "ardupilot-json"

        def link_faults(self):
            return {"skipped_frames": 2, "peer_changes": 7, "send_errors": 1}

        def firmware_metrics(self):
            return {"exit": self.firmware.exit_reason()}

        def close_client(self):
            calls.append("client")

    src = Fake()
    src.link, src.firmware, src.startup_s = Link(), Child(), 4.5
    m = src.metrics(1.0)
    assert m == {"startup_s": 4.5, "lockstep_faults": 2, "fake": {"firmware": {"exit": None}}}
    src.finish("completed", "")
    assert calls == ["link", "stop", "client"]
    assert m["fake"]["firmware"]["exit"] == "fake exited with code 0"


def test_the_command_line_takes_its_choices_and_defaults_from_the_bridge():
    """One home for them (hil/bridge_defaults.py): the parser shows what BridgeConfig and
    ChannelMap use, and building it imports no pymavlink."""
    import subprocess
    import sys

    from hil import bridge_defaults as D
    from hil.bridge import BridgeConfig
    from hil.protocol import ChannelMap
    from odrc.cli import build_parser

    cfg, ch = BridgeConfig(), ChannelMap()
    args = build_parser().parse_args(["hil"])
    assert (args.lockstep, args.timeout, args.bound_ms * 1e-3, args.first_actuator_wait, args.failsafe,
            args.failsafe_timeout, args.speed) == (cfg.lockstep, cfg.strict_timeout_s, cfg.bounded_wait_s,
                                                   cfg.first_actuator_wait_s, cfg.failsafe, cfg.failsafe_timeout_s,
                                                   cfg.speed_factor)
    assert (args.steering_channel, args.throttle_channel) == (ch.steering, ch.throttle)
    assert (not args.no_px4_fifo_rounding) == cfg.px4_fifo_rounding
    assert cfg.port == D.PX4_SIM_PORT
    probe = "import sys, hil.cli; print('pymavlink' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert out.stdout.strip() == "False", out.stderr
