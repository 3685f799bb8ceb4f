"""What a MAVLink autopilot sees of the six-degree-of-freedom hull in waves (issue 11, item 4).

The bridge runs a 4 m beam sea with ``[model] dof = 6`` in strict lockstep; a client on a real
TCP socket on 127.0.0.1 answers every HIL_SENSOR with a neutral rudder and keeps what it
received.  The wave-induced roll, pitch and heave must reach the firmware: the attitude of
HIL_STATE_QUATERNION, the gyro of HIL_SENSOR and the barometer's height, each equal to the
plant's logged state at the same time stamp.
"""

import math
import os

os.environ.setdefault("MAVLINK20", "1")

import numpy as np
import pytest

from hil.bridge import BridgeConfig
from hil.frames import quat_to_euler
from hil.protocol import PX4_GYRO_FIFO_SCALE, TIME_OFFSET_US
from hil.sensors import SensorNoise
from hil.testing import BridgeThread, RawClient, actuator_frame
from odrc.recorder import read_log
from odrc.scenario import load_scenario

DT_US = 4000
DURATION_S = 20.0


@pytest.fixture(scope="module")
def beam_sea_link(tmp_path_factory):
    out = tmp_path_factory.mktemp("hil6")
    sc = load_scenario("rough").with_overrides({"model": {"dof": 6},
                                                 "wave": {"significant_height_m": 4.0, "direction_deg": 90.0,
                                                          "spreading": "none"}})
    cfg = BridgeConfig(port=0, lockstep="strict", strict_timeout_s=2.0, speed_factor=math.inf, connect_timeout_s=20.0,
                       log_period_s=0.004, handshake_wait_s=0.0, first_actuator_wait_s=2.0,
                       noise=SensorNoise.none(), baro="height")
    bridge = BridgeThread(sc, cfg, duration_s=DURATION_S, out_dir=out)
    bridge.start()
    client = RawClient(bridge.wait_port())
    sensors, states = {}, {}
    try:
        for _ in range(int(DURATION_S / 0.004) + 10):
            try:
                s = client.next_sensor(10.0)
            except (TimeoutError, ConnectionError):
                break
            sensors[s.time_usec] = s
            for m in client.seen:
                if m.get_type() == "HIL_STATE_QUATERNION":
                    states[m.time_usec] = m
            client.seen = []
            client.send_bytes(actuator_frame(client.mav, s.time_usec, 0.0))
    finally:
        client.close()
    result = bridge.finish()
    return result, read_log(out / "log.csv"), sensors, states


def _at(log, t_usec):
    """Row index of the log at a link time stamp (a row every physics step)."""
    t = (np.asarray(t_usec, dtype=np.int64) - TIME_OFFSET_US) / 1e6
    idx = np.searchsorted(log["t"], t - 1e-9)
    ok = (idx < log["t"].size) & (np.abs(log["t"][np.minimum(idx, log["t"].size - 1)] - t) < 1e-6)
    return idx[ok], ok


def test_the_run_completes_and_the_hull_rolls_pitches_and_heaves(beam_sea_link):
    result, log, sensors, states = beam_sea_link
    assert result.status == "completed", result.message
    late = log["t"] > 5.0
    roll, pitch, z = log["roll"][late], log["pitch"][late], log["z"][late]
    assert np.ptp(roll) > math.radians(0.2), np.ptp(roll)           # a beam sea heels the hull
    assert np.ptp(roll) < math.radians(30.0)
    assert np.ptp(pitch) > 0.0 and np.ptp(z) > 1e-3
    assert np.ptp(log["p"][late]) > 0.0 and np.ptp(log["w"][late]) > 0.0


def test_state_quaternion_attitude_is_the_plants_roll_and_pitch(beam_sea_link):
    _, log, _, states = beam_sea_link
    stamps = sorted(states)
    assert len(stamps) > 1000
    idx, ok = _at(log, stamps)
    eul = np.array([quat_to_euler(np.array(states[s].attitude_quaternion, dtype=float))
                    for s, k in zip(stamps, ok) if k])
    assert idx.size > 1000
    # float32 on the wire: 1e-6 rad
    np.testing.assert_allclose(eul[:, 0], log["roll"][idx], atol=2e-6)
    np.testing.assert_allclose(eul[:, 1], log["pitch"][idx], atol=2e-6)
    rollspeed = np.array([states[s].rollspeed for s, k in zip(stamps, ok) if k])
    np.testing.assert_allclose(rollspeed, log["p"][idx], atol=2e-6)
    assert np.ptp(eul[:, 0]) > math.radians(0.2)


def test_hil_sensor_gyro_and_barometer_carry_roll_rate_and_heave(beam_sea_link):
    _, log, sensors, _ = beam_sea_link
    stamps = sorted(sensors)
    idx, ok = _at(log, stamps)
    s = [sensors[t] for t, k in zip(stamps, ok) if k]
    xgyro = np.array([m.xgyro for m in s])
    # noise off: the true FRD rate, moved half a step of PX4's int16 FIFO away from zero (the
    # bridge's default px4_fifo_rounding: PX4's truncation into the FIFO then rounds)
    p = log["p"][idx]
    np.testing.assert_allclose(xgyro, p + np.copysign(0.5 * PX4_GYRO_FIFO_SCALE, p), atol=2e-5)
    baro = [(m.pressure_alt, k) for m, k in zip(s, idx) if m.fields_updated & (1 << 11)]
    assert len(baro) > 100
    alt = np.array([a for a, _ in baro])
    np.testing.assert_allclose(alt, -log["z"][[k for _, k in baro]], atol=1e-3)   # baro height = -depth
    assert np.ptp(alt) > 1e-3
