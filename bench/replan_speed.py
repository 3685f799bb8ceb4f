"""Cost of receding-horizon ODRC (``odrc-rh``) against the k = 1 law's cost per control step.

Runs each scenario on the MuJoCo plant twice in this process, same seed: the k = 1 law
(``odrc-linear[-oracle]``) and receding-horizon ODRC (``odrc-rh[-oracle]``), timing every
``update`` call of the controller (time.perf_counter, BLAS limited to one thread as in
:func:`odrc.runner.run_scenario`).  Prints, per run:

* the k = 1 law's mean cost per step (the unit of the ratios below);
* the replans' wall time (mean, 99th percentile, max) from the controller's ReplanStats, and
  the ratios the issue asks for: mean replan / replan period (at most 0.20) and
  p99 replan / control period (below 1);
* the mean cost per step of odrc-rh, replans included, as a multiple of the k = 1 law's.

With ``--parts`` it also prints where index J (16) goes in both runs: the time means of
v^2, r^2, psi_e^2, psi_I^2 (Q = I in every shipped scenario) and R u^2, which sum to J, and the
receding-horizon controller's one-period prediction error (RMS over replans of the state at a
replan minus what the previous plan predicted for it).  ``--options`` passes options to
``odrc-rh`` (e.g. ``'{"horizon_s": 5}'`` or ``'{"rudder_penalty": 1e-9}'``).

Usage::

    python bench/replan_speed.py [--scenarios paper,storm] [--seed 1] [--duration 100] [--mode oracle|observer|both]
                                 [--parts] [--options JSON]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from odrc.recorder import read_log
from odrc.run_loop import run_loop
from odrc.runner import ControllerSource, prepare_run
from odrc.scenario import load_scenario


class TimedSource(ControllerSource):
    """A ControllerSource that times every controller update (s)."""

    def __init__(self, name: str, options: dict | None = None) -> None:
        super().__init__(name, options)
        self.step_s: list[float] = []

    def exchange(self, meas: Any, k: int, last: bool) -> float:
        if last:
            return float(meas.rudder_cmd)
        t0 = time.perf_counter()
        u = float(self.ctrl.update(meas.t, meas))
        self.step_s.append(time.perf_counter() - t0)
        return u


def timed_run(scenario: str, controller: str, seed: int, duration_s: float,
              options: dict | None = None) -> tuple[TimedSource, dict, dict]:
    """(source, metrics, parts of J) of one run."""
    sc = load_scenario(scenario)
    setup = prepare_run(sc, seed=seed, duration_s=duration_s)
    src = TimedSource(controller, options)
    with threadpool_limits(limits=1, user_api="blas"), tempfile.TemporaryDirectory() as out:
        res = run_loop(setup, src, out_dir=Path(out), title=controller, plots=False, progress=False,
                       labels={"scenario": scenario, "controller": controller, "seed": seed})
        log = read_log(res.log_path)
    t = log["t"]
    T = t[-1] - t[0]
    q = np.diag(setup.design.Q)
    parts = {k: q[i] * float(np.trapezoid(log[k] ** 2, t)) / T for i, k in enumerate(("v", "r", "psi_e", "psi_i"))}
    parts["R u^2"] = float(setup.design.R[0, 0]) * float(np.trapezoid(log["rudder"] ** 2, t)) / T
    return src, res.metrics, parts


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", default="paper,storm")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--duration", type=float, default=100.0)
    ap.add_argument("--mode", choices=("oracle", "observer", "both"), default="both")
    ap.add_argument("--parts", action="store_true", help="print where J goes and the prediction error")
    ap.add_argument("--options", default="{}", help="JSON options of odrc-rh")
    args = ap.parse_args()
    options = json.loads(args.options)
    parts_rows = []
    modes = ("oracle", "observer") if args.mode == "both" else (args.mode,)
    print(f"seed {args.seed}, {args.duration:g} s per run; times in ms")
    print(f"{'scenario':<14} {'mode':<9} {'k=1 step':>9} {'replans':>7} {'mean':>7} {'p99':>7} {'max':>7} "
          f"{'iter':>5} {'mean/period':>11} {'p99/dt':>7} {'rh step/k=1 step':>16} {'J k=1':>8} {'J rh':>8}")
    for scenario in args.scenarios.split(","):
        for mode in modes:
            suffix = "-oracle" if mode == "oracle" else ""
            lin, m_lin, p_lin = timed_run(scenario, f"odrc-linear{suffix}", args.seed, args.duration)
            rh, m_rh, p_rh = timed_run(scenario, f"odrc-rh{suffix}", args.seed, args.duration, options)
            parts_rows.append((scenario, mode, m_lin, p_lin, m_rh, p_rh, rh.ctrl.plan_stats))
            st = rh.ctrl.plan_stats
            step_k1 = float(np.mean(lin.step_s))
            wall = np.array(st.wall_s)
            dt, period = rh.ctrl.dt, rh.ctrl.replan_s
            # a replan happens at the first control step at or after replan_s: the true period
            period_eff = float(np.ceil(period / dt - 1e-9) * dt)
            print(f"{scenario:<14} {mode:<9} {1e3 * step_k1:9.4f} {st.replans:7d} {1e3 * wall.mean():7.2f} "
                  f"{1e3 * np.percentile(wall, 99):7.2f} {1e3 * wall.max():7.2f} {st.iterations_mean:5.2f} "
                  f"{wall.mean() / period_eff:11.4f} {np.percentile(wall, 99) / dt:7.3f} "
                  f"{np.mean(rh.step_s) / step_k1:16.1f} {m_lin['J']:8.4f} {m_rh['J']:8.4f}")
    print("mean/period: mean replan time / replan period (<= 0.20 asked); p99/dt: 99th percentile of the replan "
          "time / control period (< 1 asked); rh step/k=1 step: mean update cost of odrc-rh, replans included, "
          "over the k = 1 law's")
    if not args.parts:
        return
    print(f"\nwhere J goes (time means; J = their sum), odrc-rh options {options}")
    print(f"{'scenario':<14} {'mode':<9} {'law':<5} {'v^2':>7} {'r^2':>7} {'psi_e^2':>8} {'psi_I^2':>8} {'R u^2':>7} "
          f"{'J':>8} {'rms psi_e':>9} {'sat %':>6}   prediction rms v, r, psi_e, psi_I")
    for scenario, mode, m_lin, p_lin, m_rh, p_rh, st in parts_rows:
        for law, m, p in (("k=1", m_lin, p_lin), ("rh", m_rh, p_rh)):
            pred = "" if law == "k=1" else "   " + ", ".join(f"{e:.2g}" for e in st.prediction_rms)
            print(f"{scenario:<14} {mode:<9} {law:<5} " + " ".join(f"{p[k]:7.4f}" for k in ("v", "r"))
                  + f" {p['psi_e']:8.4f} {p['psi_i']:8.4f} {p['R u^2']:7.4f} {m['J']:8.4f} "
                  f"{np.degrees(m['rms_psi_e']):9.2f} {100 * m['saturated_fraction']:6.2f}{pred}")


if __name__ == "__main__":
    main()
