"""Yaw-tracking regression suite: scenario x controller runs compared with committed baselines.

A *case* is one scenario run with one controller, a fixed seed and a fixed duration.  Its
*baseline* is a JSON file ``<scenario>__<controller>.json`` (in ``tests/baselines/``) that
holds, for every metric of the run's ``metrics.json``, the value and how it is judged:

``direction``
    ``"lower"``: lower is better, the case fails only when the metric got *worse* (higher)
    beyond its tolerance; ``"higher"``: the reverse; ``"equal"``: any change beyond the
    tolerance fails (counts, durations, identity fields, open-loop manoeuvres);
    ``"record"``: stored and printed, never judged (wall-clock time, real-time factor).
``rel_tol``, ``abs_tol``
    A change is within tolerance when ``|now - baseline| <= abs_tol + rel_tol |baseline|``.

Runs are bit-for-bit repeatable for a seed on one machine, so on the machine that wrote the
baselines every judged metric comes back *equal*; the tolerances only absorb what differs
between machines (BLAS, libm, MuJoCo build; see the README's regression section).

Example file (abridged)::

    {"format": 1, "scenario": "moderate", "controller": "lqr", "seed": 11, "duration_s": 60.0,
     "metrics": {"rms_psi_e": {"value": 0.2157, "direction": "lower",
                               "rel_tol": 0.001, "abs_tol": 1e-06}, ...}}

The per-run function is :func:`run_case`; :func:`run_cases` runs many in parallel processes;
:func:`compare` judges one case against its baseline.
"""

from __future__ import annotations

import difflib
import json
import math
import os
import platform
import tempfile
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

from .errors import ConfigError
from .scenario import Scenario, load_scenario, shipped_scenarios

#: Version of the baseline file layout.
BASELINE_FORMAT = 1
#: Closed-loop controllers of the suite when none are asked for.
DEFAULT_CONTROLLERS: tuple[str, ...] = ("odrc", "lqr", "pid")
#: Open-loop manoeuvres: a scenario whose ``run.controller`` is one of these is run with it
#: alone (a zig-zag characterises the hull, not a heading controller).
MANOEUVRES: tuple[str, ...] = ("step", "zigzag", "zigzag10", "zigzag20")
#: Seed and simulated time of a case that has no baseline yet (s).  Short runs keep the
#: suite affordable; a baseline keeps the seed and duration it was written with.
DEFAULT_SEED = 11
DEFAULT_DURATION_S = 60.0
#: Cases that need longer: heading-steps changes heading at 10 s and 50 s.
DURATION_S: dict[str, float] = {"heading-steps": 90.0}
#: Known failures, (scenario, controller) -> reason.  Run, reported as ``xfail`` while they
#: fail and as ``XPASS`` once they run (then delete the entry and ``--update``).
KNOWN_FAILURES: dict[tuple[str, str], str] = {}
DIRECTIONS: tuple[str, ...] = ("lower", "higher", "equal", "record")
#: Verdicts that make a case fail.
FAILING = ("WORSE", "CHANGED", "MISSING", "ERROR")


@dataclass(frozen=True)
class Rule:
    """How one metric is judged: its direction and tolerance (see the module docstring)."""

    direction: str
    rel_tol: float = 0.0
    abs_tol: float = 0.0

    def tolerance(self, baseline: float) -> float:
        return self.abs_tol + self.rel_tol * abs(baseline)


#: Tracking metrics depend continuously on round-off: 0.1 % covers machine differences by a
#: wide margin (see :func:`roundoff_sensitivity`) and is far below any change a controller
#: developer makes on purpose.  Counts and sampled quantities get one sample or so of slack.
_TRACK = Rule("lower", rel_tol=1e-3, abs_tol=1e-6)
DEFAULT_RULES: dict[str, Rule] = {
    "J": _TRACK, "rms_psi_e": _TRACK, "max_abs_psi_e": _TRACK, "iae_psi_e": _TRACK,
    "rms_rudder": _TRACK, "rms_rudder_rate": _TRACK,
    "saturated_fraction": Rule("lower", abs_tol=2e-3),
    # The last exit from a 2 deg band moves by whole crossings under small changes.
    "settling_time_s": Rule("lower", rel_tol=0.02, abs_tol=1.0),
    "controller_safeguard_events": Rule("lower"),
    "controller_replans": Rule("equal"),
    "sim_s": Rule("equal", rel_tol=1e-9), "steps": Rule("equal"), "rows": Rule("equal"),
    "control_dt_s": Rule("equal", rel_tol=1e-12), "physics_dt_s": Rule("equal", rel_tol=1e-12),
    "status": Rule("equal"), "message": Rule("equal"), "scenario": Rule("equal"),
    "controller": Rule("equal"), "seed": Rule("equal"),
    # Machine-dependent: recorded, never judged.
    "wall_s": Rule("record"), "rtf": Rule("record"), "controller_wall_s_mean": Rule("record"),
}
#: A numeric metric nobody has classified yet is judged two-sided, like a tracking metric.
UNKNOWN_NUMERIC_RULE = Rule("equal", rel_tol=1e-3, abs_tol=1e-6)


