"""The MuJoCo plant: hull, rudder servo, hydrodynamics, waves and current, stepped by the runner.

Frames (see ``mjcf/auv.xml``): MuJoCo world NWU (x north, y west, z up), body FLU.  Every
value in :class:`Measurement` except the raw sensor arrays is NED / FRD: x north, y east,
z down (depth, positive below the surface), psi from north positive to starboard.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import os
import threading
import warnings
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import mujoco
import numpy as np

from ..current import Current
from ..errors import SimulationError
from .config import PlantConfig
from .hydro import Hydrodynamics, PlantBusyError, compile_model, installed
from . import kernel
from .kernel import CMD, K, NCUR, PENDING, PSI_U, STAGE, T_K, unwrap_heading, wrap_angle

_INTEGRATORS = {"rk4": mujoco.mjtIntegrator.mjINT_RK4, "euler": mujoco.mjtIntegrator.mjINT_EULER}


def mjcf_path(name: str = "auv.xml") -> Path:
    """Path of a shipped MJCF file: package ``odrc.mjcf`` if installed, else the checkout's ``mjcf/``."""
    try:
        ref = resources.files("odrc.mjcf") / name
        if ref.is_file():
            return Path(str(ref))
    except (ModuleNotFoundError, TypeError):
        pass
    path = Path(__file__).resolve().parents[2] / "mjcf" / name
    if not path.is_file():
        raise FileNotFoundError(f"MJCF file {name!r} found neither in package odrc.mjcf nor at {path}")
    return path


_compiled_models: dict[tuple[str, int, int], mujoco.MjModel] = {}   # (path, mtime, size) -> as compiled
_models_lock = threading.Lock()


def compiled_mjcf(path: str) -> mujoco.MjModel:
    """A new copy of the MJCF at ``path`` as MuJoCo compiles it, compiled once per process.

    The compiled model is kept (keyed by the path and the file's modification time and size,
    so an edited file is compiled again) and each call returns a copy (``copy.copy``, MuJoCo's
    ``mj_copyModel``: every array to the bit, tests/test_plant_multi.py runs both).  So after
    the first plant of a process no plant needs MuJoCo's compiler, which cannot run while a
    Python control callback serves active plants (:func:`hydro.compile_model`).  Thread-safe.
    """
    st = os.stat(path)
    key = (path, st.st_mtime_ns, st.st_size)
    with _models_lock:
        model = _compiled_models.get(key)
        if model is None:
            model = compile_model(lambda: mujoco.MjModel.from_xml_path(path))
            for old in [k for k in _compiled_models if k[0] == path]:
                del _compiled_models[old]
            _compiled_models[key] = model
        return copy.copy(model)


def configure_model(m: mujoco.MjModel, config: PlantConfig) -> mujoco.MjModel:
    """Apply the config's timestep, integrator, servo limits and seabed depth to ``m`` (in
    place; returns ``m``).

    Servo gains are rescaled to the timestep: kp = J / dt^2 and hinge damping c = 2 J / dt
    (critically damped, omega_n = 1 / dt) with J the hinge armature.
    """
    h = config.physics_dt_s
    m.opt.timestep = h
    m.opt.integrator = _INTEGRATORS[config.integrator]
    act = m.actuator("rudder_servo").id
    jnt = m.joint("rudder")
    dof = int(jnt.dofadr[0])
    J = float(m.dof_armature[dof])
    kp = J / h**2
    m.actuator_gainprm[act, 0] = kp
    m.actuator_biasprm[act, 1] = -kp
    m.dof_damping[dof] = 2.0 * J / h
    m.actuator_ctrlrange[act] = (-config.rudder_rate_rad_s, config.rudder_rate_rad_s)
    m.actuator_actrange[act] = (-config.rudder_limit_rad, config.rudder_limit_rad)
    m.geom_pos[m.geom("seabed").id, 2] = -config.seabed_depth_m
    return m


def load_model(config: PlantConfig) -> mujoco.MjModel:
    """The hull model with the config's timestep, integrator, servo limits and seabed depth
    (:func:`configure_model`): a copy of the hull compiled once per process
    (:func:`compiled_mjcf`), so it can be called while plants are active, from any thread.
    """
    return configure_model(compiled_mjcf(str(mjcf_path())), config)


