"""Faults and bad input on the simulator link, each over real sockets on 127.0.0.1.

The bridge must keep running, never apply a non-finite command, count each kind of fault,
fall back to its failsafe while no valid command arrives, and log every step.
"""

import math
import os
import time

import numpy as np
import pytest

from hil.bridge import BridgeConfig
from hil.protocol import TIME_OFFSET_US
from hil.testing import BridgeThread, RawClient, actuator_frame, unknown_frame
from odrc.recorder import read_log
from odrc.scenario import load_scenario

STEER = 0.5
DT_US = 4000


def _garbage(n: int, seed: int = 7) -> bytes:
    """Random bytes without MAVLink start bytes (0xFD, 0xFE), so the next frame survives."""
    rng = np.random.default_rng(seed)
    return bytes(b for b in rng.integers(0, 256, 4 * n, dtype=np.uint8).tolist() if b not in (0xFD, 0xFE))[:n]


def _run(tmp_path, script, *, duration_s=1.0, **cfg_kw):
    """Run the calm scenario behind a strict bridge and drive it with ``script(client, bridge)``."""
    sc = load_scenario("calm")
    kw = dict(port=0, lockstep="strict", strict_timeout_s=0.05, failsafe_timeout_s=0.02, speed_factor=math.inf,
              connect_timeout_s=20.0, log_period_s=0.004, handshake_wait_s=0.0, first_actuator_wait_s=1.0)
    kw.update(cfg_kw)
    bridge = BridgeThread(sc, BridgeConfig(**kw), duration_s=duration_s, out_dir=tmp_path)
    bridge.start()
    port = bridge.wait_port()
    script(port, bridge)
    res = bridge.finish()
    return res, read_log(tmp_path / "log.csv")


def _serve(client, n, on_step=None, steer=STEER):
    """Answer n sensor messages; ``on_step(k, sensor)`` may return bytes to send instead of the answer."""
    for k in range(n):
        try:
            s = client.next_sensor(5.0)
        except (TimeoutError, ConnectionError):
            return
        k_bridge = (s.time_usec - TIME_OFFSET_US) // DT_US
        data = on_step(k_bridge, s) if on_step else None
        if data is None:
            data = actuator_frame(client.mav, s.time_usec, steer)
        if data:
            client.send_bytes(data)


