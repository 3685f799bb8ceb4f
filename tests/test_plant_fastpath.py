"""The compiled hydrodynamics callback (odrc.plant.fastpath) against the Python reference.

Same scenarios run with ``PlantConfig.callback = "python"`` and ``"compiled"``; the state
after every physics step (qpos, qvel, act, qacc, qfrc_applied, unwrapped heading, S, d) must
agree bit for bit over 100 s.  Both run the same source, odrc.plant.kernel: these tests check
that numba compiles it to the same bits, and the kernel's clock against MuJoCo's.  Needs
numba (test extra): these tests fail, not skip, without it.
"""

from __future__ import annotations

import ctypes
import dataclasses
import math
import warnings

import mujoco
import numpy as np
import pytest

from conftest import zigzag
from odrc.current import CurrentConfig
from odrc.errors import ConfigError, SimulationError
from odrc.model import HULL_MASS_KG, coefficient_model, printed_model
from odrc.plant import Plant, PlantBusyError, PlantConfig, WaveConfig, fastpath, kernel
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
    if kind == "waves_strip":
        wave = WaveConfig(FREQS, (0.0, 0.0), (0.3, 1.2), direction_rad=math.radians(40), encounter="follow",
                          amplitudes_m=(1.0, 0.6), load="strip")
        cur = CurrentConfig(0.4, 1.0, speed_std_m_s=0.1, direction_std_rad=0.3, time_constant_s=20.0, seed=7)
        return PlantConfig(mdl, wave=wave, current=cur, **base), zigzag(big, sign)
    if kind == "dof6_zigzag":
        return PlantConfig(mdl, dof=6, **base), zigzag(big, sign)
    if kind == "dof6_strip":
        wave = WaveConfig(FREQS, (0.0, 0.0), (0.3, 1.2), direction_rad=math.radians(70), encounter="follow",
                          amplitudes_m=(1.5, 1.0), load="strip")
        cur = CurrentConfig(0.4, 1.0, speed_std_m_s=0.1, direction_std_rad=0.3, time_constant_s=20.0, seed=7)
        return PlantConfig(mdl, dof=6, wave=wave, current=cur, **base), zigzag(big, sign)
    if kind == "dof6_disturbance":
        wave = WaveConfig(FREQS, gains(name), (0.3, 1.2), direction_rad=math.radians(40), encounter="follow")
        return PlantConfig(mdl, dof=6, wave=wave, **base), lambda m: -2 * DEG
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
                                        [d.time, hy.state[kernel.PSI_U], *plant.water_displacement(), hy.d]])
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
    # the same kernel source, compiled or not: bit for bit (the bits, so -0.0 == 0.0 is not enough)
    differ = [i for i, (a, b) in enumerate(zip(ref, fast)) if a.tobytes() != b.tobytes()]
    assert not differ, (differ[0], ref[differ[0]] - fast[differ[0]])
    return ref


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
    with warnings.catch_warnings():
        warnings.simplefilter("error")     # numba is optional: no warning for its absence
        assert type(Plant(PlantConfig(mdl))._hydro) is Hydrodynamics
    with pytest.raises(fastpath.FastPathUnavailable, match="needs numba"):
        Plant(PlantConfig(mdl, callback="compiled"))


def test_auto_falls_back_to_python_with_one_warning_line(monkeypatch, tmp_path):
    """numba present, but the compiled callback cannot be set up (no libmujoco next to the
    bindings, as in a broken install): "auto" warns once and runs the Python callback."""
    monkeypatch.setattr(fastpath, "_compiled", None)            # not built yet in this process
    monkeypatch.setattr(mujoco, "__file__", str(tmp_path / "__init__.py"))
    cfg = PlantConfig(coefficient_model(), wave=WaveConfig((0.6,), (4000.0,), encounter="follow"))
    with pytest.warns(RuntimeWarning) as record:
        plant = Plant(cfg)
    assert len(record) == 1
    msg = str(record[0].message)
    assert "\n" not in msg and "using the Python one" in msg and "no libmujoco" in msg
    assert type(plant._hydro) is Hydrodynamics and fastpath._compiled is None
    with plant:
        assert mujoco.get_mjcb_control() is plant._hydro.callback
        plant.step(0.2, 300)
        got = plant.measurement()
    with pytest.raises(fastpath.FastPathUnavailable, match="no libmujoco"):
        Plant(dataclasses.replace(cfg, callback="compiled"))
    monkeypatch.undo()
    with Plant(dataclasses.replace(cfg, callback="compiled")) as p:   # and it builds once it can
        assert p._hydro.compiled_active
        p.step(0.2, 300)
        assert p.measurement().r == got.r and p.measurement().wave_d == got.wave_d


