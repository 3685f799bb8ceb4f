"""Optional compiled hydrodynamics callback: :mod:`odrc.plant.kernel` compiled with numba.

The Python callback costs ~9 us per call from MuJoCo (4 calls per RK4 step); here the same
kernel functions, compiled with ``numba.njit`` (:func:`jit_kernel`), run inside a C function
(``numba.cfunc``) that MuJoCo calls directly, so a run of steps, ``mj_step(m, d, n)``, has
no Python in it.  Selected by ``PlantConfig.callback`` ("auto" = this path when it can be set
up, else the Python one with a warning; "python"; "compiled" = this path or an error).

* One C function per process, compiled at the first compiled plant (~1 s, not cached on
  disk: it holds the address of a process-local table, the *slot*).  The plant that owns
  MuJoCo's global control callback (:func:`hydro.installed`) fills the slot with the
  addresses of MuJoCo's arrays and of its own float64 parameters, state (+ scratch for
  qacc_des and M qacc_des) and current table when it enters its ``with`` block, and clears
  it on exit.  ``mj_mulM`` is called through its address in the loaded ``libmujoco``.
* The simulation time is the kernel's (:func:`kernel.stage_time`), so nothing reads
  ``mjData``'s struct, only the arrays the bindings expose.
* Calls for another MjData go to the previous callback when that is a C function pointer;
  a previous *Python* callback cannot be called with its own MjData object from C, so while
  one is installed the plant uses the Python callback (``python_callback``, on the same
  state) for that ``with`` block.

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


# -- the buffer after the kernel's state, and the slot ---------------------------------------
_QACC = kernel.NSTATE       # 7: qacc_des
_RES = _QACC + 7            # 7: M qacc_des (scratch for mj_mulM)
_NBUF = _RES + 7
# slot (int64)
(_SL_DATA, _SL_QPOS, _SL_QVEL, _SL_XMAT, _SL_BIAS, _SL_APPLIED, _SL_ACT, _SL_CTRL, _SL_STATE,
 _SL_PARAM, _SL_NPARAM, _SL_CUR, _SL_NCUR, _SL_MULM, _SL_PREV) = range(15)
_NSLOT = 15

_SLOT = np.zeros(_NSLOT, dtype=np.int64)   # never reallocated: its address is compiled in
_lock = threading.Lock()
_compiled = None
_mulm_addr = 0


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


def _build(slot_addr: int):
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
        slot = carray(i64p(slot_addr), _NSLOT)
        if ptr_int(dp) != slot[_SL_DATA]:
            prev = slot[_SL_PREV]
            if prev != 0:
                call2(prev, mp, dp)
            return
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
        mul_m(slot[_SL_MULM], mp, dp, sa + 8 * _RES, sa + 8 * _QACC)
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
                compiled = _build(int(_SLOT.ctypes.data))
            except FastPathUnavailable:
                raise
            except Exception as exc:   # noqa: BLE001 - ctypes and numba fail in many ways
                first = (str(exc).splitlines() or [""])[0]
                raise FastPathUnavailable(f"setting up the compiled callback failed "
                                          f"({type(exc).__name__}: {first})") from exc
            _compiled, _mulm_addr = compiled, addr
        return _compiled


class CompiledHydrodynamics(Hydrodynamics):
    """:class:`Hydrodynamics` whose parameters and state are float64 arrays the compiled
    callback reads through the slot.  The Python closure (``python_callback``) works on the
    same state, so either callback can be installed."""

    def __init__(self, config, model: mujoco.MjModel, data: mujoco.MjData, hull_body: int,
                 previous: Callable | None = None) -> None:
        self._cfunc = compiled_callback()       # raises FastPathUnavailable
        super().__init__(config, model, data, hull_body, previous)
        self.python_callback = self.callback
        self._xmat_addr = int(data.xmat.ctypes.data) + 9 * 8 * int(hull_body)
        self._cur = np.zeros(64)

    def _new_buffers(self, state: list[float]):
        """The state as a memoryview of the float64 buffer the C callback reads (item access
        from Python several times faster than numpy's), qacc_des as a view into it."""
        self._buf = np.zeros(_NBUF)
        self._buf[:kernel.NSTATE] = state
        return memoryview(self._buf), self._buf[_QACC:_QACC + 7]

    def set_currents(self, values: list[float]) -> None:
        """Into the float64 table the C callback reads (grown, and the slot updated, as needed)."""
        super().set_currents(values)      # the Python callback's copy, should that be installed
        if len(values) > self._cur.size:
            self._cur = np.zeros(2 * len(values))
            if self.compiled_active:
                _SLOT[_SL_CUR], _SLOT[_SL_NCUR] = self._cur.ctypes.data, self._cur.size
        self._cur[:len(values)] = values

    # -- installation (called by hydro.installed under the ownership lock) -----------------
    def activate(self, previous: Callable | None) -> Callable:
        """Fill the slot for this plant and return the callback to install: the compiled one,
        unless ``previous`` is a Python callable (which C cannot call with its MjData)."""
        self.previous = previous
        prev_addr = 0
        if previous is not None:
            if not isinstance(previous, ctypes._CFuncPtr):
                self.compiled_active = False
                return self.python_callback
            prev_addr = int(ctypes.cast(previous, ctypes.c_void_p).value or 0)
        d = self.data
        s = _SLOT
        s[_SL_QPOS] = d.qpos.ctypes.data
        s[_SL_QVEL] = d.qvel.ctypes.data
        s[_SL_XMAT] = self._xmat_addr
        s[_SL_BIAS] = d.qfrc_bias.ctypes.data
        s[_SL_APPLIED] = d.qfrc_applied.ctypes.data
        s[_SL_ACT] = d.act.ctypes.data
        s[_SL_CTRL] = d.ctrl.ctypes.data
        s[_SL_STATE] = self._buf.ctypes.data
        s[_SL_PARAM] = self.params.ctypes.data
        s[_SL_NPARAM] = self.params.size
        s[_SL_CUR], s[_SL_NCUR] = self._cur.ctypes.data, self._cur.size
        s[_SL_MULM] = _mulm_addr
        s[_SL_PREV] = prev_addr
        s[_SL_DATA] = int(d._address)     # last: from here on the callback serves this data
        self.compiled_active = True
        return self._cfunc.ctypes

    def deactivate(self) -> None:
        """Clear the slot (after the previous callback was restored)."""
        if self.compiled_active:
            _SLOT[:] = 0
        self.compiled_active = False