def _wait_logged(log_path, timeout_s: float = 30.0, **values: float) -> None:
    """Wait until the newest complete row of the bridge's log has these column ``values``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            lines = log_path.read_text().split("\n")[:-1]     # the last piece may be a half-written row
        except OSError:
            lines = []
        if len(lines) >= 2:
            header, row = lines[0].split(","), lines[-1].split(",")
            if all(float(row[header.index(k)]) == v for k, v in values.items()):
                return
        time.sleep(0.01)
    raise AssertionError(f"the bridge never logged a row with {values}")


def test_corrupt_frames_bad_values_and_odd_messages(tmp_path):

    def script(port, bridge):
        c = RawClient(port)
        mav = c.mav

        def on_step(k, s):
            good = actuator_frame(mav, s.time_usec, STEER)
            if k == 10:
                return _garbage(200) + good
            if k == 20:                                   # a truncated frame swallows the next one
                return actuator_frame(mav, s.time_usec, STEER)[:15] + good
            if k == 30:
                bad = bytearray(actuator_frame(mav, s.time_usec, STEER))
                bad[-1] ^= 0x5A
                return bytes(bad) + good
            if k in (40, 41, 42):
                return actuator_frame(mav, s.time_usec, [math.nan, math.inf, -math.inf][k - 40]) + good
            if k in (43, 44):
                return actuator_frame(mav, s.time_usec, [1.5, -7.0][k - 43]) + good
            if k == 50:
                return unknown_frame() + good
            if k == 51:
                return mav.attitude_encode(0, 0, 0, 0, 0, 0, 0).pack(mav) + good
            if k == 52:
                return mav.command_long_encode(1, 200, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(mav) + good
            if 60 <= k < 80:                              # 20 steps of NaN only: failsafe after 5
                return actuator_frame(mav, s.time_usec, math.nan)
            return None

        _serve(c, 400, on_step)
        c.close()

    res, log = _run(tmp_path, script, duration_s=1.0)
    f = res.metrics["faults"]
    assert res.status == "completed"
    assert f["bad_bytes"] >= 1 and f["bad_bytes_total"] >= 200
    assert f["bad_crc"] >= 2                              # the corrupted frame and the truncated one
    assert f["nonfinite_actuator"] == 3 + 20
    assert f["out_of_range_actuator"] == 2
    assert f["unknown_messages"] == 1
    assert f["unexpected_messages"] == 1 and f["unexpected_types"] == {"ATTITUDE": 1}
    assert f["unsupported_commands"] == 1
    assert f["failsafe_entries"] == 1
    assert f["lockstep_timeouts"] >= 20                   # the steps without a valid answer
    # the log: every step, all finite, the failsafe visible
    assert log["t"].shape == (251,)
    np.testing.assert_allclose(np.diff(log["t"]), 0.004)
    assert np.all(np.isfinite(log["rudder_cmd"])) and np.all(np.isfinite(log["rudder"]))
    held = -STEER * res.metrics.get("rudder_limit_rad", math.radians(35.0))
    t = log["t"]
    fs = log["failsafe"] > 0
    assert fs.any() and np.all(log["rudder_cmd"][fs] == 0.0)           # neutral in the failsafe
    assert np.all((t[fs] > 0.24) & (t[fs] < 0.33))                     # 5 steps into the NaN burst, until it ends
    normal = (t > 0.01) & (t < 0.235)
    np.testing.assert_allclose(log["rudder_cmd"][normal], held)         # faults before it never moved the rudder
    assert np.all(log["rudder_cmd"][t > 0.33] == pytest.approx(held))   # valid commands again


def test_silent_peer_disconnect_and_px4_restart(tmp_path):
    def script(port, bridge):
        log = tmp_path / "log.csv"
        silent = RawClient(port)                      # connects and says nothing ...
        _wait_logged(log, peer_connected=1)           # ... while the bridge runs with it
        silent.close()
        _wait_logged(log, peer_connected=0)           # (else, on a busy machine, b replaces it)
        b = RawClient(port)
        _serve(b, 60)                                # lockstep for 60 steps ...
        b.close()                                    # ... then PX4 dies mid-run
        _wait_logged(log, peer_connected=0, failsafe=1)    # no PX4 for long enough: the failsafe
        c = RawClient(port)                          # and a new PX4 connects
        _serve(c, 10_000)
        c.close()

    # a long strict timeout: a stalled test thread must not fire the failsafe a second time
    res, log = _run(tmp_path, script, duration_s=3.0, speed_factor=2.0, first_actuator_wait_s=0.0,
                    strict_timeout_s=2.0)
    f = res.metrics["faults"]
    assert res.status == "completed"
    assert f["connections"] == 3
    assert f["silent_peers"] == 1
    assert f["disconnects"] == 2                      # the silent one's close and the dead PX4
    assert f["failsafe_entries"] == 1                 # while no PX4 was there
    assert log["t"].shape == (751,)
    assert np.all(np.isfinite(log["rudder_cmd"]))
    gap = log["peer_connected"] == 0
    assert gap.any() and np.all(log["rudder_cmd"][gap & (log["failsafe"] > 0)] == 0.0)
    assert log["peer_connected"][-2] == 1 and log["armed"][-2] == 1     # the restarted PX4 steers to the end
    assert np.abs(log["rudder_cmd"][-2]) > 0


def test_replaced_peer_and_hold_failsafe(tmp_path):
    def script(port, bridge):
        a = RawClient(port)
        _serve(a, 30)
        b = RawClient(port)                           # a second client while the first is connected
        _serve(b, 10_000, steer=-STEER)
        a.close()
        b.close()

    res, log = _run(tmp_path, script, duration_s=0.4, failsafe="hold")
    f = res.metrics["faults"]
    assert f["peers_replaced"] == 1 and f["connections"] == 2
    limit = math.radians(35.0)
    assert log["rudder_cmd"][-2] == pytest.approx(STEER * limit)        # the newest client steers


def test_lockstep_timeout_never_deadlocks(tmp_path):
    """A client that answers only the first 5 steps: every later wait is bounded by the timeout."""
    def script(port, bridge):
        c = RawClient(port)
        _serve(c, 5)
        # A hang guard, not a timing test: the 45 bounded waits take about 1 s; a bridge still
        # running after 120 s waits forever.
        bridge.join(120)
        assert not bridge.is_alive()
        c.close()

    res, log = _run(tmp_path, script, duration_s=0.2, strict_timeout_s=0.02)
    f = res.metrics["faults"]
    assert res.status == "completed" and log["t"].shape == (51,)
    assert f["lockstep_timeouts"] == 50 - 5 and f["failsafe_entries"] == 1


def test_signing_refuses_unsigned_and_wrong_keys(tmp_path):
    key = os.urandom(32)

    def script(port, bridge):
        unsigned = RawClient(port)
        s = unsigned.next_sensor()
        assert s.get_msgbuf()[2] & 0x01, "the bridge signs what it sends (incompat flag SIGNED)"
        unsigned.answer(s, STEER)
        unsigned.next_sensor()                    # the next step: the bridge has read (and refused) the answer
        wrong = RawClient(port, signing_key=os.urandom(32))       # replaces the unsigned client
        wrong.mav.signing.allow_unsigned_callback = lambda *a: True
        for _ in range(3):
            s = wrong.next_sensor()
            wrong.answer(s, STEER)
        good = RawClient(port, signing_key=key)
        _serve(good, 10_000)
        for c in (unsigned, wrong, good):
            c.close()

    res, log = _run(tmp_path, script, duration_s=0.4, signing_key=key, speed_factor=20.0)
    f = res.metrics["faults"]
    assert f["unsigned_rejected"] >= 1 and f["bad_signature"] >= 3
    assert res.metrics["signing"] is True
    assert log["armed"][-2] == 1                       # the signed client's commands were applied
    early = log["t"] < 0.05
    assert np.all(log["rudder_cmd"][early & (log["armed"] == 0)] == 0.0)


def test_remote_listen_needs_the_flag(capsys):
    from hil.bridge import HilBridge
    from odrc.errors import ConfigError

    with pytest.raises(ConfigError, match="--allow-remote"):
        BridgeConfig(host="0.0.0.0")
    import io

    buf = io.StringIO()
    b = HilBridge(BridgeConfig(host="0.0.0.0", port=0, allow_remote=True), stream=buf)
    b.open()
    b.close()
    assert "WARNING" in buf.getvalue() and "0.0.0.0" in buf.getvalue()