CASES = [(name, kind) for name in MODELS for kind in ("rudder_step", "zigzag", "waves_follow_current")
         if not (kind == "zigzag" and name.endswith("squares"))] + [("coef-signed", "waves_fixed"),
                                                                    ("coef-signed", "waves_strip"),
                                                                    ("coef-signed", "dof6_zigzag"),
                                                                    ("coef-signed", "dof6_strip"),
                                                                    ("coef-squares", "dof6_disturbance")]


@pytest.mark.parametrize("name, kind", CASES, ids=[f"{n}-{k}" for n, k in CASES])
def test_compiled_equals_python_100s(name, kind):
    cfg, _ = scenario(name, kind)
    ref = compare(cfg, lambda: scenario(name, kind)[1], 100.0)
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


@pytest.mark.parametrize("kind", ["waves_follow_current", "dof6_strip"])
def test_one_evaluation_equals_python_at_random_states(kind):
    """Both callbacks on the same data and the same random state, stage by stage:
    qfrc_applied, qacc_des, the servo's ctrl and every state entry (dof 6: at random
    attitudes and depths too)."""
    rng = np.random.default_rng(1)
    name = "coef-signed"
    cfg, _ = scenario(name, kind)
    with Plant(cfg) as plant:
        hy, m, d = plant._hydro, plant.model, plant.data
        assert hy.compiled_active and mujoco.get_mjcb_control() is hy._cfunc.ctypes
        for _ in range(30):
            plant.step(rng.uniform(-0.3, 0.3), int(rng.integers(1, 40)))
            d.qvel[:6] += rng.normal(0.0, [0.3, 0.3, 0.05, 0.02, 0.02, 0.1])
            if cfg.dof == 6:
                quat = d.qpos[3:7] + rng.normal(0.0, 0.2, 4)
                d.qpos[3:7] = quat / np.linalg.norm(quat)
                d.qpos[2] = -rng.uniform(0.5, 19.5)
            saved = hy._buf.copy()
            hy.set_currents(rng.normal(0.0, 0.5, 6).tolist())
            for stage in (None, 0, 1, 2, 3):
                st = hy.state
                st[kernel.IN], st[kernel.IE] = rng.normal(0.0, 10.0, 2)
                st[kernel.SN], st[kernel.SE] = rng.normal(), rng.normal()
                st[kernel.T_K] = d.time + rng.uniform(-1.0, 1.0)
                st[kernel.CMD], st[kernel.PENDING] = rng.uniform(-0.5, 0.5), float(rng.integers(0, 2))
                st[kernel.K], st[kernel.NCUR] = float(rng.integers(0, 3)), 3.0
                st[kernel.STAGE] = -1.0 if stage is None else stage
                before = hy._buf.copy()
                out = []
                for cb in (hy.python_callback, hy._cfunc.ctypes):
                    hy._buf[:] = before
                    mujoco.set_mjcb_control(cb)
                    mujoco.mj_forward(m, d)
                    out.append(np.concatenate([d.qfrc_applied, d.ctrl, hy._buf[:kernel.NSTATE + 7]]))
                a, b = out
                assert np.array_equal(a, b), (stage, a - b)
                assert a[8 + kernel.STAGE] == (-1 if stage is None else (stage + 1) % 4)
            mujoco.set_mjcb_control(hy._cfunc.ctypes)
            hy._buf[:] = saved


@pytest.mark.parametrize("integrator, dt, t0", [("rk4", 0.004, 0.0), ("rk4", 0.0037, 12345.678901),
                                                ("euler", 0.0037, 987.654321), ("rk4", 0.01, 3.0e6 + 1 / 3)])
def test_kernel_stage_time_is_mujocos_bit_for_bit(integrator, dt, t0):
    """kernel.stage_time (t_k + c_i h) against the d.time MuJoCo sets at every evaluation of
    every stage, from start times whose sums round: the compiled callback never reads mjData.time."""
    cfg = PlantConfig(printed_model(), integrator=integrator, physics_dt_s=dt,
                      wave=WaveConfig((0.6,), (5.0,), encounter="follow"), callback="python")
    seen = []
    with Plant(cfg) as plant:
        hy, d = plant._hydro, plant.data
        d.time = hy.t_k = t0
        pa = hy.params.tolist()
        inner = hy.callback

        def spy(m, dd):
            stage = int(hy.state[kernel.STAGE])
            seen.append((stage, dd.time, kernel.stage_time(pa, hy.state, stage)))
            inner(m, dd)

        mujoco.set_mjcb_control(spy)
        for k in range(200):
            plant.step(0.1, 1 + k % 7)
            plant.measurement()
        assert hy.t_k == d.time
    stages = {s for s, _, _ in seen}
    assert stages == ({-1, 0, 1, 2, 3} if integrator == "rk4" else {-1, 0})
    mujoco_t, kernel_t = np.array([t for _, t, _ in seen]), np.array([t for _, _, t in seen])
    assert np.array_equal(mujoco_t, kernel_t), np.flatnonzero(mujoco_t != kernel_t)[:5]


