"""The JUnit XML report of a regression run (``odrc regress --junit-xml FILE``).

The format the test reporters of Jenkins, GitLab CI and GitHub Actions read::

    <testsuites name="odrc regress" tests="3" failures="1" errors="0" skipped="0" time="4.2">
      <testsuite name="odrc.regress" tests="3" failures="1" errors="0" skipped="0" time="4.2" ...>
        <properties><property name="baselines" value="tests/baselines"/> ...</properties>
        <testcase classname="odrc.regress.moderate" name="lqr" time="0.215">
          <failure type="WORSE" message="rms_psi_e WORSE: baseline 0.2157, now 0.2397 (+11.1 %), ...">...</failure>
          <system-out>the case's table, as odrc regress prints it</system-out>
        </testcase>
        ...

One ``<testcase>`` per case (scenario x controller): ``classname`` ``odrc.regress.<scenario>``,
``name`` the controller, ``time`` the wall seconds of the run.  Inside it:

* nothing: the case passed (also ``new`` under ``--update``, and ``XPASS``, which the
  ``<system-out>`` explains);
* one ``<failure>`` per metric out of tolerance (verdict ``WORSE``, ``CHANGED`` or
  ``MISSING``), whose ``type`` is the verdict and whose message names the metric, the baseline
  value, the new value and the tolerance;
* one ``<failure type="NoBaseline">`` for a case without a baseline (the command line refuses
  such a case before it runs; this is for a file removed meanwhile);
* one ``<error>`` when the run did not complete (an exception, or status ``diverged``): its
  ``type`` is ``error`` or the status;
* ``<skipped>``: a known failure (``xfail``), or a case not run because the suite was
  interrupted.

The counts ``tests``, ``failures``, ``errors`` and ``skipped`` count test cases (a case with
three ``<failure>`` elements counts once), as JUnit's own reports do.
"""

from __future__ import annotations

import datetime
import os
import platform
import re
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any, Sequence

from ..errors import ConfigError
from .baselines import baseline_path
from .judge import Row, is_number
from .report import format_report
from .runs import Case
from .suite import CaseReport

#: ``classname`` of a case is this prefix and the scenario's name.
CLASS_PREFIX = "odrc.regress"
#: Characters XML 1.0 does not allow (an exception's message might carry one).
_NOT_XML = re.compile("[^\t\n\r\x20-\ud7ff\ue000-\ufffd\U00010000-\U0010ffff]")


def _clean(text: str) -> str:
    return _NOT_XML.sub("?", text)


def check_junit_path(path: str | Path, option: str = "--junit-xml") -> Path:
    """``path`` if a report can be written there; else a one-line :class:`ConfigError`.

    Checked before any run starts: the folder must exist and be writable, and ``path`` must
    not be a folder.
    """
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    if p.is_dir():
        raise ConfigError(f"{option} = {str(path)!r}: is a folder; expected the path of a file to write")
    if not parent.is_dir():
        raise ConfigError(f"{option} = {str(path)!r}: folder {str(parent)!r} does not exist; expected a file "
                          f"in an existing folder")
    if not os.access(parent, os.W_OK | os.X_OK) or (p.exists() and not os.access(p, os.W_OK)):
        raise ConfigError(f"{option} = {str(path)!r}: not writable; expected a file odrc may write")
    return p


def _value(v: Any) -> str:
    """A metric value in full: numbers as Python writes them (they round-trip), None as null."""
    if v is None:
        return "null"
    if is_number(v):
        return repr(v)
    return repr(str(v))


def _tolerance(row: Row) -> str:
    rule = row.rule
    if rule is None:
        return "none"
    how = {"lower": "lower is better", "higher": "higher is better", "equal": "two-sided",
           "record": "recorded"}.get(rule.direction, rule.direction)
    if is_number(row.baseline) and (rule.abs_tol or rule.rel_tol):
        return (f"{rule.tolerance(float(row.baseline)):.6g} (= {rule.abs_tol:g} + {rule.rel_tol:g} x |baseline|, "
                f"{how})")
    if rule.abs_tol or rule.rel_tol:
        return f"{rule.abs_tol:g} + {rule.rel_tol:g} x |baseline| ({how})"
    return f"0, exact ({how})"


def failure_message(row: Row) -> str:
    """One line for a metric out of tolerance: metric, verdict, baseline, now, change, tolerance."""
    now = "missing" if row.verdict == "MISSING" else _value(row.now)
    change = f" ({row.change})" if row.change and row.change not in ("", "changed") else ""
    return (f"{row.metric} {row.verdict}: baseline {_value(row.baseline)}, now {now}{change}, "
            f"tolerance {_tolerance(row)}")


def _failure_text(row: Row, path: Path) -> str:
    rule = row.rule
    lines = [f"metric:    {row.metric}", f"verdict:   {row.verdict}", f"baseline:  {_value(row.baseline)}",
             f"now:       {'missing' if row.verdict == 'MISSING' else _value(row.now)}",
             f"change:    {row.change or '-'}", f"tolerance: {_tolerance(row)}"]
    if rule is not None:
        lines.append(f"rule:      direction {rule.direction}, rel_tol {rule.rel_tol!r}, abs_tol {rule.abs_tol!r}")
    lines.append(f"baseline file: {path}")
    return "\n".join(lines) + "\n"


