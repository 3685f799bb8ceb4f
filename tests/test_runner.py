"""The headless runner end to end: real MuJoCo, real files, real processes and signals."""

import json
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from odrc.metrics import settling_time, tracking_metrics
from odrc.recorder import LOG_COLUMNS, read_log
from odrc.runner import run_scenario
from odrc.scenario import load_scenario

REQUIRED_COLUMNS = ("t, x, y, z, roll, pitch, psi, psi_ref, psi_e, psi_i, u, v, r, rudder_cmd, rudder, wave_d, "
                    "current_u, current_v").split(", ")
REQUIRED_METRICS = ("J", "rms_psi_e", "max_abs_psi_e", "iae_psi_e", "rms_rudder", "rms_rudder_rate",
                    "saturated_fraction", "settling_time_s", "sim_s", "wall_s", "steps", "physics_dt_s", "rtf")


def odrc(*args, **kw):
    return subprocess.run([sys.executable, "-m", "odrc", *args], capture_output=True, text=True, timeout=300, **kw)


def test_run_writes_log_metrics_and_figures(tmp_path):
    out = tmp_path / "run"
    res = odrc("run", "--scenario", "waves", "--controller", "lqr", "--duration", "12", "--seed", "3",
               "--out", str(out))
    assert res.returncode == 0, res.stderr
    assert "rms heading error" in res.stdout
    log = read_log(out / "log.csv")
    assert all(c in log for c in REQUIRED_COLUMNS)
    assert log["t"][0] == 0.0 and log["t"][-1] == pytest.approx(12.0)
    np.testing.assert_allclose(np.diff(log["t"]), 0.04, atol=1e-9)           # one row per control period
    np.testing.assert_allclose(log["psi_e"], np.remainder(log["psi_ref"] - log["psi"] + np.pi, 2 * np.pi) - np.pi,
                               atol=1e-12)
    assert np.any(log["wave_d"] != 0) and np.any(log["current_u"] != 0)
    metrics = json.loads((out / "metrics.json").read_text())
    assert all(k in metrics for k in REQUIRED_METRICS)
    assert metrics["status"] == "completed" and metrics["steps"] == 3000 and metrics["physics_dt_s"] == 0.004
    assert metrics["rms_psi_e"] == pytest.approx(np.sqrt(np.mean(log["psi_e"] ** 2)))
    for name in ("heading.png", "states.png", "rudder.png", "wave.png", "track.png"):
        assert (out / name).stat().st_size > 10_000


def test_same_seed_same_log_other_seed_other_log(tmp_path):
    sc = load_scenario("waves")
    a = run_scenario(sc, controller="pid", duration_s=8, seed=5, out_dir=tmp_path / "a", plots=False, progress=False)
    b = run_scenario(sc, controller="pid", duration_s=8, seed=5, out_dir=tmp_path / "b", plots=False, progress=False)
    c = run_scenario(sc, controller="pid", duration_s=8, seed=6, out_dir=tmp_path / "c", plots=False, progress=False)
    assert a.log_path.read_bytes() == b.log_path.read_bytes()
    assert a.log_path.read_bytes() != c.log_path.read_bytes()