def test_a_kernel_clock_apart_from_mujocos_fails_loudly():
    """The plant checks the kernel's clock against mjData.time after every step call."""
    with Plant(PlantConfig(printed_model(), callback="compiled")) as plant:
        plant.step(0.1, 10)
        plant._hydro.t_k = plant.time + 1e-9
        with pytest.raises(SimulationError, match="kernel's time .* differs from mjData.time"):
            plant.step(0.1, 10)


def table_is_empty():
    return not fastpath._SLOTS.any() and fastpath._HEAD[fastpath._HD_USED] == 0


def test_installed_restored_and_busy_semantics():
    cfg = PlantConfig(coefficient_model(), callback="compiled")
    assert mujoco.get_mjcb_control() is None
    second = Plant(cfg)
    with Plant(cfg) as plant:
        hy = plant._hydro
        assert hy.compiled_active and fastpath._SLOTS[hy.slot, fastpath._SL_DATA] == plant.data._address
        with second:    # a second plant takes a slot of its own; the first one's is untouched
            h2 = second._hydro
            assert h2.compiled_active and h2.slot != hy.slot
            assert fastpath._SLOTS[h2.slot, fastpath._SL_DATA] == second.data._address
            assert mujoco.get_mjcb_control() is hy._cfunc.ctypes
            with pytest.raises(PlantBusyError, match="already active"):
                with second:
                    pass
            assert fastpath._SLOTS[h2.slot, fastpath._SL_DATA] == second.data._address   # untouched by the refusal
        assert h2.slot == -1 and not fastpath._SLOTS[1:].any() and fastpath._HEAD[fastpath._HD_USED] == 1
        assert fastpath._SLOTS[hy.slot, fastpath._SL_DATA] == plant.data._address
        plant.step(0.2, 250)
        assert plant.measurement().r != 0.0
    assert mujoco.get_mjcb_control() is None and table_is_empty()
    with pytest.raises(RuntimeError, match="boom"):
        with Plant(cfg):
            raise RuntimeError("boom")
    assert mujoco.get_mjcb_control() is None and table_is_empty()


def test_the_table_is_full_at_its_capacity():
    """More compiled plants than the table's slots: a one-line PlantBusyError naming the limit.
    The first CAPACITY - 2 slots hold addresses no MjData has, so the callback scans a full
    table; the plants already active are unharmed."""
    cfg = PlantConfig(coefficient_model(), callback="compiled")
    with Plant(cfg) as p:
        p.step(0.2, 10)
        ref = p.measurement()
    plants = [Plant(cfg) for _ in range(3)]
    n = fastpath.CAPACITY - 2
    fastpath._SLOTS[:n, fastpath._SL_DATA] = np.arange(1, n + 1)
    fastpath._HEAD[fastpath._HD_USED] = n
    try:
        with plants[0], plants[1]:
            assert {plants[0]._hydro.slot, plants[1]._hydro.slot} == {n, n + 1}
            with pytest.raises(PlantBusyError, match=f"^{fastpath.CAPACITY} compiled odrc plants are active") as exc:
                with plants[2]:
                    pass
            assert "\n" not in str(exc.value) and "fastpath.CAPACITY" in str(exc.value)
            assert mujoco.get_mjcb_control() is plants[0]._hydro._cfunc.ctypes
            plants[0].step(0.2, 10)
            plants[1].step(0.2, 10)
            got = [p.measurement() for p in plants[:2]]
            assert got[0].r == got[1].r == ref.r and got[0].psi == got[1].psi == ref.psi
    finally:
        fastpath._SLOTS[:n] = 0
        fastpath._HEAD[fastpath._HD_USED] = 0
    assert mujoco.get_mjcb_control() is None and table_is_empty()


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


@pytest.mark.parametrize("callback", ["compiled", "python"])
def test_c_previous_callback_gets_the_other_data(callback):
    """A C (ctypes) callback installed before gets any other MjData: called from C by the
    compiled callback, through ctypes by a Python plant alone."""
    seen = []
    proto = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)
    c_prev = proto(lambda m, d: seen.append(d))
    other = mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>")
    od = mujoco.MjData(other)
    mujoco.set_mjcb_control(c_prev)
    try:
        with Plant(PlantConfig(printed_model(), callback=callback)) as plant:
            if callback == "compiled":
                assert plant._hydro.compiled_active
            else:
                assert mujoco.get_mjcb_control() is plant._hydro.callback
            plant.step(0.1, 10)
            assert not seen
            mujoco.mj_step(other, od)
            assert seen and set(seen) == {od._address}
        assert mujoco.get_mjcb_control() is c_prev
    finally:
        mujoco.set_mjcb_control(None)
