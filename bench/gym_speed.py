"""Cost of the Gymnasium environment per simulated second against the in-process run's.

Run: ``python bench/gym_speed.py [--scenario rough] [--seed 1] [--duration 100] [--repeat 3]
[--envs 4] [--clock wall|cpu]``

All in one process, BLAS on one thread (as :func:`odrc.runner.run_scenario` sets it), each
figure the fastest of ``--repeat`` interleaved rounds, in seconds of the chosen clock per
simulated second (``--clock cpu``: the process's CPU time, steadier on a shared machine):

* ``run``: ``run_scenario(sc, controller="lqr", plots=False)``, the run with its files
  (log.csv flushed row by row, metrics.json): the unit of the ratios;
* ``run in memory``: ``run_loop(setup, ControllerSource("lqr"), out_dir=None)``;
* ``env, lqr``: ``gymnasium.make("odrc.gym_env:odrc/HeadingControl-v0")`` (with Gymnasium's
  default wrappers) steered by odrc's LQR fed with ``env.unwrapped.measurement``: the run's
  work done by pulling, reset included;
* ``env, random``: the same with precomputed uniform actions in [-1, 1] (a policy that costs
  nothing: what the environment itself costs);
* ``sync x N``: ``gymnasium.vector.SyncVectorEnv`` of ``--envs`` environments in this
  process, random actions, per simulated second of all of them.

Each episode is ``--duration`` simulated seconds (one reset); an env figure includes its reset
(a new plant and ``prepare_run``) and its steps.  Every case of every round runs a sea not
run before (seed ``--seed`` + 1000 r + 100 i), so each builds its setup and plant anew, as
a run does (the environment keeps its last setup: a reset with the seed of the episode before
would skip ``prepare_run``).  The issue asks for env / run <= 1.5.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from typing import Callable

import gymnasium
import numpy as np
from threadpoolctl import threadpool_limits

from odrc.controllers import make_controller
from odrc.gym_env import ENV_ID
from odrc.run_loop import run_loop
from odrc.runner import ControllerSource, prepare_run, run_scenario
from odrc.scenario import load_scenario

QUALIFIED_ID = f"odrc.gym_env:{ENV_ID}"


def timed(fn: Callable[[], object], clock: Callable[[], float]) -> float:
    t0 = clock()
    fn()
    return clock() - t0


def run_with_files(sc, seed: int, duration: float) -> None:
    with tempfile.TemporaryDirectory() as out:
        res = run_scenario(sc, controller="lqr", seed=seed, duration_s=duration, out_dir=out, plots=False,
                           progress=False)
    assert res.status == "completed", res.message


def run_in_memory(sc, seed: int, duration: float) -> None:
    setup = prepare_run(sc, seed=seed, duration_s=duration)
    with threadpool_limits(limits=1, user_api="blas"):
        res = run_loop(setup, ControllerSource("lqr"), out_dir=None, title="bench", labels={}, plots=False,
                       progress=False)
    assert res.status == "completed", res.message


def env_lqr(env, seed: int) -> int:
    """One episode steered by odrc's LQR; returns the steps."""
    u = env.unwrapped
    env.reset(seed=seed)
    setup, lim = u.setup, u.rudder_limit_rad
    ctrl = make_controller("lqr", setup.design, dt=setup.control_dt_s, reference=setup.reference,
                           rudder_limit_rad=lim)
    steps = 0
    with threadpool_limits(limits=1, user_api="blas"):
        while True:
            meas = u.measurement
            _, _, terminated, truncated, _ = env.step(np.array([ctrl.update(meas.t, meas) / lim]))
            steps += 1
            if terminated or truncated:
                return steps


def env_random(env, seed: int, actions: np.ndarray) -> int:
    env.reset(seed=seed)
    steps = 0
    with threadpool_limits(limits=1, user_api="blas"):
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            steps += 1
            if terminated or truncated:
                return steps
    raise RuntimeError("the episode did not end")


def sync_random(venv, seed: int, actions: np.ndarray) -> None:
    venv.reset(seed=seed)
    with threadpool_limits(limits=1, user_api="blas"):
        for a in actions:          # one episode of each: the autoreset comes after the last
            _, _, terminated, truncated, _ = venv.step(a)
    assert truncated.all() and not terminated.any()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="rough")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--duration", type=float, default=100.0, help="simulated seconds per run and episode")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--envs", type=int, default=4, help="environments of the SyncVectorEnv")
    ap.add_argument("--clock", choices=("wall", "cpu"), default="wall")
    args = ap.parse_args()
    clock = time.perf_counter if args.clock == "wall" else time.process_time
    sc = load_scenario(args.scenario)
    T, n_envs = args.duration, args.envs
    env = gymnasium.make(QUALIFIED_ID, scenario=sc, duration_s=T)
    venv = gymnasium.vector.SyncVectorEnv([lambda: gymnasium.make(QUALIFIED_ID, scenario=sc, duration_s=T)] * n_envs)
    n = round(T / env.unwrapped.control_dt_s)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (n, 1)).astype(np.float32)
    vactions = rng.uniform(-1, 1, (n, n_envs, 1)).astype(np.float32)
    t0 = time.perf_counter()
    run_in_memory(sc, args.seed, 1.0)               # numba's compile, imports: not timed
    env_random(env, args.seed, actions)
    print(f"{args.scenario}, seed {args.seed}, {T:g} s episodes ({n} steps), {args.clock} clock, best of "
          f"{args.repeat}; warm-up {time.perf_counter() - t0:.1f} s")
    best: dict[str, float] = {}
    spread: dict[str, list[float]] = {}
    cases = {
        "run": (lambda s: run_with_files(sc, s, T), T),
        "run in memory": (lambda s: run_in_memory(sc, s, T), T),
        "env, lqr": (lambda s: env_lqr(env, s), T),
        "env, random": (lambda s: env_random(env, s, actions), T),
        f"sync x {n_envs}, random": (lambda s: sync_random(venv, s, vactions), n_envs * T),
    }
    for r in range(args.repeat):
        for i, (name, (fn, sim_s)) in enumerate(cases.items()):
            # a sea never run before: every case builds its setup (prepare_run) and plant anew
            seed = args.seed + 1000 * (r + 1) + 100 * i
            per_s = timed(lambda: fn(seed), clock) / sim_s
            spread.setdefault(name, []).append(per_s)
            best[name] = min(best.get(name, np.inf), per_s)
    reset_ms = min(timed(lambda: env.reset(seed=args.seed + 1 + i), clock) for i in range(args.repeat)) * 1e3
    env.close()
    venv.close()
    unit, memory = best["run"], best["run in memory"]
    print(f"{'':<18} {'ms / sim s':>10} {'steps/s':>9} {'/ run':>7} {'/ in memory':>11}   (all rounds, ms / sim s)")
    for name, per_s in best.items():
        steps_s = n / (per_s * T)
        print(f"{name:<18} {1e3 * per_s:10.3f} {steps_s:9.0f} {per_s / unit:7.3f} {per_s / memory:11.3f}   "
              + ", ".join(f"{1e3 * v:.3f}" for v in spread[name]))
    print(f"reset (prepare_run + a new plant, a seed not seen before): {reset_ms:.1f} ms")
    print("steps/s: control periods per second (sync x N: of all its sub-environments); / run: cost per "
          "simulated second over run_scenario's (the issue asks for env <= 1.5)")


if __name__ == "__main__":
    main()
