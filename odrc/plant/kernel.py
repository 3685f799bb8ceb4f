"""The hull's physics and step, written once: scalar functions that Python runs and numba compiles.

Both hydrodynamics callbacks run :func:`evaluate` at every stage of every MuJoCo step on two
float vectors: the *parameters* ``pa`` (:func:`parameters`, the one derivation from a
:class:`PlantConfig` and the MjModel, at the offsets named below) and the *state* ``st`` of
the run of steps (clock, stage, rudder command, current and its integral, d, heading).  The kernel also
does the once-per-step work, at a step's first stage (:func:`begin_step`: servo command,
current slope, the previous step's heading) and after its last (:func:`end_evaluation`), so
``Plant.step`` hands a whole run of steps to ``mj_step(m, d, n)``.

:mod:`odrc.plant.hydro` calls these functions as they are; :mod:`odrc.plant.fastpath`
compiles them with ``numba.njit`` (no fastmath: same operations, same order, same bits), so
they keep to what both run identically: float and int scalars, indexing, slicing,
unpacking, loops, ``math`` functions, tuples.

Wave loads: mode "disturbance" (``pa[LOAD] = 0``) is d(t) of eq. (11) entering through D;
mode "strip" (``pa[LOAD] = 1``) is the strip-theory load of :mod:`odrc.strip_theory` on the
hull at its live pose (the strip block sits at ``pa[STRIP_AT]``), whose sway force Y and yaw
moment N enter as T^-1 [Y, N] and whose six components are kept in the state slots
``LOAD_X .. LOAD_N`` at every evaluation (for the 6-DOF plant); ``st[D]`` then holds Y.

A new force term is a change here only: name its constants in the parameter layout (the
count in ``range`` checks itself at import), derive them in :func:`parameters` and add the
term to :func:`sway_yaw_acceleration` or :func:`hull_accelerations`.

Frames: world NWU (x north, y west, z up), body FLU (x forward, y port, z up); the model's
sway v and yaw rate r are FRD/NED: v = -y_FLU, r = -r_FLU (see ``mjcf/auv.xml``).

Why prescribe accelerations (the "exact added mass" method)
-----------------------------------------------------------
The sway-yaw model (6)-(7) has a full 2 x 2 mass matrix T (rigid body plus added mass, with
off-diagonal terms); a MuJoCo body has one scalar mass and a diagonal inertia, so no choice of
body mass reproduces T, and an added-mass force computed from the previous step's
acceleration lags one step and is unstable when the added mass exceeds the body mass.  The
model, however, gives the accelerations themselves: (v_dot, r_dot) = rows 1-2 of (7), which
are T^-1 applied to all the forces of (3).  So :func:`evaluate`

1. forms the velocity relative to the water in the body frame, nu_r = R^T (V - v_c), and
   the wave disturbance d(t);
2. builds the desired generalised acceleration qacc_des of every degree of freedom:
   sway and yaw from the model (both the printed and the coefficient model, both
   readings); surge from a first-order speed hold u_r' = (u0 - u_r) / tau_u (thrust minus
   drag); heave from linear damping plus net buoyancy; roll and pitch from restoring
   (omega_n^2 (e_z x k_b), k_b = R^T e_z, i.e. a BG righting moment) and damping; rudder 0
   (the servo adds its own);
3. converts body to MuJoCo coordinates.  The free joint's linear DOFs are the world velocity
   V of the body origin (= COM), so  V' = R (nu_r' + omega x nu_r) + v_c'  -- this contains
   the term of the current turning in the body frame, d/dt (R^T v_c) = -omega x R^T v_c +
   R^T v_c'; the angular DOFs are body-frame rates, whose derivative is prescribed directly.

Six degrees of freedom (``PlantConfig.dof = 6``, ``pa[DOF6] = 1``): step 2 is instead
:func:`odrc.six_dof.scalar_accelerations` (eq. (1) of :mod:`odrc.six_dof`: thrust law,
Table 2 at the actual speed, its heave-pitch mirror, Lamb's added mass, restoring from the
weight and the buoyancy BG above the CG, read from the MJCF site "buoyancy", the stern
planes' depth hold) with the wave load on all six degrees of freedom (:func:`six_dof_qacc`);
in load mode "strip" its hydrodynamic forces act on the velocity relative to the waves'
orbital velocity at the CG (:func:`strip_load`, the last values of :func:`odrc.strip_theory.wave_loads`;
the relative-velocity form of :mod:`odrc.six_dof`); step 3 is the same.  The planar plant
(dof 3) keeps the velocity relative to the current only.

The callback applies it as a force (:mod:`odrc.plant.hydro`).  Because the relative-velocity
equation with the full mass matrix is exact for a neutrally buoyant body in an accelerating
uniform current (Froude-Krylov plus added-mass force = (m + M_A) v_c'), the v_c' term is
physics, not a trick.  The evaluation is a function of (time, state) only, so it is correct
under RK4 (called at every stage) as well as Euler; the wave phases of encounter "follow"
are those of the hull's position at the stage (MuJoCo integrates it) relative to the water,
whose drift is the exact integral of the current (:func:`water_displacement`).
"""

