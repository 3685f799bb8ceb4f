"""Strip-theory wave loads (odrc.strip_theory) against independent truths.

Airy kinematics from a velocity potential differentiated numerically, Taylor's long-wave beam
force, the slender-body yaw moment, symmetry, the finite-depth factor of the shallow scenario,
and the compiled (numba) evaluation against the Python one, bit for bit.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from odrc import wave_kinematics as wk
from odrc.errors import ConfigError
from odrc.hull_geometry import lamb_coefficients, neutral_spheroid
from odrc.model import GRAVITY_M_S2, RHO_SEAWATER_KG_M3, coefficient_model, printed_model
from odrc.strip_theory import (EPS_COLUMN, SECOND_ORDER, WAVE_COLUMNS, nominal_load_gains, orbital_velocity,
                                rotation_ned, strip_parameters, wave_loads)
from odrc.waves import froude_krylov_gains

HULL = neutral_spheroid()
V = HULL.volume_m3
RHO = RHO_SEAWATER_KG_M3


def loads(block, t=0.0, dn=0.0, de=0.0, psi=0.0, theta=0.0, phi=0.0, depth=5.0, vel=(0.0, 0.0, 0.0),
          rates=(0.0, 0.0, 0.0), second_order=False):
    """(X, Y, Z, K, M, N) of wave_loads; the linear load unless ``second_order`` (the block's flag)."""
    b = block.tolist()
    b[SECOND_ORDER] = 1.0 if second_order else 0.0
    return np.array(wave_loads(b, 0, t, dn, de, rotation_ned(psi, theta, phi), depth, *vel, *rates)[:6])


def potential(a, w, k, h, eps, chi, t, north, east, z):
    """Airy velocity potential phi (m^2/s) with eta = a cos(theta), theta = eps + w t - k p . e,
    z positive down (u = grad phi): phi = -(g a / w) cosh(k (h - z)) / cosh(k h) sin(theta)."""
    th = eps + w * t - k * (north * math.cos(chi) + east * math.sin(chi))
    return -(GRAVITY_M_S2 * a / w) * math.cosh(k * (h - z)) / math.cosh(k * h) * math.sin(th)


def test_airy_potential_is_the_one_of_this_phase_convention():
    """Linear Bernoulli at the surface, eta = -(1/g) phi_t = a cos(theta); Laplace; no flow
    through the seabed; the dispersion relation of the finite-depth wave number."""
    a, w, h, eps, chi = 0.8, 0.9, 6.0, 0.4, 0.7
    k = float(wk.wave_number(w, h))
    f = lambda t=1.3, n=2.0, e=-1.0, z=2.5: potential(a, w, k, h, eps, chi, t, n, e, z)  # noqa: E731
    d = 1e-4
    th = eps + w * 1.3 - k * (2.0 * math.cos(chi) - 1.0 * math.sin(chi))
    eta = -(f(t=1.3 + d, z=0.0) - f(t=1.3 - d, z=0.0)) / (2 * d) / GRAVITY_M_S2
    assert eta == pytest.approx(a * math.cos(th), rel=1e-7)
    lap = sum((f(**{c: x + d}) - 2 * f(**{c: x}) + f(**{c: x - d})) / d**2
              for c, x in (("n", 2.0), ("e", -1.0), ("z", 2.5)))
    assert abs(lap) < 1e-5 * abs(f()) * k * k + 1e-6
    assert (f(z=h + d) - f(z=h - d)) / (2 * d) == pytest.approx(0.0, abs=1e-9)
    assert w * w == pytest.approx(GRAVITY_M_S2 * k * math.tanh(k * h), rel=1e-14)


@pytest.mark.parametrize("pose", [(0.0, 0.0, 0.0), (0.6, 0.2, -0.3), (-2.5, -0.1, 0.4)])
def test_one_strip_load_is_the_fluid_acceleration_of_the_potential(pose):
    """A one-strip hull at rest: (X, Y, Z) = masses times the body-frame fluid acceleration at
    the CG, which is d/dt grad(phi) of the potential, differentiated numerically: this checks the
    signs, the depth functions and the rotation of wave_loads independently of its formulas."""
    a, w, h, eps, chi, depth, t = 0.7, 0.8, 8.0, 0.3, 1.1, 4.0, 2.1
    k = float(wk.wave_number(w, h))
    block = strip_parameters(HULL, [a], [w], [eps], chi, h, n_strips=1)
    got = loads(block, t=t, psi=pose[0], theta=pose[1], phi=pose[2], depth=depth)
    d = 1e-3
    f = lambda t, n, e, z: potential(a, w, k, h, eps, chi, t, n, e, z)  # noqa: E731

    def velocity(tt):
        return np.array([(f(tt, d, 0, depth) - f(tt, -d, 0, depth)) / (2 * d),
                         (f(tt, 0, d, depth) - f(tt, 0, -d, depth)) / (2 * d),
                         (f(tt, 0, 0, depth + d) - f(tt, 0, 0, depth - d)) / (2 * d)])
    acc_ned = (velocity(t + d) - velocity(t - d)) / (2 * d)
    acc_body = np.array(rotation_ned(*pose)).reshape(3, 3).T @ acc_ned
    k1 = lamb_coefficients(HULL).k1
    want = RHO * V * np.array([1.0 + k1, 2.0, 2.0]) * acc_body
    np.testing.assert_allclose(got[:3], want, rtol=1e-5, atol=1e-5 * np.abs(want).max())
    assert got[3] == 0.0 and abs(got[5]) < 1e-9 * np.abs(want).max()   # one strip at the CG


@pytest.mark.parametrize("pose", [(0.0, 0.0, 0.0), (0.6, 0.2, -0.3), (-2.5, -0.1, 0.4)])
def test_orbital_velocity_is_the_gradient_of_the_potential(pose):
    """orbital_velocity at the CG = R^T grad(phi) there, differentiated numerically (rel 1e-6),
    two components summed; depths outside the water column are clipped like wave_loads'."""
    comps = ((0.7, 0.8, 0.3), (0.4, 1.3, 2.0))
    h, chi, depth, t = 8.0, 1.1, 4.0, 2.1
    block = strip_parameters(HULL, [c[0] for c in comps], [c[1] for c in comps], [c[2] for c in comps], chi, h)
    R = rotation_ned(*pose)
    got = np.array(orbital_velocity(block.tolist(), 0, t, 0.0, 0.0, R, depth))
    d = 1e-4
    vel = np.zeros(3)
    for a, w, eps in comps:
        k = float(wk.wave_number(w, h))
        f = lambda n, e, z: potential(a, w, k, h, eps, chi, t, n, e, z)  # noqa: E731
        vel += [(f(d, 0, depth) - f(-d, 0, depth)) / (2 * d), (f(0, d, depth) - f(0, -d, depth)) / (2 * d),
                (f(0, 0, depth + d) - f(0, 0, depth - d)) / (2 * d)]
    want = np.array(R).reshape(3, 3).T @ vel
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-8)
    above = np.array(orbital_velocity(block.tolist(), 0, t, 0.0, 0.0, R, -1.0))
    assert np.array_equal(above, np.array(orbital_velocity(block.tolist(), 0, t, 0.0, 0.0, R, 0.0)))


