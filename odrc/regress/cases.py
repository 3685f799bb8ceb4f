"""Choosing the cases of a regression run: the baseline files, ``--scenarios``, ``--controllers``, ``--update``.

Two modes.

*Checking* (no ``--update``): the suite is the baseline files of the folder, narrowed by
``scenarios`` and ``controllers`` when they are given.  Every case asked for must have its
file: a missing one is a :class:`~odrc.errors.ConfigError` (exit 2, before any run) naming
the file and saying that ``--update`` writes it, so that a CI job never passes with a case
that was not compared with anything.

*Updating* (``--update``): the cases are the scenarios asked for (default every shipped one)
with the controllers asked for (default the controllers that have baselines in the folder,
or :data:`DEFAULT_CONTROLLERS` when it has none); their files are written or rewritten.

Whether a controller name is accepted is decided in one place, :func:`accept_controller`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from ..controllers.registry import CLOSED_LOOP, check_name, is_manoeuvre, names
from ..errors import ConfigError
from ..scenario import Scenario, load_scenario, shipped_scenarios
from .baselines import baseline_path, load_baseline
from .runs import DEFAULT_DURATION_S, DEFAULT_SEED, Case

#: Closed-loop controllers of the suite when none are asked for (the registry's ``in_suite``).
DEFAULT_CONTROLLERS: tuple[str, ...] = names(in_suite=True)
#: Cases that need longer than :data:`~.runs.DEFAULT_DURATION_S`: heading-steps changes
#: heading at 10 s and 50 s.
DURATION_S: dict[str, float] = {"heading-steps": 90.0}

Runners = Mapping[str, Callable[..., Any]]


def accept_controller(name: str, runners: Runners | None = None, where: str = "--controllers") -> str:
    """The one check of a regression case's controller name; returns the name accepted.

    Accepted: the in-process closed-loop controllers of the registry
    (:func:`odrc.controllers.registry.names`), and the external pilots the command line can
    run (``runners``, e.g. ``ardupilot``).  Every name a regression run uses passes here:
    ``--controllers`` and the controller part of each baseline file name it runs.

    Parameters
    ----------
    name : str
        The controller name as written (``--controllers`` item, or ``<controller>`` of a
        baseline file ``<scenario>__<controller>.json``).
    runners : mapping, optional
        ``{name: run_case}`` of the external pilots (:func:`odrc.cli_common.case_runners`).
    where : str
        The field named by the error (``--controllers``, or ``<file>: controller``).

    Raises
    ------
    ConfigError
        ``name`` is not accepted; the message lists what is.
    """
    accepted = names(kind=CLOSED_LOOP, in_process=True)
    accepted += tuple(n for n in (runners or {}) if n not in accepted)
    return check_name(where, name, accepted, "a closed-loop controller, one of")


def baseline_files(baseline_dir: str | Path) -> dict[tuple[str, str], Path]:
    """The baseline files of a folder, ``{(scenario, controller): path}`` from their names
    ``<scenario>__<controller>.json`` (empty when the folder does not exist)."""
    folder = Path(baseline_dir)
    if not folder.is_dir():
        return {}
    out = {}
    for path in sorted(folder.glob("*__*.json")):
        scenario, controller = path.stem.split("__", 1)
        out[(scenario, controller)] = path
    return out


def _own_manoeuvre(sc: Scenario) -> str | None:
    """The scenario's own open-loop manoeuvre (``run.controller``), which it runs alone, or None."""
    own = sc.sections["run"]["controller"]
    return own if is_manoeuvre(own) else None


def _scenario_of_file(name: str, path: Path) -> Scenario:
    """The shipped scenario a baseline file is named after (a scenario file must be named with
    ``--scenarios``: the file name of a baseline holds the scenario's name, not its path)."""
    if name not in shipped_scenarios():
        raise ConfigError(f"{path}: scenario = {name!r}: expected a shipped scenario, or its scenario file "
                          f"named with --scenarios")
    return load_scenario(name)


def _case(sc: Scenario, controller: str, path: Path | None, runners: Runners) -> Case:
    """A case with the seed and duration of its baseline, or the defaults of a new one."""
    seed = DEFAULT_SEED
    duration = DURATION_S.get(sc.name, min(DEFAULT_DURATION_S, sc.sections["run"]["duration_s"]))
    if path is not None and path.exists():
        b = load_baseline(path)
        seed, duration = b["seed"], b["duration_s"]
    return Case(sc, controller, seed, duration, runners.get(controller))


