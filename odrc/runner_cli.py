"""``odrc run`` and ``odrc view``: the runtime commands (they import MuJoCo, the math CLI does not)."""

from __future__ import annotations

import argparse
import os
import sys

from hil.placement import AUTOPILOT_CPU_CHOICES

from .errors import ConfigError

RUN_CONTROLLERS = ("odrc", "odrc-oracle", "lqr", "pid", "step", "zigzag", "zigzag10", "zigzag20", "mavlink")


def add_run_commands(sub: argparse._SubParsersAction) -> None:
    from .cli import _add_scenario

    p = sub.add_parser("run", help="run a scenario headless: log.csv, metrics.json and figures")
    _add_scenario(p)
    p.add_argument("--controller", choices=RUN_CONTROLLERS, default=None,
                   help="controller (default: the scenario's run.controller); zigzag = zigzag10; "
                        "mavlink = our autopilot in a second process over MAVLink")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="simulated seconds")
    p.add_argument("--seed", type=int, default=None, metavar="N", help="run seed (waves, current, sensors)")
    p.add_argument("--out", default=None, metavar="DIR", help="output folder (default runs/<scenario>-<time>)")
    p.add_argument("--state", choices=("truth", "estimated"), default="truth",
                   help="with --controller mavlink: what the autopilot sees")
    p.add_argument("--autopilot-cpu", choices=AUTOPILOT_CPU_CHOICES, default="same",
                   help="with --controller mavlink: same = the autopilot shares the bridge's CPU (strict "
                        "lockstep alternates; about 2x the round trips on a VM), any = the OS decides")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.add_argument("--quiet", action="store_true", help="no progress and no summary")
    p.set_defaults(handler=_run)

    p = sub.add_parser("compare", help="several controllers on the same scenarios and seed, side by side")
    p.add_argument("--scenarios", default="paper,waves", help="comma-separated names or files")
    p.add_argument("--controllers", default="odrc,odrc-oracle,lqr,pid", help="comma-separated controllers")
    p.add_argument("--duration", type=float, default=None, metavar="S")
    p.add_argument("--seed", type=int, default=1, metavar="N")
    p.add_argument("--out", default=None, metavar="DIR", help="keep the runs here (default: a temporary folder)")
    p.add_argument("--markdown", action="store_true", help="print a Markdown table")
    p.set_defaults(handler=_compare)

    p = sub.add_parser("view", help="open MuJoCo's interactive viewer on a running scenario")
    _add_scenario(p)
    p.add_argument("--controller", choices=RUN_CONTROLLERS[:-1], default=None)
    p.add_argument("--duration", type=float, default=None, metavar="S")
    p.set_defaults(handler=_view)


def _run(args: argparse.Namespace) -> int:
    from .runner import run_scenario, summary_table
    from .scenario import load_scenario

    sc = load_scenario(args.scenario)
    if args.seed is not None and args.seed < 0:
        raise ConfigError(f"--seed = {args.seed}: expected an integer >= 0")
    if args.duration is not None and not args.duration > 0:
        raise ConfigError(f"--duration = {args.duration}: expected a number of seconds > 0")
    controller = "zigzag10" if args.controller == "zigzag" else args.controller
    if controller == "mavlink":
        try:
            from hil.cli import run_mavlink
        except ImportError as exc:
            raise ConfigError(f"--controller mavlink: the MAVLink bridge is not available ({exc})") from None
        result = run_mavlink(sc, state=args.state, duration_s=args.duration, out_dir=args.out, seed=args.seed,
                             plots=not args.no_plots, progress=None if not args.quiet else False,
                             autopilot_cpu=args.autopilot_cpu)
    else:
        result = run_scenario(sc, controller=controller, duration_s=args.duration, seed=args.seed,
                              out_dir=args.out, plots=not args.no_plots,
                              progress=False if args.quiet else None)
    if not args.quiet:
        print(summary_table(result))
    return 0 if result.status == "completed" else (130 if result.status == "interrupted" else 1)


def _compare(args: argparse.Namespace) -> int:
    from .controller_comparison import compare, format_table

    controllers = [c.strip() for c in args.controllers.split(",") if c.strip()]
    bad = [c for c in controllers if c not in RUN_CONTROLLERS[:-1]]
    if bad:
        raise ConfigError(f"--controllers: {bad[0]!r} is not one of {', '.join(RUN_CONTROLLERS[:-1])}")
    if args.duration is not None and not args.duration > 0:
        raise ConfigError(f"--duration = {args.duration}: expected a number of seconds > 0")
    rows = compare([s.strip() for s in args.scenarios.split(",") if s.strip()], controllers,
                   duration_s=args.duration, seed=args.seed, out_dir=args.out)
    print(format_table(rows, markdown=args.markdown))
    return 0


def has_display() -> bool:
    """Whether a window can be opened (X11 or Wayland; macOS and Windows always can)."""
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _view(args: argparse.Namespace) -> int:
    if not has_display():
        print("odrc: error: odrc view needs a display, and none was found (DISPLAY and WAYLAND_DISPLAY are "
              "unset); use 'odrc run' for headless runs, or run under a desktop or xvfb-run", file=sys.stderr)
        return 2
    from .viewer import view_scenario
    from .scenario import load_scenario

    controller = "zigzag10" if args.controller == "zigzag" else args.controller
    return view_scenario(load_scenario(args.scenario), controller=controller, duration_s=args.duration)
