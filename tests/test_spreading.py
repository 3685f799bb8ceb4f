"""Short-crested sea: the cos-power directional spreading (DNV-RP-C205 sec. 3.5.8) and its wiring.

The directions are checked against scipy's quadrature of D(theta) = C(n) cos^n(theta - theta0),
never against hard-coded numbers; the scenario side checks that ``spreading = "none"`` is the
long-crested sea and that a spread sea reaches the design frequencies, the gains and the plant
config per component.
"""

import math

import numpy as np
import pytest
from scipy.integrate import quad

from odrc import waves
from odrc.errors import ConfigError
from odrc.plant.config import PlantConfig, WaveConfig
from odrc.scenario import scenario_from_dict
from odrc.scenario_objects import build_plant_config, build_sea, nominal_heading_rad
from odrc.viewer import SeaSurface
from odrc.wave_kinematics import encounter_frequency, surface_elevation, wave_number

EXPONENTS = (1.0, 2.0, 2.5, 6.0, 50.0)


def _moment(power, exponent):
    """int x^power D(x) dx over |x| <= pi/2, by quadrature."""
    return quad(lambda x: x**power * waves.cos_power_spreading(x, 0.0, exponent), -math.pi / 2, math.pi / 2,
                epsabs=1e-13, epsrel=1e-12)[0]


@pytest.mark.parametrize("n", EXPONENTS)
def test_spreading_function_is_a_density_on_the_half_circle(n):
    assert _moment(0, n) == pytest.approx(1.0, abs=1e-10)
    assert waves.cos_power_spreading(0.3, 0.3, n) == pytest.approx(waves.cos_power_normalisation(n), rel=1e-14)
    # zero beyond +- pi/2 of the mean, also after wrapping the angle
    assert waves.cos_power_spreading([0.3 + 1.7, 0.3 - 2.0, 0.3 + math.pi], 0.3, n).tolist() == [0.0, 0.0, 0.0]
    assert waves.cos_power_spreading(0.3 + 2 * math.pi + 0.1, 0.3, n) == pytest.approx(
        waves.cos_power_spreading(0.4, 0.3, n), rel=1e-12)


@pytest.mark.parametrize("n", EXPONENTS)
def test_quantiles_invert_the_integrated_cdf(n):
    q = np.array([0.0, 1e-6, 0.05, 0.3, 0.5, 0.77, 0.999, 1.0])
    x = waves.cos_power_quantile(q, n)
    cdf = [quad(lambda t: waves.cos_power_spreading(t, 0.0, n), -math.pi / 2, xi, epsabs=1e-14, epsrel=1e-13)[0]
           for xi in x]
    np.testing.assert_allclose(cdf, q, atol=1e-10)
    assert x[0] == pytest.approx(-math.pi / 2) and x[-1] == pytest.approx(math.pi / 2) and x[4] == 0.0


@pytest.mark.parametrize("N", [10, 200])
@pytest.mark.parametrize("n", [2.0, 6.0, 50.0])
def test_directions_have_the_spreading_moments(N, n):
    theta0 = 0.7
    chi = waves.cos_power_directions(N, theta0, n, np.random.default_rng(3))
    assert chi.shape == (N,)
    assert np.all(np.abs(chi - theta0) < math.pi / 2)
    # the mid-quantiles are symmetric about theta0: the mean is theta0 to rounding
    assert np.mean(chi) == pytest.approx(theta0, abs=1e-12)
    # second moment: the N mid-quantiles miss the tails' share, about 1.2 / N relative for
    # n <= 50 (the spreading's variance from quad, not a printed value)
    var = _moment(2, n)
    assert np.mean((chi - theta0) ** 2) == pytest.approx(var, rel=1.5 / N)
    # they are exactly the mid-quantiles, in some order
    mids = theta0 + waves.cos_power_quantile((np.arange(N) + 0.5) / N, n)
    np.testing.assert_allclose(np.sort(chi), mids, rtol=0, atol=1e-15)


def test_directions_are_seeded_and_in_random_order():
    a = waves.cos_power_directions(30, 0.2, 2.0, np.random.default_rng(5))
    b = waves.cos_power_directions(30, 0.2, 2.0, np.random.default_rng(5))
    c = waves.cos_power_directions(30, 0.2, 2.0, np.random.default_rng(6))
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c) and np.array_equal(np.sort(a), np.sort(c))
    assert not np.all(np.diff(a) > 0)          # not sorted: the order is the permutation's
    assert waves.cos_power_directions(0, 0.2, 2.0, np.random.default_rng(5)).shape == (0,)
    assert waves.cos_power_directions(1, 0.2, 2.0, np.random.default_rng(5)).tolist() == [0.2]


