"""Command line: ``odrc design | approx | run | view | scenarios``.

Errors in what the user typed or wrote in a scenario end the program with one line on stderr
and exit code 2; nothing already written is lost.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Sequence

import numpy as np
from threadpoolctl import threadpool_limits

from .errors import ConfigError, OdrcError

DEFAULT_SCENARIO = "paper"


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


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
            "D": _matrix(d.model.D.reshape(-1, 1)), "Q": _matrix(d.Q), "R": _matrix(d.R), "P": _matrix(d.P),
            "Pbar": _matrix(d.Pbar), "K": _matrix(d.K), "Kw": _matrix(d.Kw), "L": _matrix(d.L),
            "F": _matrix(d.F), "H": _matrix(d.H), "closed_loop_poles": _pairs(d.closed_loop_poles),
            "observer_poles": _pairs(d.observer_poles)}


def approx_report(scenario, iterations: int | None = None, horizon_s: float | None = None,
                  dt_s: float | None = None) -> dict:
    """The ``odrc approx --json`` object: J_k of the law (27) on the closed loop, k = 1..N."""
    from .approx import closed_loop, successive_approximation
    from .scenario_objects import build_design, build_sea, initial_wave_state

    a = scenario.sections["approx"]
    n = a["iterations"] if iterations is None else iterations
    horizon = a["horizon_s"] if horizon_s is None else horizon_s
    dt = a["dt_s"] if dt_s is None else dt_s
    sea = build_sea(scenario)
    design = build_design(scenario, sea=sea)
    x0, w0 = scenario.x0, initial_wave_state(scenario, sea)
    with threadpool_limits(limits=1, user_api="blas"):  # small matrices: threads only cost
        res = successive_approximation(design, x0, w0, horizon, dt, n)
        J = [closed_loop(design, x0, w0, res.t, None if k == 1 else g).J for k, g in enumerate(res.g, start=1)]
    dJ = [abs(J[k - 1] - J[k]) / J[k] if math.isfinite(J[k]) and math.isfinite(J[k - 1]) and J[k] > 0 else None
          for k in range(1, len(J))]
    eps = a["epsilon"]
    converged = next((k + 1 for k, v in enumerate(dJ, start=1) if v is not None and v < eps), None)
    return {"scenario": scenario.name, "reading": design.model.reading, "x0": x0.tolist(), "w0": w0.tolist(),
            "horizon_s": horizon, "dt_s": dt, "J": [_finite_or_none(j) for j in J], "dJ": dJ,
            "J_approx": [_finite_or_none(j) for j in res.J_approx], "sup_dg": res.sup_dg,
            "diverged_at": res.diverged_at, "converged_at": converged, "epsilon": eps, "wall_s": res.wall_s}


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


def _print_approx(rep: dict, out) -> None:
    print(f"Successive approximation, scenario '{rep['scenario']}' ({rep['reading']} reading), "
          f"horizon {rep['horizon_s']:g} s, dt {rep['dt_s']:g} s", file=out)
    print(f"x0 = {np.round(rep['x0'], 4).tolist()}  w0 = {np.round(rep['w0'], 4).tolist()}", file=out)
    print(f"{'k':>3} {'J_k (closed loop)':>18} {'dJ':>8} {'J_k (approx.)':>14} {'sup|g_k - g_k-1|':>17}", file=out)
    for k, J in enumerate(rep["J"], start=1):
        dj = rep["dJ"][k - 2] if k > 1 else None
        ja = rep["J_approx"][k - 1]
        print(f"{k:>3} {('diverged' if J is None else f'{J:.4f}'):>18} {('' if dj is None else f'{dj:.4f}'):>8} "
              f"{('diverged' if ja is None else f'{ja:.4f}'):>14} {rep['sup_dg'][k - 1]:>17.4g}", file=out)
    if rep["diverged_at"]:
        print(f"the iteration diverged at k = {rep['diverged_at']}", file=out)
    if rep["converged_at"]:
        print(f"dJ < {rep['epsilon']:g} first at k = {rep['converged_at']}", file=out)
    print(f"iterations took {rep['wall_s'] * 1e3:.1f} ms", file=out)


def _add_scenario(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", default=DEFAULT_SCENARIO, metavar="NAME|FILE",
                   help=f"shipped scenario name or TOML file (default: {DEFAULT_SCENARIO})")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="odrc", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("design", help="Riccati, Sylvester and observer design of a scenario")
    _add_scenario(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=_design)

    p = sub.add_parser("approx", help="successive approximation (25)-(27) and J_k of Table 3")
    _add_scenario(p)
    p.add_argument("--iterations", type=int, default=None, help="N (default: the scenario's)")
    p.add_argument("--horizon", type=float, default=None, help="horizon in s (default: the scenario's)")
    p.add_argument("--dt", type=float, default=None, help="grid step in s (default: the scenario's)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=_approx)

    p = sub.add_parser("scenarios", help="list the shipped scenarios")
    p.add_argument("--json", action="store_true")
    p.set_defaults(handler=_scenarios)

    from .runner_cli import add_run_commands

    add_run_commands(sub)
    try:
        from .regress_cli import add_regress_commands
    except ModuleNotFoundError as exc:  # until the regression suite lands
        if exc.name != "odrc.regress_cli":
            raise
    else:
        add_regress_commands(sub)
    try:
        from hil.cli import add_hil_commands
    except ImportError:  # pragma: no cover - the bridge ships with odrc; guard partial installs
        add_hil_commands = None
    if add_hil_commands is not None:
        add_hil_commands(sub)
    return parser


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


def _design(args: argparse.Namespace) -> int:
    from .scenario import load_scenario

    rep = design_report(load_scenario(args.scenario))
    print(json.dumps(rep)) if args.json else _print_design(rep, sys.stdout)
    return 0


def _approx(args: argparse.Namespace) -> int:
    from .scenario import load_scenario

    if args.iterations is not None and args.iterations < 1:
        raise ConfigError(f"--iterations = {args.iterations}: expected an integer >= 1")
    rep = approx_report(load_scenario(args.scenario), args.iterations, args.horizon, args.dt)
    print(json.dumps(rep)) if args.json else _print_approx(rep, sys.stdout)
    return 0


def report_errors(handler, args: argparse.Namespace) -> int:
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


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return report_errors(args.handler, args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
