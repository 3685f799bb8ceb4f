"""The compiled hydrodynamics callback (odrc.plant.fastpath) against the Python reference.

Same scenarios run with ``PlantConfig.callback = "python"`` and ``"compiled"``; the state
after every physics step (qpos, qvel, act, qacc, qfrc_applied, unwrapped heading, S, d) must
agree to 1e-12 over the first second and 1e-9 over 100 s (in practice they are bit for bit
equal).  Needs numba (test extra): these tests fail, not skip, without it.
"""

from __future__ import annotations

import ctypes
import dataclasses
import math

import mujoco
import numpy as np
import pytest

from conftest import zigzag
from odrc.current import CurrentConfig
from odrc.errors import ConfigError
from odrc.model import HULL_MASS_KG, coefficient_model, printed_model
from odrc.plant import Plant, PlantBusyError, PlantConfig, WaveConfig, fastpath
from odrc.plant.hydro import Hydrodynamics
from odrc.waves import froude_krylov_gains

DEG = math.radians(1.0)
FREQS = (0.6320, 1.0470)
MODELS = {
    "printed-signed": printed_model("signed"),
    "printed-squares": printed_model("squares"),
    "coef-signed": coefficient_model(reading="signed"),
    "coef-squares": coefficient_model(reading="squares"),
}
TURN = {"printed": 1.0, "coef": -1.0}  # sign of the turn a positive rudder gives


def gains(name):
    if name.startswith("printed"):
        return (12.0638, 16.0068)
    return tuple(froude_krylov_gains(np.array(FREQS), np.array([1.0, 0.6]), 5.0, 6.62))


def scenario(name, kind, integrator="rk4"):
    mdl = MODELS[name]
    squares = name.endswith("squares")      # the squares readings escape in big manoeuvres
    big = 5 * DEG if squares else 10 * DEG
    sign = TURN[name.split("-")[0]]
    base = dict(integrator=integrator)
    if kind == "rudder_step":
        return PlantConfig(mdl, **base), lambda m: -big if squares else big
    if kind == "zigzag":
        return PlantConfig(mdl, **base), zigzag(big, sign)
    if kind == "waves_follow_current":
        wave = WaveConfig(FREQS, gains(name), (0.3, 1.2), direction_rad=math.radians(40), encounter="follow")
        cur = CurrentConfig(0.4, 1.0, speed_std_m_s=0.1, direction_std_rad=0.3, time_constant_s=20.0, seed=7)
        return PlantConfig(mdl, wave=wave, current=cur, **base), \
            (lambda m: -2 * DEG) if squares else zigzag(big, sign)
    if kind == "waves_fixed":
        wave = WaveConfig(FREQS, gains(name), (0.3, 1.2), direction_rad=math.pi, encounter="fixed")
        return PlantConfig(mdl, wave=wave, **base), lambda m: 0.0
    raise ValueError(kind)


def trajectory(cfg, logic, t_end, per_control=10):
    """State after every physics step (rows), with the 25 Hz command from ``logic``."""
    rows = []
    with Plant(cfg) as plant:
        hy, d = plant._hydro, plant.data
        n_control = int(round(t_end / (plant.dt * per_control)))
        state = lambda: np.concatenate([d.qpos, d.qvel, d.act, d.qacc, d.qfrc_applied,  # noqa: E731
                                        [d.time, plant._psi_unwrapped, hy.S, hy.d]])
        for k in range(n_control):
            cmd = logic(plant.measurement())
            if k % 2:   # several physics steps per call: compared at the end of the call
                plant.step(cmd, per_control)
                rows.append(state())
            else:       # one per call: compared after every physics step
                for _ in range(per_control):
                    plant.step(cmd)
                    rows.append(state())
        m = plant.measurement()
        rows.append(np.concatenate([[m.psi_unwrapped, m.v, m.r, m.v_dot, m.r_dot, m.wave_d, m.x, m.y],
                                    plant.wave_phases(), plant.wave_state()]))
    return rows


