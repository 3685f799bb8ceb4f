"""Lockstep speed of real ArduPilot Rover SITL flying the MuJoCo plant over the JSON protocol.

Run: ``ODRC_ARDUPILOT_ROVER=PATH python bench/ardupilot_speed.py [--scenario heading-steps]
[--seconds 100] [--repeat 2] [--frame-rate HZ] [--placement]``

Default: the ``odrc run`` paths side by side in one invocation, each ``--repeat`` times on
the same scenario and seed: ``--controller ardupilot`` (:func:`hil.ardupilot_source.run_ardupilot`:
ArduPilot Rover SITL in strict lockstep over the JSON backend; x real time over the
scenario, over the whole run with the start-up, and its lost frames: repeated + skipped
frames and every other fault of the link), ``--controller mavlink`` (our own autopilot in a
second process in strict lockstep over MAVLink, :func:`hil.cli.run_mavlink`) and the
in-process ``odrc`` controller.  Exit code 1 if ArduPilot ran below 10x real time or lost a
frame.

``--placement``: the older measurement below, on the source alone.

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


def side_by_side(scenario: str, seconds: float, repeat: int, folder: Path) -> int:
    """ArduPilot, our autopilot over MAVLink and the in-process controller on one scenario."""
    from hil.ardupilot_source import run_ardupilot
    from hil.cli import run_mavlink
    from odrc.runner import run_scenario
    from odrc.scenario import load_scenario

    sc = load_scenario(scenario)
    quiet = open(os.devnull, "w")
    worst_rtf, lost_total = float("inf"), 0
    for i in range(repeat):
        w0 = time.monotonic()
        ap = run_ardupilot(sc, duration_s=seconds, out_dir=folder / f"ardupilot-{i}", seed=1, plots=False,
                           progress=False, stream=quiet)
        whole = time.monotonic() - w0
        m = ap.metrics
        faults = m["ardupilot"]["json"]["faults"]
        lost = faults["repeated_frames"] + faults["skipped_frames"]
        lost_total += lost + m.get("lockstep_faults", 0)
        worst_rtf = min(worst_rtf, m["rtf"])
        mv = run_mavlink(sc, duration_s=seconds, out_dir=folder / f"mavlink-{i}", seed=1, plots=False,
                         progress=False, stream=quiet)
        ip = run_scenario(sc, controller="odrc", duration_s=seconds, seed=1, out_dir=folder / f"odrc-{i}", plots=False,
                          progress=False, stream=quiet)
        print(f"run {i}: ardupilot {m['rtf']:5.1f}x real time over the scenario ({m['status']}), "
              f"{(m['sim_s'] + m['startup_s']) / whole:5.1f}x with the start-up ({m['startup_s']:.1f} s simulated), "
              f"lost frames {lost} (repeated {faults['repeated_frames']}, skipped {faults['skipped_frames']}), "
              f"all link faults {m.get('lockstep_faults')}, {m['ardupilot']['json']['counters']['frames']} frames | "
              f"our autopilot (mavlink, strict lockstep) {mv.metrics['rtf']:5.1f}x ({mv.metrics['status']}) | "
              f"in-process odrc {ip.metrics['rtf']:6.1f}x | load {os.getloadavg()[0]:.2f}", flush=True)
    ok = worst_rtf >= 10.0 and lost_total == 0
    print(f"ardupilot: slowest {worst_rtf:.1f}x real time (target >= 10x), lost frames + link faults {lost_total} "
          f"(target 0): {'PASS' if ok else 'FAIL'}")
    return 0 if ok else 1


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="heading-steps")
    ap.add_argument("--seconds", type=float, default=100.0)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--frame-rate", type=int, default=None, help="JSON frames per simulated s (default: physics rate)")
    ap.add_argument("--placement", action="store_true", help="one CPU vs OS placement on the source alone")
    args = ap.parse_args()
    if not args.placement:
        with tempfile.TemporaryDirectory(prefix="odrc-ardupilot-bench-") as tmp:
            sys.exit(side_by_side(args.scenario, args.seconds, args.repeat, Path(tmp)))
    with tempfile.TemporaryDirectory(prefix="odrc-ardupilot-bench-") as tmp:
        for one_cpu in (True, False):
            for i in range(args.repeat):
                r = one_run(args.scenario, args.seconds, one_cpu, args.frame_rate, Path(tmp) / f"{one_cpu}-{i}")
                print(f"one_cpu={one_cpu!s:<5} run {i}: {r['frames_per_s']:7.0f} frames/s  {r['rtf']:5.1f}x real time  "
                      f"start-up {r['startup_s']:.2f} s simulated  ({r['sim_s']:.1f} s in {r['wall_s']:.2f} s wall, "
                      f"cpu {r['cpu']}, faults {r['faults'] or 'none'})  load {os.getloadavg()[0]:.2f}", flush=True)


if __name__ == "__main__":
    main()
