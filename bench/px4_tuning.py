"""PX4's heading controller for this hull: the identification the gains come from, and the
heading-step response before and after (hil/params/px4-odrc-auv.airframe, "Heading control
tuned"; docs/px4.md).

Run: ``ODRC_PX4_DIR=DIR python bench/px4_tuning.py [--figure docs/px4-tuning.png]``

1. Identification: the zigzag10 and zigzag20 scenarios (open-loop rudder, in-process) flown on
   the MuJoCo plant; a least-squares fit of r[k+1] = a r[k] + b delta[k] gives the first-order
   Nomoto K and T (the same fit as ``bench/ardupilot_tuning.py``, imported from it).
2. The gains that follow from K and T for PX4's Ackermann cascade (the rules in the airframe's
   comments and docs/px4.md), printed.
3. ``heading-steps`` (scenario seed, 100 s) flown by PX4 SITL with the stock gains (the
   airframe without its tuning section: airframe 4012's small-rover gains) and with the shipped
   airframe: per step the overshoot, the settling time into the 3 deg band (from when it stays
   there 10 s, or until the next step), the error just before the next step, the largest and the mean error
   over the 3 s before it; rms error, rms rudder, saturation, PX4's yaw minus the true heading.
   The figure shows both responses.

``--set NAME=VALUE`` (repeatable) flies the shipped airframe with those parameters changed
(``--only tuned``: that run alone): how the variations in the airframe's comments were measured.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

MARKER = "# --- Heading control tuned"
#: heading-steps: the reference changes at these times (s); the run ends at 100 s.
STEPS_S = (10.0, 50.0)
END_S = 100.0
#: the band of the issue's criterion (deg) and the window before each next step it is read over (s)
BAND_DEG, WINDOW_S = 3.0, 3.0
#: settled = inside the band from then on for this long (or until the next step)
SETTLE_HOLD_S = 10.0


def fly(airframe_text: str, folder: Path, extra: dict | None = None, seed: int | None = None):
    """heading-steps flown by PX4 with ``airframe_text`` as the project's airframe (ULog off)."""
    import hil.px4_firmware as fw
    from hil.px4_source import run_px4
    from odrc.recorder import read_log
    from odrc.scenario import load_scenario

    folder.mkdir(parents=True, exist_ok=True)
    frame = folder / "airframe"
    frame.write_text(airframe_text, encoding="utf-8")
    saved = fw.AIRFRAME
    fw.AIRFRAME = frame
    try:
        res = run_px4(load_scenario("heading-steps"), out_dir=folder / "run", plots=False, progress=False, ulog=False,
                      extra_params=extra, seed=seed, stream=open(os.devnull, "w"))
    finally:
        fw.AIRFRAME = saved
    return res, read_log(res.log_path)


def wrap_deg(x):
    return (np.asarray(x) + 180.0) % 360.0 - 180.0


def step_numbers(log) -> dict[str, float]:
    """Per hold (0 deg until 10 s, +30 until 50 s, -45 until 100 s): the numbers of the docstring."""
    t, psi, ref = log["t"], np.degrees(log["psi"]), np.degrees(log["psi_ref"])
    e = wrap_deg(psi - ref)
    out: dict[str, float] = {}
    edges = (0.0, *STEPS_S, END_S)
    for k in range(len(edges) - 1):
        t0, t1 = edges[k], edges[k + 1]
        hold = (t >= t0) & (t < t1 - 1e-9)
        target = float(ref[hold][-1])
        i = int(np.flatnonzero(hold)[-1])
        win = hold & (t >= t1 - WINDOW_S)
        out[f"{target:+.0f}: e just before t = {t1:g}"] = float(e[i])
        out[f"{target:+.0f}: max |e| over [{t1 - WINDOW_S:g}, {t1:g})"] = float(np.abs(e[win]).max())
        out[f"{target:+.0f}: mean e over [{t1 - WINDOW_S:g}, {t1:g})"] = float(e[win].mean())
        if k > 0:
            prev = float(ref[(t < t0)][-1])
            sgn = math.copysign(1.0, target - prev)
            out[f"{target:+.0f}: overshoot"] = float(max(0.0, (sgn * e[hold]).max()))
            inside = hold & (np.abs(e) <= BAND_DEG)
            idx = np.flatnonzero(hold)
            settle = math.nan
            for i in idx:                      # the first time from which it stays in the band for
                stay = hold & (t >= t[i]) & (t < min(t[i] + SETTLE_HOLD_S, t1 - 1e-9))    # 10 s (or to the step)
                if inside[i] and np.all(inside[stay]):
                    settle = float(t[i] - t0)
                    break
            out[f"{target:+.0f}: settling into +-{BAND_DEG:g} (s after the step)"] = settle
    m = (t >= 30) & (t < 50)
    out["px4_yaw - psi over [30, 50)"] = float(wrap_deg(np.degrees(log["px4_yaw"][m]) - psi[m]).mean())
    return out


