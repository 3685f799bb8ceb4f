"""Sweep throughput: local processes with 1 and 2 workers, and a local Dask cluster of 2 workers.

    python bench/sweep_speed.py [--runs 80] [--duration 60] [--workers 2]

Each backend first runs one short warm-up run per worker (process start, imports, the
numba compilation of the plant's fast path where numba is installed), which is
reported as start-up and kept out of the rates; then the same grid of runs (ODRC and LQR on
the moderate sea, varied H1/3 and direction), timed from the first submission to the last
result.  Prints runs per minute, how many cores the runs got (CPU time of the runs / wall
time) next to how busy the whole machine was, the speed-up of N workers over 1 (target >= 1.8 for 2 workers
on 2 cores), the Dask / local ratio (target within 20 %), and checks that all three backends
produced the same rows.
"""

from __future__ import annotations

import argparse
import functools
import os
import sys
import time

from odrc.scenario import load_scenario
from odrc.sweep.grid import grid_from_options
from odrc.sweep.local import LocalBackend
from odrc.sweep.point import TIMING_COLUMNS, run_point


def timed_point(spec, base) -> dict:
    """run_point plus the CPU time the run took in its worker (s)."""
    c0 = time.process_time()
    row = run_point(spec, base)
    row["cpu_s"] = time.process_time() - c0
    return row


def busy_cores():
    """(busy, total) jiffies of the whole machine from /proc/stat, or None off Linux."""
    try:
        with open("/proc/stat") as fh:
            vals = [int(x) for x in fh.readline().split()[1:]]
    except OSError:
        return None
    idle = vals[3] + vals[4]
    return sum(vals) - idle, sum(vals)


def measure(backend, specs, warmup, base) -> dict:
    fn = functools.partial(timed_point, base=base)
    t0 = time.monotonic()
    with backend as be:
        client = getattr(be, "client", None)
        if client is not None:  # Dask may put every warm-up task on one worker: warm each
            client.run(timed_point, warmup[0], base)
        else:
            list(be.map_unordered(fn, warmup))
        t1, s1 = time.monotonic(), busy_cores()
        rows = list(be.map_unordered(fn, specs))
        t2, s2 = time.monotonic(), busy_cores()
    bad = [r for r in rows if r["status"] != "completed"]
    if bad:
        raise SystemExit(f"run failed: {bad[0]['run_id']}: {bad[0]['message']}")
    ncpu = os.cpu_count() or 1
    machine = ncpu * (s2[0] - s1[0]) / (s2[1] - s1[1]) if s1 and s2 and s2[1] > s1[1] else float("nan")
    ours = sum(r["cpu_s"] for r in rows) / (t2 - t1)
    return {"startup_s": t1 - t0, "wall_s": t2 - t1, "rate": 60.0 * len(rows) / (t2 - t1),
            "cores": f"runs used {ours:.2f} cores, the machine {machine:.2f} of {ncpu}",
            "rows": {r["run_id"]: {k: v for k, v in r.items() if k not in TIMING_COLUMNS + ("cpu_s",)}
                     for r in rows}}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=80, help="runs per backend (even: ODRC and LQR pairs)")
    ap.add_argument("--duration", type=float, default=60.0, help="simulated seconds per run")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--no-dask", action="store_true")
    args = ap.parse_args()

    base = load_scenario("moderate")
    n_points = max(1, args.runs // 2)
    hs = ",".join(f"{0.5 + 5.5 * i / max(1, n_points - 1):.3f}" for i in range(n_points))
    specs = grid_from_options(base, controllers=["odrc", "lqr"], duration_s=args.duration, hs=hs,
                              wave_dir="45").specs()
    warm = grid_from_options(base, controllers=["lqr"], duration_s=1.0, hs="1", seeds=args.workers).specs()
    print(f"{len(specs)} runs of {args.duration:g} s (ODRC and LQR, moderate sea); {os.cpu_count()} CPUs; "
          f"load average {os.getloadavg()[0]:.2f} at start", flush=True)

    one = measure(LocalBackend(1), specs, warm[:1], base)
    print(f"local, 1 worker  : {one['wall_s']:6.1f} s  {one['rate']:6.1f} runs/min  (start-up {one['startup_s']:.1f} s; {one['cores']})",
          flush=True)
    many = measure(LocalBackend(args.workers), specs, warm, base)
    ratio = many["rate"] / one["rate"]
    print(f"local, {args.workers} workers : {many['wall_s']:6.1f} s  {many['rate']:6.1f} runs/min  "
          f"(start-up {many['startup_s']:.1f} s; {many['cores']})\n    speed-up x{ratio:.2f} over 1 worker "
          f"({'meets' if ratio >= 1.8 else 'BELOW'} the 1.8 target)", flush=True)
    same = one["rows"] == many["rows"]
    if not args.no_dask:
        try:
            from odrc.sweep.cluster import DaskBackend
            dask = measure(DaskBackend(args.workers), specs, warm, base)
        except Exception as exc:  # noqa: BLE001 - report and go on
            print(f"dask: not measured ({type(exc).__name__}: {exc})")
        else:
            r = dask["rate"] / many["rate"]
            print(f"dask, {args.workers} workers  : {dask['wall_s']:6.1f} s  {dask['rate']:6.1f} runs/min  "
                  f"(start-up {dask['startup_s']:.1f} s; {dask['cores']})\n    {r:.2f} x local with {args.workers} workers "
                  f"({'within' if abs(r - 1) <= 0.2 else 'OUTSIDE'} 20 %)")
            same = same and dask["rows"] == many["rows"]
    print(f"rows identical across backends (timing columns aside): {same}")
    print("(runs using fewer cores than the workers means other processes took the rest: the rates are skewed)")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
