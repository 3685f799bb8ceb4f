"""Lockstep speed of real ArduPilot Rover SITL flying the MuJoCo plant over the JSON protocol.

Run: ``ODRC_ARDUPILOT_ROVER=PATH python bench/ardupilot_speed.py [--scenario calm]
[--seconds 60] [--repeat 2] [--frame-rate HZ]``

Each run starts ``ardurover`` (:class:`hil.ardupilot_source.ArduPilotSource`), runs the
start-up in lockstep until it is armed in GUIDED, then ``--seconds`` of heading targets (the
scenario's reference shifted to start after the start-up), with a small local loop (the
run loop's order: measurement, exchange, step).  Reported per run: JSON frames per second
of wall time and x real time over the whole run (start-up included), the start-up length
in simulated seconds, and the same with the thread and ardurover on one CPU (the default)
and placed by the OS (``one_cpu=False``).  The machine's load average is printed: on a
shared machine the numbers move with it.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def one_run(scenario: str, seconds: float, one_cpu: bool, frame_rate: int | None, folder: Path) -> dict:
    from hil.ardupilot_source import ArduPilotSource
    from odrc.plant import Plant
    from odrc.runner import prepare_run
    from odrc.scenario import load_scenario

    setup = prepare_run(load_scenario(scenario))
    t0 = [math.inf]
    ref = setup.reference
    src = ArduPilotSource(one_cpu=one_cpu, frame_rate_hz=frame_rate, stream=open(os.devnull, "w"))
    with Plant(setup.plant) as plant:
        try:
            src.prepare(plant, dataclasses.replace(setup, reference=lambda t: ref(max(0.0, t - t0[0]))))
            src.start(folder)
            w0 = time.monotonic()
            startup = src.warmup(plant)
            t0[0] = plant.time
            k = 0
            while plant.time < t0[0] + seconds:
                plant.step(src.exchange(plant.measurement(), k, False))
                k += 1
            wall = time.monotonic() - w0
            frames = src.proto.counters.frames
            faults = {k: v for k, v in src.proto.summary()["faults"].items() if v}
            sim = plant.time
        finally:
            src.finish("completed", "")
    return {"frames_per_s": frames / wall, "rtf": sim / wall, "startup_s": startup, "sim_s": sim, "wall_s": wall,
            "faults": faults, "cpu": src.cpu}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="calm")
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--frame-rate", type=int, default=None, help="JSON frames per simulated s (default: physics rate)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="odrc-ardupilot-bench-") as tmp:
        for one_cpu in (True, False):
            for i in range(args.repeat):
                r = one_run(args.scenario, args.seconds, one_cpu, args.frame_rate, Path(tmp) / f"{one_cpu}-{i}")
                print(f"one_cpu={one_cpu!s:<5} run {i}: {r['frames_per_s']:7.0f} frames/s  {r['rtf']:5.1f}x real time  "
                      f"start-up {r['startup_s']:.2f} s simulated  ({r['sim_s']:.1f} s in {r['wall_s']:.2f} s wall, "
                      f"cpu {r['cpu']}, faults {r['faults'] or 'none'})  load {os.getloadavg()[0]:.2f}", flush=True)


if __name__ == "__main__":
    main()