from __future__ import annotations

import math
from math import atan2, cos
from typing import Sequence

import mujoco
import numpy as np

from ..hull_geometry import neutral_spheroid
from ..errors import ConfigError
from ..model import coefficient_matrices, default_yaw_inertia
from ..six_dof import (N_SCALAR, SixDofParams, diffraction_coefficients, scalar_accelerations,
                       scalar_depth_integral_rate, scalar_parameters, six_dof_params)
from ..strip_theory import strip_parameters, wave_loads
from ..wave_kinematics import wave_number
from .config import PlantConfig

# -- parameter layout, declared once: name = offset in pa ---------------------------------------
(A11, A12, A21, A22,            # rows 1-2 of A in (7), the sway-yaw block
 B1, B2, D1, D2,                # rows 1-2 of B (rudder) and D (wave disturbance)
 G10, G11, G12, G13,            # rows 1-2 of G, the quadratic terms
 G20, G21, G22, G23,
 SIGNED,                        # 1.0: reading "signed" (v|v|, ...), 0.0: "squares"
 U0, KU,                        # surge speed hold u_r' = ku (u0 - u_r)
 KW, FZ,                        # heave damping 1 / tau_w and net buoyancy acceleration
 KR, CR, KP, CP,                # roll and pitch restoring omega_n^2 and damping 2 zeta omega_n
 H, NSTAGES, NWAVES,            # timestep (s), stages per step, N
 IQ, IA, RATE,                  # rudder qpos index, servo actuator index, its rate limit (rad/s)
 LOAD, STRIP_AT,                # 1.0: load mode "strip"; offset of the strip block in pa
 TI11, TI12, TI21, TI22,        # T^-1 of (6), row-major, for the strip load [Y, N]
 DOF6, SIX_AT) = range(39)      # 1.0: six degrees of freedom; offset of odrc.six_dof's scalars in pa
STAGE_A = SIX_AT + 1            # 4 x 4, row i = the tableau weights a_i,j of stage i
STAGE_B = STAGE_A + 16          # 4, the weights b_j of the step
STAGE_C = STAGE_B + 4           # 4, stage i is evaluated at t_k + c_i h
WAVES = STAGE_C + 4             # N rows of 5: gain, eps, omega, kappa_n, kappa_e; then the strip block
WAVE_ROW = 5

# -- state layout -------------------------------------------------------------------------------
(T_K, STAGE,                    # step start time (s), stage (-1 = no step)
 CN, CE, SN, SE,                # current north / east at t_k (m/s) and its slope (m/s^2)
 IN, IE,                        # integral of the current north / east from 0 to t_k (m)
 D,                             # wave disturbance at the last evaluation
 CMD,                           # rudder command of the run of steps (rad)
 PSI_LAST, PSI_U, PENDING,      # heading after the last step (rad), unwrapped; 1.0: not yet read
 K, NCUR,                       # steps done in the run, steps of it with a current table
 ZI) = range(16)                # dof 6: the depth hold's integral of (z - z_d) at t_k (m s)
