"""``odrc run``, ``odrc compare`` and ``odrc view``: the runtime commands (they import MuJoCo,
the math CLI does not).

The controller choices come from :mod:`odrc.controllers.registry`: every in-process name, plus
the external pilots whose :class:`~odrc.cli_common.PeerPilot` the command line was given.
"""

from __future__ import annotations

import argparse
import os
import sys
from typing import Sequence

from .cli_common import PeerPilot, add_scenario_argument, case_runners, check_controllers, check_duration, parse_list
from .controllers.registry import IN_PROCESS_NAMES, REGISTRY
from .errors import ConfigError

#: Command-line shorthands: the generic zig-zag needs angles the command line does not take.
ALIASES: dict[str, str] = {"zigzag": "zigzag10"}


def add_run_commands(sub: argparse._SubParsersAction, peers: Sequence[PeerPilot] = ()) -> None:
    """Register ``run``, ``compare`` and ``view``; ``peers`` are the external pilots ``run`` offers."""
    for peer in peers:
        if peer.name not in REGISTRY or REGISTRY[peer.name].in_process:
            raise ValueError(f"peer pilot {peer.name!r}: expected a registry entry without a builder")
    p = sub.add_parser("run", help="run a scenario headless: log.csv, metrics.json and figures")
    add_scenario_argument(p)
    shorthands = "".join(f"; {a} = {n}" for a, n in ALIASES.items())
    p.add_argument("--controller", choices=IN_PROCESS_NAMES + tuple(peer.name for peer in peers), default=None,
                   metavar="NAME|MODULE:ATTR",
                   help="controller: " + ", ".join(IN_PROCESS_NAMES + tuple(peer.name for peer in peers))
                        + ", or MODULE:ATTR, a Controller class or builder (docs/your-controller.md); default "
                          "the scenario's run.controller" + shorthands
                        + "".join(f"; {peer.name} = {peer.help}" for peer in peers))
    p.add_argument("--duration", type=float, default=None, metavar="S", help="simulated seconds")
    p.add_argument("--seed", type=int, default=None, metavar="N", help="run seed (waves, current, sensors)")
    p.add_argument("--out", default=None, metavar="DIR", help="output folder (default runs/<scenario>-<time>)")
    for peer in peers:
        peer.add_options(p)
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.add_argument("--quiet", action="store_true", help="no progress and no summary")
    p.set_defaults(handler=_run, peers={peer.name: peer for peer in peers})

    p = sub.add_parser("compare", help="several controllers on the same scenarios and seed, side by side")
    p.add_argument("--scenarios", default="paper,waves", help="comma-separated names or files")
    runners = case_runners(peers)
    p.add_argument("--controllers", default="odrc,odrc-oracle,lqr,pid",
                   help=f"comma-separated controllers: {', '.join(IN_PROCESS_NAMES)} or MODULE:ATTR"
                        + (f" (external pilots too: {', '.join(runners)})" if runners else ""))
    p.add_argument("--duration", type=float, default=None, metavar="S")
    p.add_argument("--seed", type=int, default=1, metavar="N")
    p.add_argument("--out", default=None, metavar="DIR", help="keep the runs here (default: a temporary folder)")
    p.add_argument("--markdown", action="store_true", help="print a Markdown table")
    p.set_defaults(handler=_compare, runners=runners)

    p = sub.add_parser("view", help="open MuJoCo's interactive viewer on a running scenario")
    add_scenario_argument(p)
    p.add_argument("--controller", choices=IN_PROCESS_NAMES, default=None, metavar="NAME|MODULE:ATTR",
                   help=f"controller: {', '.join(IN_PROCESS_NAMES)}, or MODULE:ATTR (default: the scenario's)")
    p.add_argument("--duration", type=float, default=None, metavar="S")
    p.add_argument("--screenshot", default=None, metavar="PATH",
                   help="no window: run, then write the last frame as PNG (offscreen; EGL without a display)")
    p.add_argument("--free-camera", action="store_true",
                   help="start with a free camera instead of one that follows the hull")
    p.set_defaults(handler=_view)


def _run(args: argparse.Namespace) -> int:
    from .runner import run_scenario, summary_table
    from .scenario import load_scenario

    sc = load_scenario(args.scenario)
    if args.seed is not None and args.seed < 0:
        raise ConfigError(f"--seed = {args.seed}: expected an integer >= 0")
    check_duration("--duration", args.duration)
    controller = ALIASES.get(args.controller, args.controller)
    peer = args.peers.get(controller or sc.sections["run"]["controller"])
    if peer is not None:
        result = peer.run(sc, args)
    else:
        result = run_scenario(sc, controller=controller, duration_s=args.duration, seed=args.seed,
                              out_dir=args.out, plots=not args.no_plots,
                              progress=False if args.quiet else None)
    if not args.quiet:
        print(summary_table(result))
    return 0 if result.status == "completed" else (130 if result.status == "interrupted" else 1)


def _compare(args: argparse.Namespace) -> int:
    from .controller_comparison import compare, format_table
    from .scenario import load_scenario

    runners = getattr(args, "runners", None) or {}
    accepted = IN_PROCESS_NAMES + tuple(n for n in runners if n not in IN_PROCESS_NAMES)
    controllers = parse_list("--controllers", args.controllers, accepted)
    check_duration("--duration", args.duration)
    scenarios = [load_scenario(s) for s in parse_list("--scenarios", args.scenarios)]
    check_controllers([c for c in controllers if c not in runners], scenarios)
    rows = compare(scenarios, controllers,
                   duration_s=args.duration, seed=args.seed, out_dir=args.out, runners=runners)
    print(format_table(rows, markdown=args.markdown))
    return 0


def has_display() -> bool:
    """Whether a window can be opened (X11 or Wayland; macOS and Windows always can)."""
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _view(args: argparse.Namespace) -> int:
    if args.screenshot is None and not has_display():
        print("odrc: error: odrc view needs a display, and none was found (DISPLAY and WAYLAND_DISPLAY are "
              "unset); use 'odrc run' for headless runs, or run under a desktop or xvfb-run", file=sys.stderr)
        return 2
    from .viewer import view_scenario
    from .scenario import load_scenario

    controller = ALIASES.get(args.controller, args.controller)
    return view_scenario(load_scenario(args.scenario), controller=controller, duration_s=args.duration,
                         screenshot=args.screenshot, camera="free" if args.free_camera else "track")
