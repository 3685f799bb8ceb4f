"""``odrc regress``, ``odrc sweep`` and ``odrc sweep-plot`` (hooked into :mod:`odrc.cli`).

Exit codes: 0 passed / completed, 1 a metric got worse (regress) or a run failed, 2 bad
input (one line on stderr naming the option or field; for regress also a case asked for that
has no baseline, before any run), 130 a sweep or a regression interrupted by Ctrl-C or SIGTERM
(a sweep's finished rows are kept, ``--resume`` continues; a regression reports its finished
cases, in its JUnit file too).

Which controller names ``odrc regress`` accepts is decided by one function,
:func:`odrc.regress.cases.accept_controller`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from typing import Sequence

from .cli_common import PeerPilot, add_scenario_argument, case_runners, check_controllers, parse_list
from .controllers.registry import names
from .errors import ConfigError

DEFAULT_BASELINES = "tests/baselines"


def add_regress_commands(sub: argparse._SubParsersAction, peers: Sequence[PeerPilot] = ()) -> None:
    """Register ``regress``, ``sweep`` and ``sweep-plot``; the ``peers`` with a ``run_case``
    (e.g. ``ardupilot``) are accepted as controllers of ``regress`` and ``sweep``."""
    runners = case_runners(peers)
    p = sub.add_parser("regress", help="run the regression suite and compare every metric with its baseline",
                       description="Run scenario x controller cases with fixed seeds and compare every metric of "
                                   "metrics.json with the committed baseline (tests/baselines/<scenario>__<controller>"
                                   ".json). Exit 1 when a metric got worse beyond its tolerance.")
    p.add_argument("--update", action="store_true", help="rewrite the baselines from these runs and show the diff")
    p.add_argument("--controllers", default=None, metavar="A,B",
                   help=f"closed-loop controllers (default: those with baselines in DIR; with --update into an "
                        f"empty DIR: {','.join(names(in_suite=True))}); external pilots "
                        f"({','.join(runners) or 'none'}) when named here, they need their firmware; manoeuvre "
                        f"scenarios run their own")
    p.add_argument("--scenarios", default=None, metavar="A,B",
                   help="scenario names or files (default: the cases that have baselines; with --update: all shipped)")
    p.add_argument("--baselines", default=DEFAULT_BASELINES, metavar="DIR",
                   help=f"baseline folder (default {DEFAULT_BASELINES}); a case asked for without a baseline "
                        f"there is an error (exit 2), --update writes it (and creates DIR)")
    p.add_argument("--workers", type=int, default=None, metavar="N", help="parallel processes (default: CPUs)")
    p.add_argument("--keep", default=None, metavar="DIR", help="keep each run's log.csv and metrics.json here")
    p.add_argument("--only-changes", action="store_true", help="print only the metrics that are not ok")
    p.add_argument("--junit-xml", default=None, metavar="FILE",
                   help="also write a JUnit XML report (one testcase per case, a failure per metric out of "
                        "tolerance) for CI test reporters; written when the suite fails too")
    p.set_defaults(handler=_regress, runners=runners)

    p = sub.add_parser("sweep", help="grid of runs over sea state, current and seeds -> CSV and heat maps",
                       description="Runs every combination of the grid for each controller; one CSV row per run "
                                   "(parameters and every metric) written as runs finish. Ranges are start:stop:step "
                                   "(stop included), lists a,b,c, or one value; an option left out takes the base "
                                   "scenario's value. Directions in degrees relative to the heading: wave 0 = "
                                   "following sea, 180 = head sea; current = where the water flows to.")
    add_scenario_argument(p, default="moderate")
    p.add_argument("--hs", default=None, metavar="RANGE", help="significant wave height H1/3 (m), e.g. 0:6:0.5")
    p.add_argument("--wave-dir", default=None, metavar="RANGE", help="wave direction rel. to heading (deg), e.g. 0:330:30")
    p.add_argument("--current", default=None, metavar="RANGE", help="current speed (m/s)")
    p.add_argument("--current-dir", default=None, metavar="RANGE", help="current direction rel. to heading (deg)")
    p.add_argument("--seeds", type=int, default=1, metavar="N", help="run seeds seed-base .. seed-base+N-1 (default 1)")
    p.add_argument("--seed-base", type=int, default=0, metavar="K", help="first seed (default 0)")
    p.add_argument("--controllers", default="odrc,lqr", metavar="A,B",
                   help="controllers (default odrc,lqr)" + (f"; external pilots {','.join(runners)} run one firmware "
                                                            "instance per worker" if runners else ""))
    p.add_argument("--duration", type=float, default=60.0, metavar="S", help="simulated seconds per run (default 60)")
    p.add_argument("--workers", type=int, default=None, metavar="N", help="parallel workers (default: CPUs)")
    p.add_argument("--backend", default="local", choices=("local", "dask"),
                   help="local processes (default) or a Dask cluster")
    p.add_argument("--address", default=None, metavar="URL",
                   help="with --backend dask: scheduler address (default: start a local cluster of --workers)")
    p.add_argument("--out", default="sweep.csv", metavar="CSV", help="results file (default sweep.csv)")
    p.add_argument("--resume", action="store_true", help="keep the finished rows of --out and run only the rest")
    p.add_argument("--retry-errors", action="store_true", help="with --resume: run the rows with status error again")
    p.add_argument("--overwrite", action="store_true", help="start --out afresh")
    p.add_argument("--plots", default=None, metavar="DIR", help="figure folder (default: beside --out)")
    p.add_argument("--no-plots", action="store_true", help="skip the heat maps")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(handler=_sweep, runners=runners)

    p = sub.add_parser("sweep-plot", help="heat maps and the ODRC-minus-LQR difference of a sweep CSV")
    p.add_argument("csv", help="sweep results file")
    p.add_argument("--plots", default=None, metavar="DIR", help="figure folder (default: beside the CSV)")
    p.add_argument("--pair", default="odrc,lqr", metavar="A,B", help="difference A - B (default odrc,lqr)")
    p.set_defaults(handler=_sweep_plot)


def _positive_workers(n: int | None) -> int:
    from .process_pool import default_workers

    if n is None:
        return default_workers()
    if n < 1:
        raise ConfigError(f"--workers = {n}: expected an integer >= 1")
    return n


class _RunInterrupted(Exception):
    """A case's run ended ``interrupted`` (Ctrl-C or SIGTERM reached it): stop the suite."""


