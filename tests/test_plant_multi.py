"""Several plants in one process: MuJoCo's global control callback dispatches by MjData.

Four plants of different configs (heading, model, rudder programme, waves, current, 6 DOF,
strip-theory load, timestep and integrator) are active at once and stepped interleaved,
physics step by physics step, or each from a thread of its own; every state after every
step call and every measurement must be bit for bit those of the four plants run alone, one
after the other.  With the compiled callback (odrc.plant.fastpath's table of slots), the
Python one (hydro's dispatcher), and a mix of both.  Also: the foreign callback installed
before the first plant is restored after the last one and gets the calls of other MjData
meanwhile; plants enter and leave while another thread steps; the hull compiled once and
copied runs as a freshly compiled one.  Real MuJoCo, no mocks.
"""

from __future__ import annotations

import ctypes
import dataclasses
import math
import threading
from typing import Callable, Iterator

import mujoco
import numpy as np
import pytest

from conftest import zigzag
from odrc.current import CurrentConfig
from odrc.model import coefficient_model, printed_model
from odrc.plant import Plant, PlantBusyError, PlantConfig, WaveConfig, fastpath, hydro, kernel, plant as plant_mod

import numba  # noqa: E402,F401  (the test extra installs it: a missing numba fails, never skips)

DEG = math.radians(1.0)
FREQS = (0.6320, 1.0470)
N_CONTROL = 400          # control steps of 10 physics steps: 16 s at dt = 4 ms
EMPTY_XML = "<mujoco><worldbody/></mujoco>"


@dataclasses.dataclass(frozen=True)
class Spec:
    """A plant config, its rudder programme (control step k, measurement -> command) and
    which control steps it takes as 10 single physics steps (k % 3 == phase)."""

    name: str
    config: PlantConfig
    rudder: Callable
    phase: int


