"""Optional compiled hydrodynamics callback: :mod:`odrc.plant.kernel` compiled with numba.

The Python callback costs ~9 us per call from MuJoCo (4 calls per RK4 step); here the same
kernel functions, compiled with ``numba.njit`` (:func:`jit_kernel`), run inside a C function
(``numba.cfunc``) that MuJoCo calls directly, so a run of steps, ``mj_step(m, d, n)``, has
no Python in it.  Selected by ``PlantConfig.callback`` ("auto" = this path when it can be set
up, else the Python one with a warning; "python"; "compiled" = this path or an error).

* One C function per process, compiled at the first compiled plant (~1 s, not cached on
  disk: it holds the addresses of two process-local int64 arrays).  :data:`_SLOTS` is a
  table of :data:`CAPACITY` slots, one per active compiled plant; a slot holds the
  addresses of MuJoCo's arrays of the plant's MjData and of its own float64 parameters,
  state (+ scratch for qacc_des and M qacc_des) and current table.  :data:`_HEAD` holds the
  number of slots in use (the scan's bound), the previous (foreign) C callback and the
  address of ``mj_mulM`` in the loaded ``libmujoco``.
* At every call the C function scans the slots in use for the one whose data address is
  ``dp``: a plant's slot, which it serves, or none, and the call goes to the foreign C
  callback when there is one.  One plant: one comparison.
* A plant fills a free slot when it enters its ``with`` block (:func:`hydro.installed`,
  under hydro's module lock, which every writer of the table holds) and clears it when it
  leaves.  The data address is written last when filling and zeroed first when clearing,
  so a scan in another thread (inside ``mj_step``, which holds no lock) never matches a
  half-filled slot; the only scan that matches a slot is that plant's own, which starts
  after its ``with`` block was entered.  More than :data:`CAPACITY` compiled plants at once
  raise :class:`hydro.PlantBusyError`.
* The simulation time is the kernel's (:func:`kernel.stage_time`), so nothing reads
  ``mjData``'s struct, only the arrays the bindings expose.
* A foreign *Python* callback cannot be called from C with its own MjData object, and a
  Python plant cannot be served from C: then hydro installs a Python callback, which serves
  compiled plants through their ``python_callback`` (on the same state buffers).

Threads: the bindings release the GIL for the whole of ``mj_step``; this callback takes no
lock and touches only the slot of its own MjData, so plants stepped from several threads,
one thread per plant, run in parallel (tests/test_plant_multi.py).  Its ctypes pointer can
also be called from Python with (MjModel, MjData) (:class:`_StructPointer`), which a switch
from a Python callback to it under a stepping thread needs (:mod:`odrc.plant.hydro`).

numba neither contracts to FMA nor reassociates (no fastmath), so the states of the two
callbacks agree bit for bit (tests/test_plant_fastpath.py).
"""

from __future__ import annotations

import ctypes
import inspect
import os
import threading
import types
from typing import Callable

import mujoco
import numpy as np

from .. import six_dof, strip_theory
from ..errors import OdrcError
from . import kernel
from . import hydro
from .hydro import Hydrodynamics

try:  # numba is optional (extra "fast")
    import numba  # noqa: F401
    _NUMBA_ERROR: str | None = None
except Exception as exc:  # pragma: no cover - depends on the environment
    _NUMBA_ERROR = f"{type(exc).__name__}: {exc}"


class FastPathUnavailable(OdrcError, RuntimeError):
    """The compiled callback cannot be set up here (no numba, no libmujoco, compile failure)."""


def numba_installed() -> bool:
    """True when numba imports (the optional extra "fast")."""
    return _NUMBA_ERROR is None


def available() -> bool:
    """True when the compiled callback can be used here: numba importable, libmujoco found and
    the callback compiled (done at the first call, ~1 s, then cached for the process)."""
    try:
        compiled_callback()
    except FastPathUnavailable:
        return False
    return True


# -- the buffer after the kernel's state, and the table of slots ----------------------------
_QACC = kernel.NSTATE       # 7: qacc_des
_RES = _QACC + 7            # 7: M qacc_des (scratch for mj_mulM)
_NBUF = _RES + 7
# a slot (int64): the data address first, then the addresses (and sizes) the callback reads
(_SL_DATA, _SL_QPOS, _SL_QVEL, _SL_XMAT, _SL_BIAS, _SL_APPLIED, _SL_ACT, _SL_CTRL, _SL_STATE,
 _SL_PARAM, _SL_NPARAM, _SL_CUR, _SL_NCUR) = range(13)
_NSLOT = 13
# the head (int64): slots in use (1 + the highest slot filled), foreign C callback, mj_mulM
_HD_USED, _HD_PREV, _HD_MULM = range(3)
_NHEAD = 3

