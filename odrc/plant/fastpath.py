"""Optional compiled fast path of the hydrodynamics callback (numba), same physics as the Python one.

The Python callback of :class:`odrc.plant.hydro.Hydrodynamics` costs ~9 us per call from
MuJoCo (4 calls per RK4 step); this module compiles the same arithmetic, in the same order
of operations, into a C function (``numba.cfunc``) that MuJoCo calls directly: no Python in
the physics step at all.  Selected by ``PlantConfig.callback`` ("auto" = this path when
numba is importable; "python" = the reference closure; "compiled" = this path or an error).

How it works
------------
* One C function per process, compiled at the first compiled plant (~1 s, not cached on
  disk: it holds the address of a process-local table).  It reads and writes MuJoCo's
  arrays through raw addresses looked up in a small module-level table, the *slot*, which
  the plant that owns MuJoCo's global control callback fills when it enters its ``with``
  block and clears on exit (the ownership guard of :func:`hydro.installed` makes one slot
  enough).  ``mj_mulM`` is called through its address in the loaded ``libmujoco``.
* Per plant, two float64 arrays: constant *parameters* (model matrices, speed hold,
  restoring, wave gains / phases / frequencies, tableau) and the mutable *state* (t_k, S,
  stage, current at the step start and its slope, d, stage projections, qacc_des), which
  the attributes of :class:`CompiledHydrodynamics` expose under the names of the Python
  implementation.
* Stepping: :meth:`CompiledHydrodynamics.run_steps` replaces the plant's Python step loop
  (the plant calls it when this path is active).  The compiled callback itself records
  t_k at stage 0 and, at the last stage, advances S with the tableau weights and ends the
  step (stage = None), so per physics step Python writes one number (two more when the
  current varies).
* Calls for another MjData go to the previous callback when that is a C function pointer
  (a ctypes / numba callback); a previous *Python* callback cannot be called with its own
  MjData object from C, so while one is installed the plant uses the Python callback for
  that ``with`` block (same physics, just slower).

Differences against the Python callback are rounding only: the arithmetic is written in
the same order and numba does not contract to FMA or reassociate (no fastmath), so the
states agree bit for bit in practice (tests/test_plant_fastpath.py).
"""

from __future__ import annotations

import ctypes
import math
import os
import threading
from typing import Callable

import mujoco
import numpy as np

from ..errors import OdrcError
from ..model import coefficient_matrices
from .config import PlantConfig
from .hydro import Hydrodynamics

try:  # numba is optional (extra "fast")
    import numba  # noqa: F401
    _NUMBA_ERROR: str | None = None
except Exception as exc:  # pragma: no cover - depends on the environment
    _NUMBA_ERROR = f"{type(exc).__name__}: {exc}"


class FastPathUnavailable(OdrcError, RuntimeError):
    """``PlantConfig(callback="compiled")`` but the compiled callback cannot be built here."""


def available() -> bool:
    """True when the compiled callback can be used here: numba importable, libmujoco found and
    the callback compiled (done at the first call, ~1 s, then cached for the process)."""
    if _NUMBA_ERROR is not None:
        return False
    try:
        compiled_callback()
    except Exception:   # noqa: BLE001 - any failure means "use the Python callback"
        return False
    return True


# -- layout of the per-plant arrays and of the slot ----------------------------------------
# state (float64)
_T_K, _S, _STAGE, _CN, _CE, _SN, _SE, _D = range(8)
_PROJ = 8          # 4 stage values of P
_QACC = 12         # 7: qacc_des
_RES = 19          # 7: M qacc_des (scratch)
_NSTATE = 26
# parameters (float64)
(_A11, _A12, _A21, _A22, _B1, _B2, _D1, _D2, _G10, _G11, _G12, _G13, _G20, _G21, _G22, _G23,
 _SIGNED, _U0, _KU, _KW, _KR, _CR, _KP, _CP, _FZ, _FOLLOW, _COS, _SIN, _H, _NSTAGES, _IQ,
 _NWAVES) = range(32)