def criterion_margin(log) -> float:
    """The smallest margin (deg) of the issue's criterion: 3 deg minus the largest |error| over the
    3 s before each next step (t = 10 and 50 s; the end of the run is no step)."""
    nums = step_numbers(log)
    return BAND_DEG - max(v for k, v in nums.items() if "max |e|" in k and not k.endswith(f"{END_S:g})"))


def gains(K: float, T: float, U: float = 2.0, rudder_max: float = math.radians(35.0)) -> dict[str, float]:
    """PX4 Ackermann gains from the first-order Nomoto K (1/s) and T (s) at speed U (docs/px4.md)."""
    L = U / abs(K)                                  # bicycle r = U delta / L  <=>  the hull's r = K delta
    r_max = abs(K) * rudder_max                     # the steady turn rate at full rudder
    p_rate = 2.0
    lag = T / (1 + abs(K) * p_rate)                 # the rate loop's time constant
    return {"RA_MAX_STR_ANG": rudder_max, "RA_WHEEL_BASE": L, "rate_max_deg_s": math.degrees(r_max),
            "accel_max_deg_s2": math.degrees(r_max / T), "RO_YAW_RATE_P": p_rate, "rate_lag_s": lag,
            "RO_YAW_P for damping 0.8": 1 / (4 * 0.64 * lag)}


def main() -> None:
    from hil.px4_firmware import AIRFRAME

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--figure", default=None, help="write the before/after figure here (PNG)")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="fly the shipped airframe with this parameter changed (repeatable)")
    ap.add_argument("--only", choices=("tuned",), default=None, help="fly the (changed) shipped airframe alone")
    ap.add_argument("--no-identify", action="store_true", help="skip the identification")
    ap.add_argument("--seed", type=int, default=None, help="run seed (default: the scenario's)")
    ap.add_argument("--keep", default=None, help="keep the runs in this folder")
    args = ap.parse_args()
    if not os.environ.get("ODRC_PX4_DIR"):
        raise SystemExit("ODRC_PX4_DIR is not set: PX4's SITL build folder (bin/px4 and etc/)")
    extra = {}
    for item in args.set:
        name, _, value = item.partition("=")
        extra[name] = float(value) if any(c in value for c in ".eE") else int(value)

    with tempfile.TemporaryDirectory(prefix="odrc-px4-tuning-") as tmp:
        tmp = Path(args.keep) if args.keep else Path(tmp)
        if not args.no_identify:
            from ardupilot_tuning import identify

            from odrc.controllers.pid import nomoto_first_order
            from odrc.scenario import load_scenario
            from odrc.scenario_objects import build_design

            print("design model (first-order Nomoto of the 2nd-order model): K = %.3f 1/s, T = %.2f s"
                  % nomoto_first_order(build_design(load_scenario("heading-steps")).model))
            for name in ("zigzag10", "zigzag20"):
                K, T = identify(name, tmp)
                print(f"identified on the plant from {name}: K = {K:.3f} 1/s, T = {T:.2f} s")
            print("gains from K = 0.41 1/s, T = 2.0 s (zigzag10, the smaller rudder):")
            for k, v in gains(0.41, 2.0).items():
                print(f"  {k:<26} {v:.3f}")
        text = AIRFRAME.read_text(encoding="utf-8")
        runs = [("PX4 stock (4012)", text.split(MARKER)[0], None), ("tuned (shipped)", text, extra or None)]
        if args.only:
            runs = runs[1:]
        results = {}
        for label, frame, ex in runs:
            res, log = fly(frame, tmp / label.split()[0], ex, args.seed)
            m = res.metrics
            results[label] = log
            print(f"\n{label}{' with ' + str(ex) if ex else ''}: status {m['status']} {m.get('message', '')}, "
                  f"start-up {m['startup_s']:.2f} s, rms error {math.degrees(m['rms_psi_e']):.2f} deg, "
                  f"rms rudder {math.degrees(m['rms_rudder']):.2f} deg, saturated "
                  f"{100 * m['saturated_fraction']:.1f} %, answer gaps {m['bridge']['faults']['answer_gaps']}, "
                  f"{m['rtf']:.1f}x real time")
            for k, v in step_numbers(log).items():
                print(f"  {k:<46} {v:+7.2f}")
            print(f"  criterion margin (3 deg - max |e| over the 3 s before t = 10, 50 s) "
                  f"{criterion_margin(log):+.2f} deg")
        if args.figure:
            from ardupilot_tuning import plot_step_responses

            plot_step_responses(results, "heading-steps flown by PX4 SITL (Offboard): stock rover gains vs tuned "
                                "for this hull", args.figure, [((0, 10), 0), ((10, 50), 30), ((50, 100), -45)],
                                BAND_DEG)


if __name__ == "__main__":
    main()
