"""Pieces every command module shares: the ``--scenario`` option, list options, error reporting,
and the contract of an external pilot that ``odrc run --controller NAME`` can start.

Used by :mod:`odrc.cli`, :mod:`odrc.runner_cli`, :mod:`odrc.regress_cli` and :mod:`hil.cli`;
it imports nothing of theirs, so any of them may import it.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from typing import Any, Callable, Iterable

from .errors import ConfigError, OdrcError

#: Scenario of a command run without ``--scenario``.
DEFAULT_SCENARIO = "paper"


def add_scenario_argument(p: argparse.ArgumentParser, default: str = DEFAULT_SCENARIO) -> None:
    """Add ``--scenario NAME|FILE`` to a command."""
    p.add_argument("--scenario", default=default, metavar="NAME|FILE",
                   help=f"shipped scenario name or TOML file (default: {default})")


def parse_list(option: str, text: str, accepted: Iterable[str] | None = None) -> list[str]:
    """A comma-separated option value as a list; each item checked against ``accepted``."""
    items = [s.strip() for s in str(text).split(",") if s.strip()]
    if not items:
        raise ConfigError(f"{option} = {text!r}: expected a comma-separated list of names")
    if accepted is not None:
        accepted = accepted if isinstance(accepted, tuple) else tuple(accepted)
        for item in items:
            if item not in accepted:   # a registry Names tuple also takes MODULE:ATTR
                from .controllers.registry import accepted_text

                raise ConfigError(f"{option} = {text!r}: {item!r} is not accepted; expected names from "
                                  f"{accepted_text(accepted)}")
    return items


def check_controllers(controllers: Iterable[str], scenarios: Iterable[Any] = ()) -> None:
    """Before any run starts, refuse with one line a plug-in that does not load or is not a
    controller (``MODULE:ATTR``, an entry point); and, on each of ``scenarios`` (loaded
    :class:`~odrc.scenario.Scenario` objects), one whose ``[controller]`` options it does not
    take or whose builder raises: it is built once on the scenario's design, as a run would."""
    from .controllers.factory import loaded_spec

    scenarios = list(scenarios)
    for name in controllers:
        spec = loaded_spec(name)
        if spec.origin == "shipped":
            continue                  # the registry's own builders: checked by their tests
        for sc in scenarios:
            _trial_build(spec, sc)


def _trial_build(spec: Any, sc: Any) -> None:
    """Build ``spec``'s controller as a run of ``sc`` would (options, design, reference)."""
    import math

    import numpy as np

    from .controllers import make_controller
    from .controllers.heading_reference import HeadingReference
    from .runner import heading_reference
    from .scenario_objects import build_design

    design = build_design(sc)
    rudder = sc.sections["rudder"]
    make_controller(spec, design, dt=sc.sections["plant"]["control_dt_s"],
                    reference=HeadingReference(heading_reference(sc)), wave_state=lambda: np.zeros(design.F.shape[0]),
                    rudder_limit_rad=math.radians(rudder["limit_deg"]),
                    rudder_rate_rad_s=math.radians(rudder["rate_deg_s"]), **sc.controller_options(spec.name))


def check_duration(option: str, seconds: float | None) -> float | None:
    """``seconds`` unchanged if it is None (the scenario's) or > 0; else a one-line error."""
    if seconds is not None and not seconds > 0:
        raise ConfigError(f"{option} = {seconds}: expected a number of seconds > 0")
    return seconds


def report_errors(handler: Callable[[argparse.Namespace], int], args: argparse.Namespace) -> int:
    """Run a command handler; our errors become one line on stderr and an exit code.

    ConfigError (bad input) exits 2, any other OdrcError (a failed design, a blow-up) 1.
    """
    try:
        return handler(args)
    except ConfigError as exc:
        print(f"odrc: error: {exc}", file=sys.stderr)
        return 2
    except OdrcError as exc:
        print(f"odrc: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1


@dataclass(frozen=True)
class PeerPilot:
    """An external pilot of ``odrc run``: a controller that runs in another program, on a link.

    Its name is a registry entry without a builder (:mod:`odrc.controllers.registry`); the
    package that talks to it (``hil``) supplies this object to the command line, so that odrc
    never imports that package outside :mod:`odrc.cli`.

    Attributes
    ----------
    name : str
        The ``--controller`` value.
    help : str
        What it is, for ``odrc run --help``.
    add_options : callable (parser) -> None
        Adds its own options to ``odrc run`` (named so that their help says they apply to it).
    run : callable (scenario, args) -> odrc.runner.RunResult
        Runs the loaded scenario with the parsed ``odrc run`` arguments.
    run_case : callable or None
        Runs a loaded scenario headless with the keywords of :func:`odrc.runner.run_scenario`
        (``duration_s``, ``seed``, ``out_dir``, ``plots``, ``progress``) and returns its
        :class:`~odrc.run_loop.RunResult`: how ``odrc compare``, ``odrc regress`` and ``odrc
        sweep`` run this pilot.  A module-level function, so that it reaches their worker
        processes pickled by reference (each call starts its own instance of the external
        program).  None: the pilot is offered by ``odrc run`` only.
    """

    name: str
    help: str
    add_options: Callable[[argparse.ArgumentParser], None]
    run: Callable[[Any, argparse.Namespace], Any]
    run_case: Callable[..., Any] | None = None


def case_runners(peers: Iterable[PeerPilot]) -> dict[str, Callable[..., Any]]:
    """``{name: run_case}`` of the peers that compare, regress and sweep can run."""
    return {p.name: p.run_case for p in peers if p.run_case is not None}