def test_long_beam_wave_heels_the_hull_with_the_froude_krylov_force_only():
    """The CG BG below the axis, at rest in a long beam wave (k L = 0.09): Y = (rho V + A) a_y
    (Taylor), but the roll moment about the CG is BG rho V a_y, the buoyancy of the accelerating
    water acting at CB (the pendulum in an accelerating fluid: tan(phi) = a_y / g), not
    BG (rho V + A) a_y: the diffraction force acts at the CG, where the hull's own added-mass
    reaction (M_A about the CG) acts; a hull that follows the water feels them cancel there.
    Likewise the lever's part of the pitch moment in a head wave: -BG rho V a_x."""
    bg, w, a, h = 0.02, 0.3, 1.0, 40.0
    k = float(wk.wave_number(w, h))
    assert k * HULL.length_m < 0.1
    for chi, axis in ((math.pi / 2, 1), (0.0, 0)):
        block = strip_parameters(HULL, [a], [w], [0.0], chi, h, z_axis_m=-bg)
        t = -0.5 * math.pi / w                              # sin(theta) = -1: a = +omega^2 a F_h along e
        f = loads(block, t=t)
        fh = math.cosh(k * (h - 5.0)) / math.sinh(k * h)
        acc = w * w * a * fh                                # the fluid's acceleration at the CG (to O(k BG))
        mass = RHO * V * (2.0 if axis == 1 else 1.0 + lamb_coefficients(HULL).k1)
        assert f[axis] == pytest.approx(mass * acc, rel=2e-3)
        f0 = loads(strip_parameters(HULL, [a], [w], [0.0], chi, h, z_axis_m=0.0), t=t)
        moment = f[3] if axis == 1 else -(f[4] - f0[4])   # pitch: the lever's part of M
        assert moment == pytest.approx(bg * RHO * V * acc, rel=2e-3)
        if axis == 1:   # roll: exactly the Froude-Krylov part of Y times BG
            assert moment == pytest.approx(bg * f[axis] * RHO * V / mass, rel=1e-9)
        old_moment = bg * f[axis]                           # the whole load on the axis, as before
        assert old_moment / moment == pytest.approx(mass / (RHO * V), rel=2e-3)


