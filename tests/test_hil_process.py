"""The bridge and our autopilot as separate processes: SIGTERM keeps every log, and the
autopilot's ground-station link (arming, heading change) works over UDP."""

import json
import math
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from odrc.recorder import read_log

ROOT = Path(__file__).resolve().parents[1]


def _env():
    env = dict(os.environ, MPLBACKEND="Agg")
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def _rows(path: Path) -> int:
    try:
        return max(0, len(path.read_text().splitlines()) - 1)
    except OSError:
        return 0


def _wait_rows(path: Path, n: int, proc, timeout=60.0):
    deadline = time.monotonic() + timeout
    while _rows(path) < n:
        assert proc.poll() is None, f"exited early with {proc.returncode}"
        assert time.monotonic() < deadline, "no log rows"
        time.sleep(0.05)


def _listening_port(bridge, timeout=60.0) -> int:
    """The port a bridge started with ``--listen tcp:127.0.0.1:0`` bound (from its stderr)."""
    deadline = time.monotonic() + timeout
    seen = []
    while time.monotonic() < deadline:
        line = bridge.stderr.readline()           # the bridge says where it waits, then waits
        if not line:
            break
        seen.append(line)
        m = re.search(r"waiting for a simulator client on tcp:127\.0\.0\.1:(\d+)", line)
        if m:
            return int(m.group(1))
    raise AssertionError(f"the bridge did not say where it listens: {''.join(seen)!r}")


def _read_tlog(path: Path) -> dict:
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(str(path), dialect="common")
    types = {}
    while (m := conn.recv_msg()) is not None:
        types[m.get_type()] = types.get(m.get_type(), 0) + 1
    return types


def test_sigterm_on_odrc_run_mavlink_keeps_the_logs(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "odrc", "run", "--scenario", "paper", "--controller", "mavlink",
                             "--duration", "1000", "--out", str(out), "--quiet"], env=_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_rows(out / "log.csv", 100, proc)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "interrupted" and "signal" in m["message"]
    rows = read_log(out / "log.csv")
    assert rows["t"].size == m["rows"] >= 100
    np.testing.assert_allclose(np.diff(rows["t"]), 0.04)            # nothing lost, nothing repeated
    assert m["autopilot_exit_code"] == 0                             # the child saw the link close and left
    ap_log = (out / "autopilot.log").read_text()
    assert "sensor messages answered" in ap_log
    assert m["autopilot_cpu"] == "same"                              # the default: one CPU for both
    if hasattr(os, "sched_getaffinity"):
        assert f"running on CPUs [{m['shared_cpu']}]" in ap_log
    types = _read_tlog(out / "link.tlog")
    # a row every 10 physics steps (k = 0, 10, ...) and the stop lands between two steps, so the
    # n rows saw between 10 (n - 1) + 1 and 10 n sensor messages, each answered but maybe the last
    n = m["rows"]
    assert 10 * (n - 1) + 1 <= types["HIL_SENSOR"] <= 10 * n, (types, n)
    assert types["HIL_SENSOR"] - 1 <= types["HIL_ACTUATOR_CONTROLS"] <= types["HIL_SENSOR"], (types, n)
    assert list(out.glob("*.png"))