_STAGE_A = 32      # 4 x 4, row i = weights a_i,j of stage i
_STAGE_B = 48      # 4
_WAVES = 52        # (gain, eps, omega, kappa) per component
# slot (int64)
(_SL_DATA, _SL_QPOS, _SL_QVEL, _SL_XMAT, _SL_BIAS, _SL_APPLIED, _SL_TIME, _SL_STATE, _SL_PARAM,
 _SL_NPARAM, _SL_MULM, _SL_PREV) = range(12)
_NSLOT = 12

_SLOT = np.zeros(_NSLOT, dtype=np.int64)   # never reallocated: its address is compiled in
_lock = threading.Lock()
_compiled = None
_mulm_addr = 0
_time_offset: int | None = None


def _libmujoco() -> ctypes.CDLL:
    """The libmujoco the Python bindings loaded (same file, so dlopen returns the same handle)."""
    folder = os.path.dirname(mujoco.__file__)
    names = sorted(n for n in os.listdir(folder)
                   if (n.startswith("libmujoco") and (".so" in n or n.endswith(".dylib"))) or n == "mujoco.dll")
    if not names:
        raise FastPathUnavailable(f"no libmujoco shared library found in {folder}")
    return ctypes.CDLL(os.path.join(folder, names[0]))


def _find_time_offset(data: mujoco.MjData) -> int:
    """Byte offset of ``mjData.time`` in the struct at ``data._address``, found by writing two
    sentinel values through the bindings and scanning forward (never past the field)."""
    global _time_offset
    if _time_offset is not None:
        return _time_offset
    base = int(data._address)
    saved = data.time
    try:
        s1, s2 = 8.123456789012345e123, -3.217654321098765e-77
        data.time = s1
        # read page by page (4096-byte aligned chunks): every page up to the one holding the
        # field belongs to the struct, so nothing unmapped is ever touched
        off = 0
        found = None
        while off < (1 << 24) and found is None:
            chunk = 4096 - (base + off) % 4096
            arr = np.frombuffer((ctypes.c_char * chunk).from_address(base + off), dtype=np.float64,
                                count=chunk // 8)
            hits = np.nonzero(arr == s1)[0]
            for i in hits:
                cand = off + 8 * int(i)
                data.time = s2
                ok = ctypes.c_double.from_address(base + cand).value == s2
                data.time = s1
                if ok:
                    found = cand
                    break
            off += chunk
        if found is None:
            raise FastPathUnavailable("could not locate mjData.time in memory")
    finally:
        data.time = saved
    _time_offset = found
    return found


def _build(slot_addr: int):
    """Compile the C callback (once per process)."""
    from llvmlite import ir
    from numba import carray, cfunc, types
    from numba.core.extending import intrinsic

    def pointer_from_int(dtype):
        """An intrinsic that reads an integer address as a pointer to ``dtype``."""
        @intrinsic
        def cast(typingctx, addr):
            sig = types.CPointer(dtype)(addr)

            def codegen(context, builder, signature, args):
                return builder.inttoptr(args[0], context.get_value_type(signature.return_type))
            return sig, codegen
        return cast

    f64p = pointer_from_int(types.float64)
    i64p = pointer_from_int(types.int64)

    @intrinsic
    def ptr_int(typingctx, ptr):
        sig = types.int64(ptr)

        def codegen(context, builder, signature, args):
            return builder.ptrtoint(args[0], ir.IntType(64))
        return sig, codegen

    @intrinsic
    def call2(typingctx, fn, mp, dp):
        """fn(mp, dp) for a C function pointer ``fn`` given as an integer (the previous callback)."""
        sig = types.void(fn, mp, dp)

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
        sig = types.void(fn, mp, dp, res, vec)

        def codegen(context, builder, signature, args):
            vp = ir.IntType(8).as_pointer()
            dptr = ir.DoubleType().as_pointer()
            fnty = ir.FunctionType(ir.VoidType(), [vp, vp, dptr, dptr])
            f = builder.inttoptr(args[0], fnty.as_pointer())
            builder.call(f, [builder.bitcast(args[1], vp), builder.bitcast(args[2], vp),
                             builder.inttoptr(args[3], dptr), builder.inttoptr(args[4], dptr)])
            return context.get_dummy_value()
        return sig, codegen

    @cfunc(types.void(types.voidptr, types.voidptr), nopython=True, error_model="numpy")
    def callback(mp, dp):
        slot = carray(i64p(slot_addr), _NSLOT)
        if ptr_int(dp) != slot[_SL_DATA]:
            prev = slot[_SL_PREV]
            if prev != 0:
                call2(prev, mp, dp)
            return
        st = carray(f64p(slot[_SL_STATE]), _NSTATE)
        pa = carray(f64p(slot[_SL_PARAM]), slot[_SL_NPARAM])
        xm = carray(f64p(slot[_SL_XMAT]), 9)
        qvel = carray(f64p(slot[_SL_QVEL]), 7)
        qpos = carray(f64p(slot[_SL_QPOS]), 8)
        t = carray(f64p(slot[_SL_TIME]), 1)[0]
        R00, R01, R02, R10, R11, R12, R20, R21, R22 = xm[0], xm[1], xm[2], xm[3], xm[4], xm[5], xm[6], xm[7], xm[8]
        vx, vy, vz, p, q, rr = qvel[0], qvel[1], qvel[2], qvel[3], qvel[4], qvel[5]
        stage = int(st[_STAGE])
        if stage == 0:
            st[_T_K] = t
        dt = t - st[_T_K]
        sn, se = st[_SN], st[_SE]
        wx = vx - (st[_CN] + sn * dt)
        wy = vy + (st[_CE] + se * dt)
        ur = R00 * wx + R10 * wy + R20 * vz
        vr = R01 * wx + R11 * wy + R21 * vz
        wr = R02 * wx + R12 * wy + R22 * vz
        dd = 0.0
        nw = int(pa[_NWAVES])
        follow = pa[_FOLLOW] != 0.0
        if nw > 0:
            S = st[_S]
            if follow:
                if stage >= 0:
                    if stage > 0:
                        acc = 0.0
                        for j in range(stage):
                            acc += pa[_STAGE_A + 4 * stage + j] * st[_PROJ + j]
                        S += pa[_H] * acc
                    st[_PROJ + stage] = wx * pa[_COS] - wy * pa[_SIN]
                for i in range(nw):
                    k = _WAVES + 4 * i
                    dd += pa[k] * math.cos(pa[k + 1] + pa[k + 2] * t - pa[k + 3] * S)
            else:
                for i in range(nw):
                    k = _WAVES + 4 * i
                    dd += pa[k] * math.cos(pa[k + 1] + pa[k + 2] * t)
        if stage >= 0:
            ns = int(pa[_NSTAGES])
            if stage + 1 >= ns:
                # the step's last stage: advance S with the weights b (the plant's end_step)
                if follow:
                    acc = 0.0
                    for j in range(ns):
                        acc += pa[_STAGE_B + j] * st[_PROJ + j]
                    st[_S] = st[_S] + pa[_H] * acc
                st[_STAGE] = -1.0
            else:
                st[_STAGE] = stage + 1.0
        st[_D] = dd
        v, r = -vr, -rr
        delta = qpos[int(pa[_IQ])]
        if pa[_SIGNED] != 0.0:
            av, ar = abs(v), abs(r)
            f0, f1, f2, f3 = v * av, r * ar, v * ar, av * r
        else:
            f0, f1 = v * v, r * r
            f2 = f3 = v * r
        vdot = (pa[_A11] * v + pa[_A12] * r + pa[_B1] * delta + pa[_D1] * dd + pa[_G10] * f0
                + pa[_G11] * f1 + pa[_G12] * f2 + pa[_G13] * f3)
        rdot = (pa[_A21] * v + pa[_A22] * r + pa[_B2] * delta + pa[_D2] * dd + pa[_G20] * f0
                + pa[_G21] * f1 + pa[_G22] * f2 + pa[_G23] * f3)
        ax = pa[_KU] * (pa[_U0] - ur) + q * wr - rr * vr
        ay = -vdot + rr * ur - p * wr
        az = -pa[_KW] * wr + p * vr - q * ur
        st[_QACC + 0] = R00 * ax + R01 * ay + R02 * az + sn
        st[_QACC + 1] = R10 * ax + R11 * ay + R12 * az - se
        st[_QACC + 2] = R20 * ax + R21 * ay + R22 * az + pa[_FZ]
        st[_QACC + 3] = -pa[_KR] * R21 - pa[_CR] * p
        st[_QACC + 4] = pa[_KP] * R20 - pa[_CP] * q
        st[_QACC + 5] = -rdot
        st[_QACC + 6] = 0.0
        sa = slot[_SL_STATE]
        mul_m(slot[_SL_MULM], mp, dp, sa + 8 * _RES, sa + 8 * _QACC)
        bias = carray(f64p(slot[_SL_BIAS]), 7)
        applied = carray(f64p(slot[_SL_APPLIED]), 7)
        for i in range(7):
            applied[i] = st[_RES + i] + bias[i]

    return callback


def compiled_callback():
    """The process's compiled callback (a numba cfunc; ``.ctypes`` is what MuJoCo gets).

    Raises :class:`FastPathUnavailable` without numba or libmujoco."""
    global _compiled, _mulm_addr
    if _NUMBA_ERROR is not None:
        raise FastPathUnavailable(f"the compiled callback needs numba ({_NUMBA_ERROR}); "
                                  "install the extra `fast` or use PlantConfig(callback='python')")
    with _lock:
        if _compiled is None:
            _mulm_addr = int(ctypes.cast(_libmujoco().mj_mulM, ctypes.c_void_p).value)
            _compiled = _build(int(_SLOT.ctypes.data))
        return _compiled


def _state_property(index: int, doc: str):
    return property(lambda self: float(self._st[index]),
                    lambda self, value: self._st.__setitem__(index, value), doc=doc)


class CompiledHydrodynamics(Hydrodynamics):
    """:class:`Hydrodynamics` whose per-step state lives in a float64 array read by the
    compiled callback.  The Python closure (``python_callback``) works on the same state, so
    either callback can be installed; the plant drives the compiled one with
    :meth:`run_steps`."""

    t_k = _state_property(_T_K, "step start time (s)")
    S = _state_property(_S, "integrated encounter projection S (m)")
    cn = _state_property(_CN, "current north at the step start (m/s)")
    ce = _state_property(_CE, "current east at the step start (m/s)")
    sn = _state_property(_SN, "slope of the current north over the step (m/s^2)")
    se = _state_property(_SE, "slope of the current east over the step (m/s^2)")
    d = _state_property(_D, "wave disturbance at the last evaluated stage")

    @property
    def stage(self) -> int | None:
        s = int(self._st[_STAGE])
        return None if s < 0 else s

    @stage.setter
    def stage(self, value: int | None) -> None:
        self._st[_STAGE] = -1.0 if value is None else float(value)

    @property
    def proj(self) -> np.ndarray:
        return self._st[_PROJ:_PROJ + len(self.stage_b)]

    @proj.setter
    def proj(self, values) -> None:
        self._st[_PROJ:_PROJ + len(values)] = values

    @property
    def qacc_des(self) -> np.ndarray:
        return self._st[_QACC:_QACC + 7]

    @qacc_des.setter
    def qacc_des(self, values) -> None:
        self._st[_QACC:_QACC + 7] = values

    def __init__(self, config: PlantConfig, model: mujoco.MjModel, data: mujoco.MjData,
                 hull_body: int, rudder_qpos: int, previous: Callable | None = None) -> None:
        self._cfunc = compiled_callback()       # raises FastPathUnavailable without numba
        self._st = np.zeros(_NSTATE)
        self._st[_STAGE] = -1.0
        super().__init__(config, model, data, hull_body, rudder_qpos, previous)
        self.python_callback = self.callback
        self._pa = self._parameters(config, hull_body, rudder_qpos)
        self._time_addr = int(data._address) + _find_time_offset(data)
        self._xmat_addr = int(data.xmat.ctypes.data) + 9 * 8 * int(hull_body)
        self._model = model
        #: True while the compiled callback is the one installed (set by :meth:`activate`)
        self.compiled_active = False

    def _parameters(self, config: PlantConfig, hull_body: int, iq_rudder: int) -> np.ndarray:
        """The constants of :meth:`Hydrodynamics._make_callback`, same derivation."""
        sm = config.model
        pa = np.zeros(_WAVES + 4 * config.wave.n)
        pa[[_A11, _A12, _A21, _A22]] = np.asarray(sm.A[:2, :2], dtype=float).ravel()
        pa[[_B1, _B2]] = sm.B[:2]
        pa[[_D1, _D2]] = sm.D[:2]
        pa[_G10:_G13 + 1] = sm.G[0]
        pa[_G20:_G23 + 1] = sm.G[1]
        pa[_SIGNED] = 1.0 if sm.reading == "signed" else 0.0
        pa[_U0] = config.speed_m_s
        pa[_KU] = 1.0 / config.speed_time_constant_s
        pa[_KW] = 1.0 / config.heave_time_constant_s
        wr_, wp_ = 2 * math.pi / config.roll_period_s, 2 * math.pi / config.pitch_period_s
        zeta = config.roll_pitch_damping_ratio
        pa[_KR], pa[_CR] = wr_ * wr_, 2 * zeta * wr_
        pa[_KP], pa[_CP] = wp_ * wp_, 2 * zeta * wp_
        pa[_FZ] = config.net_buoyancy_n / coefficient_matrices(config.speed_m_s).T[0, 0]
        pa[_FOLLOW] = 1.0 if self.follow else 0.0
        pa[_COS], pa[_SIN] = self.cos_chi, self.sin_chi
        pa[_H] = self.h
        pa[_NSTAGES] = len(self.stage_b)
        pa[_IQ] = iq_rudder
        pa[_NWAVES] = config.wave.n
        for i, a in enumerate(self.stage_a):
            pa[_STAGE_A + 4 * i:_STAGE_A + 4 * i + len(a)] = a
        pa[_STAGE_B:_STAGE_B + len(self.stage_b)] = self.stage_b
        for i, row in enumerate(zip(config.wave.gains, self.eps, self.omega, self.kappa)):
            pa[_WAVES + 4 * i:_WAVES + 4 * i + 4] = row
        return pa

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
        if abs(ctypes.c_double.from_address(self._time_addr).value - d.time) > 0.0:
            raise FastPathUnavailable("mjData.time is not where the compiled callback looks for it")
        s = _SLOT
        s[_SL_QPOS] = d.qpos.ctypes.data
        s[_SL_QVEL] = d.qvel.ctypes.data
        s[_SL_XMAT] = self._xmat_addr
        s[_SL_BIAS] = d.qfrc_bias.ctypes.data
        s[_SL_APPLIED] = d.qfrc_applied.ctypes.data
        s[_SL_TIME] = self._time_addr
        s[_SL_STATE] = self._st.ctypes.data
        s[_SL_PARAM] = self._pa.ctypes.data
        s[_SL_NPARAM] = self._pa.size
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

    # -- stepping ---------------------------------------------------------------------------
    def run_steps(self, m: mujoco.MjModel, d: mujoco.MjData, cmd: float, n_steps: int, cur,
                  varies: bool, ia: int, rate: float, psi_last: float, psi_u: float) -> tuple[float, float]:
        """The plant's step loop for the compiled callback (same servo, current and heading
        unwrapping as :meth:`Plant.step`); returns the new (psi_last, psi_unwrapped)."""
        st = self._st
        h = self.h
        ctrl, act, qpos = d.ctrl, d.act, d.qpos
        mj_step, atan2, pi, two_pi = mujoco.mj_step, math.atan2, math.pi, 2.0 * math.pi
        cn, ce = float(st[_CN]), float(st[_CE])
        for _ in range(n_steps):
            u = (cmd - act[ia]) / h
            ctrl[ia] = rate if u > rate else (-rate if u < -rate else u)
            if varies:
                nn, ne = cur.step(h)
                st[_SN] = (nn - cn) / h
                st[_SE] = (ne - ce) / h
            st[_STAGE] = 0.0
            mj_step(m, d)
            if varies:
                cn, ce = nn, ne
                st[_CN] = cn
                st[_CE] = ce
                st[_SN] = 0.0
                st[_SE] = 0.0
            qw, qx, qy, qz = qpos[3:7].tolist()
            psi = atan2(-2.0 * (qx * qy + qw * qz), 1.0 - 2.0 * (qy * qy + qz * qz))
            dpsi = psi - psi_last
            if dpsi > pi:
                dpsi -= two_pi
            elif dpsi < -pi:
                dpsi += two_pi
            psi_u += dpsi
            psi_last = psi
        st[_STAGE] = -1.0
        return psi_last, psi_u