class BaselineError(ConfigError):
    """A baseline file is missing a field or holds a value outside what is accepted."""


# --- cases ----------------------------------------------------------------------------------

@dataclass(frozen=True)
class Case:
    """One run of the suite: a scenario (already loaded), a controller, a seed and a duration."""

    scenario: Scenario
    controller: str
    seed: int = DEFAULT_SEED
    duration_s: float = DEFAULT_DURATION_S

    @property
    def key(self) -> str:
        return f"{self.scenario.name}__{self.controller}"

    @property
    def label(self) -> str:
        return f"{self.scenario.name} / {self.controller}"


@dataclass
class CaseResult:
    """What :func:`run_case` returns: the metrics, or the error that stopped the run."""

    case: Case
    metrics: dict | None
    error: str | None = None
    wall_s: float = 0.0


def run_case(case: Case, out_dir: str | Path | None = None) -> CaseResult:
    """Run one case headless (no figures) and return its metrics.

    Exceptions of the run are caught and returned as ``error`` (one line), so that one broken
    case does not stop the others.  ``out_dir`` keeps the run's files; default a temporary
    folder that is removed.
    """
    from .runner import run_scenario

    t0 = time.monotonic()
    try:
        if out_dir is None:
            with tempfile.TemporaryDirectory(prefix="odrc-regress-") as tmp:
                res = run_scenario(case.scenario, controller=case.controller, duration_s=case.duration_s,
                                   seed=case.seed, out_dir=tmp, plots=False, progress=False)
        else:
            res = run_scenario(case.scenario, controller=case.controller, duration_s=case.duration_s,
                               seed=case.seed, out_dir=out_dir, plots=False, progress=False)
    except Exception as exc:  # noqa: BLE001 - reported per case, the suite goes on
        last = traceback.extract_tb(exc.__traceback__)[-1]
        where = f" ({Path(last.filename).name}:{last.lineno})"
        return CaseResult(case, None, f"{type(exc).__name__}: {exc}{where}", time.monotonic() - t0)
    return CaseResult(case, dict(res.metrics), None, time.monotonic() - t0)


def _run_case_kept(args: tuple[Case, str | None]) -> CaseResult:
    case, keep = args
    return run_case(case, None if keep is None else Path(keep) / case.key)


def run_cases(cases: Sequence[Case], workers: int | None = None, keep_dir: str | Path | None = None,
              on_result=None) -> list[CaseResult]:
    """Run the cases, ``workers`` at a time in separate processes (1: in this process).

    Results come back in the order of ``cases``.  ``on_result(result)`` is called as each
    finishes (for progress).
    """
    workers = min(len(cases), default_workers() if workers is None else workers) or 1
    keep = None if keep_dir is None else str(keep_dir)
    results: dict[int, CaseResult] = {}
    if workers == 1:
        for i, case in enumerate(cases):
            results[i] = _run_case_kept((case, keep))
            if on_result:
                on_result(results[i])
    else:
        from concurrent.futures import as_completed

        from .sweep.local import process_pool

        with process_pool(workers) as pool:
            futures = {pool.submit(_run_case_kept, (case, keep)): i for i, case in enumerate(cases)}
            for fut in as_completed(futures):
                results[futures[fut]] = fut.result()
                if on_result:
                    on_result(results[futures[fut]])
    return [results[i] for i in range(len(cases))]