#: compiled plants that can be active at once in one process
CAPACITY = 64
_SLOTS = np.zeros((CAPACITY, _NSLOT), dtype=np.int64)   # never reallocated: its address is compiled in
_HEAD = np.zeros(_NHEAD, dtype=np.int64)                # likewise
_lock = threading.Lock()
_compiled = None
_mulm_addr = 0


class _StructPointer(ctypes.c_void_p):
    """A ctypes argument type that takes a MuJoCo struct (MjModel, MjData) as its address.

    The compiled callback's ctypes pointer gets these argument types, so that Python can call
    it with the bindings' objects.  The bindings need that: when hydro switches MuJoCo's
    callback from a Python one to this C one while another thread steps, a call that entered
    the bindings' Python trampoline just before the switch reads the callback object after
    it, and calls the C pointer from Python with (MjModel, MjData).  With plain ``c_void_p``
    arguments that raised ``ctypes.ArgumentError`` inside ``mj_step``
    (tests/test_plant_multi.py switches under a stepping thread)."""

    @classmethod
    def from_param(cls, obj):
        address = getattr(obj, "_address", None)
        return ctypes.c_void_p(address) if address is not None else ctypes.c_void_p.from_param(obj)


def _libmujoco() -> ctypes.CDLL:
    """The libmujoco the Python bindings loaded (same file, so dlopen returns the same handle)."""
    folder = os.path.dirname(mujoco.__file__)
    names = sorted(n for n in os.listdir(folder)
                   if (n.startswith("libmujoco") and (".so" in n or n.endswith(".dylib"))) or n == "mujoco.dll")
    if not names:
        raise FastPathUnavailable(f"no libmujoco shared library found in {folder}")
    return ctypes.CDLL(os.path.join(folder, names[0]))


#: modules whose scalar functions the kernel calls: compiled with it (:func:`jit_kernel`)
KERNEL_MODULES = (kernel, strip_theory, six_dof)
#: the large functions, compiled as functions of their own and called: inlining them into
#: each caller (as every small one is) made the first compile ~11 s instead of ~4 s, paid by
#: every process that makes a compiled plant, for ~2 % of the step rate
NOT_INLINED = frozenset({"wave_loads", "scalar_accelerations"})


def _jit_module(module, ns: dict, njit) -> None:
    """Compile (lazily) every function defined in ``module`` into the namespace ``ns``."""
    for name, fn in vars(module).items():
        if inspect.isfunction(fn) and fn.__module__ == module.__name__:
            ns[name] = njit(types.FunctionType(fn.__code__, ns, name, fn.__defaults__, fn.__closure__),
                            inline="never" if name in NOT_INLINED else "always", error_model="numpy")


def jit_kernel() -> dict:
    """The kernel's namespace with every function of :mod:`odrc.plant.kernel` ``numba.njit``-ed,
    and the functions it calls from :mod:`odrc.strip_theory` and :mod:`odrc.six_dof`
    (:data:`KERNEL_MODULES`).

    Each function is rebuilt from its own code over one copy of its module's globals, in
    which the names of the other functions of the kernel's modules are their compiled
    versions: numba resolves globals when it compiles, so the kernel's calls to itself (and
    to ``strip_theory.wave_loads``) stay compiled while the modules themselves stay plain
    Python.  njit compiles at the first call, so the non-scalar builders (``parameters``,
    ``strip_parameters``) are wrapped but never compiled.
    """
    from numba import njit

    spaces = [dict(vars(m)) for m in KERNEL_MODULES]
    for m, ns in zip(KERNEL_MODULES, spaces):
        _jit_module(m, ns, njit)
    for ns in spaces:       # every module's globals see every module's compiled functions
        for m, other in zip(KERNEL_MODULES, spaces):
            for name, fn in vars(m).items():
                if inspect.isfunction(fn) and fn.__module__ == m.__name__ and ns.get(name) is fn:
                    ns[name] = other[name]
    return spaces[0]