ZF = ZI + 1                     # 4, its integrand at each stage of the step (m)
LOAD_X = ZF + 4                 # 6, the strip load (X, Y, Z, K, M, N) at the last evaluation,
LOAD_Y, LOAD_Z, LOAD_K, LOAD_M, LOAD_N = range(LOAD_X + 1, LOAD_X + 6)  # N, N m, body FRD, about the CG
ORB_U, ORB_V, ORB_W = range(LOAD_X + 6, LOAD_X + 9)   # strip: the waves' orbital velocity at the CG
NSTATE = ORB_W + 1                                    # at the last evaluation (m/s, body FRD)
TWO_PI = 2.0 * math.pi

#: Butcher tableaux (c, a, b) of MuJoCo's integrators (RK4_A, RK4_B of engine_forward.c): the
#: stage times (:func:`stage_time`) and the kernel's own integrated state (:func:`depth_integral`)
TABLEAU = {
    mujoco.mjtIntegrator.mjINT_RK4: ((0.0, 0.5, 0.5, 1.0),
                                     ((), (0.5,), (0.0, 0.5), (0.0, 0.0, 1.0)),
                                     (1 / 6, 1 / 3, 1 / 3, 1 / 6)),
    mujoco.mjtIntegrator.mjINT_EULER: ((0.0,), ((),), (1.0,)),
}


def buoyancy_offset_m(model: mujoco.MjModel) -> float:
    """BG (m): height of the MJCF site "buoyancy" (the centre of buoyancy, in the hull body)
    above the hull's centre of mass, body z (FLU up).  mjcf/auv.xml sets it, the one place."""
    hull = model.body("hull").id
    site = model.site("buoyancy")
    pos = np.asarray(site.pos, dtype=float) - model.body_ipos[hull]
    if int(site.bodyid[0]) != hull or abs(pos[0]) > 1e-12 or abs(pos[1]) > 1e-12 or not pos[2] > 0.0:
        raise ConfigError(f"mjcf site 'buoyancy' = {pos.tolist()} in body {int(site.bodyid[0])}: expected a point "
                          f"(0, 0, BG > 0) above the COM of the hull body ({hull})")
    return float(pos[2])


def six_dof_hull(config: PlantConfig, model: mujoco.MjModel) -> SixDofParams:
    """The 6-DOF parameters of the hull (:func:`odrc.six_dof.six_dof_params`) for ``config`` on
    ``model``: mass, roll inertia and BG from the MJCF, pitch and yaw inertia
    :func:`odrc.model.default_yaw_inertia` (the exact value the model's T holds; the MJCF
    states it rounded to 0.1 kg m^2), u0, reading, net buoyancy and tau_u from the config;
    with ``depth_hold`` the stern planes hold ``start_depth_m``.  Raises :class:`ConfigError` unless its sway-yaw block is the config's model
    (Table 2 with the MJCF's yaw inertia and nonlinear scale 1), so that at u = u0 the
    horizontal plane is that model."""
    hull = model.body("hull").id
    sm = config.model
    iz = default_yaw_inertia(float(model.body_mass[hull]))
    six = six_dof_params(speed_m_s=config.speed_m_s, bg_m=buoyancy_offset_m(model),
                         mass_kg=float(model.body_mass[hull]),
                         inertia_kg_m2=(float(model.body_inertia[hull][0]),) + (iz, iz),
                         reading=sm.reading, net_buoyancy_n=config.net_buoyancy_n,
                         speed_time_constant_s=config.speed_time_constant_s,
                         depth_hold_m=config.start_depth_m if config.depth_hold else None)
    T = six.sway_yaw_mass
    u = sm.speed_m_s
    same = (np.allclose(T, sm.T, rtol=1e-12, atol=0.0)
            and np.allclose(np.linalg.solve(T, u * six.a1_per_speed), sm.A[:2, :2], rtol=1e-9, atol=1e-12)
            and np.allclose(np.linalg.solve(T, u * u * six.b1_per_speed2), sm.B[:2], rtol=1e-9, atol=1e-12)
            and np.allclose(np.linalg.solve(T, six.quadratic), sm.G[:2], rtol=1e-9, atol=1e-12))
    if not same:
        raise ConfigError(f"dof = 6: model {sm.name!r} is not Table 2's coefficient model with the MJCF hull's mass "
                          "and inertia and nonlinear scale 1 (the 6-DOF hull rebuilds it at the actual speed)")
    return six


