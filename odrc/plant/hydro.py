"""Hydrodynamics of the hull as a MuJoCo control callback that prescribes exact accelerations.

Frames: world NWU (x north, y west, z up), body FLU (x forward, y port, z up); the model's
sway v and yaw rate r are FRD/NED: v = -y_FLU, r = -r_FLU (see ``mjcf/auv.xml``).

Why prescribe accelerations (the "exact added mass" method)
-----------------------------------------------------------
The sway-yaw model (6)-(7) has a full 2 x 2 mass matrix T (rigid body plus added mass, with
off-diagonal terms); a MuJoCo body has one scalar mass and a diagonal inertia, so no choice of
body mass reproduces T, and an added-mass force computed from the previous step's
acceleration lags one step and is unstable when the added mass exceeds the body mass.  The
model, however, gives the accelerations themselves: (v_dot, r_dot) = rows 1-2 of (7), which
are T^-1 applied to all the forces of (3).  So the callback

1. reads the state, forms the velocity relative to the water in the body frame,
   nu_r = R^T (V - v_c), and the wave disturbance d(t);
2. builds the desired generalised acceleration qacc_des of every degree of freedom:
   sway and yaw from ``SwayYawModel`` (both the printed and the coefficient model, both
   readings); surge from a first-order speed hold u_r' = (u0 - u_r) / tau_u (thrust minus
   drag); heave from linear damping plus net buoyancy; roll and pitch from restoring
   (omega_n^2 (e_z x k_b), k_b = R^T e_z, i.e. a BG righting moment) and damping; rudder 0
   (the servo adds its own);
3. converts body to MuJoCo coordinates.  The free joint's linear DOFs are the world velocity
   V of the body origin (= COM), so  V' = R (nu_r' + omega x nu_r) + v_c'  -- this contains
   the term of the current turning in the body frame, d/dt (R^T v_c) = -omega x R^T v_c +
   R^T v_c'; the angular DOFs are body-frame rates, whose derivative is prescribed directly;
4. applies ``qfrc_applied = M(q) qacc_des + qfrc_bias`` with MuJoCo's own mass matrix
   (``mj_mulM``, which includes the rudder and its armature) and bias (gravity, Coriolis and
   centrifugal terms, already computed when the control callback runs).

MuJoCo then solves M qacc = qfrc_applied - qfrc_bias + qfrc_actuator + qfrc_passive +
qfrc_constraint.  The hull rows of qfrc_actuator and qfrc_passive are zero (the servo and the
hinge damping act on the rudder DOF only; MuJoCo's fluid model is off), so without contact
qacc = qacc_des + M^-1 [0 .. 0, tau_rudder].  The only residual is the rudder's own
acceleration fed through the rudder body's inertia, (M^-1)_hull,rudder tau ~ (I_rudder / I_z)
q_rudder'' = 7e-10 q_rudder''; q_rudder'' peaks at about 70 rad/s^2 while the servo starts or
stops slewing, so the yaw acceleration error is below 1e-7 rad/s^2 (measured in the tests).
Seabed contact forces still act physically, on top of the prescribed motion.  Because the
relative-velocity equation with the full mass matrix is exact for a neutrally buoyant body in
an accelerating uniform current (Froude-Krylov plus added-mass force = (m + M_A) v_c'), the
v_c' term is physics, not a trick.

Integrator: the callback is a function of (time, state) only, so it is correct under RK4
(called at every stage) as well as Euler.  The wave phases for encounter "follow" are part of
the integrated state: the callback records the stage values of the encounter projection and
the plant advances the phases with the same Butcher tableau (see :class:`Hydrodynamics`).

Callbacks are process-global: :func:`installed` installs one, refuses a second (raises
:class:`PlantBusyError`) and restores the previous callback in ``finally``.  While installed,
calls for any other MjData are passed to the previous callback unchanged.

This closure is the reference implementation.  ``odrc.plant.fastpath`` compiles the same
arithmetic with numba into a C callback (``PlantConfig.callback``, default "auto" = compiled
when numba is importable); a change to the physics here must be made there too
(tests/test_plant_fastpath.py compares the two step by step).
"""

from __future__ import annotations

import contextlib
import math
import threading
from typing import Callable, Iterator

import mujoco
import numpy as np

from ..errors import OdrcError
from ..model import GRAVITY_M_S2, coefficient_matrices
from .config import PlantConfig

#: RK4 tableau (MuJoCo's classic RK4): stage times c, stage weights a (lower triangle), b.
_TABLEAU = {
    mujoco.mjtIntegrator.mjINT_RK4: ((0.0, 0.5, 0.5, 1.0),
                                     ((), (0.5,), (0.0, 0.5), (0.0, 0.0, 1.0)),
                                     (1 / 6, 1 / 3, 1 / 3, 1 / 6)),
    mujoco.mjtIntegrator.mjINT_EULER: ((0.0,), ((),), (1.0,)),
}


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


