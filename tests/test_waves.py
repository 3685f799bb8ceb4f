import numpy as np
import pytest
from scipy.integrate import quad

from odrc.waves import (discretise_spectrum, encounter_frequency, exosystem, exosystem_state, jonswap,
                        pierson_moskowitz, pm_peak_frequency, wave_elevation)
from odrc.approx import exosystem_trajectory


@pytest.mark.parametrize("hs", [1.0, 2.0, 4.0, 6.0])
def test_pm_zeroth_moment_is_hs_squared_over_16(hs):
    m0, _ = quad(lambda w: pierson_moskowitz(w, hs), 0.05, 20.0, limit=200)
    # 3.11 in B_pm is rounded; A/(4B) is 0.26 % above Hs^2/16 with g = 9.81
    assert m0 == pytest.approx(hs**2 / 16, rel=5e-3)


def test_pm_peak_location():
    hs = 4.0
    w = np.linspace(0.2, 2.0, 200001)
    assert w[np.argmax(pierson_moskowitz(w, hs))] == pytest.approx(pm_peak_frequency(hs), abs=1e-4)
    assert pm_peak_frequency(hs) == pytest.approx((4 * 3.11 / hs**2 / 5) ** 0.25)


@pytest.mark.parametrize("gamma", [1.0, 3.3, 7.0])
def test_jonswap_keeps_hs_and_peak(gamma):
    hs, wp = 3.0, 0.7
    m0, _ = quad(lambda w: jonswap(w, hs, wp, gamma), 0.05, 20.0, limit=400, points=[wp])
    assert m0 == pytest.approx(hs**2 / 16, rel=0.03)
    w = np.linspace(0.3, 2.0, 170001)
    assert w[np.argmax(jonswap(w, hs, wp, gamma))] == pytest.approx(wp, abs=2e-3)
    # the peak sharpens with gamma
    assert jonswap(wp, hs, wp, gamma) == pytest.approx(gamma * (1 - 0.287 * np.log(gamma)) * jonswap(wp, hs, wp, 1.0))


def test_long_realisation_significant_height():
    hs = 4.0
    comps = discretise_spectrum(None, 0.2, 3.0, 400, seed=11, significant_height_m=hs)
    assert comps.significant_height_m == pytest.approx(hs, rel=0.01)
    t = np.arange(0.0, 3 * 3600.0, 0.25)
    zeta = wave_elevation(t, comps)
    assert 4 * np.std(zeta) == pytest.approx(hs, rel=0.05)


def test_phases_are_seeded():
    a = discretise_spectrum(None, 0.3, 2.0, 10, seed=5, significant_height_m=2.0)
    b = discretise_spectrum(None, 0.3, 2.0, 10, seed=5, significant_height_m=2.0)
    c = discretise_spectrum(None, 0.3, 2.0, 10, seed=6, significant_height_m=2.0)
    np.testing.assert_array_equal(a.phase_rad, b.phase_rad)
    assert not np.allclose(a.phase_rad, c.phase_rad)


def test_encounter_frequency():
    w = np.array([0.5, 1.0])
    np.testing.assert_allclose(encounter_frequency(w, 0.0, 0.3), w)
    np.testing.assert_allclose(encounter_frequency(w, 2.0, np.pi / 2), w, atol=1e-15)  # beam sea
    np.testing.assert_allclose(encounter_frequency(w, 2.0, np.pi), w + w**2 * 2.0 / 9.81)  # head sea
    np.testing.assert_allclose(encounter_frequency(w, 2.0, 0.0), w - w**2 * 2.0 / 9.81)  # following


def test_exosystem_output_is_the_sum_of_cosines():
    freqs = np.array([0.632, 1.047, 1.5])
    gains = np.array([12.0, 16.0, 3.0])
    phases = np.array([0.3, 2.0, -1.0])
    F, H = exosystem(freqs, gains)
    t = np.linspace(0.0, 60.0, 601)
    w = exosystem_trajectory(F, exosystem_state(0.0, freqs, phases), t)
    np.testing.assert_allclose((w @ H.T)[:, 0], np.cos(np.outer(t, freqs) + phases) @ gains, atol=1e-10)
    np.testing.assert_allclose(w, exosystem_state(t, freqs, phases), atol=1e-10)
    # and w' = F w
    from scipy.linalg import expm
    np.testing.assert_allclose(expm(F * 7.3) @ w[0], exosystem_state(7.3, freqs, phases), atol=1e-9)


def test_froude_krylov_load_is_the_beam_component():
    from odrc.waves import froude_krylov_gains

    w, amp = np.array([0.6, 0.9]), np.array([0.5, 0.3])
    beam = froude_krylov_gains(w, amp, 5.0, 6.62)
    np.testing.assert_allclose(beam, 1025 * 6.62 * 2 * w**2 * amp * np.exp(-w**2 / 9.81 * 5.0))
    np.testing.assert_allclose(froude_krylov_gains(w, amp, 5.0, 6.62, encounter_angle_rad=np.pi / 6), 0.5 * beam)
    np.testing.assert_allclose(froude_krylov_gains(w, amp, 5.0, 6.62, encounter_angle_rad=np.pi), 0.0, atol=1e-9)
