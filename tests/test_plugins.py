"""Controller plug-ins: ``MODULE:ATTR``, the ``odrc.controllers`` entry points, the
``[controller]`` options table, and each bad input's one-line error (real processes, real
files, a real installed-package metadata folder for the entry points)."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from odrc.errors import ConfigError

PLUGIN = textwrap.dedent('''
    import math

    class Proportional:
        """A proportional heading controller for the plug-in tests."""

        def __init__(self, reference, rudder_limit_rad, rudder_rate_rad_s, gain=1.0, bias_rad=0.0):
            self.reference, self.gain, self.bias = reference, gain, bias_rad
            self.given = {"rudder_limit_rad": rudder_limit_rad, "rudder_rate_rad_s": rudder_rate_rad_s}
            self.updates = 0

        def reset(self):
            self.updates = 0

        def update(self, t, meas):
            self.updates += 1
            return -self.gain * math.remainder(self.reference(t) - meas.psi, 2 * math.pi) + self.bias

        def metrics(self):
            return {"plugin_gain": self.gain, "plugin_updates": self.updates, **self.given}

    def build(name, design, *, dt, reference, wave_state, rudder_limit_rad, gain=2.0):
        """A builder with the registry's signature."""
        return Proportional(reference, rudder_limit_rad, 0.0, gain=gain)

    class NoUpdate:
        def reset(self):
            pass

    def raising_builder(dt):
        raise RuntimeError("the builder broke")

    class RaisesAtTen(Proportional):
        def update(self, t, meas):
            if t >= 1.0:
                raise ZeroDivisionError("controller bug")
            return 0.0

    class ReturnsNaN(Proportional):
        def update(self, t, meas):
            return float("nan") if t >= 1.0 else 0.0

    class AlwaysHard(Proportional):
        def update(self, t, meas):
            return 10.0                 # far beyond any rudder limit

    class ReturnsNone(Proportional):
        def update(self, t, meas):
            return None

    class ClaimsJ(Proportional):
        def metrics(self):
            return {"J": 0.0, "status": "completed", "mine": 1}

    class MetricsRaise(Proportional):
        def metrics(self):
            raise KeyError("oops")