def _regress(args: argparse.Namespace) -> int:
    """``odrc regress``: select the cases, run them, judge them, report; ``--update`` writes the baselines.

    Returns 0 (every case passed, or ``--update`` wrote every baseline), 1 (a case failed, or
    under ``--update`` a run did not complete and its baseline was not written) or 130 (interrupted:
    the cases finished so far are reported, in the JUnit file too; ``--update`` writes nothing).
    Bad input, including a case asked for that has no baseline, raises :class:`ConfigError` (2)
    before any run starts.
    """
    import datetime
    import time

    from .regress.baselines import update_baseline
    from .regress.cases import select_cases
    from .regress.junit import check_junit_path, write_junit
    from .regress.report import format_report, summary
    from .regress.suite import judge_results, run_regression
    from .stop import Terminated, signals_raise

    workers = _positive_workers(args.workers)
    junit = check_junit_path(args.junit_xml) if args.junit_xml is not None else None
    ctrls = parse_list("--controllers", args.controllers) if args.controllers else None
    scens = parse_list("--scenarios", args.scenarios) if args.scenarios else None
    base_dir = Path(args.baselines)
    if base_dir.exists() and not base_dir.is_dir():
        raise ConfigError(f"--baselines = {args.baselines!r}: not a folder; expected the baseline folder")
    if not args.update and not base_dir.is_dir():
        raise ConfigError(f"--baselines = {args.baselines!r}: no such folder; expected the baseline folder "
                          f"(run from the repository root, or odrc regress --update to create it)")
    cases = select_cases(base_dir, scens, ctrls, update=args.update, runners=getattr(args, "runners", None))
    runners = getattr(args, "runners", None) or {}
    for name in sorted({c.controller for c in cases if c.controller not in runners}):
        check_controllers([name], [c.scenario for c in cases if c.controller == name])
    if not cases:
        raise ConfigError(f"--baselines = {args.baselines!r}: no baseline files (<scenario>__<controller>.json) "
                          f"match; expected some, or the same command with --update to write them")
    if args.update:
        try:
            base_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ConfigError(f"--baselines = {args.baselines!r}: cannot create the folder ({exc.strerror}); "
                              f"expected a folder odrc may write") from None
    print(f"odrc regress: {len(cases)} cases on {min(workers, len(cases))} workers, baselines in {base_dir}",
          file=sys.stderr)
    finished = []

    def tick(res):
        if res.metrics is not None and res.metrics.get("status") == "interrupted":
            raise _RunInterrupted(res.case.label)  # a signal reached the run: not a result
        finished.append(res)
        state = "error" if res.error else res.metrics.get("status")
        print(f"  [{len(finished):>3}/{len(cases)}] {res.case.label} ({state}, {res.wall_s:.1f} s)", file=sys.stderr)

    started, t0 = datetime.datetime.now(), time.monotonic()
    try:
        with signals_raise():
            out = run_regression(cases, base_dir, workers, args.keep, on_result=tick, updating=args.update)
    except (KeyboardInterrupt, Terminated, _RunInterrupted):
        order = {c.key: i for i, c in enumerate(cases)}
        finished.sort(key=lambda r: order.get(r.case.key, len(cases)))
        reports = judge_results(finished, base_dir, args.update)
        print(summary(reports, time.monotonic() - t0))
        if junit is not None:
            done = {r.case.key for r in finished}
            write_junit(junit, reports, time.monotonic() - t0, base_dir, started=started,
                        not_run=[c for c in cases if c.key not in done],
                        not_run_reason="not run: the suite was interrupted")
            print(f"odrc regress: JUnit report of the {len(finished)} finished cases in {junit}", file=sys.stderr)
        print(f"odrc regress: interrupted after {len(finished)} of {len(cases)} cases"
              + ("; no baseline written" if args.update else ""), file=sys.stderr)
        return 130
    if args.update:
        print("compared with the baselines as they were before --update:\n")
    for rep in out.reports:
        print(format_report(rep, args.only_changes))
        print()
    print(summary(out.reports, out.wall_s))
    if junit is not None:
        write_junit(junit, out.reports, out.wall_s, base_dir, started=started)
        print(f"odrc regress: JUnit report in {junit}", file=sys.stderr)
    if not args.update:
        return out.exit_code
    print("\n--update:")
    unwritten = 0
    for rep in out.reports:
        what, diff = update_baseline(rep.result, base_dir)
        unwritten += what.startswith("not written")
        print(f"  {rep.case.key}.json: {what}")
        if diff:
            print(diff, end="" if diff.endswith("\n") else "\n")
    return 1 if unwritten else 0


