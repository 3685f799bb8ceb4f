"""The hydrodynamics as MuJoCo's control callback, and the ownership of that global callback.

The callback evaluates :mod:`odrc.plant.kernel` (the physics, written once: the desired
generalised acceleration qacc_des of every DOF, the "exact added mass" method) and applies
``qfrc_applied = M(q) qacc_des + qfrc_bias`` with MuJoCo's own mass matrix (``mj_mulM``,
which includes the rudder and its armature) and bias (gravity, Coriolis and centrifugal
terms, already computed when the control callback runs).

MuJoCo then solves M qacc = qfrc_applied - qfrc_bias + qfrc_actuator + qfrc_passive +
qfrc_constraint.  The hull rows of qfrc_actuator and qfrc_passive are zero (the servo and the
hinge damping act on the rudder DOF only; MuJoCo's fluid model is off), so without contact
qacc = qacc_des + M^-1 [0 .. 0, tau_rudder].  The only residual is the rudder's own
acceleration fed through the rudder body's inertia, (M^-1)_hull,rudder tau ~ (I_rudder / I_z)
q_rudder'' = 7e-10 q_rudder''; q_rudder'' peaks at about 70 rad/s^2 while the servo starts or
stops slewing, so the yaw acceleration error is below 1e-7 rad/s^2 (measured in the tests).
Seabed contact forces still act physically, on top of the prescribed motion.

Callbacks are process-global: :func:`installed` installs one, refuses a second (raises
:class:`PlantBusyError`) and restores the previous callback in ``finally``.  While installed,
calls for any other MjData are passed to the previous callback unchanged.

This module's callback runs the kernel as plain Python; ``odrc.plant.fastpath`` compiles it
with numba into a C callback (``PlantConfig.callback``, default "auto" = compiled when it can
be set up); tests/test_plant_fastpath.py compares the two step by step.
"""

from __future__ import annotations

import contextlib
import threading
from typing import Callable, Iterator

import mujoco
import numpy as np

from ..errors import OdrcError
from . import kernel
from .config import PlantConfig

class PlantBusyError(OdrcError, RuntimeError):
    """A plant's callback is already installed in this process (MuJoCo callbacks are global),
    or a plant was used outside its ``with`` block."""


_lock = threading.Lock()
_owner: object | None = None


@contextlib.contextmanager
def installed(callback: Callable, owner: object, activate: Callable | None = None,
              deactivate: Callable | None = None) -> Iterator[None]:
    """Install ``callback`` as MuJoCo's control callback for the duration of the block.

    Raises :class:`PlantBusyError` if another owner's callback is installed; the previous
    callback (whatever it was) is restored in ``finally``.  With ``activate``, the callback
    installed is ``activate(previous)`` instead, called once ownership is held (the
    compiled fast path binds its process-global table there); ``deactivate()`` runs after
    the previous callback is restored.
    """
    global _owner
    with _lock:
        if _owner is not None:
            raise PlantBusyError(f"another odrc plant ({_owner!r}) holds MuJoCo's global control callback; "
                                 "leave its `with` block before starting a second plant")
        _owner = owner
    previous = mujoco.get_mjcb_control()
    try:
        if activate is not None:
            callback = activate(previous)
        mujoco.set_mjcb_control(callback)
        yield
    finally:
        mujoco.set_mjcb_control(previous)
        try:
            if deactivate is not None:
                deactivate()
        finally:
            with _lock:
                _owner = None


def compile_model(compile_fn: Callable[[], mujoco.MjModel]) -> mujoco.MjModel:
    """Run ``compile_fn`` (e.g. ``MjModel.from_xml_path``) with no Python control callback set.

    MuJoCo's Python bindings cannot call a Python callback with the compiler's internal
    mjData, so compiling while one is installed fails ("engine error: Python exception
    raised").  A foreign callback is suspended for the compile (under the module lock) and
    restored; while an odrc plant holds the callback, compiling is refused instead, because
    suspending it could drop the plant's hydrodynamics for a step in another thread.
    """
    with _lock:
        if _owner is not None:
            raise PlantBusyError(f"cannot compile a MuJoCo model while an odrc plant ({_owner!r}) holds the "
                                 "global control callback; build models before `with Plant(...)`")
        previous = mujoco.get_mjcb_control()
        if previous is None:
            return compile_fn()
        mujoco.set_mjcb_control(None)
        try:
            return compile_fn()
        finally:
            mujoco.set_mjcb_control(previous)