''')


@pytest.fixture
def plugdir(tmp_path):
    (tmp_path / "myplug.py").write_text(PLUGIN)
    return tmp_path


class Result:
    def __init__(self, returncode: int, stdout: str, stderr: str) -> None:
        self.returncode, self.stdout, self.stderr = returncode, stdout, stderr


@pytest.fixture
def in_process(plugdir, monkeypatch, capsys):
    """``odrc ...`` run by :func:`odrc.cli.main` in this process, from ``plugdir`` (the compiled
    plant is built once per process: a subprocess per run would pay it each time)."""
    from odrc.cli import main

    monkeypatch.chdir(plugdir)

    def run(*args: str) -> Result:
        capsys.readouterr()
        code = main(list(args))
        out = capsys.readouterr()
        return Result(code, out.out, out.err)
    return run


def odrc_cli(cwd: Path, *args: str, timeout: float = 180, env: dict | None = None):
    return subprocess.run([sys.executable, "-m", "odrc", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, env=env)


def one_error_line(out) -> str:
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    assert lines[0].startswith("odrc: error: "), out.stderr
    return lines[0]


@pytest.mark.parametrize("controller, expected", [
    ("nosuchmodule:Ctrl", "module 'nosuchmodule' does not import (ModuleNotFoundError: No module named 'nosuchmodule')"),
    ("myplug:Missing", "module 'myplug' has no attribute 'Missing'"),
    ("myplug:NoUpdate", "class NoUpdate has no update()"),
    ("myplug:raising_builder", "raising_builder(...) raised RuntimeError: the builder broke"),
])
def test_a_bad_plug_in_is_one_line_exit_2_and_no_run_folder(plugdir, controller, expected):
    out = odrc_cli(plugdir, "run", "--scenario", "paper", "--controller", controller, "--duration", "1",
                   "--out", "run")
    assert out.returncode == 2, out.stderr
    line = one_error_line(out)
    assert f"controller = {controller!r}" in line and expected in line
    assert not (plugdir / "run").exists() and not (plugdir / "runs").exists()


def test_an_unknown_controller_option_names_the_accepted_ones(plugdir, in_process):
    (plugdir / "s.toml").write_text('[run]\ncontroller = "myplug:Proportional"\nduration_s = 1.0\n'
                                    '[controller]\ngian = 3.0\n')
    out = in_process("run", "--scenario", "s.toml", "--out", "run")
    assert out.returncode == 2, out.stderr
    assert one_error_line(out) == ("odrc: error: myplug:Proportional.gian = 3.0: unknown option; accepted: "
                                   "gain, bias_rad")
    assert not (plugdir / "run").exists()


def test_options_from_the_controller_table_reach_the_plug_in_with_what_it_is_given(plugdir, in_process):
    (plugdir / "s.toml").write_text('[run]\ncontroller = "myplug:Proportional"\nduration_s = 2.0\n'
                                    '[rudder]\nrate_deg_s = 20.0\n[controller]\ngain = 3.5\n')
    out = in_process("run", "--scenario", "s.toml", "--out", "run", "--no-plots", "--quiet")
    assert out.returncode == 0, out.stderr
    m = json.loads((plugdir / "run" / "metrics.json").read_text())
    assert m["plugin_gain"] == 3.5 and m["controller"] == "myplug:Proportional"
    assert m["plugin_updates"] == m["rows"] - 1       # every period but the last, report-only row
    assert m["rudder_rate_rad_s"] == pytest.approx(math.radians(20.0))
    assert m["rudder_limit_rad"] == pytest.approx(math.radians(35.0))


@pytest.mark.parametrize("controller, message", [
    ("myplug:RaisesAtTen", "raised at t = 1.000 s: ZeroDivisionError: controller bug"),
    ("myplug:ReturnsNaN", "returned rudder command nan at t = 1.000 s"),
])
def test_a_controller_failing_mid_run_ends_it_with_status_error_and_keeps_the_files(plugdir, in_process, controller,
                                                                                  message):
    out = in_process("run", "--scenario", "paper", "--controller", controller, "--duration", "3",
                   "--out", "run", "--no-plots")
    assert out.returncode == 1, out.stderr
    m = json.loads((plugdir / "run" / "metrics.json").read_text())
    assert m["status"] == "error" and message in m["message"]
    rows = (plugdir / "run" / "log.csv").read_text().strip().splitlines()
    assert len(rows) - 1 == m["rows"] and m["rows"] >= 25      # every period up to t = 1 s kept
    assert message in out.stdout                               # the summary says why


def test_commands_beyond_the_rudder_limit_are_clipped_and_counted(plugdir, in_process):
    out = in_process("run", "--scenario", "paper", "--controller", "myplug:AlwaysHard", "--duration", "2",
                   "--out", "run", "--no-plots", "--quiet")
    assert out.returncode == 0, out.stderr
    m = json.loads((plugdir / "run" / "metrics.json").read_text())
    assert m["rudder_clipped_steps"] == m["rows"] - 1
    assert m["saturated_fraction"] == 1.0


def test_a_shipped_controller_clips_nothing_in_a_calm_run(tmp_path):
    from odrc import simulate

    res = simulate("paper", "lqr", duration_s=2.0, seed=1)
    assert res.metrics["rudder_clipped_steps"] == 0


# -- entry points: a real installed-package metadata folder on the path -------------------------

def _install_metadata(site: Path, dist: str, entries: dict[str, str]) -> None:
    info = site / f"{dist}-1.0.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: 1.0\n")
    lines = "\n".join(f"{k} = {v}" for k, v in entries.items())
    (info / "entry_points.txt").write_text(f"[odrc.controllers]\n{lines}\n")


@pytest.fixture
def site(plugdir):
    site = plugdir / "site"
    site.mkdir()
    (site / "myplug.py").write_text(PLUGIN)
    _install_metadata(site, "my_plugins", {"my-p": "myplug:Proportional", "lqr": "myplug:build"})
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(site), os.environ.get("PYTHONPATH", "")]))
    return site, env


def test_installed_entry_points_become_names_and_a_shipped_name_is_refused(site):
    site_dir, env = site
    out = odrc_cli(site_dir, "controllers", "--json", env=env)
    assert out.returncode == 0, out.stderr
    listing = json.loads(out.stdout)
    row = next(r for r in listing["controllers"] if r["name"] == "my-p")
    assert row == {"name": "my-p", "kind": "closed-loop", "origin": "entry point", "package": "my_plugins",
                   "description": "A proportional heading controller for the plug-in tests."}
    assert next(r for r in listing["controllers"] if r["name"] == "lqr")["origin"] == "shipped"
    refusal = ("controller plug-in 'lqr' (entry point lqr = 'myplug:build' of package my_plugins) takes a "
               "shipped controller name; refused")
    assert listing["refused"] == [refusal]
    assert out.stderr.strip().splitlines() == [f"odrc: warning: {refusal}"]

    helped = odrc_cli(site_dir, "run", "--help", env=env)
    assert "my-p" in helped.stdout
    ran = odrc_cli(site_dir, "run", "--scenario", "paper", "--controller", "my-p", "--duration", "1", "--out", "r",
                   "--no-plots", "--quiet", env=env)
    assert ran.returncode == 0, ran.stderr
    assert json.loads((site_dir / "r" / "metrics.json").read_text())["controller"] == "my-p"


def test_an_entry_point_that_does_not_load_is_one_line(plugdir):
    site = plugdir / "site2"
    site.mkdir()
    _install_metadata(site, "broken_plugins", {"broken": "not_there.mod:Ctrl"})
    env = dict(os.environ, PYTHONPATH=str(site))
    out = odrc_cli(plugdir, "run", "--scenario", "paper", "--controller", "broken", "--duration", "1", env=env)
    assert out.returncode == 2, out.stderr
    assert one_error_line(out) == ("odrc: error: controller = 'broken': entry point 'not_there.mod:Ctrl' of package "
                                   "broken_plugins does not load (ModuleNotFoundError: No module named 'not_there')")


# -- the scenario schema and the Python side -----------------------------------------------------

def test_the_controller_table_is_checked_for_names_and_keeps_per_controller_options(tmp_path):
    from odrc.scenario import load_scenario

    path = tmp_path / "s.toml"
    path.write_text('[run]\ncontroller = "lqr"\n[controller]\nintegral = false\n'
                    '[controller.pid]\ndamping = 0.8\n[controller."mod:Attr"]\ngain = 1.0\n')
    sc = load_scenario(path)
    assert sc.controller_options("lqr") == {"integral": False}
    assert sc.controller_options("pid") == {"damping": 0.8}
    assert sc.controller_options("mod:Attr") == {"gain": 1.0}
    path.write_text('[controller.lqrr]\ndamping = 0.8\n')
    with pytest.raises(ConfigError, match=r"^\[controller.lqrr\] = 'lqrr': expected one of odrc, .*MODULE:ATTR$"):
        load_scenario(path)
    path.write_text('[run]\ncontroller = "a b:c"\n')
    with pytest.raises(ConfigError, match=r"^run.controller = 'a b:c': expected one of"):
        load_scenario(path)


def test_simulate_takes_a_name_a_class_a_builder_and_an_instance_and_writes_nothing(plugdir, monkeypatch):
    import odrc
    from odrc.recorder import LOG_COLUMNS

    monkeypatch.chdir(plugdir)
    monkeypatch.syspath_prepend(str(plugdir))
    import myplug

    by_name = odrc.simulate("paper", "myplug:Proportional", duration_s=2.0, seed=3, options={"gain": 2.0})
    by_class = odrc.simulate("paper", myplug.Proportional, duration_s=2.0, seed=3, options={"gain": 2.0})
    by_builder = odrc.simulate("paper", myplug.build, duration_s=2.0, seed=3)
    instance = myplug.Proportional(lambda t: 0.0, 1.0, 1.0, gain=2.0)
    by_instance = odrc.simulate("paper", instance, duration_s=2.0, seed=3)
    assert sorted(p.name for p in plugdir.iterdir()) == ["myplug.py"] + (["__pycache__"] if
                                                                         (plugdir / "__pycache__").exists() else [])
    for res in (by_name, by_class, by_builder, by_instance):
        assert res.status == "completed" and res.out_dir is None
        assert set(LOG_COLUMNS) <= set(res.columns) and res["t"].size == res.metrics["rows"] == 51
        assert res["psi"].dtype == float
    for res in (by_class, by_builder, by_instance):   # the same law (gain 2) and reference 0: the same bits
        assert res.metrics["J"] == by_name.metrics["J"]
        assert (res["psi"] == by_name["psi"]).all()


def test_simulate_with_out_dir_writes_what_odrc_run_writes(tmp_path):
    import odrc

    res = odrc.simulate("paper", "lqr", duration_s=2.0, seed=1, out_dir=tmp_path / "run", plots=False)
    assert (tmp_path / "run" / "log.csv").is_file() and (tmp_path / "run" / "metrics.json").is_file()
    on_disk = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert on_disk["J"] == res.metrics["J"]
    mem = odrc.simulate("paper", "lqr", duration_s=2.0, seed=1)
    assert mem.metrics["J"] == res.metrics["J"] and (mem["psi"] == res["psi"]).all()


@pytest.mark.parametrize("kwargs, expected", [
    ({"scenario": "no-such-scenario"}, "scenario = 'no-such-scenario': unknown"),
    ({"controller": "px4"}, "controller = 'px4': expected one of odrc"),
    ({"controller": 42}, "controller = 'int': int object has no update()/reset() and is not callable"),
    ({"seed": -1}, "seed = -1: expected an integer >= 0"),
    ({"duration_s": 0.0}, "duration_s = 0.0: expected a number in (0, inf)"),
])
def test_simulate_refuses_bad_input_with_one_line(kwargs, expected):
    import odrc

    args = {"scenario": "paper", "controller": "lqr", "duration_s": 1.0, **kwargs}
    with pytest.raises(ConfigError) as info:
        odrc.simulate(args.pop("scenario"), args.pop("controller"), **args)
    assert expected in str(info.value) and "\n" not in str(info.value)


@pytest.mark.parametrize("argv", [
    ["compare", "--scenarios", "paper", "--controllers", "lqr,nosuchmodule:Ctrl", "--duration", "1"],
    ["regress", "--scenarios", "paper", "--controllers", "nosuchmodule:Ctrl", "--baselines", "bl", "--update"],
    ["sweep", "--hs", "1", "--controllers", "nosuchmodule:Ctrl", "--duration", "1", "--out", "s.csv"],
    ["view", "--controller", "nosuchmodule:Ctrl", "--screenshot", "v.png"],
    ["autopilot", "--controller", "nosuchmodule:Ctrl", "--connect-timeout", "1"],
    ["run", "--controller", "mavlink", "--autopilot-controller", "nosuchmodule:Ctrl", "--duration", "1"],
])
def test_every_command_refuses_a_plug_in_that_does_not_import_before_it_runs(plugdir, in_process, argv):
    out = in_process(*argv)
    assert out.returncode == 2, out.stderr
    assert one_error_line(out) == ("odrc: error: controller = 'nosuchmodule:Ctrl': module 'nosuchmodule' does not "
                                   "import (ModuleNotFoundError: No module named 'nosuchmodule')")
    assert sorted(p.name for p in plugdir.iterdir() if p.name != "__pycache__") == ["myplug.py"]


def test_a_controller_returning_a_non_number_ends_the_run_with_one_line(plugdir, in_process):
    out = in_process("run", "--scenario", "paper", "--controller", "myplug:ReturnsNone", "--duration", "1",
                     "--out", "run", "--no-plots", "--quiet")
    assert out.returncode == 1
    m = json.loads((plugdir / "run" / "metrics.json").read_text())
    assert m["status"] == "error"
    assert m["message"] == ("controller 'myplug:ReturnsNone' returned NoneType None at t = 0.000 s: expected a "
                            "finite number (rad)")


def test_a_controllers_metrics_cannot_replace_the_runs_own(plugdir, in_process):
    out = in_process("run", "--scenario", "paper", "--controller", "myplug:ClaimsJ", "--duration", "2", "--out",
                     "run", "--no-plots", "--quiet")
    assert out.returncode == 0, out.stderr
    m = json.loads((plugdir / "run" / "metrics.json").read_text())
    assert m["J"] > 0 and m["controller_J"] == 0.0 and m["controller_status"] == "completed" and m["mine"] == 1
    out = in_process("run", "--scenario", "paper", "--controller", "myplug:MetricsRaise", "--duration", "2",
                     "--out", "run2", "--no-plots", "--quiet")
    assert out.returncode == 0, out.stderr
    m = json.loads((plugdir / "run2" / "metrics.json").read_text())
    assert m["status"] == "completed" and m["controller_metrics_error"] == "metrics() raised KeyError: 'oops'"


@pytest.mark.parametrize("argv", [
    ["compare", "--scenarios", "s.toml", "--controllers", "lqr,{ctrl}", "--duration", "1"],
    ["regress", "--scenarios", "s.toml", "--controllers", "{ctrl}", "--baselines", "bl", "--update"],
    ["sweep", "--scenario", "s.toml", "--hs", "1", "--controllers", "{ctrl}", "--duration", "1", "--out", "s.csv"],
])
@pytest.mark.parametrize("ctrl, table, expected", [
    ("myplug:Proportional", "gian = 3.0", "myplug:Proportional.gian = 3.0: unknown option; accepted: gain, bias_rad"),
    ("myplug:raising_builder", "", "controller = 'myplug:raising_builder': raising_builder(...) raised RuntimeError: "
                                   "the builder broke"),
])
def test_batch_commands_refuse_bad_options_and_raising_builders_before_any_run(plugdir, in_process, argv, ctrl,
                                                                              table, expected):
    (plugdir / "s.toml").write_text(f'name = "s"\n[run]\ncontroller = "{ctrl}"\n[controller]\n{table}\n')
    out = in_process(*[a.format(ctrl=ctrl) for a in argv])
    assert out.returncode == 2, out.stderr
    assert one_error_line(out) == f"odrc: error: {expected}"
    assert sorted(p.name for p in plugdir.iterdir() if p.name != "__pycache__") == ["myplug.py", "s.toml"]


def test_a_protocol_subclass_without_init_takes_no_options(plugdir, in_process):
    from odrc.controllers import Controller
    from odrc.controllers.plugins import spec_of_object

    class Zero(Controller):
        name = "zero"

        def reset(self):
            pass

        def update(self, t, meas):
            return 0.0

    spec = spec_of_object("zero", Zero, origin="object")
    assert spec.options == ()
    with pytest.raises(ConfigError, match=r"^zero.gain = 1: unknown option; accepted: \(none\)$"):
        spec.build("zero", None, dt=0.04, reference=0.0, wave_state=None, rudder_limit_rad=0.6, gain=1)


def test_the_frozen_contract_is_what_the_docs_say():
    """What a plug-in is given and reads: changing any of it breaks users' controllers."""
    import dataclasses

    from odrc.controllers import GIVEN_ARGUMENTS
    from odrc.design import OdrcDesign
    from odrc.plant import Measurement

    assert GIVEN_ARGUMENTS == ("name", "design", "dt", "reference", "wave_state", "rudder_limit_rad",
                               "rudder_rate_rad_s")
    design_fields = {f.name for f in dataclasses.fields(OdrcDesign)}
    assert {"model", "Q", "R", "F", "H", "P", "Pbar", "K", "Kw", "L", "D"} <= design_fields
    assert all(hasattr(OdrcDesign, p) for p in ("E", "disturbance_input"))
    meas_fields = {f.name for f in dataclasses.fields(Measurement)}
    assert {"t", "psi", "psi_unwrapped", "r", "v", "u", "rudder", "rudder_cmd", "v_dot", "r_dot", "x", "y", "z",
            "roll", "pitch", "p", "q", "w", "gyro", "accel", "mag"} <= meas_fields
    page = (Path(__file__).resolve().parents[1] / "docs" / "your-controller.md").read_text()
    for name in GIVEN_ARGUMENTS:
        assert f"| `{name}` |" in page, name


def test_over_mavlink_a_failing_controller_ends_the_run_as_in_process(plugdir, in_process):
    """Our autopilot runs the plug-in in a child process: a NaN command ends the child with one
    error line, and the run with status error and that line, its rows kept (exit 1)."""
    out = in_process("run", "--scenario", "paper", "--controller", "mavlink", "--autopilot-controller",
                     "myplug:ReturnsNaN", "--duration", "3", "--out", "run", "--no-plots", "--quiet")
    assert out.returncode == 1, out.stderr
    m = json.loads((plugdir / "run" / "metrics.json").read_text())
    assert m["status"] == "error" and m["autopilot_exit_code"] == 1
    assert ("odrc autopilot: error: controller 'myplug:ReturnsNaN' returned rudder command nan at t = 1.000 s"
            in m["message"])
    assert 20 <= m["rows"] <= 30                               # the rows up to t = 1 s are kept


def test_over_mavlink_bad_options_are_refused_before_the_child_starts(plugdir, in_process):
    (plugdir / "s.toml").write_text('[run]\ncontroller = "myplug:Proportional"\n[controller]\ngian = 3.0\n')
    out = in_process("run", "--scenario", "s.toml", "--controller", "mavlink", "--duration", "1", "--out", "run")
    assert out.returncode == 2
    assert one_error_line(out) == ("odrc: error: myplug:Proportional.gian = 3.0: unknown option; accepted: gain, "
                                   "bias_rad")
    assert not (plugdir / "run").exists()
