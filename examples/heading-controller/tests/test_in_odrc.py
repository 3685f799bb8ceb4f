"""The plug-in, installed from this folder, in every odrc command: run, compare, regress
(against this package's own baselines, read back as JUnit XML), sweep, view, and over MAVLink
through ``odrc autopilot`` with the in-process heading trace."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve().parents[1]
BASELINES = HERE / "baselines"
NAME = "nomoto-notch"


def odrc(*args: str, cwd: Path, timeout: float = 600, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "odrc", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, env=env)


def test_the_entry_point_is_listed_with_its_package():
    from odrc.controllers.registry import REGISTRY

    spec = REGISTRY[NAME]
    assert spec.origin == "entry point" and spec.package == "odrc-nomoto-notch"
    out = odrc("controllers", "--json", cwd=HERE)
    row = next(r for r in json.loads(out.stdout)["controllers"] if r["name"] == NAME)
    assert row["description"].startswith("Nomoto-model PD heading autopilot with a notch")


def test_the_notch_sits_at_the_dominant_wave_and_the_gains_place_the_poles():
    from odrc.controllers import make_controller, nomoto_first_order
    from odrc.scenario import load_scenario
    from odrc.scenario_objects import build_design

    design = build_design(load_scenario("moderate"))
    ctrl = make_controller(NAME, design, dt=0.04, reference=0.0, rudder_limit_rad=0.6)
    assert 0.3 < ctrl.notch_frequency_rad_s < 2.0
    K, T = nomoto_first_order(design.model)
    wn, zeta = 0.25, 1.0        # the defaults: K Kp / T = wn^2, (1 + K Kd) / T = 2 zeta wn
    assert abs(K * ctrl.Kp / T - wn**2) < 1e-12 and abs((1 + K * ctrl.Kd) / T - 2 * zeta * wn) < 1e-12


def test_run_and_compare(tmp_path, monkeypatch, capsys):
    from odrc.cli import main

    monkeypatch.chdir(tmp_path)      # in this process: the compiled plant is built once for both
    assert main(["run", "--scenario", "heading-steps", "--controller", NAME, "--duration", "120", "--seed", "1",
                 "--out", "run", "--no-plots", "--quiet"]) == 0
    m = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert m["status"] == "completed" and m["controller"] == NAME and m["rudder_clipped_steps"] >= 0
    capsys.readouterr()
    assert main(["compare", "--scenarios", "moderate", "--controllers", f"{NAME},lqr", "--duration", "30"]) == 0
    table = capsys.readouterr().out
    assert "moderate" in table and NAME in table and "lqr" in table


def test_regress_on_the_packages_own_baselines_with_junit_xml(tmp_path):
    report = tmp_path / "regress.xml"
    scenarios = sorted({p.stem.split("__")[0] for p in BASELINES.glob(f"*__{NAME}.json")})
    assert scenarios, f"no baselines of {NAME} in {BASELINES}"
    out = odrc("regress", "--controllers", NAME, "--scenarios", ",".join(scenarios), "--baselines", str(BASELINES),
               "--junit-xml", str(report), "--workers", "2", cwd=tmp_path)
    assert out.returncode == 0, out.stdout + out.stderr
    suite = ET.parse(report).getroot()
    suite = suite if suite.tag == "testsuite" else suite.find("testsuite")
    cases = suite.findall("testcase")
    assert len(cases) == len(scenarios)
    assert {c.get("name") for c in cases} == {NAME}
    assert all(c.find("failure") is None and c.find("error") is None for c in cases)
    assert int(suite.get("failures")) == int(suite.get("errors")) == 0


def test_sweep(tmp_path):
    out = odrc("sweep", "--scenario", "moderate", "--hs", "1,2", "--controllers", NAME, "--duration", "10",
               "--workers", "2", "--out", "sweep.csv", "--no-plots", "--quiet", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    rows = list(csv.DictReader((tmp_path / "sweep.csv").open()))
    assert len(rows) == 2 and {r["controller"] for r in rows} == {NAME}
    assert all(r["status"] == "completed" for r in rows)


def test_view_screenshot(tmp_path):
    env = dict(os.environ, MUJOCO_GL="egl")
    env.pop("DISPLAY", None)
    out = odrc("view", "--scenario", "moderate", "--controller", NAME, "--duration", "5", "--screenshot",
               str(tmp_path / "view.png"), cwd=tmp_path, env=env)
    assert out.returncode == 0, out.stderr[-2000:]
    assert (tmp_path / "view.png").stat().st_size > 10_000


def test_over_mavlink_the_heading_trace_is_the_in_process_one(tmp_path):
    """Through heading-steps' reference steps, in its 6-DOF sea: the trace within 1e-6 rad."""
    from hil.cli import run_mavlink
    from odrc.recorder import read_log
    from odrc.runner import run_scenario
    from odrc.scenario import load_scenario

    sc = load_scenario("heading-steps")
    inproc = run_scenario(sc, controller=NAME, duration_s=60.0, seed=1, out_dir=tmp_path / "inproc", plots=False,
                          progress=False)
    over = run_mavlink(sc, state="truth", controller=NAME, duration_s=60.0, seed=1, out_dir=tmp_path / "mavlink",
                       plots=False, progress=False)
    assert inproc.status == over.status == "completed"
    a, b = read_log(inproc.log_path), read_log(over.log_path)
    np.testing.assert_array_equal(a["t"], b["t"])
    err = float(np.max(np.abs(np.unwrap(a["psi"]) - np.unwrap(b["psi"]))))
    assert err < 1e-6, err
    assert over.metrics["autopilot_exit_code"] == 0
