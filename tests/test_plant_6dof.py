"""The MuJoCo plant with six degrees of freedom (PlantConfig.dof = 6, odrc.six_dof in the kernel).

(a) at u = u0 with the other motions at rest its horizontal plane is the planar plant's
(machine precision, one evaluation at many states); (b) against the independent solve_ivp
integration of Fossen's form (odrc.plant.reference_6dof) over 100 s, with a rudder series and
in a sea with the strip-theory load; (c) free decay at rest: roll and pitch periods of
sqrt((I + A) / (B BG)); (d) a 4 m beam sea through the runner: roll, pitch and heave in the
log; (e) the IMU's gyro sees the wave-induced roll rate.
"""

from __future__ import annotations

import csv
import dataclasses
import math

import mujoco
import numpy as np
import pytest

from conftest import zigzag
from plant_runs import fly_logged
from odrc.errors import ConfigError
from odrc.hull_geometry import neutral_spheroid
from odrc.model import coefficient_model, printed_model
from odrc.plant import Plant, PlantConfig, WaveConfig, kernel
from odrc.plant.reference_6dof import reference_6dof
from odrc.six_dof import diffraction_coefficients, natural_periods
from odrc.strip_theory import strip_parameters

DEG = math.radians(1.0)
FREQS = (0.6320, 1.0470)
MODEL = coefficient_model(reading="signed")
BG = 0.02   # mjcf/auv.xml, site "buoyancy"


def six_cfg(**kw) -> PlantConfig:
    return PlantConfig(MODEL, dof=6, **kw)


def strip_wave(direction_deg=40.0, amplitudes=(1.0, 0.6)) -> WaveConfig:
    return WaveConfig(FREQS, (0.0, 0.0), (0.3, 1.2), direction_rad=math.radians(direction_deg),
                      encounter="follow", amplitudes_m=amplitudes, load="strip")


# -- configuration ---------------------------------------------------------------------------

def test_dof_config_checks():
    assert PlantConfig(MODEL).dof == 3 and PlantConfig(MODEL).roll_period_s == 6.0
    with pytest.raises(ConfigError, match="^dof = 4: expected one of 3, 6$"):
        PlantConfig(MODEL, dof=4)
    with pytest.raises(ConfigError, match="^dof = 6: needs a model with its mass matrix"):
        PlantConfig(printed_model(), dof=6)
    for key in ("roll_period_s", "pitch_period_s", "roll_pitch_damping_ratio", "heave_time_constant_s"):
        with pytest.raises(ConfigError, match=f"^{key} = 0.5: not used with dof = 6"):
            six_cfg(**{key: 0.5})
    assert six_cfg(speed_m_s=0.0).speed_m_s == 0.0          # at rest: free decay
    with pytest.raises(ConfigError, match="^speed_m_s"):
        PlantConfig(MODEL, speed_m_s=0.0)


def test_bg_is_read_from_the_mjcf():
    from odrc.plant import load_model
    m = load_model(six_cfg())
    assert kernel.buoyancy_offset_m(m) == BG
    hull = m.body("hull").id
    m.site_pos[m.site("buoyancy").id] = (0.0, 0.0, 0.05)
    assert kernel.buoyancy_offset_m(m) == 0.05
    pa = kernel.parameters(six_cfg(), m)
    from odrc.six_dof import BBG
    assert pa[int(pa[kernel.SIX_AT]) + BBG] == pytest.approx(m.body_mass[hull] * 9.81 * 0.05, rel=1e-12)
    m.site_pos[m.site("buoyancy").id] = (0.1, 0.0, 0.05)
    with pytest.raises(ConfigError, match="^mjcf site 'buoyancy'"):
        kernel.buoyancy_offset_m(m)


def test_scenario_dof_key():
    from odrc.scenario import load_scenario
    from odrc.scenario_objects import build_plant_config
    assert load_scenario("paper").dof == 3 and build_plant_config(load_scenario("paper")).dof == 3
    assert load_scenario("calm").dof == 6 and build_plant_config(load_scenario("calm")).dof == 6
    calm = load_scenario("calm")
    assert calm.with_overrides({"model": {"dof": 3}}).dof == 3
    with pytest.raises(ConfigError, match="^model.dof = 5: expected 3 or 6$"):
        calm.with_overrides({"model": {"dof": 5}})
    with pytest.raises(ConfigError, match="^model.dof = 6: expected model.kind"):
        load_scenario("paper").with_overrides({"model": {"dof": 6}})


