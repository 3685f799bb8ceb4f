"""Several plants in one process: N plants stepped in N threads against the same N one after the other.

Run: ``python bench/plant_threads.py [--plants 2] [--seconds 300] [--per-control 10] [--repeat 3]
[--callback compiled|python]``

Each plant is the full plant of ``bench/plant_speed.py`` (coefficient model, 10 wave
components, Gauss-Markov current, a rudder command every 10 steps), stepped without reading
measurements.  Baseline: the ``--plants`` plants one after the other in this thread.  Then the
same plants, each in its own thread, started together.  With the compiled callback
(``odrc.plant.fastpath``) ``mj_step`` runs without the GIL, so on N free CPUs the threads can
approach N times the baseline; the Python callback takes the GIL on every call.  Both in one
process, interleaved, the fastest of ``--repeat`` rounds each; printed: wall seconds and the
ratio baseline / threads (above 1: the threads were faster).
"""

from __future__ import annotations

import argparse
import dataclasses
import threading
import time

from plant_speed import make_config, run_plant_no_measure


def one_after_the_other(config, n: int, seconds: float, per_control: int) -> float:
    t0 = time.monotonic()
    for _ in range(n):
        run_plant_no_measure(config, seconds, per_control)
    return time.monotonic() - t0


def in_threads(config, n: int, seconds: float, per_control: int) -> float:
    errors: list[BaseException] = []

    def work() -> None:
        try:
            run_plant_no_measure(config, seconds, per_control)
        except BaseException as exc:          # a failed thread must fail the bench, not vanish
            errors.append(exc)

    threads = [threading.Thread(target=work) for _ in range(n)]
    t0 = time.monotonic()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    wall = time.monotonic() - t0
    if errors:
        raise errors[0]
    return wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plants", type=int, default=2, help="plants (and threads), >= 2")
    ap.add_argument("--seconds", type=float, default=300.0, help="simulated seconds per plant")
    ap.add_argument("--per-control", type=int, default=10, help="physics steps per control step")
    ap.add_argument("--repeat", type=int, default=3, help="rounds; the fastest of each counts")
    ap.add_argument("--callback", choices=("compiled", "python"), default="compiled")
    a = ap.parse_args()
    if a.plants < 2:
        raise SystemExit(f"--plants = {a.plants}: expected 2 or more")
    config = dataclasses.replace(make_config("rk4", 10), callback=a.callback)
    if a.callback == "compiled":
        from odrc.plant import fastpath
        if not fastpath.available():
            raise SystemExit("--callback compiled: numba is missing or the callback cannot be built")
    run_plant_no_measure(config, 1.0, a.per_control)          # compile / warm up outside the timing
    best = {"serial": float("inf"), "threads": float("inf")}
    for _ in range(max(1, a.repeat)):
        best["serial"] = min(best["serial"], one_after_the_other(config, a.plants, a.seconds, a.per_control))
        best["threads"] = min(best["threads"], in_threads(config, a.plants, a.seconds, a.per_control))
    print(f"{a.plants} plants x {a.seconds:g} s simulated, {a.callback} callback, fastest of {a.repeat}")
    print(f"  one after the other  {best['serial']:7.3f} s")
    print(f"  {a.plants} threads at once   {best['threads']:7.3f} s")
    print(f"  ratio (serial / threads): {best['serial'] / best['threads']:.2f}x")


if __name__ == "__main__":
    main()
