"""The suite run and judged: each finished case compared with its baseline file."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

from .baselines import baseline_path, load_baseline
from .judge import Row, compare
from .runs import Case, CaseResult, run_cases

#: Known failures, (scenario, controller) -> reason.  Run, reported as ``xfail`` while they
#: fail and as ``XPASS`` once they run (then delete the entry and ``--update``).
KNOWN_FAILURES: dict[tuple[str, str], str] = {}


@dataclass
class CaseReport:
    """The judgement of one case: ``outcome`` is pass, FAIL, ERROR, NO BASELINE, new, xfail or XPASS.

    ``new``: no baseline yet while updating (``--update`` writes it); not a failure.
    ``NO BASELINE``: no baseline when checking; a failure (``odrc regress`` refuses such a case
    before it runs, :func:`odrc.regress.cases.select_cases`; a file removed meanwhile ends here).
    """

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


def judge_result(result: CaseResult, baseline_dir: str | Path, updating: bool = False) -> CaseReport:
    """Compare a finished case with its baseline file (which may not exist).

    Parameters
    ----------
    result : CaseResult
        The finished run.
    baseline_dir : str or Path
        The baseline folder.
    updating : bool
        ``--update``: a missing baseline is ``new`` (about to be written), not a failure.
    """
    case = result.case
    known = KNOWN_FAILURES.get((case.scenario.name, case.controller))
    path = baseline_path(baseline_dir, case.scenario.name, case.controller)
    if result.error is not None or (result.metrics or {}).get("status") not in ("completed", None):
        msg = result.error or f"status {result.metrics.get('status')}: {result.metrics.get('message', '')}"
        if known:
            return CaseReport(case, "xfail", message=f"{known} [{msg}]", wall_s=result.wall_s)
        if result.metrics is None or not path.exists():
            return CaseReport(case, "ERROR", message=msg, wall_s=result.wall_s)
    if not path.exists():
        if known:
            return CaseReport(case, "XPASS", message=f"listed as a known failure ({known}) but ran: delete it "
                              f"from KNOWN_FAILURES and run odrc regress --update", wall_s=result.wall_s)
        if updating:
            return CaseReport(case, "new", message=f"no baseline yet; --update writes {path}", wall_s=result.wall_s,
                              result=result)
        return CaseReport(case, "NO BASELINE", message=f"{path} does not exist; write it with odrc regress --update",
                          wall_s=result.wall_s, result=result)
    rows = compare(load_baseline(path), result.metrics)
    outcome = "FAIL" if any(r.failed for r in rows) else "pass"
    msg = "" if outcome == "pass" else "worse or changed: " + ", ".join(r.metric for r in rows if r.failed)
    return CaseReport(case, outcome, rows, msg, result.wall_s)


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


def judge_results(results: Sequence[CaseResult], baseline_dir: str | Path, updating: bool = False) -> list[CaseReport]:
    """:func:`judge_result` of each result, in order; each report keeps its result."""
    reports = []
    for r in results:
        rep = judge_result(r, baseline_dir, updating)
        rep.result = r
        reports.append(rep)
    return reports


def run_regression(cases: Sequence[Case], baseline_dir: str | Path, workers: int | None = None,
                   keep_dir: str | Path | None = None,
                   on_result: Callable[[CaseResult], None] | None = None,
                   updating: bool = False) -> RegressionOutcome:
    """Run the cases and judge each against its baseline in ``baseline_dir``
    (``updating``: see :func:`judge_result`)."""
    t0 = time.monotonic()
    results = run_cases(cases, workers, keep_dir, on_result)
    return RegressionOutcome(judge_results(results, baseline_dir, updating), time.monotonic() - t0)