def active_owner() -> object | None:
    """The object whose callback is installed, or None."""
    return _owner


class Hydrodynamics:
    """State and constants of the hydrodynamics callback for one (MjModel, MjData) pair.

    Call protocol (the plant's step loop): ``begin_step(t_k)``; set the current ``cn, ce``
    (NED, at t_k) and its slope ``sn, se`` over the step (piecewise linear in time);
    ``mujoco.mj_step``; ``end_step(h)``.  
    Wave phases.  theta_i' = omega_i - kappa_i P(t), with P = V_rel . e_wave the same scalar
    for every component (kappa_i = omega_i^2 / g for "follow", 0 and omega_i = omega_e,i
    otherwise), so theta_i(t) = eps_i + omega_i t - kappa_i S(t) with one integrated scalar
    S' = P.  S is advanced with the integrator's own Butcher tableau from the stage values
    of P that the callback records, i.e. exactly as MuJoCo integrates the hull state.

    The callback is ``self.callback``.  Attributes written by every call: ``d`` (wave disturbance at the evaluated stage),
    ``qacc_des`` (nv,) (desired generalised acceleration).
    """

    def __init__(self, config: PlantConfig, model: mujoco.MjModel, data: mujoco.MjData,
                 hull_body: int, rudder_qpos: int, previous: Callable | None = None) -> None:
        self.config = config
        self.data = data
        self.previous = previous
        wv = config.wave
        self.follow = wv.encounter == "follow"
        self.eps = list(wv.phases_rad)
        if self.follow:
            self.omega = list(wv.frequencies_rad_s)
            self.kappa = [w * w / GRAVITY_M_S2 for w in wv.frequencies_rad_s]
        else:
            self.omega = config.encounter_frequencies().tolist()
            self.kappa = [0.0] * wv.n
        self.cos_chi = math.cos(wv.direction_rad)
        self.sin_chi = math.sin(wv.direction_rad)
        c, a, b = _TABLEAU[model.opt.integrator]
        self.stage_a, self.stage_b = a, b
        self.h = float(model.opt.timestep)
        # mutable per-step state
        self.t_k = 0.0
        self.S = 0.0
        self.stage: int | None = None
        self.proj = [0.0] * len(b)
        self.cn = self.ce = self.sn = self.se = 0.0
        self.d = 0.0
        self.qacc_des = np.zeros(model.nv)
        if model.nv != 7:
            raise ValueError(f"model: expected nv = 7 (free hull + rudder hinge), got {model.nv}")
        #: the function to install with mujoco.set_mjcb_control
        self.callback = self._make_callback(config, model, data, hull_body, rudder_qpos)

    #: True when the compiled callback (odrc.plant.fastpath) is installed and the plant must
    #: step with ``run_steps``; always False here
    compiled_active = False

    def activate(self, previous: Callable | None) -> Callable:
        """The callback to install, given the one installed before (see :func:`installed`)."""
        self.previous = previous
        return self.callback

    def deactivate(self) -> None:
        """After the previous callback was restored (nothing to do for the Python callback)."""

    # -- per step, from the plant -------------------------------------------------------
    def begin_step(self, t_k: float) -> None:
        """Before ``mj_step`` at time t_k (the plant inlines this and :meth:`end_step`)."""
        self.t_k = t_k
        self.stage = 0

    def end_step(self, h: float) -> None:
        """After ``mj_step``: advance S over the step with the stage values of P."""
        if self.follow:
            self.S += h * sum(bi * pi for bi, pi in zip(self.stage_b, self.proj))
        self.stage = None

    def phases(self, t: float) -> list[float]:
        """theta_i at a step boundary ``t`` (rad)."""
        S = self.S
        return [e + w * t - k * S for e, w, k in zip(self.eps, self.omega, self.kappa)]

    def encounter_projection(self) -> float:
        """P = V_rel . e_wave (m/s) now: horizontal velocity relative to the water along the waves."""
        qv = self.data.qvel
        return (qv[0] - self.cn) * self.cos_chi - (qv[1] + self.ce) * self.sin_chi

    # -- the callback ---------------------------------------------------------------------
    def _make_callback(self, config: PlantConfig, model: mujoco.MjModel, data: mujoco.MjData,
                       hull_body: int, iq_rudder: int) -> Callable:
        """Build the callback as a closure over precomputed constants (scalar math: for
        vectors of 3 plain floats are several times faster than small numpy operations)."""
        sm = config.model
        (a11, a12), (a21, a22) = sm.A[:2, :2].tolist()
        b1, b2 = sm.B[:2].tolist()
        d1, d2 = sm.D[:2].tolist()
        g10, g11, g12, g13 = sm.G[0].tolist()
        g20, g21, g22, g23 = sm.G[1].tolist()
        signed = sm.reading == "signed"
        u0 = config.speed_m_s
        ku = 1.0 / config.speed_time_constant_s
        kw = 1.0 / config.heave_time_constant_s
        wr_, wp_ = 2 * math.pi / config.roll_period_s, 2 * math.pi / config.pitch_period_s
        zeta = config.roll_pitch_damping_ratio
        kr, cr = wr_ * wr_, 2 * zeta * wr_
        kp, cp = wp_ * wp_, 2 * zeta * wp_
        # heave mass incl. added mass: body of revolution, heave = sway, m - 1/2 rho L^3 Y'vdot
        fz = config.net_buoyancy_n / coefficient_matrices(config.speed_m_s).T[0, 0]
        waves = list(zip(config.wave.gains, self.eps, self.omega, self.kappa))
        follow = self.follow
        cos_chi, sin_chi = self.cos_chi, self.sin_chi
        stage_a, proj, h = self.stage_a, self.proj, self.h
        xmat, qvel, qpos = data.xmat[hull_body], data.qvel, data.qpos
        qacc_des = self.qacc_des
        res = np.zeros(model.nv)
        bias, applied = data.qfrc_bias, data.qfrc_applied
        mulM, add, cos = mujoco.mj_mulM, np.add, math.cos
        me = self

        def callback(m, d):
            if d is not data:
                if me.previous is not None:
                    me.previous(m, d)
                return
            t = d.time
            R00, R01, R02, R10, R11, R12, R20, R21, R22 = xmat.tolist()
            vx, vy, vz, p, q, rr, _ = qvel.tolist()
            # current at t (NED -> NWU) and the velocity relative to the water, world frame
            dt = t - me.t_k
            sn, se = me.sn, me.se
            wx = vx - (me.cn + sn * dt)
            wy = vy + (me.ce + se * dt)
            # body frame (FLU): nu_r = R^T (V - v_c)
            ur = R00 * wx + R10 * wy + R20 * vz
            vr = R01 * wx + R11 * wy + R21 * vz
            wr = R02 * wx + R12 * wy + R22 * vz
            # wave disturbance d = sum gain_i cos(eps_i + omega_i t - kappa_i S(t))
            dd = 0.0
            stage = me.stage
            if waves:
                S = me.S
                if follow:
                    if stage is not None:
                        a = stage_a[stage]
                        if a:
                            S += h * sum(ai * pi for ai, pi in zip(a, proj))
                        proj[stage] = wx * cos_chi - wy * sin_chi
                    for g, e, w, k in waves:
                        dd += g * cos(e + w * t - k * S)
                else:
                    for g, e, w, _k in waves:
                        dd += g * cos(e + w * t)
            if stage is not None:
                me.stage = stage + 1
            me.d = dd
            # sway-yaw model, rows 1-2 of (7), NED/FRD: v = -vr, r = -rr
            v, r = -vr, -rr
            delta = qpos[iq_rudder]
            if signed:
                av, ar = abs(v), abs(r)
                f0, f1, f2, f3 = v * av, r * ar, v * ar, av * r
            else:
                f0, f1 = v * v, r * r
                f2 = f3 = v * r
            vdot = a11 * v + a12 * r + b1 * delta + d1 * dd + g10 * f0 + g11 * f1 + g12 * f2 + g13 * f3
            rdot = a21 * v + a22 * r + b2 * delta + d2 * dd + g20 * f0 + g21 * f1 + g22 * f2 + g23 * f3
            # desired body accelerations (FLU) nu_r' + omega x nu_r
            ax = ku * (u0 - ur) + q * wr - rr * vr
            ay = -vdot + rr * ur - p * wr
            az = -kw * wr + p * vr - q * ur
            # world: V' = R (nu_r' + omega x nu_r) + v_c' (+ net buoyancy); angular: body rates
            qacc_des[:] = [R00 * ax + R01 * ay + R02 * az + sn,
                           R10 * ax + R11 * ay + R12 * az - se,
                           R20 * ax + R21 * ay + R22 * az + fz,
                           -kr * R21 - cr * p,      # roll: omega_n^2 (e_z x k_b)_x, k_b = R^T e_z
                           kp * R20 - cp * q,       # pitch: omega_n^2 (e_z x k_b)_y
                           -rdot, 0.0]   # rudder: the servo adds its own
            # qfrc_applied = M qacc_des + qfrc_bias
            mulM(m, d, res, qacc_des)
            add(res, bias, out=applied)

        return callback