def test_sigterm_on_odrc_hil_with_a_separate_autopilot(tmp_path):
    out = tmp_path / "hil"
    bridge = subprocess.Popen([sys.executable, "-m", "hil", "hil", "--scenario", "paper", "--listen",
                               "tcp:127.0.0.1:0", "--lockstep", "strict", "--duration", "1000", "--out",
                               str(out), "--quiet", "--no-plots", "--first-actuator-wait", "5"],
                              env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    port = _listening_port(bridge)
    ap = subprocess.Popen([sys.executable, "-m", "hil", "autopilot", "--scenario", "paper", "--connect",
                           f"tcp:127.0.0.1:{port}", "--gcs", "none"], env=_env(), stdout=subprocess.PIPE,
                          stderr=subprocess.PIPE, text=True)
    try:
        _wait_rows(out / "log.csv", 100, bridge)
        bridge.send_signal(signal.SIGTERM)
        _, err = bridge.communicate(timeout=60)
        _, ap_err = ap.communicate(timeout=30)
    finally:
        for p in (bridge, ap):
            if p.poll() is None:
                p.kill()
    assert bridge.returncode == 130, err
    assert ap.returncode == 0, ap_err
    assert "waiting for the simulator" in ap_err or "simulator connected" in ap_err
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "interrupted"
    assert m["faults"]["lockstep_timeouts"] == 0
    assert read_log(out / "log.csv")["t"].size == m["rows"]
    assert _read_tlog(out / "link.tlog")["HIL_SENSOR"] > 0


class Gcs:
    """A minimal ground station: UDP socket, MAVLink 2 parser."""

    def __init__(self):
        from pymavlink.dialects.v20 import common as m2

        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.port = self.sock.getsockname()[1]
        self.mav = m2.MAVLink(None, srcSystem=255, srcComponent=190)
        self.mav.robust_parsing = True
        self.addr = None
        self.seen = []

    def pump(self, seconds, until=None):
        end = time.monotonic() + seconds
        while time.monotonic() < end and not (until and until()):
            try:
                data, self.addr = self.sock.recvfrom(65536)
            except socket.timeout:
                continue
            self.seen.extend(self.mav.parse_buffer(data) or [])

    def command(self, cmd, *params):
        p = list(params) + [0.0] * (7 - len(params))
        self.sock.sendto(self.mav.command_long_encode(1, 1, cmd, 0, *p).pack(self.mav), self.addr)

    def of(self, t):
        return [m for m in self.seen if m.get_type() == t]


def test_gcs_link_arms_and_changes_heading(tmp_path):
    from pymavlink.dialects.v20 import common as m2

    gcs = Gcs()
    out = tmp_path / "gcs"
    bridge = subprocess.Popen([sys.executable, "-m", "hil", "hil", "--scenario", "calm", "--listen",
                               "tcp:127.0.0.1:0", "--lockstep", "off", "--speed", "10", "--duration", "60",
                               "--out", str(out), "--quiet", "--no-plots"], env=_env(),
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    port = _listening_port(bridge)
    ap = subprocess.Popen([sys.executable, "-m", "hil", "autopilot", "--scenario", "calm", "--connect",
                           f"tcp:127.0.0.1:{port}", "--gcs", f"udp:127.0.0.1:{gcs.port}", "--no-arm"], env=_env(),
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        gcs.pump(20.0, until=lambda: gcs.of("HEARTBEAT"))
        hb = gcs.of("HEARTBEAT")
        assert hb and hb[-1].type == m2.MAV_TYPE_SUBMARINE and not hb[-1].base_mode & 128
        # the simulation is running once position telemetry (from its ground truth) arrives;
        # command only then, so that the log starts on the scenario's own reference
        gcs.pump(20.0, until=lambda: any(g.lat != 0 for g in gcs.of("GLOBAL_POSITION_INT")))
        gcs.command(m2.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
        gcs.command(m2.MAV_CMD_CONDITION_YAW, 40.0, 5.0, 1.0, 0.0)        # absolute 40 deg
        gcs.command(m2.MAV_CMD_DO_SET_MODE, 1.0)                            # not supported
        gcs.pump(5.0, until=lambda: len(gcs.of("COMMAND_ACK")) >= 3 and gcs.of("HEARTBEAT")[-1].base_mode & 128)
        acks = {(a.command, a.result) for a in gcs.of("COMMAND_ACK")}
        assert (m2.MAV_CMD_COMPONENT_ARM_DISARM, m2.MAV_RESULT_ACCEPTED) in acks
        assert (m2.MAV_CMD_CONDITION_YAW, m2.MAV_RESULT_ACCEPTED) in acks
        assert (m2.MAV_CMD_DO_SET_MODE, m2.MAV_RESULT_UNSUPPORTED) in acks
        assert gcs.of("HEARTBEAT")[-1].base_mode & 128                     # armed
        for t in ("ATTITUDE", "GLOBAL_POSITION_INT", "VFR_HUD"):
            assert gcs.of(t), t
        gpi = gcs.of("GLOBAL_POSITION_INT")[-1]
        assert abs(gpi.lat / 1e7 - 36.80) < 0.01 and abs(gpi.lon / 1e7 + 121.90) < 0.01
        assert gpi.relative_alt == pytest.approx(-5000, abs=300)            # 5 m deep
        _, err = bridge.communicate(timeout=60)
        ap.communicate(timeout=30)
    finally:
        for p in (bridge, ap):
            if p.poll() is None:
                p.kill()
    assert bridge.returncode == 0, err
    log = read_log(out / "log.csv")
    ref = log["psi_ref"]
    assert ref[0] == 0.0 and ref[-1] == pytest.approx(math.radians(40.0), abs=1e-6)
    assert log["psi"][-1] > math.radians(30.0)                               # it turned to the new heading
    att = gcs.of("ATTITUDE")[-1]
    assert math.isfinite(att.yaw)


def test_port_in_use_is_one_line_exit_2_and_writes_nothing(tmp_path):
    holder = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    holder.bind(("127.0.0.1", 0))
    holder.listen(1)
    port = holder.getsockname()[1]
    try:
        res = subprocess.run([sys.executable, "-m", "odrc", "hil", "--listen", f"tcp:127.0.0.1:{port}",
                              "--duration", "1", "--out", str(tmp_path / "run")],
                             capture_output=True, text=True, timeout=120)
    finally:
        holder.close()
    assert res.returncode == 2, res.stderr
    assert "cannot bind" in res.stderr and res.stderr.strip().count("\n") == 0
    assert not (tmp_path / "run" / "log.csv").exists()


def test_our_autopilot_is_a_source_and_metrics_json_is_written_once(tmp_path, monkeypatch):
    """``odrc run --controller mavlink``: the autopilot's child is part of the rudder source
    (hil.autopilot_source.AutopilotSource), so its exit code and placement are in the metrics
    the loop writes: metrics.json is opened for writing once, and it is what the run returned."""
    import builtins

    from hil import cli
    from hil.autopilot_source import AutopilotSource
    from odrc.scenario import load_scenario

    assert not hasattr(cli, "_append_metrics")
    assert not hasattr(AutopilotSource, "warmup")          # no warm-up: the scenario starts at once
    writes = []
    real_open = builtins.open

    def counting_open(file, mode="r", *a, **kw):
        if str(file).endswith("metrics.json") and any(c in mode for c in "wa+"):
            writes.append(str(file))
        return real_open(file, mode, *a, **kw)

    monkeypatch.setattr(builtins, "open", counting_open)
    out = tmp_path / "run"
    result = cli.run_mavlink(load_scenario("paper"), duration_s=2.0, out_dir=out, seed=1, plots=False,
                             progress=False)
    monkeypatch.setattr(builtins, "open", real_open)
    assert result.status == "completed"
    assert writes == [str(out / "metrics.json")]
    m = json.loads((out / "metrics.json").read_text())
    assert m["autopilot_exit_code"] == 0 and m["autopilot_cpu"] == "same" and "shared_cpu" in m
    assert m == json.loads(json.dumps(result.metrics))
    assert "sensor messages answered" in (out / "autopilot.log").read_text()
