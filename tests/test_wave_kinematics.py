"""Finite-depth Airy kinematics (odrc.wave_kinematics): dispersion, depth factors, deep-water limit."""

import math

import numpy as np
import pytest

from odrc.errors import ConfigError
from odrc.model import GRAVITY_M_S2 as G
from odrc.wave_kinematics import (deep_water_wave_number, depth_factors, encounter_frequency, orbital_amplitudes,
                                  wave_number)
from odrc.waves import encounter_frequency as deep_encounter_frequency
from odrc.waves import froude_krylov_gains


def test_dispersion_residual_is_machine_precision_over_all_depths():
    h = 5.0
    y = np.logspace(-8, 4, 2001)                       # omega^2 h / g from very shallow to very deep
    omega = np.sqrt(y * G / h)
    k = wave_number(omega, h)
    residual = G * k * np.tanh(k * h) - omega**2
    assert np.all(np.abs(residual) <= 8 * np.finfo(float).eps * omega**2)
    assert np.all(np.diff(k) > 0)                      # k grows with omega


# x tanh x = y, solved independently (bisection to 1e-15 on the monotone function), and the
# tabulated value x(1) = 1.19967864 (e.g. Fenton & McKee 1990, Coastal Eng. 14, table 1)
def _bisect(y: float) -> float:
    lo, hi = 0.0, max(1.0, y + 1.0)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if mid * math.tanh(mid) < y else (lo, mid)
    return 0.5 * (lo + hi)


@pytest.mark.parametrize("y", [1e-4, 0.1, 0.5, 1.0, 2.0, 5.0, 30.0])
def test_dispersion_against_independent_root(y):
    h = 12.0
    kh = wave_number(math.sqrt(y * G / h), h) * h
    assert kh == pytest.approx(_bisect(y), rel=1e-13)


def test_dispersion_known_value():
    assert wave_number(math.sqrt(G), 1.0) == pytest.approx(1.19967864, abs=1e-8)


def test_deep_and_shallow_limits():
    omega = np.array([0.5, 1.0, 2.0])
    # deep: k h > 20 -> k = omega^2 / g
    k = wave_number(omega, 1000.0)
    np.testing.assert_allclose(k, deep_water_wave_number(omega), rtol=1e-14)
    # shallow: k -> omega / sqrt(g h)
    h = 1.0
    w = np.array([1e-4, 1e-3])
    np.testing.assert_allclose(wave_number(w, h), w / math.sqrt(G * h), rtol=1e-6)
    assert wave_number(0.0, h) == 0.0


def test_depth_factors_boundaries_and_deep_limit():
    h, k = 5.0, np.array([0.05, 0.3, 1.0])
    fh_top, fv_top = depth_factors(k, 0.0, h)
    np.testing.assert_allclose(fh_top, 1.0 / np.tanh(k * h), rtol=1e-14)
    np.testing.assert_allclose(fv_top, 1.0, rtol=1e-14)
    fh_bed, fv_bed = depth_factors(k, h, h)
    np.testing.assert_allclose(fh_bed, 1.0 / np.sinh(k * h), rtol=1e-14)
    assert np.all(fv_bed == 0.0)
    z = 3.0
    fh, fv = depth_factors(k, z, h)
    np.testing.assert_allclose(fh, np.cosh(k * (h - z)) / np.sinh(k * h), rtol=1e-13)
    np.testing.assert_allclose(fv, np.sinh(k * (h - z)) / np.sinh(k * h), rtol=1e-13)
    # deep water (k h >= 20 and far above the seabed): exp(-k z) comes back, also where cosh overflows
    kd = np.array([4.0, 50.0, 400.0])
    fh, fv = depth_factors(kd, 0.5, 1000.0)
    np.testing.assert_allclose(fh, np.exp(-kd * 0.5), rtol=1e-14)
    np.testing.assert_allclose(fv, np.exp(-kd * 0.5), rtol=1e-14)


def test_deep_water_reproduces_the_old_froude_krylov_gain():
    omega = np.linspace(0.3, 2.0, 12)
    a = np.full(12, 0.4)
    amp = orbital_amplitudes(omega, a, 5.0, 2000.0)
    rho, vol, ca = 1025.0, 6.6, 1.0
    old = froude_krylov_gains(omega, a, 5.0, vol, rho, ca, encounter_angle_rad=math.pi / 2)
    np.testing.assert_allclose(rho * vol * (1 + ca) * amp["u_dot"], old, rtol=1e-12)


def test_encounter_frequency_reduces_to_deep_water_form():
    omega = np.linspace(0.2, 1.5, 9)
    for beta in (0.0, 0.7, math.pi):
        np.testing.assert_allclose(encounter_frequency(omega, deep_water_wave_number(omega), 2.0, beta),
                                   deep_encounter_frequency(omega, 2.0, beta), rtol=1e-14, atol=1e-15)
    # shallow water: larger k at the same omega, so a larger Doppler shift in a head sea
    k5 = wave_number(omega, 5.0)
    assert np.all(encounter_frequency(omega, k5, 2.0, math.pi) > deep_encounter_frequency(omega, 2.0, math.pi))


def test_shallow_scenario_factor():
    """The `shallow` scenario: hull at 4 m in 5 m of water; long waves move it much more than deep theory says."""
    omega = np.array([0.4, 0.8, 1.2])
    fin = orbital_amplitudes(omega, 1.0, 4.0, 5.0)["u_dot"]
    deep = omega**2 * np.exp(-omega**2 / G * 4.0)
    ratio = fin / deep
    assert ratio[0] > 3.0 and np.all(np.diff(ratio) < 0)


@pytest.mark.parametrize("call, field", [
    (lambda: wave_number(1.0, 0.0), "water depth"),
    (lambda: wave_number(-1.0, 5.0), "omega"),
    (lambda: depth_factors(0.1, 6.0, 5.0), "point depth"),
])
def test_bad_input_is_one_line(call, field):
    with pytest.raises(ConfigError) as exc:
        call()
    assert field in str(exc.value) and "\n" not in str(exc.value)