def _status(rep: CaseReport) -> str | None:
    metrics = rep.result.metrics if rep.result is not None else None
    return None if metrics is None else metrics.get("status")


def _testcase(rep: CaseReport, baseline_dir: Path) -> tuple[ET.Element, str]:
    """The ``<testcase>`` of one judged case and its kind: pass, failure, error or skipped."""
    c = rep.case
    tc = ET.Element("testcase", classname=f"{CLASS_PREFIX}.{c.scenario.name}", name=c.controller,
                    time=f"{rep.wall_s:.3f}")
    path = baseline_path(baseline_dir, c.scenario.name, c.controller)
    status = _status(rep)
    kind = "pass"
    bad = [r for r in rep.rows if r.failed]
    if rep.outcome == "ERROR" or (rep.outcome == "FAIL" and status not in ("completed", None)):
        kind = "error"
        metrics = rep.result.metrics if rep.result is not None else None
        if rep.outcome == "ERROR":
            message = rep.message
        else:
            message = f"the run ended {status}: {(metrics or {}).get('message', '')}".rstrip(": ")
        el = ET.SubElement(tc, "error", type=status if status not in (None, "completed") else "error",
                           message=message)
        el.text = message + "\n" + "".join(failure_message(r) + "\n" for r in bad)
    elif rep.outcome == "FAIL":
        kind = "failure"
        for r in bad:
            el = ET.SubElement(tc, "failure", type=r.verdict, message=failure_message(r))
            el.text = _failure_text(r, path)
    elif rep.outcome == "NO BASELINE":
        kind = "failure"
        el = ET.SubElement(tc, "failure", type="NoBaseline", message=rep.message)
        el.text = rep.message + "\n"
    elif rep.outcome == "xfail":
        kind = "skipped"
        ET.SubElement(tc, "skipped", type="xfail", message=f"known failure: {rep.message}")
    ET.SubElement(tc, "system-out").text = format_report(rep) + "\n"
    return tc, kind


def _not_run(case: Case, reason: str) -> ET.Element:
    tc = ET.Element("testcase", classname=f"{CLASS_PREFIX}.{case.scenario.name}", name=case.controller, time="0")
    ET.SubElement(tc, "skipped", type="not-run", message=reason)
    return tc


def _versions() -> dict[str, str]:
    from importlib import metadata

    out = {"python": platform.python_version()}
    for dist in ("odrc", "mujoco", "numpy", "scipy"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:  # pragma: no cover - a partial install
            pass
    return out


def junit_tree(reports: Sequence[CaseReport], wall_s: float, baseline_dir: str | Path, *,
               not_run: Sequence[Case] = (), not_run_reason: str = "not run",
               started: datetime.datetime | None = None) -> ET.ElementTree:
    """The JUnit document of a regression run.

    Parameters
    ----------
    reports : sequence of CaseReport
        The judged cases (:func:`odrc.regress.suite.judge_results`).
    wall_s : float
        Wall seconds of the whole suite (the ``time`` of the suite).
    baseline_dir : str or Path
        The baseline folder (named in the properties and in each failure's text).
    not_run : sequence of Case
        Cases that did not run (the suite was interrupted): ``<skipped>`` with ``not_run_reason``.
    started : datetime, optional
        When the suite started (the ``timestamp``); default now.
    """
    folder = Path(baseline_dir)
    cases, counts = [], {"failure": 0, "error": 0, "skipped": 0}
    for rep in reports:
        tc, kind = _testcase(rep, folder)
        cases.append(tc)
        counts[kind] = counts.get(kind, 0) + 1
    for case in not_run:
        cases.append(_not_run(case, not_run_reason))
        counts["skipped"] += 1
    totals = {"tests": str(len(cases)), "failures": str(counts["failure"]), "errors": str(counts["error"]),
              "skipped": str(counts["skipped"]), "time": f"{wall_s:.3f}"}
    root = ET.Element("testsuites", name="odrc regress", **totals)
    stamp = (started or datetime.datetime.now()).astimezone().isoformat(timespec="seconds")
    suite = ET.SubElement(root, "testsuite", name=CLASS_PREFIX, **totals, timestamp=stamp,
                          hostname=platform.node() or "localhost")
    props = ET.SubElement(suite, "properties")
    ET.SubElement(props, "property", name="baselines", value=str(folder))
    for k, v in _versions().items():
        ET.SubElement(props, "property", name=f"version.{k}", value=v)
    suite.extend(cases)
    for el in root.iter():
        el.text = None if el.text is None else _clean(el.text)
        el.attrib.update({k: _clean(v) for k, v in el.attrib.items()})
    ET.indent(root)
    return ET.ElementTree(root)


def write_junit(path: str | Path, reports: Sequence[CaseReport], wall_s: float, baseline_dir: str | Path,
                **kw: Any) -> Path:
    """Write :func:`junit_tree` to ``path`` (UTF-8, replaced at once: a reader never sees half a
    file); keywords as :func:`junit_tree`.  Returns the path."""
    p = Path(path)
    tmp = p.with_name(p.name + ".tmp")
    junit_tree(reports, wall_s, baseline_dir, **kw).write(tmp, encoding="utf-8", xml_declaration=True)
    tmp.replace(p)
    return p