def _build(slots_addr: int, head_addr: int):
    """Compile the C callback (once per process)."""
    from llvmlite import ir
    from numba import carray, cfunc, types as nt
    from numba.core.extending import intrinsic

    k = jit_kernel()
    evaluate, wave_rows = k["evaluate"], k["wave_rows"]
    n_act = 1   # the rudder servo, actuator 0 of mjcf/auv.xml (kernel.parameters checks it)

    def pointer_from_int(dtype):
        """An intrinsic that reads an integer address as a pointer to ``dtype``."""
        @intrinsic
        def cast(typingctx, addr):
            sig = nt.CPointer(dtype)(addr)

            def codegen(context, builder, signature, args):
                return builder.inttoptr(args[0], context.get_value_type(signature.return_type))
            return sig, codegen
        return cast

    f64p = pointer_from_int(nt.float64)
    i64p = pointer_from_int(nt.int64)

    @intrinsic
    def ptr_int(typingctx, ptr):
        sig = nt.int64(ptr)

        def codegen(context, builder, signature, args):
            return builder.ptrtoint(args[0], ir.IntType(64))
        return sig, codegen

    @intrinsic
    def call2(typingctx, fn, mp, dp):
        """fn(mp, dp) for a C function pointer ``fn`` given as an integer (the previous callback)."""
        sig = nt.void(fn, mp, dp)

        def codegen(context, builder, signature, args):
            vp = ir.IntType(8).as_pointer()
            fnty = ir.FunctionType(ir.VoidType(), [vp, vp])
            f = builder.inttoptr(args[0], fnty.as_pointer())
            builder.call(f, [builder.bitcast(args[1], vp), builder.bitcast(args[2], vp)])
            return context.get_dummy_value()
        return sig, codegen

    @intrinsic
    def mul_m(typingctx, fn, mp, dp, res, vec):
        """mj_mulM(m, d, res, vec) through its address; res and vec are integer addresses."""
        sig = nt.void(fn, mp, dp, res, vec)

        def codegen(context, builder, signature, args):
            vp = ir.IntType(8).as_pointer()
            dptr = ir.DoubleType().as_pointer()
            fnty = ir.FunctionType(ir.VoidType(), [vp, vp, dptr, dptr])
            f = builder.inttoptr(args[0], fnty.as_pointer())
            builder.call(f, [builder.bitcast(args[1], vp), builder.bitcast(args[2], vp),
                             builder.inttoptr(args[3], dptr), builder.inttoptr(args[4], dptr)])
            return context.get_dummy_value()
        return sig, codegen

    @cfunc(nt.void(nt.voidptr, nt.voidptr), nopython=True, error_model="numpy")
    def callback(mp, dp):
        head = carray(i64p(head_addr), _NHEAD)
        slots = carray(i64p(slots_addr), (CAPACITY, _NSLOT))
        addr = ptr_int(dp)
        n = min(head[_HD_USED], CAPACITY)
        j = -1
        for i in range(n):
            if slots[i, _SL_DATA] == addr:
                j = i
                break
        if j < 0:   # not a plant's MjData: the foreign C callback, if any
            prev = head[_HD_PREV]
            if prev != 0:
                call2(prev, mp, dp)
            return
        slot = slots[j]
        st = carray(f64p(slot[_SL_STATE]), _NBUF)
        pa = carray(f64p(slot[_SL_PARAM]), slot[_SL_NPARAM])
        acc = evaluate(pa, st, wave_rows(pa), carray(f64p(slot[_SL_XMAT]), 9),
                       carray(f64p(slot[_SL_QVEL]), 7), carray(f64p(slot[_SL_QPOS]), 8),
                       carray(f64p(slot[_SL_ACT]), n_act), carray(f64p(slot[_SL_CTRL]), n_act),
                       carray(f64p(slot[_SL_CUR]), slot[_SL_NCUR]))
        for i in range(7):
            st[_QACC + i] = acc[i]
        # qfrc_applied = M qacc_des + qfrc_bias
        sa = slot[_SL_STATE]
        mul_m(head[_HD_MULM], mp, dp, sa + 8 * _RES, sa + 8 * _QACC)
        bias = carray(f64p(slot[_SL_BIAS]), 7)
        applied = carray(f64p(slot[_SL_APPLIED]), 7)
        for i in range(7):
            applied[i] = st[_RES + i] + bias[i]

    return callback


def compiled_callback():
    """The process's compiled callback (a numba cfunc; ``.ctypes`` is what MuJoCo gets).

    Raises :class:`FastPathUnavailable` without numba or libmujoco, or if compiling fails."""
    global _compiled, _mulm_addr
    if _NUMBA_ERROR is not None:
        raise FastPathUnavailable(f"the compiled callback needs numba ({_NUMBA_ERROR}); "
                                  "install the extra `fast` or use PlantConfig(callback='python')")
    with _lock:
        if _compiled is None:
            try:
                addr = int(ctypes.cast(_libmujoco().mj_mulM, ctypes.c_void_p).value)
                compiled = _build(int(_SLOTS.ctypes.data), int(_HEAD.ctypes.data))
            except FastPathUnavailable:
                raise
            except Exception as exc:   # noqa: BLE001 - ctypes and numba fail in many ways
                first = (str(exc).splitlines() or [""])[0]
                raise FastPathUnavailable(f"setting up the compiled callback failed "
                                          f"({type(exc).__name__}: {first})") from exc
            # callable from Python with (MjModel, MjData) too, see _StructPointer
            compiled.ctypes.argtypes = (_StructPointer, _StructPointer)
            _compiled, _mulm_addr = compiled, addr
            _HEAD[_HD_MULM] = addr
        return _compiled


