"""PX4 faults (issue 17, part 5), with the real PX4 SITL build named by ``ODRC_PX4_DIR``.

* PX4 killed mid-run: SIGKILL to the px4 process once the scenario runs (PX4 armed in
  Offboard); ``odrc run`` exits with 1, status ``error`` naming the signal, ``log.csv`` and
  ``metrics.json`` kept with every row up to the kill, and no process of that PX4 left.
* PX4 that never arms: ``SYS_HAS_NUM_DIST 1`` (PX4's ``distanceSensorChecks.cpp``: a distance
  sensor is required, and the plant has none, so "Preflight Fail: Distance Sensor 0 missing"
  and every arm command is refused); the warm-up's bound (``startup_max_s``) ends the run with
  the stage reached and PX4's last status texts.
* PX4 that never enters Offboard: PX4 itself never refuses a mode change while disarmed
  (``UserModeIntention::change``: "Always allow mode change while disarmed"), so the mode
  commands are lost on the way (our client's datagrams dropped); PX4 is real and the error names
  the stage it reached.

Each test starts one PX4 (about 5 s of wall time to boot, 1 s for 8 s of simulated start-up).
Without the variable they are skipped with a reason naming it.
"""

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from hil.px4_firmware import ENV_VAR, find_px4
from hil.px4_source import Px4Offboard, run_px4
from odrc.recorder import read_log
from odrc.scenario import load_scenario
from pymavlink.dialects.v20 import common as mavlink2

STARTUP_MAX_S = 8.0        # PX4 is in Offboard ~3 s and armed ~4-6 s into a normal start-up


def _build():
    if not os.environ.get(ENV_VAR):
        pytest.skip(f"set {ENV_VAR} to PX4's SITL build folder (bin/px4, etc/) to run the PX4 fault tests")
    return find_px4()


def _processes_of(folder) -> list[str]:
    """Processes whose command line or working directory is inside ``folder`` (from /proc)."""
    want = str(folder.resolve())
    found = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit() or int(entry) == os.getpid():
            continue
        try:
            cmd = open(f"/proc/{entry}/cmdline", "rb").read().replace(b"\0", b" ").decode(errors="replace")
            cwd = os.readlink(f"/proc/{entry}/cwd")
        except OSError:
            continue
        if want in cwd or (want + "/px4/") in cmd:
            found.append(f"{entry}: {cmd.strip()} (cwd {cwd})")
    return found


