"""Baselines of your own and a CI report: ``odrc regress --baselines DIR [--update] [--junit-xml FILE]``.

Real runs and real files.  The runs are the suite's own (60 s simulated, about 0.2 s of wall
time each once MuJoCo is loaded), in this process (``--workers 1``) except where a worker
pool or a signal is the point.
"""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from odrc.cli import main
from odrc.errors import ConfigError
from odrc.regress.baselines import load_baseline
from odrc.regress.cases import accept_controller, select_cases
from odrc.regress.judge import rule_for
from odrc.regress.junit import junit_tree
from odrc.regress.runs import Case
from odrc.regress.suite import run_regression
from odrc.scenario import load_scenario

BASELINES = Path(__file__).parent / "baselines"
#: A registered closed-loop controller that has no shipped baseline: it stands for a controller
#: kept in another repository, whose baselines live there.
OWN = "odrc-linear"


def _testcases(path: Path) -> tuple[ET.Element, list[ET.Element]]:
    root = ET.parse(path).getroot()
    suite = root if root.tag == "testsuite" else root.find("testsuite")
    return suite, suite.findall("testcase")


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("odrc: error: ")
    return err[0]


def test_update_creates_the_folder_and_a_rerun_passes_with_a_junit_report(tmp_path, capsys):
    base = tmp_path / "ci" / "baselines"  # neither folder exists yet
    argv = ["regress", "--baselines", str(base), "--scenarios", "moderate,zigzag20", "--controllers", OWN,
            "--workers", "1"]
    assert main([*argv, "--update"]) == 0
    out = capsys.readouterr().out
    assert "2 new" in out and f"moderate__{OWN}.json: written" in out and "zigzag20__zigzag20.json: written" in out
    assert sorted(p.name for p in base.iterdir()) == [f"moderate__{OWN}.json", "zigzag20__zigzag20.json"]
    # A new case takes the rules the shipped baselines were written with.
    doc = load_baseline(base / f"moderate__{OWN}.json")
    assert doc["seed"] == 11 and doc["duration_s"] == 60.0 and doc["controller"] == OWN
    for name, entry in doc["metrics"].items():
        rule = rule_for(name, entry["value"], OWN)
        assert (entry["direction"], entry["rel_tol"], entry["abs_tol"]) == (rule.direction, rule.rel_tol,
                                                                           rule.abs_tol), name
    assert doc["metrics"]["rms_psi_e"]["direction"] == "lower"
    assert load_baseline(base / "zigzag20__zigzag20.json")["metrics"]["rms_psi_e"]["direction"] == "equal"

    # CI: the suite is the files of the folder, whatever their controller.
    report = tmp_path / "report.xml"
    assert main(["regress", "--baselines", str(base), "--junit-xml", str(report), "--workers", "1"]) == 0
    assert "2 cases in" in capsys.readouterr().out
    suite, cases = _testcases(report)
    assert (suite.get("tests"), suite.get("failures"), suite.get("errors"), suite.get("skipped")) == ("2", "0", "0", "0")
    assert float(suite.get("time")) > 0
    assert {(c.get("classname"), c.get("name")) for c in cases} == {("odrc.regress.moderate", OWN),
                                                                    ("odrc.regress.zigzag20", "zigzag20")}
    for c in cases:
        assert float(c.get("time")) > 0
        assert c.find("failure") is None and c.find("error") is None and c.find("skipped") is None
        assert "pass" in c.find("system-out").text


def test_a_metric_out_of_tolerance_fails_with_a_junit_failure_naming_it(tmp_path, capsys):
    for name in ("moderate__lqr.json", "zigzag20__zigzag20.json"):
        shutil.copy(BASELINES / name, tmp_path)
    path = tmp_path / "moderate__lqr.json"
    doc = json.loads(path.read_text())
    # Claims a better heading than lqr achieves: 10 % below the shipped value.
    doc["metrics"]["rms_psi_e"]["value"] = base = doc["metrics"]["rms_psi_e"]["value"] * 0.9
    path.write_text(json.dumps(doc))
    report, kept = tmp_path / "report.xml", tmp_path / "kept"
    rc = main(["regress", "--baselines", str(tmp_path), "--junit-xml", str(report), "--workers", "2",
               "--keep", str(kept)])
    assert rc == 1
    now = json.loads((kept / "moderate__lqr" / "metrics.json").read_text())["rms_psi_e"]
    assert "FAIL: moderate / lqr: rms_psi_e" in capsys.readouterr().out
    suite, cases = _testcases(report)
    assert (suite.get("tests"), suite.get("failures"), suite.get("errors")) == ("2", "1", "0")
    by = {(c.get("classname"), c.get("name")): c for c in cases}
    assert by[("odrc.regress.zigzag20", "zigzag20")].find("failure") is None
    failures = by[("odrc.regress.moderate", "lqr")].findall("failure")
    assert len(failures) == 1
    f = failures[0]
    tol = 1e-6 + 1e-3 * abs(base)
    assert f.get("type") == "WORSE"
    msg = f.get("message")
    assert msg.startswith("rms_psi_e WORSE: ")
    assert f"baseline {base!r}" in msg and f"now {now!r}" in msg and f"tolerance {tol:.6g}" in msg
    assert "1e-06 + 0.001 x |baseline|" in msg and "lower is better" in msg
    assert f"baseline:  {base!r}" in f.text and f"now:       {now!r}" in f.text and str(path) in f.text