@pytest.mark.parametrize("n", [0.5, 51.0])
def test_directions_refuse_an_exponent_out_of_range(n):
    with pytest.raises(ConfigError, match=r"wave.spreading_exponent = .*\[1, 50\]"):
        waves.cos_power_directions(10, 0.0, n, np.random.default_rng(0))


# --- the scenario ---------------------------------------------------------------------------

def _scenario(**wave):
    base = {"spectrum": "pm", "significant_height_m": 2.0, "components": 24, "direction_deg": 40.0,
            "encounter": "fixed", "seed": 9}
    base.update(wave)
    return scenario_from_dict({"model": {"kind": "coefficients"}, "wave": base,
                               "reference": {"heading_deg": 10.0}})


def test_spreading_none_is_the_long_crested_sea():
    sc = _scenario()
    assert sc.get("wave", "spreading") == "none" and sc.get("wave", "spreading_exponent") == 2.0
    sea = build_sea(sc)
    assert sea.n > 0 and sea.long_crested
    assert np.all(sea.directions_rad == sea.direction_rad) and sea.direction_rad == math.radians(40.0)
    cfg = build_plant_config(sc)
    assert cfg.wave.directions_rad == ()
    assert np.all(cfg.wave.component_directions_rad == cfg.wave.direction_rad)
    assert build_sea(_scenario(spectrum="none")).directions_rad.shape == (0,)


def test_spread_sea_keeps_the_phases_and_seeds_the_directions():
    long = build_sea(_scenario())
    spread = build_sea(_scenario(spreading="cos-power", spreading_exponent=4.0))
    again = build_sea(_scenario(spreading="cos-power", spreading_exponent=4.0))
    other = build_sea(_scenario(spreading="cos-power", spreading_exponent=4.0), seed=10)
    assert not spread.long_crested and spread.direction_rad == long.direction_rad
    # elevation load: the gains do not depend on direction, so the same components are kept
    assert np.array_equal(spread.omega, long.omega) and np.array_equal(spread.phases, long.phases)
    assert np.array_equal(spread.gains, long.gains)
    assert np.array_equal(spread.directions_rad, again.directions_rad)
    assert np.array_equal(spread.phases, again.phases)
    assert not np.array_equal(spread.directions_rad, other.directions_rad)
    # the kept directions are mid-quantiles of the full set of 24
    mids = spread.direction_rad + waves.cos_power_quantile((np.arange(24) + 0.5) / 24, 4.0)
    assert np.all(np.min(np.abs(spread.directions_rad[:, None] - mids[None, :]), axis=1) < 1e-15)
    assert np.ptp(spread.directions_rad) > 1.0


def test_spread_sea_reaches_design_gains_and_plant_config():
    sc = _scenario(spreading="cos-power", load="froude-krylov")
    sea = build_sea(sc)
    psi = nominal_heading_rad(sc)
    beta = sea.directions_rad - psi
    depth, speed = sc.get("plant", "seabed_depth_m"), sc.get("model", "speed_m_s")
    k = wave_number(sea.omega, depth)
    np.testing.assert_allclose(sea.design_frequencies, np.abs(encounter_frequency(sea.omega, k, speed, beta)),
                               rtol=1e-14)
    one_by_one = [waves.froude_krylov_gains(np.array([w]), np.array([1.0]), 5.0, 6.0, encounter_angle_rad=float(b),
                                            water_depth_m=depth)[0] for w, b in zip(sea.omega, beta)]
    np.testing.assert_allclose(waves.froude_krylov_gains(sea.omega, np.ones(sea.n), 5.0, 6.0, encounter_angle_rad=beta,
                                                         water_depth_m=depth), one_by_one, rtol=1e-14)
    cfg = build_plant_config(sc)
    assert cfg.wave.directions_rad == tuple(sea.directions_rad)
    np.testing.assert_array_equal(cfg.wave.component_directions_rad, sea.directions_rad)
    # "fixed": the plant sees each component at its own angle, the design's frequencies
    np.testing.assert_allclose(np.abs(cfg.encounter_frequencies()), sea.design_frequencies, rtol=1e-14)
    # different angles give different encounter frequencies than the long-crested sea
    long = build_sea(_scenario(load="froude-krylov"))
    assert not np.allclose(long.design_frequencies[:5], sea.design_frequencies[:5])


