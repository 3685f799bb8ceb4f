"""Table 3 study: can the paper's J_k = 15.2455, 11.3397, 10.1086, 9.7592, 9.7452 be reproduced?

Printed model (30), Q = I, R = 5, waves at 0.6320 and 1.0470 rad/s, H = [12.0638, 16.0068, 0, 0].
The paper prints neither x0, w(0), the phases nor the horizon, so this sweeps them, for both
readings of f, and reports for every case

* J_k closed loop: the nonlinear plant under the k-th order law (odrc.compensation.
  closed_loop_discrete with g = g^(k), which matches odrc.approx.closed_loop's solve_ivp to
  ~1e-6), k = 1..5 (stops at the first iteration whose x^(k) diverged);
* the convergent methods of odrc.compensation on the same case: Newton's method and the
  relaxed successive approximation, J_k and C_k of every law until converged (k = 1 is the
  same k = 1 law as the paper's);
* J_k approx: the index on the approximation's own trajectory x^(k) (result.J_approx);
* sup|g^k - g^(k-1)|, the iteration that diverged;
* J* of the TPBV problem (18) solved by odrc.optimal.solve_tpbv: the optimum of the same
  finite-horizon problem.  No law, whatever g, can do better than J* (in Bolza cost), so
  (J_1 - J*) / J_1 bounds the improvement any nonlinear compensation can bring over k = 1.

Usage:  python bench/table3_study.py --out /tmp/table3.json [--jobs 2] [--full]
        [--md docs-table.md]  (the markdown tables also to a file)
Prints markdown tables; writes every case to the JSON.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from odrc.approx import successive_approximation  # noqa: E402
from odrc.compensation import ClosedLoopTranscription, closed_loop_discrete, solve_compensation  # noqa: E402
from odrc.design import design_odrc  # noqa: E402
from odrc.model import printed_model  # noqa: E402
from odrc.optimal import solve_tpbv  # noqa: E402
from odrc.waves import exosystem, exosystem_state  # noqa: E402

PAPER_J = [15.2455, 11.3397, 10.1086, 9.7592, 9.7452]
PAPER_DJ = [0.3444, 0.1218, 0.0358, 0.0014]
FREQS = np.array([0.6320, 1.0470])
GAINS = np.array([12.0638, 16.0068])
ITER = 5
DT = 0.01


def make_design(reading: str, scale: float):
    F, H = exosystem(FREQS, GAINS)
    return design_odrc(printed_model(reading).scaled_nonlinearity(scale), np.eye(4), 5.0, F, H)


def w0_of(amp, phases):
    """Unit oscillators cos(w t + eps) scaled per component by ``amp`` (scalar or (2,))."""
    amp = np.broadcast_to(np.asarray(amp, float), (2,))
    w = exosystem_state(0.0, FREQS, np.asarray(phases, float))
    return np.concatenate([amp * w[:2], amp * w[2:]])


def _fin(x):
    return None if x is None or not math.isfinite(x) else float(x)


def run_case(case: dict) -> dict:
    t0 = time.perf_counter()
    d = make_design(case["reading"], case["scale"])
    x0 = np.asarray(case["x0"], float)
    w0 = w0_of(case["amp"], case["phases"])
    T = case["horizon_s"]
    res = successive_approximation(d, x0, w0, T, DT, ITER)
    n_ok = len(res.g) if res.diverged_at is None else res.diverged_at - 1
    J_cl, C_cl = [], []
    tr = ClosedLoopTranscription(d, x0, w0, res.t)
    BtR = d.model.B / float(d.R[0, 0])
    for k in range(n_ok):
        cl = closed_loop_discrete(d, x0, w0, res.t, res.g[k])
        J_cl.append(cl.J)
        C_cl.append(float("inf") if cl.diverged else tr.cost(cl.x, res.g[k] @ BtR)[0])
        if cl.diverged:
            break
    conv = {}
    for method in ("newton", "relaxed"):
        r = solve_compensation(d, x0, w0, T, DT, method=method, max_iterations=30)
        conv[method] = dict(J=[_fin(j) for j in r.J], C=[_fin(c) for c in r.C], converged=r.converged,
                            message=r.message, wall_s=r.wall_s, diverged=r.diverged_at is not None)
    # optimum of (18); continuation in the nonlinearity scale if the direct attempt fails
    opt = solve_tpbv(d, x0, w0, T, tol=1e-5, max_nodes=15_000, smoothing_eps=1e-4)
    how = "direct"
    if not opt.converged and T <= 50.0:
        guess = None
        for s in (0.0, 0.25, 0.5, 0.75, 1.0):
            ds = make_design(case["reading"], case["scale"] * s)
            o = solve_tpbv(ds, x0, w0, T, tol=1e-5, max_nodes=15_000, smoothing_eps=1e-4,
                           guess=guess)
            if not o.converged:
                break
            guess = (o.t[::10], np.vstack([o.x[::10].T, o.lam[::10].T]))
        else:
            opt, how = o, "continuation"
    out = dict(case)
    out["w0"] = w0.tolist()
    out.update(
        J_closed=[_fin(j) for j in J_cl], C_closed=[_fin(c) for c in C_cl],
        J_approx=[_fin(j) for j in res.J_approx], sup_dg=[_fin(g) for g in res.sup_dg],
        newton=conv["newton"], relaxed=conv["relaxed"],
        diverged_at=res.diverged_at,
        J_opt=_fin(opt.J) if opt.converged else None, C_opt=_fin(opt.cost) if opt.converged else None,
        opt_converged=bool(opt.converged), opt_how=how, opt_residual=_fin(opt.max_residual),
        max_abs_x_k1=_fin(float(np.max(np.abs(res.x[0])))),
        wall_s=time.perf_counter() - t0)
    return out


def grid(full: bool) -> list[dict]:
    cases = []

    def add(group, reading, psi, amp, T=100.0, phases=(0.0, 0.0), scale=1.0, v=0.0, r=0.0):
        cases.append(dict(group=group, reading=reading, x0=[v, r, psi, 0.0], amp=amp,
                          phases=list(phases), horizon_s=T, scale=scale))

    psis = (0.0, 0.3, 1.0, 3.0) if not full else (0.0, 0.3, 0.5, 1.0, 2.0, 3.0)
    for reading in ("signed", "squares"):
        for psi in psis:
            for amp in (0.0, 0.5, 1.0):
                if psi == 0.0 and amp == 0.0:
                    continue
                add("main", reading, psi, amp)
        for T in (20.0, 50.0):
            for psi in (0.5, 2.0):
                add("horizon", reading, psi, 0.5, T=T)
        rng = np.random.default_rng(1)
        for _ in range(4 if full else 2):
            add("phases", reading, 0.5, 1.0, phases=tuple(rng.uniform(0, 2 * np.pi, 2)))
        for psi in ((0.0, 0.5) if full else (0.0,)):   # w amplitudes = H entries (v_i = T_i cos theta_i, d = H w)
            add("amp=H", reading, psi, GAINS.tolist())
        for v, r in ((0.5, 0.2), (-0.5, -0.2)):
            add("v,r", reading, 1.0, 0.5, v=v, r=r)
        for amp in (2.0, 3.0):   # larger waves: where J_1 reaches the paper's ~15
            add("amp", reading, 0.0, amp)
        for sc in (0.1, 0.3, 3.0):
            add("scale", reading, 1.0, 0.5, scale=sc)
    return cases


def fmt(x, nd=4):
    return "div" if x is None else f"{x:.{nd}f}"


def summarise(r: dict) -> dict:
    J = [j for j in r["J_closed"]]
    J1 = J[0] if J else None
    finite = [j for j in J if j is not None]
    best = min(finite) if finite else None
    Jopt = r["J_opt"]
    pot = None if (J1 is None or Jopt is None) else (J1 - Jopt) / J1
    real = None if (J1 is None or best is None) else (J1 - best) / J1
    return dict(J1=J1, best=best, pot=pot, real=real)


def it_state(r):
    dg = r["sup_dg"][1:]
    if r["diverged_at"] is not None:
        return f"x diverged at k={r['diverged_at']}"
    if len(dg) >= 2 and dg[-1] < dg[0]:
        return f"converging ({dg[-1] / dg[0]:.2g})"
    return f"growing ({dg[-1] / dg[0]:.2g})" if dg and dg[0] > 0 else "-"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, help="JSON file to write")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--full", action="store_true", help="a larger grid (about twice the runtime)")
    ap.add_argument("--md", default=None, help="also write the markdown table to this file")
    a = ap.parse_args(argv)
    cases = grid(a.full)
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=a.jobs) as ex:
        results = list(ex.map(run_case, cases))
    wall = time.perf_counter() - t0

    lines = [f"# Table 3 study ({len(results)} cases, {wall:.0f} s)\n",
             "Printed model (30), Q = I, R = 5, H = [12.0638, 16.0068, 0, 0], dt = 0.01 s, "
             "w(0) = amp * [cos eps_i, -omega_i sin eps_i], x0 = [v, r, psi_e, 0]. "
             "J_k of the paper's iteration (25)-(26) beside Newton's method and the relaxed successive "
             "approximation (odrc.compensation); J* and C* of the solve_bvp optimum of (18).\n",
             "| group | reading | x0 (v, r, psi_e) | amp | eps | T s | f scale | J_1 | paper J_2..J_5 | "
             "paper iteration | newton J_2..J_N | relaxed: laws, J_N | J* (18) | (J_1-J*)/J_1 | "
             "newton (C_N-C*)/C* | relaxed (C_N-C*)/C* |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        s_ = summarise(r)
        amp = r["amp"] if not isinstance(r["amp"], list) else "H"
        eps = "0" if not any(r["phases"]) else ",".join(f"{p:.2f}" for p in r["phases"])
        rest = ", ".join(fmt(j) for j in r["J_closed"][1:]) or "-"
        pot = "-" if s_["pot"] is None else f"{100 * s_['pot']:.3f} %"
        nw, rl = r["newton"], r["relaxed"]
        nwJ = ", ".join(fmt(j) for j in nw["J"][1:]) or "-"
        if nw["diverged"]:
            nwJ = "k = 1 law diverged"
        elif not nw["converged"]:
            nwJ += " (not converged)"
        rlJ = "-" if rl["diverged"] else (f"{len(rl['J'])}, {fmt(rl['J'][-1])}"
                                          + ("" if rl["converged"] else " (nc)"))

        def gap(c, r=r):
            if r["C_opt"] is None or not c or c[-1] is None:
                return "-"
            return f"{(c[-1] - r['C_opt']) / r['C_opt']:+.1e}"
        lines.append(f"| {r['group']} | {r['reading']} | {r['x0'][0]:g}, {r['x0'][1]:g}, {r['x0'][2]:g} | {amp} | "
                     f"{eps} | {r['horizon_s']:g} | {r['scale']:g} | {fmt(s_['J1'])} | {rest} | {it_state(r)} | "
                     f"{nwJ} | {rlJ} | {fmt(r['J_opt'])} | {pot} | {gap(nw['C'])} | {gap(rl['C'])} |")
    text = "\n".join(lines)
    print(text)
    if a.md:
        Path(a.md).write_text(text + "\n")
    Path(a.out).write_text(json.dumps(dict(paper_J=PAPER_J, paper_dJ=PAPER_DJ, wall_s=wall,
                                           cases=results), indent=1))
    print(f"\nwrote {a.out}")


if __name__ == "__main__":
    main()
