"""odrc.plant API: callback ownership, config errors, frames, servo, exact accelerations."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from odrc.current import CurrentConfig
from odrc.errors import ConfigError
from odrc.model import coefficient_model, default_yaw_inertia, printed_model
from odrc.plant import (Plant, PlantBusyError, PlantConfig, WaveConfig, load_model, mjcf_path)


@pytest.fixture
def cfg():
    return PlantConfig(printed_model())


def test_mjcf_found_and_hull_as_documented(cfg):
    assert mjcf_path().is_file()
    m = load_model(cfg)
    hull = m.body("hull")
    assert hull.mass[0] == pytest.approx(6783.1)
    assert hull.inertia[2] == pytest.approx(default_yaw_inertia(), rel=1e-4)
    assert np.allclose(hull.ipos, 0.0)
    assert m.opt.timestep == cfg.physics_dt_s and m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert m.geom("seabed").pos[2] == -20.0
    assert m.body("rudder").mass[0] < 1e-2  # negligible coupling
    names = {m.sensor(i).name for i in range(m.nsensor)}
    assert {"gyro", "accel", "mag", "quat", "pos", "vel", "linvel", "rudder"} <= names


def test_callback_installed_and_restored(cfg):
    calls = []

    def sentinel(m, d):
        calls.append(d)

    other = mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>")
    od = mujoco.MjData(other)
    mujoco.set_mjcb_control(sentinel)
    try:
        with Plant(cfg) as plant:
            assert mujoco.get_mjcb_control() is not sentinel
            # another model stepped meanwhile is passed on to the previous callback untouched
            mujoco.mj_step(other, od)
            assert calls and calls[-1] is od
            plant.step(0.1, 5)
            assert all(c is od for c in calls)
        assert mujoco.get_mjcb_control() is sentinel
        with pytest.raises(RuntimeError, match="boom"):
            with Plant(cfg):
                raise RuntimeError("boom")
        assert mujoco.get_mjcb_control() is sentinel
    finally:
        mujoco.set_mjcb_control(None)


def test_second_concurrent_plant_is_served_and_one_plant_enters_once(cfg):
    """Several plants share MuJoCo's global callback (tests/test_plant_multi.py has the
    physics); one plant cannot be entered twice; plants can be built while others are
    active (the hull is compiled once per process and copied)."""
    second = Plant(cfg)
    with Plant(cfg) as first:
        with second:
            third = Plant(cfg)              # no compile needed while plants are active
            with third:
                first.step(0.1, 5)
                second.step(0.1, 5)
                third.step(0.1, 5)
                assert first.measurement().r == second.measurement().r == third.measurement().r
            with pytest.raises(PlantBusyError, match="already active"):
                with second:
                    pass
            second.step(0.0)                # the refusal left it active
        with pytest.raises(PlantBusyError, match="not active"):
            second.step(0.0)
        first.step(0.0)
    assert mujoco.get_mjcb_control() is None
    with Plant(cfg) as p:  # free again afterwards
        p.step(0.0)


def test_step_outside_with_block_is_refused(cfg):
    p = Plant(cfg)
    with pytest.raises(PlantBusyError, match="not active"):
        p.step(0.0)


@pytest.mark.parametrize("kwargs, field", [
    ({"physics_dt_s": 0.0}, "physics_dt_s"),
    ({"rudder_limit_rad": 2.0}, "rudder_limit_rad"),
    ({"rudder_rate_rad_s": -1.0}, "rudder_rate_rad_s"),
    ({"start_depth_m": 25.0}, "start_depth_m"),
    ({"seabed_depth_m": 0.5}, "seabed_depth_m"),
    ({"integrator": "implicit"}, "integrator"),
    ({"speed_m_s": 3.0}, "speed_m_s"),
    ({"roll_pitch_damping_ratio": 0.0}, "roll_pitch_damping_ratio"),
])
def test_bad_plant_config_is_one_line(kwargs, field):
    with pytest.raises(ConfigError) as exc:
        PlantConfig(printed_model(), **kwargs)
    msg = str(exc.value)
    assert msg.startswith(field) and "\n" not in msg and "expected" in msg


@pytest.mark.parametrize("kwargs, field", [
    ({"frequencies_rad_s": (0.5, -1.0), "gains": (1.0, 1.0)}, "wave.frequencies_rad_s[1]"),
    ({"frequencies_rad_s": (0.5,), "gains": (1.0, 2.0)}, "wave.gains"),
    ({"frequencies_rad_s": (0.5,), "gains": (1.0,), "phases_rad": (0.0, 1.0)}, "wave.phases_rad"),
    ({"encounter": "sometimes"}, "wave.encounter"),
])
def test_bad_wave_config_is_one_line(kwargs, field):
    with pytest.raises(ConfigError) as exc:
        WaveConfig(**kwargs)
    msg = str(exc.value)
    assert msg.startswith(field) and "\n" not in msg


def test_frames_heading_east_moves_east():
    """psi0 = 90 deg (east): x north, y east, z depth; psi, r positive to starboard; raw gyro FLU."""
    with Plant(PlantConfig(coefficient_model(), psi0_rad=math.pi / 2, start_depth_m=7.0)) as plant:
        plant.step(0.0, 2500)
        m = plant.measurement()
        assert m.psi == pytest.approx(math.pi / 2) and m.z == pytest.approx(7.0)
        assert m.y == pytest.approx(20.0, rel=1e-9) and abs(m.x) < 1e-9
        assert m.pos[1] == pytest.approx(-20.0) and m.pos[2] == pytest.approx(-7.0)
        # coefficient model: negative rudder turns to starboard (N'd < 0)
        plant.step(-math.radians(10), 2500)
        m = plant.measurement()
        assert m.r > 0 and m.psi_unwrapped > math.pi / 2
        assert m.gyro[2] == pytest.approx(-m.r)
        assert m.accel[2] == pytest.approx(9.81, abs=1e-6)  # specific force, neutrally buoyant
        # field 2e-5 T north, 4.5e-5 T down; level hull: body z (up) sees -4.5e-5
        assert m.mag[2] == pytest.approx(-4.5e-5) and np.hypot(m.mag[0], m.mag[1]) == pytest.approx(2e-5)


def test_psi_unwrapped_follows_a_full_circle():
    with Plant(PlantConfig(printed_model(), r0_rad_s=0.0)) as plant:
        plant.step(math.radians(35), 250 * 60)
        m = plant.measurement()
        assert m.psi_unwrapped > 2 * math.pi
        assert math.remainder(m.psi_unwrapped - m.psi, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
        assert -math.pi <= m.psi < math.pi


def test_servo_limits_rate_and_lag():
    rate, limit = math.radians(15), math.radians(35)
    with Plant(PlantConfig(printed_model(), rudder_rate_rad_s=rate, rudder_limit_rad=limit)) as plant:
        prev, worst_rate, worst_lag = 0.0, 0.0, 0.0
        for _ in range(750):  # 3 s towards a command beyond the limit
            plant.step(1.0)
            m = plant.measurement()
            worst_rate = max(worst_rate, abs(m.rudder - prev) / plant.dt)
            worst_lag = max(worst_lag, abs(m.rudder - m.rudder_setpoint))
            prev = m.rudder
        assert m.rudder_cmd == pytest.approx(limit)
        assert m.rudder == pytest.approx(limit, abs=1e-6)
        assert worst_rate <= rate * (1 + 1e-6)
        assert worst_lag <= rate * plant.dt * 1.05  # about one physics step of ramp lag


@pytest.mark.parametrize("mdl", [printed_model("signed"), printed_model("squares"),
                                 coefficient_model(reading="signed"), coefficient_model(reading="squares")],
                         ids=["printed-signed", "printed-squares", "coef-signed", "coef-squares"])
def test_accelerations_are_the_models_exactly(mdl):
    """MuJoCo's qacc equals the sway-yaw model's (v', r') at random states, and the hull rows
    of qacc equal the callback's desired accelerations up to the rudder coupling."""
    rng = np.random.default_rng(0)
    gains = (2.0, 3.0) if mdl.name == "printed" else (3000.0, 5000.0)
    cfg = PlantConfig(mdl, wave=WaveConfig((0.6, 1.0), gains, (0.1, 0.2)),
                      current=CurrentConfig(0.3, 0.7))
    with Plant(cfg) as plant:
        for _ in range(20):
            plant.step(rng.uniform(-0.5, 0.5), int(rng.integers(1, 50)))
            m = plant.measurement()
            vdot, rdot = mdl.sway_yaw_acceleration(m.v, m.r, m.rudder, m.wave_d)
            assert m.v_dot == pytest.approx(vdot, abs=1e-9)
            assert m.r_dot == pytest.approx(rdot, abs=1e-7)
            assert m.wave_d == pytest.approx(float(np.dot(gains, plant.wave_state()[:2])), abs=1e-9)