class CompiledHydrodynamics(Hydrodynamics):
    """:class:`Hydrodynamics` whose parameters and state are float64 arrays the compiled
    callback reads through a slot of the table.  The Python closure (``python_callback``)
    works on the same state, so either callback can serve the plant, even switched between
    two steps."""

    needs_python = False

    def __init__(self, config, model: mujoco.MjModel, data: mujoco.MjData, hull_body: int,
                 previous: Callable | None = None) -> None:
        self._cfunc = compiled_callback()       # raises FastPathUnavailable
        super().__init__(config, model, data, hull_body, previous)
        self._xmat_addr = int(data.xmat.ctypes.data) + 9 * 8 * int(hull_body)
        self._cur = np.zeros(64)
        #: this plant's slot in the table while it is active, else -1
        self.slot = -1

    @property
    def compiled_active(self) -> bool:
        """True while this plant has a slot and the compiled callback is the one installed."""
        return self.slot >= 0 and hydro.installed_callback() is self._cfunc.ctypes

    def compiled_callback(self) -> object:
        """The C callback (a ctypes function pointer) that serves every compiled plant."""
        return self._cfunc.ctypes

    def _new_buffers(self, state: list[float]):
        """The state as a memoryview of the float64 buffer the C callback reads (item access
        from Python several times faster than numpy's), qacc_des as a view into it."""
        self._buf = np.zeros(_NBUF)
        self._buf[:kernel.NSTATE] = state
        return memoryview(self._buf), self._buf[_QACC:_QACC + 7]

    def set_currents(self, values: list[float]) -> None:
        """Into the float64 table the C callback reads (grown, and the slot updated, as needed).

        Called between runs of steps by the plant's own thread, the only one whose scan
        matches the slot, so the slot's two entries need no ordering."""
        super().set_currents(values)      # the Python callback's copy, should that be installed
        if len(values) > self._cur.size:
            self._cur = np.zeros(2 * len(values))
            if self.slot >= 0:
                _SLOTS[self.slot, _SL_CUR], _SLOTS[self.slot, _SL_NCUR] = self._cur.ctypes.data, self._cur.size
        self._cur[:len(values)] = values

    # -- the table (called by hydro.installed with hydro's module lock held) ---------------
    def activate(self, previous: object | None) -> None:
        """Fill a free slot for this plant, and the foreign C callback into the head.

        Raises :class:`hydro.PlantBusyError` when all :data:`CAPACITY` slots are taken."""
        if self.slot >= 0:
            return
        free = np.flatnonzero(_SLOTS[:, _SL_DATA] == 0)   # under the lock: a slot in use has its address
        if free.size == 0:
            raise hydro.PlantBusyError(f"{CAPACITY} compiled odrc plants are active already, the capacity of "
                                       "odrc.plant.fastpath's table (fastpath.CAPACITY); leave one's `with` block "
                                       "first")
        i = int(free[0])
        prev_addr = 0
        if isinstance(previous, ctypes._CFuncPtr):
            prev_addr = int(ctypes.cast(previous, ctypes.c_void_p).value or 0)
        _HEAD[_HD_PREV] = prev_addr      # the same for every plant: the one before the first
        d, row = self.data, _SLOTS[i]
        row[_SL_DATA] = 0
        row[_SL_QPOS] = d.qpos.ctypes.data
        row[_SL_QVEL] = d.qvel.ctypes.data
        row[_SL_XMAT] = self._xmat_addr
        row[_SL_BIAS] = d.qfrc_bias.ctypes.data
        row[_SL_APPLIED] = d.qfrc_applied.ctypes.data
        row[_SL_ACT] = d.act.ctypes.data
        row[_SL_CTRL] = d.ctrl.ctypes.data
        row[_SL_STATE] = self._buf.ctypes.data
        row[_SL_PARAM] = self.params.ctypes.data
        row[_SL_NPARAM] = self.params.size
        row[_SL_CUR], row[_SL_NCUR] = self._cur.ctypes.data, self._cur.size
        _HEAD[_HD_USED] = max(int(_HEAD[_HD_USED]), i + 1)
        row[_SL_DATA] = int(d._address)     # last: from here on the callback serves this data
        self.slot = i

    def deactivate(self) -> None:
        """Clear this plant's slot: the data address first, so no scan matches it any more."""
        i, self.slot = self.slot, -1
        if i < 0:
            return
        _SLOTS[i, _SL_DATA] = 0
        _SLOTS[i, 1:] = 0
        used = int(_HEAD[_HD_USED])
        while used > 0 and _SLOTS[used - 1, _SL_DATA] == 0:    # the scan's bound, past free slots
            used -= 1
        _HEAD[_HD_USED] = used
        # _HEAD[_HD_PREV] stays: a call for another MjData already inside the C callback when
        # the last plant leaves still reaches the foreign callback; the next activation rewrites it
