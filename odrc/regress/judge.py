"""How a metric is judged: its rule (direction and tolerance) and the verdict of one comparison.

``direction``
    ``"lower"``: lower is better, the case fails only when the metric got *worse* (higher)
    beyond its tolerance; ``"higher"``: the reverse; ``"equal"``: any change beyond the
    tolerance fails (counts, durations, identity fields, open-loop manoeuvres);
    ``"record"``: stored and printed, never judged (wall-clock time, real-time factor).
``rel_tol``, ``abs_tol``
    A change is within tolerance when ``|now - baseline| <= abs_tol + rel_tol |baseline|``.

Runs are bit-for-bit repeatable for a seed on one machine, so on the machine that wrote the
baselines every judged metric comes back *equal*; the tolerances only absorb what differs
between machines (BLAS, libm, MuJoCo build; see :mod:`.roundoff`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..controllers.registry import is_manoeuvre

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
#: wide margin (see :func:`odrc.regress.roundoff.roundoff_sensitivity`) and is far below any
#: change a controller developer makes on purpose.  Counts and sampled quantities get one
#: sample or so of slack.
_TRACK = Rule("lower", rel_tol=1e-3, abs_tol=1e-6)
DEFAULT_RULES: dict[str, Rule] = {
    "J": _TRACK, "rms_psi_e": _TRACK, "max_abs_psi_e": _TRACK, "iae_psi_e": _TRACK,
    "rms_rudder": _TRACK, "rms_rudder_rate": _TRACK,
    "saturated_fraction": Rule("lower", abs_tol=2e-3),
    # Control periods whose command exceeded the rudder limit (and was clipped): a few
    # periods of slack, as saturated_fraction has a few samples.
    "rudder_clipped_steps": Rule("lower", abs_tol=3.0),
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
    "startup_wall_s": Rule("record"),
    # External firmware (ardupilot, px4): its start-up before t = 0 in simulated seconds is
    # decided in lockstep (the same in every run measured); lockstep faults (repeated, skipped,
    # malformed frames, timed-out waits) must stay at zero.
    "startup_s": Rule("equal", rel_tol=1e-9), "lockstep_faults": Rule("lower"),
    "controller_wall_s_p99": Rule("record"), "controller_wall_s_max": Rule("record"),
}
#: A numeric metric nobody has classified yet is judged two-sided, like a tracking metric.
UNKNOWN_NUMERIC_RULE = Rule("equal", rel_tol=1e-3, abs_tol=1e-6)


def is_number(v: Any) -> bool:
    """Whether a metric value is a number (a bool is not; None is a NaN of metrics.json)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def rule_for(name: str, value: Any, controller: str) -> Rule:
    """The default rule of a metric; every judged metric of a manoeuvre is two-sided.

    The firmwares (``ardupilot``, ``px4``) take the same rules as the in-process controllers:
    their runs repeat to the bit since their commands are tied to the lockstep (docs/ardupilot.md
    and docs/px4.md, "Repeatable runs"), and a wall-clock bound that let a run go on without the
    firmware is a lockstep fault, so a run that could part from its baseline says why.  The wide
    rules they had before, and the spreads that set them: docs/px4.md, "Regression"."""
    rule = DEFAULT_RULES.get(name)
    if rule is None:
        rule = UNKNOWN_NUMERIC_RULE if is_number(value) else Rule("equal")
    if is_manoeuvre(controller) and rule.direction in ("lower", "higher"):
        rule = Rule("equal", rule.rel_tol, rule.abs_tol)
    return rule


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


def judge(name: str, base: Any, now: Any, rule: Rule) -> Row:
    """Judge one metric.  ``None`` is a NaN of metrics.json (e.g. a settling time never reached)."""
    if not is_number(base) or not is_number(now):
        change = "" if base == now else "changed"
        if rule.direction == "record":
            verdict = "recorded"
        elif base == now:
            verdict = "ok"
        elif rule.direction in ("lower", "higher") and (base is None) != (now is None) \
                and (is_number(base) or is_number(now)):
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
    """Every metric of ``baseline`` (a parsed baseline document) and of ``metrics`` judged."""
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
