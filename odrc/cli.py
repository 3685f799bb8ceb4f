"""Command line: ``odrc design | approx | run | view | scenarios | controllers``.

Errors in what the user typed or wrote in a scenario end the program with one line on stderr
and exit code 2; nothing already written is lost.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Callable, Sequence

import numpy as np

from .cli_common import PeerPilot, add_scenario_argument, report_errors


def _matrix(a: np.ndarray) -> list:
    return np.asarray(a, dtype=float).tolist()


def _pairs(z: np.ndarray) -> list:
    z = np.sort_complex(np.asarray(z, dtype=complex))
    return [[float(v.real), float(v.imag)] for v in z]


def design_report(scenario) -> dict:
    """The ``odrc design --json`` object for a scenario."""
    from .scenario_objects import build_design

    d = build_design(scenario)
    return {"scenario": scenario.name, "A": _matrix(d.model.A), "B": _matrix(d.model.B.reshape(-1, 1)),
            "D": _matrix(d.disturbance_input), "Q": _matrix(d.Q), "R": _matrix(d.R), "P": _matrix(d.P),
            "Pbar": _matrix(d.Pbar), "K": _matrix(d.K), "Kw": _matrix(d.Kw), "L": _matrix(d.L),
            "F": _matrix(d.F), "H": _matrix(d.H), "closed_loop_poles": _pairs(d.closed_loop_poles),
            "observer_poles": _pairs(d.observer_poles)}


def _print_matrix(name: str, a, out) -> None:
    a = np.atleast_2d(np.asarray(a, dtype=float))
    print(f"{name} ({a.shape[0]}x{a.shape[1]})", file=out)
    for row in a:
        print("  " + " ".join(f"{v:11.4f}" for v in row), file=out)


def _print_design(rep: dict, out) -> None:
    print(f"ODRC design for scenario '{rep['scenario']}'", file=out)
    for key in ("A", "B", "D", "Q", "R", "P", "Pbar", "K", "Kw", "L", "F", "H"):
        _print_matrix(key, rep[key], out)
    for key in ("closed_loop_poles", "observer_poles"):
        print(key.replace("_", " "), file=out)
        for re, im in rep[key]:
            print(f"  {re:10.4f} {im:+10.4f}j", file=out)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="odrc", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("design", help="Riccati, Sylvester and observer design of a scenario")
    add_scenario_argument(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=_design)

    from .approx_cli import add_approx_command

    add_approx_command(sub)

    p = sub.add_parser("controllers", help="list every controller name: shipped, installed plug-ins, pilots",
                       description="Every name --controller takes, with its kind, where it comes from (shipped, an "
                                   "installed package's odrc.controllers entry point) and what it is. MODULE:ATTR "
                                   "names any other Controller class or builder (docs/your-controller.md).")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=_controllers)

    p = sub.add_parser("scenarios", help="list the shipped scenarios")
    p.add_argument("--json", action="store_true")
    p.set_defaults(handler=_scenarios)

    from .regress_cli import add_regress_commands
    from .runner_cli import add_run_commands

    add_hil_commands, peers = _hil_parts()
    add_run_commands(sub, peers)
    add_regress_commands(sub, peers)
    add_hil_commands(sub)
    return parser


def _hil_parts() -> tuple[Callable[[argparse._SubParsersAction], None], tuple[PeerPilot, ...]]:
    """The one door from odrc to hil: the function that registers ``odrc hil`` and ``odrc
    autopilot``, and the external pilots ``odrc run`` offers (``mavlink``, ``ardupilot``).

    hil depends on odrc, never the reverse, except here, where the command line is put together.
    """
    from hil.cli import ARDUPILOT_PILOT, MAVLINK_PILOT, PX4_PILOT, add_hil_commands

    return add_hil_commands, (MAVLINK_PILOT, ARDUPILOT_PILOT, PX4_PILOT)


def _scenarios(args: argparse.Namespace) -> int:
    from .scenario import shipped_scenarios

    listing = shipped_scenarios()
    if args.json:
        print(json.dumps(listing, indent=2))
    else:
        width = max(len(k) for k in listing)
        for name, desc in listing.items():
            print(f"{name:<{width}}  {desc}")
    return 0


def controller_listing() -> list[dict]:
    """One row per registered controller name: name, kind, origin, package, description.

    An entry point is imported here for its description; one that does not load says why."""
    from .controllers.registry import REGISTRY
    from .errors import ConfigError

    rows = []
    for spec in REGISTRY.values():
        kind = spec.kind if spec.in_process else "pilot"
        desc = spec.description
        if spec.origin == "entry point":
            from .controllers.factory import loaded_spec

            try:
                desc = loaded_spec(spec.name).description
            except ConfigError as exc:
                desc = f"(does not load: {exc})"
        rows.append({"name": spec.name, "kind": kind, "origin": spec.origin, "package": spec.package,
                     "description": desc})
    return rows


def _controllers(args: argparse.Namespace) -> int:
    from .controllers.registry import REFUSED_PLUGINS

    rows = controller_listing()
    if args.json:
        print(json.dumps({"controllers": rows, "refused": list(REFUSED_PLUGINS)}, indent=2))
        return 0
    cols = ("name", "kind", "origin", "package")
    width = {c: max(len(c), *(len(r[c]) for r in rows)) for c in cols}
    print("  ".join(f"{c:<{width[c]}}" for c in cols) + "  description")
    for r in rows:
        print("  ".join(f"{r[c]:<{width[c]}}" for c in cols) + f"  {r['description']}")
    print("MODULE:ATTR    any Controller class or builder on the import path (docs/your-controller.md)")
    return 0


def _design(args: argparse.Namespace) -> int:
    from .scenario import load_scenario

    rep = design_report(load_scenario(args.scenario))
    print(json.dumps(rep)) if args.json else _print_design(rep, sys.stdout)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    from .controllers.registry import REFUSED_PLUGINS

    for line in REFUSED_PLUGINS:    # an installed plug-in that took a shipped name, for instance
        print(f"odrc: warning: {line}", file=sys.stderr)
    args = build_parser().parse_args(argv)
    return report_errors(args.handler, args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
