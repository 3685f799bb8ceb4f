"""``odrc approx``: methods, the keys of --json, --optimum, bad input, and its observer-free design."""

import json
import subprocess
import sys

import numpy as np
import pytest

from odrc.approx_cli import approx_report, design_without_observer
from odrc.errors import ConfigError
from odrc.scenario import load_scenario, shipped_scenarios
from odrc.scenario_objects import build_design

SHORT = ('[approx]\nhorizon_s = 20.0\ndt_s = 0.02\n[wave]\nfrequencies_rad_s = [0.632, 1.047]\n'
         'gains = [12.0638, 16.0068]\n[initial]\nheading_error_deg = 30.0\nwave_state_scale = 0.5\n')


def run_cli(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "odrc", *args], capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def short(tmp_path_factory):
    path = tmp_path_factory.mktemp("approx") / "short.toml"
    path.write_text(SHORT)
    return path


@pytest.mark.parametrize("name", sorted(shipped_scenarios()))
def test_design_without_observer_has_the_gains_of_build_design(name):
    sc = load_scenario(name)
    a, b = build_design(sc), design_without_observer(sc)
    for key in ("P", "Pbar", "K", "Kw", "F", "H", "Q", "R"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)


def test_newton_json_with_optimum(short):
    out = run_cli("approx", "--scenario", str(short), "--method", "newton", "--optimum", "--json")
    assert out.returncode == 0, out.stderr
    rep = json.loads(out.stdout)
    assert set(rep) >= {"method", "x0", "w0", "horizon_s", "dt_s", "J", "C", "dJ", "J_approx", "sup_dg",
                        "diverged_at", "converged_at", "epsilon", "wall_s", "J_opt", "C_opt"}
    assert rep["method"] == "newton" and len(rep["C"]) == len(rep["J"]) >= 2
    C = np.array(rep["C"])
    assert np.all(np.diff(C) <= 0)                                   # never increases
    assert abs(C[-1] - rep["C_opt"]) / rep["C_opt"] < 1e-3            # reaches the solve_bvp optimum
    assert abs(rep["J"][-1] - rep["J_opt"]) / rep["J_opt"] < 0.01


def test_paper_json_keeps_its_keys_and_adds_C(short):
    rep = approx_report(load_scenario(str(short)), iterations=3)
    assert rep["method"] == "paper" and len(rep["J"]) == len(rep["C"]) == len(rep["J_approx"]) == 3
    assert "J_opt" not in rep
    # C of a law >= J tf: C adds the terminal cost x^T P x + 2 x^T P_bar w, here positive
    assert all(c > 0 for c in rep["C"])


def test_relaxed_text_output(short):
    out = run_cli("approx", "--scenario", str(short), "--method", "relaxed", "--iterations", "4")
    assert out.returncode == 0, out.stderr
    assert "Relaxed successive approximation" in out.stdout and "C_k" in out.stdout
    rows = [ln for ln in out.stdout.splitlines() if ln.strip()[:1].isdigit()]
    assert 2 <= len(rows) <= 4


@pytest.mark.parametrize("args, message", [
    (("--method", "bogus"), "--method = 'bogus': expected one of paper, relaxed, newton"),
    (("--method", "newton", "--iterations", "0"), "--iterations = 0: expected an integer >= 1")])
def test_bad_input_is_one_line_and_exit_2(args, message):
    out = run_cli("approx", *args)
    assert out.returncode == 2
    assert out.stderr.strip().count("\n") == 0 and message in out.stderr


def test_report_rejects_an_unknown_method():
    with pytest.raises(ConfigError, match="--method = 'fast'"):
        approx_report(load_scenario("paper"), method="fast")