def default_workers() -> int:
    """Worker processes by default: the CPUs this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


# --- selecting the suite ------------------------------------------------------------------

def parse_list(option: str, text: str, accepted: Iterable[str] | None = None) -> list[str]:
    """A comma-separated option value as a list; each item checked against ``accepted``."""
    items = [s.strip() for s in str(text).split(",") if s.strip()]
    if not items:
        raise ConfigError(f"{option} = {text!r}: expected a comma-separated list of names")
    if accepted is not None:
        accepted = tuple(accepted)
        for item in items:
            if item not in accepted:
                raise ConfigError(f"{option} = {text!r}: {item!r} is not accepted; expected names from "
                                  f"{', '.join(accepted)}")
    return items


def baseline_path(baseline_dir: str | Path, scenario: str, controller: str) -> Path:
    return Path(baseline_dir) / f"{scenario}__{controller}.json"


def select_cases(baseline_dir: str | Path, scenarios: Sequence[str] | None = None,
                 controllers: Sequence[str] | None = None, all_shipped: bool = False) -> list[Case]:
    """The cases to run.

    Without ``scenarios``: the cases that have a baseline in ``baseline_dir`` (the committed
    suite), or every shipped scenario when ``all_shipped`` (used by ``--update``).  Each
    scenario runs with each of ``controllers`` (default :data:`DEFAULT_CONTROLLERS`), except
    a manoeuvre scenario (``run.controller`` in :data:`MANOEUVRES`), which runs with its own
    manoeuvre alone.  A case with a baseline takes its seed and duration from it.
    """
    from .controllers import CONTROLLER_NAMES

    wanted = tuple(controllers) if controllers else DEFAULT_CONTROLLERS
    for c in wanted:
        if c not in CONTROLLER_NAMES or c in MANOEUVRES:
            raise ConfigError(f"--controllers: {c!r} is not a closed-loop controller; expected names from "
                              f"{', '.join(n for n in CONTROLLER_NAMES if n not in MANOEUVRES)}")
    existing = {p.stem: p for p in sorted(Path(baseline_dir).glob("*__*.json"))} if Path(baseline_dir).is_dir() else {}
    if scenarios:
        names = list(scenarios)
    elif all_shipped:
        names = list(shipped_scenarios())
    else:
        names = sorted({k.split("__")[0] for k in existing})
    cases = []
    for name in names:
        sc = load_scenario(name)
        run_ctrl = sc.sections["run"]["controller"]
        ctrls = (run_ctrl,) if run_ctrl in MANOEUVRES else wanted
        for c in ctrls:
            key = f"{sc.name}__{c}"
            if not scenarios and not all_shipped and key not in existing:
                continue
            seed, duration = DEFAULT_SEED, DURATION_S.get(sc.name, min(DEFAULT_DURATION_S, sc.sections["run"]["duration_s"]))
            if key in existing:
                b = load_baseline(existing[key])
                seed, duration = b["seed"], b["duration_s"]
            cases.append(Case(sc, c, seed, duration))
    return cases


# --- baseline files -------------------------------------------------------------------------

def _check_number(where: str, v: Any, nonneg: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or (nonneg and v < 0):
        raise BaselineError(f"{where} = {v!r}: expected a finite number" + (" >= 0" if nonneg else ""))
    return float(v)


def parse_baseline(data: Any, source: str = "baseline") -> dict:
    """Validate a parsed baseline document; every error names the file and the field."""
    if not isinstance(data, dict):
        raise BaselineError(f"{source}: expected a JSON object, got {type(data).__name__}")
    for key, kind in (("format", int), ("scenario", str), ("controller", str), ("seed", int),
                      ("duration_s", (int, float)), ("metrics", dict)):
        if key not in data:
            raise BaselineError(f"{source}: {key}: missing")
        if isinstance(data[key], bool) or not isinstance(data[key], kind):
            raise BaselineError(f"{source}: {key} = {data[key]!r}: expected {getattr(kind, '__name__', 'a number')}")
    if data["format"] != BASELINE_FORMAT:
        raise BaselineError(f"{source}: format = {data['format']!r}: expected {BASELINE_FORMAT}")
    if not data["duration_s"] > 0:
        raise BaselineError(f"{source}: duration_s = {data['duration_s']!r}: expected a number of seconds > 0")
    for name, entry in data["metrics"].items():
        where = f"{source}: metrics.{name}"
        if not isinstance(entry, dict) or "value" not in entry:
            raise BaselineError(f"{where} = {entry!r}: expected an object with value, direction, rel_tol, abs_tol")
        unknown = sorted(set(entry) - {"value", "direction", "rel_tol", "abs_tol"})
        if unknown:
            raise BaselineError(f"{where}.{unknown[0]}: unknown key; accepted keys are value, direction, "
                                f"rel_tol, abs_tol")
        d = entry.get("direction", "equal")
        if d not in DIRECTIONS:
            raise BaselineError(f"{where}.direction = {d!r}: expected one of {', '.join(DIRECTIONS)}")
        for tol in ("rel_tol", "abs_tol"):
            _check_number(f"{where}.{tol}", entry.get(tol, 0.0), nonneg=True)
        v = entry["value"]
        if v is not None and not isinstance(v, (int, float, str)):
            raise BaselineError(f"{where}.value = {v!r}: expected a number, a string or null")
    return data


def load_baseline(path: str | Path) -> dict:
    """Read and validate one baseline file (:class:`BaselineError` on any problem)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise BaselineError(f"{path}: cannot read the file ({exc.strerror})") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise BaselineError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
    return parse_baseline(data, str(path))


