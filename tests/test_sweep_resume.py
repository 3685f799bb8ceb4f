"""A 200-run sweep stopped by SIGINT and by SIGTERM in a real ``odrc sweep`` subprocess, and
resumed: the CSV ends with every run of the grid exactly once."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

from odrc.scenario import load_scenario
from odrc.sweep.grid import grid_from_options
from odrc.sweep.results import read_rows

# 5 H1/3 x 4 directions x 5 seeds x 2 controllers = 200 runs of 10 s.
GRID = ["--hs", "0:4:1", "--wave-dir", "0:270:90", "--seeds", "5", "--controllers", "odrc,lqr",
        "--duration", "10", "--workers", "2"]


def _data_lines(path: Path) -> int:
    if not path.exists():
        return 0
    return max(0, path.read_bytes().count(b"\n") - 1)


def _stop_after(argv, path: Path, rows: int, sig: int, timeout_s: float = 120.0) -> tuple[int, str]:
    proc = subprocess.Popen([sys.executable, "-m", "odrc", *argv], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, cwd=path.parent)
    t0 = time.monotonic()
    while _data_lines(path) < rows and proc.poll() is None and time.monotonic() - t0 < timeout_s:
        time.sleep(0.05)
    assert proc.poll() is None, f"the sweep ended before {rows} rows: {proc.communicate()}"
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=60)
    return proc.returncode, err


def _finish(argv, path: Path) -> tuple[int, str]:
    proc = subprocess.run([sys.executable, "-m", "odrc", *argv], capture_output=True, text=True, cwd=path.parent,
                          timeout=300)
    return proc.returncode, proc.stderr


def test_200_run_sweep_interrupted_and_resumed(tmp_path):
    csv_path = tmp_path / "sweep.csv"
    argv = ["sweep", *GRID, "--out", csv_path.name, "--no-plots"]
    t0 = time.monotonic()

    rc, err = _stop_after(argv, csv_path, 40, signal.SIGINT)
    assert rc == 130, err
    assert "interrupted" in err and "--resume" in err
    first = read_rows(csv_path)
    assert 40 <= len(first) < 200

    rc, err = _stop_after(argv + ["--resume"], csv_path, len(first) + 40, signal.SIGTERM)
    assert rc == 130, err
    assert f"{len(first)} kept from before" in err
    second = read_rows(csv_path)
    assert len(second) >= len(first) + 40
    assert [r["run_id"] for r in second[:len(first)]] == [r["run_id"] for r in first]  # kept as they were

    rc, err = _finish(argv + ["--resume"], csv_path)
    assert rc == 0, err
    wall = time.monotonic() - t0
    rows = read_rows(csv_path)
    ids = [r["run_id"] for r in rows]
    expected = {s.run_id for s in grid_from_options(
        load_scenario("moderate"), controllers=["odrc", "lqr"], duration_s=10.0, hs="0:4:1",
        wave_dir="0:270:90", seeds=5).specs()}
    assert len(ids) == len(set(ids)) == 200, "duplicated rows"
    assert set(ids) == expected, "missing or foreign rows"
    assert _data_lines(csv_path) == 200  # no stray partial line either
    assert all(r["status"] == "completed" for r in rows)
    print(f"\n200-run sweep with two interruptions: {wall:.1f} s")
