"""The ODRC design's strip-theory disturbance model: E = D H with d = [Y, N] (odrc.design).

The design linearises the plant's strip theory about the nominal run
(:func:`odrc.strip_theory.nominal_load_gains`, :func:`odrc.scenario_objects.strip_disturbance_model`);
these tests check the linearisation against the load the plant actually computes, the
residuals of (20) and (21) with E, that the paper's scalar path is unchanged to the bit, and
that ODRC with the new model beats LQR again on ``moderate``.
"""

from __future__ import annotations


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


def _straight_run(sc, relative: bool):
    """(plant's Y, N, design's Y, N, sum g cos theta, sum g sin theta) over 12 s at zero rudder.
    ``relative`` (dof 6): the plant's forcing includes the Table 2 linear terms on the orbital
    sway velocity at the actual speed, -u A1(1 m/s) [v_orb; 0] (kernel state ORB_V)."""
    from odrc.plant import Plant, kernel
    from odrc.scenario_objects import build_plant_config, exosystem_state_of
    from odrc.six_dof import six_dof_params

    cfg, sea = build_plant_config(sc), build_sea(sc)
    d = build_design(sc, sea=sea)
    a1 = six_dof_params().a1_per_speed[:, 0] if relative else np.zeros(2)
    g = sea.amplitude_scale * sea.gains
    rows = []
    with Plant(cfg) as p:
        w_of = exosystem_state_of(p, sea)
        for _ in range(300):       # 12 s
            p.step(0.0, 10)
            th, st, u = p.wave_phases(), p._hydro.state, p.measurement().u
            vo = st[kernel.ORB_V] if relative else 0.0
            rows.append((st[kernel.LOAD_Y] - u * a1[0] * vo, st[kernel.LOAD_N] - u * a1[1] * vo,
                         *(d.H @ w_of()), g @ np.cos(th), g @ np.sin(th)))
    return np.array(rows).T


def test_nominal_gains_match_the_plant_load_on_a_straight_run():
    """Y and N the planar plant computes at zero rudder, fitted on sum g cos(theta), sum g
    sin(theta) (the fit of the issue's measurement), against the same fit of the design's H w
    (the design of the planar plant: strip load only)."""
    # the full sea from t = 0 (no ramp-in): the fit is over the first 12 s
    sc = load_scenario("moderate").with_overrides({"model": {"dof": 3}, "wave": {"ramp_s": 0.0}})
    Y, N, Yd, Nd, C, S = _straight_run(sc, relative=False)
    for meas, model in ((Y, Yd), (N, Nd)):
        cm, cd = _fit(meas, C, S), _fit(model, C, S)
        assert np.max(np.abs(cm - cd)) < 0.05 * np.max(np.abs(cm)), (cm, cd)
        assert np.sqrt(np.mean((meas - model) ** 2)) < 0.1 * np.sqrt(np.mean(meas ** 2))
    # the measurement: Y in quadrature with the old d (sum g cos), N in phase
    assert abs(_fit(Y, C, S)[1]) > 5 * abs(_fit(Y, C, S)[0])
    assert abs(_fit(N, C, S)[0]) > 5 * abs(_fit(N, C, S)[1])


def test_nominal_gains_include_the_relative_velocity_forcing_with_six_dof():
    """dof 6: the plant's sway and yaw forcing is the strip load plus -u A1 [v_orb; 0] (the hull's
    Table 2 forces on the velocity relative to the waves); the design's H w (nominal gains with
    ``relative_sway``) matches its straight-run fit, and the relative-velocity part is not
    negligible (it changes the in-phase part of Y's fit by more than 5 % of the fit).  ``moderate`` with H1/3 = 0.2 m: the
    linearisation is about the level hull at the start depth, and in the 2 m sea the 6-DOF hull
    pitches (up to 0.12 rad) and so changes depth by up to 2 m in 12 s, which changes the load by
    the depth factor exp(-k dz); a tenth of the sea keeps the hull near the nominal pose (the
    loads are linear in the amplitude, the fits are relative)."""
    sc = load_scenario("moderate").with_overrides({"wave": {"significant_height_m": 0.2, "ramp_s": 0.0}})
    assert sc.dof == 6
    Y, N, Yd, Nd, C, S = _straight_run(sc, relative=True)
    for meas, model in ((Y, Yd), (N, Nd)):
        cm, cd = _fit(meas, C, S), _fit(model, C, S)
        print("fit (cos, sin): plant", cm, "design", cd)
        assert np.max(np.abs(cm - cd)) < 0.05 * np.max(np.abs(cm)), (cm, cd)
        assert np.sqrt(np.mean((meas - model) ** 2)) < 0.1 * np.sqrt(np.mean(meas ** 2))
    Y0, *_ = _straight_run(sc, relative=False)       # the strip load alone
    # v_orb is in phase with cos(theta), the strip load's Y in quadrature: the relative-velocity
    # part is the in-phase coefficient (measured 0.054 against -0.006 of the strip load alone)
    assert abs(_fit(Y, C, S)[0] - _fit(Y0, C, S)[0]) > 0.05 * np.max(np.abs(_fit(Y, C, S)))


def test_odrc_beats_lqr_on_moderate_again(tmp_path):
    from odrc.runner import run_scenario

    sc = load_scenario("moderate")
    J = {c: run_scenario(sc, controller=c, duration_s=60, seed=11, out_dir=tmp_path / c, plots=False,
                         progress=False).metrics["J"] for c in ("odrc", "lqr")}
    assert J["odrc"] < 0.8 * J["lqr"], J
