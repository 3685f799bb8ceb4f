"""Six-degree-of-freedom equations of motion of the hull, in Fossen's matrix form.

    M nu' + C(nu) nu + D(nu) nu + g(eta) = tau,        eta' = J(eta) nu            (1)

(Fossen, *Handbook of Marine Craft Hydrodynamics and Motion Control*, 2nd ed., 2021, the
six-DOF model of ch. 7-8; the chapter of each part is cited at its function).  Pure mathematics
(numpy, scipy, math): no MuJoCo.  Frames: eta = (x, y, z, phi, theta, psi) NED, nu = (u, v, w, p,
q, r) body FRD, relative to the water; origin at the centre of gravity CG (the MJCF body
origin), centre of buoyancy CB a distance BG above it.

What each degree of freedom is made of (details and sources in :class:`SixDofParams`):

* **Horizontal plane (sway v, yaw r): the paper's model, exactly.**  The sway-yaw block of M
  is T of eq. (6) (:func:`odrc.model.coefficient_matrices`, Table 2 plus the rigid body), and
  the sway force and yaw moment are those of eq. (3) made dimensional at the *actual* surge
  speed u: A1 scales with u (each of its terms is a coefficient times u, including the
  rigid-body -m u r), B1 with u^2, the quadratic terms N are speed-independent.  Table 2's
  derivatives already contain every term of C(nu) nu of these two rows that is made of u,
  v and r alone (the rigid-body m u r, the added-mass X_udot u r and the Munk moment
  (A22 - A11) u v, which is in N'v): those terms, C(nu_h) nu_h with nu_h = (u, v, 0, 0, 0,
  r), are therefore added back into the hydrodynamic force (:func:`hydrodynamic_forces`), so
  that they cancel and are not counted twice.  At w = p = q = 0 the sway and yaw rows of (1)
  are then T^-1 (A1(u) [v r]^T + B1(u) delta + n(v, r)), which at u = u0 is rows 1-2 of (7).
* **Vertical plane (heave w, pitch q): the axisymmetric mirror of Table 2.**  The hull is a
  body of revolution with a cruciform tail, so its linear and quadratic heave-pitch
  derivatives are those of sway-yaw under the rotation of the body by 90 degrees about x,
  (v, r, Y, N) -> (w, -q, Z, -M) in FRD: Z_uw = Y_uv, Z_uq = -Y_ur, M_uw = -N_uv, M_uq =
  N_ur, Z_w|w| = Y_v|v|, Z_q|q| = -Y_r|r|, M_w|w| = -N_v|v|, M_q|q| = N_r|r| (Fossen 2021,
  ch. 8; Prestero's 2001 REMUS model uses the same symmetry).  This is the only identified
  data for this hull; it includes the fin lift, the hull's cross-flow drag and, through the
  mirror of N'v, the pitch Munk moment (A33 - A11) u w, so that term of C_A is compensated
  in the same way as in the horizontal plane (C(nu_v) nu_v with nu_v = (u, 0, w, 0, q, 0)).
  The *added mass* in heave and pitch is Lamb's (the issue's choice: the hull's geometry,
  :mod:`odrc.hull_geometry`), not the mirror of T.  The stern planes, the mirror of the
  rudder (Z_delta = Y_delta, M_delta = -N_delta), are driven by a depth hold
  (:func:`stern_plane_angle`, LOS depth guidance with integral action and a PD pitch loop),
  when the parameters give a depth to hold; else they are held at zero.
* **Surge**: M11 = m + A11 (Lamb's k1); propeller thrust minus the resistance X_u|u| u|u|
  (Hoerner's drag of a streamlined body of revolution), with the thrust from a
  feed-forward + proportional speed law (:func:`thrust_law`) that holds u0; the full
  C(nu) nu of this row (centripetal terms m v r etc.) acts.
* **Roll**: Ix + A44 with A44 = 0 (a body of revolution turning about its axis displaces no
  fluid; the fins' contribution is neglected), restoring W BG sin(phi) cos(theta) (g(eta)),
  linear damping from a damping ratio and quadratic damping of the fins' cross-flow.  The
  roll row of C_A(nu) nu, (A33 - A22) v w + (A66 - A55) q r + (A26 + A35)(q v - r w), is zero
  for a body of revolution (A33 = A22, A55 = A66, A35 = -A26); ours is not zero only because
  sway-yaw (Table 2) and heave-pitch (Lamb) take their added mass from different sources
  (A33 - A22 = 1963 kg), which would heel the hull by a spurious 78 N m at v = w = 0.2 m/s.
  So that row is compensated too: the roll Coriolis moment is C_RB's, (Iz - Iy) q r (= 0 for
  Iy = Iz).  Roll is then driven by the external load (waves), the restoring and the
  p-terms of the other rows only.
* **Restoring** g(eta): weight W = m g at CG, buoyancy B at CB (Fossen 2021, ch. 4,
  submerged vehicles; the same g as PVS ``gnc.gvect``).
* **Coriolis** C(nu) = C_RB(nu) + C_A(nu): Fossen's parametrisation (2021, ch. 3 for C_RB,
  ch. 6 for C_A; PVS ``gnc.m2c``), computed from the symmetric part of the 6 x 6 M (T is not symmetric), so
  nu^T C(nu) nu = 0 for every nu.

Relative velocity (Fossen 2021, ch. 6-8 and ch. 10: nu_r = nu - nu_c).  nu is relative to
the current; in a seaway the water also moves with the waves' orbital velocity nu_orb (at the
CG, body FRD, :func:`odrc.strip_theory.orbital_velocity`; irrotational, so no angular part).
With nu_w = nu - nu_orb,

    M_RB nu' + C_RB(nu) nu + M_A nu_w' + C_A(nu_w) nu_w + D(nu_w) nu_w + g(eta) = tau

and M_A nu_w' = M_A nu' - M_A nu_orb', where -M_A nu_orb' is the diffraction part of the
strip-theory wave load (:func:`odrc.strip_theory.wave_loads`), not added a second time.  So
Table 2 and its mirror (with their compensations), the surge resistance and the fins' lift
(rudder, stern planes: the flow speed u_w) act on nu_w, the rigid body's Coriolis force on
nu, the thrust law reads u (the speed controller's).  Roll damping is unchanged (p_w = p).
Without waves nu_orb = 0 and the equations, and the scalar form's bits, are those without
this term.  The planar plant (dof 3) keeps its still-water velocity.

Natural periods at zero speed (:func:`natural_periods`): roll T = 2 pi sqrt((Ix + A44) /
(B BG)), pitch T = 2 pi sqrt((Iy + A55) / (B BG)); heave has no hydrostatic stiffness (a
submerged body), so no natural period.

:func:`scalar_accelerations` evaluates nu' from a flat float vector
(:func:`scalar_parameters`) with float arithmetic only, the form a numba-compiled kernel can
use; the tests check it against the matrix form.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from .errors import ConfigError, check_range
from .hull_geometry import lamb_coefficients, neutral_spheroid, spheroid_added_mass
from .model import (GRAVITY_M_S2, HULL_LENGTH_M, HULL_MASS_KG, READINGS, RHO_SEAWATER_KG_M3,
                    Reading, coefficient_matrices, default_yaw_inertia, nonlinear_basis)

#: Roll inertia of the MJCF hull (kg m^2): m R^2 / 2 with R = 0.6068 m (mjcf/auv.xml).
ROLL_INERTIA_KG_M2 = 1249.0
#: Default BG (m): CB above CG.  0.02 m as Fossen's REMUS 100 (remus100.py, r_bg); for this
#: hull it gives a roll period of 6.1 s, the 6 s the planar plant prescribes today.
DEFAULT_BG_M = 0.02
#: Roll damping ratio of the linear roll damping (-): Fossen's REMUS 100 (remus100.py,
#: zeta_roll = 0.3).
DEFAULT_ROLL_DAMPING_RATIO = 0.3
#: Time constant of the speed law (s): the planar plant's speed hold (PlantConfig).
DEFAULT_SPEED_TIME_CONSTANT_S = 2.0
#: Depth hold by the stern planes (:func:`stern_plane_angle`): LOS look-ahead (m), pitch-loop
#: bandwidth (rad/s) and damping ratio, plane angle limit (rad, the rudder's 35 deg).
DEFAULT_DEPTH_LOOKAHEAD_M = 15.0
DEFAULT_PITCH_BANDWIDTH_RAD_S = 0.3
DEFAULT_PITCH_DAMPING_RATIO = 1.0
DEFAULT_STERN_LIMIT_RAD = math.radians(35.0)
#: Limit of the depth hold's integral term in the pitch command (rad): the integrator stops
#: growing there (anti-windup, :func:`depth_integral_rate`).
DEFAULT_DEPTH_INTEGRAL_LIMIT_RAD = math.radians(20.0)
#: Kinematic viscosity of sea water at 15 C (m^2/s), ITTC 2011 fresh/sea-water tables.
NU_SEAWATER_M2_S = 1.19e-6
#: Drag coefficient of a fin plate broadside to the flow (-): Hoerner, *Fluid-Dynamic Drag*,
#: 1965, ch. 3 (flat plates of small aspect ratio, C_D = 1.17).
FIN_PLATE_DRAG_COEFFICIENT = 1.17
#: Tail fins of mjcf/auv.xml: number, chord (m), root and tip radius (m).  Stern planes,
#: upper fin and rudder, 0.4 m chord, from the hull surface (r = 0.424 m at x = -2.35 m)
#: to r = 0.75 m.
FINS = (4, 0.4, 0.424, 0.75)


def _frozen(a) -> np.ndarray:
    arr = np.array(a, dtype=float)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class SixDofParams:
    """Parameters of the 6-DOF hull; SI units, NED/FRD, origin at CG.  Build with
    :func:`six_dof_params`.

    Attributes
    ----------
    mass_kg : float
        m, Table 2 (6783.1 kg).
    inertia_kg_m2 : ndarray (3,)
        (Ix, Iy, Iz) about CG (kg m^2), mjcf/auv.xml: Ix = 1249.0, Iy = Iz =
        :func:`odrc.model.default_yaw_inertia` (13870.8).
    weight_n, buoyancy_n : float
        W = m g and B = W + net buoyancy (N); B > W floats up.
    bg_m : float
        BG (m), CB above CG (scenario input; default :data:`DEFAULT_BG_M`).
    rho_kg_m3 : float
        Water density (kg/m^3), Table 2 (1025).
    speed_m_s : float
        u0 (m/s), the speed the thrust law holds and Table 2's nominal speed.
    lamb : ndarray (3,)
        Lamb's (k1, k2, k') of the neutral spheroid (:func:`odrc.hull_geometry.lamb_coefficients`).
    mass_matrix : ndarray (6, 6)
        M = M_RB + M_A (kg, kg m, kg m^2).  M_RB = diag(m, m, m, Ix, Iy, Iz) (Fossen 2021, ch. 3,
        r_g = 0).  Added mass: A11 = k1 m_f, A33 = k2 m_f, A55 = k' I_f (Lamb), A44 = 0; the
        sway-yaw block (rows/columns 1 and 5) is T of eq. (6) exactly (rigid body included).
    mass_matrix_inv : ndarray (6, 6)
        M^-1.
    coriolis_mass : ndarray (6, 6)
        (M + M^T) / 2, the matrix C(nu) is built from (Fossen 2021, ch. 3 and 6, m2c).
    a1_per_speed : ndarray (2, 2)
        A1 of eq. (6) at u0 = 1 m/s (N s/m, N s, N s, N m s per m/s): A1(u) = u a1_per_speed.
    b1_per_speed2 : ndarray (2,)
        B1 of eq. (6) at u0 = 1 m/s (N/rad, N m/rad per (m/s)^2): B1(u) = u^2 b1_per_speed2.
    quadratic : ndarray (2, 4)
        N of eq. (6): coefficients of phi(v, r) (reading ``reading``) in (Y, N); speed-free.
    reading : {"signed", "squares"}
        Reading of the quadratic basis (:mod:`odrc.model`); the mirror uses the same.
    x_uu_kg_m : float
        X_u|u| (kg/m) < 0: surge resistance X = X_u|u| u|u|; -1/2 rho A_f C_D with A_f = pi b^2
        and C_D of Hoerner's formula for a streamlined body of revolution (:func:`hull_drag_coefficient`).
    thrust_feedforward_n : float
        -X_u|u| u0 |u0| (N), the thrust that holds u0 in a straight run.
    speed_gain_n_s_m : float
        K_u (N s/m) of the thrust law, chosen so that the linearised surge closes with the
        time constant ``speed_time_constant_s``: K_u = M11 / tau_u - 2 |X_u|u|| u0.
    speed_time_constant_s : float
        tau_u (s), default the planar plant's 2 s.
    roll_damping_n_m_s : float
        K_p (N m s) < 0: 2 zeta omega_phi (Ix + A44) with zeta = ``roll_damping_ratio``.
    roll_damping_ratio : float
        zeta of the linear roll damping (default 0.3, Fossen's REMUS 100).
    roll_quadratic_kg_m2 : float
        K_p|p| (kg m^2) < 0: cross-flow drag of the tail fins in roll, -1/2 rho C_D c n
        (r_tip^4 - r_root^4) / 4 (strip integral of the plate drag, :data:`FINS`).
    sway_yaw_mass : ndarray (2, 2)
        T of eq. (6) (kg, kg m, kg m^2), the sway-yaw block of ``mass_matrix``.
    depth_hold_m : float or None
        z_d (m, NED depth) the stern planes hold (:func:`stern_plane_angle`); None: planes at 0.
    depth_lookahead_m : float
        Delta (m) of the line-of-sight depth law theta_d = atan((z - z_d) / Delta) + theta_i.
    depth_integral_gain : float
        K_i (rad / (m s)) of the depth hold's integral action theta_i = sat(K_i integral of
        (z - z_d) dt): the outer loop z' = -u0 theta_d is then s^2 + (u0 / Delta) s + u0 K_i,
        critically damped with K_i = u0 / (4 Delta^2) (the default; 3.1e-4 at 2 m/s), so that
        a steady vertical load (the waves' second-order suction, a net buoyancy) leaves no
        depth offset.
    depth_integral_limit_rad : float
        |theta_i| limit (rad), :data:`DEFAULT_DEPTH_INTEGRAL_LIMIT_RAD`.
    pitch_gain, pitch_rate_gain : float
        K_theta (-) and K_q (s) of the plane law delta_s = -(K_theta (theta - theta_d) + K_q q),
        from the pitch loop's bandwidth omega and damping ratio zeta at u0:
        K_theta = M55 omega^2 / (-N_delta(u0)), K_q = 2 zeta omega M55 / (-N_delta(u0)).
    stern_limit_rad : float
        |delta_s| limit (rad).
    """

    mass_kg: float
    inertia_kg_m2: np.ndarray
    weight_n: float
    buoyancy_n: float
    bg_m: float
    rho_kg_m3: float
    speed_m_s: float
    lamb: np.ndarray
    mass_matrix: np.ndarray
    mass_matrix_inv: np.ndarray
    coriolis_mass: np.ndarray
    a1_per_speed: np.ndarray
    b1_per_speed2: np.ndarray
    quadratic: np.ndarray
    reading: Reading
    x_uu_kg_m: float
    thrust_feedforward_n: float
    speed_gain_n_s_m: float
    speed_time_constant_s: float
    roll_damping_n_m_s: float
    roll_damping_ratio: float
    roll_quadratic_kg_m2: float
    sway_yaw_mass: np.ndarray = field(repr=False, default=None)
    depth_hold_m: float | None = None
    depth_lookahead_m: float = DEFAULT_DEPTH_LOOKAHEAD_M
    pitch_gain: float = 0.0
    pitch_rate_gain: float = 0.0
    stern_limit_rad: float = DEFAULT_STERN_LIMIT_RAD
    depth_integral_gain: float = 0.0
    depth_integral_limit_rad: float = DEFAULT_DEPTH_INTEGRAL_LIMIT_RAD

    def __post_init__(self) -> None:
        for nm in ("inertia_kg_m2", "lamb", "mass_matrix", "mass_matrix_inv", "coriolis_mass",
                   "a1_per_speed", "b1_per_speed2", "quadratic", "sway_yaw_mass"):
            val = getattr(self, nm)
            if val is not None:
                object.__setattr__(self, nm, _frozen(val))
        if self.reading not in READINGS:
            raise ConfigError(f"six_dof.reading = {self.reading!r}: expected one of {', '.join(READINGS)}")

    @property
    def restoring_moment_n_m(self) -> float:
        """z_g W - z_b B = B BG (N m), the roll and pitch restoring stiffness (CG at the origin)."""
        return self.buoyancy_n * self.bg_m


def hull_drag_coefficient(length_m: float, diameter_m: float, speed_m_s: float,
                          nu_m2_s: float = NU_SEAWATER_M2_S) -> float:
    """Drag coefficient on the frontal area of a streamlined body of revolution (-).

    C_D = C_f (3 L/D + 4.5 (D/L)^(1/2) + 21 (D/L)^2) (Hoerner, *Fluid-Dynamic Drag*, 1965,
    ch. 6, streamlined bodies: skin friction, pressure drag and the thickness term), with the
    ITTC 1957 friction line C_f = 0.075 / (log10 Re - 2)^2, Re = u L / nu.  Appendages
    (fins, sail) are not included.
    """
    re = max(abs(speed_m_s), 0.1) * length_m / nu_m2_s
    cf = 0.075 / (math.log10(re) - 2.0) ** 2
    r = diameter_m / length_m
    return cf * (3.0 / r + 4.5 * math.sqrt(r) + 21.0 * r * r)


def six_dof_params(coefficients: dict[str, float] | None = None, speed_m_s: float = 2.0, *,
                   bg_m: float = DEFAULT_BG_M, mass_kg: float = HULL_MASS_KG,
                   length_m: float = HULL_LENGTH_M,
                   inertia_kg_m2: tuple[float, float, float] | None = None,
                   rho_kg_m3: float = RHO_SEAWATER_KG_M3, net_buoyancy_n: float = 0.0,
                   reading: Reading = "signed",
                   roll_damping_ratio: float = DEFAULT_ROLL_DAMPING_RATIO,
                   speed_time_constant_s: float = DEFAULT_SPEED_TIME_CONSTANT_S,
                   depth_hold_m: float | None = None,
                   depth_lookahead_m: float = DEFAULT_DEPTH_LOOKAHEAD_M,
                   pitch_bandwidth_rad_s: float = DEFAULT_PITCH_BANDWIDTH_RAD_S,
                   pitch_damping_ratio: float = DEFAULT_PITCH_DAMPING_RATIO,
                   stern_limit_rad: float = DEFAULT_STERN_LIMIT_RAD,
                   depth_integral_gain: float | None = None) -> SixDofParams:
    """The 6-DOF parameters from the scenario-level inputs (sources in :class:`SixDofParams`).

    Parameters
    ----------
    coefficients : dict, optional
        Table 2's dimensionless derivatives (default :data:`odrc.model.TABLE2_COEFFICIENTS`).
    speed_m_s : float
        u0 (m/s), >= 0; 0 gives the hull at rest (free-decay checks).
    bg_m : float
        BG (m), CB above CG, in (0, 1].
    mass_kg, length_m, rho_kg_m3 : float
        m, L, rho of Table 2.
    inertia_kg_m2 : (Ix, Iy, Iz), optional
        Default (1249.0, Iz, Iz) with Iz = :func:`odrc.model.default_yaw_inertia` (mjcf/auv.xml).
    net_buoyancy_n : float
        B - W (N).
    reading : {"signed", "squares"}
    roll_damping_ratio : float
        zeta in [0, 2].
    speed_time_constant_s : float
        tau_u (s) of the thrust law, > 0.
    depth_hold_m : float, optional
        Depth (m) the stern planes hold (:func:`stern_plane_angle`); None (default) or u0 = 0:
        planes held at zero.
    depth_lookahead_m, pitch_bandwidth_rad_s, pitch_damping_ratio, stern_limit_rad : float
        The depth hold's LOS look-ahead (m), pitch-loop bandwidth (rad/s) and damping ratio,
        plane limit (rad); see :class:`SixDofParams`.
    depth_integral_gain : float, optional
        K_i (rad / (m s)) of the depth hold's integral action, [0, 1]; default u0 / (4 Delta^2)
        (:class:`SixDofParams`), 0 = the PD law alone.
    """
    u0 = check_range("speed_m_s", speed_m_s, 0.0, 20.0)
    bg = check_range("bg_m", bg_m, 0.0, 1.0, low_open=True)
    zeta = check_range("roll_damping_ratio", roll_damping_ratio, 0.0, 2.0)
    tau_u = check_range("speed_time_constant_s", speed_time_constant_s, 0.0, 1e3, low_open=True)
    z_d = None if depth_hold_m is None else check_range("depth_hold_m", depth_hold_m, 0.0, 1e4)
    lookahead = check_range("depth_lookahead_m", depth_lookahead_m, 0.0, 1e4, low_open=True)
    w_pitch = check_range("pitch_bandwidth_rad_s", pitch_bandwidth_rad_s, 0.0, 10.0, low_open=True)
    z_pitch = check_range("pitch_damping_ratio", pitch_damping_ratio, 0.0, 5.0)
    ds_lim = check_range("stern_limit_rad", stern_limit_rad, 0.0, math.pi / 2, low_open=True, high_open=True)
    k_i = u0 / (4.0 * lookahead * lookahead) if depth_integral_gain is None else \
        check_range("depth_integral_gain", depth_integral_gain, 0.0, 1.0)
    m = check_range("mass_kg", mass_kg, 0.0, None, low_open=True)
    L = check_range("length_m", length_m, 0.0, None, low_open=True)
    rho = check_range("rho_kg_m3", rho_kg_m3, 0.0, None, low_open=True)
    iz_default = default_yaw_inertia(m, L)
    ix, iy, iz = (ROLL_INERTIA_KG_M2, iz_default, iz_default) if inertia_kg_m2 is None else inertia_kg_m2
    for nm, val in (("Ix", ix), ("Iy", iy), ("Iz", iz)):
        check_range(f"inertia_kg_m2.{nm}", val, 0.0, None, low_open=True)
    # eq. (6) per unit speed: A1 is linear in u0, B1 quadratic, N constant (odrc.model)
    unit = coefficient_matrices(1.0, coefficients, mass_kg=m, length_m=L, rho_kg_m3=rho,
                                yaw_inertia_kg_m2=iz)
    T = unit.T
    # Lamb's added mass of the neutral spheroid of this length and mass (odrc.hull_geometry)
    spheroid = neutral_spheroid(m, L, rho)
    k = lamb_coefficients(spheroid)
    a_lamb = spheroid_added_mass(spheroid, rho)      # (A11, A22, A33, A44 = 0, A55, A66)
    M = np.diag([m + a_lamb[0], 0.0, m + a_lamb[2], ix + a_lamb[3], iy + a_lamb[4], 0.0])
    M[np.ix_([1, 5], [1, 5])] = T                    # sway-yaw: T of eq. (6), rigid body included
    W = m * GRAVITY_M_S2
    B = W + float(net_buoyancy_n)
    # surge resistance (Hoerner) and the thrust law that holds u0
    diameter = 2.0 * spheroid.b
    cd = hull_drag_coefficient(L, diameter, u0 if u0 > 0 else 2.0)
    x_uu = -0.5 * rho * math.pi * spheroid.b**2 * cd
    kp_u = M[0, 0] / tau_u - 2.0 * abs(x_uu) * u0
    if kp_u < 0.0:
        raise ConfigError(f"speed_time_constant_s = {tau_u!r}: expected <= {M[0, 0] / (2 * abs(x_uu) * u0):.4g} s "
                          f"(the open-loop surge time constant at u0)")
    # roll: linear damping from a damping ratio, quadratic from the fins' cross-flow drag
    omega_roll = math.sqrt(B * bg / M[3, 3])
    k_p = -2.0 * zeta * omega_roll * M[3, 3]
    n_fin, chord, r_root, r_tip = FINS
    # depth hold: the stern planes' pitch moment per rad at u0 is -N_delta(u0) (the mirror of the rudder)
    plane_moment = -unit.B1[1] * u0 * u0
    k_th = M[4, 4] * w_pitch**2 / plane_moment if u0 > 0 else 0.0
    k_q = 2.0 * z_pitch * w_pitch * M[4, 4] / plane_moment if u0 > 0 else 0.0
    k_pp = -0.5 * rho * FIN_PLATE_DRAG_COEFFICIENT * chord * n_fin * (r_tip**4 - r_root**4) / 4.0
    return SixDofParams(
        mass_kg=m, inertia_kg_m2=np.array([ix, iy, iz]), weight_n=W, buoyancy_n=B, bg_m=bg,
        rho_kg_m3=rho, speed_m_s=u0, lamb=np.array([k.k1, k.k2, k.k_rot]), mass_matrix=M,
        mass_matrix_inv=np.linalg.inv(M), coriolis_mass=0.5 * (M + M.T),
        a1_per_speed=unit.A1, b1_per_speed2=unit.B1, quadratic=unit.N, reading=reading,
        x_uu_kg_m=x_uu, thrust_feedforward_n=-x_uu * u0 * abs(u0), speed_gain_n_s_m=kp_u,
        speed_time_constant_s=tau_u, roll_damping_n_m_s=k_p, roll_damping_ratio=zeta,
        roll_quadratic_kg_m2=k_pp, sway_yaw_mass=T, depth_hold_m=z_d if u0 > 0 else None,
        depth_lookahead_m=lookahead, pitch_gain=k_th, pitch_rate_gain=k_q, stern_limit_rad=ds_lim,
        depth_integral_gain=k_i)


# -- the terms of (1) -------------------------------------------------------------------------

def skew(a: np.ndarray) -> np.ndarray:
    """S(a), the cross-product matrix: S(a) b = a x b (Fossen 2021, ch. 2)."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def mass_matrix(params: SixDofParams) -> np.ndarray:
    """M = M_RB + M_A (6 x 6) of (1); see :class:`SixDofParams` for its entries."""
    return params.mass_matrix


def coriolis_matrix(M: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """C(nu) of a 6 x 6 mass matrix M (Fossen 2021, ch. 3 for M_RB, ch. 6 for M_A; PVS ``gnc.m2c``).

    C = [[0, -S(M11 nu1 + M12 nu2)], [-S(M11 nu1 + M12 nu2), -S(M21 nu1 + M22 nu2)]] with
    the 3 x 3 blocks of (M + M^T) / 2; C is skew-symmetric, so nu^T C(nu) nu = 0 (the
    Coriolis and centripetal forces do no work).
    """
    Ms = 0.5 * (np.asarray(M, dtype=float) + np.asarray(M, dtype=float).T)
    nu = np.asarray(nu, dtype=float)
    p1 = Ms[:3, :3] @ nu[:3] + Ms[:3, 3:] @ nu[3:]
    p2 = Ms[3:, :3] @ nu[:3] + Ms[3:, 3:] @ nu[3:]
    C = np.zeros((6, 6))
    C[:3, 3:] = -skew(p1)
    C[3:, :3] = -skew(p1)
    C[3:, 3:] = -skew(p2)
    return C


def _coriolis_force(params: SixDofParams, nu: np.ndarray) -> np.ndarray:
    return coriolis_matrix(params.coriolis_mass, nu) @ nu


def table2_forces(params: SixDofParams, u: float, v: float, r: float) -> tuple[float, float]:
    """(Y, N) of eq. (3) at surge speed u, without the rudder: A1(u) [v r]^T + n(v, r) (N, N m).

    A1(u) = u A1(1 m/s) (linear in u, rigid-body -m u r included), n = N phi(v, r).
    """
    y, n = u * (params.a1_per_speed @ np.array([v, r])) + params.quadratic @ nonlinear_basis(v, r, params.reading)
    return float(y), float(n)


def hydrodynamic_forces(params: SixDofParams, nu: np.ndarray) -> np.ndarray:
    """The non-inertial hydrodynamic forces (6,), right-hand side of (1): -D(nu) nu.

    Surge X_u|u| u|u|; sway and yaw (Y, N) of Table 2 at u (:func:`table2_forces`); heave and
    pitch their mirror, Z(u, w, q) = Y(u, w, -q), M(u, w, q) = -N(u, w, -q); roll K_p p +
    K_p|p| p|p|.  Plus the compensation C(nu_h) nu_h (sway, yaw rows) and C(nu_v) nu_v
    (heave, pitch rows): the terms of C(nu) nu that Table 2 (and its mirror) already contain
    (module docstring), so that they are counted once; and the roll row of C_A(nu) nu, which
    is zero for a body of revolution (module docstring).
    """
    nu = np.asarray(nu, dtype=float)
    u, v, w, p, q, r = nu
    y, n = table2_forces(params, u, v, r)
    z, mneg = table2_forces(params, u, w, -q)
    c_h = _coriolis_force(params, np.array([u, v, 0.0, 0.0, 0.0, r]))
    c_v = _coriolis_force(params, np.array([u, 0.0, w, 0.0, q, 0.0]))
    m_a = params.mass_matrix - np.diag([params.mass_kg] * 3 + list(params.inertia_kg_m2))
    k_a = (coriolis_matrix(m_a, nu) @ nu)[3]       # roll row of C_A: 0 for a body of revolution
    return np.array([params.x_uu_kg_m * u * abs(u),
                     y + c_h[1],
                     z + c_v[2],
                     params.roll_damping_n_m_s * p + params.roll_quadratic_kg_m2 * p * abs(p) + k_a,
                     -mneg + c_v[4],
                     n + c_h[5]])


def damping_forces(params: SixDofParams, nu: np.ndarray) -> np.ndarray:
    """D(nu) nu of (1) (left-hand side): minus :func:`hydrodynamic_forces`.

    D here holds all velocity-dependent hydrodynamic forces that are not added-mass Coriolis
    terms: linear and quadratic damping and lift (Fossen 2021, sec. 6.4), the Munk moments
    of Table 2's N'v and its mirror included.
    """
    return -hydrodynamic_forces(params, nu)


def restoring_forces(params: SixDofParams, eta: np.ndarray) -> np.ndarray:
    """g(eta) of (1) for a submerged body (Fossen 2021, ch. 4; PVS ``gnc.gvect``), CG at the origin, CB at
    r_b = (0, 0, -BG) (FRD, above CG).

    g = [(W - B) s_theta, -(W - B) c_theta s_phi, -(W - B) c_theta c_phi,
         B BG c_theta s_phi, B BG s_theta, 0].
    """
    phi, theta = float(eta[3]), float(eta[4])
    wb = params.weight_n - params.buoyancy_n
    k = params.restoring_moment_n_m
    sph, cph, sth, cth = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
    return np.array([wb * sth, -wb * cth * sph, -wb * cth * cph, k * cth * sph, k * sth, 0.0])


def thrust_law(params: SixDofParams, u: float, u_ref: float | None = None) -> float:
    """Propeller thrust (N) of the speed law: feed-forward plus proportional,

        X_prop = -X_u|u| u_ref |u_ref| + K_u (u_ref - u),

    which holds u = u_ref in a straight run (the resistance is cancelled exactly there) and
    closes the linearised surge (M11 u' = X_prop + X_u|u| u|u|) with the time constant
    tau_u (:class:`SixDofParams`).  ``u_ref`` defaults to u0 (an autopilot's throttle may
    command another speed).
    """
    if u_ref is None:
        return params.thrust_feedforward_n + params.speed_gain_n_s_m * (params.speed_m_s - u)
    return -params.x_uu_kg_m * u_ref * abs(u_ref) + params.speed_gain_n_s_m * (u_ref - u)


def stern_plane_angle(params: SixDofParams, eta: np.ndarray, nu: np.ndarray, depth_integral_m_s: float = 0.0) -> float:
    """delta_s (rad) of the depth hold, the plant's depth autopilot (as :func:`thrust_law` is
    its speed controller): line-of-sight depth guidance with integral action and a PD pitch loop,

        theta_d = atan((z - z_d) / Delta) + sat(K_i I),   delta_s = sat(-(K_theta (theta - theta_d) + K_q q))

    with I = integral of (z - z_d) dt, ``depth_integral_m_s`` (:func:`depth_integral_rate`)
    (Fossen 2021, ch. 12 (vertical LOS guidance) and ch. 15 (PID pitch and depth autopilot);
    gains in :class:`SixDofParams`).  Too deep (z > z_d) asks for nose up (theta_d > 0).
    The planes' force is the axisymmetric mirror of the rudder's: (Z, M) = u^2 (Y_delta,
    -N_delta) delta_s / 1 (m/s)^2 (:func:`control_forces`).  0 without a depth to hold.
    """
    if params.depth_hold_m is None:
        return 0.0
    lim_i = params.depth_integral_limit_rad
    theta_i = min(lim_i, max(-lim_i, params.depth_integral_gain * depth_integral_m_s))
    theta_d = math.atan((float(eta[2]) - params.depth_hold_m) / params.depth_lookahead_m) + theta_i
    ds = -(params.pitch_gain * (float(eta[4]) - theta_d) + params.pitch_rate_gain * float(nu[4]))
    lim = params.stern_limit_rad
    return min(lim, max(-lim, ds))


def depth_integral_rate(params: SixDofParams, depth_m: float, depth_integral_m_s: float) -> float:
    """dI/dt (m) of the depth hold's integrator: the depth error z - z_d, except that I stops
    growing once K_i |I| reaches the limit (conditional integration, anti-windup); 0 without
    a depth to hold or without integral action."""
    if params.depth_hold_m is None or params.depth_integral_gain == 0.0:
        return 0.0
    e = depth_m - params.depth_hold_m
    if params.depth_integral_gain * abs(depth_integral_m_s) >= params.depth_integral_limit_rad \
            and e * depth_integral_m_s > 0.0:
        return 0.0
    return e


def control_forces(params: SixDofParams, nu: np.ndarray, rudder_rad: float,
                   eta: np.ndarray | None = None, flow_speed_m_s: float | None = None,
                   depth_integral_m_s: float = 0.0) -> np.ndarray:
    """tau of (1) from the actuators: thrust (surge), rudder B1(u) delta in (Y, N) and, with
    ``eta`` and a depth hold, the stern planes u^2 (Y_delta, -N_delta) delta_s in (Z, M).
    The thrust law reads u = nu[0]; the fins' lift scales with the square of the flow speed
    ``flow_speed_m_s`` past them (the surge relative to the waves' orbital velocity; default u)."""
    u = float(nu[0])
    uf = u if flow_speed_m_s is None else float(flow_speed_m_s)
    b = params.b1_per_speed2 * (uf * uf) * rudder_rad
    ds = 0.0 if eta is None else stern_plane_angle(params, eta, nu, depth_integral_m_s)
    sz, sm = params.b1_per_speed2 * (uf * uf) * ds
    return np.array([thrust_law(params, u), b[0], sz, 0.0, -sm, b[1]])


def rotation_matrix(phi: float, theta: float, psi: float) -> np.ndarray:
    """R_b^n(Theta) = R_z(psi) R_y(theta) R_x(phi), body FRD to NED (Fossen 2021, ch. 2),
    from scipy's intrinsic z-y-x Euler rotation."""
    return Rotation.from_euler("ZYX", [psi, theta, phi]).as_matrix()


def euler_kinematics(eta: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """eta' = J(eta) nu with Euler angles zyx (Fossen 2021, ch. 2), (6,).

    The angle rates are T(Theta) omega, T = [[1, s_phi t_theta, c_phi t_theta], [0, c_phi,
    -s_phi], [0, s_phi / c_theta, c_phi / c_theta]] (singular at theta = +-90 degrees).
    """
    phi, theta, psi = float(eta[3]), float(eta[4]), float(eta[5])
    nu = np.asarray(nu, dtype=float)
    pos = rotation_matrix(phi, theta, psi) @ nu[:3]
    p, q, r = nu[3:]
    sf, cf, ct, tt = math.sin(phi), math.cos(phi), math.cos(theta), math.tan(theta)
    return np.concatenate([pos, [p + (sf * q + cf * r) * tt, cf * q - sf * r, (sf * q + cf * r) / ct]])


def load_about_cg(params: SixDofParams, load_at_cb: np.ndarray) -> np.ndarray:
    """A generalised force (6,) given about CB (on the hull axis, BG above CG) moved to CG, the
    origin of (1): the moment gains r_b x F with r_b = (0, 0, -BG) (FRD), i.e.
    K += BG F_y, M -= BG F_x (Fossen 2021, ch. 3, the transformation H(r)^T).

    Wave pressure on a body of revolution passes through its axis, so this lever arm is what
    heels the hull in a beam sea (strip-theory loads integrated on the axis need it).
    """
    f = np.array(load_at_cb, dtype=float).reshape(6)
    f[3:] += np.cross(np.array([0.0, 0.0, -params.bg_m]), f[:3])
    return f


def diffraction_coefficients(params: SixDofParams) -> tuple[float, float]:
    """(C_a horizontal, C_a vertical) of the strip theory's diffraction force for this hull:
    its own added mass per displaced mass, A22 / rho V and A33 / rho V (sway: Table 2's
    T11 - m; heave: Lamb's k2 m_f), rho V = B / g.

    In the relative-velocity form (module docstring) the diffraction force must be -M_A nu_orb',
    the hull's added mass times the water's acceleration, so that a hull that moves with the
    water feels no relative-acceleration force (for :func:`odrc.strip_theory.strip_parameters`).
    """
    rho_v = params.buoyancy_n / GRAVITY_M_S2
    M = params.mass_matrix
    return float((M[1, 1] - params.mass_kg) / rho_v), float((M[2, 2] - params.mass_kg) / rho_v)


def rigid_body_mass_matrix(params: SixDofParams) -> np.ndarray:
    """M_RB = diag(m, m, m, Ix, Iy, Iz) (Fossen 2021, ch. 3, CG at the origin)."""
    return np.diag([params.mass_kg] * 3 + [float(x) for x in params.inertia_kg_m2])


def body_accelerations(params: SixDofParams, eta: np.ndarray, nu: np.ndarray, rudder_rad: float,
                       tau_external: np.ndarray | None = None, nu_orb: np.ndarray | None = None,
                       depth_integral_m_s: float = 0.0) -> np.ndarray:
    """nu' = M^-1 (tau + tau_ext - C(nu) nu - D(nu) nu - g(eta)), (6,), eq. (1).

    With the waves' orbital velocity ``nu_orb`` = (u, v, w) at the CG (m/s, FRD): the
    relative-velocity form (module docstring), nu_w = nu - (nu_orb, 0, 0, 0),
    nu' = M^-1 (tau(nu, u_w) + tau_ext - C_RB(nu) nu - C_A(nu_w) nu_w - D(nu_w) nu_w - g(eta)).
    ``depth_integral_m_s``: the depth hold's integrator state (:func:`stern_plane_angle`).
    """
    nu = np.asarray(nu, dtype=float)
    if nu_orb is None:
        rhs = (control_forces(params, nu, rudder_rad, eta, depth_integral_m_s=depth_integral_m_s)
               - _coriolis_force(params, nu)
               - damping_forces(params, nu) - restoring_forces(params, eta))
    else:
        nu_w = nu - np.concatenate([np.asarray(nu_orb, dtype=float).reshape(3), np.zeros(3)])
        m_rb = rigid_body_mass_matrix(params)
        coriolis = coriolis_matrix(m_rb, nu) @ nu + coriolis_matrix(params.coriolis_mass - m_rb, nu_w) @ nu_w
        rhs = (control_forces(params, nu, rudder_rad, eta, flow_speed_m_s=nu_w[0],
                              depth_integral_m_s=depth_integral_m_s) - coriolis
               - damping_forces(params, nu_w) - restoring_forces(params, eta))
    if tau_external is not None:
        rhs = rhs + np.asarray(tau_external, dtype=float)
    return params.mass_matrix_inv @ rhs


def six_dof_derivative(params: SixDofParams, t: float, state: np.ndarray, rudder: float,
                       tau_external: np.ndarray | None = None, nu_orb: np.ndarray | None = None) -> np.ndarray:
    """d/dt of state = (eta, nu) (12,), eq. (1): [J(eta) nu, nu'], or of (eta, nu, I) (13,)
    with the depth hold's integrator I: [J(eta) nu, nu', dI/dt] (:func:`depth_integral_rate`).

    Parameters
    ----------
    params : SixDofParams
    t : float
        Time (s); the equations are autonomous, ``t`` is for solve_ivp.
    state : array (12,) or (13,)
        eta = (x, y, z (m), phi, theta, psi (rad)) NED, nu = (u, v, w (m/s), p, q, r (rad/s)) FRD,
        and optionally the depth integral I (m s).
    rudder : float
        delta_r (rad), the paper's sign.
    tau_external : array (6,), optional
        External generalised force (N, N m), body FRD about CG (wave loads; the paper's d is
        (0, d, 0, 0, 0, d)).
    nu_orb : array (3,), optional
        The waves' orbital velocity at the CG (m/s, FRD): the hydrodynamic forces act on the
        velocity relative to it (:func:`body_accelerations`).
    """
    state = np.asarray(state, dtype=float)
    eta, nu = state[:6], state[6:12]
    zi = float(state[12]) if state.size > 12 else 0.0
    out = [euler_kinematics(eta, nu), body_accelerations(params, eta, nu, rudder, tau_external, nu_orb, zi)]
    if state.size > 12:
        out.append([depth_integral_rate(params, float(eta[2]), zi)])
    return np.concatenate(out)


# -- what the parameters predict ---------------------------------------------------------------

@dataclass(frozen=True)
class NaturalPeriods:
    """Undamped natural periods at zero speed (s); heave has none (inf)."""

    roll_s: float
    pitch_s: float
    heave_s: float = math.inf


def natural_period(inertia_kg_m2: float, stiffness_n_m: float) -> float:
    """T = 2 pi sqrt(inertia / stiffness) (s) of an undamped one-degree-of-freedom oscillator."""
    return 2.0 * math.pi * math.sqrt(inertia_kg_m2 / stiffness_n_m)


def natural_periods(params: SixDofParams) -> NaturalPeriods:
    """Roll 2 pi sqrt((Ix + A44) / (B BG)) and pitch 2 pi sqrt((Iy + A55) / (B BG)) (s) at zero
    speed (Fossen 2021, sec. 4.3: the restoring stiffness of a submerged body is B BG in both).
    """
    k = params.restoring_moment_n_m
    M = params.mass_matrix
    return NaturalPeriods(natural_period(M[3, 3], k), natural_period(M[4, 4], k))


def straight_run_state(params: SixDofParams) -> np.ndarray:
    """The equilibrium state (12,) of a straight level run at u0 (origin, heading 0)."""
    s = np.zeros(12)
    s[6] = params.speed_m_s
    return s


def straight_run_jacobian(params: SixDofParams, step: float = 1e-6) -> np.ndarray:
    """d(x')/dx of the states (u, v, w, p, q, r, phi, theta) at the straight run, rudder 0
    (central differences; x, y, z and psi are neutral and left out)."""
    s0 = straight_run_state(params)
    idx = [6, 7, 8, 9, 10, 11, 3, 4]
    J = np.zeros((8, 8))
    for j, k in enumerate(idx):
        sp, sm = s0.copy(), s0.copy()
        sp[k] += step
        sm[k] -= step
        J[:, j] = (six_dof_derivative(params, 0.0, sp, 0.0)[idx]
                   - six_dof_derivative(params, 0.0, sm, 0.0)[idx]) / (2 * step)
    return J


def straight_run_eigenvalues(params: SixDofParams) -> np.ndarray:
    """Eigenvalues (1/s) of :func:`straight_run_jacobian`, sorted by real part; all have a
    negative real part when the straight run is stable."""
    ev = np.linalg.eigvals(straight_run_jacobian(params))
    return ev[np.argsort(ev.real)]


# -- the scalar form for a compiled kernel ------------------------------------------------------

(IM_U,                                  # 1 / M11
 IT11, IT12, IT21, IT22,                # T^-1 (sway-yaw block of M^-1)
 IV11, IV12, IV21, IV22,                # inverse of the heave-pitch block [[M33, M35], [M53, M55]]
 IM_P,                                  # 1 / M44
 S11, S22, S26, S66, S33, S35, S55, S44,  # (M + M^T) / 2, its non-zero entries
 A11U, A12U, A21U, A22U,                # A1 per unit speed
 B1U, B2U,                              # B1 per unit speed squared
 NY0, NY1, NY2, NY3, NN0, NN1, NN2, NN3,  # N, the quadratic coefficients
 SIGNED_6,                              # 1.0: reading "signed"
 XUU, THRUST_FF, KU, U0_6,              # surge resistance and thrust law
 KP_ROLL, KPP_ROLL,                     # roll damping
 IZ_IY,                                 # Iz - Iy (kg m^2), the roll row of C_RB
 WMB, BBG,                              # W - B (N), B BG (N m)
 DS_ON, ZD, LOS, KTH, KQ, DS_LIM,      # depth hold: 1.0 on, z_d, Delta, K_theta, K_q, limit
 KI_DEPTH, LIM_I,                       # its integral action: K_i (rad / (m s)), |theta_i| limit
 MRB, IXRB, IYRB, IZRB) = range(54)     # M_RB = diag(m, m, m, Ix, Iy, Iz): C_RB and C_A apart
N_SCALAR = IZRB + 1


def scalar_parameters(params: SixDofParams) -> np.ndarray:
    """The flat float vector (layout above) that :func:`scalar_accelerations` reads."""
    M, Mi, S = params.mass_matrix, params.mass_matrix_inv, params.coriolis_mass
    c = np.zeros(N_SCALAR)
    c[IM_U] = 1.0 / M[0, 0]
    c[IT11], c[IT12], c[IT21], c[IT22] = Mi[1, 1], Mi[1, 5], Mi[5, 1], Mi[5, 5]
    c[IV11], c[IV12], c[IV21], c[IV22] = Mi[2, 2], Mi[2, 4], Mi[4, 2], Mi[4, 4]
    c[IM_P] = 1.0 / M[3, 3]
    c[S11], c[S22], c[S26], c[S66] = S[0, 0], S[1, 1], S[1, 5], S[5, 5]
    c[S33], c[S35], c[S55], c[S44] = S[2, 2], S[2, 4], S[4, 4], S[3, 3]
    c[A11U:A22U + 1] = params.a1_per_speed.ravel()
    c[B1U], c[B2U] = params.b1_per_speed2
    c[NY0:NY3 + 1] = params.quadratic[0]
    c[NN0:NN3 + 1] = params.quadratic[1]
    c[SIGNED_6] = 1.0 if params.reading == "signed" else 0.0
    c[XUU], c[THRUST_FF], c[KU], c[U0_6] = (params.x_uu_kg_m, params.thrust_feedforward_n,
                                            params.speed_gain_n_s_m, params.speed_m_s)
    c[KP_ROLL], c[KPP_ROLL] = params.roll_damping_n_m_s, params.roll_quadratic_kg_m2
    c[IZ_IY] = params.inertia_kg_m2[2] - params.inertia_kg_m2[1]
    c[WMB], c[BBG] = params.weight_n - params.buoyancy_n, params.restoring_moment_n_m
    c[MRB] = params.mass_kg
    c[IXRB], c[IYRB], c[IZRB] = params.inertia_kg_m2
    if params.depth_hold_m is not None:
        c[DS_ON], c[ZD], c[LOS] = 1.0, params.depth_hold_m, params.depth_lookahead_m
        c[KTH], c[KQ], c[DS_LIM] = params.pitch_gain, params.pitch_rate_gain, params.stern_limit_rad
        c[KI_DEPTH], c[LIM_I] = params.depth_integral_gain, params.depth_integral_limit_rad
    return c


def _plane_forces(c, u: float, a: float, b: float) -> tuple[float, float]:
    """(Y, N) of Table 2 without rudder at speed u for (v, r) = (a, b) (scalar form)."""
    if c[SIGNED_6] != 0.0:
        aa, ab = abs(a), abs(b)
        f0, f1, f2, f3 = a * aa, b * ab, a * ab, aa * b
    else:
        f0, f1 = a * a, b * b
        f2 = f3 = a * b
    y = u * (c[A11U] * a + c[A12U] * b) + c[NY0] * f0 + c[NY1] * f1 + c[NY2] * f2 + c[NY3] * f3
    n = u * (c[A21U] * a + c[A22U] * b) + c[NN0] * f0 + c[NN1] * f1 + c[NN2] * f2 + c[NN3] * f3
    return y, n


def scalar_accelerations(c, u: float, v: float, w: float, p: float, q: float, r: float,
                         sth: float, cth_sph: float, cth_cph: float, delta: float,
                         fx: float = 0.0, fy: float = 0.0, fz: float = 0.0,
                         mx: float = 0.0, my: float = 0.0, mz: float = 0.0, depth: float = 0.0,
                         uo: float = 0.0, vo: float = 0.0, wo: float = 0.0, zint: float = 0.0):
    """nu' = (u', v', w', p', q', r') of (1), FRD, with float arithmetic only (numba-ready).

    ``c`` is :func:`scalar_parameters`; (sth, cth_sph, cth_cph) = (sin theta, cos theta sin
    phi, cos theta cos phi) is minus, plus, plus the third row of R_b^n (FRD to NED), i.e. the
    third row (R[6], R[7], R[8]) of MuJoCo's FLU-to-NWU ``xmat`` as it is (no angles, no
    singularity); (fx, ..., mz) the external force of (1) (N, N m, FRD); ``depth`` the CG's
    depth z (m, NED), read by the depth hold only (:func:`stern_plane_angle`, theta = asin(sth));
    (uo, vo, wo) the waves' orbital velocity at the CG (m/s, FRD,
    :func:`odrc.strip_theory.orbital_velocity`; 0 in calm water or with the paper's d); ``zint``
    the depth hold's integrator state I (m s, :func:`scalar_depth_integral_rate`).

    Relative velocity (module docstring, "Relative velocity"): nu_w = nu - (uo, vo, wo, 0, 0, 0);
    the hydrodynamic forces (Table 2 and its mirror, the fins, the resistance) are evaluated
    at nu_w, the Coriolis force is C_RB(nu) nu + C_A(nu_w) nu_w.  With nu_orb = 0 the code
    takes C(nu) nu of the whole M in one, as before, so that calm water is unchanged to the bit.
    The Coriolis force is written out: with p1 = (S11 u, S22 v + S26 r, S33 w + S35 q) and
    p2 = (S44 p, S35 w + S55 q, S26 v + S66 r), C(nu) nu = [omega x p1, v x p1 + omega x p2]
    (the cross products of :func:`coriolis_matrix`); the compensation of the terms Table 2
    contains is, for the sway and yaw rows, (S11 u r, (S22 - S11) u v + S26 u r), and for the
    heave and pitch rows (-S11 u q, (S11 - S33) u w - S35 u q), at nu_w; the roll row of
    C(nu) nu less C_A's is (Iz - Iy) q r.
    """
    s11, s22, s26, s66, s33, s35, s55, s44 = c[S11], c[S22], c[S26], c[S66], c[S33], c[S35], c[S55], c[S44]
    ck = c[IZ_IY] * q * r                # C_RB's roll row; C_A's is compensated (body of revolution)
    if uo == 0.0 and vo == 0.0 and wo == 0.0:
        ur, vr, wr = u, v, w
        # C(nu) nu of the whole M
        p1x, p1y, p1z = s11 * u, s22 * v + s26 * r, s33 * w + s35 * q
        p2x, p2y, p2z = s44 * p, s35 * w + s55 * q, s26 * v + s66 * r
        cx = q * p1z - r * p1y
        cy = r * p1x - p * p1z
        cz = p * p1y - q * p1x
        cm = w * p1x - u * p1z + r * p2x - p * p2z
        cn = u * p1y - v * p1x + p * p2y - q * p2x
    else:
        ur, vr, wr = u - uo, v - vo, w - wo
        # C_RB(nu) nu (M_RB diagonal, CG at the origin) + C_A(nu_w) nu_w (M_A = M - M_RB)
        m, ix, iy, iz = c[MRB], c[IXRB], c[IYRB], c[IZRB]
        a11, a22, a33 = s11 - m, s22 - m, s33 - m
        a44, a55, a66 = s44 - ix, s55 - iy, s66 - iz
        p1x, p1y, p1z = a11 * ur, a22 * vr + s26 * r, a33 * wr + s35 * q
        p2x, p2y, p2z = a44 * p, s35 * wr + a55 * q, s26 * vr + a66 * r
        cx = m * (q * w - r * v) + q * p1z - r * p1y
        cy = m * (r * u - p * w) + r * p1x - p * p1z
        cz = m * (p * v - q * u) + p * p1y - q * p1x
        cm = (ix - iz) * r * p + wr * p1x - ur * p1z + r * p2x - p * p2z
        cn = (iy - ix) * p * q + ur * p1y - vr * p1x + p * p2y - q * p2x
    # hydrodynamic forces at nu_w: Table 2 (sway-yaw) and its mirror (heave-pitch), with compensation
    yh, nh = _plane_forces(c, ur, vr, r)
    zh, mh_neg = _plane_forces(c, ur, wr, -q)
    yh += s11 * ur * r
    nh += (s22 - s11) * ur * vr + s26 * ur * r
    zh += -s11 * ur * q
    mh = -mh_neg + (s11 - s33) * ur * wr - s35 * ur * q
    # restoring g(eta)
    wmb, bbg = c[WMB], c[BBG]
    # control: thrust law (at the speed u the speed controller holds) and the fins (rudder,
    # stern planes) at the flow speed ur
    thrust = c[THRUST_FF] + c[KU] * (c[U0_6] - u)
    uu = ur * ur
    X = thrust + c[XUU] * ur * abs(ur) - cx - wmb * sth + fx
    Y = c[B1U] * uu * delta + yh - cy + wmb * cth_sph + fy
    sz = sm = 0.0
    if c[DS_ON] != 0.0:     # depth hold by the stern planes (stern_plane_angle)
        sth_c = 1.0 if sth > 1.0 else (-1.0 if sth < -1.0 else sth)
        ti = c[KI_DEPTH] * zint
        lim_i = c[LIM_I]
        ti = lim_i if ti > lim_i else (-lim_i if ti < -lim_i else ti)
        theta_d = math.atan((depth - c[ZD]) / c[LOS]) + ti
        ds = -(c[KTH] * (math.asin(sth_c) - theta_d) + c[KQ] * q)
        lim = c[DS_LIM]
        ds = lim if ds > lim else (-lim if ds < -lim else ds)
        sz = c[B1U] * uu * ds
        sm = -c[B2U] * uu * ds
    Z = zh - cz + wmb * cth_cph + fz + sz
    K = c[KP_ROLL] * p + c[KPP_ROLL] * p * abs(p) - ck - bbg * cth_sph + mx
    Mp = mh - cm - bbg * sth + my + sm
    N = c[B2U] * uu * delta + nh - cn + mz
    return (c[IM_U] * X,
            c[IT11] * Y + c[IT12] * N,
            c[IV11] * Z + c[IV12] * Mp,
            c[IM_P] * K,
            c[IV21] * Z + c[IV22] * Mp,
            c[IT21] * Y + c[IT22] * N)


def scalar_depth_integral_rate(c, depth: float, zint: float) -> float:
    """:func:`depth_integral_rate` in the scalar form (``c`` of :func:`scalar_parameters`)."""
    if c[DS_ON] == 0.0 or c[KI_DEPTH] == 0.0:
        return 0.0
    e = depth - c[ZD]
    if c[KI_DEPTH] * abs(zint) >= c[LIM_I] and e * zint > 0.0:
        return 0.0
    return e
