"""``odrc approx``: the successive approximation of Table 3 and its convergent replacements.

``--method paper`` runs (25)-(26) as printed (:func:`odrc.approx.successive_approximation`);
``relaxed`` and ``newton`` minimise the law's cost C directly
(:func:`odrc.compensation.solve_compensation`).  Every law k is evaluated on the nonlinear
plant by the vectorised transcription of :mod:`odrc.compensation` (J_k of (16) and the Bolza
cost C_k); ``--optimum`` adds the solve_bvp optimum of (18) (:func:`odrc.optimal.solve_tpbv`).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

import numpy as np
from threadpoolctl import threadpool_limits

from .cli_common import add_scenario_argument
from .errors import ConfigError

METHODS = ("paper", "relaxed", "newton")
#: Largest number of laws of the convergent methods when --iterations is not given.
DEFAULT_MAX_LAWS = 20


def _finite_or_none(x: float | None) -> float | None:
    return float(x) if x is not None and math.isfinite(x) else None


def design_without_observer(scenario, sea=None):
    """The design of the scenario (P, P_bar, K, K_w of (19)-(21)) with a zero observer gain L.

    Problem (18) and the iterations never use the observer (28); leaving it out spares
    :func:`scipy.signal.place_poles`, whose import alone costs more CPU than the whole command
    computes.  P, P_bar, K and K_w are those of :func:`odrc.scenario_objects.build_design`.
    """
    from . import waves
    from .design import OdrcDesign, solve_feedforward_gain, solve_riccati
    from .scenario_objects import build_model, build_sea, strip_disturbance_model

    model = build_model(scenario)
    sea = build_sea(scenario) if sea is None else sea
    F, H = waves.exosystem(sea.design_frequencies, sea.gains)
    D = None
    if sea.load == "strip" and sea.n:       # d = [Y, N], E = D H (build_design)
        H, D = strip_disturbance_model(scenario, model, sea)
    F = np.asarray(F, float).reshape(np.shape(F)[0], np.shape(F)[0])
    H = np.asarray(H, float).reshape(-1 if F.shape[0] else 1, F.shape[0])
    Q = np.asarray(scenario.Q, float)
    R = np.atleast_2d(np.asarray(scenario.R, float))
    P = solve_riccati(model.A, model.B, Q, R)
    Bt = model.B.reshape(1, -1)
    K = np.linalg.solve(R, Bt @ P)
    if F.shape[0] == 0:
        Pbar = np.zeros((4, 0))
    else:
        Pbar = solve_feedforward_gain(model.A, model.B, R, P, model.D if D is None else D, F, H)
    Kw = np.linalg.solve(R, Bt @ Pbar)
    return OdrcDesign(model, Q, R, F, H, P, Pbar, K, Kw, np.zeros((F.shape[0], H.shape[0])), D)


def approx_report(scenario, iterations: int | None = None, horizon_s: float | None = None,
                  dt_s: float | None = None, method: str = "paper", optimum: bool = False) -> dict:
    """The ``odrc approx --json`` object: J_k and C_k of the law (27) on the closed loop, k = 1..N.

    Parameters
    ----------
    scenario : odrc.scenario.Scenario
    iterations : int, optional
        paper: N (default the scenario's ``approx.iterations``); relaxed / newton: the largest
        number of laws (default :data:`DEFAULT_MAX_LAWS`), they stop when converged.
    horizon_s, dt_s : float, optional
        Horizon and grid step (s); default the scenario's.
    method : {"paper", "relaxed", "newton"}
    optimum : bool
        Also solve (18) by collocation and report its J and C as ``J_opt``, ``C_opt``.
    """
    with threadpool_limits(limits=1, user_api="blas"):  # small matrices: threads only cost (and spin)
        return _report(scenario, iterations, horizon_s, dt_s, method, optimum)


def _report(scenario, iterations, horizon_s, dt_s, method, optimum) -> dict:
    """Body of :func:`approx_report`, run with one BLAS thread (the design included)."""
    from .approx import successive_approximation
    from .compensation import ClosedLoopTranscription, closed_loop_discrete, solve_compensation
    from .scenario_objects import build_sea, initial_wave_state

    if method not in METHODS:
        raise ConfigError(f"--method = {method!r}: expected one of {', '.join(METHODS)}")
    if iterations is not None and iterations < 1:
        raise ConfigError(f"--iterations = {iterations}: expected an integer >= 1")
    a = scenario.sections["approx"]
    horizon = a["horizon_s"] if horizon_s is None else horizon_s
    dt = a["dt_s"] if dt_s is None else dt_s
    sea = build_sea(scenario)
    design = design_without_observer(scenario, sea)
    x0, w0 = scenario.x0, initial_wave_state(scenario, sea)
    rep: dict = {"scenario": scenario.name, "reading": design.model.reading, "method": method,
                 "x0": x0.tolist(), "w0": w0.tolist(), "horizon_s": horizon, "dt_s": dt}
    if method == "paper":
        n = a["iterations"] if iterations is None else iterations
        res = successive_approximation(design, x0, w0, horizon, dt, n)
        start = time.perf_counter()
        J, C = [], []
        tr = ClosedLoopTranscription(design, x0, w0, res.t)
        BtR = np.linalg.solve(design.R, design.model.B.reshape(1, -1))[0]
        for g in res.g:
            cl = closed_loop_discrete(design, x0, w0, res.t, g)
            J.append(cl.J)
            C.append(float("inf") if cl.diverged else tr.cost(cl.x, g @ BtR)[0])
        rep.update(J_approx=[_finite_or_none(j) for j in res.J_approx], sup_dg=res.sup_dg,
                   diverged_at=res.diverged_at, wall_s=res.wall_s, eval_s=time.perf_counter() - start,
                   elapsed_s=None, cpu_s=None, message="")
    else:
        n = DEFAULT_MAX_LAWS if iterations is None else iterations
        res = solve_compensation(design, x0, w0, horizon, dt, method=method, max_iterations=n)
        J, C = list(res.J), list(res.C)
        prev = np.zeros((res.t.size, 4))
        sup_dg = []
        for g in res.g:
            sup_dg.append(float(np.max(np.abs(g - prev))))
            prev = g
        rep.update(J_approx=[_finite_or_none(j) for j in J], sup_dg=sup_dg, diverged_at=res.diverged_at,
                   wall_s=res.wall_s, eval_s=0.0, elapsed_s=res.elapsed_s, cpu_s=res.cpu_s,
                   message=res.message)
    dJ = [abs(J[k - 1] - J[k]) / J[k] if math.isfinite(J[k]) and math.isfinite(J[k - 1]) and J[k] > 0 else None
          for k in range(1, len(J))]
    eps = a["epsilon"]
    rep.update(J=[_finite_or_none(j) for j in J], C=[_finite_or_none(c) for c in C], dJ=dJ, epsilon=eps,
               converged_at=next((k + 1 for k, v in enumerate(dJ, start=1) if v is not None and v < eps), None))
    if optimum:
        from .optimal import solve_tpbv

        start = time.perf_counter()
        opt = solve_tpbv(design, x0, w0, horizon, tol=1e-6, max_nodes=100_000, smoothing_eps=1e-4,
                         report_dt_s=dt)
        rep.update(J_opt=_finite_or_none(opt.J) if opt.converged else None,
                   C_opt=_finite_or_none(opt.cost) if opt.converged else None,
                   opt_converged=bool(opt.converged), opt_residual=_finite_or_none(opt.max_residual),
                   opt_message=opt.message, opt_s=time.perf_counter() - start)
    return rep


def _rel(v: float | None, ref: float | None) -> str:
    return "" if v is None or ref is None else f"{(v - ref) / ref:+.2e}"


def _print_approx(rep: dict, out) -> None:
    titles = {"paper": "Successive approximation (25)-(26) as printed", "relaxed": "Relaxed successive approximation",
              "newton": "Newton's method on C (quasilinearised (18))"}
    print(f"{titles[rep['method']]}, scenario '{rep['scenario']}' ({rep['reading']} reading), "
          f"horizon {rep['horizon_s']:g} s, dt {rep['dt_s']:g} s", file=out)
    print(f"x0 = {np.round(rep['x0'], 4).tolist()}  w0 = {np.round(rep['w0'], 4).tolist()}", file=out)
    opt = "J_opt" in rep
    head = f"{'k':>3} {'J_k (closed loop)':>18} {'dJ':>8} {'C_k':>12}"
    if rep["method"] == "paper":
        head += f" {'J_k (approx.)':>14}"
    head += f" {'sup|g_k - g_k-1|':>17}"
    if rep["elapsed_s"] is not None:
        head += f" {'t_k ms':>8} {'cpu_k ms':>8}"
    if opt:
        head += f" {'(J_k-J*)/J*':>12} {'(C_k-C*)/C*':>12}"
    print(head, file=out)
    for k, J in enumerate(rep["J"], start=1):
        dj = rep["dJ"][k - 2] if k > 1 else None
        C = rep["C"][k - 1]
        line = (f"{k:>3} {('diverged' if J is None else f'{J:.4f}'):>18} {('' if dj is None else f'{dj:.4f}'):>8} "
                f"{('diverged' if C is None else f'{C:.4f}'):>12}")
        if rep["method"] == "paper":
            ja = rep["J_approx"][k - 1]
            line += f" {('diverged' if ja is None else f'{ja:.4f}'):>14}"
        line += f" {rep['sup_dg'][k - 1]:>17.4g}"
        if rep["elapsed_s"] is not None:
            line += f" {rep['elapsed_s'][k - 1] * 1e3:>8.1f} {rep['cpu_s'][k - 1] * 1e3:>8.1f}"
        if opt:
            line += f" {_rel(J, rep['J_opt']):>12} {_rel(C, rep['C_opt']):>12}"
        print(line, file=out)
    if opt:
        if rep["opt_converged"]:
            print(f"optimum of (18) by solve_bvp: J* = {rep['J_opt']:.4f}, C* = {rep['C_opt']:.4f} "
                  f"(residual {rep['opt_residual']:.1e}, {rep['opt_s']:.1f} s)", file=out)
        else:
            print(f"solve_bvp did not converge: {rep['opt_message']}", file=out)
    if rep["diverged_at"]:
        print(f"the iteration diverged at k = {rep['diverged_at']}", file=out)
    if rep["converged_at"]:
        print(f"dJ < {rep['epsilon']:g} first at k = {rep['converged_at']}", file=out)
    if rep["message"]:
        print(f"stopped: {rep['message']}", file=out)
    if rep["method"] == "paper":
        print(f"iterations took {rep['wall_s'] * 1e3:.1f} ms, evaluating the {len(rep['J'])} laws "
              f"{rep['eval_s'] * 1e3:.1f} ms", file=out)
    else:
        print(f"iterations took {rep['wall_s'] * 1e3:.1f} ms (laws evaluated within them; t_k, cpu_k: wall and "
              "process CPU time until law k was known)", file=out)


def _approx(args: argparse.Namespace) -> int:
    from .scenario import load_scenario

    if args.method not in METHODS:
        raise ConfigError(f"--method = {args.method!r}: expected one of {', '.join(METHODS)}")
    if args.iterations is not None and args.iterations < 1:
        raise ConfigError(f"--iterations = {args.iterations}: expected an integer >= 1")
    rep = approx_report(load_scenario(args.scenario), args.iterations, args.horizon, args.dt,
                        method=args.method, optimum=args.optimum)
    print(json.dumps(rep)) if args.json else _print_approx(rep, sys.stdout)
    return 0


def add_approx_command(sub: argparse._SubParsersAction) -> None:
    """Register ``odrc approx`` on the command line's subparsers."""
    p = sub.add_parser("approx", help="J_k of the laws (27) of Table 3: the paper's iteration or a convergent one")
    add_scenario_argument(p)
    p.add_argument("--method", default="paper", metavar="|".join(METHODS),
                   help="paper: (25)-(26) as printed; relaxed: relaxed successive approximation with a "
                        "line search on C; newton: Newton's method on C (default: paper)")
    p.add_argument("--iterations", type=int, default=None,
                   help="paper: N (default: the scenario's); relaxed/newton: at most this many laws "
                        f"(default: {DEFAULT_MAX_LAWS}), fewer when converged")
    p.add_argument("--horizon", type=float, default=None, help="horizon in s (default: the scenario's)")
    p.add_argument("--dt", type=float, default=None, help="grid step in s (default: the scenario's)")
    p.add_argument("--optimum", action="store_true", help="also solve (18) by solve_bvp and print J*, C*")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=_approx)