# -- (a) the horizontal plane at u = u0 is the planar plant's ----------------------------------

def accelerations_at(cfg, states):
    """(v_dot, r_dot) of the plant (Measurement) at each (psi, v, r, delta), u = u0, level, at rest
    otherwise."""
    out = []
    with Plant(cfg) as plant:
        m, d = plant.model, plant.data
        iq = m.jnt_qposadr[m.joint("rudder").id]
        for psi, v, r, delta in states:
            yaw = -psi
            d.qpos[3:7] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
            d.qpos[iq] = delta
            cy, sy = math.cos(yaw), math.sin(yaw)
            bx, by = cfg.speed_m_s, -v
            d.qvel[:] = 0.0
            d.qvel[0:6] = (cy * bx - sy * by, sy * bx + cy * by, 0.0, 0.0, 0.0, -r)
            plant._dirty = True
            me = plant.measurement()
            out.append((me.v_dot, me.r_dot, me.u, me.w, me.p, me.q))
    return np.array(out)


def test_horizontal_plane_equals_the_planar_plant_at_u0():
    """One evaluation at 200 random states (v, r, rudder, heading; u = u0, w = p = q = 0,
    level): v' and r' of dof 6 equal dof 3's to 1e-12 relative (measured 6.8e-16: the same
    model, evaluated as T^-1 (forces) in six_dof and as (T^-1 A1, ...) rows in the planar
    kernel, so only rounding differs)."""
    rng = np.random.default_rng(3)
    states = np.column_stack([rng.uniform(-math.pi, math.pi, 200), rng.uniform(-0.5, 0.5, 200),
                              rng.uniform(-0.1, 0.1, 200), rng.uniform(-0.5, 0.5, 200)])
    a3 = accelerations_at(PlantConfig(MODEL, callback="python"), states)
    a6 = accelerations_at(six_cfg(callback="python"), states)
    scale = np.max(np.abs(a3[:, :2]), axis=0)
    err = np.max(np.abs(a6[:, :2] - a3[:, :2]), axis=0) / scale
    assert np.all(err < 1e-12), err
    assert np.all(scale > 1e-3)
    # the rest of the state was at rest and level: no heave, roll or pitch acceleration
    # arises from the horizontal plane (only surge has its centripetal terms)
    assert np.max(np.abs(a6[:, 2] - MODEL.speed_m_s)) < 1e-12


# -- (b) against the solve_ivp integration of Fossen's form -----------------------------------

def run_logged(cfg, logic, t_end, per_control=10):
    """Run the plant with a 25 Hz command; log eta, nu at each command and the actual rudder
    at every physics step."""
    keys = ("t", "x", "y", "z", "roll", "pitch", "psi_unwrapped", "u", "v", "w", "p", "q", "r")
    log, t_fine, rudder_fine, S = fly_logged(cfg, logic, t_end, lambda m: {k: getattr(m, k) for k in keys},
                                             per_control, at_end=lambda plant: (plant.water_displacement(),
                                                                                 plant._hydro.state[kernel.ZI]))
    return log, (lambda s: float(np.interp(s, t_fine, rudder_fine))), S


def compare_with_reference(cfg, logic, t_end=100.0, strip=False):
    log, rudder, S = run_logged(cfg, logic, t_end)
    from odrc.plant.kernel import six_dof_hull
    from odrc.plant import load_model
    params = six_dof_hull(cfg, load_model(cfg))
    block = None
    if strip:
        wv = cfg.wave
        ca, cv = diffraction_coefficients(params)
        block = strip_parameters(neutral_spheroid(), wv.amplitudes_m, wv.frequencies_rad_s, wv.phases_rad,
                                 wv.component_directions_rad, cfg.seabed_depth_m, n_strips=wv.strips, z_axis_m=-BG,
                                 added_mass_coefficient=ca, vertical_added_mass_coefficient=cv,
                                 ramp_s=wv.effective_ramp_s)
    ref = reference_6dof(params, log["t"], rudder, eta0=(0.0, 0.0, cfg.start_depth_m, 0.0, 0.0, cfg.psi0_rad),
                         nu0=(cfg.speed_m_s, cfg.v0_m_s, 0.0, 0.0, 0.0, cfg.r0_rad_s), strip_block=block)
    got = np.column_stack([log[k] for k in ("x", "y", "z", "roll", "pitch", "psi_unwrapped")])
    gnu = np.column_stack([log[k] for k in ("u", "v", "w", "p", "q", "r")])
    err_eta = np.max(np.abs(got - ref.eta), axis=0)
    err_nu = np.max(np.abs(gnu - ref.nu), axis=0)
    return log, ref, err_eta, err_nu, S