def _sweep(args: argparse.Namespace) -> int:
    from .scenario import load_scenario
    from .sweep import plots
    from .sweep.engine import run_sweep
    from .sweep.grid import grid_from_options
    from .sweep.results import read_rows

    sc = load_scenario(args.scenario)
    workers = _positive_workers(args.workers)
    ctrls = parse_list("--controllers", args.controllers)
    grid = grid_from_options(sc, controllers=ctrls, duration_s=args.duration, hs=args.hs, wave_dir=args.wave_dir,
                             current=args.current, current_dir=args.current_dir, seeds=args.seeds,
                             seed_base=args.seed_base, external=tuple(getattr(args, "runners", None) or ()))
    check_controllers([c for c in ctrls if c not in (getattr(args, "runners", None) or {})], [sc])
    if args.retry_errors and not args.resume:
        raise ConfigError("--retry-errors: expected together with --resume")
    if args.resume and args.overwrite:
        raise ConfigError("--overwrite: expected either --resume or --overwrite, not both")
    if not args.quiet:
        print(f"odrc sweep: {len(grid)} runs of {args.duration:g} s on scenario {sc.name!r} "
              f"({len(grid.hs_m)} H1/3 x {len(grid.wave_dir_deg)} wave dir x {len(grid.current_m_s)} current x "
              f"{len(grid.current_dir_deg)} current dir x {len(grid.seeds)} seeds x {len(ctrls)} controllers), "
              f"backend {args.backend}" + (f" at {args.address}" if args.address else f", {workers} workers")
              + f" -> {args.out}", file=sys.stderr)
    res = run_sweep(grid, sc, args.out, backend=args.backend, workers=workers, address=args.address,
                    resume=args.resume, overwrite=args.overwrite, retry_errors=args.retry_errors,
                    progress=not args.quiet, runners=getattr(args, "runners", None))
    if not args.quiet:
        print(f"odrc sweep: {res.status}: {res.done} runs in {res.wall_s:.1f} s ({res.runs_per_minute:.1f} runs/min)"
              + (f", {res.skipped} kept from before" if res.skipped else "")
              + (f", {res.errors} with status error" if res.errors else "") + f"; rows in {res.csv_path}",
              file=sys.stderr)
    if res.status != "completed":
        print("odrc sweep: interrupted; continue with the same command and --resume", file=sys.stderr)
        return 130
    if not args.no_plots:
        rows = read_rows(args.out)
        pair = ("odrc", "lqr")
        out_dir = Path(args.plots) if args.plots else Path(args.out).resolve().parent
        for path in plots.sweep_figures(rows, out_dir, Path(args.out).stem, pair, title=f"sweep on {sc.name}, "
                                        f"{args.duration:g} s runs", controllers=ctrls):
            print(f"odrc sweep: figure {path}", file=sys.stderr)
        print(plots.summary_by_hs(rows, *pair, controllers=ctrls))
    return 1 if res.errors else 0


def _sweep_plot(args: argparse.Namespace) -> int:
    from .sweep import plots
    from .sweep.results import read_rows

    pair = parse_list("--pair", args.pair)
    if len(pair) != 2:
        raise ConfigError(f"--pair = {args.pair!r}: expected two controllers A,B")
    rows = read_rows(args.csv)
    out_dir = Path(args.plots) if args.plots else Path(args.csv).resolve().parent
    # the pair's two controllers lead, the others follow in the CSV's order
    for path in plots.sweep_figures(rows, out_dir, Path(args.csv).stem, tuple(pair), controllers=pair):
        print(f"odrc sweep-plot: figure {path}", file=sys.stderr)
    print(plots.summary_by_hs(rows, *pair, controllers=pair))
    return 0