def test_rudder_coupling_into_the_hull_is_negligible():
    """Largest |qacc - qacc_des| on the hull while the servo starts and stops slewing."""
    with Plant(PlantConfig(coefficient_model())) as plant:
        worst_yaw = worst_lin = 0.0
        for k in range(1000):
            plant.step(math.radians(35) * (1 if (k // 200) % 2 == 0 else -1))
            mujoco.mj_forward(plant.model, plant.data)
            err = plant.data.qacc[:6] - plant._hydro.qacc_des[:6]
            worst_yaw = max(worst_yaw, abs(err[5]))
            worst_lin = max(worst_lin, float(np.abs(err[:3]).max()))
    assert worst_yaw < 1e-7 and worst_lin < 1e-10


def test_wave_state_matches_exosystem_and_encounter():
    from odrc.wave_kinematics import encounter_frequency, wave_number
    from odrc.waves import exosystem

    wave = WaveConfig((0.6, 1.0), (1.0, 2.0), (0.3, -0.4), direction_rad=math.pi, encounter="fixed")
    cfg = PlantConfig(printed_model(), wave=wave)
    w = np.array([0.6, 1.0])      # finite depth: k of the seabed depth, 20 m (k h = 0.86, 2.06)
    we = encounter_frequency(w, wave_number(w, cfg.seabed_depth_m), 2.0, math.pi)
    assert np.all(we > w + w**2 * 2.0 / 9.81)   # head sea: a larger Doppler shift than deep water
    with Plant(cfg) as plant:
        assert np.allclose(plant.encounter_frequencies(), we)
        w0 = plant.wave_state()
        plant.step(0.0, 250)
        w1 = plant.wave_state()
    F, H = exosystem(we, np.array([1.0, 2.0]))
    from scipy.linalg import expm
    assert np.allclose(expm(F * 1.0) @ w0, w1, atol=1e-9)


def test_runs_are_deterministic():
    cfg = PlantConfig(coefficient_model(), current=CurrentConfig(0.3, 1.0, speed_std_m_s=0.1, seed=5),
                      wave=WaveConfig((0.6,), (4000.0,), encounter="follow"))
    out = []
    for _ in range(2):
        with Plant(cfg) as plant:
            plant.step(0.2, 500)
            out.append(plant.measurement())
    a, b = out
    assert (a.psi, a.v, a.r, a.x, a.y, a.current_n) == (b.psi, b.v, b.r, b.x, b.y, b.current_n)


@pytest.mark.parametrize("callback", ["python", "compiled"])
def test_reset_gives_the_run_of_a_new_plant_bit_for_bit(callback):
    """A firmware's start-up phase runs on the plant, then Plant.reset() starts the scenario at t = 0."""
    if callback == "compiled":
        pytest.importorskip("numba")
    cfg = PlantConfig(coefficient_model(), current=CurrentConfig(0.3, 1.0, speed_std_m_s=0.1, seed=5),
                      wave=WaveConfig((0.6, 0.3), (4000.0, 2500.0), encounter="follow"), callback=callback)

    def run(plant):
        plant.step(0.2, 300)
        plant.step(-0.1, 200)
        m = plant.measurement()
        return m, plant.data.qpos.tobytes(), plant.data.qvel.tobytes(), plant.data.act.tobytes()

    with Plant(cfg) as plant:
        fresh = run(plant)
    with Plant(cfg) as plant:
        plant.step(0.35, 700)                 # a start-up phase that turns the hull
        assert plant.time > 2.0 and plant.measurement().psi != 0.0
        plant.reset()
        assert plant.time == 0.0
        again = run(plant)
    assert again[1:] == fresh[1:]
    a, b = again[0], fresh[0]
    assert (a.t, a.psi, a.psi_unwrapped, a.v, a.r, a.wave_d, a.current_n, a.current_e, a.rudder) == \
        (b.t, b.psi, b.psi_unwrapped, b.v, b.r, b.wave_d, b.current_n, b.current_e, b.rudder)


def test_reset_outside_with_block_is_refused(cfg):
    plant = Plant(cfg)
    with pytest.raises(PlantBusyError):
        plant.reset()
