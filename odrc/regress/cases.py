"""Choosing the cases of a regression run: the committed suite, ``--scenarios``, ``--update``."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from ..controllers.registry import CLOSED_LOOP_NAMES, is_manoeuvre, names
from ..errors import ConfigError
from ..scenario import load_scenario, shipped_scenarios
from .baselines import load_baseline
from .runs import DEFAULT_DURATION_S, DEFAULT_SEED, Case

#: Closed-loop controllers of the suite when none are asked for (the registry's ``in_suite``).
DEFAULT_CONTROLLERS: tuple[str, ...] = names(in_suite=True)
#: Cases that need longer than :data:`~.runs.DEFAULT_DURATION_S`: heading-steps changes
#: heading at 10 s and 50 s.
DURATION_S: dict[str, float] = {"heading-steps": 90.0}


def select_cases(baseline_dir: str | Path, scenarios: Sequence[str] | None = None,
                 controllers: Sequence[str] | None = None, all_shipped: bool = False,
                 runners: Mapping[str, Callable[..., Any]] | None = None) -> list[Case]:
    """The cases to run.

    Without ``scenarios``: the cases that have a baseline in ``baseline_dir`` (the committed
    suite), or every shipped scenario when ``all_shipped`` (used by ``--update``).  Each
    scenario runs with each of ``controllers`` (default :data:`DEFAULT_CONTROLLERS`), except
    a manoeuvre scenario (``run.controller`` a manoeuvre of the registry), which runs with its
    own manoeuvre alone.  A case with a baseline takes its seed and duration from it.

    ``runners`` are the external pilots the command line can run (``{name: run_case}`` of
    :func:`odrc.cli_common.case_runners`, e.g. ``ardupilot``): accepted in ``controllers``.
    Their committed baselines run only when they are asked for (``--controllers ardupilot``):
    they need the firmware, which the default suite does not.
    """
    runners = dict(runners or {})
    accepted = CLOSED_LOOP_NAMES + tuple(n for n in runners if n not in CLOSED_LOOP_NAMES)
    wanted = tuple(controllers) if controllers else DEFAULT_CONTROLLERS
    for c in wanted:
        if c not in accepted:
            raise ConfigError(f"--controllers: {c!r} is not a closed-loop controller; expected names from "
                              f"{', '.join(accepted)}")
    existing = {p.stem: p for p in sorted(Path(baseline_dir).glob("*__*.json"))} if Path(baseline_dir).is_dir() else {}
    if scenarios:
        scenario_names = list(scenarios)
    elif all_shipped:
        scenario_names = list(shipped_scenarios())
    else:
        scenario_names = sorted({k.split("__")[0] for k in existing})
    cases = []
    for name in scenario_names:
        sc = load_scenario(name)
        run_ctrl = sc.sections["run"]["controller"]
        ctrls = (run_ctrl,) if is_manoeuvre(run_ctrl) else wanted
        for c in ctrls:
            key = f"{sc.name}__{c}"
            if not scenarios and not all_shipped and key not in existing:
                continue
            seed, duration = DEFAULT_SEED, DURATION_S.get(sc.name, min(DEFAULT_DURATION_S, sc.sections["run"]["duration_s"]))
            if key in existing:
                b = load_baseline(existing[key])
                seed, duration = b["seed"], b["duration_s"]
            cases.append(Case(sc, c, seed, duration, runners.get(c)))
    return cases
