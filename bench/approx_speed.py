"""Speed of the ODRC design and of the successive approximation (25)-(26).

Times, in one process:
  * design: Riccati (20) + Sylvester (21) for the paper's model and exosystem;
  * N = 5 iterations over a 100 s horizon at dt = 0.01 s (10 000 steps) with the vectorised
    implementation of odrc.approx;
  * the same recursion as a plain per-step Python loop (same matrices, same held inputs);
and prints the times and the ratio.  Both give the same g and x to rounding.

    python bench/approx_speed.py [--repeat 5]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")      # one core, as the issue asks
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from odrc.approx import exosystem_trajectory, successive_approximation, zoh_matrices  # noqa: E402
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


if __name__ == "__main__":
    main()
