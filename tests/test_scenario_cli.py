import json
import subprocess
import sys

import numpy as np
import pytest

from conftest import PAPER_P
from odrc.errors import ConfigError
from odrc.scenario import load_scenario, scenario_from_dict, shipped_scenarios


def run_cli(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "odrc", *args], capture_output=True, text=True, timeout=timeout)


def test_paper_scenario_is_shipped_and_states_its_reading():
    sc = load_scenario("paper")
    assert sc.get("model", "kind") == "printed"
    assert sc.get("model", "reading") in ("signed", "squares")
    assert sc.R == 5.0 and np.array_equal(sc.Q, np.eye(4))
    assert sc.get("wave", "gains") == [12.0638, 16.0068]
    assert "paper" in shipped_scenarios()


@pytest.mark.parametrize("raw, message", [
    ({"wave": {"gammma": 2.0}}, "wave.gammma: unknown key; accepted keys are spectrum"),
    ({"wave": {"gamma": 9.0}}, r"wave.gamma = 9.0: expected a number in \[1, 7\]"),
    ({"wave": {"components": 2.5}}, r"wave.components = 2.5: expected an integer in \[1, 200\]"),
    ({"model": {"reading": "cubes"}}, "model.reading = 'cubes': expected one of signed, squares"),
    ({"weights": {"R": -1}}, r"weights.R = -1: expected a number in \(0, 1e\+06\]"),
    ({"weights": {"Q_diag": [1, 1]}}, "weights.Q_diag = \\[1, 1\\]: expected a list of 4 numbers"),
    ({"run": {"duration_s": "long"}}, "run.duration_s = 'long': expected a number"),
    ({"plant": {"start_depth_m": 30.0}}, "plant.start_depth_m = 30.0: expected a depth above the seabed"),
    ({"sea": {}}, r"\[sea\]: unknown section"),
    ({"wave": {"frequencies_rad_s": [0.5, 0.5]}}, "expected distinct frequencies"),
    ({"reference": {"steps": [[10, 0], [5, 30]]}}, "expected times in increasing order"),
    ({"weights": {"R": "5"}}, r"weights.R = '5': expected a number in \(0, 1e\+06\]"),
    ({"wave": {"seed": True}}, r"wave.seed = True: expected an integer in \[0, 2.14748e\+09\]"),
    ({"reference": {"steps": [[0, "north"]]}}, r"reference.steps\[0\]\[1\] = 'north': expected a number in \[-360, 360\]"),
    ({"wave": {"ramp_s": -1.0}}, r"wave.ramp_s = -1.0: expected a number in \[0, 10000\]"),
])
def test_bad_scenarios_are_refused_with_one_line(raw, message):
    with pytest.raises(ConfigError, match=message) as info:
        scenario_from_dict(raw)
    assert "\n" not in str(info.value)


def test_overrides_revalidate():
    sc = load_scenario("paper")
    sc2 = sc.with_overrides({"initial": {"heading_error_deg": 30.0}})
    assert sc2.x0[2] == pytest.approx(np.radians(30.0))
    with pytest.raises(ConfigError, match="initial.heading_error_deg = 400"):
        sc.with_overrides({"initial": {"heading_error_deg": 400}})


def test_cli_design_json_has_every_key_and_the_paper_P():
    out = run_cli("design", "--json")
    assert out.returncode == 0, out.stderr
    rep = json.loads(out.stdout)
    for key in ("A", "B", "D", "Q", "R", "P", "Pbar", "K", "Kw", "L", "F", "H", "closed_loop_poles", "observer_poles"):
        assert key in rep
    np.testing.assert_allclose(rep["P"], PAPER_P, atol=1e-4)
    assert all(re < 0 for re, _ in rep["closed_loop_poles"])
    assert len(rep["observer_poles"]) == 4


def test_cli_design_tables():
    out = run_cli("design")
    assert out.returncode == 0 and "Pbar (4x4)" in out.stdout and "observer poles" in out.stdout


def test_cli_approx_json(tmp_path):
    scen = tmp_path / "short.toml"
    scen.write_text('[approx]\nhorizon_s = 20.0\ndt_s = 0.02\n[wave]\nfrequencies_rad_s = [0.632, 1.047]\n'
                    'gains = [1.0, 1.5]\n[initial]\nheading_error_deg = 20.0\n')
    out = run_cli("approx", "--scenario", str(scen), "--iterations", "3", "--json")
    assert out.returncode == 0, out.stderr
    rep = json.loads(out.stdout)
    assert set(rep) >= {"x0", "w0", "horizon_s", "dt_s", "J", "dJ", "wall_s"}
    assert len(rep["J"]) == 3 and len(rep["dJ"]) == 2
    assert rep["horizon_s"] == 20.0 and rep["dt_s"] == 0.02
    assert rep["x0"][2] == pytest.approx(np.radians(20.0))
    assert all(j is not None and j > 0 for j in rep["J"])