def parameters(config: PlantConfig, model: mujoco.MjModel) -> np.ndarray:
    """The parameter vector of ``config`` on ``model`` (the layout above; the one derivation).

    Wave phases: theta_i = eps_i + omega_i t - kappa_i . p with p the hull's displacement
    relative to the water (:func:`water_displacement`), kappa_i = k_i e_i, k_i the finite-depth
    wave number of omega_i in water of depth ``seabed_depth_m``
    (:func:`odrc.wave_kinematics.wave_number`) and e_i its propagation direction
    (``WaveConfig.component_directions_rad``), and omega_i the wave frequency for "follow";
    kappa_i = 0 and omega_i = omega_e,i otherwise.  Load mode "strip": the strip block of
    :func:`odrc.strip_theory.strip_parameters` for the hull's spheroid
    (:func:`odrc.hull_geometry.neutral_spheroid`), its axis through the CG (z_axis = 0) and the
    2-D circle's C_a = 1 for dof 3, BG above the CG (z_axis = -BG, FRD) and the hull's own added
    mass as the diffraction mass (:func:`odrc.six_dof.diffraction_coefficients`) for dof 6.  dof 6: then
    :func:`odrc.six_dof.scalar_parameters` of :func:`six_dof_hull` at ``pa[SIX_AT]``.
    """
    if (model.nv, model.nq, model.nu, model.na) != (7, 8, 1, 1):
        raise ValueError(f"model: expected nv, nq, nu, na = 7, 8, 1, 1 (free hull, rudder hinge and servo), "
                         f"got {model.nv}, {model.nq}, {model.nu}, {model.na}")
    sm, wv = config.model, config.wave
    six = config.dof == 6
    n = wv.n
    pa = np.zeros(WAVES + WAVE_ROW * n)
    pa[A11:A22 + 1] = np.asarray(sm.A[:2, :2], dtype=float).ravel()
    pa[[B1, B2]] = sm.B[:2]
    pa[[D1, D2]] = sm.D[:2]
    pa[G10:G13 + 1] = sm.G[0]
    pa[G20:G23 + 1] = sm.G[1]
    pa[SIGNED] = 1.0 if sm.reading == "signed" else 0.0
    pa[U0], pa[KU] = config.speed_m_s, 1.0 / config.speed_time_constant_s
    if not six:     # the planar plant's prescribed heave, roll and pitch
        pa[KW] = 1.0 / config.heave_time_constant_s
        # heave mass incl. added mass: body of revolution, heave = sway, m - 1/2 rho L^3 Y'vdot
        pa[FZ] = config.net_buoyancy_n / coefficient_matrices(config.speed_m_s).T[0, 0]
        wr, wp = 2 * math.pi / config.roll_period_s, 2 * math.pi / config.pitch_period_s
        zeta = config.roll_pitch_damping_ratio
        pa[KR], pa[CR] = wr * wr, 2 * zeta * wr
        pa[KP], pa[CP] = wp * wp, 2 * zeta * wp
    follow = wv.encounter == "follow"
    c, a, b = TABLEAU[model.opt.integrator]
    pa[H], pa[NSTAGES], pa[NWAVES] = float(model.opt.timestep), len(b), n
    for i, row in enumerate(a):
        pa[STAGE_A + 4 * i:STAGE_A + 4 * i + len(row)] = row
    pa[STAGE_B:STAGE_B + len(b)] = b
    pa[IQ] = int(model.jnt_qposadr[model.joint("rudder").id])
    pa[IA], pa[RATE] = model.actuator("rudder_servo").id, config.rudder_rate_rad_s
    pa[STAGE_C:STAGE_C + len(c)] = c
    w = np.array(wv.frequencies_rad_s, dtype=float)
    omega = w if follow else config.encounter_frequencies()
    chi = wv.component_directions_rad
    kappa = wave_number(w, config.seabed_depth_m) if follow else np.zeros(n)
    pa[WAVES:] = np.column_stack([wv.gains, wv.phases_rad, omega, kappa * np.cos(chi), kappa * np.sin(chi)]).ravel()
    hull = six_dof_hull(config, model) if six else None
    blocks = [pa]
    if wv.load == "strip":
        pa[LOAD], pa[STRIP_AT] = 1.0, pa.size
        pa[TI11:TI22 + 1] = np.linalg.inv(sm.T).ravel()
        ca, cv = diffraction_coefficients(hull) if six else (1.0, None)
        blocks.append(strip_parameters(neutral_spheroid(), wv.amplitudes_m, w, wv.phases_rad, chi,
                                       config.seabed_depth_m, n_strips=wv.strips,
                                       z_axis_m=-hull.bg_m if six else 0.0, added_mass_coefficient=ca,
                                       vertical_added_mass_coefficient=cv, ramp_s=wv.effective_ramp_s))
    if six:
        pa[DOF6], pa[SIX_AT] = 1.0, sum(blk.size for blk in blocks)
        blocks.append(scalar_parameters(hull))
    return pa if len(blocks) == 1 else np.concatenate(blocks)