def compare(cfg, logic_factory, t_end):
    ref = trajectory(dataclasses.replace(cfg, callback="python"), logic_factory(), t_end)
    fast = trajectory(dataclasses.replace(cfg, callback="compiled"), logic_factory(), t_end)
    assert len(ref) == len(fast)
    n_first = int(round(1.0 / cfg.physics_dt_s))
    err = np.array([float(np.max(np.abs(a - b) / np.maximum(1.0, np.abs(a)))) for a, b in zip(ref, fast)])
    assert err[:n_first].max() <= 1e-12, err[:n_first].max()
    assert err.max() <= 1e-9, (int(err.argmax()), err.max())
    return ref, err


def test_numba_is_installed_for_these_tests():
    assert fastpath.available(), "numba is needed by tests/test_plant_fastpath.py (test extra `fast`)"


def test_callback_selection_and_config():
    mdl = printed_model()
    assert type(Plant(PlantConfig(mdl, callback="python"))._hydro) is Hydrodynamics
    assert type(Plant(PlantConfig(mdl, callback="compiled"))._hydro) is fastpath.CompiledHydrodynamics
    assert type(Plant(PlantConfig(mdl))._hydro) is fastpath.CompiledHydrodynamics   # auto, numba present
    with pytest.raises(ConfigError, match="^callback"):
        PlantConfig(mdl, callback="cython")


def test_without_numba_auto_is_python_and_compiled_raises(monkeypatch):
    monkeypatch.setattr(fastpath, "_NUMBA_ERROR", "ModuleNotFoundError: No module named 'numba'")
    mdl = printed_model()
    assert type(Plant(PlantConfig(mdl))._hydro) is Hydrodynamics
    with pytest.raises(fastpath.FastPathUnavailable, match="needs numba"):
        Plant(PlantConfig(mdl, callback="compiled"))


CASES = [(name, kind) for name in MODELS for kind in ("rudder_step", "zigzag", "waves_follow_current")
         if not (kind == "zigzag" and name.endswith("squares"))] + [("coef-signed", "waves_fixed")]


@pytest.mark.parametrize("name, kind", CASES, ids=[f"{n}-{k}" for n, k in CASES])
def test_compiled_equals_python_100s(name, kind):
    cfg, _ = scenario(name, kind)
    ref, _ = compare(cfg, lambda: scenario(name, kind)[1], 100.0)
    r = np.array([row[8 + 5] for row in ref[:-1]])  # yaw rate qvel[5]: something happened
    assert np.max(np.abs(r)) > 1e-3


@pytest.mark.parametrize("name", ["printed-signed", "coef-signed"])
def test_compiled_equals_python_euler(name):
    cfg, _ = scenario(name, "waves_follow_current", integrator="euler")
    compare(cfg, lambda: scenario(name, "waves_follow_current", integrator="euler")[1], 30.0)


def test_compiled_equals_python_on_the_seabed():
    """Contact on top of the prescribed motion: a heavy hull dropped onto the seabed."""
    cfg = PlantConfig(printed_model(), seabed_depth_m=20.0, start_depth_m=20.0 - 0.6 - 1.0,
                      net_buoyancy_n=-0.05 * HULL_MASS_KG * 9.81)
    compare(cfg, lambda: (lambda m: 5 * DEG), 20.0)


