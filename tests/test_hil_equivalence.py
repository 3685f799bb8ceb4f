"""Across the process boundary: ``odrc run --controller mavlink`` against the in-process run.

Our autopilot runs as a second process (``python -m hil autopilot``) in strict lockstep with
the bridge; with ``--state truth`` the only difference from the in-process loop is that the
controller's inputs travel as float32, so the heading traces must agree to far better than
1e-3 rad over the paper's 100 s.
"""

import os

os.environ.setdefault("MAVLINK20", "1")

import numpy as np
import pytest

from hil.cli import run_mavlink
from hil.protocol import TIME_OFFSET_US
from odrc.recorder import read_log
from odrc.runner import run_scenario
from odrc.scenario import load_scenario

DURATION_S = 100.0


@pytest.fixture(scope="module")
def paper_runs(tmp_path_factory):
    sc = load_scenario("paper")
    base = tmp_path_factory.mktemp("equiv")
    inproc = run_scenario(sc, controller="odrc", duration_s=DURATION_S, out_dir=base / "inproc", plots=False,
                          progress=False)
    truth = run_mavlink(sc, state="truth", controller="odrc", duration_s=DURATION_S, out_dir=base / "truth",
                        plots=False, progress=False)
    return inproc, truth


def test_truth_mode_reproduces_the_in_process_run(paper_runs):
    inproc, truth = paper_runs
    assert inproc.status == truth.status == "completed"
    a, b = read_log(inproc.log_path), read_log(truth.log_path)
    assert a["t"].shape == b["t"].shape == (int(DURATION_S / 0.04) + 1,)
    np.testing.assert_array_equal(a["t"], b["t"])
    err = np.max(np.abs(np.unwrap(a["psi"]) - np.unwrap(b["psi"])))
    assert err < 1e-3, err
    assert err < 1e-6, f"float32 rounding alone gives ~1e-8 rad here; got {err}"
    assert np.max(np.abs(a["rudder_cmd"] - b["rudder_cmd"])) < 1e-5
    assert np.max(np.abs(a["psi_i"] - b["psi_i"])) < 1e-5                # the autopilot's own psi_I, via NAMED_VALUE_FLOAT
    assert abs(inproc.metrics["J"] - truth.metrics["J"]) < 1e-6 * inproc.metrics["J"]
    assert truth.metrics["autopilot_exit_code"] == 0
    f = truth.metrics["faults"]
    assert f["lockstep_timeouts"] == f["stale_actuators"] == f["failsafe_entries"] == f["bad_crc"] == 0


def test_every_time_usec_step_is_the_physics_step(paper_runs):
    from pymavlink import mavutil

    _, truth = paper_runs
    conn = mavutil.mavlink_connection(str(truth.out_dir / "link.tlog"), dialect="common")
    sensor, answers, pairs_ok = [], 0, True
    last_sensor = None
    while True:
        m = conn.recv_match(type=["HIL_SENSOR", "HIL_ACTUATOR_CONTROLS"])
        if m is None:
            break
        if m.get_type() == "HIL_SENSOR":
            sensor.append(m.time_usec)
            last_sensor = m.time_usec
        else:
            answers += 1
            pairs_ok &= m.time_usec == last_sensor and m.flags & 1 == 1 and m.mode == 129
    t = np.array(sensor)
    n = int(DURATION_S / 0.004) + 1
    assert t.shape == (n,) and t[0] == TIME_OFFSET_US
    assert np.all(np.diff(t) == 4000)                   # every step exactly the physics dt (4000 us)
    assert answers == n - 1 and pairs_ok                # one answer per step, stamped with that step's time


def test_estimated_mode_still_tracks(tmp_path):
    """Sensors only (mag + gyro heading filter, GPS + accel sway): the paper case over 60 s."""
    sc = load_scenario("paper")
    est = run_mavlink(sc, state="estimated", duration_s=60.0, out_dir=tmp_path / "est", plots=False, progress=False)
    ref = run_scenario(sc, controller="odrc", duration_s=60.0, out_dir=tmp_path / "in", plots=False, progress=False)
    assert est.status == "completed"
    m, r = est.metrics, ref.metrics
    assert m["rms_psi_e"] < 1.2 * r["rms_psi_e"], (m["rms_psi_e"], r["rms_psi_e"])
    assert m["max_abs_psi_e"] < 1.2 * r["max_abs_psi_e"]
    assert m["J"] < 1.3 * r["J"]
    a, b = read_log(ref.log_path), read_log(est.log_path)
    # same trajectory to within the estimation error, not a different behaviour
    assert np.max(np.abs(np.unwrap(a["psi"]) - np.unwrap(b["psi"]))) < np.radians(5)
    # and no ground truth went over the link: the autopilot switched HIL_STATE_QUATERNION off
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(str(est.out_dir / "link.tlog"), dialect="common")
    types = {}
    while (msg := conn.recv_msg()) is not None:
        types[msg.get_type()] = types.get(msg.get_type(), 0) + 1
    assert "HIL_STATE_QUATERNION" not in types and "DEBUG_FLOAT_ARRAY" not in types, types
    assert types["HIL_SENSOR"] == 15001 and types["HIL_GPS"] == 301