def test_nominal_gains_add_the_relative_sway_forcing():
    """relative_sway = (Y_v, N_v) adds -(Y_v, N_v) v_orb per component (cos and sin parts) to
    the gains, v_orb from orbital_velocity on the nominal run."""
    w = np.array([0.5, 0.9, 1.4])
    block = strip_parameters(HULL, [0.5, 0.8, 0.3], w, [0.1, 0.2, 0.3], math.radians(70), 30.0, z_axis_m=-0.02)
    base = np.array(nominal_load_gains(block, 0.2, 2.0, 5.0))
    yv, nv = -3000.0, 500.0
    rel = np.array(nominal_load_gains(block, 0.2, 2.0, 5.0, relative_sway=(yv, nv)))
    R = rotation_ned(0.2)
    for i in range(3):
        one = strip_parameters(HULL, [[0.5, 0.8, 0.3][i]], w[i:i + 1], [0.0], math.radians(70), 30.0, z_axis_m=-0.02)
        vc = orbital_velocity(one.tolist(), 0, 0.0, 0.0, 0.0, R, 5.0)[1]
        one[-WAVE_COLUMNS + EPS_COLUMN] = 0.5 * math.pi     # eps of the single component
        vs = orbital_velocity(one.tolist(), 0, 0.0, 0.0, 0.0, R, 5.0)[1]
        np.testing.assert_allclose(rel[:, i] - base[:, i], [-yv * vc, -yv * vs, -nv * vc, -nv * vs], rtol=1e-12, atol=1e-9)
    assert np.all(np.abs(rel - base)[0] > 1.0)


def test_horizontal_and_vertical_added_mass_coefficients():
    """A level one-strip hull at rest: Y = rho V (1 + C_a) a_y and Z = rho V (1 + C_a,v) a_z with
    the two coefficients of strip_parameters (the 6-DOF hull's A22 / rho V and A33 / rho V);
    the default C_a,v = C_a gives the same bits as C_a,v given equal to C_a."""
    a, w, h, chi, t = 0.7, 0.8, 8.0, math.pi / 2, 2.1
    plain = loads(strip_parameters(HULL, [a], [w], [0.3], chi, h, n_strips=1), t=t)
    split = loads(strip_parameters(HULL, [a], [w], [0.3], chi, h, n_strips=1, added_mass_coefficient=0.5,
                                   vertical_added_mass_coefficient=0.8), t=t)
    assert split[1] == pytest.approx(plain[1] * 1.5 / 2.0, rel=1e-12)
    assert split[2] == pytest.approx(plain[2] * 1.8 / 2.0, rel=1e-12)
    same = loads(strip_parameters(HULL, [a], [w], [0.3], chi, h, added_mass_coefficient=1.0,
                                  vertical_added_mass_coefficient=1.0), t=t, theta=0.2, phi=0.1)
    assert np.array_equal(same, loads(strip_parameters(HULL, [a], [w], [0.3], chi, h), t=t, theta=0.2, phi=0.1))
    with pytest.raises(ConfigError, match="^added_mass_coefficient"):
        strip_parameters(HULL, [a], [w], [0.3], chi, h, added_mass_coefficient=0.0)