@dataclass(frozen=True)
class Measurement:
    """What the plant measures at time ``t`` (NED / FRD unless marked raw).

    Attributes
    ----------
    t : float                    simulation time (s)
    x, y, z : float              position: north, east, depth below the surface (m)
    roll, pitch : float          NED Euler angles (rad), ZYX
    psi : float                  heading (rad) wrapped to [-pi, pi)
    psi_unwrapped : float        heading (rad), continuous since the start
    u, v, w : float              body velocity relative to the water (m/s, FRD)
    p, q, r : float              body angular rates (rad/s, FRD)
    u_abs, v_abs, w_abs : float  body velocity over ground (m/s, FRD)
    v_dot, r_dot : float         sway acceleration relative to the water (m/s^2, d/dt of v)
                                 and yaw acceleration (rad/s^2), from MuJoCo's qacc at t
    rudder : float               actual rudder joint angle (rad)
    rudder_cmd : float           last commanded rudder angle after clipping (rad)
    rudder_setpoint : float      servo setpoint after the rate limit (rad)
    wave_d : float               wave disturbance d(t) (units of d)
    current_n, current_e : float current velocity, north and east (m/s)
    gyro, accel, mag : ndarray (3,)  raw MuJoCo sensors at the hull origin, body FLU
                                 (rad/s; m/s^2 specific force incl. gravity; tesla)
    quat : ndarray (4,)          raw orientation (w, x, y, z) of FLU in NWU
    pos : ndarray (3,)           raw position in NWU (m)
    vel : ndarray (3,)           raw velocimeter, body FLU (m/s)
    linvel : ndarray (3,)        raw linear velocity in NWU (m/s)
    """

    t: float
    x: float
    y: float
    z: float
    roll: float
    pitch: float
    psi: float
    psi_unwrapped: float
    u: float
    v: float
    w: float
    p: float
    q: float
    r: float
    u_abs: float
    v_abs: float
    w_abs: float
    v_dot: float
    r_dot: float
    rudder: float
    rudder_cmd: float
    rudder_setpoint: float
    wave_d: float
    current_n: float
    current_e: float
    gyro: np.ndarray
    accel: np.ndarray
    mag: np.ndarray
    quat: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    linvel: np.ndarray

    @classmethod
    def _from_values(cls, values: tuple) -> "Measurement":
        """The measurement of the field values in declaration order, without the frozen
        ``__init__``'s one ``object.__setattr__`` per field (a third of the cost of
        :meth:`Plant.measurement`); the instance is as frozen as any other."""
        if len(values) != len(_MEASUREMENT_FIELDS):
            raise ValueError(f"Measurement: expected {len(_MEASUREMENT_FIELDS)} values, got {len(values)}")
        m = object.__new__(cls)
        m.__dict__.update(zip(_MEASUREMENT_FIELDS, values))
        return m


_MEASUREMENT_FIELDS = tuple(f.name for f in dataclasses.fields(Measurement))