def assert_close(err_eta, err_nu):
    """Attitude and velocities within 1e-6 (rad, m/s, rad/s); position within 5e-5 m after the
    200 m run (2.5e-7 of it): the position integrates the heading error, ~2e-7 rad, which
    comes from the rudder series, linear between physics steps while MuJoCo's RK4 stages see
    the hinge move within them (as in tests/test_plant_validation.py)."""
    assert np.max(err_eta[3:]) < 1e-6 and np.max(err_nu) < 1e-6, (err_eta, err_nu)
    assert np.max(err_eta[:3]) < 5e-5, err_eta


def test_mujoco_6dof_matches_reference_rudder_series():
    """Zigzag 10/10 in calm water, 100 s (measured: psi 1.2e-7 rad, r 7.7e-8 rad/s, v 1.2e-7 m/s,
    y 1.5e-6 m)."""
    log, ref, err_eta, err_nu, _ = compare_with_reference(six_cfg(), zigzag(10 * DEG, -1.0))
    assert_close(err_eta, err_nu)
    assert np.max(np.abs(log["r"])) > 1e-2 and np.min(log["u"]) < 1.98     # it turned, and slowed


def test_mujoco_6dof_matches_reference_strip_sea():
    """Strip-theory load (1 m and 0.6 m components from 40 deg, encounter following the hull,
    20 strips, axis BG above the CG, second order and the 30 s ramp on; hydrodynamic forces on
    the velocity relative to the orbital velocity in both; the depth hold's integrator a kernel
    state in the plant, a 13th state in the reference), zigzag, 100 s; roll, pitch and heave
    moved (measured: psi 2.0e-7 rad, roll 2.4e-8 rad, pitch 1.4e-8 rad, u 2.0e-7 m/s, z 5.3e-7 m,
    y 6.9e-6 m)."""
    cfg = six_cfg(wave=strip_wave())
    log, ref, err_eta, err_nu, S = compare_with_reference(cfg, zigzag(10 * DEG, -1.0), strip=True)
    print("strip sea: max errors eta", err_eta, "nu", err_nu)
    assert_close(err_eta, err_nu)
    # no current: the displacement relative to the water is the position (the reference's phases)
    np.testing.assert_allclose(S[0], [log["x"][-1], log["y"][-1]], rtol=0.0, atol=1e-12)
    # the depth hold's integrator: the kernel's own RK4-integrated state against the reference's
    assert abs(S[1]) > 1e-3 and abs(S[1] - ref.depth_integral[-1]) < 1e-4, (S[1], ref.depth_integral[-1])
    assert np.max(np.abs(log["roll"])) > 1e-3 and np.max(np.abs(log["pitch"])) > 1e-4
    assert np.max(np.abs(log["z"] - cfg.start_depth_m)) > 1e-3


# -- (c) free decay at rest ------------------------------------------------------------------

def free_decay(axis: int, angle: float, t_end: float):
    """Roll (axis 0) or pitch (axis 1) released from ``angle`` at rest (speed 0); the angle
    at every physics step."""
    cfg = six_cfg(speed_m_s=0.0)
    t, a = [], []
    with Plant(cfg) as plant:
        d = plant.data
        half = 0.5 * angle
        # FLU about x (roll) or about y (pitch: FRD theta = -rotation about FLU y)
        d.qpos[3:7] = (math.cos(half), math.sin(half), 0.0, 0.0) if axis == 0 else \
            (math.cos(half), 0.0, -math.sin(half), 0.0)
        d.qvel[:] = 0.0
        plant._dirty = True
        for _ in range(int(round(t_end / plant.dt))):
            plant.step(0.0)
            m = plant.measurement()
            t.append(m.t)
            a.append(m.roll if axis == 0 else m.pitch)
    return np.array(t), np.array(a)