def test_long_wave_beam_force_is_todays_froude_krylov_gain():
    """Beam sea, level hull at rest: Y peaks at rho V (1 + C_a) omega^2 a F_h (Taylor 1928), the
    finite-depth Froude-Krylov gain, for any wavelength (the phase is uniform along the hull)."""
    w = np.array([0.3, 0.6, 1.2])
    a = np.array([1.0, 0.7, 0.2])
    for h in (20.0, 5.5):
        gains = froude_krylov_gains(w, a, 5.0, V, water_depth_m=h)
        for i in range(3):
            block = strip_parameters(HULL, a[i:i + 1], w[i:i + 1], [0.0], math.pi / 2, h)
            y = loads(block, t=-0.5 * math.pi / w[i])[1]        # sin(theta) = -1
            assert y == pytest.approx(gains[i], rel=1e-12)


def test_deep_water_gain_is_the_limit_of_the_finite_depth_one():
    w = np.linspace(0.3, 2.0, 9)
    a = np.ones(9)
    deep = froude_krylov_gains(w, a, 5.0, V)
    np.testing.assert_allclose(froude_krylov_gains(w, a, 5.0, V, water_depth_m=1e4), deep, rtol=1e-14)
    assert not np.allclose(froude_krylov_gains(w, a, 5.0, V, water_depth_m=8.0), deep, rtol=1e-2)


@pytest.mark.parametrize("chi", [math.pi, 0.0])
def test_hull_off_a_head_or_following_sea_gets_the_sway_of_the_fluid_acceleration(chi):
    """Heading 8 deg off the wave direction (head sea chi = pi, following chi = 0): the sway load
    is not zero and has the sign of the transverse fluid acceleration at the CG; aligned, zero."""
    w, a, h = 0.7, 1.0, 20.0
    k = float(wk.wave_number(w, h))
    block = strip_parameters(HULL, [a], [w], [0.0], chi, h)
    fh, _ = wk.depth_factors(k, 5.0, h)
    psi = math.radians(8.0)
    beta = chi - psi
    ts = np.linspace(0.0, 2 * math.pi / w, 41)
    y = np.array([loads(block, t=t, psi=psi)[1] for t in ts])
    ay = np.sin(beta) * -a * w * w * fh * np.sin(w * ts)     # e . y_b times the acceleration along e
    big = np.abs(ay) > 0.3 * np.abs(ay).max()
    assert np.all(np.sign(y[big]) == np.sign(ay[big]))
    assert np.abs(y).max() > 0.1 * froude_krylov_gains(np.array([w]), np.array([a]), 5.0, V, water_depth_m=h)[0] \
        * abs(math.sin(psi))
    aligned = np.array([loads(block, t=t)[1] for t in ts])
    assert np.abs(aligned).max() < 1e-9 * np.abs(y).max()


@pytest.mark.parametrize("n_strips, rtol", [(20, 5e-3), (400, 2e-5)])
def test_oblique_long_wave_yaw_moment_is_the_slender_body_formula(n_strips, rtol):
    """45 deg, omega = 0.2 rad/s in deep water (k L = 0.023), at rest, theta = 0 at the CG:
    N = (1 + C_a) rho k cos(beta) sin(beta) a omega^2 F_h integral S xi^2 dxi, integral = V a^2 / 5
    (module docstring of odrc.strip_theory).  20 strips: 0.41 % (the midpoint rule on xi^2)."""
    w, a, h, z, beta = 0.2, 1.0, 1e4, 5.0, math.pi / 4
    k = float(wk.wave_number(w, h))
    fh, _ = wk.depth_factors(k, z, h)
    block = strip_parameters(HULL, [a], [w], [0.0], beta, h, n_strips=n_strips)
    n = loads(block, depth=z)[5]
    want = 2.0 * RHO * k * math.cos(beta) * math.sin(beta) * a * w * w * fh * V * HULL.a**2 / 5.0
    assert n == pytest.approx(want, rel=rtol)


def test_beam_sea_over_a_symmetric_hull_gives_no_yaw_moment():
    w = np.array([0.5, 0.9, 1.4])
    block = strip_parameters(HULL, [1.0, 0.5, 0.2], w, [0.1, 2.0, 4.0], math.pi / 2, 20.0)
    out = np.array([loads(block, t=t, vel=(0.0, 0.3, 0.0)) for t in np.linspace(0, 20, 50)])
    assert np.abs(out[:, 1]).max() > 1e3
    assert np.abs(out[:, 5]).max() < 1e-9 * np.abs(out[:, 1]).max() * HULL.a


