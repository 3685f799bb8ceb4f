"""PX4's yaw estimate against the true heading, per leg of ``heading-steps``, in calm water and in a sea.

Runs ``heading-steps`` (0 -> +30 deg at t = 10 s -> -45 deg at t = 50 s, 100 s) flown by PX4
SITL with the bridge's magnetometer field ``--mag-field`` (px4: PX4's own table at the origin,
the default of PX4 runs; wmm: WMM2025 at the origin, the field before issue 17; or N,E,D in
gauss), with the scenario's sea replaced by that of ``calm`` (no waves) or ``moderate``
(2 m, short-crested) or kept (``light``: heading-steps' own 1 m sea), and prints, per leg, the
mean and the rms of ``px4_yaw - psi`` (deg; ``log.csv``: PX4's ATTITUDE yaw in the plant's
frame minus the true heading).  Needs ``ODRC_PX4_DIR``.

    python bench/px4_yaw_bias.py [--seas calm,moderate] [--mag-field px4] [--seed N]
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
from pathlib import Path

import numpy as np

#: Seas of the bench: the ``[wave]`` section of this shipped scenario (None: heading-steps' own).
SEAS = {"calm": "calm", "light": None, "moderate": "moderate"}


def legs(steps, duration_s: float) -> list[tuple[float, float]]:
    """[t0, t1) of each leg of a reference schedule [[t, heading_deg], ...]."""
    times = [float(t) for t, _ in steps] + [duration_s]
    return [(a, b) for a, b in zip(times[:-1], times[1:]) if b > a]


def yaw_bias_per_leg(log, steps, duration_s: float) -> list[dict]:
    """Mean and rms of PX4's yaw minus the true heading (deg, wrapped) over each leg."""
    err = np.degrees(np.angle(np.exp(1j * (np.asarray(log["px4_yaw"]) - np.asarray(log["psi"])))))
    t = np.asarray(log["t"])
    out = []
    for t0, t1 in legs(steps, duration_s):
        w = (t >= t0) & (t < t1 if t1 < duration_s else t <= t1) & np.isfinite(err)
        out.append({"t0": t0, "t1": t1, "n": int(w.sum()), "mean_deg": float(err[w].mean()),
                    "rms_deg": float(np.sqrt(np.mean(err[w] ** 2)))})
    return out


def run(sea: str, mag_field: str, seed: int | None, out_dir: Path, mag_bias_std: float | None = None):
    from dataclasses import replace

    from hil.bridge import BridgeConfig
    from hil.firmware_source import run_source
    from hil.px4_source import Px4Source
    from hil.sensors import SensorNoise
    from odrc.recorder import read_log
    from odrc.scenario import load_scenario

    sc = load_scenario("heading-steps")
    if SEAS[sea] is not None:
        sc = sc.with_overrides({"wave": dict(load_scenario(SEAS[sea]).sections["wave"])})
    noise = SensorNoise() if mag_bias_std is None else replace(SensorNoise(), mag_bias_std=mag_bias_std)
    src = Px4Source(ulog=False, config=BridgeConfig(noise=noise, mag_field=mag_field))
    result = run_source(sc, src, "px4", out_dir=out_dir, seed=seed, plots=False, progress=False)
    duration = float(sc.sections["run"]["duration_s"])
    return result, yaw_bias_per_leg(read_log(result.log_path), sc.sections["reference"]["steps"], duration)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seas", default="calm,moderate", help=f"comma-separated: {', '.join(SEAS)}")
    ap.add_argument("--mag-field", default="px4", metavar="px4|wmm|N,E,D")
    ap.add_argument("--mag-bias-std", type=float, default=None, metavar="GAUSS",
                    help="the magnetometer's constant bias (default: SensorNoise's)")
    ap.add_argument("--seed", type=int, default=None, help="run seed (default: the scenario's)")
    ap.add_argument("--keep", default=None, metavar="DIR", help="keep the runs in DIR")
    args = ap.parse_args()
    if not os.environ.get("ODRC_PX4_DIR"):
        raise SystemExit("ODRC_PX4_DIR is not set: PX4's SITL build folder (bin/px4 and etc/)")
    seas = [s.strip() for s in args.seas.split(",") if s.strip()]
    for s in seas:
        if s not in SEAS:
            raise SystemExit(f"--seas: {s!r}: expected one of {', '.join(SEAS)}")
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(args.keep) if args.keep else Path(tmp)
        print(f"--mag-field {args.mag_field}, seed {args.seed}; px4_yaw - psi (deg) per leg: mean (rms)")
        print("| sea | field | 0-10 s (hold 0) | 10-50 s (+30 deg) | 50-100 s (-45 deg) | status, x real time |")
        print("|---|---|---|---|---|---|")
        for sea in seas:
            result, rows = run(sea, args.mag_field, args.seed, base / sea, args.mag_bias_std)
            m = result.metrics
            cells = " | ".join(f"{r['mean_deg']:+.3f} ({r['rms_deg']:.3f})" for r in rows)
            decl = math.degrees(math.atan2(*reversed(m["bridge"]["mag_field_ned_gauss"][:2])))
            print(f"| {sea} | {args.mag_field} (decl {decl:.3f}) | {cells} | {result.status}, {m['rtf']:.1f}x |",
                  flush=True)


if __name__ == "__main__":
    main()
