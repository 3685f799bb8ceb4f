"""The round-off experiment: how far the metrics move under a perturbation far above round-off.

It justifies the tolerances of :data:`odrc.regress.judge.DEFAULT_RULES`: what differs between
machines (BLAS, libm, MuJoCo build) must move a judged metric far less than its tolerance.
"""

from __future__ import annotations

from .judge import DEFAULT_RULES, UNKNOWN_NUMERIC_RULE, is_number
from .runs import Case, run_case


def roundoff_sensitivity(case: Case, perturbation: float = 1e-9) -> dict[str, tuple[float, float]]:
    """How far each judged float metric moves when the initial sway is perturbed.

    A stand-in for what differs between machines: a perturbation of ``perturbation`` m/s is
    far larger than a last-bit difference of BLAS, libm or MuJoCo, and the closed loop
    carries it to the metrics.  Returns ``{metric: (value, |change|)}``; the tolerances of
    :data:`~odrc.regress.judge.DEFAULT_RULES` must be far above the changes.
    """
    a = run_case(case)
    sway = case.scenario.sections["initial"]["sway_m_s"]
    b = run_case(Case(case.scenario.with_overrides({"initial": {"sway_m_s": sway + perturbation}}),
                      case.controller, case.seed, case.duration_s))
    if a.metrics is None or b.metrics is None:
        raise RuntimeError(a.error or b.error)
    out = {}
    for k, v in a.metrics.items():
        w = b.metrics.get(k)
        if isinstance(v, float) and is_number(w) and DEFAULT_RULES.get(k, UNKNOWN_NUMERIC_RULE).direction != "record":
            out[k] = (v, abs(w - v))
    return out