def test_encounter_frequency_scales_the_diffraction_part():
    """A one-strip hull moving along its axis at U in an oblique sea (chi = 50 deg): the
    added-mass part sees omega_e = omega - k U cos(chi), Y = sin(chi) rho V a omega F_h
    (omega + omega_e); a sway velocity (cross-flow) leaves the linear load as at rest."""
    w, h, U, chi = 0.8, 20.0, 1.5, math.radians(50.0)
    k = float(wk.wave_number(w, h))
    fh, _ = wk.depth_factors(k, 5.0, h)
    block = strip_parameters(HULL, [1.0], [w], [0.0], chi, h, n_strips=1)
    t = -0.5 * math.pi / w                               # sin(theta) = -1
    y = loads(block, t=t, vel=(U, 0.0, 0.0))[1]
    assert y == pytest.approx(math.sin(chi) * RHO * V * w * fh * (w + (w - k * U * math.cos(chi))), rel=1e-12)
    assert np.array_equal(loads(block, t=t, vel=(0.0, 0.7, 0.2)), loads(block, t=t))


def test_shallow_scenario_particle_velocity_factor():
    """shallow: h = 5 m, hull at 4 m.  Per component the horizontal orbital velocity (and the
    beam load) is cosh(k (h - z)) / sinh(k h) / exp(-omega^2 z / g) times the deep-water value:
    3.15 at 0.47 rad/s, 1.90 at the spectral peak 0.89 rad/s, 1.44 at 1.73 rad/s."""
    from odrc.scenario import load_scenario
    from odrc.scenario_objects import build_sea

    sea = build_sea(load_scenario("shallow").with_overrides({"wave": {"spreading": "none"}}))   # all 10 components
    k = wk.wave_number(sea.omega, 5.0)
    fh, _ = wk.depth_factors(k, 4.0, 5.0)
    factor = fh / np.exp(-sea.omega**2 / GRAVITY_M_S2 * 4.0)
    np.testing.assert_allclose(factor[[0, 3, -1]], [3.146, 1.896, 1.435], atol=1e-3)
    for i in (0, 3, 9):
        def beam_y(depth_m, i=i):
            block = strip_parameters(HULL, sea.amplitudes[i:i + 1], sea.omega[i:i + 1], [0.0], math.pi / 2, depth_m)
            return loads(block, t=-0.5 * math.pi / sea.omega[i], depth=4.0)[1]
        assert beam_y(5.0) / beam_y(1e4) == pytest.approx(factor[i], rel=1e-9)


def test_strip_block_checks():
    with pytest.raises(ConfigError, match="^wave.strips"):
        strip_parameters(HULL, [1.0], [0.5], [0.0], 0.0, 20.0, n_strips=0)
    with pytest.raises(ConfigError, match="amplitudes, frequencies, phases"):
        strip_parameters(HULL, [1.0, 2.0], [0.5], [0.0], 0.0, 20.0)


def test_plant_config_strip_mode_checks():
    from odrc.plant import PlantConfig, WaveConfig

    with pytest.raises(ConfigError, match="^wave.encounter"):
        WaveConfig((0.5,), (1.0,), amplitudes_m=(1.0,), load="strip")
    with pytest.raises(ConfigError, match="^wave.amplitudes_m"):
        WaveConfig((0.5,), (1.0,), encounter="follow", load="strip")
    with pytest.raises(ConfigError, match="^wave.strips"):
        WaveConfig((0.5,), (1.0,), encounter="follow", amplitudes_m=(1.0,), load="strip", strips=0)
    with pytest.raises(ConfigError, match="^wave.load"):
        WaveConfig(load="morison")
    with pytest.raises(ConfigError, match="^wave.ramp_s = 5.0: only load \"strip\" has a ramp"):
        WaveConfig((0.5,), (1.0,), ramp_s=5.0)
    with pytest.raises(ConfigError, match="^wave.ramp_s"):
        WaveConfig((0.5,), (1.0,), encounter="follow", amplitudes_m=(1.0,), load="strip", ramp_s=-1.0)
    assert WaveConfig((0.5,), (1.0,)).effective_ramp_s == 0.0
    wave = WaveConfig((0.5,), (1.0,), encounter="follow", amplitudes_m=(1.0,), load="strip")
    assert wave.effective_ramp_s == 30.0
    assert WaveConfig((0.5,), (1.0,), encounter="follow", amplitudes_m=(1.0,), load="strip",
                      ramp_s=0.0).effective_ramp_s == 0.0
    with pytest.raises(ConfigError, match="mass matrix T"):
        PlantConfig(printed_model(), wave=wave)
    PlantConfig(coefficient_model(), wave=wave)


