"""The baseline files: their schema, reading and validating them, writing them, the ``--update`` diff.

A baseline ``<scenario>__<controller>.json`` holds, for every metric of a case's
``metrics.json``, the value and its rule (:mod:`.judge`)::

    {"format": 1, "scenario": "moderate", "controller": "lqr", "seed": 11, "duration_s": 60.0,
     "metrics": {"rms_psi_e": {"value": 0.2157, "direction": "lower",
                               "rel_tol": 0.001, "abs_tol": 1e-06}, ...}}

plus ``written_with`` (the versions of odrc and its stack and the machine that wrote it, for
the reader).
"""

from __future__ import annotations

import difflib
import json
import math
import platform
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from .judge import DIRECTIONS, Rule, compare, rule_for
from .runs import Case, CaseResult

#: Version of the baseline file layout.
BASELINE_FORMAT = 1


class BaselineError(ConfigError):
    """A baseline file is missing a field or holds a value outside what is accepted."""


def baseline_path(baseline_dir: str | Path, scenario: str, controller: str) -> Path:
    return Path(baseline_dir) / f"{scenario}__{controller}.json"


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


def _odrc_version() -> str:
    from importlib import metadata

    try:
        return metadata.version("odrc")
    except metadata.PackageNotFoundError:  # pragma: no cover - run from a bare checkout
        return "unknown"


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
            "written_with": {"odrc": _odrc_version(), "python": platform.python_version(), "numpy": numpy.__version__,
                             "scipy": scipy.__version__, "mujoco": mujoco.__version__,
                             "machine": platform.machine(), "system": platform.system()},
            "metrics": entries}


def baseline_text(doc: dict) -> str:
    return json.dumps(doc, indent=2, sort_keys=True) + "\n"


def update_baseline(result: CaseResult, baseline_dir: str | Path) -> tuple[str, str]:
    """Write the case's baseline from its result; returns (what happened, unified diff).

    Rules (direction, tolerances) already in the file are kept; a new file takes the rules of
    :func:`~.judge.rule_for`, as the shipped baselines did.  A file whose judged values are all
    unchanged is not rewritten (only machine-dependent values would differ).  A run that did not
    complete (an error, or status diverged / interrupted) writes nothing; the returned text
    then starts with ``not written``.
    """
    case = result.case
    if result.metrics is None:
        return "not written (the run failed)", ""
    if result.metrics.get("status") not in ("completed", None):
        return f"not written (the run ended {result.metrics.get('status')})", ""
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