def wrap_angle(a: float) -> float:
    """a wrapped to [-pi, pi)."""
    return (a + math.pi) % TWO_PI - math.pi


def initial_state(psi0: float) -> list[float]:
    """The state before the first step, heading psi0 (rad); stage -1: evaluations outside a
    run of steps change nothing."""
    st = [0.0] * NSTATE
    st[STAGE] = -1.0
    st[PSI_LAST], st[PSI_U] = wrap_angle(psi0), float(psi0)
    return st


def wave_rows(pa: np.ndarray) -> np.ndarray:
    """(gain, eps, omega, kappa_n, kappa_e) of each wave component, (N, 5): a view into the
    array ``pa`` (the Python callback iterates a list of tuples made from it once)."""
    n = int(pa[NWAVES])
    return pa[WAVES:WAVES + WAVE_ROW * n].reshape((n, WAVE_ROW))


def stage_time(pa, st, stage: int) -> float:
    """Simulation time of the evaluation in progress (s): t_k + c_i h at stage i, t_k outside a step.

    This is MuJoCo's own arithmetic (engine_forward.c, read in the 3.x source): mj_RungeKutta
    sets ``d->time = T[i-1] = time + C[i-1]*h`` with C the row sums of RK4_A (exactly 0.5,
    0.5, 1), Euler evaluates once at ``d->time`` and mj_advance ends every step with
    ``d->time += h``.  c_i h is exact (c_i is 0, 1/2 or 1), so the sum is rounded once, with
    or without FMA: the time is MuJoCo's to the bit, and the compiled callback needs no access
    to ``mjData.time``.  For the MuJoCo actually installed, tests/test_plant_fastpath.py
    compares every evaluation with ``d.time``, and ``Plant.step`` raises if the clocks ever
    part at a step's end.
    """
    if stage < 0:
        return st[T_K]
    return st[T_K] + pa[STAGE_C + stage] * pa[H]


def water_displacement(st, qpos, dt: float) -> tuple[float, float]:
    """(dn, de): the hull's horizontal displacement relative to the water since t = 0 (m, NED),
    at time t_k + dt of the step: its position (MuJoCo's qpos at this stage; the hull starts at
    the origin, ``Plant``) less the integral of the current, exact for the current's piecewise
    linear course (CN + SN dt over the step).  The waves ride on the current, so theta_i =
    eps_i + omega_i t - kappa_i . (dn, de) (:func:`parameters`): its rate is the encounter
    frequency omega_i - kappa_i . V_rel with the live heading and speed, integrated by MuJoCo
    with the hull itself."""
    cn_int = st[IN] + dt * (st[CN] + 0.5 * st[SN] * dt)
    ce_int = st[IE] + dt * (st[CE] + 0.5 * st[SE] * dt)
    return qpos[0] - cn_int, -qpos[1] - ce_int


def wave_disturbance(t: float, dn: float, de: float, waves) -> float:
    """d = sum gain_i cos(eps_i + omega_i t - kappa_i . (dn, de)) (eq. (11)) at this evaluation."""
    dd = 0.0
    for g, e, w, kn, ke in waves:
        dd += g * cos(e + w * t - kn * dn - ke * de)
    return dd