def test_compiled_wave_loads_equal_python_bit_for_bit():
    """jit_kernel's compiled wave_loads (loads and orbital velocity) against the Python function
    at random poses and velocities, inside and outside the water column (clipped depths), 10
    components in a spread of directions and 20 strips, second-order terms on."""
    from odrc.plant import fastpath

    jk = fastpath.jit_kernel()
    wl = jk["wave_loads"]
    rng = np.random.default_rng(3)
    w = np.linspace(0.4, 1.8, 10)
    block = strip_parameters(HULL, rng.uniform(0.1, 1.0, 10), w, rng.uniform(0, 6, 10), rng.uniform(-1, 2, 10),
                             6.0, z_axis_m=-0.05)
    lst = block.tolist()
    for _ in range(200):
        R = rotation_ned(*rng.uniform(-3, 3, 3))
        args = (float(rng.uniform(0, 500)), *rng.normal(0, 100, 2).tolist(), R, float(rng.uniform(-1, 7)),
                *rng.normal(0, 2, 3).tolist(), *rng.normal(0, 0.3, 3).tolist())
        a = np.array(wave_loads(lst, 0, *args))
        b = np.array(wl(block, 0, *args))
        assert a.tobytes() == b.tobytes(), a - b


def test_plant_in_a_head_sea_feels_sway_once_it_turns():
    """The old load was exactly zero in head and following seas; the strip load is not, as soon
    as the hull's heading moves off the wave direction."""
    from odrc.plant import Plant, PlantConfig, WaveConfig

    wave = WaveConfig((0.6, 0.9), (0.0, 0.0), (0.3, 1.2), direction_rad=math.pi, encounter="follow",
                      amplitudes_m=(1.0, 0.5), load="strip")
    cfg = PlantConfig(coefficient_model(), wave=wave, callback="compiled")
    with Plant(cfg) as plant:
        plant.step(0.0, 250)
        assert abs(plant.measurement().wave_d) < 1e-6      # aligned: no sway force
        ys = []
        for _ in range(100):
            plant.step(math.radians(10.0), 25)
            ys.append(plant.measurement().wave_d)
    assert max(abs(y) for y in ys) > 100.0


def _velocity_field(comps, h, t, north, east, z):
    """The water's velocity (NED) at a point, from the potentials of ``comps`` = (a, w, eps, chi)
    differentiated numerically."""
    d = 1e-4
    out = np.zeros(3)
    for a, w, eps, chi in comps:
        k = float(wk.wave_number(w, h))
        f = lambda n, e, zz: potential(a, w, k, h, eps, chi, t, n, e, zz)  # noqa: E731
        out += [(f(north + d, east, z) - f(north - d, east, z)) / (2 * d),
                (f(north, east + d, z) - f(north, east - d, z)) / (2 * d),
                (f(north, east, z + d) - f(north, east, z - d)) / (2 * d)]
    return out


