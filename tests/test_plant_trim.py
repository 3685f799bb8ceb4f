"""Trim, neutral buoyancy and the seabed contact of the MuJoCo plant."""

from __future__ import annotations

import math

import numpy as np
import pytest

from odrc.model import HULL_MASS_KG, coefficient_model, printed_model
from odrc.plant import Plant, PlantConfig

HULL_RADIUS_M = 0.6  # collision capsule of mjcf/auv.xml


@pytest.mark.parametrize("mdl", [printed_model(), coefficient_model()], ids=["printed", "coefficients"])
def test_calm_water_zero_rudder_stays_trimmed_600s(mdl):
    """Zero rudder, calm water, 600 s: roll, pitch and depth stay within 1e-3 of trim, u holds u0."""
    cfg = PlantConfig(mdl, start_depth_m=5.0)
    worst = {"roll": 0.0, "pitch": 0.0, "depth": 0.0, "u": 0.0}
    with Plant(cfg) as plant:
        for _ in range(60):
            plant.step(0.0, n_steps=2500)  # 10 s
            m = plant.measurement()
            worst["roll"] = max(worst["roll"], abs(m.roll))
            worst["pitch"] = max(worst["pitch"], abs(m.pitch))
            worst["depth"] = max(worst["depth"], abs(m.z - 5.0))
            worst["u"] = max(worst["u"], abs(m.u - cfg.speed_m_s))
        assert m.t == pytest.approx(600.0)
        assert abs(m.psi) < 1e-9 and abs(m.y) < 1e-9 and m.x == pytest.approx(1200.0, rel=1e-9)
    assert max(worst.values()) < 1e-3, worst


def test_turning_hull_stays_trimmed():
    """A steady turn (rudder 20 deg) keeps roll, pitch and depth at trim: the motion is planar."""
    with Plant(PlantConfig(coefficient_model(), start_depth_m=8.0)) as plant:
        for _ in range(30):
            plant.step(math.radians(20.0), n_steps=250)
            m = plant.measurement()
            assert abs(m.roll) < 1e-3 and abs(m.pitch) < 1e-3 and abs(m.z - 8.0) < 1e-3
        assert abs(m.r) > 0.01


def test_hull_dropped_onto_the_seabed_comes_to_rest():
    """5 % heavy, dropped from 2 m above the seabed: it lands and skids along it (the speed hold
    still pushes at u0 against friction) without tunnelling, bouncing off or exploding."""
    depth = 20.0
    cfg = PlantConfig(printed_model(), seabed_depth_m=depth, start_depth_m=depth - HULL_RADIUS_M - 2.0,
                      net_buoyancy_n=-0.05 * HULL_MASS_KG * 9.81)
    resting = depth - HULL_RADIUS_M
    with Plant(cfg) as plant:
        zs = []
        for _ in range(600):  # 60 s
            plant.step(0.0, n_steps=25)
            m = plant.measurement()
            zs.append(m.z)
            assert np.isfinite([m.x, m.y, m.z, m.u, m.v, m.w, m.r]).all()
        zs = np.array(zs)
        assert zs.max() < resting + 0.03          # no tunnelling through the seabed
        assert np.all(np.abs(zs[-300:] - resting) < 0.1)  # on it for the last 30 s
        assert abs(m.w) < 0.2 and abs(m.roll) < 0.01 and abs(m.pitch) < 0.02
        assert 0.5 < m.u < cfg.speed_m_s        # friction slows it


def test_hull_starting_on_the_seabed_stays_on_it():
    """Starting on the seabed (2 % heavy): the contact carries it, no sinking, no launch."""
    depth = 20.0
    cfg = PlantConfig(printed_model(), seabed_depth_m=depth, start_depth_m=depth - HULL_RADIUS_M,
                      net_buoyancy_n=-0.02 * HULL_MASS_KG * 9.81)
    with Plant(cfg) as plant:
        zs = []
        for _ in range(300):
            plant.step(0.0, n_steps=25)
            m = plant.measurement()
            zs.append(m.z)
            assert np.isfinite([m.u, m.v, m.r]).all() and abs(m.w) < 0.3
        off = np.abs(np.array(zs) - (depth - HULL_RADIUS_M))
        # the friction at the first touch (hull at u0 = 2 m/s) makes it hop a few cm
        assert off.max() < 0.25 and off[-50:].max() < 0.1
