"""The convergent solvers of (18) (odrc.compensation) against independent references.

References: a plain per-step loop (recursion), solve_ivp (closed loop), central finite
differences (gradient, Hessian), solve_bvp collocation of (18) (optimum), completing the square
for the linear model (C(nu) = C(0) + int R nu^2 dt exactly).
"""

import numpy as np
import pytest

from odrc.approx import closed_loop, successive_approximation
from odrc.compensation import (ClosedLoopTranscription, affine_recursion, closed_loop_discrete,
                               solve_compensation)
from odrc.errors import ConfigError
from odrc.optimal import bolza_cost, law_cost, solve_tpbv
from odrc.scenario import load_scenario
from odrc.scenario_objects import build_design, build_sea, initial_wave_state

HORIZON_S, DT_S = 100.0, 0.01


@pytest.fixture(scope="module")
def paper():
    sc = load_scenario("paper")
    sea = build_sea(sc)
    return build_design(sc, sea=sea), sc.x0, initial_wave_state(sc, sea)


@pytest.fixture(scope="module")
def optimum(paper):
    d, x0, w0 = paper
    opt = solve_tpbv(d, x0, w0, HORIZON_S, tol=1e-6, max_nodes=100_000, smoothing_eps=1e-4, report_dt_s=DT_S)
    assert opt.converged, opt.message
    return opt


@pytest.fixture(scope="module")
def newton(paper):
    d, x0, w0 = paper
    return solve_compensation(d, x0, w0, HORIZON_S, DT_S, method="newton")


def _linear(d):
    return d.__class__(**{**d.__dict__, "model": d.model.scaled_nonlinearity(0.0)})