def rule_for(name: str, value: Any, controller: str) -> Rule:
    """The default rule of a metric; every judged metric of a manoeuvre is two-sided."""
    rule = DEFAULT_RULES.get(name)
    if rule is None:
        rule = UNKNOWN_NUMERIC_RULE if isinstance(value, (int, float)) and not isinstance(value, bool) \
            else Rule("equal")
    if controller in MANOEUVRES and rule.direction in ("lower", "higher"):
        rule = Rule("equal", rule.rel_tol, rule.abs_tol)
    return rule


def make_baseline(case: Case, metrics: dict, previous: dict | None = None) -> dict:
    """A baseline document from a run's metrics; rules kept from ``previous`` where it had them."""
    import mujoco
    import numpy
    import scipy

    old = (previous or {}).get("metrics", {})
    entries = {}
    for name in sorted(metrics):
        value = metrics[name]
        if name in old:
            rule = Rule(old[name].get("direction", "equal"), old[name].get("rel_tol", 0.0), old[name].get("abs_tol", 0.0))
        else:
            rule = rule_for(name, value, case.controller)
        entries[name] = {"value": value, "direction": rule.direction, "rel_tol": rule.rel_tol, "abs_tol": rule.abs_tol}
    return {"format": BASELINE_FORMAT, "scenario": case.scenario.name, "controller": case.controller,
            "seed": case.seed, "duration_s": case.duration_s,
            "written_with": {"python": platform.python_version(), "numpy": numpy.__version__,
                             "scipy": scipy.__version__, "mujoco": mujoco.__version__,
                             "machine": platform.machine(), "system": platform.system()},
            "metrics": entries}


def baseline_text(doc: dict) -> str:
    return json.dumps(doc, indent=2, sort_keys=True) + "\n"


# --- judging ------------------------------------------------------------------------------

@dataclass(frozen=True)
class Row:
    """One line of the table: metric, baseline value, value now, change and verdict."""

    metric: str
    baseline: Any
    now: Any
    change: str
    verdict: str
    rule: Rule | None = None

    @property
    def failed(self) -> bool:
        return self.verdict in FAILING


def _is_num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def judge(name: str, base: Any, now: Any, rule: Rule) -> Row:
    """Judge one metric.  ``None`` is a NaN of metrics.json (e.g. a settling time never reached)."""
    if not _is_num(base) or not _is_num(now):
        change = "" if base == now else "changed"
        if rule.direction == "record":
            verdict = "recorded"
        elif base == now:
            verdict = "ok"
        elif rule.direction in ("lower", "higher") and (base is None) != (now is None) \
                and (_is_num(base) or _is_num(now)):
            # A NaN metric is the worst value: a settling time that was reached and is now
            # missing got worse; one that is now reached got better.
            worse = now is None if rule.direction == "lower" else base is None
            verdict = "WORSE" if worse else "better"
        else:
            verdict = "CHANGED"
        return Row(name, base, now, change, verdict, rule)
    diff = float(now) - float(base)
    change = f"{100 * diff / abs(base):+.3g} %" if base != 0 else f"{diff:+.3g}"
    if diff == 0:
        change = "0"
    if rule.direction == "record":
        return Row(name, base, now, change, "recorded", rule)
    within = abs(diff) <= rule.tolerance(float(base))
    if rule.direction == "equal":
        verdict = "ok" if within else "CHANGED"
    else:
        worse = diff > 0 if rule.direction == "lower" else diff < 0
        verdict = "ok" if within or diff == 0 else ("WORSE" if worse else "better")
    return Row(name, base, now, change, verdict, rule)