def test_a_run_that_does_not_complete_is_a_junit_error(tmp_path):
    shutil.copy(BASELINES / "calm__lqr.json", tmp_path)
    b = load_baseline(tmp_path / "calm__lqr.json")
    case = Case(load_scenario("calm"), "lqr", b["seed"], b["duration_s"], runner=_lost_link)
    outcome = run_regression([case], tmp_path, workers=1)
    assert outcome.exit_code == 1 and outcome.reports[0].outcome == "ERROR"
    suite, cases = _testcases(_write(junit_tree(outcome.reports, outcome.wall_s, tmp_path), tmp_path / "r.xml"))
    assert (suite.get("tests"), suite.get("failures"), suite.get("errors")) == ("1", "0", "1")
    err = cases[0].find("error")
    assert err.get("type") == "error" and "link lost" in err.get("message") and cases[0].find("failure") is None


def _lost_link(scenario, **kw):
    """An external pilot whose link fails at once (module level: it pickles by reference)."""
    raise RuntimeError("link lost")


def _write(tree: ET.ElementTree, path: Path) -> Path:
    tree.write(path, encoding="utf-8", xml_declaration=True)
    return path


@pytest.mark.parametrize("extra, missing", [
    (["--scenarios", "calm,storm", "--controllers", "lqr"], "storm__lqr.json"),
    (["--controllers", OWN], f"<scenario>__{OWN}.json"),
    (["--scenarios", "storm"], "storm__<controller>.json"),
])
def test_a_case_without_baseline_is_a_one_line_error_before_any_run(tmp_path, capsys, extra, missing):
    shutil.copy(BASELINES / "calm__lqr.json", tmp_path)
    report = tmp_path / "report.xml"
    rc = main(["regress", "--baselines", str(tmp_path), "--junit-xml", str(report), *extra])
    assert rc == 2
    line = _one_error_line(capsys)  # no progress line: nothing ran
    assert f"baseline = '{tmp_path / missing}': no such file" in line and "--update" in line
    assert not report.exists()


def test_missing_or_empty_baseline_folder(tmp_path, capsys):
    assert main(["regress", "--baselines", str(tmp_path / "none")]) == 2
    assert "no such folder" in _one_error_line(capsys)
    assert main(["regress", "--baselines", str(tmp_path)]) == 2
    line = _one_error_line(capsys)
    assert "no baseline files" in line and "--update" in line
    (tmp_path / "file").write_text("")
    assert main(["regress", "--update", "--baselines", str(tmp_path / "file")]) == 2
    assert "not a folder" in _one_error_line(capsys)


def test_controller_names_pass_one_check(tmp_path):
    """--controllers and the baseline files' names go through accept_controller."""
    assert accept_controller("lqr") == "lqr"
    with pytest.raises(ConfigError, match="--controllers = 'zigzag10': expected a closed-loop controller"):
        accept_controller("zigzag10")
    assert accept_controller("ardupilot", {"ardupilot": print}) == "ardupilot"
    (tmp_path / "calm__nope.json").write_text("{}")
    with pytest.raises(ConfigError, match=r"calm__nope\.json: controller = 'nope'"):
        select_cases(tmp_path)
    with pytest.raises(ConfigError, match=r"calm__nope\.json: controller = 'nope'"):
        select_cases(tmp_path, update=True)


@pytest.mark.parametrize("where", ["no-such-folder/report.xml", "."])
def test_bad_junit_path_is_a_one_line_error_before_any_run(tmp_path, capsys, where):
    target = tmp_path / where
    rc = main(["regress", "--baselines", str(BASELINES), "--junit-xml", str(target)])
    assert rc == 2
    line = _one_error_line(capsys)
    assert line.startswith(f"odrc: error: --junit-xml = '{target}': ")
    assert not (tmp_path / "no-such-folder").exists()


def test_an_interrupted_suite_writes_the_finished_cases(tmp_path):
    """Ctrl-C: exit 130, and the JUnit file holds the cases that finished; the rest are skipped."""
    report = tmp_path / "report.xml"
    n = len(select_cases(BASELINES))
    proc = subprocess.Popen([sys.executable, "-m", "odrc", "regress", "--baselines", str(BASELINES), "--workers",
                             "1", "--junit-xml", str(report)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    seen = []
    for line in proc.stderr:
        seen.append(line)
        if "[  2/" in line:
            break
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, "".join(seen) + err
    assert "interrupted after" in err and "JUnit report" in err
    suite, cases = _testcases(report)
    assert int(suite.get("tests")) == len(cases) == n
    assert suite.get("failures") == suite.get("errors") == "0"
    skipped = [c for c in cases if c.find("skipped") is not None]
    assert 1 <= len(skipped) <= n - 2 and int(suite.get("skipped")) == len(skipped)
    assert all("interrupted" in c.find("skipped").get("message") for c in skipped)