def _missing_error(missing: list[str]) -> ConfigError:
    """The one-line error of cases asked for that have no baseline file (``missing``: their paths)."""
    n = len(missing) - 1
    more = f", and {n} more case{'s' if n > 1 else ''} {'have' if n > 1 else 'has'} none" if n else ""
    return ConfigError(f"baseline = {missing[0]!r}: no such file{more}; expected a baseline for every case asked "
                       f"for: the same command with --update writes {'them' if n else 'it'}")


def select_cases(baseline_dir: str | Path, scenarios: Sequence[str] | None = None,
                 controllers: Sequence[str] | None = None, update: bool = False,
                 runners: Runners | None = None) -> list[Case]:
    """The cases to run (see the module docstring for the two modes).

    Parameters
    ----------
    baseline_dir : str or Path
        The baseline folder (``--baselines``); it may be missing or empty when ``update``.
    scenarios : sequence of str, optional
        Scenario names or files (``--scenarios``).
    controllers : sequence of str, optional
        Closed-loop controllers (``--controllers``), each checked by :func:`accept_controller`.
        A manoeuvre scenario (``run.controller`` a manoeuvre of the registry) runs with its own
        manoeuvre alone, whatever the controllers.
    update : bool
        ``--update``: cases may lack a baseline (their file is written).
    runners : mapping, optional
        The external pilots the command line can run (``{name: run_case}`` of
        :func:`odrc.cli_common.case_runners`, e.g. ``ardupilot``).  Their baseline files run
        only when they are named in ``controllers``: they need their firmware, which the
        default suite does not.

    Returns
    -------
    list of Case
        A case with a baseline takes its seed and duration from it; a new case has seed
        :data:`~.runs.DEFAULT_SEED` and :data:`DURATION_S` or :data:`~.runs.DEFAULT_DURATION_S`.

    Raises
    ------
    ConfigError
        An unknown scenario or controller, a bad baseline file, or (checking) a case asked for
        that has no baseline file.
    """
    runners = dict(runners or {})
    folder = Path(baseline_dir)
    files = baseline_files(folder)
    named = [accept_controller(c, runners) for c in dict.fromkeys(controllers)] if controllers else None
    loaded = [load_scenario(s) for s in scenarios] if scenarios else None
    if update:
        return _update_cases(folder, files, loaded, named, runners)

    external = set(names(in_process=False))
    by_name = {sc.name: sc for sc in loaded} if loaded is not None else None
    cases, missing = [], []
    for (scen, ctrl), path in files.items():
        if by_name is not None and scen not in by_name:
            continue
        if not is_manoeuvre(ctrl):
            if named is not None and ctrl not in named:
                continue
            if named is None and ctrl in external:
                continue  # an external pilot's baseline runs only when it is named
            accept_controller(ctrl, runners, where=f"{path}: controller")
        sc = by_name[scen] if by_name is not None else _scenario_of_file(scen, path)
        cases.append(_case(sc, ctrl, path, runners))
    have = {(c.scenario.name, c.controller) for c in cases}
    if loaded is not None and named is not None:
        for sc in loaded:
            for c in (_own_manoeuvre(sc),) if _own_manoeuvre(sc) else named:
                if (sc.name, c) not in have:
                    missing.append(str(baseline_path(folder, sc.name, c)))
    elif loaded is not None:
        missing += [str(baseline_path(folder, sc.name, _own_manoeuvre(sc) or "<controller>"))
                    for sc in loaded if not any(s == sc.name for s, _ in have)]
    elif named is not None:
        missing += [str(baseline_path(folder, "<scenario>", c)) for c in named if not any(k == c for _, k in have)]
    if missing:
        raise _missing_error(list(dict.fromkeys(missing)))
    return cases


def _update_cases(folder: Path, files: dict[tuple[str, str], Path], loaded: list[Scenario] | None,
                  named: list[str] | None, runners: Runners) -> list[Case]:
    """The cases of ``--update``: scenarios (default every shipped one) x controllers (default
    those with baselines in the folder, or :data:`DEFAULT_CONTROLLERS`)."""
    if named is None:
        external = set(names(in_process=False))
        found: dict[str, Path] = {}
        for (_, c), path in files.items():
            if not is_manoeuvre(c) and c not in external:
                found.setdefault(c, path)
        order = [n for n in names() if n in found] + sorted(set(found) - set(names()))
        named = [accept_controller(c, runners, where=f"{found[c]}: controller") for c in order]
        named = named or list(DEFAULT_CONTROLLERS)
    scenarios = loaded if loaded is not None else [load_scenario(s) for s in shipped_scenarios()]
    cases = []
    for sc in scenarios:
        for c in (_own_manoeuvre(sc),) if _own_manoeuvre(sc) else named:
            cases.append(_case(sc, c, baseline_path(folder, sc.name, c), runners))
    return cases