def crossing_period(t, a):
    """Mean period from the downward zero crossings (linear interpolation)."""
    i = np.nonzero((a[:-1] > 0) & (a[1:] <= 0))[0]
    tc = t[i] - a[i] * (t[i + 1] - t[i]) / (a[i + 1] - a[i])
    return float(np.mean(np.diff(tc))), len(tc)


def test_free_decay_periods():
    """Roll: damped period 2 pi / (omega_n sqrt(1 - zeta^2)), omega_n^2 = B BG / (Ix + A44),
    zeta = 0.3, within 0.5 % (from 1 deg: the quadratic fin damping is negligible).  Pitch
    at rest: no linear damping, period 2 pi sqrt((Iy + A55) / (B BG)) within 0.5 %."""
    from odrc.plant import load_model
    cfg = six_cfg(speed_m_s=0.0)
    params = kernel.six_dof_hull(cfg, load_model(cfg))
    pred = natural_periods(params)
    zeta = params.roll_damping_ratio
    t, a = free_decay(0, 1 * DEG, 40.0)
    tr, n = crossing_period(t, a)
    assert n >= 4
    assert tr == pytest.approx(pred.roll_s / math.sqrt(1 - zeta**2), rel=5e-3)
    assert abs(a[-1]) < 0.1 * DEG                               # it decayed
    t, a = free_decay(1, 1 * DEG, 100.0)
    tp, n = crossing_period(t, a)
    assert n >= 3
    assert tp == pytest.approx(pred.pitch_s, rel=5e-3)
    assert pred.roll_s == pytest.approx(6.087, abs=1e-3) and pred.pitch_s == pytest.approx(24.877, abs=1e-3)


# -- (d), (e) a 4 m beam sea ------------------------------------------------------------------

def test_beam_sea_4m_roll_pitch_heave_in_the_log(tmp_path):
    """H1/3 = 4 m, long-crested waves 90 deg to the heading, 30 components, strip load, dof 6,
    600 s with the PID controller: roll, pitch and heave in log.csv, non-zero and bounded; roll's
    zero up-crossing period within 25 % of the damped natural period; the mean depth stays at
    the depth hold's (measured: significant amplitudes roll 0.152 rad, pitch 0.053 rad, heave
    1.70 m, mean depth 5.04 m from 5 m; up-crossing period 6.76 s against 6.38 s; the roll
    spectrum peaks at 0.84 rad/s, between the excitation's 0.69 and the natural 0.98 rad/s;
    before the second-order load and the depth hold's integral action the mean depth was
    8.38 m)."""
    from scipy.signal import welch
    from odrc.runner import run_scenario
    from odrc.scenario import load_scenario
    sc = load_scenario("rough").with_overrides({
        "wave": {"significant_height_m": 4.0, "direction_deg": 90.0, "components": 30, "spreading": "none"},
        "reference": {"heading_deg": 0.0}, "run": {"duration_s": 600.0}, "current": {"speed_m_s": 0.0}})
    assert sc.dof == 6
    res = run_scenario(sc, controller="pid", out_dir=tmp_path, plots=False, progress=False)
    assert res.status == "completed", res.message
    with open(res.log_path) as f:
        rows = list(csv.DictReader(f))
    col = lambda k: np.array([float(r[k]) for r in rows])      # noqa: E731
    t, roll, pitch, z, p = col("t"), col("roll"), col("pitch"), col("z"), col("p")
    keep = t > 100.0
    for name, x, lo, hi in (("roll", roll, 1e-3, 0.5), ("pitch", pitch, 1e-4, 0.5),
                            ("heave", z - 5.0, 1e-3, 4.0)):
        amp = float(np.max(np.abs(x[keep] - np.mean(x[keep]))))
        sig = 2.0 * float(np.std(x[keep]))          # significant amplitude, 2 sigma
        print(f"beam sea 4 m: {name} max |x - mean| {amp:.4g}, significant amplitude {sig:.4g}, "
              f"mean {np.mean(x[keep]):.4g}")
        assert lo < amp < hi, (name, amp)
    # no mean sinkage (the second-order wave load and the depth hold's integral action): the
    # mean depth after the start stays within 0.5 m of the 5 m the depth hold holds
    assert abs(np.mean(z[keep]) - 5.0) < 0.5, np.mean(z[keep])
    assert np.min(z) > 1.0                         # the hull stays under water
    fs = 1.0 / (t[1] - t[0])
    f, s = welch(roll[keep], fs=fs, nperseg=4096)
    w_peak = 2 * math.pi * f[np.argmax(s)]
    w_d = 2 * math.pi / 6.087 * math.sqrt(1 - 0.3**2)
    mean = np.mean(roll[keep])
    up = np.nonzero((roll[keep][:-1] <= mean) & (roll[keep][1:] > mean))[0]
    t_zero = (t[keep][-1] - t[keep][0]) / max(len(up), 1)
    print(f"beam sea 4 m: roll spectrum peak {w_peak:.4g} rad/s (period {2 * math.pi / w_peak:.4g} s), "
          f"damped natural {w_d:.4g} rad/s ({2 * math.pi / w_d:.4g} s), undamped 6.087 s; "
          f"zero up-crossing period {t_zero:.4g} s")
    # the response is the waves' (spectrum peak near the excitation's), at the natural period's
    # scale: the zero up-crossing period within 25 % of the damped natural period
    assert t_zero == pytest.approx(2 * math.pi / w_d, rel=0.25)
    assert np.max(np.abs(p[keep])) > 1e-3


