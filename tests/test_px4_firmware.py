"""PX4 SITL as a controller (``odrc run --controller px4``) and the bridge fixes real PX4 asked for.

The firmware tests run the real PX4 SITL build named by ``ODRC_PX4_DIR`` (a folder with
``bin/px4`` and ``etc/``) against the real plant through the one run loop, on 127.0.0.1, with
PX4's ULog off; without the variable they are skipped with a reason naming it.  The bridge's
bookkeeping tests (armed after a disarm, answer gaps, stream intervals) need no firmware.
"""

import os
import signal
import threading
import time
from types import SimpleNamespace

import numpy as np
import pytest

from firmware_builds import px4_dir_or_skip
from hil import protocol as P
from hil.bridge import BridgeConfig, HilBridge
from hil.px4_firmware import AIRFRAME, AIRFRAME_NAME, ENV_VAR, Px4Sitl, find_px4
from hil.px4_source import run_px4
from odrc.errors import ConfigError
from odrc.recorder import read_log
from odrc.scenario import load_scenario


# -- input checks, no firmware needed ------------------------------------------------------------
def test_no_build_is_a_one_line_config_error_naming_the_variable(monkeypatch, tmp_path):
    monkeypatch.delenv(ENV_VAR, raising=False)
    with pytest.raises(ConfigError, match=ENV_VAR) as e:
        find_px4(None)
    assert "\n" not in str(e.value)
    with pytest.raises(ConfigError, match="--firmware.*no such folder"):
        find_px4(tmp_path / "missing")
    (tmp_path / "bin").mkdir()
    with pytest.raises(ConfigError, match="no bin/px4"):
        find_px4(tmp_path)
    monkeypatch.setenv(ENV_VAR, str(tmp_path))
    with pytest.raises(ConfigError, match=ENV_VAR):
        find_px4(None)


def test_odrc_run_px4_without_a_build_writes_nothing(monkeypatch, tmp_path):
    from odrc.cli import main

    monkeypatch.delenv(ENV_VAR, raising=False)
    out = tmp_path / "run"
    code = main(["run", "--scenario", "calm", "--controller", "px4", "--out", str(out), "--quiet"])
    assert code != 0 and not out.exists()


def test_airframe_is_shipped_and_sets_what_the_run_needs():
    text = AIRFRAME.read_text()
    assert "rc.rover_ackermann_defaults" in text
    for line in ("SIM_GZ_EN 0", "PWM_MAIN_FUNC1 201", "PWM_MAIN_FUNC2 101", "EKF2_GPS_CHECK 543"):
        assert f"param set-default {line}" in text


# -- the bridge's bookkeeping of a PX4 that answers at 100 Hz and only while armed ----------------
def _bridge(lockstep="bounded"):
    b = HilBridge(BridgeConfig(port=0, lockstep=lockstep, failsafe_timeout_s=0.2))
    b._reference = lambda t: 0.0
    b._t_usec = P.TIME_OFFSET_US
    b._dt_us = 4000
    return b


def test_armed_column_drops_when_px4_stops_sending_after_a_disarm():
    b = _bridge()
    b.cmd, b._cmd_t = P.ActuatorCommand(1_000_000, 0.5, 0.3, True, True), 1.0
    assert b.row(SimpleNamespace(t=1.1))[1]["armed"] == 1.0
    assert not b._peer_silent(1.1)
    # PX4 disarmed: no more HIL_ACTUATOR_CONTROLS; the last one said armed
    assert b.row(SimpleNamespace(t=1.5))[1]["armed"] == 0.0
    assert b._peer_silent(1.5)          # and it is not waited for (no bounded wait per step)
    assert not _bridge("strict")._peer_silent(1.5)


def test_answer_period_from_px4s_alternating_intervals():
    b = _bridge()
    t = 1_000_000
    for i in range(40):
        b._note_interval(8000 if i % 2 else 12000)
        if i == 20:
            b._note_interval(4000)          # a rare double answer does not set the period
    assert b._period_us == 8000
    b._last_answer_us = t
    assert not b._answer_due(t + 4000)      # between two 100 Hz answers: no wait
    assert b._answer_due(t + 8000) and b._answer_due(t + 12000)


