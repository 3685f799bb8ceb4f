"""Strip-theory wave loads on the spheroid hull at its live pose: finite-depth Airy waves.

Pure mathematics (numpy and ``math`` only).  :func:`strip_parameters` builds, once, a float64
*strip block* from the hull (:class:`odrc.hull_geometry.Spheroid`), the sea and the water
depth; :func:`wave_loads` evaluates the load for one hull state from that block with scalar
operations only (loops, ``math``, indexing, no allocation), so that the plant's kernel runs it
as Python and numba compiles it to the same bits (``odrc.plant.fastpath.jit_kernel``).

Waves (linear Airy theory in water of depth h; :mod:`odrc.wave_kinematics`)
-----------------------------------------------------------------------------
Component i of elevation amplitude a_i, frequency omega_i and wave number k_i
(omega_i^2 = g k_i tanh(k_i h)) propagates along e = (cos chi, sin chi) (NED, horizontal)
with the phase theta_i(p, t) = eps_i + omega_i t - k_i p . e, the plant's convention
(``kernel.parameters``).  With the phase of :mod:`odrc.wave_kinematics`, k x - omega t + eps,
equal to -theta_i, its formulas give, at depth z (positive down) and with the depth functions
F_h = cosh(k (h - z)) / sinh(k h) and F_v = sinh(k (h - z)) / sinh(k h):

    elevation                 eta    =  a cos(theta)
    displacement along e      xi_h   =  a F_h sin(theta)
    displacement down         xi_d   = -a F_v cos(theta)
    velocity along e          u      =  a omega F_h cos(theta)     = d xi_h / dt
    velocity down             w      =  a omega F_v sin(theta)     = d xi_d / dt
    acceleration along e      u_t    = -a omega^2 F_h sin(theta)   = d u / dt
    acceleration down         w_t    =  a omega^2 F_v cos(theta)   = d w / dt

(at z = 0, xi_d = -eta: the surface particle rises with the crest; continuity
du/dx_e + dw/dz = a omega k F_h sin(theta) - a omega k F_h sin(theta) = 0 because
dF_v/dz = -k F_h; tests/test_strip_theory.py checks all of these by finite differences).

Loads (strip theory, slender body; Newman, *Marine Hydrodynamics*, 1977, sec. 7.7-7.9;
Faltinsen, *Sea Loads on Ships and Offshore Structures*, 1990, ch. 3 and 5)
-------------------------------------------------------------------------------------------
The hull, x in [-a, a] along its axis, is cut into ``n`` strips of equal length dx with
midpoints xi_j; strip j stands for the body point (xi_j, 0, z_axis) (FRD, relative to the
centre of gravity; z_axis = 0 for the planar plant, -BG once the CG sits below the centre of
buoyancy) and for the volume V_j = integral of S(x) over the strip (exact: Simpson's rule
on the quadratic section area of the spheroid).  Each strip feels the water at its own
point: phase theta_ij = theta_i - k_i (xi_j x_b + z_axis z_b) . e and depth
z_j = z_cg + (R (xi_j, 0, z_axis))_down from the live rotation R, clipped to [0, h] (an
emerging section is not modelled).  Per strip, the force is

    transverse (body y, z):  f = rho V_j a_loc + m_j a_enc,    m_j = C_a rho V_j, C_a = 1
    axial (body x):          f = rho V_j a_loc + k1 rho V_j a_enc

* rho V_j a_loc is the Froude-Krylov force, the undisturbed pressure integrated over the
  section: by Gauss's theorem minus the pressure gradient, rho Du/Dt ~ rho du/dt, times the
  volume (linear waves), with the fluid acceleration at the strip's point rotated into the
  body frame.
* m_j a_enc is the diffraction force of a slender body: the 2-D added mass of the section
  (a circle of radius R: rho pi R^2, C_a = 1; here averaged over the strip, rho V_j / dx per
  metre) times the rate of change of the fluid velocity *the moving section sees*,
  a_enc = d/dt u(p_j(t), t) = du/dt + (V_j . grad) u (Newman eq. 7.142: the operator
  d/dt - U d/dx acting on the relative motion).  For a linear component the only spatial
  dependence is the phase, and along the section's path d theta_ij / dt = omega_i - k_i P_j
  with P_j = V_j . e the section's horizontal velocity relative to the water along e:
  a_enc = a_loc omega_e,ij / omega_i, omega_e,ij = omega_i - k_i P_j.  The section's own
  acceleration through still water is not here: its added-mass force is in the
  manoeuvring coefficients (T of eq. (6)).  The vertical velocity of the section across
  the depth gradient (second order for a hull holding depth) is neglected.
* At zero speed and for waves long against the hull, rho V_j + m_j summed over the strips
  is G.I. Taylor's (1928) force on a body in an accelerating stream, (rho V + A) du/dt with
  A = C_a rho V, today's beam load rho V (1 + C_a) omega^2 a F_h (Morison's inertia term).
* Axial: the sections' 2-D added mass has no axial part; the choice here is the hull's
  longitudinal added mass k1 rho V (Lamb's k1, :func:`odrc.hull_geometry.lamb_coefficients`)
  distributed along the length like the volume, with the encounter acceleration, plus the
  Froude-Krylov force: (1 + k1) rho V_j a_x in a long wave at rest.

Moments about the CG.  The Froude-Krylov force is the buoyancy of the accelerating water
and acts at the strip points r_j = (xi_j, 0, z_axis) (on a body of revolution the pressure
passes through the axis; the centroid of the displaced volume, CB, is BG above the CG).  The
diffraction force is applied at the CG's height, (xi_j, 0, 0): it is one half of the
relative-acceleration force A (a_fluid - a_hull), whose other half, the hull's own added-mass
reaction, the 6-DOF hull (:mod:`odrc.six_dof`) takes about the CG (M_A at the CG, no sway-roll
or surge-pitch coupling); the two must act at the same point, or a hull that moves with the
water would be heeled by BG A a_y (the roll excitation was (rho V + A) / rho V = 2 times too
large).  Putting both at the CG instead of on the axis leaves out BG A (a_fluid - a_hull),
second order for a hull that follows the water, and an inertia coupling A22 BG^2 = 1.5 kg m^2
against Ix = 1249 kg m^2.  So with Y_FK, X_FK the Froude-Krylov parts,
K = -z_axis Y_FK, M = z_axis X_FK - sum xi_j f_z,j, N = sum xi_j f_y,j.  A neutrally buoyant
hull that follows a long beam wave then feels K = BG rho V a_y about its CG: the pendulum
in an accelerating fluid, which heels quasi-statically to the apparent gravity,
tan(phi) = a_y / g (tests/test_strip_theory.py, tests/test_plant_6dof.py).

Orbital velocity (:func:`orbital_velocity`): the Airy velocity of the water at the CG, body
FRD, with the same phases and depth functions; the 6-DOF hull's hydrodynamic (damping and
lift) forces act on the velocity relative to it (Fossen 2021, ch. 10, relative velocity).  In a long wave (k L << 1) at rest,
expanding the phase along the hull, sin(theta - k xi cos beta) ~ sin(theta) - k xi cos(beta)
cos(theta), the yaw moment is the slender-body result

    N = (1 + C_a) rho k cos(beta) sin(beta) a omega^2 F_h cos(theta) integral S(xi) xi^2 dxi,

integral S xi^2 = V a^2 / 5 for the spheroid, beta = chi - psi: zero in beam (beta = 90 deg)
and head or following (0, 180 deg) seas for a level hull, largest at 45 deg (Newman 1977,
sec. 7.9, the Munk-type wave moment; tests/test_strip_theory.py).

Cost: per component two (cos, sin) pairs and three exponentials, then the strips by
angle-addition and geometric recurrences (equally spaced strips: the phase steps by a
constant angle, e^{-k z} by a constant factor), about 20 multiplications per strip and
component.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import ConfigError, check_range
from .hull_geometry import Spheroid, lamb_coefficients
from .model import RHO_SEAWATER_KG_M3
from .wave_kinematics import wave_number

# -- strip block layout, declared once: name = offset from the block's start ------------------
(NS, NC,                        # number of strips, number of wave components
 COS_CHI, SIN_CHI,              # propagation direction e (NED)
 DEPTH,                         # water depth h (m)
 Z_AXIS,                        # body FRD z of the hull axis relative to the CG (m)
 X0, DX,                        # first strip midpoint xi_0 = -a + dx / 2 (m), strip length dx (m)
 K1,                            # axial added mass per unit of Froude-Krylov mass (Lamb's k1)
 CA_RATIO,                      # C_a of the vertical (down) acceleration / C_a of the horizontal
 ) = range(10)
HEADER = CA_RATIO + 1
#: per strip (NS rows): xi_j (m), rho V_j (kg), C_a rho V_j (kg)
STRIP_COLUMNS = 3
#: per component (NC rows): a omega (m/s), omega (rad/s), k (rad/m), eps (rad), 1 / (1 - exp(-2 k h))
WAVE_COLUMNS = 5


def block_size(n_strips: int, n_components: int) -> int:
    """Length of the strip block."""
    return HEADER + STRIP_COLUMNS * n_strips + WAVE_COLUMNS * n_components


def strip_parameters(spheroid: Spheroid, amplitudes_m, frequencies_rad_s, phases_rad, direction_rad: float,
                     water_depth_m: float, *, n_strips: int = 20, rho_kg_m3: float = RHO_SEAWATER_KG_M3,
                     added_mass_coefficient: float = 1.0, z_axis_m: float = 0.0,
                     vertical_added_mass_coefficient: float | None = None) -> np.ndarray:
    """The strip block of :func:`wave_loads` (layout: the offsets above; module docstring).

    Parameters
    ----------
    spheroid : Spheroid
        Hull shape (:func:`odrc.hull_geometry.neutral_spheroid`).
    amplitudes_m, frequencies_rad_s, phases_rad : array (N,)
        Elevation amplitude a_i (m), frequency omega_i (rad/s, > 0) and phase eps_i (rad) of
        each component; theta_i = eps_i + omega_i t - k_i S at the CG.
    direction_rad : float
        Propagation direction chi (NED, rad).
    water_depth_m : float
        h (m): the wave numbers solve omega^2 = g k tanh(k h)
        (:func:`odrc.wave_kinematics.wave_number`).
    n_strips : int
        Strips of equal length over [-a, a], 1..1000.
    added_mass_coefficient : float
        C_a of the 2-D sections (1 for a circle), > 0.
    vertical_added_mass_coefficient : float, optional
        C_a for the vertical part of the fluid acceleration (default: ``added_mass_coefficient``).
        The 6-DOF hull makes the diffraction mass its own added mass, sway A22 / rho V and heave
        A33 / rho V (:func:`odrc.six_dof.diffraction_coefficients`), so that -M_A nu_orb' is
        the diffraction force (relative-velocity form).  The split is by world direction
        (horizontal along e, vertical), exact for a level hull.
    z_axis_m : float
        Body FRD z of the hull axis relative to the CG (m): 0 with the CG on the axis.

    Returns
    -------
    ndarray, shape (block_size(n_strips, N),)
    """
    ns = int(check_range("wave.strips", n_strips, 1, 1000))
    if ns != n_strips:
        raise ConfigError(f"wave.strips = {n_strips!r}: expected an integer in [1, 1000]")
    a = np.atleast_1d(np.asarray(amplitudes_m, dtype=float))
    w = np.atleast_1d(np.asarray(frequencies_rad_s, dtype=float))
    eps = np.atleast_1d(np.asarray(phases_rad, dtype=float))
    if not (a.shape == w.shape == eps.shape and a.ndim == 1):
        raise ConfigError(f"wave amplitudes, frequencies, phases: expected three arrays of one length, got "
                          f"shapes {a.shape}, {w.shape}, {eps.shape}")
    if np.any(w <= 0.0):
        raise ConfigError("wave frequencies: expected numbers > 0 rad/s")
    h = check_range("water depth", water_depth_m, 0.0, 1e5, low_open=True)
    nc = w.size
    k = wave_number(w, h)
    half, dx = spheroid.a, spheroid.length_m / ns
    lo = -half + dx * np.arange(ns)
    mid, hi = lo + 0.5 * dx, lo + dx
    # Simpson's rule: exact for the spheroid's quadratic section area
    volume = dx / 6.0 * (spheroid.section_area(lo) + 4.0 * spheroid.section_area(mid) + spheroid.section_area(hi))
    out = np.zeros(block_size(ns, nc))
    out[NS], out[NC] = ns, nc
    out[COS_CHI], out[SIN_CHI] = math.cos(direction_rad), math.sin(direction_rad)
    out[DEPTH], out[Z_AXIS] = h, float(z_axis_m)
    out[X0], out[DX] = mid[0], dx
    out[K1] = lamb_coefficients(spheroid).k1
    ca = check_range("added_mass_coefficient", added_mass_coefficient, 0.0, 10.0, low_open=True)
    cv = ca if vertical_added_mass_coefficient is None else check_range(
        "vertical_added_mass_coefficient", vertical_added_mass_coefficient, 0.0, 10.0)
    out[CA_RATIO] = cv / ca
    out[HEADER:HEADER + STRIP_COLUMNS * ns] = np.column_stack(
        [mid, rho_kg_m3 * volume, added_mass_coefficient * rho_kg_m3 * volume]).ravel()
    out[HEADER + STRIP_COLUMNS * ns:] = np.column_stack(
        [a * w, w, k, eps, -1.0 / np.expm1(-2.0 * k * h)]).ravel()
    return out


def wave_loads(sb, o: int, t: float, s: float, R, depth: float, proj: float,
               p: float, q: float, r: float):
    """Wave force and moment (X, Y, Z, K, M, N) on the hull (N, N m; body FRD, about the CG).

    Parameters
    ----------
    sb : float sequence
        Holds the strip block of :func:`strip_parameters` from index ``o`` on (the plant
        embeds it in its parameter vector).
    o : int
        Offset of the block in ``sb``.
    t : float
        Time (s).
    s : float
        S = integral of P dt (m): theta_i = eps_i + omega_i t - k_i S at the CG.
    R : sequence of 9 floats
        Rotation body FRD -> world NED, row-major (R[0] R[1] R[2] is the north row).
    depth : float
        Depth of the CG below the still surface (m).
    proj : float
        P = V . e: horizontal velocity of the CG relative to the water (m/s, NED) along the
        propagation direction.
    p, q, r : float
        Body angular rates (rad/s, FRD): the strips' own velocities (omega x r_j) . e enter
        their encounter frequencies.

    Returns
    -------
    tuple of 6 floats
        (X, Y, Z, K, M, N).
    """
    ns, nc = int(sb[o + NS]), int(sb[o + NC])
    ex, ey = sb[o + COS_CHI], sb[o + SIN_CHI]
    h, zc, x0, dx, k1 = sb[o + DEPTH], sb[o + Z_AXIS], sb[o + X0], sb[o + DX], sb[o + K1]
    cav = sb[o + CA_RATIO]
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = R[0], R[1], R[2], R[3], R[4], R[5], R[6], R[7], R[8]
    # e in the body frame (projections of the body axes on e): cx along the axis
    cx = r0 * ex + r3 * ey
    cy = r1 * ex + r4 * ey
    cz = r2 * ex + r5 * ey
    # world angular velocity (NED) and the horizontal velocity of a strip point along e:
    # P_j = P + (omega x R (0, 0, zc)) . e + xi_j (omega x R (1, 0, 0)) . e
    wn = r0 * p + r1 * q + r2 * r
    we = r3 * p + r4 * q + r5 * r
    wd = r6 * p + r7 * q + r8 * r
    dp_axis = (wd * r0 - wn * r6) * ey + (we * r6 - wd * r3) * ex
    p_axis = proj + zc * ((wd * r2 - wn * r8) * ey + (we * r8 - wd * r5) * ex)
    # depths along the axis: z_j = z_first + j dz
    z_first = depth + r6 * x0 + r8 * zc
    dz = r6 * dx
    z_last = z_first + (ns - 1) * dz
    inside = 0.0 <= z_first <= h and 0.0 <= z_last <= h
    hs = o + HEADER                   # strip rows
    ws = hs + STRIP_COLUMNS * ns      # wave rows
    h0 = h1 = v0 = v1 = ah = av = 0.0
    hf = vf = 0.0                     # the Froude-Krylov parts of h0 and v0 (acting on the axis)
    e = bb = qe = qb = 0.0
    for i in range(nc):
        b = ws + WAVE_COLUMNS * i
        aw, w, k, eps, cinv = sb[b], sb[b + 1], sb[b + 2], sb[b + 3], sb[b + 4]
        # phase at the first strip and its step along the hull
        th = eps + w * t - k * s - k * (x0 * cx + zc * cz)
        c, sn = math.cos(th), math.sin(th)
        dth = -k * dx * cx
        cd, sd = math.cos(dth), math.sin(dth)
        wep = w - k * p_axis          # encounter frequency at the axis point xi = 0
        kdp = k * dp_axis
        if inside:
            e = math.exp(-k * z_first)
            bb = math.exp(-2.0 * k * (h - z_first))
            qe = math.exp(-k * dz)
            qb = 1.0 / (qe * qe)
        gf = vfi = 0.0
        for j in range(ns):
            row = hs + STRIP_COLUMNS * j
            xi, fk, am = sb[row], sb[row + 1], sb[row + 2]
            if not inside:
                zj = z_first + j * dz
                zj = 0.0 if zj < 0.0 else (h if zj > h else zj)
                e = math.exp(-k * zj)
                bb = math.exp(-2.0 * k * (h - zj))
            g = aw * e * (1.0 + bb) * cinv * sn      # a omega F_h sin(theta_ij)
            hv = aw * e * (1.0 - bb) * cinv * c      # a omega F_v cos(theta_ij)
            wej = wep - kdp * xi
            fkw, amw = fk * w, am * wej
            wt = fkw + amw                           # transverse: rho V_j omega + m_j omega_e,ij
            wv = fkw + amw * cav                     # the same for the vertical acceleration
            wa = fk * (w + k1 * wej)                 # axial: rho V_j (omega + k1 omega_e,ij)
            h0 -= g * wt
            h1 -= xi * g * wt
            v0 += hv * wv
            v1 += xi * hv * wv
            ah -= g * wa
            av += hv * wa
            gf += g * fk
            vfi += hv * fk
            # next strip: angle addition and geometric steps of the depth functions
            c, sn = c * cd - sn * sd, sn * cd + c * sd
            if inside:
                e *= qe
                bb *= qb
        hf -= gf * w
        vf += vfi * w
    # forces: the acceleration along e (h) and down (v) rotated into the body frame
    X = cx * ah + r6 * av
    Y = cy * h0 + r7 * v0
    Z = cz * h0 + r8 * v0
    N = cy * h1 + r7 * v1
    # moments: the Froude-Krylov force on the axis (z_axis), the diffraction force at the CG's
    # height (module docstring)
    M = zc * (cx * hf + r6 * vf) - (cz * h1 + r8 * v1)
    K = -zc * (cy * hf + r7 * vf)
    return X, Y, Z, K, M, N


def orbital_velocity(sb, o: int, t: float, s: float, R, depth: float):
    """Velocity of the water at the CG due to the waves (u, v, w) (m/s, body FRD).

    The Airy velocities of the module docstring, u = a omega F_h cos(theta) along e and
    w = a omega F_v sin(theta) down, summed over the components at the CG's phase theta_i =
    eps_i + omega_i t - k_i S and depth (clipped to [0, h] as in :func:`wave_loads`), rotated
    into the body frame with R^T.  The 6-DOF hull's hydrodynamic forces act on the velocity
    relative to this water, nu - nu_orb (:func:`odrc.six_dof.scalar_accelerations`).

    Parameters are those of :func:`wave_loads` (``R`` body FRD -> NED, row-major; ``depth`` of
    the CG, m).  Returns a tuple of 3 floats.
    """
    ns, nc = int(sb[o + NS]), int(sb[o + NC])
    ex, ey, h = sb[o + COS_CHI], sb[o + SIN_CHI], sb[o + DEPTH]
    z = 0.0 if depth < 0.0 else (h if depth > h else depth)
    ws = o + HEADER + STRIP_COLUMNS * ns
    ue = wd = 0.0
    for i in range(nc):
        b = ws + WAVE_COLUMNS * i
        aw, w, k, eps, cinv = sb[b], sb[b + 1], sb[b + 2], sb[b + 3], sb[b + 4]
        th = eps + w * t - k * s
        e = math.exp(-k * z)
        bb = math.exp(-2.0 * k * (h - z))
        ue += aw * e * (1.0 + bb) * cinv * math.cos(th)
        wd += aw * e * (1.0 - bb) * cinv * math.sin(th)
    vn, ve = ex * ue, ey * ue
    return (R[0] * vn + R[3] * ve + R[6] * wd,
            R[1] * vn + R[4] * ve + R[7] * wd,
            R[2] * vn + R[5] * ve + R[8] * wd)


def rotation_ned(psi: float, theta: float = 0.0, phi: float = 0.0) -> tuple[float, ...]:
    """Row-major rotation body FRD -> NED of the ZYX Euler angles (yaw psi, pitch theta, roll phi)
    (Fossen 2021, eq. (2.18)), for :func:`wave_loads`."""
    cps, sps, cth, sth, cph, sph = (math.cos(psi), math.sin(psi), math.cos(theta), math.sin(theta),
                                    math.cos(phi), math.sin(phi))
    return (cps * cth, -sps * cph + cps * sth * sph, sps * sph + cps * cph * sth,
            sps * cth, cps * cph + sph * sth * sps, -cps * sph + sth * sps * cph,
            -sth, cth * sph, cth * cph)


def nominal_load_gains(sb, heading_rad: float, speed_m_s: float, depth_m: float, o: int = 0,
                       relative_sway: tuple[float, float] | None = None):
    """Sway force and yaw moment of each component on a straight, level run, per unit phase.

    On the nominal run -- heading psi, surge u0 through still water, level hull, rates zero,
    the CG at depth z -- :func:`wave_loads` is linear in each component, so component i
    contributes

        Y_i = Yc_i cos(theta_i) + Ys_i sin(theta_i),   N_i = Nc_i cos(theta_i) + Ns_i sin(theta_i)

    with theta_i = eps_i + omega_i t - k_i S the phase at the CG (the plant's
    ``wave_phases``).  The four gains are read off :func:`wave_loads` itself with the
    component alone at theta = 0 (cos) and theta = pi / 2 (sin): the load is computed in one
    place, and the design's disturbance model (``odrc.design``, E of the exosystem) is the
    plant's strip theory linearised about the nominal pose and speed.

    Parameters
    ----------
    sb : float sequence
        A strip block of :func:`strip_parameters` from index ``o`` on.
    heading_rad : float
        Nominal heading psi (rad, NED).
    speed_m_s : float
        Nominal surge speed u0 (m/s) relative to the water.
    depth_m : float
        Depth of the CG (m, down).
    relative_sway : (Y_v, N_v), optional
        The first column of A1(u0) of eq. (6) (N s/m, N s): the 6-DOF hull's Table 2 forces act
        on the sway velocity relative to the wave's orbital velocity v_orb
        (:func:`orbital_velocity`), so that on the nominal run the waves also force sway and
        yaw with -(Y_v, N_v) v_orb (linear terms; the quadratic ones are of second order at
        v = r = 0, and the Coriolis terms of the relative velocity cancel there,
        :func:`odrc.six_dof.scalar_accelerations`).  Added per component when given (dof 6).

    Returns
    -------
    Yc, Ys, Nc, Ns : ndarray (N,)
        N and N m per component, with the block's amplitudes.
    """
    sb = np.asarray(sb, dtype=float)
    ns, nc = int(sb[o + NS]), int(sb[o + NC])
    ws = o + HEADER + STRIP_COLUMNS * ns
    one = np.array(sb[o:ws + WAVE_COLUMNS])      # header and strips, room for one component
    one[NC] = 1.0
    R = rotation_ned(heading_rad)
    proj = speed_m_s * (math.cos(heading_rad) * sb[o + COS_CHI] + math.sin(heading_rad) * sb[o + SIN_CHI])
    out = np.zeros((4, nc))
    for i in range(nc):
        one[ws - o:] = sb[ws + WAVE_COLUMNS * i:ws + WAVE_COLUMNS * (i + 1)]
        for col, phase in ((0, 0.0), (1, 0.5 * math.pi)):
            one[ws - o + 3] = phase                # eps: theta = eps at t = 0, S = 0
            _, Y, _, _, _, N = wave_loads(one, 0, 0.0, 0.0, R, depth_m, proj, 0.0, 0.0, 0.0)
            if relative_sway is not None:
                v_orb = orbital_velocity(one, 0, 0.0, 0.0, R, depth_m)[1]
                Y -= relative_sway[0] * v_orb
                N -= relative_sway[1] * v_orb
            out[col, i], out[2 + col, i] = Y, N
    return out[0], out[1], out[2], out[3]
