"""What ``odrc regress`` prints: one table per case and the summary (values in SI / rad)."""

from __future__ import annotations

from typing import Any, Sequence

from .judge import is_number
from .suite import CaseReport


def _fmt(v: Any) -> str:
    if v is None:
        return "null"
    if is_number(v):
        return f"{v:.6g}"
    s = str(v)
    return s if len(s) <= 14 else s[:13] + "…"


def format_report(rep: CaseReport, only_changes: bool = False) -> str:
    """The table of one case: metric, baseline, now, change, verdict."""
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
    """One line of counts per outcome, then one line per failed case naming what failed."""
    n = len(reports)
    by: dict[str, list[CaseReport]] = {}
    for r in reports:
        by.setdefault(r.outcome, []).append(r)
    parts = [f"{len(v)} {k}" for k, v in sorted(by.items())]
    lines = [f"{n} cases in {wall_s:.1f} s: " + ", ".join(parts)]
    for r in reports:
        if r.failed:
            lines.append(f"  {r.outcome}: {r.case.label}" + (f": {', '.join(r.offending)}" if r.offending else
                                                            f": {r.message}"))
    return "\n".join(lines)
