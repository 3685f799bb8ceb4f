"""MuJoCo plant against the pure solve_ivp reference (odrc.plant.reference_integrator), 100 s per case.

Heading, yaw rate and sway of the MuJoCo run must stay within 1e-3 (rad, rad/s, m/s) of the
reference fed with the logged rudder angle, for both models.  The big manoeuvres use the
signed reading: with the printed "squares" reading the open loop escapes as soon as the sway
drops below about -0.116 m/s (see docs/paper notes), so only a small step is checked there.
Measured errors with RK4 at dt = 0.004 s are ~1e-7 (semi-implicit Euler: up to 3.5e-3 in
the wave cases, which is why RK4 is the default).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import zigzag
from plant_runs import fly_logged
from odrc.current import CurrentConfig
from odrc.model import coefficient_model, printed_model
from odrc.plant import Plant, PlantConfig, WaveConfig, reference_trajectory
from odrc.waves import froude_krylov_gains

TOL = 1e-3
T_END = 100.0
DEG10 = math.radians(10.0)
PAPER_FREQS = (0.6320, 1.0470)
PAPER_GAINS = (12.0638, 16.0068)


def run_and_reference(cfg: PlantConfig, logic, t_end: float = T_END, per_control: int = 10):
    """Run the plant with a 25 Hz command (``logic(measurement)``), log the rudder angle at
    every physics step and the state at every command, and integrate the reference."""
    keys = ("t", "psi", "r", "v", "x", "y")
    log, t_fine, rudder_fine, phases = fly_logged(
        cfg, logic, t_end, lambda m: {k: m.psi_unwrapped if k == "psi" else getattr(m, k) for k in keys},
        per_control, at_end=lambda plant: plant.wave_phases())
    log["rudder"] = rudder_fine
    ref = reference_trajectory(cfg, log["t"], lambda s: float(np.interp(s, t_fine, rudder_fine)))
    return log, ref, phases


MODELS = {"printed": printed_model("signed"), "coefficients": coefficient_model(reading="signed")}
# sign of the turn a positive rudder gives: b2 > 0 printed, N'd < 0 for Table 2
TURN = {"printed": 1.0, "coefficients": -1.0}


def wave_gains(name):
    if name == "printed":
        return PAPER_GAINS
    # Froude-Krylov sway force (N) of 1 m and 0.6 m components at 5 m depth
    return tuple(froude_krylov_gains(np.array(PAPER_FREQS), np.array([1.0, 0.6]), 5.0, 6.62))


def case(name, kind):
    mdl = MODELS[name]
    if kind == "rudder_step":
        return PlantConfig(mdl), lambda m: DEG10
    if kind == "zigzag_10_10":
        return PlantConfig(mdl), zigzag(DEG10, TURN[name])
    if kind == "waves":
        return PlantConfig(mdl, wave=WaveConfig(PAPER_FREQS, wave_gains(name), (0.3, 1.2))), lambda m: 0.0
    if kind == "beam_current":
        # 0.5 m/s towards east, heading north; the rudder step turns the hull through it so
        # that the current rotates in the body frame
        return PlantConfig(mdl, current=CurrentConfig(0.5, math.pi / 2)), \
            lambda m: DEG10 if m.t >= 5.0 else 0.0
    raise ValueError(kind)


@pytest.mark.parametrize("name", sorted(MODELS))
@pytest.mark.parametrize("kind", ["rudder_step", "zigzag_10_10", "waves", "beam_current"])
def test_mujoco_matches_reference(name, kind):
    cfg, logic = case(name, kind)
    log, ref, _ = run_and_reference(cfg, logic)
    err = {k: float(np.max(np.abs(log[k] - getattr(ref, k)))) for k in ("psi", "r", "v")}
    assert max(err.values()) < TOL, err
    # the case is not trivial: something happened
    assert np.max(np.abs(log["r"])) > 1e-3
    if kind == "zigzag_10_10":
        assert np.sum(np.abs(np.diff(np.sign(log["rudder"])))) >= 8  # at least four switches
    if kind == "beam_current":
        for k in ("x", "y"):
            assert np.max(np.abs(log[k] - getattr(ref, k))) < TOL


def test_follow_encounter_and_varying_current():
    """Encounter frequency following heading and speed, Gauss-Markov current: phases, state, position."""
    cfg = PlantConfig(MODELS["coefficients"],
                      wave=WaveConfig(PAPER_FREQS, wave_gains("coefficients"), (0.3, 1.2),
                                      direction_rad=math.radians(40), encounter="follow"),
                      current=CurrentConfig(0.4, 1.0, speed_std_m_s=0.1, direction_std_rad=0.3,
                                            time_constant_s=20.0, seed=7))
    log, ref, phases = run_and_reference(cfg, zigzag(DEG10, TURN["coefficients"]), t_end=60.0)
    for k in ("psi", "r", "v", "x", "y"):
        assert np.max(np.abs(log[k] - getattr(ref, k))) < TOL, k
    assert np.max(np.abs(phases - ref.theta[:, -1])) < 1e-6


def test_strip_load_follow_encounter_and_varying_current():
    """Load mode "strip" (odrc.strip_theory at the live heading, finite depth 20 m), encounter
    following the hull, Gauss-Markov current, zigzag: the MuJoCo coupling against the reference
    that calls the same load function, to 1e-6 (measured ~2e-7 in psi, r, v)."""
    cfg = PlantConfig(MODELS["coefficients"],
                      wave=WaveConfig(PAPER_FREQS, (0.0, 0.0), (0.3, 1.2), direction_rad=math.radians(40),
                                      encounter="follow", amplitudes_m=(1.0, 0.6), load="strip"),
                      current=CurrentConfig(0.4, 1.0, speed_std_m_s=0.1, direction_std_rad=0.3,
                                            time_constant_s=20.0, seed=7))
    log, ref, phases = run_and_reference(cfg, zigzag(DEG10, TURN["coefficients"]), t_end=60.0)
    for k in ("psi", "r", "v"):
        assert np.max(np.abs(log[k] - getattr(ref, k))) < 1e-6, k
    for k in ("x", "y"):
        assert np.max(np.abs(log[k] - getattr(ref, k))) < 1e-5, k
    assert np.max(np.abs(phases - ref.theta[:, -1])) < 1e-6
    assert np.max(np.abs(ref.d)) > 1e3      # the strip load acted (N)


def test_reference_refuses_a_strip_sea_with_an_explicit_current():
    """The strip load's phases need the position relative to the water, which the reference
    has only with the config's own current: an explicit current_of_t is refused in one line."""
    from odrc.plant.reference_integrator import reference_trajectory
    cfg = PlantConfig(MODELS["coefficients"],
                      wave=WaveConfig(PAPER_FREQS, (0.0, 0.0), (0.3, 1.2), encounter="follow",
                                      amplitudes_m=(1.0, 0.6), load="strip"))
    with pytest.raises(ValueError, match="^reference_trajectory: load 'strip' takes the config's own current"):
        reference_trajectory(cfg, np.linspace(0.0, 1.0, 3), lambda t: 0.0, current_of_t=lambda t: (0.1, 0.0))


