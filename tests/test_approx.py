import numpy as np
import pytest
from scipy.integrate import solve_ivp

from odrc.approx import (average_index, closed_loop, exosystem_trajectory, propagate_held,
                         successive_approximation, zoh_matrices)
from odrc.errors import ConfigError
from odrc.waves import exosystem_state

from conftest import PAPER_FREQS


def _propagate_loop(Phi, Gamma, z0, u):
    """Independent reference of :func:`odrc.approx.propagate_held`: the plain per-step recursion."""
    z = np.empty((u.shape[0] + 1, Phi.shape[0]))
    z[0] = z0
    Gu = u @ Gamma.T
    for k in range(u.shape[0]):
        z[k + 1] = Phi @ z[k] + Gu[k]
    return z


def test_propagation_is_exact_for_piecewise_constant_input():
    rng = np.random.default_rng(1)
    A = np.array([[-0.2, -1.1, 0, 0], [-0.08, -0.66, 0, 0], [0, -1, 0, 0], [0, 0, 1, 0]]) - 0.1 * np.eye(4)
    dt, n = 0.1, 50
    Phi, Gam = zoh_matrices(A, dt)
    u = rng.normal(size=(n, 4))
    z0 = rng.normal(size=4)
    z = propagate_held(Phi, Gam, z0, u)
    # independent: solve_ivp interval by interval with the input held constant
    zi = z0.copy()
    for k in range(n):
        sol = solve_ivp(lambda t, x: A @ x + u[k], (0, dt), zi, rtol=1e-12, atol=1e-12)
        zi = sol.y[:, -1]
        np.testing.assert_allclose(z[k + 1], zi, atol=1e-9)


def test_vectorised_propagation_equals_plain_loop():
    rng = np.random.default_rng(2)
    A = rng.normal(size=(4, 4)) - 3 * np.eye(4)
    Phi, Gam = zoh_matrices(A, 0.01)
    u = rng.normal(size=(5000, 4))
    np.testing.assert_allclose(propagate_held(Phi, Gam, np.ones(4), u), _propagate_loop(Phi, Gam, np.ones(4), u),
                               atol=1e-10)


def test_average_index_of_constant_signal():
    t = np.linspace(0, 10, 101)
    x = np.tile([1.0, 2.0, 0.0, 0.0], (101, 1))
    assert average_index(t, x, np.full(101, 0.5), np.eye(4), np.array([[4.0]])) == pytest.approx(5.0 + 1.0)


def test_linear_model_needs_no_compensation(paper_design):
    lin = paper_design.__class__(**{**paper_design.__dict__, "model": paper_design.model.scaled_nonlinearity(0.0)})
    w0 = exosystem_state(0.0, PAPER_FREQS, [0.4, 1.1])
    res = successive_approximation(lin, np.array([0.1, 0.0, 0.5, 0.0]), w0, 30.0, 0.01, 3)
    assert all(np.max(np.abs(g)) == 0.0 for g in res.g)
    np.testing.assert_allclose(res.x[0], res.x[2])
    # x^(1) is the linear closed loop under LQR + feed-forward
    cl = closed_loop(lin, np.array([0.1, 0.0, 0.5, 0.0]), w0, res.t)
    assert np.max(np.abs(cl.x - res.x[0])) < 2e-4


def test_iteration_converges_when_the_nonlinearity_is_mild(paper_design):
    mild = paper_design.__class__(**{**paper_design.__dict__, "model": paper_design.model.scaled_nonlinearity(0.01)})
    w0 = exosystem_state(0.0, PAPER_FREQS, [0.0, 0.0])
    res = successive_approximation(mild, np.array([0.0, 0.0, 1.0, 0.0]), w0, 100.0, 0.01, 6)
    assert res.diverged_at is None
    steps = np.array(res.sup_dg[1:])
    assert np.all(np.diff(steps) < 0), steps         # sup|g_k - g_k-1| shrinks with k
    assert steps[-1] < 1e-3 * steps[0]


def test_divergence_is_reported(paper_design):
    w0 = exosystem_state(0.0, PAPER_FREQS, [0.0, 0.0])
    res = successive_approximation(paper_design, np.zeros(4), w0, 100.0, 0.01, 6)
    assert res.diverged_at is not None and res.J_approx[-1] == float("inf")


def test_closed_loop_reports_blow_up():
    from odrc.design import design_odrc
    from odrc.model import printed_model
    from odrc.waves import exosystem

    F, H = exosystem(PAPER_FREQS, [12.0638, 16.0068])
    d = design_odrc(printed_model("squares"), np.eye(4), 5.0, F, H)
    t = np.linspace(0, 100, 1001)
    # calm water (w = 0): the squares reading sends v below -0.116 m/s and escapes in finite time
    cl = closed_loop(d, np.array([0.0, 0.0, 0.3, 0.0]), np.zeros(4), t)
    assert cl.diverged and cl.J == float("inf")


def test_exosystem_trajectory_of_zero_frequency_is_a_ramp():
    from odrc.waves import exosystem
    F, _ = exosystem([0.0], [1.0])
    w = exosystem_trajectory(F, np.array([1.0, 0.5]), np.array([0.0, 2.0]))
    np.testing.assert_allclose(w, [[1.0, 0.5], [2.0, 0.5]])


@pytest.mark.parametrize("kwargs, match", [({"iterations": 0}, "iterations = 0"),
                                           ({"dt_s": 0.0}, "dt_s = 0.0"),
                                           ({"x0": np.zeros(3)}, "x0, w0: expected shapes")])
def test_bad_arguments(paper_design, kwargs, match):
    args = dict(x0=np.zeros(4), w0=np.zeros(4), horizon_s=10.0, dt_s=0.01, iterations=2)
    args.update(kwargs)
    with pytest.raises(ConfigError, match=match):
        successive_approximation(paper_design, **args)
