"""ArduPilot Rover SITL (the real ``ardurover``) as a baseline of odrc compare, regress and sweep.

odrc never imports hil: the command line (:func:`odrc.cli.build_parser`) hands compare,
regress and sweep the ``run_case`` of :data:`hil.cli.ARDUPILOT_PILOT`; these tests go through
that same door.  They find the binary through ``ODRC_ARDUPILOT_ROVER`` and are skipped,
naming it, only when it is unset.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import pytest

from odrc.cli import main

ROOT = Path(__file__).resolve().parents[1]
BASELINES = ROOT / "tests" / "baselines"


def test_committed_ardupilot_baselines_pass(ardupilot_rover, tmp_path, capsys):
    """The committed heading-steps and moderate baselines pass, two firmware instances at once:
    the start-up and the step counts identical, the tracking metrics within the in-process
    tolerances (its runs repeat to the bit: odrc.regress.judge, docs/ardupilot.md)."""
    assert (BASELINES / "heading-steps__ardupilot.json").exists() and (BASELINES / "moderate__ardupilot.json").exists()
    rc = main(["regress", "--controllers", "ardupilot", "--scenarios", "heading-steps,moderate", "--baselines",
               str(BASELINES), "--workers", "2",
               "--keep", str(tmp_path)])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "2 cases" in out and "2 pass" in out
    for key in ("heading-steps__ardupilot", "moderate__ardupilot"):
        m = json.loads((tmp_path / key / "metrics.json").read_text())
        assert m["status"] == "completed" and m["lockstep_faults"] == 0 and m["startup_s"] > 30
        b = json.loads((BASELINES / f"{key}.json").read_text())["metrics"]
        for name in ("steps", "rows", "startup_s", "lockstep_faults"):
            assert m[name] == b[name]["value"], name
        for name in ("rms_psi_e", "max_abs_psi_e", "J"):
            assert b[name]["direction"] == "lower" and 0 < b[name]["rel_tol"] <= 0.05, name
            assert abs(m[name] - b[name]["value"]) <= b[name]["rel_tol"] * b[name]["value"], name


def test_tuned_ardupilot_holds_each_heading_step(ardupilot_rover, tmp_path):
    """odrc run --scenario heading-steps --controller ardupilot with the shipped parameters:
    completed, no lockstep fault, and each step's heading held before the next step (the
    issue's criterion): over the last 3 s of the +30 deg step (t = 47-50 s) and of the -45 deg
    step (97-100 s) the heading within 3 deg of the reference, and its 5 s mean within 1.5 deg
    (the 1 m sea swings it by about +-2 deg).  Measured on the 6-DOF plant: at most 0.36 and
    1.79 deg, means -0.34 and -0.72 deg.  The initial hold (t < 10 s) is not a step: the
    firmware settles there after the plant's reset at t = 0 (-3.2 .. +2.1 deg measured)."""
    out = tmp_path / "run"
    assert main(["run", "--scenario", "heading-steps", "--controller", "ardupilot", "--out", str(out),
                 "--no-plots", "--quiet"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "completed" and m["lockstep_faults"] == 0
    rows = list(csv.DictReader(open(out / "log.csv")))
    t = [float(r["t"]) for r in rows]
    err = [math.degrees(math.remainder(float(r["psi"]) - float(r["psi_ref"]), 2 * math.pi)) for r in rows]
    for t_next in (50.0, 100.0 + 1e-6):
        # the row at the step itself (t = 49.99999999999 s on MuJoCo's summed clock) already
        # holds the next reference (heading_reference.EVENT_TIME_TOLERANCE_S): not in the hold
        last3 = [e for e, tk in zip(err, t) if t_next - 3.0 <= tk < t_next - 1e-6]
        last5 = [e for e, tk in zip(err, t) if t_next - 5.0 <= tk < t_next - 1e-6]
        assert len(last3) > 50
        assert max(abs(e) for e in last3) < 3.0, (t_next, max(abs(e) for e in last3))
        assert abs(sum(last5) / len(last5)) < 1.5, (t_next, sum(last5) / len(last5))


def test_compare_and_sweep_run_ardupilot_beside_in_process_controllers(ardupilot_rover, tmp_path, capsys):
    """compare: an ardupilot row beside pid on the same scenario and seed; sweep: two points of
    ardupilot on two workers, each its own firmware instance, both completed."""
    assert main(["compare", "--scenarios", "calm", "--controllers", "pid,ardupilot", "--duration", "15",
                 "--out", str(tmp_path / "cmp")]) == 0
    table = capsys.readouterr().out.splitlines()
    assert len(table) == 3 and table[2].split()[:2] == ["calm", "ardupilot"], table
    m = json.loads((tmp_path / "cmp" / "calm-ardupilot" / "metrics.json").read_text())
    assert m["status"] == "completed" and m["sim_s"] == pytest.approx(15.0) and m["startup_s"] > 30
    csv_path = tmp_path / "sweep.csv"
    assert main(["sweep", "--scenario", "calm", "--controllers", "ardupilot", "--current", "0,0.3",
                 "--duration", "10", "--workers", "2", "--out", str(csv_path), "--no-plots", "--quiet"]) == 0
    rows = list(csv.DictReader(open(csv_path)))
    assert sorted(float(r["current_m_s"]) for r in rows) == [0.0, 0.3]
    assert all(r["status"] == "completed" and r["controller"] == "ardupilot" for r in rows)
    assert all(json.loads(r["extra"])["lockstep_faults"] == 0 for r in rows)


def test_external_pilot_is_refused_where_the_command_line_does_not_offer_it():
    """Without the command line's runners (odrc alone), ardupilot is not a controller of regress;
    with them, its baselines run when it is named, not in the default suite."""
    from odrc.errors import ConfigError
    from odrc.regress.cases import select_cases

    with pytest.raises(ConfigError, match="ardupilot"):
        select_cases(BASELINES, ["calm"], ["ardupilot"])
    runners = {"ardupilot": print}
    keys = {c.key for c in select_cases(BASELINES, runners=runners)}
    assert not any(k.endswith("__ardupilot") for k in keys)        # the default suite needs no firmware
    cases = select_cases(BASELINES, controllers=["ardupilot"], runners=runners)
    assert {c.key for c in cases} >= {"heading-steps__ardupilot", "moderate__ardupilot"}
    assert all(c.runner is print for c in cases if c.controller == "ardupilot")
