"""The hydrodynamics as MuJoCo's control callback, and the sharing of that global callback.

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

Several plants, one global callback
-----------------------------------
MuJoCo's control callback is process-global; any number of plants share it.  Each active
plant (inside its ``with`` block, :func:`installed`) is registered here under the module
lock, and the callback installed serves every active plant's MjData and passes the calls for
any other MjData to the callback that was installed before the first plant (the *foreign*
one), which is restored exactly when the last plant leaves.  What is installed
(:func:`select_callback`):

* only compiled plants, no foreign Python callback: the compiled C callback of
  :mod:`odrc.plant.fastpath`, which finds the plant by its MjData in a table of slots;
* one plant that needs Python (``callback="python"``, or any plant when the foreign callback
  is a Python callable, which C cannot call with its MjData): that plant's own Python
  callback (no dispatch layer, as fast as before);
* two plants or more, one of which needs Python: :func:`dispatch`, the Python dispatcher,
  which maps each active plant's MjData to its Python callback (for a compiled plant its
  ``python_callback``, on the same state buffers, bit for bit the compiled result).

Threads.  The bindings release the GIL for the whole of ``mj_step(m, d, n)`` and take it
again only to enter a *Python* callback, so:

* thread-safe and parallel: plants stepped from several threads, one thread per plant, with
  the compiled callback (no Python, no GIL inside ``mj_step``);
* thread-safe, serialised on the GIL inside the callback: the same with the Python callback
  or the dispatcher (each callback touches its own plant's state only);
* thread-safe: entering and leaving plants (:func:`installed`) while other threads step
  theirs.  Writers hold the module lock; the table's slots are filled before their data
  address is written and cleared after it is zeroed; a switch between the callbacks above
  happens only once every active plant is served by both, and every callback installed
  stays referenced (by its plant or this module) while any thread may be inside it.  The
  bindings' Python trampoline reads the callback object only once it holds the GIL, so a
  call that entered it just before a switch to the C callback calls the C pointer from
  Python: its ctypes argument types take (MjModel, MjData) (``fastpath._StructPointer``);
* not thread-safe: one plant used from two threads at once (its MjData and state are its
  own); code outside odrc that calls ``mujoco.set_mjcb_control`` while plants are active
  (it would be overwritten when the last plant leaves); and a non-odrc MjData stepped in
  another thread at the instant the last plant leaves while a Python callback serves the
  plants (the same trampoline then reads the restored foreign callback, a C pointer with
  its own argument types or None, which the bindings cannot call; a limit of the bindings).

This module's callback runs the kernel as plain Python; ``odrc.plant.fastpath`` compiles it
with numba into a C callback (``PlantConfig.callback``, default "auto" = compiled when it can
be set up); tests/test_plant_fastpath.py compares the two step by step and
tests/test_plant_multi.py runs several plants at once, interleaved and in threads.
"""

from __future__ import annotations

import contextlib
import ctypes
import threading
from typing import Callable, Iterator

import mujoco
import numpy as np

from ..errors import OdrcError
from . import kernel
from .config import PlantConfig


class PlantBusyError(OdrcError, RuntimeError):
    """A plant was used outside its ``with`` block or entered twice, the compiled table is
    full, or a model cannot be compiled now (see :func:`compile_model`)."""


_lock = threading.Lock()               # held by every writer of the state below
_active: dict[int, tuple[object, "Hydrodynamics"]] = {}    # id(owner) -> (owner, hydro), in order
_by_data: dict[mujoco.MjData, Callable] = {}              # the dispatcher's map: MjData -> callback
_previous: object | None = None        # the callback installed before the first plant
_foreign: Callable | None = None       # _previous as a Python callable (m, d), or None (set at a first entry)
_foreign_is_python = False             # _previous is a Python callable (not a C pointer)
_installed: object | None = None       # what this module installed last (None: nothing of ours)

_C_CALLBACK = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)


def dispatch(m: mujoco.MjModel, d: mujoco.MjData) -> None:
    """The Python dispatcher: the active plant's callback for ``d``, else the foreign one.

    Reads one dict under the GIL (writers hold the module lock too), so it can be called
    from any thread."""
    cb = _by_data.get(d)
    if cb is not None:
        cb(m, d)
    elif _foreign is not None:
        _foreign(m, d)


def _as_python_callable(previous: object) -> Callable | None:
    """``previous`` as something Python can call with (MjModel, MjData): itself, or for a
    C function pointer a call through ctypes with the structs' addresses."""
    if previous is None:
        return None
    if isinstance(previous, ctypes._CFuncPtr):
        fn = ctypes.cast(previous, _C_CALLBACK)
        return lambda m, d: fn(m._address, d._address)
    return previous


def select_callback() -> object | None:
    """The callback that serves the active plants now (see the module docstring); call with
    the module lock held.  The foreign callback when no plant is active."""
    if not _active:
        return _previous
    hydros = [h for _, h in _active.values()]
    if not _foreign_is_python and not any(h.needs_python for h in hydros):
        return hydros[0].compiled_callback()
    if len(hydros) == 1:
        return hydros[0].python_callback
    return dispatch