def depth_integral(pa, six, st, stage: int, depth: float) -> float:
    """dof 6: the depth hold's integrator I (m s) at this evaluation, the kernel's own
    integrated state: I(t_k) + h sum_j a_i,j f_j at stage i (the integrator's own tableau, as
    MuJoCo integrates the hull), and its rate f_i at this stage's depth
    (:func:`odrc.six_dof.scalar_depth_integral_rate` of the 6-DOF scalars ``six``) recorded as
    the stage's; outside a step (stage -1) I(t_k), unchanged.  :func:`end_evaluation` advances
    I with the weights b."""
    zi = st[ZI]
    if stage > 0:
        acc = 0.0
        for j in range(stage):
            acc += pa[STAGE_A + 4 * stage + j] * st[ZF + j]
        zi += pa[H] * acc
    if stage >= 0:
        st[ZF + stage] = scalar_depth_integral_rate(six, depth, zi)
    return zi


def unwrap_heading(st, qpos) -> None:
    """Read the heading after a step: NED psi = -yaw from the hull quaternion (w, x, y, z) at
    qpos[3:7], and psi_u += its change wrapped to [-pi, pi]."""
    qw, qx, qy, qz = qpos[3], qpos[4], qpos[5], qpos[6]
    psi = atan2(-2.0 * (qx * qy + qw * qz), 1.0 - 2.0 * (qy * qy + qz * qz))
    dpsi = psi - st[PSI_LAST]
    if dpsi > math.pi:
        dpsi -= TWO_PI
    elif dpsi < -math.pi:
        dpsi += TWO_PI
    st[PSI_U] = st[PSI_U] + dpsi
    st[PSI_LAST] = psi
    st[PENDING] = 0.0


def begin_step(pa, st, qpos, act, ctrl, currents) -> None:
    """At a step's stage 0 (its state is the previous step's result): read the previous
    step's heading, set the servo's rate command and the current's slope over the step.

    Servo: the actuator integrates ctrl into its setpoint act, so ctrl = (cmd - act) / h
    clipped to +-rate reaches the command in one step when the rate limit allows.  Current:
    linear from (CN, CE) at t_k to the table's value at t_k + h.
    """
    if st[PENDING] != 0.0:
        unwrap_heading(st, qpos)
    ia, h, rate = int(pa[IA]), pa[H], pa[RATE]
    u = (st[CMD] - act[ia]) / h
    ctrl[ia] = rate if u > rate else (-rate if u < -rate else u)
    k = int(st[K])
    if k < st[NCUR]:
        st[SN] = (currents[2 * k] - st[CN]) / h
        st[SE] = (currents[2 * k + 1] - st[CE]) / h


def end_evaluation(pa, st, stage: int, currents) -> None:
    """Move on to the next stage; after the step's last, advance t_k by h (``d->time += h``),
    the current's integral over the step and the current to the table's value, and start the
    next step at stage 0 (the plant sets -1 after its run of steps)."""
    if stage < 0:
        return
    ns = int(pa[NSTAGES])
    if stage + 1 < ns:
        st[STAGE] = stage + 1.0
        return
    h = pa[H]
    if pa[DOF6] != 0.0:
        acc = 0.0
        for j in range(ns):
            acc += pa[STAGE_B + j] * st[ZF + j]
        st[ZI] = st[ZI] + h * acc
    st[IN] = st[IN] + h * (st[CN] + 0.5 * st[SN] * h)
    st[IE] = st[IE] + h * (st[CE] + 0.5 * st[SE] * h)
    st[T_K] = st[T_K] + h
    k = int(st[K])
    if k < st[NCUR]:
        st[CN], st[CE] = currents[2 * k], currents[2 * k + 1]
        st[SN] = st[SE] = 0.0
    st[K] = k + 1.0
    st[PENDING] = 1.0
    st[STAGE] = 0.0


def sway_yaw_acceleration(pa, v: float, r: float, delta: float, d: float) -> tuple[float, float]:
    """(v', r') of rows 1-2 of (7), NED/FRD, for sway v (m/s), yaw rate r (rad/s), rudder delta
    (rad) and wave disturbance d: T^-1 applied to all the forces of (3)."""
    # one slice of the contiguous block, not 17 look-ups: the Python callback's hot spot
    a11, a12, a21, a22, b1, b2, d1, d2, g10, g11, g12, g13, g20, g21, g22, g23, signed = pa[A11:SIGNED + 1]
    if signed != 0.0:
        av, ar = abs(v), abs(r)
        f0, f1, f2, f3 = v * av, r * ar, v * ar, av * r
    else:
        f0, f1 = v * v, r * r
        f2 = f3 = v * r
    vdot = a11 * v + a12 * r + b1 * delta + d1 * d + g10 * f0 + g11 * f1 + g12 * f2 + g13 * f3
    rdot = a21 * v + a22 * r + b2 * delta + d2 * d + g20 * f0 + g21 * f1 + g22 * f2 + g23 * f3
    return vdot, rdot