@pytest.mark.parametrize("pose", [(0.0, 0.0, 0.0), (0.6, 0.2, -0.3)])
def test_second_order_force_is_the_convective_acceleration_of_the_potential(pose):
    """Two components from different directions, a one-strip hull: switching the second-order
    term on adds rho V R^T (u . grad) u (Froude-Krylov) plus diag(k1, C_a, C_a) rho V R^T
    (u_c . grad) u with u_c the water's cross-flow velocity (diffraction), from the potentials'
    velocity field differentiated numerically (rel 1e-5); the hull's own velocity does not
    change the second-order part."""
    comps = ((0.7, 0.8, 0.3, 1.1), (0.5, 1.2, 2.0, -0.4))
    h, depth, t, dn, de = 12.0, 4.0, 2.1, 3.0, -2.0
    block = strip_parameters(HULL, [c[0] for c in comps], [c[1] for c in comps], [c[2] for c in comps],
                             [c[3] for c in comps], h, n_strips=1)
    d = 1e-3
    u = _velocity_field(comps, h, t, dn, de, depth)
    grad = np.column_stack([(_velocity_field(comps, h, t, dn + d * s[0], de + d * s[1], depth + d * s[2])
                             - _velocity_field(comps, h, t, dn - d * s[0], de - d * s[1], depth - d * s[2])) / (2 * d)
                            for s in np.eye(3)])          # grad[i, j] = d u_i / d x_j
    np.testing.assert_allclose(grad, grad.T, atol=1e-6)    # irrotational
    Rt = np.array(rotation_ned(*pose)).reshape(3, 3).T
    lin = loads(block, t=t, dn=dn, de=de, psi=pose[0], theta=pose[1], phi=pose[2], depth=depth)
    second = loads(block, t=t, dn=dn, de=de, psi=pose[0], theta=pose[1], phi=pose[2], depth=depth,
                   second_order=True)
    xb = np.array(rotation_ned(*pose)).reshape(3, 3)[:, 0]
    uc = u - (u @ xb) * xb
    k1 = lamb_coefficients(HULL).k1
    want = RHO * V * (Rt @ (grad @ u) + np.array([k1, 1.0, 1.0]) * (Rt @ (grad @ uc)))
    np.testing.assert_allclose((second - lin)[:3], want, rtol=1e-5, atol=1e-6 * np.abs(want).max())
    vel = (1.2, -0.3, 0.4)
    moving = [loads(block, t=t, dn=dn, de=de, psi=pose[0], theta=pose[1], phi=pose[2], depth=depth, vel=vel,
                    second_order=so) for so in (False, True)]
    np.testing.assert_allclose(moving[1] - moving[0], second - lin, rtol=1e-12, atol=1e-9)


def test_ramp_brings_the_sea_in_over_its_time():
    """ramp_s = T: every load and the orbital velocity are r(t) = (1 - cos(pi t / T)) / 2 times
    the full sea's (r^2 for the second-order part): 0 at t = 0, the full sea from T on."""
    w = np.array([0.5, 0.9])
    args = ([0.8, 0.4], w, [0.3, 1.0], [1.2, 1.9], 20.0)
    full = strip_parameters(HULL, *args).tolist()
    ramped = strip_parameters(HULL, *args, ramp_s=30.0).tolist()
    R = rotation_ned(0.2, 0.05, -0.1)
    call = lambda blk, t: np.array(wave_loads(blk, 0, t, 1.0, 2.0, R, 5.0, 2.0, 0.1, 0.2, 0.0, 0.01, 0.02))  # noqa: E731
    assert np.all(call(ramped, 0.0) == 0.0)
    assert np.array_equal(call(ramped, 30.0), call(full, 30.0))
    assert np.array_equal(call(ramped, 45.0), call(full, 45.0))
    for blk in (full, ramped):
        blk[SECOND_ORDER] = 0.0
    np.testing.assert_allclose(call(ramped, 10.0), 0.25 * call(full, 10.0), rtol=1e-12, atol=1e-9)
    with pytest.raises(ConfigError, match="^wave.ramp_s"):
        strip_parameters(HULL, *args, ramp_s=-1.0)


def test_short_crested_load_is_the_sum_of_its_components():
    """Components from different directions (a short-crested sea): the linear load and the
    orbital velocity are the sums of those of each component alone; with one direction for
    all, the block equals the long-crested one."""
    a, w, eps, chi = [0.8, 0.4, 0.6], [0.5, 0.9, 1.3], [0.3, 1.0, 2.0], [1.2, 1.9, 0.4]
    R = rotation_ned(0.2, 0.05, -0.1)
    state = (40.0, 3.0, -2.0, R, 5.0, 2.0, 0.1, 0.2, 0.03, 0.01, 0.02)
    whole = strip_parameters(HULL, a, w, eps, chi, 20.0, second_order=False).tolist()
    parts = sum(np.array(wave_loads(strip_parameters(HULL, a[i:i + 1], w[i:i + 1], eps[i:i + 1], chi[i], 20.0,
                                                     second_order=False).tolist(), 0, *state)) for i in range(3))
    np.testing.assert_allclose(wave_loads(whole, 0, *state), parts, rtol=1e-12, atol=1e-9)
    same = strip_parameters(HULL, a, w, eps, [0.7] * 3, 20.0)
    assert np.array_equal(same, strip_parameters(HULL, a, w, eps, 0.7, 20.0))
    with pytest.raises(ConfigError, match="wave directions"):
        strip_parameters(HULL, a, w, eps, [0.1, 0.2], 20.0)