def _group_gone(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return True
    except PermissionError:
        return False
    return False


def _assert_no_px4_left(out):
    pid = int((out / "px4" / "px4.pid").read_text())
    assert _group_gone(pid), f"PX4's process group {pid} still has members"
    assert _processes_of(out) == []


def test_px4_killed_mid_run_odrc_run_exits_1_with_the_signal_and_keeps_the_rows(tmp_path):
    """``odrc run --controller px4``, SIGKILL to the px4 process 2 s into the scenario (PX4 armed in
    Offboard since the warm-up): exit code 1, status error naming signal 9, the rows kept."""
    _build()
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "odrc", "run", "--scenario", "calm", "--controller", "px4", "--duration", "200",
           "--out", str(out), "--no-plots", "--quiet", "--px4-ulog", "off"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    killed_at_rows = None
    try:
        deadline = time.monotonic() + 120.0             # hang guard only: PX4 boots in ~5 s
        log = out / "log.csv"
        while time.monotonic() < deadline and proc.poll() is None:
            if log.exists() and log.read_text().count("\n") > 51:   # header + 50 rows: t = 2 s of the scenario
                killed_at_rows = log.read_text().count("\n") - 1
                os.kill(int((out / "px4" / "px4.pid").read_text()), signal.SIGKILL)
                break
            time.sleep(0.01)
        rc = proc.wait(60)
        stderr = proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()
        proc.stderr.close()
    assert killed_at_rows is not None, stderr
    assert rc == 1, stderr
    assert "odrc hil: error: PX4 stopped: px4 killed by signal 9" in stderr, stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "error"
    assert m["message"].startswith("PX4 stopped: px4 killed by signal 9"), m["message"]
    assert "signal 9" in m["px4"]["firmware"]["exit"]
    rows = read_log(out / "log.csv")
    assert m["rows"] == rows["t"].size >= killed_at_rows >= 50       # every row up to the kill kept
    assert 2.0 <= m["sim_s"] < 200.0 and rows["px4_armed"][0] == 1.0 and rows["px4_offboard"][0] == 1.0
    _assert_no_px4_left(out)


def test_px4_that_never_arms_ends_the_run_naming_the_stage_and_its_status_text(tmp_path):
    """SYS_HAS_NUM_DIST 1: PX4 goes to Offboard but refuses every arm command."""
    build = _build()
    sc = load_scenario("calm").with_overrides({"run": {"duration_s": 10.0}})
    out = tmp_path / "run"
    result = run_px4(sc, firmware=build, out_dir=out, plots=False, ulog=False, extra_params={"SYS_HAS_NUM_DIST": 1},
                     startup_max_s=STARTUP_MAX_S)
    assert result.status == "error"
    msg = result.message
    assert "\n" not in msg
    assert msg.startswith("PX4 connected, GCS link up, EKF aligned, home position set, pre-arm checks failing, "
                          "in Offboard, not armed after 8 s of simulated time (startup_max_s; "), msg
    assert "arm commands, last answer TEMPORARILY_REJECTED); PX4's last status texts: " in msg, msg
    assert '"Preflight Fail: Distance Sensor 0 missing"' in msg, msg
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "error" and m["message"] == msg and m["rows"] == 0
    assert (out / "log.csv").exists() and m["px4"]["offboard"]["prearm_ok"] is False
    assert m["px4"]["firmware"]["exit"] is not None
    _assert_no_px4_left(out)


def test_px4_not_in_offboard_ends_the_run_naming_the_stage(tmp_path, monkeypatch):
    """The Offboard commands never reach PX4 (dropped on the way): PX4 stays in its boot mode."""
    build = _build()
    send = Px4Offboard._send

    def lossy(self, msg):
        if msg.get_type() == "COMMAND_LONG" and msg.command == mavlink2.MAV_CMD_DO_SET_MODE:
            return
        send(self, msg)

    monkeypatch.setattr(Px4Offboard, "_send", lossy)
    sc = load_scenario("calm").with_overrides({"run": {"duration_s": 10.0}})
    out = tmp_path / "run"
    result = run_px4(sc, firmware=build, out_dir=out, plots=False, ulog=False, startup_max_s=STARTUP_MAX_S)
    assert result.status == "error"
    msg = result.message
    assert msg.startswith("PX4 connected, GCS link up, EKF aligned, home position set, pre-arm checks passed, "
                          "not in Offboard after 8 s of simulated time (startup_max_s; "), msg
    assert "Offboard commands, none answered); PX4's last status texts: " in msg, msg
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "error" and m["message"] == msg and m["rows"] == 0
    assert m["px4"]["offboard"]["commands_sent"]["arm"] == 0
    _assert_no_px4_left(out)


def test_statustext_pieces_are_joined_and_the_stage_read_without_firmware():
    """PX4 sends a long status text in 50-character pieces with one id; the client joins them,
    drops PX4's trailing tab, and the stage reads from what arrived (no firmware needed)."""
    from hil.link import new_mavlink

    ob = Px4Offboard(0, 2.0)
    px4 = new_mavlink(1, 1)
    text = "Arming denied: Resolve system health failures first\t"
    msgs = [px4.heartbeat_encode(mavlink2.MAV_TYPE_GROUND_ROVER, mavlink2.MAV_AUTOPILOT_PX4, 1, 6 << 16, 3),
            px4.statustext_encode(2, b"Preflight Fail: Distance Sensor 0 missing", 0, 0),
            px4.statustext_encode(3, text[:50].encode(), 7, 0), px4.statustext_encode(3, text[50:].encode(), 7, 1),
            px4.command_ack_encode(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1, 0, 0, 0, 0)]
    for msg in msgs:
        for m in ob.parser.feed(msg.pack(px4)):
            ob._handle(m, 3.0)
    ob.commands_sent["arm"] = 2
    assert ob.last_texts() == ["Preflight Fail: Distance Sensor 0 missing",
                               "Arming denied: Resolve system health failures first"]
    assert ob.stage() == (["connected", "GCS link up", "in Offboard"], "not armed",
                          "2 arm commands, last answer TEMPORARILY_REJECTED")