def _install(callback: object | None) -> None:
    global _installed
    if callback is not _installed:
        mujoco.set_mjcb_control(callback)
        _installed = callback


def installed_callback() -> object | None:
    """What this module installed as MuJoCo's control callback (None when no plant is active)."""
    return _installed if _active else None


def active_plants() -> int:
    """How many plants are active (inside their ``with`` block) in this process."""
    return len(_active)


@contextlib.contextmanager
def installed(hydro: "Hydrodynamics", owner: object) -> Iterator[None]:
    """Serve ``hydro`` (the hydrodynamics of ``owner``, a plant) from MuJoCo's global control
    callback for the duration of the block.

    Any number of owners can be active at once, each once (entering an active owner again
    raises :class:`PlantBusyError`).  The first one records the callback installed before
    it; the last one to leave restores it, whatever happened in the block.
    """
    _enter(hydro, owner)
    try:
        yield
    finally:
        _leave(owner)


def _enter(hydro: "Hydrodynamics", owner: object) -> None:
    global _previous, _foreign, _foreign_is_python, _installed
    with _lock:
        if id(owner) in _active:
            raise PlantBusyError(f"{owner!r} is already active: a plant can be inside one `with` block at a time")
        first = not _active
        if first:
            _previous = mujoco.get_mjcb_control()
            _foreign = _as_python_callable(_previous)
            _foreign_is_python = _previous is not None and not isinstance(_previous, ctypes._CFuncPtr)
            _installed = _previous
        try:
            hydro.activate(_previous)        # the compiled table's slot (raises when full)
            hydro.previous = _foreign
            _by_data[hydro.data] = hydro.python_callback
            _active[id(owner)] = (owner, hydro)
            _install(select_callback())     # every active plant is served by it already
        except BaseException:
            _active.pop(id(owner), None)
            _by_data.pop(hydro.data, None)
            try:
                _install(select_callback())
            finally:
                hydro.deactivate()
                if first:
                    _previous = _foreign = _installed = None
                    _foreign_is_python = False
            raise


def _leave(owner: object) -> None:
    global _previous, _foreign_is_python, _installed
    with _lock:
        _, hydro = _active.pop(id(owner))
        _by_data.pop(hydro.data, None)
        try:
            _install(select_callback())     # the foreign callback after the last plant
        finally:
            hydro.deactivate()              # after: nothing installed looks at its slot any more
            if not _active:
                # _foreign (and hydro.previous) stay: a call for another MjData that entered one
                # of our callbacks just before the restore still reaches the foreign callback
                _previous = _installed = None
                _foreign_is_python = False


def compile_model(compile_fn: Callable[[], mujoco.MjModel]) -> mujoco.MjModel:
    """Run ``compile_fn`` (e.g. ``MjModel.from_xml_path``) where MuJoCo's compiler can run.

    The compiler steps an internal mjData of its own, through the control callback, and the
    Python bindings cannot call a Python callback with it ("engine error: Python exception
    raised").  So, under the module lock:

    * no plant active: a foreign Python callback is suspended for the compile and restored;
    * only compiled plants active (the C callback installed): the compile runs as it is, the
      C callback passes the compiler's mjData to the foreign C callback, if any, like any
      MjData it does not know;
    * a Python callback of a plant (or the dispatcher) installed: refused with a one-line
      :class:`PlantBusyError`, because suspending it would drop the plants' hydrodynamics
      for the steps other threads take meanwhile.

    :func:`odrc.plant.load_model` compiles the hull once per process and copies it, so
    plants can be built at any time; this matters only for other models.
    """
    with _lock:
        if _active:
            if _installed is not None and not isinstance(_installed, ctypes._CFuncPtr):
                raise PlantBusyError(f"cannot compile a MuJoCo model while {len(_active)} odrc plant(s) are served "
                                     "by the Python control callback (MuJoCo's bindings cannot call it with the "
                                     "compiler's mjData); compile before `with Plant(...)` or use callback='compiled'")
            return compile_fn()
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

    #: True when the compiled callback (odrc.plant.fastpath) is the one installed for this plant
    compiled_active = False
    #: this plant's own callback is Python (select_callback installs a Python one while it is active)
    needs_python = True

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
        #: the Python callback on this plant's state (the dispatcher's entry for its MjData)
        self.python_callback = self.callback

    def _new_buffers(self, state: list[float]):
        """The state vector (a list: the fastest to index from Python) and qacc_des (nv,)."""
        return state, np.zeros(7)

    def set_currents(self, values: list[float]) -> None:
        """The current (north, east, north, east, ...) at the end of each step of the next run (m/s)."""
        self.currents[:] = values

    def compiled_callback(self) -> object:
        """The C callback that serves this plant (only the compiled hydrodynamics have one)."""
        raise TypeError("the Python hydrodynamics have no compiled callback")

    def activate(self, previous: object | None) -> None:
        """Called under the module lock when the plant enters, given the foreign callback
        (nothing to do for the Python callback: :func:`installed` maps its MjData)."""

    def deactivate(self) -> None:
        """Called under the module lock when the plant has left (nothing to do here)."""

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
