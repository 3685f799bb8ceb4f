"""Strip-theory wave loads on the spheroid hull at its live pose: finite-depth Airy waves.

Pure mathematics (numpy and ``math`` only).  :func:`strip_parameters` builds, once, a float64
*strip block* from the hull (:class:`odrc.hull_geometry.Spheroid`), the sea and the water
depth; :func:`wave_loads` evaluates the load for one hull state from that block with scalar
operations only (loops, ``math``, indexing, no allocation), so that the plant's kernel runs it
as Python and numba compiles it to the same bits (``odrc.plant.fastpath.jit_kernel``).

Waves (linear Airy theory in water of depth h; :mod:`odrc.wave_kinematics`)
-----------------------------------------------------------------------------
Component i of elevation amplitude a_i, frequency omega_i and wave number k_i
(omega_i^2 = g k_i tanh(k_i h)) propagates along e_i = (cos chi_i, sin chi_i) (NED,
horizontal; one chi for a long-crested sea, one per component for a short-crested one) with
the phase theta_i(p, t) = eps_i + omega_i t - k_i p . e_i, p the position relative to the
water since t = 0, the plant's convention (``kernel.parameters``).  With the phase of :mod:`odrc.wave_kinematics`, k x - omega t + eps,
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
  metre) times the rate of change of the fluid velocity the section sees as the hull moves
  along its axis, a_enc = du/dt + U (x_b . grad) u (Newman eq. 7.142, the slender-body
  operator d/dt - U d/dx acting on the relative motion, U the hull's axial speed relative to
  the water).  For a linear component the only spatial dependence is the phase, so
  a_enc = a_loc omega_e,i / omega_i with the encounter frequency omega_e,i = omega_i - k_i U
  (x_b . e_i), the same for every strip (x_b . e_i is the horizontal projection of the axis on
  e_i).  Only the axial speed enters: the section's cross-flow motion (sway, heave, the
  strips' velocities from the rates) belongs to the cross-flow plane, where the rate of
  change is the water's own (second order, below).  The section's own acceleration through
  still water is not here: its added-mass force is in the manoeuvring coefficients (T of
  eq. (6)).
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

Second order (at the CG; ``SECOND_ORDER`` in the block, on by default).  The terms above are
linear in the wave amplitude, but evaluated at the hull's *displaced* position: a hull that
heaves with the water samples du/dt along its orbit, whose mean over a period is
-(u . grad) u, not zero.  Without the matching second-order terms a neutrally buoyant hull
sinks in a seaway (a downward mean force k (a omega F)^2 (rho V + A) per component; measured
before these terms: 8.4 m mean depth from a 5 m start in a 4 m beam sea, with the depth hold
on).  Two terms complete the accelerations to second order, both at the CG:

* Froude-Krylov: the material acceleration Du/Dt = du/dt + (u . grad) u, the quadratic term
  of Bernoulli's pressure, -rho grad(|u|^2 / 2) integrated over the volume (Newman 1977,
  sec. 4.7 and 6.18 for the second-order pressure; Faltinsen 1990, sec. 5.2, mean drift
  forces); force rho V (u . grad) u, acting on the axis like the linear Froude-Krylov force;
* diffraction: in the cross-flow plane the added mass takes the water's own material
  derivative, the convective part (u_c . grad) u with u_c = u - (u . x_b) x_b the water's
  cross-flow velocity (G.I. Taylor 1928 for a body in a non-uniform stream, Auton, Hunt &
  Prud'homme 1988: F = rho V Du/Dt + A (Du/Dt - dV/dt)); the axial part of the convection is
  the hull's own axial speed, the encounter frequency above (slender-body theory).  Force
  diag(k1 rho V, A_h, A_v) R^T (u_c . grad) u at the CG (the added masses in the body frame
  here, while the linear term splits C_a by world direction: the same for a level hull).

The velocity gradient of component i is symmetric and trace-free (irrotational,
incompressible): with s along e_i, du_e/ds = -dw/dz = k a omega F_h sin(theta) and
du_e/dz = dw/ds = -k a omega F_v cos(theta).  A hull carried with the water then feels, point
by point, its masses times the water particle's acceleration, the derivative of the
particle's velocity: the mean over a time T is (mass) (u(T) - u(0)) / T, which goes to zero
(tests/test_strip_theory.py checks the identity along a particle path).  A hull held still
in the cross-flow plane feels the mean (rho V + A_v) <(u . grad) u> upwards in a beam sea,
Taylor's force on a body in a non-uniform stream: the suction near the surface.  The moments
of the second-order forces about the CG other than the Froude-Krylov lever are of higher
order in k L and are left out.  (Rainey 1989 gives further slender-body terms at second
order; they are not here.)

Orbital velocity (the last three values of :func:`wave_loads`, :func:`orbital_velocity`): the
Airy velocity of the water at the CG, body FRD, with the same phases and depth functions; the
6-DOF hull's hydrodynamic (damping and lift) forces act on the velocity relative to it (Fossen
2021, ch. 10, relative velocity).  In a long wave (k L << 1) at rest,
expanding the phase along the hull, sin(theta - k xi cos beta) ~ sin(theta) - k xi cos(beta)
cos(theta), the yaw moment is the slender-body result

    N = (1 + C_a) rho k cos(beta) sin(beta) a omega^2 F_h cos(theta) integral S(xi) xi^2 dxi,

integral S xi^2 = V a^2 / 5 for the spheroid, beta = chi - psi: zero in beam (beta = 90 deg)
and head or following (0, 180 deg) seas for a level hull, largest at 45 deg (Newman 1977,
sec. 7.9, the Munk-type wave moment; tests/test_strip_theory.py).

Cost: per component three (cos, sin) pairs (the CG, the first strip, the step) and three
exponentials (the CG's depth function, the first strip's offset from it, the step; e^{-2 k h}
is in the block),
then the strips by angle-addition and geometric recurrences (equally spaced strips: the phase
steps by a constant angle, e^{-k z} by a constant factor).  The encounter frequency is the
same for every strip, so the loop only sums the accelerations times the strip masses and their
first moments along the hull (precomputed in the block): 12 multiplications per strip and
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
 DEPTH,                         # water depth h (m)
 Z_AXIS,                        # body FRD z of the hull axis relative to the CG (m)
 X0, DX,                        # first strip midpoint xi_0 = -a + dx / 2 (m), strip length dx (m)
 K1,                            # axial added mass per unit of Froude-Krylov mass (Lamb's k1)
 CA_RATIO,                      # C_a of the vertical (down) acceleration / C_a of the horizontal
 SECOND_ORDER,                  # 1.0: the second-order (convective) acceleration at the CG is on
 RHO_V, ADDED_H,                # sum of rho V_j (kg) and of C_a rho V_j (kg) over the strips
 RAMP_S,                        # the sea's ramp-in time T_r (s): amplitudes times r(t); 0 = none
 ) = range(12)
HEADER = RAMP_S + 1
#: per strip (NS rows): rho V_j (kg), rho V_j xi_j (kg m), m_j = C_a rho V_j (kg), m_j xi_j (kg m),
#: xi_j the strip's midpoint (m)
STRIP_COLUMNS = 4
#: per component (NC rows): a omega (m/s), omega (rad/s), k (rad/m), eps (rad), 1 / (1 - exp(-2 k h)),
#: cos chi_i, sin chi_i (its propagation direction, NED), exp(-2 k h)
WAVE_COLUMNS = 8
#: offset of eps in a component's row
EPS_COLUMN = 3


def block_size(n_strips: int, n_components: int) -> int:
    """Length of the strip block."""
    return HEADER + STRIP_COLUMNS * n_strips + WAVE_COLUMNS * n_components


def strip_parameters(spheroid: Spheroid, amplitudes_m, frequencies_rad_s, phases_rad, direction_rad,
                     water_depth_m: float, *, n_strips: int = 20, rho_kg_m3: float = RHO_SEAWATER_KG_M3,
                     added_mass_coefficient: float = 1.0, z_axis_m: float = 0.0,
                     vertical_added_mass_coefficient: float | None = None,
                     second_order: bool = True, ramp_s: float = 0.0) -> np.ndarray:
    """The strip block of :func:`wave_loads` (layout: the offsets above; module docstring).

    Parameters
    ----------
    spheroid : Spheroid
        Hull shape (:func:`odrc.hull_geometry.neutral_spheroid`).
    amplitudes_m, frequencies_rad_s, phases_rad : array (N,)
        Elevation amplitude a_i (m), frequency omega_i (rad/s, > 0) and phase eps_i (rad) of
        each component; theta_i = eps_i + omega_i t - k_i e_i . p at the CG.
    direction_rad : float or array (N,)
        Propagation direction chi (NED, rad): one for a long-crested sea, or one per component
        (a short-crested sea, :func:`odrc.waves.spreading_directions`).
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
    second_order : bool
        Add the second-order acceleration at the CG (module docstring, "Second order"); False
        gives the linear load (the design's linearisation, :func:`nominal_load_gains`).
    ramp_s : float
        T_r (s), [0, 1e4]: the sea is brought in over the first T_r seconds, every amplitude
        times r(t) = (1 - cos(pi t / T_r)) / 2 (1 from T_r on; 0 = the full sea from t = 0), so
        that a hull started at rest in still water does not meet the full orbital velocity at
        once (the start-up transient of a neutrally buoyant hull, which has no heave
        stiffness, would otherwise carry it metres off its depth).  r'(t) is not added to the
        accelerations: the ramp is a start-up device, not a wave.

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
    chi = np.asarray(direction_rad, dtype=float)
    if chi.ndim > 1 or (chi.ndim == 1 and chi.shape != w.shape):
        raise ConfigError(f"wave directions: expected one number or {w.size} (one per component), got shape "
                          f"{chi.shape}")
    chi = np.broadcast_to(chi, w.shape)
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
    out[DEPTH], out[Z_AXIS] = h, float(z_axis_m)
    out[X0], out[DX] = mid[0], dx
    out[K1] = lamb_coefficients(spheroid).k1
    ca = check_range("added_mass_coefficient", added_mass_coefficient, 0.0, 10.0, low_open=True)
    cv = ca if vertical_added_mass_coefficient is None else check_range(
        "vertical_added_mass_coefficient", vertical_added_mass_coefficient, 0.0, 10.0)
    out[CA_RATIO] = cv / ca
    out[SECOND_ORDER] = 1.0 if second_order else 0.0
    out[RHO_V] = float(np.sum(rho_kg_m3 * volume))
    out[ADDED_H] = float(np.sum(added_mass_coefficient * rho_kg_m3 * volume))
    out[RAMP_S] = check_range("wave.ramp_s", ramp_s, 0.0, 1e4)
    fk = rho_kg_m3 * volume
    am = added_mass_coefficient * fk
    out[HEADER:HEADER + STRIP_COLUMNS * ns] = np.column_stack([fk, fk * mid, am, am * mid]).ravel()
    out[HEADER + STRIP_COLUMNS * ns:] = np.column_stack(
        [a * w, w, k, eps, -1.0 / np.expm1(-2.0 * k * h), np.cos(chi), np.sin(chi), np.exp(-2.0 * k * h)]).ravel()
    return out


def ramp_factor(t: float, ramp_s: float) -> float:
    """r(t) of the sea's ramp-in (:func:`strip_parameters`): (1 - cos(pi t / T_r)) / 2 for
    0 <= t < T_r, 0 before, 1 from T_r on, and 1 for T_r = 0 (no ramp)."""
    if ramp_s > 0.0 and t < ramp_s:
        return 0.5 - 0.5 * math.cos(math.pi * t / ramp_s) if t > 0.0 else 0.0
    return 1.0


def wave_loads(sb, o: int, t: float, dn: float, de: float, R, depth: float,
               vn: float, ve: float, vd: float, p: float, q: float, r: float):
    """Wave force and moment on the hull and the waves' velocity at its CG.

    Parameters
    ----------
    sb : float sequence
        Holds the strip block of :func:`strip_parameters` from index ``o`` on (the plant
        embeds it in its parameter vector).
    o : int
        Offset of the block in ``sb``.
    t : float
        Time (s).
    dn, de : float
        Horizontal displacement of the CG relative to the water since t = 0 (m, NED): the
        phase at the CG is theta_i = eps_i + omega_i t - k_i (dn cos chi_i + de sin chi_i).
    R : sequence of 9 floats
        Rotation body FRD -> world NED, row-major (R[0] R[1] R[2] is the north row).
    depth : float
        Depth of the CG below the still surface (m).
    vn, ve, vd : float
        Velocity of the CG relative to the water (m/s, NED): its axial part (along x_b) sets
        the encounter frequencies.
    p, q, r : float
        Body angular rates (rad/s, FRD): the axis point's axial speed is the CG's plus
        q z_axis; p and r do not enter (the strips' cross-flow velocities are not in the
        encounter frequency, module docstring), the full rates are kept for the callers.

    Returns
    -------
    tuple of 9 floats
        (X, Y, Z, K, M, N) (N, N m; body FRD, about the CG) and the orbital velocity
        (u_orb, v_orb, w_orb) of the water at the CG (m/s, body FRD).
    """
    ns, nc = int(sb[o + NS]), int(sb[o + NC])
    h, zc, x0, dx, k1 = sb[o + DEPTH], sb[o + Z_AXIS], sb[o + X0], sb[o + DX], sb[o + K1]
    cav = sb[o + CA_RATIO]
    ramp = ramp_factor(t, sb[o + RAMP_S])
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = R[0], R[1], R[2], R[3], R[4], R[5], R[6], R[7], R[8]
    # the hull's axial speed relative to the water at its axis: the CG's plus (omega x
    # (0, 0, zc)) . x_b = q zc, the same for every strip
    u_axial = r0 * vn + r3 * ve + r6 * vd + q * zc
    # depths along the axis: z_j = z_first + j dz; the CG's depth clipped like the strips'
    z_first = depth + r6 * x0 + r8 * zc
    dz = r6 * dx
    z_last = z_first + (ns - 1) * dz
    inside = 0.0 <= z_first <= h and 0.0 <= z_last <= h
    zg = 0.0 if depth < 0.0 else (h if depth > h else depth)
    derive = inside and zg == depth   # the strips' depth functions from the CG's
    hs = o + HEADER                   # strip rows
    ws = hs + STRIP_COLUMNS * ns      # wave rows
    # accelerations times masses: horizontal ones in world north / east (h*), vertical (v*)
    h0n = h0e = h1n = h1e = ahn = ahe = hfn = hfe = 0.0
    v0 = v1 = av = vf = 0.0
    # the water's velocity at the CG (NED) and the gradient of the velocity there (symmetric)
    un = ue = ud = 0.0
    gnn = gne = gee = gnd = ged = gdd = 0.0
    ep = em = qe = qi = 0.0
    for i in range(nc):
        b = ws + WAVE_COLUMNS * i
        aw, w, k, eps, cinv, ex, ey = sb[b], sb[b + 1], sb[b + 2], sb[b + 3], sb[b + 4], sb[b + 5], sb[b + 6]
        e2h = sb[b + 7]
        aw *= ramp
        # e in the body frame: cx along the axis, cz down the body
        cx = r0 * ex + r3 * ey
        cz = r2 * ex + r5 * ey
        thc = eps + w * t - k * (dn * ex + de * ey)
        cc, sc = math.cos(thc), math.sin(thc)
        # Airy kinematics at the CG: e^{-k z} and e^{-k (2 h - z)} = e^{-2 k h} / e^{-k z}
        eg = math.exp(-k * zg)
        emg = e2h / eg if eg > 0.0 else 0.0        # (an underflowed e^{-k z}: e^{-k (2 h - z)} <= it)
        awc = aw * cinv
        uh = awc * (eg + emg)                      # a omega F_h
        uv = awc * (eg - emg)                      # a omega F_v
        ua = uh * cc
        un += ex * ua
        ue += ey * ua
        ud += uv * sc
        gs = k * uh * sc                           # d u_e / d s = -d w / dz
        gc = k * uv * cc                           # -d u_e / dz = -d w / d s
        gnn += ex * ex * gs
        gne += ex * ey * gs
        gee += ey * ey * gs
        gnd -= ex * gc
        ged -= ey * gc
        gdd -= gs
        # phase at the first strip and its step along the hull
        th = thc - k * (x0 * cx + zc * cz)
        c, sn = math.cos(th), math.sin(th)
        dth = -k * dx * cx
        cd, sd = math.cos(dth), math.sin(dth)
        wep = w - k * u_axial * cx                 # encounter frequency, every strip
        # e^{-k z} and e^{-k (2 h - z)} at the first strip and their steps: F_h and F_v are
        # cinv (ep + em) and cinv (ep - em)
        if inside:
            if derive:
                q0 = math.exp(-k * (z_first - depth))
                ep = eg * q0
                em = emg / q0 if q0 > 0.0 else 0.0
            else:
                ep = math.exp(-k * z_first)
                em = e2h / ep if ep > 0.0 else 0.0
            qe = math.exp(-k * dz)
            qi = 1.0 / qe
        # strip sums of the accelerations times the masses and their first moments
        g1 = g2 = g3 = g4 = 0.0
        v1s = v2s = v3s = v4s = 0.0
        for j in range(ns):
            row = hs + STRIP_COLUMNS * j
            fk, fkx, am, amx = sb[row], sb[row + 1], sb[row + 2], sb[row + 3]
            if not inside:
                zj = z_first + j * dz
                zj = 0.0 if zj < 0.0 else (h if zj > h else zj)
                ep = math.exp(-k * zj)
                em = e2h / ep if ep > 0.0 else 0.0
            g = awc * (ep + em) * sn                 # a omega F_h sin(theta_ij)
            hv = awc * (ep - em) * c                 # a omega F_v cos(theta_ij)
            g1 += g * fk
            g2 += g * am
            g3 += g * amx
            g4 += g * fkx
            v1s += hv * fk
            v2s += hv * am
            v3s += hv * amx
            v4s += hv * fkx
            # next strip: angle addition and geometric steps of the depth functions
            c, sn = c * cd - sn * sd, sn * cd + c * sd
            if inside:
                ep *= qe
                em *= qi
        # transverse: rho V_j omega + m_j omega_e,i (the vertical part with C_a,v / C_a);
        # axial: rho V_j (omega + k1 omega_e,i)
        h0 = -(w * g1 + wep * g2)
        h1 = -(w * g4 + wep * g3)
        v0 += w * v1s + cav * wep * v2s
        v1 += w * v4s + cav * wep * v3s
        wk1 = w + k1 * wep
        ah = -wk1 * g1
        av += wk1 * v1s
        vf += w * v1s
        h0n += ex * h0
        h0e += ey * h0
        h1n += ex * h1
        h1e += ey * h1
        ahn += ex * ah
        ahe += ey * ah
        hfn -= ex * g1 * w
        hfe -= ey * g1 * w
    # forces: the world accelerations times masses rotated into the body frame (R^T)
    X = r0 * ahn + r3 * ahe + r6 * av
    Y = r1 * h0n + r4 * h0e + r7 * v0
    Z = r2 * h0n + r5 * h0e + r8 * v0
    N = r1 * h1n + r4 * h1e + r7 * v1
    # moments: the Froude-Krylov force on the axis (z_axis), the diffraction force at the CG's
    # height (module docstring)
    fkx = r0 * hfn + r3 * hfe + r6 * vf
    fky = r1 * hfn + r4 * hfe + r7 * vf
    M = zc * fkx - (r2 * h1n + r5 * h1e + r8 * v1)
    K = -zc * fky
    if sb[o + SECOND_ORDER] != 0.0:
        # convective acceleration (u . grad) u of the water (Froude-Krylov: the quadratic
        # pressure) and (u_c . grad) u with the water's cross-flow velocity (diffraction)
        cn_ = gnn * un + gne * ue + gnd * ud
        ce_ = gne * un + gee * ue + ged * ud
        cd_ = gnd * un + ged * ue + gdd * ud
        uax = r0 * un + r3 * ue + r6 * ud
        ucn, uce, ucd = un - uax * r0, ue - uax * r3, ud - uax * r6
        bn = gnn * ucn + gne * uce + gnd * ucd
        be = gne * ucn + gee * uce + ged * ucd
        bd = gnd * ucn + ged * uce + gdd * ucd
        rv, ma = sb[o + RHO_V], sb[o + ADDED_H]
        fx2 = rv * (r0 * cn_ + r3 * ce_ + r6 * cd_)
        fy2 = rv * (r1 * cn_ + r4 * ce_ + r7 * cd_)
        X += fx2 + k1 * rv * (r0 * bn + r3 * be + r6 * bd)
        Y += fy2 + ma * (r1 * bn + r4 * be + r7 * bd)
        Z += rv * (r2 * cn_ + r5 * ce_ + r8 * cd_) + ma * cav * (r2 * bn + r5 * be + r8 * bd)
        K -= zc * fy2
        M += zc * fx2
    return (X, Y, Z, K, M, N,
            r0 * un + r3 * ue + r6 * ud, r1 * un + r4 * ue + r7 * ud, r2 * un + r5 * ue + r8 * ud)


def orbital_velocity(sb, o: int, t: float, dn: float, de: float, R, depth: float):
    """Velocity of the water at the CG due to the waves (u, v, w) (m/s, body FRD).

    The last three values of :func:`wave_loads` (one evaluation of the physics): the Airy
    velocities u = a omega F_h cos(theta) along e_i and w = a omega F_v sin(theta) down,
    summed over the components at the CG's phase and depth (clipped to [0, h]), rotated into
    the body frame with R^T.  The 6-DOF hull's hydrodynamic forces act on the velocity
    relative to this water, nu - nu_orb (:func:`odrc.six_dof.scalar_accelerations`).
    Parameters are those of :func:`wave_loads`; returns a tuple of 3 floats.
    """
    out = wave_loads(sb, o, t, dn, de, R, depth, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    return out[6], out[7], out[8]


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

    with theta_i = eps_i + omega_i t - k_i e_i . p the phase at the CG (the plant's
    ``wave_phases``).  The four gains are read off :func:`wave_loads` itself (its second-order
    term off) with the component alone at theta = 0 (cos) and theta = pi / 2 (sin): the load
    is computed in one place, and the design's disturbance model (``odrc.design``, E of the
    exosystem) is the plant's strip theory linearised about the nominal pose and speed.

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
    one[SECOND_ORDER] = 0.0                     # the linearisation
    one[RAMP_S] = 0.0                           # of the full sea
    R = rotation_ned(heading_rad)
    vn, ve = speed_m_s * math.cos(heading_rad), speed_m_s * math.sin(heading_rad)
    out = np.zeros((4, nc))
    for i in range(nc):
        one[ws - o:] = sb[ws + WAVE_COLUMNS * i:ws + WAVE_COLUMNS * (i + 1)]
        for col, phase in ((0, 0.0), (1, 0.5 * math.pi)):
            one[ws - o + EPS_COLUMN] = phase       # eps: theta = eps at t = 0 at the origin
            load = wave_loads(one, 0, 0.0, 0.0, 0.0, R, depth_m, vn, ve, 0.0, 0.0, 0.0, 0.0)
            Y, N = load[1], load[5]
            if relative_sway is not None:
                v_orb = load[7]
                Y -= relative_sway[0] * v_orb
                N -= relative_sway[1] * v_orb
            out[col, i], out[2 + col, i] = Y, N
    return out[0], out[1], out[2], out[3]