@pytest.mark.parametrize("key, value, message", [
    ("spreading_exponent", 0, r"wave.spreading_exponent = 0: expected a number in \[1, 50\]"),
    ("spreading_exponent", 51, r"wave.spreading_exponent = 51: expected a number in \[1, 50\]"),
    ("spreading_exponent", "x", r"wave.spreading_exponent = 'x': expected a number in \[1, 50\]"),
    ("spreading", "cosine", "wave.spreading = 'cosine': expected one of none, cos-power"),
])
def test_bad_spreading_keys_are_one_line(key, value, message):
    with pytest.raises(ConfigError, match=message) as err:
        _scenario(**{key: value})
    assert "\n" not in str(err.value)


# --- WaveConfig, the kinematics and the viewer ---------------------------------------------

def test_wave_config_directions():
    freqs = (0.5, 0.8, 1.1)
    wv = WaveConfig(freqs, (1.0, 1.0, 1.0), direction_rad=0.4)
    assert wv.directions_rad == () and wv.component_directions_rad.tolist() == [0.4, 0.4, 0.4]
    chi = (0.1, 0.5, -0.2)
    spread = WaveConfig(freqs, (1.0, 1.0, 1.0), direction_rad=0.4, directions_rad=np.array(chi))
    assert spread.directions_rad == chi and spread.component_directions_rad.tolist() == list(chi)
    with pytest.raises(ConfigError, match="wave.directions_rad: expected 3 values") as err:
        WaveConfig(freqs, (1.0, 1.0, 1.0), directions_rad=(0.1, 0.2))
    assert "\n" not in str(err.value)
    with pytest.raises(ConfigError, match=r"wave.directions_rad\[1\] = 200.0: expected a number in \[-100, 100\]"):
        WaveConfig(freqs, (1.0, 1.0, 1.0), directions_rad=(0.1, 200.0, 0.0))


def test_fixed_encounter_uses_each_direction_unless_an_angle_is_given():
    from odrc.model import coefficient_model

    freqs, chi = (0.5, 0.8, 1.1), (0.1, 1.5, -2.0)
    model = coefficient_model(2.0)
    cfg = PlantConfig(model=model, psi0_rad=0.3, dof=6, wave=WaveConfig(
        freqs, (1.0,) * 3, direction_rad=0.0, directions_rad=chi, encounter="fixed"))
    k = wave_number(np.array(freqs), cfg.seabed_depth_m)
    np.testing.assert_allclose(cfg.encounter_frequencies(),
                               [encounter_frequency(w, ki, 2.0, c - 0.3) for w, ki, c in zip(freqs, k, chi)],
                               rtol=1e-15)
    given = PlantConfig(model=model, psi0_rad=0.3, dof=6, wave=WaveConfig(
        freqs, (1.0,) * 3, directions_rad=chi, encounter="fixed", fixed_encounter_angle_rad=2.0))
    np.testing.assert_array_equal(given.encounter_frequencies(), encounter_frequency(np.array(freqs), k, 2.0, 2.0))


def test_surface_elevation_with_a_direction_per_component():
    rng = np.random.default_rng(1)
    th, k, a, chi = rng.uniform(0, 6, 4), rng.uniform(0.01, 0.3, 4), rng.uniform(0, 1, 4), rng.uniform(-3, 3, 4)
    dn, de = np.meshgrid(np.linspace(-20, 20, 5), np.linspace(-10, 30, 3), indexing="ij")
    eta = surface_elevation(th, k, a, chi, dn, de)
    direct = sum(a[i] * np.cos(th[i] - k[i] * (dn * np.cos(chi[i]) + de * np.sin(chi[i]))) for i in range(4))
    assert eta.shape == dn.shape
    np.testing.assert_allclose(eta, direct, rtol=1e-13, atol=1e-13)
    # one angle repeated is the long-crested sea of that angle
    np.testing.assert_allclose(surface_elevation(th, k, a, np.full(4, 0.7), dn, de),
                               surface_elevation(th, k, a, 0.7, dn, de), rtol=1e-13, atol=1e-13)
    with pytest.raises(ConfigError, match="direction_rad must be one angle or one per component"):
        surface_elevation(th, k, a, chi[:3], dn, de)


def test_sea_surface_draws_each_direction():
    a, k, chi = np.array([1.0, 0.5]), np.array([0.05, 0.1]), np.array([0.0, math.pi / 2])
    sea = SeaSurface(a, k, chi)
    north, east = np.array([0.0, 10.0, 0.0]), np.array([0.0, 0.0, 10.0])
    eta = sea.elevation(np.zeros(2), 0.0, 0.0, north, east)
    np.testing.assert_allclose(eta, [1.5, np.cos(0.5) + 0.5, 1.0 + 0.5 * np.cos(1.0)], rtol=1e-14)
    assert SeaSurface(a, k, 0.3).direction_rad == 0.3
    with pytest.raises(ConfigError, match="3 directions for 2 components"):
        SeaSurface(a, k, np.zeros(3))
