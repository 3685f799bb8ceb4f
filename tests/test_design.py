import numpy as np
import pytest

from conftest import PAPER_FREQS, PAPER_P, PAPER_PBAR
from odrc.design import (design_odrc, observer_gain, observer_poles, riccati_residual, solve_riccati,
                         sylvester_residual)
from odrc.errors import DesignError
from odrc.model import coefficient_model, printed_model
from odrc.waves import exosystem


def test_riccati_matches_eq_32(paper_design):
    np.testing.assert_allclose(paper_design.P, PAPER_P, atol=1e-4)


def test_sylvester_matches_eq_32(paper_design):
    assert np.max(np.abs(paper_design.Pbar - PAPER_PBAR)) < 0.05


def test_residuals_are_tiny(paper_design):
    d, m = paper_design, paper_design.model
    assert riccati_residual(m.A, m.B, d.Q, d.R, d.P) < 1e-9
    assert sylvester_residual(m.A, m.B, d.R, d.P, m.D, d.F, d.H, d.Pbar) < 1e-9


def test_gains_and_poles(paper_design):
    d = paper_design
    np.testing.assert_allclose(d.K, (d.model.B @ d.P / 5.0).reshape(1, -1))
    np.testing.assert_allclose(d.Kw, (d.model.B @ d.Pbar / 5.0).reshape(1, -1))
    assert np.all(d.closed_loop_poles.real < 0)
    np.testing.assert_allclose(np.sort_complex(d.observer_poles), np.sort_complex(observer_poles(PAPER_FREQS)),
                               atol=1e-8)


def test_feedforward_cancels_wave_in_steady_state(paper_design):
    # With x = Pbar-driven steady state the Sylvester identity gives zero residual along w(t):
    d = paper_design
    m = d.model
    lhs = (m.A - d.S @ d.P).T @ d.Pbar + d.Pbar @ d.F
    np.testing.assert_allclose(lhs, -d.P @ m.D.reshape(-1, 1) @ d.H, atol=1e-10)


def test_coefficient_model_design_is_stabilising():
    F, H = exosystem(PAPER_FREQS, [2000.0, 1500.0])
    d = design_odrc(coefficient_model(2.0), np.eye(4), 5.0, F, H)
    assert np.all(d.closed_loop_poles.real < 0)
    assert np.all(d.observer_poles.real < 0)


def test_many_components_fall_back_to_kalman_observer():
    freqs = np.linspace(0.4, 1.6, 12)
    F, H = exosystem(freqs, np.exp(-((freqs - 0.9) ** 2) / 0.1))
    d = design_odrc(printed_model(), np.eye(4), 5.0, F, H)
    assert d.L.shape == (24, 1)
    assert np.all(d.observer_poles.real < 0)


def test_unobservable_exosystem_is_refused():
    F, H = exosystem([0.5, 1.0], [1.0, 0.0])
    with pytest.raises(DesignError, match="observ"):
        observer_gain(F, H, observer_poles([0.5, 1.0]))


def test_unstabilisable_pair_is_refused():
    A = np.diag([1.0, 2.0])
    with pytest.raises(DesignError):
        solve_riccati(A, np.array([1.0, 0.0]), np.eye(2), np.eye(1))