def strip_load(pa, st, t: float, dn: float, de: float, R: Sequence[float], wx: float, wy: float, vel, qpos):
    """Load mode "strip": :func:`odrc.strip_theory.wave_loads` at the live pose, the load
    stored in ``st[LOAD_X:LOAD_N + 1]`` (N, N m, body FRD, about the CG) and the waves' orbital
    velocity at the CG in ``st[ORB_U:ORB_W + 1]`` (m/s, body FRD).

    MuJoCo's hull pose is converted to the strip theory's frames: rotation FRD -> NED =
    diag(1, -1, -1) R diag(1, -1, -1) from R (FLU -> NWU), depth = -z of the origin (the CG),
    velocity relative to the water (wx, -wy, -vz) NED from (wx, wy) NWU, rates (p, -q, -r).
    Returns (X, Y, Z, K, M, N, u_orb, v_orb, w_orb).
    """
    rn = (R[0], -R[1], -R[2], -R[3], R[4], R[5], -R[6], R[7], R[8])
    fx, fy, fz, mk, mm, mn, uo, vo, wo = wave_loads(pa, int(pa[STRIP_AT]), t, dn, de, rn, -qpos[2],
                                                    wx, -wy, -vel[2], vel[3], -vel[4], -vel[5])
    st[LOAD_X], st[LOAD_Y], st[LOAD_Z] = fx, fy, fz
    st[LOAD_K], st[LOAD_M], st[LOAD_N] = mk, mm, mn
    st[ORB_U], st[ORB_V], st[ORB_W] = uo, vo, wo
    return fx, fy, fz, mk, mm, mn, uo, vo, wo


def hull_accelerations(pa, R: Sequence[float], ur: float, vr: float, wr: float, p: float, q: float,
                       rr: float, vdot: float, rdot: float, sn: float, se: float):
    """qacc_des (7 values, MuJoCo coordinates; steps 2-3 of the module's description) from the
    body velocity relative to the water nu_r = (ur, vr, wr), the rates (p, q, rr), FLU, the
    model's (v', r'), FRD, and the current's slope (sn, se), NED."""
    u0, ku, kw, fz, kr, cr, kp, cp = pa[U0:CP + 1]
    ax = ku * (u0 - ur) + q * wr - rr * vr
    ay = -vdot + rr * ur - p * wr
    az = -kw * wr + p * vr - q * ur
    return (R[0] * ax + R[1] * ay + R[2] * az + sn,
            R[3] * ax + R[4] * ay + R[5] * az - se,
            R[6] * ax + R[7] * ay + R[8] * az + fz,
            -kr * R[7] - cr * p,
            kp * R[6] - cp * q,
            -rdot, 0.0)


def six_dof_qacc(six, R: Sequence[float], ur: float, vr: float, wr: float, p: float, q: float, rr: float,
                 delta: float, depth: float, sn: float, se: float, fx: float, fy: float, fz: float,
                 mk: float, mm: float, mn: float, uo: float = 0.0, vo: float = 0.0, wo: float = 0.0,
                 zint: float = 0.0):
    """qacc_des (7 values) of the 6-DOF hull (``pa[DOF6] = 1``; ``six`` = its scalars,
    ``pa[SIX_AT:SIX_AT + N_SCALAR]``): nu' of
    :func:`odrc.six_dof.scalar_accelerations` (eq. (1) of :mod:`odrc.six_dof`, FRD) for the
    FLU relative velocity (ur, vr, wr) and rates (p, q, rr), rudder delta, CG depth (m, for
    the depth hold) and the external
    load (fx .. mn; FRD, about the CG) and the waves' orbital velocity (uo, vo, wo; FRD, at the
    CG: the hydrodynamic forces act on the velocity relative to it), converted as in :func:`hull_accelerations`:
    nu_r' (FLU) = (u', -v', -w'), V' = R (nu_r' + omega x nu_r) + v_c', angular (p', -q', -r').
    The attitude enters through the third row of R as it is: (sin theta, cos theta sin phi,
    cos theta cos phi) = (R[6], R[7], R[8]).  Gravity and buoyancy are both in (1) (MuJoCo's
    own gravity is cancelled by qfrc_bias)."""
    ud, vd, wd, pd, qd, rd = scalar_accelerations(six, ur, -vr, -wr, p, -q, -rr, R[6], R[7], R[8],
                                                  delta, fx, fy, fz, mk, mm, mn, depth, uo, vo, wo, zint)
    ax = ud + q * wr - rr * vr
    ay = -vd + rr * ur - p * wr
    az = -wd + p * vr - q * ur
    return (R[0] * ax + R[1] * ay + R[2] * az + sn,
            R[3] * ax + R[4] * ay + R[5] * az - se,
            R[6] * ax + R[7] * ay + R[8] * az,
            pd, -qd, -rd, 0.0)