def _state_property(index: int, doc: str) -> property:
    return property(lambda self: float(self.state[index]),
                    lambda self, value: self.state.__setitem__(index, value), doc=doc)


class Hydrodynamics:
    """Parameters, state and Python callback of the hydrodynamics for one (MjModel, MjData) pair.

    ``params`` and ``state`` are the two vectors of :mod:`odrc.plant.kernel`; the callback
    (``self.callback``) evaluates :func:`kernel.evaluate` on them and writes ``qfrc_applied``.
    A run of steps (``Plant.step``): ``state[CMD]``, :meth:`set_currents`, ``state[K] = 0``,
    ``state[STAGE] = 0``; ``mj_step`` n times; :func:`kernel.unwrap_heading` if
    ``state[PENDING]``; ``state[STAGE] = -1``.  Outside a run (stage -1, e.g. the
    ``mj_forward`` of a measurement) an evaluation changes nothing but ``d``.
    """

    #: True when the compiled callback (odrc.plant.fastpath) is the one installed
    compiled_active = False

    t_k = _state_property(kernel.T_K, "step start time (s)")
    current_north_integral = _state_property(kernel.IN, "integral of the current north from 0 to t_k (m)")
    current_east_integral = _state_property(kernel.IE, "integral of the current east from 0 to t_k (m)")
    cn = _state_property(kernel.CN, "current north at t_k (m/s)")
    ce = _state_property(kernel.CE, "current east at t_k (m/s)")
    d = _state_property(kernel.D, "wave disturbance at the last evaluation")

    def __init__(self, config: PlantConfig, model: mujoco.MjModel, data: mujoco.MjData,
                 hull_body: int, previous: Callable | None = None) -> None:
        self.config = config
        self.data = data
        self.previous = previous
        self.follow = config.wave.encounter == "follow"
        self.params = kernel.parameters(config, model)
        self.state, self.qacc_des = self._new_buffers(kernel.initial_state(config.psi0_rad))
        #: (north, east) current at the end of each step of the run (m/s), see set_currents
        self.currents: list[float] = []
        #: the function to install with mujoco.set_mjcb_control
        self.callback = self._make_callback(model, data, hull_body)

    def _new_buffers(self, state: list[float]):
        """The state vector (a list: the fastest to index from Python) and qacc_des (nv,)."""
        return state, np.zeros(7)

    def set_currents(self, values: list[float]) -> None:
        """The current (north, east, north, east, ...) at the end of each step of the next run (m/s)."""
        self.currents[:] = values

    def activate(self, previous: Callable | None) -> Callable:
        """The callback to install, given the one installed before (see :func:`installed`)."""
        self.previous = previous
        return self.callback

    def deactivate(self) -> None:
        """After the previous callback was restored (nothing to do for the Python callback)."""

    def _make_callback(self, model: mujoco.MjModel, data: mujoco.MjData, hull_body: int) -> Callable:
        """The Python callback: :func:`kernel.evaluate` on Python floats (lists, not numpy
        scalars: several times faster for a few dozen scalar operations)."""
        pa = self.params.tolist()
        st, qacc_des, currents = self.state, self.qacc_des, self.currents
        waves, evaluate = [tuple(row) for row in kernel.wave_rows(self.params).tolist()], kernel.evaluate
        xmat, qvel, qpos, act, ctrl = data.xmat[hull_body], data.qvel, data.qpos, data.act, data.ctrl
        res = np.zeros(model.nv)
        bias, applied = data.qfrc_bias, data.qfrc_applied
        mulM, add = mujoco.mj_mulM, np.add
        me = self

        def callback(m, d):
            if d is not data:
                if me.previous is not None:
                    me.previous(m, d)
                return
            qacc_des[:] = evaluate(pa, st, waves, xmat.tolist(), qvel.tolist(), qpos.tolist(),
                                   act, ctrl, currents)
            # qfrc_applied = M qacc_des + qfrc_bias
            mulM(m, d, res, qacc_des)
            add(res, bias, out=applied)

        return callback