def test_cli_bad_input_is_one_line_and_exit_2(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[wave]\nsignificant_height_m = -3\n")
    out = run_cli("design", "--scenario", str(bad))
    assert out.returncode == 2
    assert out.stderr.strip().count("\n") == 0
    assert "wave.significant_height_m = -3: expected a number in [0, 20]" in out.stderr
    out = run_cli("design", "--scenario", "no-such-scenario")
    assert out.returncode == 2 and "unknown; expected a file path or one of" in out.stderr
    broken = tmp_path / "broken.toml"
    broken.write_text("[wave\n")
    out = run_cli("design", "--scenario", str(broken))
    assert out.returncode == 2 and "not valid TOML" in out.stderr
    # a ramp-in on the paper's d(t) (only a strip sea has one): refused before the run, no folder
    ramp = tmp_path / "ramp.toml"
    ramp.write_text("[wave]\nramp_s = 5.0\n")
    out = run_cli("run", "--scenario", str(ramp), "--duration", "1", "--out", str(tmp_path / "run"))
    assert out.returncode == 2 and out.stderr.strip().count("\n") == 0
    assert 'wave.ramp_s = 5.0: only load "strip" has a ramp' in out.stderr
    assert not (tmp_path / "run").exists()


def test_overrides_keep_a_heading_schedule():
    sc = load_scenario("heading-steps")
    steps = sc.get("reference", "steps")
    assert len(steps) >= 3
    again = sc.with_overrides({"weights": {"R": 50.0}})
    assert again.get("reference", "steps") == steps and again.R == 50.0


def test_a_misspelt_controller_is_refused_at_load_time_with_the_accepted_names(tmp_path):
    from odrc.controllers.registry import CONTROLLER_NAMES

    bad = tmp_path / "typo.toml"
    bad.write_text('[run]\ncontroller = "lqrr"\n')
    expected = f"run.controller = 'lqrr': expected one of {', '.join(CONTROLLER_NAMES)}, or MODULE:ATTR"
    with pytest.raises(ConfigError) as info:
        load_scenario(bad)
    assert str(info.value) == expected
    assert {"odrc", "lqr", "pid", "zigzag10", "mavlink"} <= set(CONTROLLER_NAMES)
    for argv in (["design"], ["run", "--quiet"]):
        out = run_cli(*argv, "--scenario", str(bad))
        assert out.returncode == 2, out.stderr
        assert out.stderr.strip() == f"odrc: error: {expected}"


def test_loading_a_scenario_loads_no_controller_or_scipy():
    """The schema checks run.controller against the registry without importing the controllers
    (the plug-in lookup reads entry-point metadata only)."""
    probe = ("import sys, odrc.scenario as s; s.load_scenario('moderate'); "
             "print(sorted(m for m in sys.modules if m.startswith(('scipy', 'odrc.controllers'))))")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == ("['odrc.controllers', 'odrc.controllers.plugins', 'odrc.controllers.registry', "
                                  "'odrc.controllers.spec']")


def test_run_offers_every_in_process_controller_and_the_mavlink_peer(capsys):
    from hil.autopilot import STATES
    from hil.cli import STATE_CHOICES
    from odrc.cli import build_parser
    from odrc.controllers.registry import IN_PROCESS_NAMES

    parser = build_parser()
    for name in IN_PROCESS_NAMES:
        assert parser.parse_args(["run", "--controller", name]).controller == name
    args = parser.parse_args(["run", "--controller", "mavlink", "--state", "estimated"])
    assert args.peers["mavlink"].name == "mavlink" and args.state == "estimated"
    assert STATE_CHOICES == STATES  # written out in hil.cli so that the parser does not load pymavlink
    with pytest.raises(SystemExit):  # the viewer runs in-process controllers only
        parser.parse_args(["view", "--controller", "mavlink"])
    assert "invalid choice: 'mavlink'" in capsys.readouterr().err


def test_every_external_pilot_of_the_registry_has_its_peer_on_the_command_line():
    from odrc.cli import build_parser
    from odrc.controllers.registry import CONTROLLER_NAMES, IN_PROCESS_NAMES

    external = [n for n in CONTROLLER_NAMES if n not in IN_PROCESS_NAMES]
    args = build_parser().parse_args(["run", "--controller", "ardupilot", "--firmware", "/no/such/ardurover"])
    assert sorted(args.peers) == sorted(external) and args.firmware == "/no/such/ardurover"


def test_ardupilot_without_firmware_is_one_line_and_writes_nothing(tmp_path):
    out = tmp_path / "run"
    res = run_cli("run", "--scenario", "calm", "--controller", "ardupilot", "--firmware",
                  str(tmp_path / "missing-ardurover"), "--out", str(out), "--quiet")
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("odrc: error:") and "missing-ardurover" in lines[0]
    assert not out.exists()