def test_ctrl_c_keeps_the_log(tmp_path):
    out = tmp_path / "long"
    proc = subprocess.Popen([sys.executable, "-m", "odrc", "run", "--scenario", "waves", "--duration", "5000",
                             "--out", str(out), "--no-plots"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    log_path = out / "log.csv"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if log_path.exists() and log_path.read_text().count("\n") > 200:
            break
        time.sleep(0.1)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert "interrupted" in stdout
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "interrupted"
    text = log_path.read_text()
    assert text.endswith("\n")
    log = read_log(log_path)
    assert len(log["t"]) == metrics["rows"] > 200
    assert 0 < metrics["sim_s"] < 5000


def test_sigterm_keeps_the_log(tmp_path):
    out = tmp_path / "term"
    proc = subprocess.Popen([sys.executable, "-m", "odrc", "run", "--scenario", "calm", "--controller", "lqr",
                             "--duration", "5000", "--out", str(out), "--no-plots"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not ((out / "log.csv").exists()
                                                and (out / "log.csv").read_text().count("\n") > 50):
        time.sleep(0.1)
    proc.send_signal(signal.SIGTERM)
    proc.communicate(timeout=60)
    assert proc.returncode == 130
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "interrupted" and metrics["rows"] == len(read_log(out / "log.csv")["t"])


def test_blow_up_stops_with_a_clear_message_and_keeps_the_log(tmp_path):
    # The printed f read as plain squares has a finite escape: a rudder step sends v below
    # -0.116 m/s and the sway runs away.
    scen = tmp_path / "escape.toml"
    scen.write_text('[model]\nkind = "printed"\nreading = "squares"\n[wave]\nspectrum = "none"\n'
                    '[rudder]\nlimit_deg = 35.0\n')
    out = tmp_path / "escape"
    res = odrc("run", "--scenario", str(scen), "--controller", "step", "--duration", "200", "--out", str(out),
               "--no-plots")
    assert res.returncode == 1
    assert "runaway state" in res.stdout or "non-finite" in res.stdout
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "diverged" and metrics["sim_s"] < 200
    assert len(read_log(out / "log.csv")["t"]) == metrics["rows"] > 10


@pytest.mark.parametrize("args, message", [
    (["--duration", "-5"], "--duration = -5.0: expected a number of seconds > 0"),
    (["--seed", "-1"], "--seed = -1: expected an integer >= 0"),
    (["--scenario", "atlantis"], "scenario = 'atlantis': unknown"),
])
def test_bad_run_input_is_one_line_exit_2(args, message, tmp_path):
    res = odrc("run", *args, "--out", str(tmp_path / "x"))
    assert res.returncode == 2
    assert message in res.stderr and res.stderr.strip().count("\n") == 0
    assert not (tmp_path / "x").exists()


def test_view_without_display_says_so():
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    res = odrc("view", env=env)
    assert res.returncode == 2 and "needs a display" in res.stderr


def test_metrics_on_a_known_log():
    t = np.linspace(0.0, 10.0, 1001)
    psi_ref = np.where(t >= 2.0, 0.5, 0.0)
    psi_e = np.where(t >= 2.0, 0.5 * np.exp(-(t - 2.0)), 0.0)
    log = {"t": t, "v": np.zeros_like(t), "r": np.zeros_like(t), "psi_e": psi_e, "psi_i": np.zeros_like(t),
           "psi_ref": psi_ref, "rudder": np.full_like(t, 0.1), "rudder_cmd": np.where(t < 5, 0.6, 0.1)}
    m = tracking_metrics(log, np.eye(4), 5.0, rudder_limit_rad=0.6)
    # |psi_e| = 0.5 e^-(t-2) falls below 2 deg at t - 2 = ln(0.5 / 0.0349) = 2.66 s
    assert m["settling_time_s"] == pytest.approx(math.log(0.5 / math.radians(2.0)), abs=0.011)
    assert m["saturated_fraction"] == pytest.approx(0.5, abs=0.001)
    assert m["rms_rudder"] == pytest.approx(0.1) and m["rms_rudder_rate"] == 0.0
    assert m["max_abs_psi_e"] == pytest.approx(0.5)
    assert m["iae_psi_e"] == pytest.approx(np.trapezoid(np.abs(psi_e), t))
    assert m["iae_psi_e"] == pytest.approx(0.5 * (1 - math.exp(-8.0)), abs=0.003)  # the step adds dt / 4
    assert m["J"] == pytest.approx(np.trapezoid(psi_e**2 + 5 * 0.01, t) / 10.0)
    assert math.isnan(settling_time(t, np.ones_like(t), np.zeros_like(t)))
    assert LOG_COLUMNS[:len(REQUIRED_COLUMNS)] == tuple(REQUIRED_COLUMNS)


def test_compare_runs_every_pair_on_the_same_sea(tmp_path):
    res = odrc("compare", "--scenarios", "waves", "--controllers", "odrc,lqr", "--duration", "6", "--seed", "2",
               "--out", str(tmp_path), "--markdown")
    assert res.returncode == 0, res.stderr
    lines = [l for l in res.stdout.splitlines() if l.startswith("| waves")]
    assert [l.split("|")[2].strip() for l in lines] == ["odrc", "lqr"]
    a, b = (read_log(tmp_path / f"waves-{c}" / "log.csv") for c in ("odrc", "lqr"))
    np.testing.assert_array_equal(a["wave_d"][:1], b["wave_d"][:1])      # same sea at t = 0
    assert not np.array_equal(a["rudder_cmd"], b["rudder_cmd"])          # different controllers
    bad = odrc("compare", "--controllers", "odrc,bogus")
    assert bad.returncode == 2 and "'bogus' is not accepted; expected names from" in bad.stderr


def test_error_integral_is_continuous_across_pi():
    from odrc.run_loop import ErrorIntegral

    integ = ErrorIntegral()
    # psi_e passes from +179 deg to -179 deg: continuously it is +179 -> +181 deg
    integ.update(0.0, math.radians(179.0))
    value = integ.update(1.0, math.radians(-179.0))
    assert value == pytest.approx(math.radians(180.0))


def test_unwritable_out_dir_is_one_line_exit_2(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    res = odrc("run", "--scenario", "calm", "--duration", "1", "--out", str(blocker / "run"))
    assert res.returncode == 2
    assert "cannot write the run's files there" in res.stderr and res.stderr.strip().count("\n") == 0


class _Source:
    """A rudder source of its own for the loop: a fixed rudder, a chosen cadence, maybe a failure."""

    extra_columns = ("k",)
    swallowed = ()

    def __init__(self, steps=1, log_every=1, fail_at=None):
        self.steps, self.log_every, self.fail_at = steps, log_every, fail_at
        self.calls, self.finished = [], None

    def prepare(self, plant, setup):
        from odrc.run_loop import Cadence

        self.dt = plant.dt
        return Cadence(plant.dt, 1)

    def start(self, out_dir, stop):          # like a peer that tells its rate once connected
        from odrc.run_loop import Cadence

        return Cadence(self.steps * self.dt, self.steps, self.log_every)

    def exchange(self, meas, k, last):
        if k == self.fail_at:
            raise RuntimeError("step failed")
        self.calls.append((k, last))
        return 0.1

    def row(self, meas):
        return 0.0, {"k": float(len(self.calls) - 1)}

    def metrics(self, wall_s):
        return {"exchanges": len(self.calls)}

    def finish(self, status, message):
        self.finished = (status, message)


def _loop(tmp_path, source, duration_s=1.0):
    from odrc.run_loop import run_loop
    from odrc.runner import prepare_run

    setup = prepare_run(load_scenario("calm"), duration_s=duration_s)
    return run_loop(setup, source, out_dir=tmp_path, title="t", labels={"scenario": "calm"}, plots=False,
                    progress=False)


def test_the_loop_follows_the_sources_cadence(tmp_path):
    # 1 s of 4 ms physics steps, 5 steps per exchange (as start() says), a row every 3 exchanges and the last
    src = _Source(steps=5, log_every=3)
    res = _loop(tmp_path, src)
    assert res.status == "completed" and src.finished == ("completed", "")
    assert src.calls[-1] == (50, True) and len(src.calls) == 51 and not any(last for _, last in src.calls[:-1])
    log = read_log(res.log_path)
    np.testing.assert_array_equal(log["k"], [*range(0, 50, 3), 50])
    np.testing.assert_allclose(log["t"], log["k"] * 0.02, atol=1e-9)
    assert res.metrics["exchanges"] == 51 and res.metrics["rows"] == 18 and res.metrics["steps"] == 250
    assert res.metrics["scenario"] == "calm" and np.all(log["rudder_cmd"] == 0.1)


def test_a_failing_step_is_recorded_as_error(tmp_path):
    src = _Source(fail_at=5)
    with pytest.raises(RuntimeError, match="step failed"):
        _loop(tmp_path, src, duration_s=5)
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["status"] == "error" and "step failed" in metrics["message"]
    assert src.finished[0] == "error"
    assert metrics["rows"] == 5 == len(read_log(tmp_path / "log.csv")["t"])


def test_metrics_read_back_from_the_log_are_those_of_the_values_logged(tmp_path):
    """The recorder keeps no rows: metrics come from log.csv, bit for bit those of the values."""
    from types import SimpleNamespace

    from odrc.recorder import RunRecorder

    from conftest import random_log_rows

    n = 3001
    t, cols, psi_ref, psi_i, rudder_cmd, Q, R = random_log_rows(n)
    rec = RunRecorder(tmp_path, Q=Q, R=R, rudder_limit_rad=0.6, physics_dt_s=0.004)
    for i in range(n):
        meas = SimpleNamespace(t=float(t[i]), **{k: float(v[i]) for k, v in cols.items()})
        rec.record(meas, psi_ref=float(psi_ref[i]), psi_i=float(psi_i[i]), rudder_cmd=float(rudder_cmd[i]))
    metrics = rec.close(plots=True)
    psi_e = np.array([(p - q + math.pi) % (2 * math.pi) - math.pi for p, q in zip(psi_ref.tolist(),
                                                                             cols["psi"].tolist())])
    direct = tracking_metrics({"t": t, "v": cols["v"], "r": cols["r"], "psi_e": psi_e, "psi_i": psi_i,
                               "psi_ref": psi_ref, "rudder": cols["rudder"], "rudder_cmd": rudder_cmd}, Q, R, 0.6)
    assert metrics["rows"] == n
    for k, v in direct.items():
        assert (math.isnan(v) and metrics[k] is None) or metrics[k] == v, k       # ==, not approx
    assert (tmp_path / "track.png").stat().st_size > 10_000


def test_long_logs_are_drawn_from_their_envelope():
    from odrc.plots import ENVELOPE_BINS, FULL_DETAIL_ROWS, envelope

    rng = np.random.default_rng(1)
    n = 123_457
    log = {"t": np.arange(n) * 0.04, "a": rng.standard_normal(n), "b": np.cumsum(rng.standard_normal(n))}
    chunks = ({k: v[i:i + 5000] for k, v in log.items()} for i in range(0, n, 5000))
    env = envelope(chunks, n)
    assert env["t"].size <= 2 * 2 * 3 * ENVELOPE_BINS + 2 < n              # bounded: per bin, 2 per column
    assert np.all(np.diff(env["t"]) > 0)                                    # in time order, no repeats
    for k in ("t", "a", "b"):
        assert env[k][0] == log[k][0] and env[k][-1] == log[k][-1]
        assert env[k].max() == log[k].max() and env[k].min() == log[k].min()
    size = -(-n // ENVELOPE_BINS)                                           # every bin's peaks are drawn
    for i in (0, 7, (n - 1) // size):
        assert log["a"][i * size:(i + 1) * size].max() in env["a"]
        assert log["b"][i * size:(i + 1) * size].min() in env["b"]
    short = {k: v[:FULL_DETAIL_ROWS] for k, v in log.items()}
    kept = envelope(iter([short]), FULL_DETAIL_ROWS)
    assert all(np.array_equal(kept[k], short[k]) for k in short)           # short logs: every row


class _WarmingSource(_Source):
    """A source with a firmware-like start-up: it steers the plant for a while before t = 0."""

    def __init__(self, warmup_steps=600, stop_in_warmup=False):
        super().__init__()
        self.warmup_steps, self.stop_in_warmup = warmup_steps, stop_in_warmup

    def warmup(self, plant, stop):
        for _ in range(self.warmup_steps):
            plant.step(-0.3)                  # turns the hull: the reset must undo it
        if self.stop_in_warmup:
            raise KeyboardInterrupt
        return plant.time


def test_a_start_up_phase_runs_before_t0_and_leaves_the_scenario_untouched(tmp_path):
    plain = _loop(tmp_path / "plain", _Source(), duration_s=2.0)
    warmed = _loop(tmp_path / "warmed", _WarmingSource(), duration_s=2.0)
    assert warmed.status == "completed" and "startup_wall_s" in warmed.metrics
    a, b = read_log(plain.log_path), read_log(warmed.log_path)
    assert b["t"][0] == 0.0
    for col in ("t", "psi", "v", "r", "x", "y", "rudder", "wave_d"):   # the same run, bit for bit
        np.testing.assert_array_equal(a[col], b[col])
    assert warmed.metrics["sim_s"] == plain.metrics["sim_s"] and warmed.metrics["J"] == plain.metrics["J"]


def test_a_stop_during_start_up_ends_interrupted_with_no_scenario_time(tmp_path):
    src = _WarmingSource(stop_in_warmup=True)
    res = _loop(tmp_path, src, duration_s=2.0)
    assert res.status == "interrupted" and src.finished[0] == "interrupted"
    assert res.metrics["rows"] == 0 and res.metrics["sim_s"] == 0.0 and res.metrics["steps"] == 0