def test_one_evaluation_equals_python_at_random_states():
    """Both callbacks on the same data and state, stage by stage: qfrc_applied, qacc_des, d, proj."""
    rng = np.random.default_rng(1)
    name = "coef-signed"
    cfg, _ = scenario(name, "waves_follow_current")
    with Plant(cfg) as plant:
        hy, m, d = plant._hydro, plant.model, plant.data
        assert hy.compiled_active and mujoco.get_mjcb_control() is hy._cfunc.ctypes
        for _ in range(30):
            plant.step(rng.uniform(-0.3, 0.3), int(rng.integers(1, 40)))
            d.qvel[:6] += rng.normal(0.0, [0.3, 0.3, 0.05, 0.02, 0.02, 0.1])
            hy.S, hy.sn, hy.se = rng.normal(0.0, 10.0), rng.normal(), rng.normal()
            for stage in (None, 0, 1, 2):
                out = []
                for cb in (hy.python_callback, hy._cfunc.ctypes):
                    hy.stage, hy.proj = stage, [0.1, -0.2, 0.3, 0.0]
                    hy.t_k = d.time if stage == 0 else d.time - 0.001   # the loop sets t_k at stage 0
                    mujoco.set_mjcb_control(cb)
                    mujoco.mj_forward(m, d)
                    out.append(np.concatenate([d.qfrc_applied, hy.qacc_des, [hy.d, hy.S], hy.proj,
                                               [-1 if hy.stage is None else hy.stage]]))
                a, b = out
                assert np.max(np.abs(a - b) / np.maximum(1.0, np.abs(a))) <= 1e-12, (stage, a - b)
            mujoco.set_mjcb_control(hy._cfunc.ctypes)
            hy.stage, hy.sn, hy.se = None, 0.0, 0.0


def test_installed_restored_and_busy_semantics():
    cfg = PlantConfig(coefficient_model(), callback="compiled")
    assert mujoco.get_mjcb_control() is None
    second = Plant(cfg)
    with Plant(cfg) as plant:
        hy = plant._hydro
        assert hy.compiled_active and fastpath._SLOT[fastpath._SL_DATA] == plant.data._address
        with pytest.raises(PlantBusyError, match="another odrc plant"):
            with second:
                pass
        assert fastpath._SLOT[fastpath._SL_DATA] == plant.data._address   # untouched by the refusal
        plant.step(0.2, 250)
        assert plant.measurement().r != 0.0
    assert mujoco.get_mjcb_control() is None and not fastpath._SLOT.any()
    with pytest.raises(RuntimeError, match="boom"):
        with Plant(cfg):
            raise RuntimeError("boom")
    assert mujoco.get_mjcb_control() is None and not fastpath._SLOT.any()


def test_python_previous_callback_falls_back_to_python():
    """A Python callback installed before: C cannot call it with its MjData, so the plant runs
    the Python callback for that block, passing other data to it, with the same physics."""
    calls = []

    def sentinel(m, d):
        calls.append(d)

    other = mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>")
    od = mujoco.MjData(other)
    cfg = PlantConfig(coefficient_model(), wave=WaveConfig((0.6,), (4000.0,), encounter="follow"),
                      callback="compiled")
    with Plant(dataclasses.replace(cfg, callback="python")) as p:
        p.step(0.2, 300)
        ref = p.measurement()
    mujoco.set_mjcb_control(sentinel)
    try:
        with Plant(cfg) as plant:
            assert not plant._hydro.compiled_active
            assert mujoco.get_mjcb_control() is plant._hydro.python_callback
            mujoco.mj_step(other, od)
            assert calls and all(c is od for c in calls)
            plant.step(0.2, 300)
            got = plant.measurement()
            assert all(c is od for c in calls)
        assert mujoco.get_mjcb_control() is sentinel
    finally:
        mujoco.set_mjcb_control(None)
    assert (got.psi, got.v, got.r, got.wave_d) == (ref.psi, ref.v, ref.r, ref.wave_d)


def test_c_previous_callback_gets_the_other_data():
    """A C (ctypes) callback installed before is called from C for any other MjData."""
    seen = []
    proto = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)
    c_prev = proto(lambda m, d: seen.append(d))
    other = mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>")
    od = mujoco.MjData(other)
    mujoco.set_mjcb_control(c_prev)
    try:
        with Plant(PlantConfig(printed_model(), callback="compiled")) as plant:
            assert plant._hydro.compiled_active
            plant.step(0.1, 10)
            assert not seen
            mujoco.mj_step(other, od)
            assert seen and set(seen) == {od._address}
        assert mujoco.get_mjcb_control() is c_prev
    finally:
        mujoco.set_mjcb_control(None)