def test_roll_response_in_a_beam_sea_peaks_at_the_natural_frequency():
    """4 m beam sea (30 components, strip load), 600 s at u0: the transfer function from the
    wave roll moment K (kernel state LOAD_K) to the roll angle, H = S_K,phi / S_K,K (Welch),
    peaks where the roll oscillator (Ix + A44) phi'' - K_p phi' + B BG phi = K does:
    omega_n sqrt(1 - 2 zeta^2) = 0.935 rad/s, within 1.5 frequency bins (0.077 rad/s), and
    its gain is the oscillator's within 20 % over 0.4-1.6 rad/s (the rest: sway-roll coupling
    through C(nu) and the quadratic fin damping)."""
    from scipy.signal import csd, welch
    from odrc.waves import discretise_spectrum
    comps = discretise_spectrum(None, 0.3, 2.0, 30, seed=1, significant_height_m=4.0)
    cfg = six_cfg(wave=WaveConfig(comps.omega, np.zeros(30), comps.phase_rad, direction_rad=math.pi / 2,
                                  encounter="follow", amplitudes_m=comps.amplitude_m, load="strip"))
    k, phi = [], []
    with Plant(cfg) as plant:
        st = plant._hydro.state
        for _ in range(15000):
            me = plant.measurement()
            k.append(st[kernel.LOAD_K])
            phi.append(me.roll)
            plant.step(max(-0.6, min(0.6, 1.0 * me.psi + 8.0 * me.r)), 10)    # hold the heading
    k, phi = np.array(k[2500:]), np.array(phi[2500:])
    f, skk = welch(k, fs=25.0, nperseg=2048)
    _, skp = csd(k, phi, fs=25.0, nperseg=2048)
    w, gain = 2 * math.pi * f, np.abs(skp) / skk
    band = (w > 0.3) & (w < 2.0)           # where the sea has energy
    w_peak = float(w[band][np.argmax(gain[band])])
    zeta, w_n = 0.3, 2 * math.pi / 6.087
    zeta, w_n = 0.3, 2 * math.pi / 6.087
    bbg = 6783.1 * 9.81 * BG
    model = 1.0 / bbg / np.hypot(1 - (w / w_n)**2, 2 * zeta * w / w_n)      # the 1-DOF oscillator
    fit = (w > 0.4) & (w < 1.6)
    ratio = gain[fit] / model[fit]
    dw = w[1] - w[0]
    print(f"roll transfer function peak {w_peak:.4g} rad/s (bin {dw:.3g}), predicted "
          f"{w_n * math.sqrt(1 - 2 * zeta**2):.4g}; measured / oscillator gain over 0.4-1.6 rad/s "
          f"{ratio.min():.3f} .. {ratio.max():.3f}")
    assert abs(w_peak - w_n * math.sqrt(1 - 2 * zeta**2)) < 1.5 * dw
    assert np.all(np.abs(ratio - 1.0) < 0.2)


