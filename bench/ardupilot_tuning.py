"""ArduPilot's heading controller for this hull: the identification the gains come from, and the
heading-step response before and after (hil/params/ardurover-boat.parm, "Heading control tuned").

Run: ``ODRC_ARDUPILOT_ROVER=PATH python bench/ardupilot_tuning.py [--figure docs/ardupilot-tuning.png]``

1. Identification: the zigzag10 and zigzag20 scenarios (open-loop rudder, in-process) flown on
   the MuJoCo plant; a least-squares fit of r[k+1] = a r[k] + b delta[k] on their logs gives the
   first-order Nomoto K = b / (1 - a) and T = -dt / ln a (printed beside the design model's
   :func:`odrc.controllers.pid.nomoto_first_order`).
2. The gains that follow from K and T (the rules in the parameter file's comments).
3. ``heading-steps`` (scenario seed, 100 s) flown by ardurover with ArduPilot's default
   steering gains and EKF noise (the boat file without its tuning section) and with the
   shipped file: the error just before each step and its mean over the 10 s before, the
   overshoot of each step, rms error, rms rudder, saturation, and ArduPilot's yaw minus the
   true heading over 30-50 s.  The figure shows both responses.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

MARKER = "# --- Heading control tuned"


def read_log(folder: Path) -> dict[str, np.ndarray]:
    rows = list(csv.DictReader(open(folder / "log.csv")))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def identify(name: str, folder: Path) -> tuple[float, float]:
    from odrc.runner import run_scenario
    from odrc.scenario import load_scenario

    run_scenario(load_scenario(name), out_dir=folder / name, plots=False, progress=False, stream=open(os.devnull, "w"))
    log = read_log(folder / name)
    r, d, dt = log["r"], log["rudder"], float(log["t"][1] - log["t"][0])
    a, b = np.linalg.lstsq(np.c_[r[:-1], d[:-1]], r[1:], rcond=None)[0]
    return float(b / (1 - a)), float(-dt / math.log(a))


def fly(boat_file: Path, folder: Path):
    import hil.ardupilot_firmware as fw
    from hil.ardupilot_source import run_ardupilot
    from odrc.scenario import load_scenario

    saved = fw.BOAT_PARAMS
    fw.BOAT_PARAMS = boat_file
    try:
        res = run_ardupilot(load_scenario("heading-steps"), out_dir=folder, plots=False, progress=False,
                            stream=open(os.devnull, "w"))
    finally:
        fw.BOAT_PARAMS = saved
    return res, read_log(folder)


def step_numbers(log) -> dict[str, float]:
    t, psi, ref = log["t"], np.degrees(log["psi"]), np.degrees(log["psi_ref"])
    e = (psi - ref + 180) % 360 - 180
    out = {}
    for ts in (10.0, 50.0, 100.0):
        i = int(np.searchsorted(t, ts - 1e-9)) - 1
        out[f"e({ts:g}-)"] = float(e[i])
        m = (t >= ts - 10) & (t < ts)
        out[f"mean e [{ts - 10:g},{ts:g})"] = float(e[m].mean())
    out["overshoot of +30 step"] = float(psi[(t > 10) & (t < 50)].max() - 30)
    out["overshoot of -45 step"] = float(-45 - psi[t > 50].min())
    m = (t >= 30) & (t < 50)
    out["ap_yaw - psi [30,50)"] = float(((np.degrees(log["ap_yaw"][m]) - psi[m] + 180) % 360 - 180).mean())
    return out


def plot_step_responses(results: dict, title: str, path: str, bands, band_deg: float = 3.0) -> None:
    """Heading and rudder of each flight of ``results`` ({label: log}) against the reference,
    with a +-``band_deg`` band around each held heading of ``bands`` ([((t0, t1), deg), ...])."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for label, log in results.items():
        ax1.plot(log["t"], np.degrees(log["psi"]), label=label)
        ax2.plot(log["t"], np.degrees(log["rudder"]), label=label)
    log = next(iter(results.values()))
    ax1.plot(log["t"], np.degrees(log["psi_ref"]), "k--", lw=1, label="reference")
    for (t0, t1), y in bands:
        ax1.fill_between([t0, t1], y - band_deg, y + band_deg, color="0.88", zorder=0)
    ax1.set_ylabel("heading (deg)")
    ax1.legend(loc="lower left")
    ax1.set_title(title)
    ax2.set_ylabel("rudder (deg)")
    ax2.set_xlabel("t (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    print(f"\nfigure: {path}")


def main() -> None:
    from hil.ardupilot_firmware import BOAT_PARAMS

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--figure", default=None, help="write the before/after figure here (PNG)")
    args = ap.parse_args()
    from odrc.controllers.pid import nomoto_first_order
    from odrc.scenario import load_scenario
    from odrc.scenario_objects import build_design

    with tempfile.TemporaryDirectory(prefix="odrc-ardupilot-tuning-") as tmp:
        tmp = Path(tmp)
        print("design model (first-order Nomoto of the 2nd-order model): K = %.3f 1/s, T = %.2f s"
              % nomoto_first_order(build_design(load_scenario("heading-steps")).model))
        for name in ("zigzag10", "zigzag20"):
            K, T = identify(name, tmp)
            print(f"identified on the plant from {name}: K = {K:.3f} 1/s, T = {T:.2f} s")
        K, T, rudder_max, speed_scale = 0.41, 2.0, math.radians(35.0), 0.5
        a = abs(K) * rudder_max * speed_scale
        print(f"gains from K = {K}, T = {T} s: a = K x {rudder_max:.3f} x {speed_scale} = {a:.3f} rad/s per unit; "
              f"FF = 1/a = {1 / a:.1f}; rate lag T/(1 + a P) at P = 6: {T / (1 + 6 * a):.2f} s; "
              f"ANG_P for damping 0.8: {1 / (4 * 0.64 * T / (1 + 6 * a)):.2f}")
        text = BOAT_PARAMS.read_text(encoding="utf-8")
        before = tmp / "ardurover-boat-defaults.parm"
        before.write_text(text.split(MARKER)[0], encoding="utf-8")
        results = {}
        for label, path in (("ArduPilot defaults", before), ("tuned (shipped)", BOAT_PARAMS)):
            res, log = fly(path, tmp / label.split()[0])
            m = res.metrics
            results[label] = log
            nums = step_numbers(log)
            print(f"\n{label}: status {m['status']}, rms error {math.degrees(m['rms_psi_e']):.2f} deg, rms rudder "
                  f"{math.degrees(m['rms_rudder']):.2f} deg, saturated {100 * m['saturated_fraction']:.1f} %, "
                  f"lockstep faults {m.get('lockstep_faults')}, {m['rtf']:.1f}x real time")
            for k, v in nums.items():
                print(f"  {k:<24} {v:+7.2f} deg")
        if args.figure:
            bands = [((10, 50), 30), ((50, 100), -45)]
            plot_step_responses(results, "heading-steps flown by ArduPilot Rover SITL: default gains vs tuned for "
                                "this hull", args.figure, bands)


if __name__ == "__main__":
    main()
