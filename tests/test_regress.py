"""The regression suite: the committed baselines pass, a worsened controller fails, runs repeat
bit for bit, the judging rules, the baseline files' validation and the CLI's exit codes."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from odrc.cli import main
from odrc.errors import ConfigError
from odrc.regress.baselines import BaselineError, baseline_path, load_baseline, parse_baseline
from odrc.controllers.registry import REGISTRY
from odrc.regress.cases import select_cases
from odrc.regress.judge import DEFAULT_RULES, UNKNOWN_NUMERIC_RULE, Rule, compare, judge, rule_for
from odrc.regress.report import format_report, summary
from odrc.regress.roundoff import roundoff_sensitivity
from odrc.regress.runs import Case, run_case, run_cases
from odrc.regress.suite import run_regression
from odrc.scenario import load_scenario

BASELINES = Path(__file__).parent / "baselines"


def _failures_text(outcome) -> str:
    return "\n\n".join(format_report(r, only_changes=True) for r in outcome.reports if r.failed)


# --- the suite on main ----------------------------------------------------------------------

def test_suite_passes_on_main():
    cases = select_cases(BASELINES)
    # Every shipped scenario is in the suite, the closed-loop ones with all three controllers.
    keys = {c.key for c in cases}
    assert {"moderate__odrc", "moderate__lqr", "moderate__pid", "zigzag10__zigzag10"} <= keys
    # Baselines of external pilots (ardupilot: firmware) run only when the command line offers
    # them (tests/test_regress_ardupilot.py); odrc alone runs the rest.
    in_process = [p for p in BASELINES.glob("*__*.json") if p.stem.split("__")[1] in REGISTRY
                  and REGISTRY[p.stem.split("__")[1]].in_process]
    assert len(cases) == len(in_process) and "heading-steps__ardupilot" not in keys
    outcome = run_regression(cases, BASELINES, workers=2)
    assert outcome.exit_code == 0, _failures_text(outcome)
    # On the machine that wrote the baselines every judged value comes back identical.
    for rep in outcome.reports:
        for row in rep.rows:
            assert row.verdict in ("ok", "recorded"), (rep.case.label, row)


def test_worsened_controller_fails_naming_the_metrics():
    """R x 100 (a much lazier rudder) makes ODRC's heading error worse: the case fails on it.

    (Not LQR: R x 100 changes its heading error on moderate by about 1 %, inside the noise of
    a tolerance check; PID does not use R at all.)
    """
    cases = []
    for name, ctrl in (("moderate", "odrc"), ("heading-steps", "odrc")):
        b = load_baseline(baseline_path(BASELINES, name, ctrl))
        sc = load_scenario(name)
        lazy = sc.with_overrides({"weights": {"R": 100 * sc.R}})
        cases.append(Case(lazy, ctrl, b["seed"], b["duration_s"]))
    outcome = run_regression(cases, BASELINES, workers=2)
    assert outcome.exit_code == 1
    for rep in outcome.reports:
        assert rep.outcome == "FAIL", rep
        assert {"rms_psi_e", "iae_psi_e"} <= set(rep.offending)
        assert "rms_psi_e" in rep.message
        # Less rudder is "better" on the rudder metrics: judged one-sided, not a failure.
        rudder = next(r for r in rep.rows if r.metric == "rms_rudder")
        assert rudder.verdict == "better"
        table = format_report(rep)
        assert "WORSE" in table and "rms_psi_e" in table
    assert "rms_psi_e" in summary(outcome.reports, outcome.wall_s)


def test_cli_exit_1_names_the_worse_metric(tmp_path, capsys):
    """A baseline that claims a better heading error than the controller achieves fails the CLI."""
    shutil.copy(BASELINES / "zigzag20__zigzag20.json", tmp_path)
    shutil.copy(BASELINES / "moderate__lqr.json", tmp_path)
    path = tmp_path / "moderate__lqr.json"
    doc = json.loads(path.read_text())
    doc["metrics"]["rms_psi_e"]["value"] *= 0.9
    path.write_text(json.dumps(doc))
    rc = main(["regress", "--baselines", str(tmp_path), "--workers", "2"])
    out = capsys.readouterr().out
    assert rc == 1
    line = next(l for l in out.splitlines() if l.strip().startswith("rms_psi_e"))
    assert "WORSE" in line and "+11.1 %" in line
    assert "FAIL: moderate / lqr: rms_psi_e" in out
    assert "zigzag20 / zigzag20" in out and "1 pass" in out


# --- determinism ----------------------------------------------------------------------------

def test_runs_are_bit_for_bit_repeatable(tmp_path):
    """Same seed, same machine: identical log.csv, in this process and in a worker process."""
    sc = load_scenario("moderate")
    case = Case(sc, "odrc", seed=5, duration_s=20.0)
    a = run_case(case, tmp_path / "a")
    b = run_case(case, tmp_path / "b")
    run_cases([case, Case(sc, "lqr", 5, 5.0)], workers=2, keep_dir=tmp_path / "pool")
    log_a = (tmp_path / "a" / "log.csv").read_bytes()
    assert len(log_a.splitlines()) == 502
    assert log_a == (tmp_path / "b" / "log.csv").read_bytes()
    assert log_a == (tmp_path / "pool" / case.key / "log.csv").read_bytes()
    assert {k: v for k, v in a.metrics.items() if k not in ("wall_s", "rtf")} == \
        {k: v for k, v in b.metrics.items() if k not in ("wall_s", "rtf")}
    # A different seed is a different sea.
    c = run_case(Case(sc, "odrc", seed=6, duration_s=20.0), tmp_path / "c")
    assert c.metrics["rms_psi_e"] != a.metrics["rms_psi_e"]


def test_tolerances_are_far_above_roundoff_sensitivity():
    """A 1e-9 m/s perturbation of the initial state (millions of times a last-bit difference)
    moves every judged metric by less than a thousandth of its tolerance."""
    case = Case(load_scenario("moderate"), "lqr", seed=3, duration_s=20.0)
    sens = roundoff_sensitivity(case, 1e-9)
    assert {"rms_psi_e", "J", "rms_rudder"} <= set(sens)
    for k, (value, change) in sens.items():
        rule = DEFAULT_RULES.get(k, UNKNOWN_NUMERIC_RULE)
        assert change <= 1e-3 * rule.tolerance(value), (k, value, change, rule)
    assert sens["rms_psi_e"][1] > 0  # the perturbation did reach the metrics


# --- judging --------------------------------------------------------------------------------

LOWER = Rule("lower", rel_tol=0.01, abs_tol=0.0)


@pytest.mark.parametrize("base, now, verdict", [
    (1.0, 1.0, "ok"), (1.0, 1.005, "ok"), (1.0, 1.02, "WORSE"), (1.0, 0.5, "better"), (1.0, 0.995, "ok"),
    (0.0, 0.0, "ok"), (2.0, None, "WORSE"), (None, 2.0, "better"), (None, None, "ok"),
])
def test_lower_is_better_fails_only_when_worse(base, now, verdict):
    assert judge("m", base, now, LOWER).verdict == verdict


def test_higher_equal_and_record_rules():
    higher = Rule("higher", rel_tol=0.01)
    assert judge("m", 1.0, 0.9, higher).verdict == "WORSE"
    assert judge("m", 1.0, 1.5, higher).verdict == "better"
    equal = Rule("equal", abs_tol=0.1)
    assert judge("m", 1.0, 1.05, equal).verdict == "ok"
    assert judge("m", 1.0, 0.8, equal).verdict == "CHANGED"
    assert judge("m", "completed", "diverged", Rule("equal")).verdict == "CHANGED"
    assert judge("wall_s", 1.0, 100.0, Rule("record")).verdict == "recorded"
    row = judge("m", 2.0, 2.5, LOWER)
    assert row.change == "+25 %" and row.failed


def test_compare_reports_new_and_missing_metrics():
    base = {"metrics": {"a": {"value": 1.0, "direction": "lower", "rel_tol": 0.0, "abs_tol": 0.0},
                        "gone": {"value": 1.0, "direction": "equal"},
                        "wall_s": {"value": 1.0, "direction": "record"}}}
    rows = {r.metric: r for r in compare(base, {"a": 1.0, "b": 3.0})}
    assert rows["a"].verdict == "ok"
    assert rows["b"].verdict == "new" and not rows["b"].failed
    assert rows["gone"].verdict == "MISSING" and rows["gone"].failed
    assert rows["wall_s"].verdict == "recorded"


def test_manoeuvre_metrics_are_two_sided():
    """A zig-zag characterises the hull: a smaller overshoot is a change, not an improvement."""
    b = load_baseline(BASELINES / "zigzag10__zigzag10.json")
    assert b["metrics"]["max_abs_psi_e"]["direction"] == "equal"
    assert rule_for("rms_psi_e", 1.0, "lqr").direction == "lower"
    assert rule_for("wall_s", 1.0, "zigzag10").direction == "record"


def test_machine_dependent_metrics_are_recorded_not_judged():
    for path in BASELINES.glob("*.json"):
        m = load_baseline(path)["metrics"]
        for key in ("wall_s", "rtf"):
            assert m[key]["direction"] == "record", (path.name, key)
        # every case's heading is judged, the firmwares' too (their runs repeat to the bit)
        assert m["rms_psi_e"]["direction"] in ("lower", "equal"), path.name
        if path.name.endswith(("__px4.json", "__ardupilot.json")):
            for key in ("J", "rms_psi_e", "max_abs_psi_e", "rms_rudder"):
                assert m[key]["rel_tol"] <= 1e-3, (path.name, key)
            assert m["lockstep_faults"]["direction"] == "lower" and m["lockstep_faults"]["value"] == 0, path.name


# --- baseline files and the CLI's input errors -----------------------------------------------

def _doc(**metric):
    return {"format": 1, "scenario": "s", "controller": "lqr", "seed": 1, "duration_s": 10.0,
            "metrics": {"rms_psi_e": {"value": 0.1, "direction": "lower", "rel_tol": 0.001, "abs_tol": 0.0, **metric}}}


@pytest.mark.parametrize("change, field", [
    ({"direction": "smaller"}, "metrics.rms_psi_e.direction"),
    ({"rel_tol": -1}, "metrics.rms_psi_e.rel_tol"),
    ({"abs_tol": "x"}, "metrics.rms_psi_e.abs_tol"),
    ({"tolerance": 1}, "metrics.rms_psi_e.tolerance"),
])
def test_bad_baseline_names_the_field(change, field):
    with pytest.raises(BaselineError, match=field.replace(".", r"\.")):
        parse_baseline(_doc(**change), "f.json")


def test_bad_baseline_top_level_fields():
    doc = _doc()
    del doc["seed"]
    with pytest.raises(BaselineError, match="f.json: seed: missing"):
        parse_baseline(doc, "f.json")
    with pytest.raises(BaselineError, match="duration_s"):
        parse_baseline({**_doc(), "duration_s": -1}, "f.json")
    assert isinstance(BaselineError("x"), ConfigError)


@pytest.mark.parametrize("argv, field", [
    (["--controllers", "odrc,nope"], "--controllers"),
    (["--controllers", "zigzag10"], "--controllers"),
    (["--scenarios", "no-such-scenario"], "no-such-scenario"),
    (["--baselines", "/nonexistent/baselines"], "--baselines"),
    (["--workers", "0"], "--workers"),
])
def test_cli_bad_input_exits_2_with_one_line(argv, field, capsys):
    rc = main(["regress", *argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1 and err[0].startswith("odrc: error:") and field in err[0]


def test_cli_corrupt_baseline_exits_2(tmp_path, capsys):
    (tmp_path / "moderate__lqr.json").write_text(json.dumps(_doc(direction="down")))
    assert main(["regress", "--baselines", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert "metrics.rms_psi_e.direction = 'down'" in err and "\n" not in err


def test_update_writes_keeps_rules_and_shows_the_diff(tmp_path, capsys):
    argv = ["regress", "--update", "--scenarios", "zigzag20", "--baselines", str(tmp_path), "--workers", "1"]
    assert main(argv) == 0
    path = tmp_path / "zigzag20__zigzag20.json"
    assert "written" in capsys.readouterr().out
    fresh = path.read_text()
    assert load_baseline(path)["duration_s"] == 60.0
    # A hand-set tolerance survives an update; a stale value is rewritten and shown as a diff.
    doc = json.loads(fresh)
    doc["metrics"]["rms_psi_e"]["rel_tol"] = 0.05
    stale = doc["metrics"]["J"]["value"]
    doc["metrics"]["J"]["value"] = 123.0
    path.write_text(json.dumps(doc, indent=2, sort_keys=True) + "\n")
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "rewritten" in out and '-      "value": 123.0' in out and f'+      "value": {stale!r}' in out
    new = load_baseline(path)
    assert new["metrics"]["rms_psi_e"]["rel_tol"] == 0.05 and new["metrics"]["J"]["value"] == stale
    # Nothing judged changed: the file is left alone (no churn from wall-clock values).
    before = path.read_text()
    assert main(argv) == 0
    assert "unchanged" in capsys.readouterr().out and path.read_text() == before
    # And the suite passes against what it wrote.
    assert main(["regress", "--baselines", str(tmp_path)]) == 0