def compare(baseline: dict, metrics: dict) -> list[Row]:
    """Every metric of ``baseline`` and of ``metrics`` judged: one :class:`Row` each."""
    rows = []
    bm = baseline["metrics"]
    for name in sorted(set(bm) | set(metrics)):
        if name not in bm:
            rows.append(Row(name, None, metrics[name], "", "new"))
            continue
        e = bm[name]
        rule = Rule(e.get("direction", "equal"), e.get("rel_tol", 0.0), e.get("abs_tol", 0.0))
        if name not in metrics:
            rows.append(Row(name, e["value"], None, "", "recorded" if rule.direction == "record" else "MISSING", rule))
            continue
        rows.append(judge(name, e["value"], metrics[name], rule))
    return rows


@dataclass
class CaseReport:
    """The judgement of one case: ``outcome`` is pass, FAIL, ERROR, NO BASELINE, xfail or XPASS."""

    case: Case
    outcome: str
    rows: list[Row] = field(default_factory=list)
    message: str = ""
    wall_s: float = 0.0
    result: CaseResult | None = None

    @property
    def failed(self) -> bool:
        return self.outcome in ("FAIL", "ERROR", "NO BASELINE")

    @property
    def offending(self) -> list[str]:
        return [r.metric for r in self.rows if r.failed]


def judge_result(result: CaseResult, baseline_dir: str | Path) -> CaseReport:
    """Compare a finished case with its baseline file (which may not exist)."""
    case = result.case
    known = KNOWN_FAILURES.get((case.scenario.name, case.controller))
    path = baseline_path(baseline_dir, case.scenario.name, case.controller)
    if result.error is not None or (result.metrics or {}).get("status") not in ("completed", None):
        msg = result.error or f"status {result.metrics.get('status')}: {result.metrics.get('message', '')}"
        if known:
            return CaseReport(case, "xfail", message=f"{known} [{msg}]", wall_s=result.wall_s)
        if result.metrics is None:
            return CaseReport(case, "ERROR", message=msg, wall_s=result.wall_s)
    if not path.exists():
        if known:
            return CaseReport(case, "XPASS", message=f"listed as a known failure ({known}) but ran: delete it "
                              f"from KNOWN_FAILURES and run odrc regress --update", wall_s=result.wall_s)
        return CaseReport(case, "NO BASELINE", message=f"{path} does not exist; write it with odrc regress --update",
                          wall_s=result.wall_s)
    rows = compare(load_baseline(path), result.metrics)
    outcome = "FAIL" if any(r.failed for r in rows) else "pass"
    msg = "" if outcome == "pass" else "worse or changed: " + ", ".join(r.metric for r in rows if r.failed)
    return CaseReport(case, outcome, rows, msg, result.wall_s)


def update_baseline(result: CaseResult, baseline_dir: str | Path) -> tuple[str, str]:
    """Write the case's baseline from its result; returns (what happened, unified diff).

    Rules (direction, tolerances) already in the file are kept.  A file whose judged values
    are all unchanged is not rewritten (only machine-dependent values would differ).
    """
    case = result.case
    if result.metrics is None:
        return "not written (the run failed)", ""
    path = baseline_path(baseline_dir, case.scenario.name, case.controller)
    old_text = path.read_text(encoding="utf-8") if path.exists() else ""
    previous = load_baseline(path) if path.exists() else None
    doc = make_baseline(case, result.metrics, previous)
    if previous is not None:
        same = all(r.verdict in ("ok", "recorded") and (r.verdict == "recorded" or r.baseline == r.now)
                   for r in compare(previous, result.metrics))
        if same and previous["seed"] == case.seed and previous["duration_s"] == case.duration_s:
            return "unchanged", ""
    new_text = baseline_text(doc)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(new_text, encoding="utf-8")
    tmp.replace(path)
    if not old_text:
        return f"written ({len(doc['metrics'])} metrics)", ""
    diff = "".join(difflib.unified_diff(old_text.splitlines(keepends=True), new_text.splitlines(keepends=True),
                                        fromfile=f"{path} (before)", tofile=f"{path} (now)"))
    return "rewritten", diff


# --- the table ----------------------------------------------------------------------------

def _fmt(v: Any) -> str:
    if v is None:
        return "null"
    if _is_num(v):
        return f"{v:.6g}"
    s = str(v)
    return s if len(s) <= 14 else s[:13] + "…"


