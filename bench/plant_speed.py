"""Real-time factor of the full plant against the same MJCF without the hydrodynamics callback.

Run: ``python bench/plant_speed.py [--seconds 60] [--integrator rk4|euler] [--components 10]
[--callback both|python|compiled] [--clock wall|cpu] [--strips 20] [--dof 3|6]``

Full plant: coefficient model (signed), 10 wave components with encounter "follow", current
with Gauss-Markov speed and direction, a rudder command changed every 10 steps (25 Hz
control), measurement every control step.  Baseline: the same configured MjModel stepped in
a plain Python loop with the same rudder commands and no callback; gravity is switched off
there so the uncontrolled hull coasts instead of landing on the seabed (contact would slow the
baseline and flatter the ratio).  All in one process, one after the other, each the fastest
of ``--repeat`` interleaved runs.  The plant runs with each hydrodynamics callback
(``PlantConfig.callback``), both running odrc.plant.kernel: as Python, and compiled by
``odrc.plant.fastpath`` (needs numba; its one-off compile is reported separately and is not
part of the timed runs).  ``--clock cpu`` times with the process's CPU time instead of the
wall clock: steadier on a machine shared with other work (time waiting for a core is not
counted).

Strip theory: the same plant with ``load = "strip"`` (odrc.strip_theory: ``--strips`` strips x
``--components`` components at every evaluation, 4 per RK4 step), timed with each callback
too; ``--strips 0`` leaves it out.  ``--dof 6``: every plant variant with six degrees of
freedom (``PlantConfig.dof``, odrc.six_dof in the kernel; the strip axis BG above the CG).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time

import mujoco
import numpy as np

from odrc.current import CurrentConfig
from odrc.model import coefficient_model
from odrc.plant import Plant, PlantConfig, WaveConfig, load_model
from odrc.waves import discretise_spectrum, froude_krylov_gains


def make_config(integrator: str, n_components: int, strips: int = 0, dof: int = 3) -> PlantConfig:
    """The benchmark plant; ``strips`` > 0: load mode "strip" with that many strips."""
    comps = discretise_spectrum(None, 0.3, 2.0, n_components, seed=1, significant_height_m=2.0)
    gains = froude_krylov_gains(comps.omega, comps.amplitude_m, 5.0, 6.62)
    load = dict(load="strip", strips=strips) if strips > 0 else {}
    wave = WaveConfig(comps.omega, gains, comps.phase_rad, direction_rad=math.radians(30), encounter="follow",
                      amplitudes_m=comps.amplitude_m, **load)
    current = CurrentConfig(0.3, math.radians(90), speed_std_m_s=0.05, direction_std_rad=0.1, time_constant_s=60.0, seed=3)
    return PlantConfig(coefficient_model(reading="signed"), integrator=integrator, wave=wave, current=current,
                       dof=dof)


def rudder_schedule(n_control: int) -> np.ndarray:
    return math.radians(20.0) * np.sin(0.05 * np.arange(n_control))


def run_plant(config: PlantConfig, seconds: float, per_control: int, measure: bool = True,
              clock=time.monotonic) -> tuple[float, float]:
    """Step the plant with a rudder schedule, reading a measurement each control period if ``measure``."""
    with Plant(config) as plant:
        n_control = int(round(seconds / (plant.dt * per_control)))
        cmds = rudder_schedule(n_control).tolist()
        t0 = clock()
        for c in cmds:
            plant.step(c, per_control)
            if measure:
                plant.measurement()
        wall = clock() - t0
        return plant.time, wall


def run_plant_no_measure(config: PlantConfig, seconds: float, per_control: int,
                         clock=time.monotonic) -> tuple[float, float]:
    return run_plant(config, seconds, per_control, measure=False, clock=clock)


def run_bare(config: PlantConfig, seconds: float, per_control: int, clock=time.monotonic) -> tuple[float, float]:
    m = load_model(config)
    m.opt.gravity[:] = 0.0
    d = mujoco.MjData(m)
    d.qpos[2] = -config.start_depth_m
    d.qvel[0] = config.speed_m_s
    h = m.opt.timestep
    n_control = int(round(seconds / (h * per_control)))
    cmds = rudder_schedule(n_control).tolist()
    rate = config.rudder_rate_rad_s
    assert mujoco.get_mjcb_control() is None
    t0 = clock()
    for c in cmds:
        for _ in range(per_control):
            u = (c - d.act[0]) / h
            d.ctrl[0] = max(-rate, min(rate, u))
            mujoco.mj_step(m, d)
    wall = clock() - t0
    return d.time, wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="simulated seconds per run")
    ap.add_argument("--integrator", choices=("rk4", "euler"), default="rk4")
    ap.add_argument("--components", type=int, default=10)
    ap.add_argument("--per-control", type=int, default=10, help="physics steps per control step")
    ap.add_argument("--repeat", type=int, default=3,
                    help="runs of each variant; the fastest counts (the machine is shared)")
    ap.add_argument("--callback", choices=("both", "python", "compiled"), default="both",
                    help="hydrodynamics callback(s) to time")
    ap.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                    help="wall clock, or the process's CPU time (steadier on a shared machine)")
    ap.add_argument("--strips", type=int, default=20, help="strips of the strip-theory case (0: no such case)")
    ap.add_argument("--dof", type=int, choices=(3, 6), default=3, help="degrees of freedom of the plant")
    a = ap.parse_args()
    clock = time.monotonic if a.clock == "wall" else time.process_time
    cfg = make_config(a.integrator, a.components, dof=a.dof)
    steps = int(round(a.seconds / cfg.physics_dt_s))
    print(f"mujoco {mujoco.__version__}, integrator {a.integrator}, dt {cfg.physics_dt_s} s, "
          f"{a.components} wave components (follow), Gauss-Markov current, {steps} steps, {a.clock} clock, "
          f"dof {a.dof}")
    variants = ["python", "compiled"] if a.callback == "both" else [a.callback]
    if "compiled" in variants:
        from odrc.plant import fastpath
        t0 = time.monotonic()
        if not fastpath.available():
            print("compiled callback unavailable (numba missing or not buildable): timing the Python one only")
            variants = [v for v in variants if v != "compiled"] or ["python"]
        else:
            print(f"compiled callback: numba compile {time.monotonic() - t0:.2f} s (once per process)")
    runs = [("bare MJCF, no callback  ", run_bare, cfg)]
    for v in variants:
        c = dataclasses.replace(cfg, callback=v)
        runs += [(f"{v:8s} full plant + measurement", run_plant, c),
                 (f"{v:8s} full plant, step only   ", run_plant_no_measure, c)]
        if a.strips > 0:
            cs = dataclasses.replace(make_config(a.integrator, a.components, a.strips, a.dof), callback=v)
            runs += [(f"{v:8s} strip theory ({a.strips} strips) + meas.", run_plant, cs),
                     (f"{v:8s} strip theory ({a.strips} strips), step only", run_plant_no_measure, cs)]
    best = {}
    for _ in range(max(1, a.repeat)):   # interleaved, so that a load change hits every variant
        for label, run, c in runs:
            sim, wall = run(c, a.seconds, a.per_control, clock=clock)
            best[label] = min(best.get(label, math.inf), wall / sim)
    spr_b = best[runs[0][0]]
    for label, _, _ in runs:
        spr = best[label]
        ratio = "" if label == runs[0][0] else f"  ratio {spr_b / spr:.3f}"
        print(f"{label:40s}: RTF {1.0 / spr:8.1f}  ({1e6 * spr * cfg.physics_dt_s:6.1f} us/step){ratio}")


if __name__ == "__main__":
    main()
