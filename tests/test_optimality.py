"""Independent optimality check of the Nth-order ODRC law against the TPBV problem (18).

Case: printed model (30), signed reading with f scaled by 0.3 (so that the successive
approximation (25)-(26) converges: sup|g^k - g^(k-1)| shrinks by ~2x per iteration),
Q = I, R = 5, the paper's two wave components with H = [12.0638, 16.0068, 0, 0],
x0 = [0, 0, 0.3, 0], unit oscillators scaled by 0.1, horizon 20 s, dt 0.01.
"""

import numpy as np
import pytest

from odrc.approx import closed_loop, successive_approximation
from odrc.design import design_odrc
from odrc.model import printed_model
from odrc.optimal import (costate_hessian, law_cost, solve_direct, solve_tpbv, terminal_cost,
                          _smooth_basis)
from odrc.waves import exosystem, exosystem_state

FREQS = np.array([0.6320, 1.0470])
GAINS = np.array([12.0638, 16.0068])
HORIZON_S = 20.0
X0 = np.array([0.0, 0.0, 0.3, 0.0])


def _design(reading="signed", scale=0.3):
    F, H = exosystem(FREQS, GAINS)
    return design_odrc(printed_model(reading).scaled_nonlinearity(scale), np.eye(4), 5.0, F, H)


W0 = 0.1 * exosystem_state(0.0, FREQS, np.array([0.0, 0.0]))


@pytest.fixture(scope="module")
def case():
    d = _design()
    opt = solve_tpbv(d, X0, W0, HORIZON_S, smoothing_eps=1e-4)
    res = successive_approximation(d, X0, W0, HORIZON_S, 0.01, 8)
    laws = [closed_loop(d, X0, W0, res.t, g) for g in res.g]
    return d, opt, res, laws


def test_bvp_converged_with_small_residual(case):
    d, opt, _, _ = case
    assert opt.converged, opt.message
    assert opt.max_residual < 1e-5
    assert opt.boundary_residual < 1e-9
    assert np.allclose(opt.x[0], X0)
    # lambda(tf) = P x(tf) + P_bar w(tf): the meaning of approx.py's g(tf) = 0
    assert np.allclose(opt.lam[-1], d.P @ opt.x[-1] + d.Pbar @ opt.w[-1], atol=1e-6)
    # u = -R^-1 B^T lambda
    assert np.allclose(opt.u, -(opt.lam @ d.model.B) / 5.0)


def test_iteration_converges_on_this_case(case):
    _, _, res, _ = case
    assert res.diverged_at is None
    dg = res.sup_dg[1:]
    assert all(b < 0.9 * a for a, b in zip(dg, dg[1:])), dg
    assert dg[-1] < 0.05 * dg[0], dg


def test_nth_order_law_within_one_percent_of_optimum(case):
    d, opt, res, laws = case
    assert not laws[-1].diverged
    J_N = laws[-1].J
    assert abs(J_N - opt.J) / opt.J < 0.01
    # much tighter in fact: the fixed point of (25)-(26) is the BVP solution
    assert abs(J_N - opt.J) / opt.J < 1e-4
    assert np.max(np.abs(res.x[-1] - opt.x)) < 1e-3


def test_bolza_cost_of_every_law_not_below_optimum(case):
    d, opt, _, laws = case
    for k, cl in enumerate(laws, start=1):
        C = law_cost(d, cl, W0)
        assert C >= opt.cost * (1 - 1e-6), (k, C, opt.cost)


def test_nth_order_law_not_worse_than_first(case):
    _, _, _, laws = case
    J1, JN = laws[0].J, laws[-1].J
    assert JN <= J1 * (1 + 1e-9), (J1, JN)


def test_direct_method_brackets_and_extrapolates_to_bvp():
    """Piecewise-constant u: C_direct >= C_bvp, and Richardson (h^2) extrapolation meets it."""
    d = _design()
    opt = solve_tpbv(d, X0, W0, HORIZON_S, smoothing_eps=1e-4)
    coarse = solve_direct(d, X0, W0, HORIZON_S, segment_s=1.0, substeps=10)
    fine = solve_direct(d, X0, W0, HORIZON_S, segment_s=0.5, substeps=5)
    assert coarse.converged and fine.converged
    assert coarse.cost >= fine.cost >= opt.cost
    extrap = fine.cost + (fine.cost - coarse.cost) / 3.0
    assert abs(extrap - opt.cost) / opt.cost < 1e-3
    assert abs(fine.J - opt.J) / opt.J < 0.01


def test_terminal_cost_formula():
    d = _design()
    x, w = np.array([0.1, -0.2, 0.3, 0.4]), np.array([1.0, 0.5, -0.2, 0.1])
    assert terminal_cost(d, x, w) == pytest.approx(x @ d.P @ x + 2 * x @ d.Pbar @ w)


@pytest.mark.parametrize("reading", ["signed", "squares"])
def test_costate_hessian_matches_finite_differences(reading):
    d = _design(reading, 1.0)
    x, lam, e = np.array([0.3, -0.2, 0.1, 0.0]), np.array([1.0, 2.0, 3.0, 4.0]), 1e-6
    num = np.column_stack([(d.model.f_x(x + e * np.eye(4)[b]).T @ lam
                            - d.model.f_x(x - e * np.eye(4)[b]).T @ lam) / (2 * e) for b in range(4)])
    assert np.allclose(costate_hessian(d, x, lam), num, atol=1e-7)


def test_smoothed_signed_basis_derivatives():
    v, r, eps, e = np.array([0.01, -0.3]), np.array([-0.002, 0.5]), 1e-2, 1e-7
    phi, d1, d2 = _smooth_basis(v, r, eps)
    dv = (_smooth_basis(v + e, r, eps)[0] - _smooth_basis(v - e, r, eps)[0]) / (2 * e)
    d1v = (_smooth_basis(v + e, r, eps)[1] - _smooth_basis(v - e, r, eps)[1]) / (2 * e)
    d1r = (_smooth_basis(v, r + e, eps)[1] - _smooth_basis(v, r - e, eps)[1]) / (2 * e)
    assert np.allclose(dv, d1[..., 0], atol=1e-7)
    assert np.allclose(d1v, d2[..., 0], atol=1e-6)
    assert np.allclose(d1r, d2[..., 1], atol=1e-6)
    # within G eps^2 of the exact signed basis
    exact = np.stack([v * abs(v), r * abs(r), v * abs(r), abs(v) * r], axis=-1)
    assert np.max(np.abs(phi - exact)) <= eps**2


def test_newton_agrees_with_the_converged_paper_iteration(case):
    """Where (25)-(26) converge (f scaled by 0.3), Newton's method on C finds the same law."""
    from odrc.compensation import solve_compensation

    d, opt, res, laws = case
    nw = solve_compensation(d, X0, W0, HORIZON_S, 0.01, method="newton")
    assert nw.converged and np.all(np.diff(nw.C) <= 0)
    assert abs(nw.J[-1] - laws[-1].J) / laws[-1].J < 1e-4
    assert abs(nw.C[-1] - opt.cost) / opt.cost < 1e-4
    assert np.max(np.abs(nw.x[-1] - res.x[-1])) < 1e-3