def format_report(rep: CaseReport, only_changes: bool = False) -> str:
    """The table of one case: metric, baseline, now, change, verdict (values in SI / rad)."""
    c = rep.case
    head = f"{c.label}  (seed {c.seed}, {c.duration_s:g} s, {rep.wall_s:.1f} s wall): {rep.outcome}"
    lines = [head + (f" - {rep.message}" if rep.message else "")]
    rows = [r for r in rep.rows if not only_changes or r.verdict not in ("ok", "recorded")]
    if rows:
        lines.append(f"  {'metric':<28} {'baseline':>14} {'now':>14} {'change':>10}  verdict")
        for r in rows:
            tol = ""
            if r.failed and r.rule is not None and r.verdict != "MISSING":
                tol = f" (tolerance {r.rule.abs_tol:g} + {r.rule.rel_tol:g} x |baseline|, {r.rule.direction})"
            lines.append(f"  {r.metric:<28} {_fmt(r.baseline):>14} {_fmt(r.now):>14} {r.change:>10}  {r.verdict}{tol}")
    return "\n".join(lines)


def summary(reports: Sequence[CaseReport], wall_s: float) -> str:
    n = len(reports)
    by = {}
    for r in reports:
        by.setdefault(r.outcome, []).append(r)
    parts = [f"{len(v)} {k}" for k, v in sorted(by.items())]
    lines = [f"{n} cases in {wall_s:.1f} s: " + ", ".join(parts)]
    for r in reports:
        if r.failed:
            lines.append(f"  {r.outcome}: {r.case.label}" + (f": {', '.join(r.offending)}" if r.offending else
                                                            f": {r.message}"))
    return "\n".join(lines)


@dataclass
class RegressionOutcome:
    reports: list[CaseReport]
    wall_s: float

    @property
    def failed(self) -> list[CaseReport]:
        return [r for r in self.reports if r.failed]

    @property
    def exit_code(self) -> int:
        return 1 if self.failed else 0


def run_regression(cases: Sequence[Case], baseline_dir: str | Path, workers: int | None = None,
                   keep_dir: str | Path | None = None, on_result=None) -> RegressionOutcome:
    """Run the cases and judge each against its baseline in ``baseline_dir``."""
    t0 = time.monotonic()
    results = run_cases(cases, workers, keep_dir, on_result)
    reports = []
    for r in results:
        rep = judge_result(r, baseline_dir)
        rep.result = r
        reports.append(rep)
    return RegressionOutcome(reports, time.monotonic() - t0)


def with_overrides(sc: Scenario, overrides: dict[str, dict[str, Any]]) -> Scenario:
    """``sc.with_overrides(overrides)``, also for a scenario with ``reference.steps``.

    :meth:`Scenario.with_overrides` revalidates the steps it stored as tuples and refuses
    them (the check expects TOML lists); passing them back as lists works around it.
    """
    steps = sc.sections["reference"]["steps"]
    if steps is not None and "steps" not in overrides.get("reference", {}):
        overrides = {**overrides, "reference": {**overrides.get("reference", {}), "steps": [list(p) for p in steps]}}
    return sc.with_overrides(overrides)


def roundoff_sensitivity(case: Case, perturbation: float = 1e-9) -> dict[str, tuple[float, float]]:
    """How far each judged float metric moves when the initial sway is perturbed.

    A stand-in for what differs between machines: a perturbation of ``perturbation`` m/s is
    far larger than a last-bit difference of BLAS, libm or MuJoCo, and the closed loop
    carries it to the metrics.  Returns ``{metric: (value, |change|)}``; the tolerances of
    :data:`DEFAULT_RULES` must be far above the changes.
    """
    a = run_case(case)
    sway = case.scenario.sections["initial"]["sway_m_s"]
    b = run_case(Case(with_overrides(case.scenario, {"initial": {"sway_m_s": sway + perturbation}}),
                      case.controller, case.seed, case.duration_s))
    if a.metrics is None or b.metrics is None:
        raise RuntimeError(a.error or b.error)
    out = {}
    for k, v in a.metrics.items():
        w = b.metrics.get(k)
        if isinstance(v, float) and _is_num(w) and DEFAULT_RULES.get(k, UNKNOWN_NUMERIC_RULE).direction != "record":
            out[k] = (v, abs(w - v))
    return out