def test_gyro_sees_the_wave_induced_roll_rate():
    """Beam sea, strip load, dof 6: MuJoCo's gyro (body FLU) x is the roll rate p, y and z are
    -q and -r (FRD), at every control step, and the roll rate is the waves'."""
    cfg = six_cfg(wave=strip_wave(90.0, (1.5, 1.0)))
    gyro, rates, acc, want = [], [], [], []
    with Plant(cfg) as plant:
        d, hull = plant.data, plant.model.body("hull").id
        for _ in range(1500):
            plant.step(0.0, 10)
            m = plant.measurement()
            gyro.append(m.gyro)
            rates.append((m.p, -m.q, -m.r))
            acc.append(m.accel)
            # specific force at the hull origin, body FLU: R^T (a - g), a = qacc of the free joint
            R = d.xmat[hull].reshape(3, 3)
            want.append(R.T @ (d.qacc[0:3] - plant.model.opt.gravity))
    gyro, rates, acc, want = np.array(gyro), np.array(rates), np.array(acc), np.array(want)
    assert np.max(np.abs(gyro - rates)) < 1e-12
    assert np.max(np.abs(rates[:, 0])) > 5e-3                  # rad/s of wave-induced roll
    # the accelerometer feels the wave-induced sway and heave accelerations
    assert np.max(np.abs(acc - want)) < 1e-9
    assert np.std(acc[:, 1]) > 1e-2 and np.std(acc[:, 2]) > 1e-2


# -- the hull in the moving water: relative velocity and the roll excitation -------------------

def test_hull_at_rest_follows_a_long_beam_wave_and_heels_to_the_apparent_gravity():
    """A neutrally buoyant hull at rest (speed 0) in a long beam wave (omega 0.3 rad/s, a = 1 m,
    k L = 0.09): it sways with the water (its sway velocity's amplitude is (T^-1)_11 T11 = 0.937
    times the orbital velocity's, within 2 %: the diffraction mass is its added mass, the
    sway-yaw coupling of T is not in the strip load), and it rolls as the pendulum in an accelerating fluid, the
    oscillator (Ix + A44) phi'' - K_p phi' + B BG phi = BG rho V a_y driven by the
    Froude-Krylov force at CB alone: amplitude (rho V a_y / B) / |1 - r^2 + 2 i zeta r| within 3 %
    (quasi-statically tan(phi) = a_y / g).  With the diffraction force also on the axis
    (before), the roll was (rho V + A) / rho V times that."""
    from odrc import wave_kinematics as wk
    from odrc.plant import load_model
    w, a = 0.3, 1.0
    cfg = six_cfg(speed_m_s=0.0, wave=WaveConfig((w,), (0.0,), (0.5 * math.pi,), direction_rad=math.pi / 2,
                                                   encounter="follow", amplitudes_m=(a,), load="strip"))
    params = kernel.six_dof_hull(cfg, load_model(cfg))
    t, roll, v, vo = [], [], [], []
    with Plant(cfg) as plant:
        st = plant._hydro.state
        for _ in range(3000):              # 120 s
            plant.step(0.0, 10)
            me = plant.measurement()
            t.append(me.t)
            roll.append(me.roll)
            v.append(me.v)
            vo.append(st[kernel.ORB_V])
    t, roll, v, vo = map(np.array, (t, roll, v, vo))
    keep = t > 60.0                        # the start's transient (zeta = 0.3, 6 s period) has decayed

    def amplitude(x):
        A = np.column_stack([np.cos(w * t[keep]), np.sin(w * t[keep]), np.ones(keep.sum())])
        c = np.linalg.lstsq(A, x[keep], rcond=None)[0]
        return math.hypot(c[0], c[1])

    h, z = cfg.seabed_depth_m, cfg.start_depth_m
    k = float(wk.wave_number(w, h))
    a_y = w * w * a * math.cosh(k * (h - z)) / math.sinh(k * h)
    rho_v = neutral_spheroid().volume_m3 * 1025.0
    wn = math.sqrt(params.restoring_moment_n_m / params.mass_matrix[3, 3])
    r, zeta = w / wn, params.roll_damping_ratio
    want = (rho_v * a_y / params.buoyancy_n) / abs(complex(1 - r * r, 2 * zeta * r))
    got = amplitude(roll)
    print(f"long beam wave at rest: roll amplitude {got:.5g} rad, predicted {want:.5g} (quasi-static a_y / g "
          f"= {a_y / 9.81:.5g}); sway velocity amplitude {amplitude(v):.5g}, orbital {amplitude(vo):.5g} m/s")
    assert got == pytest.approx(want, rel=0.03)
    # the sway: the diffraction mass is the hull's sway added mass (diffraction_coefficients),
    # so the water's force is (rho V + A22) a_y = T11 a_y; T couples sway and yaw (Table 2's
    # Y_rdot, N_vdot), which the strip load (N = 0 in a beam sea) does not carry, so the hull
    # sways (T^-1)_11 T11 = 0.937 times the water (open, docs/six-dof.md "Known limits")
    follow = params.mass_matrix_inv[1, 1] * params.mass_matrix[1, 1]
    assert amplitude(v) == pytest.approx(follow * amplitude(vo), rel=0.02)
    assert follow == pytest.approx(0.937, abs=1e-3)
    # at the start depth; the hull heaves with the water (~1 m), so within 5 %
    assert amplitude(vo) == pytest.approx(a * w * math.cosh(k * (h - z)) / math.sinh(k * h), rel=0.05)
    assert rho_v == pytest.approx(params.mass_kg, rel=1e-9)       # neutrally buoyant


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="open: the 6-DOF hull grazes the seabed in `shallow` (0.4 m under the keel, "
                   "pitch up to 0.11 rad; measured minimum keel clearance -1.6e-4 m in 300 s); docs/six-dof.md, "
                   "Known limits")
