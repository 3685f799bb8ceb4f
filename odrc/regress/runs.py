"""A case of the suite and how it is run: headless, one at a time or in worker processes."""

from __future__ import annotations

import contextlib
import tempfile
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

from ..process_pool import default_workers, process_pool
from ..scenario import Scenario

#: Seed and simulated time of a case that has no baseline yet (s).  Short runs keep the
#: suite affordable; a baseline keeps the seed and duration it was written with.
DEFAULT_SEED = 11
DEFAULT_DURATION_S = 60.0
#: The per-run module the workers need besides the run loop.
PRELOAD = ("odrc.regress.runs",)


@dataclass(frozen=True)
class Case:
    """One run of the suite: a scenario (already loaded), a controller, a seed and a duration.

    ``runner`` runs an external pilot (the ``run_case`` of its
    :class:`~odrc.cli_common.PeerPilot`, handed over by the command line: odrc never imports
    the package that talks to it); None for an in-process controller
    (:func:`odrc.runner.run_scenario`).  A module-level function, so a case pickles by reference
    into a worker process, where the call starts its own instance of the external program.
    """

    scenario: Scenario
    controller: str
    seed: int = DEFAULT_SEED
    duration_s: float = DEFAULT_DURATION_S
    runner: Callable[..., Any] | None = None

    @property
    def key(self) -> str:
        return f"{self.scenario.name}__{self.controller}"

    @property
    def label(self) -> str:
        return f"{self.scenario.name} / {self.controller}"


@dataclass
class CaseResult:
    """What :func:`run_case` returns: the metrics, or the error that stopped the run."""

    case: Case
    metrics: dict | None
    error: str | None = None
    wall_s: float = 0.0


def run_case(case: Case, out_dir: str | Path | None = None) -> CaseResult:
    """Run one case headless (no figures) and return its metrics.

    Exceptions of the run are caught and returned as ``error`` (one line), so that one broken
    case does not stop the others.  ``out_dir`` keeps the run's files; default a temporary
    folder that is removed.
    """
    t0 = time.monotonic()
    try:
        folder = (tempfile.TemporaryDirectory(prefix="odrc-regress-") if out_dir is None
                  else contextlib.nullcontext(out_dir))
        with folder as where:
            res = run_one(case.scenario, case.controller, case.runner, duration_s=case.duration_s,
                          seed=case.seed, out_dir=where)
    except Exception as exc:  # noqa: BLE001 - reported per case, the suite goes on
        last = traceback.extract_tb(exc.__traceback__)[-1]
        where = f" ({Path(last.filename).name}:{last.lineno})"
        return CaseResult(case, None, f"{type(exc).__name__}: {exc}{where}", time.monotonic() - t0)
    return CaseResult(case, scalar_metrics(res.metrics), None, time.monotonic() - t0)


def run_one(scenario: Scenario, controller: str, runner: Callable[..., Any] | None, **kw: Any):
    """One headless run (no figures, no progress) of an in-process controller, or of an
    external pilot through its ``runner`` (see :class:`Case`)."""
    if runner is None:
        from ..runner import run_scenario

        return run_scenario(scenario, controller=controller, plots=False, progress=False, **kw)
    return runner(scenario, plots=False, progress=False, **kw)


def scalar_metrics(metrics: dict) -> dict:
    """The metrics a baseline can hold: numbers, strings and None.  An external pilot's
    nested summaries (paths of its run folder, its CPU, its link's byte counts) are left out;
    what of them is worth judging it reports as top-level numbers (e.g. ``lockstep_faults``)."""
    return {k: v for k, v in metrics.items() if v is None or isinstance(v, (int, float, str))}


def _run_case_kept(args: tuple[Case, str | None]) -> CaseResult:
    case, keep = args
    return run_case(case, None if keep is None else Path(keep) / case.key)


def run_cases(cases: Sequence[Case], workers: int | None = None, keep_dir: str | Path | None = None,
              on_result: Callable[[CaseResult], None] | None = None) -> list[CaseResult]:
    """Run the cases, ``workers`` at a time in separate processes (1: in this process).

    Results come back in the order of ``cases``.  ``on_result(result)`` is called as each
    finishes (for progress).
    """
    workers = min(len(cases), default_workers() if workers is None else workers) or 1
    keep = None if keep_dir is None else str(keep_dir)
    results: dict[int, CaseResult] = {}
    if workers == 1:
        for i, case in enumerate(cases):
            results[i] = _run_case_kept((case, keep))
            if on_result:
                on_result(results[i])
    else:
        from concurrent.futures import as_completed

        with process_pool(workers, PRELOAD) as pool:
            futures = {pool.submit(_run_case_kept, (case, keep)): i for i, case in enumerate(cases)}
            for fut in as_completed(futures):
                results[futures[fut]] = fut.result()
                if on_result:
                    on_result(results[futures[fut]])
    return [results[i] for i in range(len(cases))]