class Plant:
    """The hull in MuJoCo with its hydrodynamics; a context manager.

    Examples
    --------
    >>> from odrc.model import printed_model
    >>> with Plant(PlantConfig(printed_model())) as plant:   # doctest: +SKIP
    ...     plant.step(0.1, n_steps=250)
    ...     m = plant.measurement()

    ``step`` and ``measurement`` are only valid inside the ``with`` block, during which
    MuJoCo's (process-global) control callback serves this plant's MjData and the plant owns
    ``data.qfrc_applied``.  Any number of plants can be active at once and stepped
    interleaved, or each from a thread of its own (in parallel with the compiled callback);
    one plant must not be used from two threads at once (:mod:`odrc.plant.hydro`).
    """

    def __init__(self, config: PlantConfig) -> None:
        if not isinstance(config, PlantConfig):
            raise TypeError(f"config: expected a PlantConfig, got {type(config).__name__}")
        self.config = config
        self._model = load_model(config)
        self._data = mujoco.MjData(self._model)
        m, d = self._model, self._data
        self.dt = float(m.opt.timestep)
        self._hull = m.body("hull").id
        self._rudder_qpos = int(m.jnt_qposadr[m.joint("rudder").id])
        self._act = m.actuator("rudder_servo").id
        self._sensor = {m.sensor(i).name: slice(int(m.sensor_adr[i]), int(m.sensor_adr[i] + m.sensor_dim[i]))
                        for i in range(m.nsensor)}
        self._current_varies = config.current.varying
        self._hydro = self._make_hydro(config.callback)
        self._limit = config.rudder_limit_rad
        self._cm = None
        self._dirty = True
        self._reset_state()

    # -- set-up ---------------------------------------------------------------------------
    def _make_hydro(self, callback: str) -> Hydrodynamics:
        """The hydrodynamics with the configured callback; "auto" takes the Python one without
        numba (an optional extra), or with one warning line if the compiled one fails to set up."""
        m, d = self._model, self._data
        from . import fastpath
        if callback == "compiled" or (callback == "auto" and fastpath.numba_installed()):
            try:
                return fastpath.CompiledHydrodynamics(self.config, m, d, self._hull)
            except fastpath.FastPathUnavailable as exc:
                if callback == "compiled":
                    raise
                warnings.warn(f"odrc.plant: compiled hydrodynamics callback unavailable, using the Python "
                              f"one (same physics, slower): {exc}", RuntimeWarning, stacklevel=3)
        return Hydrodynamics(self.config, m, d, self._hull)

    def _reset_state(self) -> None:
        """The configured initial state: kernel state, current process, rudder and MjData."""
        c, m, d, hy = self.config, self._model, self._data, self._hydro
        for i, value in enumerate(kernel.initial_state(c.psi0_rad)):
            hy.state[i] = value     # in place: the compiled callback holds the buffer's address
        self._current = Current(c.current)
        hy.cn, hy.ce = self._current.velocity()
        self._cmd = 0.0
        mujoco.mj_resetData(m, d)   # keeps every array where it is
        yaw = -c.psi0_rad  # MuJoCo yaw about +z (NWU)
        d.qpos[0:3] = (0.0, 0.0, -c.start_depth_m)
        d.qpos[3:7] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
        cn, ce = self._hydro.cn, self._hydro.ce
        cy, sy = math.cos(yaw), math.sin(yaw)
        bx, by = c.speed_m_s, -c.v0_m_s  # body FLU, relative to the water
        d.qvel[0:6] = (cy * bx - sy * by + cn, sy * bx + cy * by - ce, 0.0, 0.0, 0.0, -c.r0_rad_s)

    def __enter__(self) -> "Plant":
        if self._cm is not None:
            raise PlantBusyError(f"{self!r} is already active: a plant can be inside one `with` block at a time")
        cm = installed(self._hydro, owner=self)
        cm.__enter__()
        self._cm = cm
        try:
            mujoco.mj_forward(self._model, self._data)
        except BaseException:
            self._cm.__exit__(None, None, None)
            self._cm = None
            raise
        self._dirty = False
        return self

    def __exit__(self, *exc) -> None:
        cm, self._cm = self._cm, None
        if cm is not None:
            cm.__exit__(*exc)

    def __repr__(self) -> str:
        return f"<odrc Plant {self.config.model.name}/{self.config.model.reading} t={self.time:.3f}>"

    def _check_active(self) -> None:
        if self._cm is None:
            raise PlantBusyError("this Plant is not active: use it inside `with Plant(config) as plant:`")

    # -- public ---------------------------------------------------------------------------
    @property
    def model(self) -> mujoco.MjModel:
        """The MjModel (for a viewer)."""
        return self._model

    @property
    def data(self) -> mujoco.MjData:
        """The MjData (for a viewer; do not write to it)."""
        return self._data

    @property
    def time(self) -> float:
        """Simulation time (s)."""
        return float(self._data.time)

    @property
    def current(self) -> Current:
        """The current process (read only use)."""
        return self._current

    def step(self, rudder_cmd_rad: float, n_steps: int = 1) -> None:
        """Advance ``n_steps`` physics steps with the rudder commanded to ``rudder_cmd_rad``.

        The command is clipped to +-rudder_limit_rad; the servo slews its setpoint towards
        it at no more than rudder_rate_rad_s and the hinge tracks the setpoint (ramp lag
        2 dt, no overshoot).
        """
        self._check_active()
        cmd = float(rudder_cmd_rad)
        if not math.isfinite(cmd):
            raise SimulationError(f"rudder_cmd_rad = {rudder_cmd_rad!r}: expected a finite number")
        lim = self._limit
        cmd = lim if cmd > lim else (-lim if cmd < -lim else cmd)
        self._cmd = cmd
        m, d, hy, st = self._model, self._data, self._hydro, self._hydro.state
        n, h = int(n_steps), self.dt
        t_end = d.time + n * h
        # a run of steps: the kernel does the servo, current, heading and clock at its stages
        if self._current_varies:
            step = self._current.step
            hy.set_currents([c for _ in range(n) for c in step(h)])
        st[CMD], st[K], st[NCUR] = cmd, 0.0, n if self._current_varies else 0.0
        st[STAGE] = 0.0
        try:
            if n > 0:
                mujoco.mj_step(m, d, n)
        finally:
            if st[PENDING]:   # the last step's heading (the next step's stage 0 reads the others)
                unwrap_heading(st, d.qpos)
            st[STAGE] = -1.0
        self._dirty = True
        psi_u = st[PSI_U]
        if not (abs(d.time - t_end) < 0.5 * h and math.isfinite(psi_u) and np.isfinite(d.qvel).all()):
            raise SimulationError(f"MuJoCo state blew up near t = {t_end:.3f} s (time {d.time:.3f}, "
                                  f"qvel {d.qvel.tolist()}); the run cannot continue")
        if st[T_K] != d.time:   # the kernel's clock is MuJoCo's to the bit (kernel.stage_time)
            raise SimulationError(f"the hydrodynamics kernel's time {float(st[T_K])!r} s differs from "
                                  f"mjData.time {d.time!r} s: MuJoCo no longer advances time as "
                                  "kernel.stage_time assumes")

    def reset(self) -> None:
        """Back to the configured initial state, inside the ``with`` block: time 0, the initial
        pose and velocities, the rudder at 0, the waves and the current from their start (the
        current's random process re-seeded from its config).

        The run after a reset is bit for bit the run of a new plant with the same config (a
        firmware's start-up phase runs on the plant, then the scenario starts at t = 0).
        """
        self._check_active()
        self._reset_state()
        mujoco.mj_forward(self._model, self._data)
        self._dirty = False

    def _forward(self) -> None:
        if self._dirty:
            mujoco.mj_forward(self._model, self._data)
            self._dirty = False

    def measurement(self) -> Measurement:
        """The state and the raw sensors now (see :class:`Measurement`)."""
        self._check_active()
        self._forward()
        d, hy = self._data, self._hydro
        x, y, zz = d.qpos[0:3].tolist()
        R00, R01, R02, R10, R11, R12, R20, R21, R22 = d.xmat[self._hull].tolist()
        vx, vy, vz, p, q, r = d.qvel[0:6].tolist()
        cn, ce = hy.cn, hy.ce
        ua = R00 * vx + R10 * vy + R20 * vz
        va = R01 * vx + R11 * vy + R21 * vz
        wa = R02 * vx + R12 * vy + R22 * vz
        wx, wy = vx - cn, vy + ce
        ur = R00 * wx + R10 * wy + R20 * vz
        vr = R01 * wx + R11 * wy + R21 * vz
        wr = R02 * wx + R12 * wy + R22 * vz
        # nu_r' = R^T (V' - v_c') - omega x nu_r (FLU); v_c' = slope, zero between steps
        ax, ay, az, _, _, rdot_flu, _ = d.qacc.tolist()
        vdot_flu = R01 * ax + R11 * ay + R21 * az - (r * ur - p * wr)
        s = self._sensor
        sd = d.sensordata.copy()    # one read-only copy; the raw sensors are views of it
        sd.setflags(write=False)
        return Measurement._from_values((
            float(d.time), x, -y, -zz,
            math.atan2(R21, R22), math.asin(max(-1.0, min(1.0, R20))),
            math.atan2(-R10, R00), float(hy.state[PSI_U]),
            ur, -vr, -wr, p, -q, -r, ua, -va, -wa,
            -vdot_flu, -rdot_flu,
            float(d.qpos[self._rudder_qpos]), self._cmd,
            float(d.act[self._act]), hy.d, cn, ce,
            sd[s["gyro"]], sd[s["accel"]], sd[s["mag"]],
            sd[s["quat"]], sd[s["pos"]], sd[s["vel"]],
            sd[s["linvel"]]))

    def encounter_frequencies(self) -> np.ndarray:
        """omega_e,i now (rad/s): constant for encounter "none"/"fixed", from the state for "follow"."""
        hy, qv = self._hydro, self._data.qvel
        _, _, w, kn, ke = kernel.wave_rows(hy.params).T
        if not hy.follow:
            return w.copy()
        return w - kn * (qv[0] - hy.cn) - ke * (-qv[1] - hy.ce)

    def water_displacement(self) -> tuple[float, float]:
        """(dn, de): the hull's horizontal displacement relative to the water since t = 0 (m,
        NED; :func:`kernel.water_displacement`), which sets the wave phases."""
        return kernel.water_displacement(self._hydro.state, self._data.qpos, 0.0)

    def wave_phases(self) -> np.ndarray:
        """theta_i now (rad): eps_i + omega_i t - kappa_i . (dn, de) (see :func:`kernel.parameters`)."""
        _, e, w, kn, ke = kernel.wave_rows(self._hydro.params).T
        dn, de = kernel.water_displacement(self._hydro.state, self._data.qpos, 0.0)
        return e + w * self._data.time - kn * dn - ke * de

    def wave_state(self) -> np.ndarray:
        """True exosystem state w = [cos theta_i, d/dt cos theta_i] (2N,), eqs (13)-(15).

        d/dt cos theta_i = -omega_e,i sin theta_i with the current encounter frequencies, so
        that d = H w with H = [gains, 0].
        """
        th = self.wave_phases()
        we = self.encounter_frequencies()
        return np.concatenate([np.cos(th), -we * np.sin(th)])