def test_shallow_never_touches_the_seabed(tmp_path):
    """`shallow` (seabed 5 m, start 4 m, 2 m sea, strip load, dof 6), 300 s with ODRC: the lowest
    point of the collision capsule (radius 0.6 m, axis +-2.26 m, mjcf/auv.xml), at depth
    z + 2.26 |sin theta| + 0.6, stays above the seabed at every logged sample."""
    from odrc.runner import run_scenario
    from odrc.scenario import load_scenario
    sc = load_scenario("shallow").with_overrides({"run": {"duration_s": 300.0}})
    assert sc.dof == 6
    res = run_scenario(sc, controller="odrc", out_dir=tmp_path, plots=False, progress=False)
    assert res.status == "completed", res.message
    with open(res.log_path) as f:
        rows = list(csv.DictReader(f))
    z = np.array([float(r["z"]) for r in rows])
    pitch = np.array([float(r["pitch"]) for r in rows])
    keel = z + 2.26 * np.abs(np.sin(pitch)) + 0.6
    clearance = 5.0 - keel
    print(f"shallow 300 s: minimum keel clearance {clearance.min():.4g} m, depth {z.min():.4g} .. {z.max():.4g} m "
          f"(mean {z.mean():.4g}), max |pitch| {np.max(np.abs(pitch)):.4g} rad")
    assert clearance.min() > 0.0


def test_depth_hold_integral_action_removes_the_offset_of_a_steady_load():
    """A hull 300 N heavy (net buoyancy -300 N, a steady vertical load like the waves' mean
    suction) in calm water at u0: the depth hold's integral action brings it back to its depth
    (the last 100 s of 400 s within 5 cm of 5 m); the PD law alone (K_i = 0, the reference
    integration of the same equations) holds it with a steady offset of more than 0.5 m."""
    from odrc.plant import load_model
    from odrc.plant.kernel import six_dof_hull
    from odrc.six_dof import six_dof_params
    cfg = six_cfg(net_buoyancy_n=-300.0)
    with Plant(cfg) as plant:
        depths = []
        for _ in range(4000):
            plant.step(0.0, 25)
            depths.append(plant.measurement().z)
    depths = np.array(depths)
    assert np.max(np.abs(depths[-1000:] - cfg.start_depth_m)) < 0.05, depths[-1000:].max()
    assert np.max(depths) > cfg.start_depth_m + 0.05          # it was pushed off first
    hull = six_dof_hull(cfg, load_model(cfg))
    pd = six_dof_params(speed_m_s=hull.speed_m_s, bg_m=hull.bg_m, mass_kg=hull.mass_kg,
                        inertia_kg_m2=tuple(hull.inertia_kg_m2), net_buoyancy_n=-300.0,
                        depth_hold_m=cfg.start_depth_m, depth_integral_gain=0.0)
    ref = reference_6dof(pd, np.linspace(0.0, 400.0, 401), lambda t: 0.0,
                         eta0=(0.0, 0.0, cfg.start_depth_m, 0.0, 0.0, 0.0))
    assert ref.eta[-1, 2] - cfg.start_depth_m > 0.5