def test_second_order_load_along_a_particle_path_is_the_particles_acceleration():
    """A one-strip hull carried along a water particle's path (solve_ivp, 5 periods of a
    regular wave in 30 m of water): with the second-order terms the load is, point by point,
    diag((1 + k1) rho V, 2 rho V, 2 rho V) times the particle's acceleration (rel 1e-4 of its
    peak), so its mean is the boundary term (mass) (w(T) - w(0)) / T of the open (Stokes
    drift) path; the linear load alone rectifies into a downward mean -(rho V + A)
    <(u . grad) u> more than 10 times that (the sinkage of the first-order load)."""
    from scipy.integrate import solve_ivp
    w, a, h = 0.6, 1.0, 30.0
    T = 5 * 2 * math.pi / w
    R = rotation_ned(0.0)
    mass = RHO * V * np.array([1.0 + lamb_coefficients(HULL).k1, 2.0, 2.0])
    ts = np.linspace(0.0, T, 2001)
    loads_at = {}
    for so in (False, True):
        blk = strip_parameters(HULL, [a], [w], [0.0], math.pi / 2, h, n_strips=1, second_order=so).tolist()

        def vel(t, p, blk=blk):
            return np.array(orbital_velocity(blk, 0, t, p[0], p[1], R, p[2]))   # level, psi 0: FRD = NED
        sol = solve_ivp(vel, (0.0, T), [0.0, 0.0, 5.0], rtol=1e-11, atol=1e-12, t_eval=ts, dense_output=True)
        loads_at[so] = np.array([wave_loads(blk, 0, t, p[0], p[1], R, p[2], *vel(t, p), 0.0, 0.0, 0.0)[:3]
                                 for t, p in zip(ts, sol.y.T)])
        if so:
            dt = 1e-4
            acc = np.array([(vel(t + dt, sol.sol(t + dt)) - vel(t - dt, sol.sol(t - dt))) / (2 * dt)
                            for t in ts[1:-1]])
            np.testing.assert_allclose(loads_at[so][1:-1], mass * acc, rtol=0.0,
                                       atol=1e-4 * np.abs(mass * acc).max())
            boundary = mass[2] * (vel(T, sol.y[:, -1])[2] - vel(0.0, sol.y[:, 0])[2]) / T
    mean = {so: float(np.trapezoid(f[:, 2], ts) / T) for so, f in loads_at.items()}
    assert mean[True] == pytest.approx(boundary, rel=0.02, abs=0.05)
    assert mean[False] > 10.0 * abs(mean[True]) and mean[False] > 10.0      # down (FRD z)


def test_short_waves_deep_down_give_zero_not_nan():
    """A 20 rad/s component (k = 41 rad/m) at 30 m: e^{-k z} underflows to 0; the load and the
    orbital velocity are finite (zero for that component), in Python and compiled."""
    from odrc.plant import fastpath
    block = strip_parameters(HULL, [0.1, 0.5], [20.0, 0.6], [0.0, 0.3], [0.2, 0.9], 100.0)
    args = (3.0, 1.0, 2.0, rotation_ned(0.3, 0.1, 0.0), 30.0, 2.0, 0.1, 0.0, 0.0, 0.01, 0.0)
    a = np.array(wave_loads(block.tolist(), 0, *args))
    b = np.array(fastpath.jit_kernel()["wave_loads"](block, 0, *args))
    assert np.all(np.isfinite(a)) and a.tobytes() == b.tobytes()
    long_only = np.array(wave_loads(strip_parameters(HULL, [0.5], [0.6], [0.3], [0.9], 100.0).tolist(), 0, *args))
    np.testing.assert_allclose(a, long_only, rtol=1e-12, atol=1e-12)
