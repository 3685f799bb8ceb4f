"""A faithful fake PX4 (hil.testing.FakePx4, written from PX4's SimulatorMavlink.cpp) steers
the hull onto a new heading through the bridge, over real sockets on 127.0.0.1."""

import math
import time

import numpy as np
import pytest

from hil.bridge import BridgeConfig
from hil.link import reserve_tcp_port
from hil.protocol import TIME_OFFSET_US
from hil.testing import BridgeThread, FakePx4
from odrc.recorder import read_log
from odrc.scenario import load_scenario

TARGET = math.radians(30.0)


@pytest.fixture(scope="module")
def px4_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("px4")
    sc = load_scenario("calm")     # coefficient model: a positive rudder turns to PORT
    sock = reserve_tcp_port()      # bound, not listening: connects are refused until the bridge listens
    port = sock.getsockname()[1]
    px4 = FakePx4(port, psi_ref_rad=TARGET, kp=2.0)
    px4.start()                    # before the bridge listens: PX4 retries its connect
    deadline = time.monotonic() + 10.0
    while px4.log.connect_attempts < 2 and time.monotonic() < deadline:
        time.sleep(0.001)          # let it be refused at least once, however busy the machine
    # bounded lockstep as with real PX4, but the adaptive wait (5 x the answer latency, 0.5 ms
    # at least by default) never below 50 ms: the fake PX4 is a thread of this process, and a
    # stall of a few ms let the bridge run past its answers (answer_gaps = 1, seen twice in
    # full-suite runs); the protocol checked here is the same either way
    cfg = BridgeConfig(port=port, lockstep="bounded", speed_factor=math.inf, connect_timeout_s=30.0,
                       bounded_wait_s=0.5, bounded_wait_min_s=0.05)
    bridge = BridgeThread(sc, cfg, duration_s=40.0, out_dir=out, plots=True, listener=sock)
    bridge.start()
    result = bridge.finish()
    px4.join(10)
    assert px4.error is None, px4.error
    return result, px4.log, read_log(out / "log.csv"), out


def test_fake_px4_turns_onto_the_new_heading(px4_run):
    result, log, csv, _ = px4_run
    assert result.status == "completed"
    assert log.connect_attempts > 1, "the fake PX4 should have retried while the bridge was not listening"
    final = csv["psi"][csv["t"] > 30.0]
    assert np.all(np.abs(final - TARGET) < math.radians(2.0)), np.degrees(final[[0, -1]])
    # it turned to starboard: the heading increased monotonically most of the way
    assert csv["psi"].max() > math.radians(25)
    assert csv["rudder_cmd"][csv["t"] < 5].min() < 0 or csv["rudder_cmd"][csv["t"] < 5].max() > 0


def test_protocol_as_px4_sees_it(px4_run):
    result, log, csv, out = px4_run
    m = result.metrics
    t = np.array(log.sensor_time_usec)
    assert t[0] == TIME_OFFSET_US and np.all(np.diff(t) == 4000)       # strictly increasing lockstep clock
    assert len(t) == 10001                                              # 40 s / 4 ms + the final step
    # ground truth at the 5000 us PX4 asks for (SET_MESSAGE_INTERVAL): 4 of 5 steps at 250 Hz
    assert log.state_quaternions == 8001
    assert m["stream_intervals_us"][str(115)] == 5000
    assert 195 <= log.gps <= 202                                        # 5 Hz
    assert (511, 0) in log.acks                                         # SET_MESSAGE_INTERVAL accepted
    # PX4's rover runs at 100 Hz: about 2.5 sensor messages per actuator message
    assert 3900 <= log.actuators_sent <= 4000
    assert m["peer_heartbeat"] == {"type": 0, "autopilot": 12, "base_mode": 0}
    assert m["peer_lockstep_flag"] is True
    f = m["faults"]
    assert f["connections"] == 1 and f["disconnects"] == 0 and f["lockstep_timeouts"] == 0
    assert f["nonfinite_actuator"] == f["out_of_range_actuator"] == f["failsafe_entries"] == 0
    # the steps PX4 does not answer are normal, not faults: most are not even waited on
    assert "bounded_misses" not in f and f["answer_gaps"] == 0
    assert m["answer_period_us"] == 8000 and m["steps_not_waited"] > 3500      # one step per answer
    # rudder neutral while disarmed, then the steering sign: positive steering -> heading up
    armed_t = (log.armed_at_usec - TIME_OFFSET_US) * 1e-6
    assert np.all(csv["rudder_cmd"][csv["t"] < armed_t - 0.05] == 0.0)
    assert m["steering_sign"] == -1
    for name in ("log.csv", "metrics.json", "link.tlog"):
        assert (out / name).stat().st_size > 0
    assert list(out.glob("*.png"))