def test_affine_recursion_equals_plain_loop():
    rng = np.random.default_rng(3)
    M, s, z0 = 0.3 * rng.normal(size=(500, 4, 4)), rng.normal(size=(500, 4)), rng.normal(size=4)
    z, ref = affine_recursion(M, s, z0), []
    zi = z0
    for n in range(500):
        zi = M[n] @ zi + s[n]
        ref.append(zi)
    np.testing.assert_allclose(z, np.array(ref), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("k", [1, 2, 3])
def test_discrete_closed_loop_matches_solve_ivp(paper, k):
    """The paper's laws k = 1..3 on the nonlinear plant: J to 1e-5 relative, x to 1e-4."""
    d, x0, w0 = paper
    res = successive_approximation(d, x0, w0, HORIZON_S, DT_S, k)
    g = None if k == 1 else res.g[-1]
    ref = closed_loop(d, x0, w0, res.t, g)
    fast = closed_loop_discrete(d, x0, w0, res.t, g)
    assert not fast.diverged and not ref.diverged
    assert abs(fast.J - ref.J) / ref.J < 1e-5, (fast.J, ref.J)
    assert np.max(np.abs(fast.x - ref.x)) < 1e-4
    np.testing.assert_allclose(fast.u, ref.u, atol=1e-4)


def test_discrete_closed_loop_reports_finite_escape():
    from odrc.design import design_odrc
    from odrc.model import printed_model
    from odrc.waves import exosystem

    F, H = exosystem([0.632, 1.047], [12.0638, 16.0068])
    d = design_odrc(printed_model("squares"), np.eye(4), 5.0, F, H)
    t = np.linspace(0, 100, 1001)
    assert closed_loop(d, np.array([0.0, 0.0, 0.3, 0.0]), np.zeros(4), t).diverged   # the reference agrees
    cl = closed_loop_discrete(d, np.array([0.0, 0.0, 0.3, 0.0]), np.zeros(4), t)
    assert cl.diverged and cl.J == float("inf")


def test_cost_is_bolza_cost_of_optimal_module(paper):
    d, x0, w0 = paper
    t = np.linspace(0, 20, 2001)
    tr = ClosedLoopTranscription(d, x0, w0, t)
    nu = 0.02 * np.sin(0.3 * t)
    X, div = tr.simulate(nu)
    C, J, u = tr.cost(X, nu)
    assert not div
    assert C == pytest.approx(bolza_cost(d, t, X, u, tr.w), rel=1e-12)


def test_gradient_and_hessian_match_finite_differences(paper):
    d, x0, w0 = paper
    t = np.linspace(0, 30, 3001)
    tr = ClosedLoopTranscription(d, x0, w0, t)
    rng = np.random.default_rng(0)
    nu = 0.01 * np.sin(t / 7)
    p = rng.normal(size=t.size) * np.exp(-t / 10)
    X, _ = tr.simulate(nu)
    g = tr.gradient(X, nu)
    Hp = tr.hessp(p)

    def C(v):
        return tr.cost(tr.simulate(v, X)[0], v)[0]

    e = 1e-6
    assert g @ p == pytest.approx((C(nu + e * p) - C(nu - e * p)) / (2 * e), rel=1e-6)
    e = 1e-4
    gp = tr.gradient(tr.simulate(nu + e * p, X)[0], nu + e * p)
    gm = tr.gradient(tr.simulate(nu - e * p, X)[0], nu - e * p)
    np.testing.assert_allclose(Hp, (gp - gm) / (2 * e), atol=1e-8 * np.max(np.abs(Hp)))


def test_linear_model_completes_the_square(paper):
    """f = 0: g = 0 is optimal and the Hessian is 2 R w_n, up to the scheme's error.

    The discrete gradient vanishes to O(h^2) inside the horizon (O(h) at its two ends) and
    the Hessian equals 2 R w_n to O(h): both errors shrink with h as the order says.
    """
    d, x0, w0 = paper
    lin = _linear(d)
    errs = []
    for n in (1501, 3001):
        t = np.linspace(0, 30, n)
        tr = ClosedLoopTranscription(lin, x0, w0, t)
        X, _ = tr.simulate(np.zeros(n))
        pg = tr.gradient(X, np.zeros(n)) * tr.precond          # rad, against |u| ~ 0.15 rad
        p = np.cos(t)
        h_err = np.max(np.abs(tr.hessp(p) - 2 * 5.0 * tr.om * p)) / np.max(2 * 5.0 * tr.om)
        errs.append((np.max(np.abs(pg[1:-1])), np.max(np.abs(pg)), h_err))
    (i1, e1, h1), (i2, e2, h2) = errs
    assert i2 < 1e-5 and i1 / i2 > 3.5                          # interior O(h^2)
    assert e2 < 2e-4 and e1 / e2 > 1.8                          # ends O(h)
    assert h2 < 2e-3 and h1 / h2 > 1.8                          # Hessian O(h)


@pytest.mark.parametrize("method", ["newton", "relaxed"])
def test_convergent_methods_reach_the_bvp_optimum(paper, optimum, method, newton):
    d, x0, w0 = paper
    res = newton if method == "newton" else solve_compensation(d, x0, w0, HORIZON_S, DT_S, method=method)
    assert res.converged, res.message
    C = np.array(res.C)
    assert np.all(np.diff(C) <= 0), C                          # C never increases
    assert abs(C[-1] - optimum.cost) / optimum.cost < 1e-3     # C* within 0.1 %
    assert abs(res.J[-1] - optimum.J) / optimum.J < 0.01       # J within 1 %
    assert np.max(np.abs(res.x[-1] - optimum.x)) < 1e-3
    assert np.max(np.abs(res.lam - optimum.lam)) < 1e-2 * np.max(np.abs(optimum.lam))
    # the J_k fall from the k = 1 law (paper's J_1) to the optimum, the trend of Table 3
    assert res.J[0] == pytest.approx(0.2571, abs=1e-4) and res.J[-1] < 0.7 * res.J[0]


def test_newton_needs_few_laws_where_the_paper_diverges(paper, newton, optimum):
    d, x0, w0 = paper
    paper_res = successive_approximation(d, x0, w0, HORIZON_S, DT_S, 5)
    assert paper_res.diverged_at is not None
    k = next(i for i, c in enumerate(newton.C) if c <= 1.001 * optimum.cost)
    assert k <= 2, newton.C                                    # law 2 or 3 is within 0.1 %


def test_final_law_reproduced_by_solve_ivp(paper, newton):
    """The compensation g of the last law, applied through closed_loop (solve_ivp), gives its J."""
    d, x0, w0 = paper
    ref = closed_loop(d, x0, w0, newton.t, newton.g[-1])
    # second-order scheme at h = 0.01 against DOP853 with g interpolated linearly: 1e-5
    assert abs(ref.J - newton.J[-1]) / newton.J[-1] < 3e-5
    assert law_cost(d, ref, w0) == pytest.approx(newton.C[-1], rel=3e-5)
    BtR = d.model.B / 5.0
    np.testing.assert_allclose(newton.g[-1] @ BtR, newton.nu[-1], atol=1e-14)


def test_warm_start_from_the_optimum_stops_at_once(paper, newton):
    d, x0, w0 = paper
    res = solve_compensation(d, x0, w0, HORIZON_S, DT_S, method="newton", nu0=newton.nu[-1])
    assert len(res.C) <= 2 and res.converged
    assert res.C[0] == pytest.approx(newton.C[-1], rel=1e-10)


def test_rudder_penalty_keeps_the_optimised_rudder_near_the_limit(paper, newton):
    d, x0, w0 = paper
    u_free = np.max(np.abs(-(newton.x[-1] @ d.K[0]) - newton.w @ d.Kw[0] - newton.nu[-1]))
    limit = 0.6 * u_free
    res = solve_compensation(d, x0, w0, HORIZON_S, DT_S, method="newton", rudder_limit_rad=limit,
                             rudder_penalty=1e5)
    assert res.converged and np.all(np.diff(res.C) <= 0)
    u = -(res.x[-1] @ d.K[0]) - res.w @ d.Kw[0] - res.nu[-1]
    assert np.max(np.abs(u)) < limit + 0.05 * (u_free - limit)
    assert res.C[-1] > newton.C[-1]                        # the limit costs something


@pytest.mark.parametrize("kwargs, match", [({"method": "paper"}, "method = 'paper': expected one of relaxed, newton"),
                                           ({"max_iterations": 0}, "max_iterations = 0"),
                                           ({"nu0": np.zeros(3)}, "nu0: expected shape"),
                                           ({"rudder_limit_rad": -1.0}, "rudder_limit_rad = -1.0")])
def test_bad_arguments(paper, kwargs, match):
    d, x0, w0 = paper
    with pytest.raises(ConfigError, match=match):
        solve_compensation(d, x0, w0, 10.0, 0.01, **kwargs)