def evaluate(pa, st, waves, R: Sequence[float], vel: Sequence[float], qpos, act, ctrl, currents):
    """One evaluation of the callback: qacc_des (7 values) for the hull state (R = xmat of the
    hull, row-major; vel, qpos, act, ctrl: MuJoCo's arrays), updating the state ``st``.

    ``currents`` holds (north, east) at the end of each of the first ``st[NCUR]`` steps of the
    run (m/s); the current stays at (CN, CE) after them.
    """
    stage = int(st[STAGE])
    if stage == 0:
        begin_step(pa, st, qpos, act, ctrl, currents)
    t = stage_time(pa, st, stage)
    dt = t - st[T_K]
    sn, se = st[SN], st[SE]
    # current at t (NED -> NWU: piecewise linear over the step) and the velocity relative to it
    wx = vel[0] - (st[CN] + sn * dt)
    wy = vel[1] + (st[CE] + se * dt)
    vz = vel[2]
    # body frame (FLU): nu_r = R^T (V - v_c)
    ur = R[0] * wx + R[3] * wy + R[6] * vz
    vr = R[1] * wx + R[4] * wy + R[7] * vz
    wr = R[2] * wx + R[5] * wy + R[8] * vz
    dn, de = water_displacement(st, qpos, dt)
    if pa[DOF6] != 0.0:
        if pa[LOAD] != 0.0:
            fx, fy, fz, mk, mm, fn, uo, vo, wo = strip_load(pa, st, t, dn, de, R, wx, wy, vel, qpos)
            dd = fy
        else:
            dd = wave_disturbance(t, dn, de, waves)
            fx = fz = mk = mm = 0.0
            fy = fn = dd            # the paper's d: (0, d, 0, 0, 0, d), D = T^-1 [1 1]^T
            uo = vo = wo = 0.0      # no wave kinematics: still water
        o = int(pa[SIX_AT])
        six = pa[o:o + N_SCALAR]        # one slice for the integrator and the accelerations
        zint = depth_integral(pa, six, st, stage, -qpos[2])
        end_evaluation(pa, st, stage, currents)
        st[D] = dd
        return six_dof_qacc(six, R, ur, vr, wr, vel[3], vel[4], vel[5], qpos[int(pa[IQ])], -qpos[2], sn, se,
                            fx, fy, fz, mk, mm, fn, uo, vo, wo, zint)
    if pa[LOAD] != 0.0:
        fx, fy, fz, mk, mm, fn, _, _, _ = strip_load(pa, st, t, dn, de, R, wx, wy, vel, qpos)
        dd = fy
        vdot, rdot = sway_yaw_acceleration(pa, -vr, -vel[5], qpos[int(pa[IQ])], 0.0)
        vdot += pa[TI11] * fy + pa[TI12] * fn
        rdot += pa[TI21] * fy + pa[TI22] * fn
        end_evaluation(pa, st, stage, currents)
        st[D] = dd
    else:
        dd = wave_disturbance(t, dn, de, waves)
        end_evaluation(pa, st, stage, currents)
        st[D] = dd
        vdot, rdot = sway_yaw_acceleration(pa, -vr, -vel[5], qpos[int(pa[IQ])], dd)
    return hull_accelerations(pa, R, ur, vr, wr, vel[3], vel[4], vel[5], vdot, rdot, sn, se)
