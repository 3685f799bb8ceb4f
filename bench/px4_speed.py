"""Lockstep speed of PX4 SITL through ``odrc run --controller px4``, beside our own autopilot.

Runs the ``calm`` scenario for ``--duration`` simulated seconds with PX4 (ULog off and on;
PX4 and this process on one shared CPU, the default since the runs repeat to the bit, or on two) and with our autopilot over MAVLink (``--controller mavlink``), and
prints for each: x real time, the start-up (simulated and wall), CPU seconds of each side and
the bridge's lockstep counters.  Needs ``ODRC_PX4_DIR``.  Speed is machine- and load-dependent:
read the ratios, not the absolute numbers.

    python bench/px4_speed.py [--duration 60]
"""

from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--scenario", default="calm")
    args = ap.parse_args()
    if not os.environ.get("ODRC_PX4_DIR"):
        raise SystemExit("ODRC_PX4_DIR is not set: PX4's SITL build folder (bin/px4 and etc/)")
    from hil.cli import run_mavlink
    from hil.px4_source import run_px4
    from odrc.scenario import load_scenario

    sc = load_scenario(args.scenario)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, kw in (("px4 ulog off", dict(ulog=False)), ("px4 ulog off, two cpus", dict(ulog=False, one_cpu=False)),
                         ("px4 ulog on", dict(ulog=True))):
            r = run_px4(sc, duration_s=args.duration, out_dir=Path(tmp) / name.replace(" ", "_").replace(",", ""),
                        plots=False, progress=False, **kw)
            m = r.metrics
            b = m["bridge"]
            rows.append((name, r.status, m["rtf"], m["startup_s"], m["startup_wall_s"], m["px4"]["cpu_s"]["px4"],
                         m["px4"]["cpu_s"]["odrc"], m["wall_s"],
                         f"answers {b['round_trips']}, waits without answer {b['steps_without_answer']}, "
                         f"not waited {b['steps_not_waited']}, faults {b['faults']['answer_gaps']}"))
        r = run_mavlink(sc, duration_s=args.duration, out_dir=Path(tmp) / "mavlink", plots=False, progress=False)
        rows.append(("our autopilot (mavlink)", r.status, r.metrics["rtf"], None, None, None, None,
                     r.metrics["wall_s"], ""))
    print(f"{args.scenario}, {args.duration:g} s simulated")
    print(f"{'run':<26}{'status':<11}{'x real':>7}{'start-up s':>11}{'(wall)':>8}{'cpu px4':>8}{'cpu odrc':>9}"
          f"{'wall':>7}  lockstep")
    for name, st, rtf, su, suw, cp, co, wall, note in rows:
        f = lambda x, w, d=2: f"{x:>{w}.{d}f}" if x is not None else f"{'-':>{w}}"  # noqa: E731
        print(f"{name:<26}{st:<11}{f(rtf, 7, 1)}{f(su, 11)}{f(suw, 8)}{f(cp, 8)}{f(co, 9)}{f(wall, 7, 1)}  {note}")
    px4 = rows[0][2]
    print(f"ratio our autopilot / px4 (ulog off): {rows[-1][2] / px4:.1f}; two cpus / one: {rows[1][2] / px4:.2f}; "
          f"ulog on / off: {rows[2][2] / px4:.2f}")


if __name__ == "__main__":
    main()
