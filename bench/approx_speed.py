"""Speed of the ODRC design, the successive approximation (25)-(26) and the convergent solvers.

Times, in one process (best of --repeat):
  * design: Riccati (20) + Sylvester (21) for the paper's model and exosystem;
  * N = 5 iterations over a 100 s horizon at dt = 0.01 s (10 000 steps) with the vectorised
    implementation of odrc.approx;
  * the same recursion as a plain per-step Python loop (same matrices, same held inputs);
  * the index J of one law on the nonlinear plant: solve_ivp (odrc.approx.closed_loop, the
    old evaluator of ``odrc approx``) against the vectorised transcription
    (odrc.compensation.closed_loop_discrete), and the two J;
  * on the paper scenario: the relaxed and Newton solvers (odrc.compensation), wall time until
    the first law whose cost C is within 0.1 % of the solve_bvp optimum C*, as a ratio to the
    paper's five iterations above (the baseline of this process);
  * the whole command ``odrc approx`` (paper scenario) in a subprocess.

    python bench/approx_speed.py [--repeat 5]
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")      # one core, as the issue asks
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from odrc.approx import closed_loop, exosystem_trajectory, successive_approximation, zoh_matrices  # noqa: E402
from odrc.compensation import closed_loop_discrete, solve_compensation  # noqa: E402
from odrc.optimal import solve_tpbv  # noqa: E402
from odrc.design import solve_feedforward_gain, solve_riccati  # noqa: E402
from odrc.scenario import load_scenario  # noqa: E402
from odrc.scenario_objects import build_design, build_sea, initial_wave_state  # noqa: E402


def plain_loop(design, x0, w0, horizon_s, dt_s, iterations):
    """The recursion of odrc.approx written step by step in Python: the baseline."""
    t = np.linspace(0.0, horizon_s, int(round(horizon_s / dt_s)) + 1)
    dt = t[1] - t[0]
    m, P, Pbar, S = design.model, design.P, design.Pbar, design.S
    Acl = m.A - S @ P
    Phi_f, Gam_f = zoh_matrices(Acl, dt)
    Phi_b, Gam_b = zoh_matrices(Acl.T, dt)
    w = exosystem_trajectory(design.F, w0, t)
    E = m.D.reshape(-1, 1) @ design.H - S @ Pbar
    M = t.size
    x_prev = np.zeros((M, 4))
    g_prev = np.zeros((M, 4))
    gs, xs = [], []
    for _ in range(iterations):
        h = np.empty((M, 4))
        for n in range(M):
            lam = P @ x_prev[n] + Pbar @ w[n] + g_prev[n]
            h[n] = -P @ m.f(x_prev[n]) - m.f_x(x_prev[n]).T @ lam
        g = np.zeros((M, 4))
        for n in range(M - 2, -1, -1):
            g[n] = Phi_b @ g[n + 1] + Gam_b @ (-0.5 * (h[n] + h[n + 1]))
        u_in = np.empty((M, 4))
        for n in range(M):
            u_in[n] = E @ w[n] - S @ g[n] + m.f(x_prev[n])
        x = np.empty((M, 4))
        x[0] = x0
        for n in range(M - 1):
            x[n + 1] = Phi_f @ x[n] + Gam_f @ (0.5 * (u_in[n] + u_in[n + 1]))
        gs.append(g)
        xs.append(x)
        x_prev, g_prev = x, g
    return gs, xs


def best_of(fn, repeat):
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return min(times), out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()

    sc = load_scenario("paper")
    sea = build_sea(sc)
    design = build_design(sc, sea=sea)
    # A case on which all five iterations stay bounded (see README): psi_e(0) = 0.3 rad, small sea.
    x0 = np.array([0.0, 0.0, 0.3, 0.0])
    w0 = 0.1 * initial_wave_state(sc, sea)
    m = design.model

    t_design, _ = best_of(lambda: solve_feedforward_gain(m.A, m.B, design.R,
                                                         solve_riccati(m.A, m.B, design.Q, design.R),
                                                         m.D, design.F, design.H), args.repeat * 20)
    t_fast, res = best_of(lambda: successive_approximation(design, x0, w0, 100.0, 0.01, 5), args.repeat)
    assert res.diverged_at is None, "benchmark case diverged"
    t_slow, (gs, xs) = best_of(lambda: plain_loop(design, x0, w0, 100.0, 0.01, 5), 1)
    err = max(np.max(np.abs(a - b)) for a, b in zip(gs + xs, res.g + res.x))

    print("ODRC design and successive approximation, paper model, 100 s at dt = 0.01 s, N = 5")
    print(f"  design (Riccati + Sylvester)      {t_design * 1e3:8.3f} ms")
    print(f"  successive approx., vectorised    {t_fast * 1e3:8.2f} ms")
    print(f"  successive approx., per-step loop {t_slow * 1e3:8.1f} ms")
    print(f"  ratio loop / vectorised           {t_slow / t_fast:8.1f} x")
    print(f"  max |difference| of g and x       {err:8.2e}")

    # evaluating a law on the nonlinear plant (the paper scenario's k = 2 law)
    x0p, w0p = sc.x0, initial_wave_state(sc, sea)
    res2 = successive_approximation(design, x0p, w0p, 100.0, 0.01, 2)
    t_ivp, ref = best_of(lambda: closed_loop(design, x0p, w0p, res2.t, res2.g[1]), 1)
    t_disc, fast = best_of(lambda: closed_loop_discrete(design, x0p, w0p, res2.t, res2.g[1]), args.repeat)
    print("Index of one law on the nonlinear plant (paper scenario, k = 2 law, 100 s)")
    print(f"  solve_ivp (DOP853, rtol 1e-8)     {t_ivp * 1e3:8.1f} ms   J = {ref.J:.7f}")
    print(f"  vectorised transcription          {t_disc * 1e3:8.1f} ms   J = {fast.J:.7f}")
    print(f"  ratio solve_ivp / transcription   {t_ivp / t_disc:8.1f} x   |dJ|/J = {abs(fast.J - ref.J) / ref.J:.1e}")

    opt = solve_tpbv(design, x0p, w0p, 100.0, tol=1e-6, max_nodes=100_000, smoothing_eps=1e-4)
    print(f"Convergent solvers, paper scenario (solve_bvp optimum C* = {opt.cost:.5f}, J* = {opt.J:.5f})")
    for method in ("newton", "relaxed"):
        t_all, r = best_of(lambda: solve_compensation(design, x0p, w0p, 100.0, 0.01, method=method), args.repeat)
        k = next((i for i, c in enumerate(r.C) if c <= 1.001 * opt.cost), None)
        reach = r.elapsed_s[k] if k is not None else float("nan")
        cpu = r.cpu_s[k] if k is not None else float("nan")
        print(f"  {method:8s} C within 0.1 % at law k = {k + 1 if k is not None else '-'} after "
              f"{reach * 1e3:6.1f} ms wall, {cpu * 1e3:6.1f} ms CPU ({reach / t_fast:4.1f} x the paper's 5 "
              "iterations); "
              f"{len(r.C)} laws in {r.wall_s * 1e3:6.1f} ms, "
              f"final (C - C*)/C* = {(r.C[-1] - opt.cost) / opt.cost:+.1e}, "
              f"(J - J*)/J* = {(r.J[-1] - opt.J) / opt.J:+.1e}")
    walls, cpus = [], []
    for _ in range(args.repeat):
        start, ru = time.perf_counter(), resource.getrusage(resource.RUSAGE_CHILDREN)
        subprocess.run([sys.executable, "-m", "odrc", "approx"], check=True, capture_output=True)
        walls.append(time.perf_counter() - start)
        ru2 = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpus.append(ru2.ru_utime - ru.ru_utime + ru2.ru_stime - ru.ru_stime)
    print(f"Whole command 'odrc approx' (paper scenario): wall best {min(walls):.2f} s, median "
          f"{sorted(walls)[len(walls) // 2]:.2f} s; CPU (user + sys) best {min(cpus):.2f} s, median "
          f"{sorted(cpus)[len(cpus) // 2]:.2f} s; of {args.repeat} runs; load average {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