def specs() -> list[Spec]:
    """Four different plants (new programmes each call: zigzag keeps a state)."""
    wave_follow = WaveConfig(FREQS, (3000.0, 5000.0), (0.3, 1.2), direction_rad=math.radians(40),
                             encounter="follow")
    current = CurrentConfig(0.4, 1.0, speed_std_m_s=0.1, direction_std_rad=0.3, time_constant_s=20.0, seed=7)
    strip = WaveConfig(FREQS, (0.0, 0.0), (0.3, 1.2), direction_rad=math.radians(70), encounter="follow",
                       amplitudes_m=(1.5, 1.0), load="strip", strips=8)
    fixed = WaveConfig(FREQS, (12.0638, 16.0068), (0.1, 0.2), direction_rad=math.pi, encounter="fixed")
    zz = zigzag(10 * DEG, -1.0)
    return [
        Spec("coef-waves-current-zigzag",
             PlantConfig(coefficient_model(), psi0_rad=0.3, wave=wave_follow, current=current),
             lambda k, m: zz(m), 0),
        Spec("printed-fixed-sea-sine",
             PlantConfig(printed_model(), psi0_rad=-1.2, wave=fixed),
             lambda k, m: 15 * DEG * math.sin(0.05 * k), 1),
        Spec("coef-6dof-strip-steps",
             PlantConfig(coefficient_model(), psi0_rad=2.5, dof=6, wave=strip, current=CurrentConfig(0.3, 0.5)),
             lambda k, m: (-5 * DEG if (k // 100) % 2 == 0 else 8 * DEG), 2),
        Spec("coef-euler-5ms-calm",
             PlantConfig(coefficient_model(reading="squares"), psi0_rad=-3.0, integrator="euler",
                         physics_dt_s=0.005, r0_rad_s=0.01),
             lambda k, m: 3 * DEG * (1 if k < 150 else -1), 0),
    ]


def with_callbacks(callbacks: tuple[str, ...]) -> list[Spec]:
    return [dataclasses.replace(s, config=dataclasses.replace(s.config, callback=cb))
            for s, cb in zip(specs(), callbacks)]


def state(plant: Plant) -> bytes:
    d, hy = plant.data, plant._hydro
    return np.concatenate([d.qpos, d.qvel, d.act, d.qacc, d.qfrc_applied, d.ctrl,
                           [d.time, hy.state[kernel.PSI_U], hy.d, *plant.water_displacement()]]).tobytes()


def measured(plant: Plant) -> bytes:
    m = plant.measurement()
    values = [getattr(m, f.name) for f in dataclasses.fields(m)]
    return np.concatenate([np.atleast_1d(np.asarray(v, dtype=float)) for v in values]).tobytes()


def programme(plant: Plant, spec: Spec, trace: list[bytes]) -> Iterator[None]:
    """The plant's run, one step call per ``next``: the trace gets the state after every call
    and the measurement at every control step."""
    for k in range(N_CONTROL):
        trace.append(measured(plant))
        cmd = spec.rudder(k, plant.measurement())
        if k % 3 == spec.phase:
            for _ in range(10):
                plant.step(cmd)
                trace.append(state(plant))
                yield
        else:
            plant.step(cmd, 10)
            trace.append(state(plant))
            yield
    trace.append(measured(plant) + plant.wave_state().tobytes())


def alone(spec: Spec) -> list[bytes]:
    trace: list[bytes] = []
    with Plant(spec.config) as plant:
        for _ in programme(plant, spec, trace):
            pass
    return trace


def assert_same(got: list[list[bytes]], ref: list[list[bytes]], specs_: list[Spec]) -> None:
    for g, r, s in zip(got, ref, specs_):
        assert len(g) == len(r), s.name
        differ = [i for i, (a, b) in enumerate(zip(g, r)) if a != b]
        assert not differ, f"{s.name}: {len(differ)} of {len(r)} records differ, the first at {differ[0]}"


MODES = {"compiled": ("compiled",) * 4, "python": ("python",) * 4,
         "mixed": ("compiled", "python", "compiled", "python")}


@pytest.fixture(scope="module")
def references() -> dict[str, list[list[bytes]]]:
    """Each mode's four plants run alone, one after the other (lazily, once per module)."""
    cache: dict[str, list[list[bytes]]] = {}

    def get(mode: str) -> list[list[bytes]]:
        if mode not in cache:
            cache[mode] = [alone(s) for s in with_callbacks(MODES[mode])]
        return cache[mode]
    return get


@pytest.mark.parametrize("mode", list(MODES))
def test_four_plants_interleaved_equal_four_separate_runs(mode, references):
    sp = with_callbacks(MODES[mode])
    plants = [Plant(s.config) for s in sp]
    traces: list[list[bytes]] = [[] for _ in sp]
    assert mujoco.get_mjcb_control() is None
    with plants[0], plants[1], plants[2], plants[3]:
        expected = hydro.dispatch if "python" in MODES[mode] else plants[0]._hydro.compiled_callback()
        assert mujoco.get_mjcb_control() is expected and hydro.active_plants() == 4
        if mode == "compiled":
            assert all(p._hydro.compiled_active for p in plants)
            assert len({p._hydro.slot for p in plants}) == 4
        runs = [programme(p, s, t) for p, s, t in zip(plants, sp, traces)]
        while runs:         # round robin, one step call of each plant at a time
            for r in list(runs):
                if next(r, StopIteration) is StopIteration:
                    runs.remove(r)
    assert mujoco.get_mjcb_control() is None and hydro.active_plants() == 0
    assert not fastpath._SLOTS.any() and fastpath._HEAD[fastpath._HD_USED] == 0
    ref = references(mode)
    assert_same(traces, ref, sp)
    # and the runs did something different from one another
    finals = {t[-1] for t in traces}
    assert len(finals) == 4
    if mode != "compiled":   # the Python and the compiled callback agree to the bit
        assert_same(traces, references("compiled"), sp)


@pytest.mark.parametrize("mode", ["compiled", "mixed"])
def test_four_plants_in_four_threads_equal_four_separate_runs(mode, references):
    """One thread per plant, all stepping at once: the compiled callback runs without the GIL
    (in parallel); with a Python plant among them the dispatcher serves all four."""
    sp = with_callbacks(MODES[mode])
    plants = [Plant(s.config) for s in sp]
    traces: list[list[bytes]] = [[] for _ in sp]
    errors: list[BaseException] = []
    start = threading.Barrier(len(sp))

    def run(i: int) -> None:
        try:
            start.wait()
            for _ in programme(plants[i], sp[i], traces[i]):
                pass
        except BaseException as exc:   # noqa: BLE001 - reported by the main thread
            errors.append(exc)

    with plants[0], plants[1], plants[2], plants[3]:
        threads = [threading.Thread(target=run, args=(i,)) for i in range(len(sp))]
        for t in threads:
            t.start()
        for t in threads:
            t.join(timeout=300)
        assert not any(t.is_alive() for t in threads)
    assert not errors, errors
    assert mujoco.get_mjcb_control() is None
    assert_same(traces, references(mode), sp)


def test_plants_enter_and_leave_while_another_thread_steps(references):
    """A compiled plant stepped by one thread while the main thread enters and leaves others,
    compiled and Python, so that the installed callback switches between the C callback and
    the dispatcher under the stepping thread: every run still equals its run alone."""
    sp = with_callbacks(MODES["mixed"])
    ref = references("mixed")
    stepper = Plant(sp[0].config)
    trace: list[bytes] = []
    errors: list[BaseException] = []
    done = threading.Event()

    churns = threading.Semaphore(0)     # entries and exits of the main thread so far

    def run() -> None:
        try:
            for i, _ in enumerate(programme(stepper, sp[0], trace)):
                if i % 150 == 0:     # runs freely in between, so that switches hit its mj_step
                    churns.acquire(timeout=60)
        except BaseException as exc:   # noqa: BLE001
            errors.append(exc)
        finally:
            done.set()

    seen = []
    with stepper:
        thread = threading.Thread(target=run)
        thread.start()
        rounds = 0
        try:
            while not done.is_set() or rounds < 2:
                for s, r in zip(sp[1:], ref[1:]):
                    with Plant(s.config) as other:      # built and entered while the thread steps
                        seen.append(mujoco.get_mjcb_control())
                        got: list[bytes] = []
                        for i, _ in enumerate(programme(other, s, got)):
                            if i == 40:
                                break
                        assert got == r[:len(got)], s.name
                    churns.release()
                rounds += 1
        finally:
            churns.release(10_000)      # never leave the thread waiting, even on a failure here
            thread.join(timeout=300)
    assert not thread.is_alive()
    assert not errors, errors
    assert trace == ref[0]
    assert any(c is hydro.dispatch for c in seen) and any(c is stepper._hydro.compiled_callback() for c in seen)
    assert mujoco.get_mjcb_control() is None and not fastpath._SLOTS.any()


def test_the_compiled_callback_called_from_python_serves_every_plant(references):
    """What a call caught by a switch from a Python callback to the C one does (the bindings'
    trampoline, entered before the switch, calls the new callback object from Python): the C
    pointer takes the bindings' (MjModel, MjData), serves each compiled plant, and passes
    other MjData to the foreign C callback."""
    sp = with_callbacks(MODES["compiled"])
    ref = references("compiled")
    plants = [Plant(s.config) for s in sp[:2]]
    seen = []
    c_prev = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)(lambda m, d: seen.append(d))
    other = mujoco.MjModel.from_xml_string(EMPTY_XML)
    od = mujoco.MjData(other)
    mujoco.set_mjcb_control(c_prev)
    try:
        with plants[0], plants[1]:
            cfunc = mujoco.get_mjcb_control()
            assert cfunc is plants[0]._hydro.compiled_callback()
            mujoco.set_mjcb_control(lambda m, d: cfunc(m, d))     # every call through Python
            traces: list[list[bytes]] = [[], []]
            runs = [programme(p, s, t) for p, s, t in zip(plants, sp, traces)]
            for _ in zip(*runs):
                pass
            for r in runs:
                for _ in r:
                    pass
            mujoco.mj_step(other, od)
            assert seen and set(seen) == {od._address}
        assert mujoco.get_mjcb_control() is c_prev
    finally:
        mujoco.set_mjcb_control(None)
    assert_same(traces, ref[:2], sp[:2])


def test_python_dispatcher_passes_other_data_to_the_foreign_python_callback():
    """A Python callback installed before the first plant: the plants (compiled ones too) are
    served by Python, other MjData go to the foreign callback, and it is back, exactly, after
    plants left in another order than they entered."""
    calls = []

    def sentinel(m, d):
        calls.append(d)

    other = mujoco.MjModel.from_xml_string(EMPTY_XML)
    od = mujoco.MjData(other)
    sp = with_callbacks(MODES["mixed"])
    plants = [Plant(s.config) for s in sp]
    mujoco.set_mjcb_control(sentinel)
    try:
        plants[0].__enter__()
        assert mujoco.get_mjcb_control() is plants[0]._hydro.python_callback   # one plant: its own
        assert not plants[0]._hydro.compiled_active
        plants[1].__enter__()
        plants[2].__enter__()
        assert mujoco.get_mjcb_control() is hydro.dispatch
        plants[0].__exit__(None, None, None)
        plants[3].__enter__()
        for p in plants[1:]:
            p.step(0.1, 20)
        mujoco.mj_step(other, od, 3)
        assert calls and all(c is od for c in calls)
        n = len(calls)
        plants[2].__exit__(None, None, None)
        plants[1].__exit__(None, None, None)
        assert mujoco.get_mjcb_control() is plants[3]._hydro.python_callback
        mujoco.mj_step(other, od)
        plants[3].step(0.1, 20)
        assert len(calls) > n and all(c is od for c in calls)
        plants[3].__exit__(None, None, None)
        assert mujoco.get_mjcb_control() is sentinel and hydro.active_plants() == 0
    finally:
        mujoco.set_mjcb_control(None)


@pytest.mark.parametrize("mode", ["compiled", "mixed"])
def test_other_data_reach_the_foreign_c_callback(mode):
    """A C (ctypes) callback installed before: called for other MjData, from C (all plants
    compiled) or through ctypes from the dispatcher (a Python plant among them); never for
    the plants' data; restored after the last plant."""
    seen = []
    proto = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)
    c_prev = proto(lambda m, d: seen.append(d))
    other = mujoco.MjModel.from_xml_string(EMPTY_XML)
    od = mujoco.MjData(other)
    sp = with_callbacks(MODES[mode])
    plants = [Plant(s.config) for s in sp[:3]]
    mujoco.set_mjcb_control(c_prev)
    try:
        with plants[0], plants[1], plants[2]:
            installed = mujoco.get_mjcb_control()
            assert installed is (hydro.dispatch if mode == "mixed" else plants[0]._hydro.compiled_callback())
            if mode == "compiled":
                assert fastpath._HEAD[fastpath._HD_PREV] == ctypes.cast(c_prev, ctypes.c_void_p).value
            for p in plants:
                p.step(0.1, 10)
            assert not seen
            mujoco.mj_step(other, od)
            assert seen and set(seen) == {od._address}
        assert mujoco.get_mjcb_control() is c_prev and fastpath._HEAD[fastpath._HD_USED] == 0
    finally:
        mujoco.set_mjcb_control(None)


def test_compiling_while_plants_are_active():
    """Plants are built at any time (the hull is compiled once per process and copied).  A
    foreign compile runs under the C callback and is refused, one line, under a Python one."""
    cfg = PlantConfig(printed_model(), callback="compiled")
    with Plant(cfg) as a:
        m = hydro.compile_model(lambda: mujoco.MjModel.from_xml_string(EMPTY_XML))
        assert m.nbody == 1
        mujoco.MjModel.from_xml_string(EMPTY_XML)       # directly, too: the C callback passes it on
        with Plant(dataclasses.replace(cfg, callback="python")) as b:
            assert mujoco.get_mjcb_control() is hydro.dispatch
            with pytest.raises(PlantBusyError, match="^cannot compile a MuJoCo model while 2 odrc plant") as exc:
                hydro.compile_model(lambda: mujoco.MjModel.from_xml_string(EMPTY_XML))
            assert "\n" not in str(exc.value)
            with Plant(cfg) as c:                       # no compile needed
                for p in (a, b, c):
                    p.step(0.1, 10)
                assert a.measurement().r == b.measurement().r == c.measurement().r != 0.0
        assert mujoco.get_mjcb_control() is a._hydro.compiled_callback()
    assert mujoco.get_mjcb_control() is None


def test_the_hull_compiled_once_and_copied_runs_as_a_fresh_compile(monkeypatch):
    """load_model hands out copies of one compiled MjModel: every array equal to a fresh
    compile's, the copies independent, and a run on a copy bit for bit a run on a fresh
    compile (every config edit applied after either)."""
    path = str(plant_mod.mjcf_path())
    fresh = mujoco.MjModel.from_xml_path(path)
    a, b = plant_mod.compiled_mjcf(path), plant_mod.compiled_mjcf(path)
    assert a is not b
    names = [n for n in dir(fresh) if not n.startswith("_") and isinstance(getattr(fresh, n, None), np.ndarray)]
    assert len(names) > 100
    for n in names:
        assert getattr(a, n).tobytes() == getattr(fresh, n).tobytes(), n
    a.opt.timestep = 0.123
    a.geom_pos[0, 2] = -99.0
    assert b.opt.timestep == fresh.opt.timestep and b.geom_pos[0, 2] == fresh.geom_pos[0, 2]

    spec = specs()[2]       # 6 DOF, strip load, current: the most of the model in use
    spec = dataclasses.replace(spec, config=dataclasses.replace(spec.config, callback="compiled"))
    copied = alone(spec)
    spec = dataclasses.replace(specs()[2], config=spec.config)
    monkeypatch.setattr(plant_mod, "compiled_mjcf", lambda p: mujoco.MjModel.from_xml_path(p))
    assert alone(spec) == copied