def test_printed_squares_small_step():
    """The printed reading (squares) with a -5 deg step, which stays bounded (+0.5 deg escapes)."""
    cfg = PlantConfig(printed_model("squares"))
    log, ref, _ = run_and_reference(cfg, lambda m: math.radians(-5.0))
    for k in ("psi", "r", "v"):
        assert np.max(np.abs(log[k] - getattr(ref, k))) < TOL, k


@pytest.mark.parametrize("name", sorted(MODELS))
def test_closed_odrc_loop_matches_reference(name):
    """The ODRC law (observer mode) closing the loop on MuJoCo, a 20 deg heading change in waves."""
    from odrc.controllers import HeadingReference, make_controller
    from odrc.design import design_odrc
    from odrc.waves import exosystem

    cfg = PlantConfig(MODELS[name], wave=WaveConfig(PAPER_FREQS, wave_gains(name), (0.3, 1.2)))
    F, H = exosystem(PAPER_FREQS, wave_gains(name))
    design = design_odrc(MODELS[name], np.eye(4), 5.0, F, H)
    ctrl = make_controller("odrc", design, dt=0.04, rudder_limit_rad=cfg.rudder_limit_rad,
                           reference=HeadingReference([(0.0, 0.0), (10.0, math.radians(20.0))]))
    log, ref, _ = run_and_reference(cfg, lambda m: ctrl.update(m.t, m))
    err = {k: float(np.max(np.abs(log[k] - getattr(ref, k)))) for k in ("psi", "r", "v")}
    assert max(err.values()) < TOL, err
    assert np.max(np.abs(log["rudder"])) > math.radians(2.0)        # the controller really steered
    assert abs(np.mean(log["psi"][-1000:]) - math.radians(20.0)) < math.radians(10.0)  # and turned