def test_next_answer_from_px4s_10_ms_timer_on_4_ms_steps():
    """PX4's controller ticks every 10 ms and answers the first 4 ms sensor step at or after each
    tick (12, 20, 32, 40, ... ms): the bridge waits only on the step the next tick lands on."""
    b = _bridge()
    ticks = [10_000 * n for n in range(1, 13)]
    steps = [-(-tk // 4000) * 4000 for tk in ticks]                 # 12, 20, 32, 40, ..., 112, 120 ms
    b.cmd = None
    for a in steps:
        b._handle(SimpleNamespace(get_msgId=lambda: P.MSG_HIL_ACTUATOR_CONTROLS, time_usec=a,
                                  controls=[0.1, 0.5] + [0.0] * 14, mode=128, flags=1), 0.0, a)
    assert b._timer_us == 10_000 and b._period_us == 8000 and b._last_answer_us == 120_000
    due = [t for t in range(124_000, 140_001, 4000) if b._answer_due(t)]
    assert due[0] == 132_000                                          # the 130 ms tick's step, not 124 or 128
    b._answers.append(124_000)                                        # irregular answers: the plain rule
    assert b._answer_due(124_000 + 8000 - 2000)


def test_state_quaternion_interval_is_honoured():
    b = _bridge()
    b.link = SimpleNamespace(send=lambda msgs: None, mav=None)
    msg = SimpleNamespace(command=P.mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, param1=P.MSG_HIL_STATE_QUATERNION,
                          param2=5000.0)
    b.link.mav = SimpleNamespace(command_ack_encode=lambda c, r: None)
    b._command(msg)
    due = [P.MSG_HIL_STATE_QUATERNION in b.due_streams(k, P.TIME_OFFSET_US + 4000 * k) for k in range(1000)]
    assert sum(due) == 800                  # 200 Hz from 250 Hz steps
    msg.param2 = 0.0
    b._command(msg)
    assert all(P.MSG_HIL_STATE_QUATERNION in b.due_streams(k, P.TIME_OFFSET_US + 4000 * k) for k in range(10))


# -- the real PX4 ------------------------------------------------------------------------------
def _build():
    return find_px4(px4_dir_or_skip())


def test_run_folder_is_a_writable_copy_with_the_airframe_and_module_links(tmp_path):
    build = _build()
    lock = Px4Sitl.claim_instance()
    try:
        fw = Px4Sitl(build, tmp_path / "px4", lock, ulog=False, extra_params={"RO_YAW_P": 2.5})
        fw.prepare_folder()
        frame = tmp_path / "px4" / "etc" / "init.d-posix" / "airframes" / AIRFRAME_NAME
        text = frame.read_text()
        assert text.startswith(AIRFRAME.read_text())
        assert "param set-default SDLOG_MODE -1" in text and "param set-default RO_YAW_P 2.5" in text
        assert os.access(tmp_path / "px4" / "etc" / "init.d-posix" / "rcS", os.W_OK)
        links = list((tmp_path / "px4" / "bin").glob("px4-*"))
        assert len(links) > 50 and all(p.is_symlink() and p.resolve() == (build / "bin" / "px4").resolve()
                                       for p in links if p.name != "px4-alias.sh")
        with pytest.raises(ConfigError, match="RO_yaw"):
            Px4Sitl(build, tmp_path / "x", lock, extra_params={"RO_yaw": 1})
    finally:
        lock.release()


HOLD_S, STEP_S, STEP_DEG = 3.0, 22.0, 30.0


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    """``odrc run --controller px4`` (run_px4, the one run loop) on calm with 0 -> +30 deg at t = 3 s."""
    build = _build()
    sc = load_scenario("calm").with_overrides({
        "reference": {"heading_deg": 0.0, "steps": [[HOLD_S, STEP_DEG]]},
        "run": {"duration_s": HOLD_S + STEP_S}})
    out = tmp_path_factory.mktemp("px4-run")
    result = run_px4(sc, firmware=build, out_dir=out, plots=False, ulog=False)
    m = result.metrics
    print(f"\npx4 through the run loop: {m['sim_s']:.1f} s simulated in {m['wall_s']:.2f} s wall "
          f"({m['rtf']:.1f}x real time), start-up {m['startup_s']:.2f} s simulated in {m['startup_wall_s']:.2f} s; "
          f"cpu {m['px4']['cpu_s']}")
    return read_log(result.log_path), result


def test_px4_starts_up_in_lockstep_arms_in_offboard_before_the_scenario(flight):
    log, result = flight
    m = result.metrics
    assert result.status == "completed", result.message
    assert 0.5 < m["startup_s"] < 60.0 and m["startup_wall_s"] > 0
    ob = m["px4"]["offboard"]
    assert ob["armed"] and ob["main_mode"] == 6 and ob["disarms"] == 0
    assert ob["milestones"]["armed_s"] <= m["startup_s"] + 1e-9
    assert log["t"][0] == 0.0 and np.all(log["px4_armed"] == 1.0) and np.all(log["px4_offboard"] == 1.0)
    assert np.all(log["armed"] == 1.0)
    assert ob["max_setpoint_gap_s"] < 0.2                       # well inside COM_OF_LOSS_T = 1 s
    # PX4's clock continues across the plant's reset: it is the scenario's t plus the start-up
    assert np.allclose(log["px4_time_s"] - log["t"], m["startup_s"], atol=0.15)
    out = result.out_dir
    for name in ("log.csv", "metrics.json", "link.tlog", "px4/px4.out", "px4/px4.cmd"):
        assert (out / name).stat().st_size > 0
    fw = m["px4"]["firmware"]
    assert fw["ulog"].startswith("off") and fw["ulogs"] == []
    assert fw["exit"] is not None                               # stopped at the end of the run


def test_px4_turns_the_hull_the_right_way_on_a_step(flight):
    log, _ = flight
    t, psi = log["t"], np.degrees(log["psi"])
    before = psi[t < HOLD_S]
    assert np.all(np.abs(before) < 10.0)
    after = psi[(t > HOLD_S + 8.0)]
    assert after.mean() > 0.5 * STEP_DEG and psi.max() > 0.8 * STEP_DEG, (after.mean(), psi.max())
    # PX4's steering was to starboard (positive) right after the step, and its yaw is the hull's
    step = (t > HOLD_S) & (t < HOLD_S + 2.0)
    assert log["steering"][step].max() > 0.5
    err = np.degrees(np.abs(np.angle(np.exp(1j * (log["px4_yaw"] - log["psi"])))))
    assert np.median(err) < 2.0


def test_bridge_counts_no_faults_for_px4s_normal_answers(flight):
    log, result = flight
    b = result.metrics["bridge"]
    f = b["faults"]
    assert f["disconnects"] == f["lockstep_timeouts"] == f["answer_gaps"] == f["failsafe_entries"] == 0
    assert f["nonfinite_actuator"] == f["out_of_range_actuator"] == 0
    assert b["answer_period_us"] == 8000 and b["steps_not_waited"] > 0 and b["peer_lockstep_flag"] is True
    assert b["stream_intervals_us"][str(P.MSG_HIL_STATE_QUATERNION)] == 5000     # PX4's request, honoured
    assert np.nanmax(np.abs(log["throttle"])) > 0.1                  # PX4's speed loop drives the throttle


def test_px4_killed_mid_run_ends_it_with_a_reason_and_keeps_every_row(tmp_path):
    """SIGKILL to PX4 during the scenario: status error naming the signal, every logged row
    kept in log.csv and counted in metrics.json."""
    build = _build()
    sc = load_scenario("calm").with_overrides({"run": {"duration_s": 200.0}})
    out = tmp_path / "run"
    started = threading.Event()

    def kill_when_flying():
        deadline = time.monotonic() + 600.0          # hang guard only
        while time.monotonic() < deadline:
            log = out / "log.csv"
            if log.exists() and log.read_text().count("\n") > 50:
                started.set()
                os.killpg(int((out / "px4" / "px4.pid").read_text()), signal.SIGKILL)
                return
            time.sleep(0.01)

    killer = threading.Thread(target=kill_when_flying, daemon=True)
    killer.start()
    result = run_px4(sc, firmware=build, out_dir=out, plots=False, ulog=False)
    killer.join(60)
    assert started.is_set()
    assert result.status == "error" and "signal 9" in result.message, result.message
    rows = read_log(result.log_path)
    assert result.metrics["rows"] == rows["t"].size >= 50
    assert 0.0 < result.metrics["sim_s"] < 200.0
    assert "signal 9" in result.metrics["px4"]["firmware"]["exit"]


def test_odrc_compare_runs_px4_beside_an_in_process_controller(tmp_path, capsys):
    """px4 in ``odrc compare`` (the CLI's peer runner): a px4 row beside pid on the same sea."""
    build = _build()
    from odrc.cli import main

    assert main(["compare", "--scenarios", "calm", "--controllers", "pid,px4", "--duration", "10",
                 "--out", str(tmp_path)]) == 0
    table = [line for line in capsys.readouterr().out.splitlines() if line.startswith("calm")]
    assert [row.split()[1] for row in table] == ["pid", "px4"]
    import json

    m = json.loads((tmp_path / "calm-px4" / "metrics.json").read_text())
    assert m["status"] == "completed" and m["sim_s"] == pytest.approx(10.0) and m["startup_s"] > 1.0
    fw = m["px4"]["firmware"]
    assert fw["ulogs"] == [] and fw["ulog"].startswith("off")          # compare runs PX4 without its ULog
    assert m["px4"]["offboard"]["armed"] and str(build) in str(fw["build"])


# -- the shipped tuning, regression baselines (real PX4) -----------------------------------------
TUNED = ("RA_MAX_STR_ANG", "RA_WHEEL_BASE", "RA_STR_RATE_LIM", "RO_YAW_RATE_TH", "RO_YAW_RATE_LIM",
         "RO_YAW_ACCEL_LIM", "RO_YAW_RATE_P", "RO_YAW_RATE_I", "RO_YAW_P", "EKF2_GPS_DELAY")


def test_every_airframe_parameter_is_one_the_px4_binary_knows():
    """A misspelt or retired name in ``param set-default`` is silently ignored by PX4: every
    name the airframe sets must be in the binary's parameter table, and the tuned section
    (after the marker) sets the heading gains."""
    import re

    build = _build()
    text = AIRFRAME.read_text()
    names = re.findall(r"^param set-default ([A-Z0-9_]+) ", text, flags=re.M)
    assert len(names) > 30
    binary = (build / "bin" / "px4").read_bytes()
    missing = [n for n in names if b"\0" + n.encode() + b"\0" not in binary and n != "SIM_GZ_EN"]
    assert missing == [], missing                      # SIM_GZ_EN: only in builds with the gz bridge
    tuned = text.split("# --- Heading control tuned")[1]
    assert all(f"param set-default {n} " in tuned or f"param set-default {n} " in text for n in TUNED)
    assert "param set-default RO_YAW_P " in tuned and "param set-default RA_WHEEL_BASE " in tuned


def _heading_errors_deg(log):
    return np.degrees(np.angle(np.exp(1j * (log["psi"] - log["psi_ref"]))))


@pytest.mark.slow
def test_tuned_px4_holds_each_heading_step_within_3_deg(tmp_path):
    """``odrc run --scenario heading-steps --controller px4`` with the shipped airframe:
    completed, no lockstep fault, and each step's heading held before the next step (the
    issue's criterion): over the last 3 s of the +30 deg step (t = 47-50 s) and of the -45 deg
    step (97-100 s) the true heading within 3 deg of the reference; the +30 deg step
    overshoots less than 3 deg.  The initial hold (t < 10 s) is not a step (PX4 settles there
    after the plant's reset).  Measured on the 6-DOF plant: 0.72-0.85 and 2.0-2.4 deg, PX4's yaw
    estimate sitting about 1 deg off the true heading (docs/px4.md)."""
    _build()
    from odrc.cli import main

    out = tmp_path / "run"
    assert main(["run", "--scenario", "heading-steps", "--controller", "px4", "--px4-ulog", "off", "--out", str(out),
                 "--no-plots", "--quiet"]) == 0
    import json

    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "completed" and m["lockstep_faults"] == 0 and m["sim_s"] == pytest.approx(100.0)
    log = read_log(out / "log.csv")
    t, e = log["t"], _heading_errors_deg(log)
    worst = {}
    for t_next in (50.0, 100.0 + 1e-6):
        window = (t >= t_next - 3.0) & (t < t_next - 1e-6)     # the step's own row holds the next reference
        assert window.sum() > 50
        worst[t_next] = float(np.abs(e[window]).max())
    print(f"\nmax |heading error| over the 3 s before each next step (deg): {worst}")
    assert all(w < 3.0 for w in worst.values()), worst
    assert e[(t > 10) & (t < 50 - 1e-6)].max() < 3.0            # the +30 deg step overshoots < 3 deg


def test_committed_px4_baselines_pass(tmp_path, capsys):
    """``odrc regress --controllers px4 --scenarios heading-steps,moderate`` passes against the
    committed baselines, two PX4 instances at once.  PX4's runs repeat to the bit, so the
    heading, the rudder and the start-up are judged with the in-process tolerances (0.1 %:
    machine differences only), which the run passes (exit 0)."""
    _build()
    import json
    from pathlib import Path

    from odrc.cli import main

    baselines = Path(__file__).resolve().parent / "baselines"
    for key in ("heading-steps__px4", "moderate__px4"):
        assert (baselines / f"{key}.json").exists(), key
    rc = main(["regress", "--controllers", "px4", "--scenarios", "heading-steps,moderate", "--baselines",
               str(baselines), "--workers", "2", "--keep", str(tmp_path)])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "2 cases" in out and "2 pass" in out
    for key in ("heading-steps__px4", "moderate__px4"):
        m = json.loads((tmp_path / key / "metrics.json").read_text())
        b = json.loads((baselines / f"{key}.json").read_text())["metrics"]
        assert m["status"] == "completed" and m["lockstep_faults"] == 0 and 1.0 < m["startup_s"] < 30.0
        for name in ("steps", "rows"):
            assert m[name] == b[name]["value"], name
        for name in ("J", "rms_psi_e", "max_abs_psi_e", "rms_rudder", "rms_rudder_rate", "startup_s"):
            assert b[name]["direction"] in ("lower", "equal") and b[name]["rel_tol"] <= 1e-3, name
