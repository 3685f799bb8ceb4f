"""Checks of the six-degree-of-freedom hull (odrc.six_dof) and its reference integration.

Independent truth:
- Lamb's tabulated k-factors of the prolate spheroid: H. Lamb, "The inertia-coefficients of an
  ellipsoid moving in fluid", Aeronautical Research Committee R&M No. 623, October 1918, the
  table of k1, k2 and k' against the length-to-breadth ratio (the same table as *Hydrodynamics*,
  6th ed., 1932, sec. 373).  Read from the scanned copy at
  https://www.scribd.com/document/111666278/The-Inertia-Coefficients-of-an-Ellipsoid-Moving-in-Fluid
  (the k1 row is legible in full; of the k2 and k' rows only the entries below are).
- Fossen's Python Vehicle Simulator, remus100.py (github.com/cybergalactic/PythonVehicleSimulator,
  commit c717e07), run unmodified: `remus100()` then `np.diag(v.MA)`, `v.MRB`, `v.w_roll`,
  `v.w_pitch`, `v.W` (numbers below, printed with 17 digits).
- odrc.model.SwayYawModel, the paper's eq. (7): the horizontal plane at u0 must be it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from odrc.errors import ConfigError
from odrc.hull_geometry import Spheroid, lamb_coefficients, neutral_spheroid, spheroid_added_mass
from odrc.model import coefficient_model
from odrc.plant.reference_6dof import reference_6dof
from odrc.six_dof import (body_accelerations, coriolis_matrix, load_about_cg, natural_period, natural_periods,
                          scalar_accelerations, scalar_parameters, six_dof_derivative, six_dof_params,
                          straight_run_eigenvalues, straight_run_state, thrust_law)

# Lamb (1918), R&M 623: ratio of length to breadth and k1 (the whole row) ...
LAMB_RATIO = np.array([1.0, 1.50, 2.00, 2.51, 2.99, 3.99, 4.99, 6.01, 6.97, 8.01, 9.02, 9.97])
LAMB_K1 = np.array([0.5, 0.305, 0.209, 0.156, 0.122, 0.082, 0.059, 0.045, 0.036, 0.029, 0.024, 0.021])
# ... and the legible entries of the k2 and k' rows: ratio -> value
LAMB_K2 = {1.0: 0.5, 3.99: 0.860, 9.02: 0.954}
LAMB_KROT = {1.50: 0.094, 2.51: 0.367, 2.99: 0.465, 6.97: 0.805, 9.02: 0.865}
# Lamb's three-decimal hand computation: 0.305 against 0.3037 at 1.50 is his largest departure
LAMB_TOL = 2e-3

# remus100.py (PythonVehicleSimulator c717e07): a = 0.8 m, b = 0.095 m, rho = 1026 kg/m^3,
# BG = r_bg[2] = 0.02 m; printed by running the class unmodified.
REMUS_MA = np.array([0.8389085933377652, 29.43763661573727, 29.43763661573727,
                     0.03360482392879167, 3.4262101147236135, 3.4262101147236135])
REMUS_MRB_DIAG = np.array([31.029384975800244, 31.029384975800244, 31.029384975800244,
                           0.12442783375295899, 4.0401810707740715, 4.027769316783751])
REMUS_W_N = 304.3982666126004
REMUS_W_ROLL = 6.206727283960466
REMUS_W_PITCH = 0.9029853726567426


@pytest.fixture(scope="module")
def params():
    return six_dof_params()


# -- added mass against independent truth -----------------------------------------------------

def test_lamb_k1_matches_lambs_table():
    ours = np.array([lamb_coefficients(Spheroid(r, 1.0)).k1 if r > 1 else 0.5 for r in LAMB_RATIO])
    assert np.max(np.abs(ours - LAMB_K1)) < LAMB_TOL


@pytest.mark.parametrize("table, attr", [(LAMB_K2, "k2"), (LAMB_KROT, "k_rot")])
def test_lamb_k2_and_krot_match_lambs_table(table, attr):
    for ratio, value in table.items():
        if ratio == 1.0:   # the sphere: e = 0, the formulas' limit; check just above it
            ratio = 1.0 + 1e-4
        assert abs(getattr(lamb_coefficients(Spheroid(ratio, 1.0)), attr) - value) < LAMB_TOL, ratio


def test_lamb_k1_at_the_hulls_length_to_diameter_ratio():
    s = neutral_spheroid()
    ratio = s.a / s.b
    assert 3.84 < ratio < 3.86
    table = float(CubicSpline(LAMB_RATIO, LAMB_K1)(ratio))
    assert abs(lamb_coefficients(s).k1 - table) < LAMB_TOL
    # k2 between Lamb's 2.99 and 3.99 entries: rises towards 0.860
    assert 0.84 < lamb_coefficients(s).k2 < LAMB_K2[3.99]


def test_remus100_added_mass_matches_fossens_simulator():
    ours = spheroid_added_mass(Spheroid(0.8, 0.095), rho_kg_m3=1026.0)
    keep = [0, 1, 2, 4, 5]   # roll: remus100.py takes A44 = 0.3 Ix (fins); ours is the bare spheroid's 0
    np.testing.assert_allclose(ours[keep], REMUS_MA[keep], rtol=1e-12)
    assert ours[3] == 0.0


def test_remus100_natural_frequencies_match_fossens_simulator():
    k = REMUS_W_N * 0.02   # W BG
    a = spheroid_added_mass(Spheroid(0.8, 0.095), rho_kg_m3=1026.0)
    t_pitch = natural_period(REMUS_MRB_DIAG[4] + a[4], k)
    assert t_pitch == pytest.approx(2 * math.pi / REMUS_W_PITCH, rel=1e-12)
    t_roll = natural_period(REMUS_MRB_DIAG[3] + REMUS_MA[3], k)
    assert t_roll == pytest.approx(2 * math.pi / REMUS_W_ROLL, rel=1e-12)


# -- the horizontal plane is the paper's model -------------------------------------------------

@pytest.mark.parametrize("reading", ["signed", "squares"])
def test_sway_yaw_rows_equal_the_planar_model_at_u0(reading):
    p = six_dof_params(reading=reading)
    model = coefficient_model(2.0, reading=reading)
    rng = np.random.default_rng(1)
    for _ in range(50):
        v, r = rng.normal(0, 0.5), rng.normal(0, 0.1)
        delta, d = rng.uniform(-0.4, 0.4), rng.normal(0, 500.0)
        psi = rng.uniform(-3, 3)
        state = np.array([1.0, 2.0, 5.0, 0.0, 0.0, psi, 2.0, v, 0.0, 0.0, 0.0, r])
        dot = six_dof_derivative(p, 0.0, state, delta, np.array([0.0, d, 0.0, 0.0, 0.0, d]))
        vdot, rdot = model.sway_yaw_acceleration(v, r, delta, d)
        assert dot[7] == pytest.approx(vdot, rel=1e-12, abs=1e-15)
        assert dot[11] == pytest.approx(rdot, rel=1e-12, abs=1e-15)
        # the horizontal plane does not drive heave, roll or pitch
        np.testing.assert_array_equal(dot[[8, 9, 10]], 0.0)


def test_sway_yaw_coefficients_are_dimensional_at_the_actual_speed(params):
    for u in (0.7, 1.5, 3.0):
        model = coefficient_model(u)
        v, r, delta = 0.3, -0.05, 0.2
        state = np.array([0, 0, 0, 0, 0, 0, u, v, 0, 0, 0, r], dtype=float)
        dot = six_dof_derivative(params, 0.0, state, delta)
        vdot, rdot = model.sway_yaw_acceleration(v, r, delta)
        assert (dot[7], dot[11]) == pytest.approx((vdot, rdot), rel=1e-12)


# -- structure -----------------------------------------------------------------------------------

def test_coriolis_matrix_is_skew_and_does_no_work(params):
    rng = np.random.default_rng(2)
    for _ in range(20):
        nu = rng.normal(size=6)
        C = coriolis_matrix(params.mass_matrix, nu)
        np.testing.assert_allclose(C + C.T, 0.0, atol=1e-9)
        assert abs(nu @ C @ nu) < 1e-9 * np.abs(C).max()


def test_scalar_form_equals_the_matrix_form(params):
    rng = np.random.default_rng(3)
    for reading_params in (params, six_dof_params(reading="squares", bg_m=0.05, net_buoyancy_n=200.0)):
        c = scalar_parameters(reading_params)
        for _ in range(50):
            eta = np.concatenate([rng.normal(size=3), rng.uniform(-0.5, 0.5, 3)])
            nu = rng.normal(size=6) * np.array([1, 0.5, 0.5, 0.2, 0.1, 0.1]) + np.array([2, 0, 0, 0, 0, 0])
            delta, tau = rng.uniform(-0.4, 0.4), rng.normal(size=6) * 300.0
            ref = body_accelerations(reading_params, eta, nu, delta, tau)
            phi, th = eta[3], eta[4]
            got = scalar_accelerations(c, *nu, math.sin(th), math.cos(th) * math.sin(phi),
                                       math.cos(th) * math.cos(phi), delta, *tau)
            np.testing.assert_allclose(got, ref, rtol=1e-10, atol=1e-13 * np.abs(ref).max())


def test_scalar_form_with_the_orbital_velocity_equals_the_matrix_form(params):
    """Relative velocity: scalar form against body_accelerations(..., nu_orb) (rel 1e-10), with
    the depth hold on; a zero orbital velocity gives the still-water bits exactly."""
    rng = np.random.default_rng(5)
    held = six_dof_params(depth_hold_m=4.0)
    for prm in (params, held, six_dof_params(reading="squares", bg_m=0.05, net_buoyancy_n=200.0)):
        c = scalar_parameters(prm)
        for _ in range(50):
            eta = np.concatenate([rng.normal(size=3) + [0, 0, 4], rng.uniform(-0.5, 0.5, 3)])
            nu = rng.normal(size=6) * np.array([1, 0.5, 0.5, 0.2, 0.1, 0.1]) + np.array([2, 0, 0, 0, 0, 0])
            orb = rng.normal(size=3) * 0.7
            delta, tau = rng.uniform(-0.4, 0.4), rng.normal(size=6) * 300.0
            ref = body_accelerations(prm, eta, nu, delta, tau, orb)
            phi, th = eta[3], eta[4]
            row = (math.sin(th), math.cos(th) * math.sin(phi), math.cos(th) * math.cos(phi))
            got = scalar_accelerations(c, *nu, *row, delta, *tau, eta[2], *orb)
            np.testing.assert_allclose(got, ref, rtol=1e-10, atol=1e-13 * np.abs(ref).max())
            calm = scalar_accelerations(c, *nu, *row, delta, *tau, eta[2])
            assert np.array_equal(scalar_accelerations(c, *nu, *row, delta, *tau, eta[2], 0.0, 0.0, 0.0), calm)
            assert not np.allclose(got, calm)


def test_hull_moving_with_the_water_feels_only_rigid_body_forces(params):
    """nu = nu_orb (the hull moves with the water, no rates, level, no rudder, no load): the
    hydrodynamic forces vanish, so M nu' = tau_thrust - C_RB(nu) nu = thrust along x; the
    still-water evaluation at that nu would instead damp the motion."""
    orb = np.array([0.3, 0.8, -0.6])
    nu = np.concatenate([orb, np.zeros(3)])
    eta = np.zeros(6)
    got = body_accelerations(params, eta, nu, 0.0, None, orb)
    want = params.mass_matrix_inv @ np.array([thrust_law(params, orb[0]), 0, 0, 0, 0, 0])
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    still = body_accelerations(params, eta, nu, 0.0)
    assert still[1] < -1e-3 and still[2] > 1e-3           # damping against v > 0 and w < 0


def test_straight_run_at_u0_is_an_equilibrium(params):
    dot = six_dof_derivative(params, 0.0, straight_run_state(params), 0.0)
    np.testing.assert_allclose(dot, [params.speed_m_s] + [0.0] * 11, atol=1e-12)
    assert thrust_law(params, params.speed_m_s) == pytest.approx(-params.x_uu_kg_m * 4.0)


def test_bad_inputs_name_the_field():
    with pytest.raises(ConfigError, match="bg_m"):
        six_dof_params(bg_m=0.0)
    with pytest.raises(ConfigError, match="speed_m_s"):
        six_dof_params(speed_m_s=-1.0)
    with pytest.raises(ConfigError, match="reading"):
        six_dof_params(reading="cubes")


# -- stability and natural periods ---------------------------------------------------------------

@pytest.mark.parametrize("bg", [0.005, 0.02, 0.05])
def test_straight_run_is_stable_at_u0(bg):
    ev = straight_run_eigenvalues(six_dof_params(bg_m=bg))
    assert np.all(ev.real < -0.01), ev


def test_zero_speed_eigenfrequencies_are_the_natural_periods():
    p = six_dof_params(speed_m_s=0.0, roll_damping_ratio=0.0)
    periods = natural_periods(p)
    ev = straight_run_eigenvalues(p)
    omegas = sorted(abs(e.imag) for e in ev if e.imag > 1e-6)
    assert omegas == pytest.approx(sorted([2 * math.pi / periods.roll_s, 2 * math.pi / periods.pitch_s]),
                                   rel=1e-6)


def _period(t, x):
    """Mean period from the upward zero crossings of x(t) (linear interpolation)."""
    i = np.nonzero((x[:-1] < 0) & (x[1:] >= 0))[0]
    tc = t[i] - x[i] * (t[i + 1] - t[i]) / (x[i + 1] - x[i])
    assert len(tc) >= 3
    return float(np.mean(np.diff(tc)))


@pytest.mark.parametrize("zeta", [0.0, 0.3])
def test_roll_free_decay_period(zeta):
    p = six_dof_params(speed_m_s=0.0, roll_damping_ratio=zeta)
    t = np.linspace(0.0, 40.0, 8001)
    res = reference_6dof(p, t, lambda _: 0.0, eta0=[0, 0, 5, math.radians(2), 0, 0], nu0=[0] * 6)
    predicted = natural_periods(p).roll_s / math.sqrt(1.0 - zeta**2)   # damped period
    assert _period(t, res.eta[:, 3]) == pytest.approx(predicted, rel=0.02)
    if zeta > 0:  # and it decays
        assert abs(res.eta[-1, 3]) < 0.05 * math.radians(2)


def test_pitch_free_decay_period():
    p = six_dof_params(speed_m_s=0.0)
    t = np.linspace(0.0, 110.0, 11001)
    res = reference_6dof(p, t, lambda _: 0.0, eta0=[0, 0, 5, 0, math.radians(2), 0], nu0=[0] * 6)
    assert _period(t, res.eta[:, 4]) == pytest.approx(natural_periods(p).pitch_s, rel=0.02)
    np.testing.assert_allclose(res.eta[:, 3], 0.0, atol=1e-12)   # pitch does not drive roll


# -- the reference integrator ---------------------------------------------------------------------

def test_external_load_heels_the_hull_to_the_static_angle():
    p = six_dof_params(speed_m_s=0.0)
    k0 = 300.0   # N m, constant heeling moment
    t = np.linspace(0.0, 120.0, 241)
    res = reference_6dof(p, t, lambda _: 0.0, nu0=[0] * 6, tau_ext=lambda t, eta, nu: [0, 0, 0, k0, 0, 0])
    assert res.eta[-1, 3] == pytest.approx(math.asin(k0 / p.restoring_moment_n_m), rel=1e-6)


def test_sway_force_on_the_axis_heels_the_hull_to_starboard(params):
    f = load_about_cg(params, [10.0, 1000.0, 50.0, 1.0, 2.0, 3.0])
    np.testing.assert_allclose(f, [10.0, 1000.0, 50.0, 1.0 + 0.02 * 1000.0, 2.0 - 0.02 * 10.0, 3.0])
    # a steady beam force on the axis above CG: the hull heels to positive phi (starboard down)
    p = six_dof_params(speed_m_s=0.0)
    t = np.linspace(0.0, 60.0, 121)
    res = reference_6dof(p, t, lambda _: 0.0, nu0=[0] * 6,
                         tau_ext=lambda t, eta, nu: load_about_cg(p, [0, 100.0 * math.sin(0.2 * t), 0, 0, 0, 0]))
    assert res.eta[np.searchsorted(t, 2.0), 3] > 0.0


def test_speed_law_returns_to_u0():
    p = six_dof_params()
    t = np.linspace(0.0, 20.0, 201)
    res = reference_6dof(p, t, lambda _: 0.0, nu0=[1.5, 0, 0, 0, 0, 0])
    err = 2.0 - res.nu[:, 0]
    assert abs(err[-1]) < 1e-3 * 0.5
    # first-order with tau_u = 2 s at small errors: e(t + tau_u) / e(t) = 1/e
    i, j = np.searchsorted(t, [10.0, 12.0])
    assert err[j] / err[i] == pytest.approx(math.exp(-1.0), rel=0.01)


def test_turn_keeps_the_vertical_plane_at_rest_and_matches_the_rates():
    p = six_dof_params()
    t = np.linspace(0.0, 60.0, 601)
    res = reference_6dof(p, t, lambda tt: 0.1 if tt > 5 else 0.0)
    assert np.max(np.abs(res.nu[:, [2, 3, 4]])) < 1e-12
    # heading is the integral of r (psi' = r at phi = theta = 0)
    psi = np.concatenate([[0.0], np.cumsum(0.5 * (res.nu[1:, 5] + res.nu[:-1, 5]) * np.diff(t))])
    np.testing.assert_allclose(res.eta[:, 5], psi, atol=5e-4)
    assert res.nu[-1, 0] < 2.0   # the turn costs speed (centripetal and resistance)


# -- the scalar form in MuJoCo's coordinates, as the kernel will use it ---------------------------

def _load(t, eta=None, nu=None):
    """A time-varying load on every degree of freedom (N, N m, FRD)."""
    return (50 * math.sin(0.5 * t), 500 * math.sin(0.3 * t), 500 * math.cos(0.4 * t),
            30 * math.sin(0.7 * t), 300 * math.sin(0.25 * t), 500 * math.cos(0.35 * t))


def _rudder(t):
    return 0.15 * math.sin(0.1 * t)


def mujoco_coordinates_run(h: float = 0.004, n: int = 25000):
    """The recipe for the kernel: MuJoCo's free-joint state (NWU position, FLU-to-NWU
    quaternion, NWU world velocity, FLU body rates), nu from R^T V with the FLU -> FRD flips,
    nu' from :func:`scalar_accelerations` with the third row of xmat, and back: V' = R (a_FLU +
    omega x nu_FLU), omega' = FLU of (p', q', r').  RK4 at h = 4 ms, as the plant steps."""
    from scipy.spatial.transform import Rotation

    p = six_dof_params()
    c = scalar_parameters(p)
    flip = np.array([1.0, -1.0, -1.0])
    eta0 = np.array([0.0, 0.0, 5.0, 0.05, -0.03, 0.4])
    nu0 = np.array([2.0, 0.1, 0.05, 0.01, 0.01, 0.02])

    def ned_rotation(phi, theta, psi):
        return Rotation.from_euler("ZYX", [psi, theta, phi]).as_matrix()

    R0 = flip[:, None] * ned_rotation(*eta0[3:]) * flip[None, :]   # FLU -> NWU
    x = np.concatenate([flip * eta0[:3], Rotation.from_matrix(R0).as_quat(), R0 @ (flip * nu0[:3]), flip * nu0[3:]])

    def deriv(t, x):
        quat = x[3:7] / np.linalg.norm(x[3:7])
        R = Rotation.from_quat(quat).as_matrix()
        V, om = x[7:10], x[10:13]
        nu_flu = R.T @ V
        u, v, w = nu_flu * flip
        pp, q, r = om * flip
        acc = scalar_accelerations(c, u, v, w, pp, q, r, R[2, 0], R[2, 1], R[2, 2], _rudder(t), *_load(t))
        a_flu = np.array(acc[:3]) * flip
        qx, qy, qz, qw = quat          # scipy: scalar last; q' = 1/2 q (x) (0, omega)
        ox, oy, oz = om
        dq = 0.5 * np.array([qw * ox + qy * oz - qz * oy, qw * oy + qz * ox - qx * oz,
                             qw * oz + qx * oy - qy * ox, -qx * ox - qy * oy - qz * oz])
        return np.concatenate([V, dq, R @ (a_flu + np.cross(om, nu_flu)), np.array(acc[3:]) * flip])

    h, n = 0.004, 25000
    for k in range(n):
        t = k * h
        k1 = deriv(t, x)
        k2 = deriv(t + h / 2, x + h / 2 * k1)
        k3 = deriv(t + h / 2, x + h / 2 * k2)
        k4 = deriv(t + h, x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        x[3:7] /= np.linalg.norm(x[3:7])
    ref = reference_6dof(p, np.linspace(0.0, n * h, 201), _rudder, eta0=eta0, nu0=nu0,
                         tau_ext=_load, max_step=0.05)
    R = Rotation.from_quat(x[3:7]).as_matrix()
    R_ned = flip[:, None] * R * flip[None, :]
    psi, theta, phi = Rotation.from_matrix(R_ned).as_euler("ZYX")
    eta_end = np.concatenate([flip * x[:3], [phi, theta, psi]])
    nu_end = np.concatenate([flip * (R.T @ x[7:10]), flip * x[10:13]])
    return eta_end, nu_end, ref


def test_scalar_form_in_mujoco_coordinates_matches_the_reference_over_100_s():
    eta_end, nu_end, ref = mujoco_coordinates_run()
    np.testing.assert_allclose(eta_end, ref.eta[-1], atol=1e-6)
    np.testing.assert_allclose(nu_end, ref.nu[-1], atol=1e-6)
    # every degree of freedom moved: u, v, w (m/s) by > 1 cm/s, p, q, r and the angles by > 0.5 degree
    assert np.all(np.ptp(ref.nu[:, :3], axis=0) > 0.01)
    assert np.all(np.ptp(ref.eta[:, 3:], axis=0) > math.radians(0.5))


def test_depth_hold_integral_scalar_form_equals_matrix_form_with_saturation():
    """The depth hold with its integrator state I: nu' of the scalar form (kernel) equals the
    matrix form at random states and integrator values, a third of them beyond the 20 deg
    limit of K_i I (saturated), and the integrator's rate (conditional integration: 0 once
    saturated and still growing) is the same in both forms."""
    from odrc.six_dof import (body_accelerations, depth_integral_rate, scalar_accelerations,
                              scalar_depth_integral_rate, scalar_parameters, six_dof_params)
    prm = six_dof_params(speed_m_s=2.0, depth_hold_m=5.0)
    c = scalar_parameters(prm)
    rng = np.random.default_rng(7)
    lim = prm.depth_integral_limit_rad / prm.depth_integral_gain
    saturated = 0
    for _ in range(300):
        eta = np.array([0.0, 0.0, rng.uniform(2.0, 8.0), *rng.uniform(-0.3, 0.3, 2), rng.uniform(-3, 3)])
        nu = np.array([rng.uniform(1.5, 2.5), *rng.normal(0.0, 0.1, 2), *rng.normal(0.0, 0.05, 3)])
        zi = float(rng.uniform(-2.0, 2.0) * lim)
        saturated += abs(zi) > lim
        ref = body_accelerations(prm, eta, nu, 0.05, depth_integral_m_s=zi)
        cph, sph, cth, sth = math.cos(eta[3]), math.sin(eta[3]), math.cos(eta[4]), math.sin(eta[4])
        got = scalar_accelerations(c, *nu, sth, cth * sph, cth * cph, 0.05, depth=eta[2], zint=zi)
        np.testing.assert_allclose(got, ref, rtol=1e-10, atol=1e-12)
        assert scalar_depth_integral_rate(c, eta[2], zi) == depth_integral_rate(prm, eta[2], zi)
        if abs(zi) > lim and (eta[2] - 5.0) * zi > 0:
            assert depth_integral_rate(prm, eta[2], zi) == 0.0
    assert saturated > 50
    # the integral term moves the planes: the same state with I = 0 and I at the limit differ
    eta, nu = np.array([0, 0, 5.0, 0, 0, 0]), np.array([2.0, 0, 0, 0, 0, 0])
    assert body_accelerations(prm, eta, nu, 0.0, depth_integral_m_s=lim)[4] != body_accelerations(prm, eta, nu, 0.0)[4]


def test_depth_integral_gain_is_checked():
    from odrc.six_dof import six_dof_params
    with pytest.raises(ConfigError, match=r"^depth_integral_gain = 2.0: expected a number in \[0, 1\]$"):
        six_dof_params(depth_hold_m=5.0, depth_integral_gain=2.0)
    assert six_dof_params(depth_hold_m=5.0, depth_integral_gain=0.0).depth_integral_gain == 0.0
    assert six_dof_params(depth_hold_m=5.0).depth_integral_gain == pytest.approx(2.0 / (4 * 15.0**2))

