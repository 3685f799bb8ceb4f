"""The ODRC design's strip-theory disturbance model: E = D H with d = [Y, N] (odrc.design).

The design linearises the plant's strip theory about the nominal run
(:func:`odrc.strip_theory.nominal_load_gains`, :func:`odrc.scenario_objects.strip_disturbance_model`);
these tests check the linearisation against the load the plant actually computes, the
residuals of (20) and (21) with E, that the paper's scalar path is unchanged to the bit, and
that ODRC with the new model beats LQR again on ``moderate``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.linalg

from odrc.design import design_odrc, riccati_residual, sylvester_residual
from odrc.scenario import load_scenario
from odrc.scenario_objects import build_design, build_model, build_sea, nominal_heading_rad
from odrc import waves


def test_paper_design_is_bit_identical_to_the_scalar_formula():
    """E = D H of the paper: P_bar is exactly scipy's Sylvester solution of -P D H (21)."""
    sc = load_scenario("paper")
    model, sea = build_model(sc), build_sea(sc)
    d = build_design(sc)
    F, H = waves.exosystem(sea.design_frequencies, sea.gains)
    S = d.S
    Pbar = scipy.linalg.solve_sylvester((model.A - S @ d.P).T, F, -d.P @ model.D.reshape(-1, 1) @ H)
    assert d.D is None and d.H.shape == (1, 4)
    assert np.array_equal(d.Pbar, Pbar)
    assert np.array_equal(d.E, model.D.reshape(-1, 1) @ H)


def test_strip_design_has_two_outputs_and_tiny_residuals():
    sc = load_scenario("moderate")
    d = build_design(sc)
    n2 = d.F.shape[0]
    assert d.H.shape == (2, n2) and d.D.shape == (4, 2) and d.L.shape == (n2, 2)
    assert np.allclose(d.D[:2], np.linalg.inv(d.model.T)) and not d.D[2:].any()
    A, B = d.model.A, d.model.B
    assert riccati_residual(A, B, d.Q, d.R, d.P) < 1e-12
    assert sylvester_residual(A, B, d.R, d.P, None, d.F, None, d.Pbar, E=d.E) < 1e-12
    assert sylvester_residual(A, B, d.R, d.P, d.D, d.F, d.H, d.Pbar) < 1e-12
    assert np.max(np.linalg.eigvals(d.F - d.L @ d.H).real) < 0.0
    # the same design from E alone
    again = design_odrc(d.model, d.Q, d.R, d.F, d.H, None, d.D)
    assert np.allclose(again.Pbar, d.Pbar, rtol=1e-12, atol=1e-12)


def _fit(y, C, S):
    A = np.column_stack([C, S])
    return np.linalg.lstsq(A, y, rcond=None)[0]


def test_nominal_gains_match_the_plant_load_on_a_straight_run():
    """Y and N the plant computes at zero rudder, fitted on sum g cos(theta), sum g sin(theta)
    (the fit of the issue's measurement), against the same fit of the design's H w."""
    from odrc.plant import Plant, kernel
    from odrc.scenario_objects import build_plant_config, exosystem_state_of

    sc = load_scenario("moderate")
    cfg, sea = build_plant_config(sc), build_sea(sc)
    # The planar plant: the linearisation is about the level hull at the start depth, which
    # the planar plant keeps (with dof 6 the hull heaves and pitches away from it).
    if getattr(cfg, "dof", 3) != 3:
        cfg = dataclasses.replace(cfg, dof=3)
    d = build_design(sc, sea=sea)
    g = sea.amplitude_scale * sea.gains
    rows = []
    with Plant(cfg) as p:
        w_of = exosystem_state_of(p, sea)
        for _ in range(300):       # 12 s
            p.step(0.0, 10)
            th, st = p.wave_phases(), p._hydro.state
            rows.append((st[kernel.LOAD_Y], st[kernel.LOAD_N], *(d.H @ w_of()), g @ np.cos(th), g @ np.sin(th)))
    Y, N, Yd, Nd, C, S = np.array(rows).T
    for meas, model in ((Y, Yd), (N, Nd)):
        cm, cd = _fit(meas, C, S), _fit(model, C, S)
        assert np.max(np.abs(cm - cd)) < 0.05 * np.max(np.abs(cm)), (cm, cd)
        assert np.sqrt(np.mean((meas - model) ** 2)) < 0.1 * np.sqrt(np.mean(meas ** 2))
    # the measurement: Y in quadrature with the old d (sum g cos), N in phase
    assert abs(_fit(Y, C, S)[1]) > 5 * abs(_fit(Y, C, S)[0])
    assert abs(_fit(N, C, S)[0]) > 5 * abs(_fit(N, C, S)[1])


@pytest.mark.slow
def test_odrc_beats_lqr_on_moderate_again(tmp_path):
    from odrc.runner import run_scenario

    sc = load_scenario("moderate")
    J = {c: run_scenario(sc, controller=c, duration_s=60, seed=11, out_dir=tmp_path / c, plots=False,
                         progress=False).metrics["J"] for c in ("odrc", "lqr")}
    assert J["odrc"] < 0.8 * J["lqr"], J
