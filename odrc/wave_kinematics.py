"""Linear (Airy) wave kinematics in water of finite depth: dispersion, encounter, orbital motion.

Pure functions (numpy and scipy only), SI units, radians.  z is the depth of a point below
the still-water surface (m, positive down, 0 <= z <= h) and h the water depth (m, the seabed
of the scenario).  A component of elevation amplitude a (m), frequency omega (rad/s) and
wave number k (rad/m) moves the water at depth z with (Airy theory; e.g. Dean & Dalrymple,
*Water Wave Mechanics for Engineers and Scientists*, 1991, ch. 3-4, or Faltinsen, *Sea
Loads on Ships and Offshore Structures*, 1990, table 2.1):

    horizontal velocity      a omega cosh(k (h - z)) / sinh(k h)   cos(theta)
    vertical velocity        a omega sinh(k (h - z)) / sinh(k h)   sin(theta)   (upwards)
    horizontal acceleration  a omega^2 cosh(k (h - z)) / sinh(k h) sin(theta)
    vertical acceleration   -a omega^2 sinh(k (h - z)) / sinh(k h) cos(theta)

with theta = k x - omega t + eps and omega^2 = g k tanh(k h).  In deep water (k h -> inf)
both depth factors tend to exp(-k z) and k to omega^2 / g: the formulas the plant used
before (:func:`odrc.waves.froude_krylov_gains`).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import newton

from .errors import ConfigError
from .model import GRAVITY_M_S2

def _check_depth(depth_m: float) -> float:
    h = float(depth_m)
    if not (np.isfinite(h) and h > 0.0):
        raise ConfigError(f"water depth h = {depth_m!r}: expected a number of metres > 0")
    return h


def wave_number(omega: np.ndarray | float, depth_m: float, g: float = GRAVITY_M_S2) -> np.ndarray:
    """k solving the dispersion relation omega^2 = g k tanh(k h), for every omega (rad/m).

    Vectorised Newton iteration (``scipy.optimize.newton`` on arrays) on
    f(x) = x tanh(x) - omega^2 h / g in x = k h, started from Guo's explicit approximation
    (Guo 2002, *Coastal Engineering* 47: x0 = y (1 - exp(-y^(5/4)))^(-2/5), y = omega^2 h / g,
    within 0.8 % for every y), which Newton takes to machine precision in a few steps.
    omega = 0 gives k = 0.

    Parameters
    ----------
    omega : array_like
        Wave frequencies (rad/s), >= 0.
    depth_m : float
        Water depth h (m), > 0.
    """
    h = _check_depth(depth_m)
    w = np.asarray(omega, dtype=float)
    if np.any(~np.isfinite(w)) or np.any(w < 0):
        raise ConfigError("wave frequencies omega: expected finite numbers >= 0 rad/s")
    y = w * w * h / g
    out = np.zeros_like(y)
    pos = y > 0
    if not np.any(pos):
        return out
    yp = y[pos]
    x0 = yp * (-np.expm1(-yp**1.25)) ** -0.4     # (omega sqrt(h/g))^(5/2) = y^(5/4); expm1: no underflow
    x = newton(lambda x: x * np.tanh(x) - yp, x0,
               fprime=lambda x: np.tanh(x) + x / np.cosh(np.minimum(x, 350.0)) ** 2,
               tol=1e-15, rtol=4 * np.finfo(float).eps, maxiter=50)
    out[pos] = np.asarray(x, dtype=float) / h
    return out


def deep_water_wave_number(omega: np.ndarray | float, g: float = GRAVITY_M_S2) -> np.ndarray:
    """k = omega^2 / g (rad/m), the deep-water limit of :func:`wave_number`."""
    w = np.asarray(omega, dtype=float)
    return w * w / g


def encounter_frequency(omega: np.ndarray | float, wave_number_rad_m: np.ndarray | float, speed_m_s: float,
                        encounter_angle_rad: np.ndarray | float) -> np.ndarray:
    """omega_e = omega - k U cos(beta) (rad/s) for a vehicle at speed U and encounter angle beta.

    beta = wave direction - heading (0 following sea, pi head sea), as in :mod:`odrc.waves`:
    one angle, or one per component (a short-crested sea), broadcast against omega.
    With the deep-water k = omega^2 / g this is :func:`odrc.waves.encounter_frequency`;
    in shallow water k is larger at the same omega, so the Doppler shift is larger too.
    """
    return np.asarray(omega, dtype=float) - np.asarray(wave_number_rad_m, dtype=float) * speed_m_s \
        * np.cos(encounter_angle_rad)


def depth_factors(wave_number_rad_m: np.ndarray | float, point_depth_m: float,
                  depth_m: float) -> tuple[np.ndarray, np.ndarray]:
    """The Airy depth functions at depth z below the surface in water of depth h.

    Returns
    -------
    horizontal : ndarray
        cosh(k (h - z)) / sinh(k h): horizontal orbital velocity per (a omega), horizontal
        orbital acceleration per (a omega^2); 1 / tanh(k h) at the surface.
    vertical : ndarray
        sinh(k (h - z)) / sinh(k h): the same for the vertical motion; 0 at the seabed.

    For k -> 0 the horizontal factor grows like 1 / (k h) (shallow-water waves move the
    whole column) and the vertical one tends to 1 - z / h.  For k = 0 exactly the limits of
    a ω-scaled quantity are returned as inf (horizontal) and 1 - z / h (vertical); callers
    multiply by omega = 0 there.
    """
    h = _check_depth(depth_m)
    z = float(point_depth_m)
    if not (0.0 <= z <= h):
        raise ConfigError(f"point depth z = {point_depth_m!r}: expected 0 <= z <= water depth {h:g} m")
    k = np.asarray(wave_number_rad_m, dtype=float)
    # cosh(k (h - z)) / sinh(k h) = exp(-k z) (1 + exp(-2 k (h - z))) / (1 - exp(-2 k h)): the
    # same quantity in a form that neither overflows for large k h nor loses digits (expm1)
    with np.errstate(divide="ignore", invalid="ignore"):
        decay = np.exp(-k * z)
        below = np.exp(-2.0 * k * (h - z))
        column = -np.expm1(-2.0 * k * h)
        horizontal = decay * (1.0 + below) / column
        vertical = decay * -np.expm1(-2.0 * k * (h - z)) / column
    zero = k == 0
    horizontal = np.where(zero, np.inf, horizontal)
    vertical = np.where(zero, 1.0 - z / h, vertical)
    return horizontal, vertical


def orbital_amplitudes(omega: np.ndarray | float, amplitude_m: np.ndarray | float, point_depth_m: float,
                       depth_m: float, g: float = GRAVITY_M_S2) -> dict[str, np.ndarray]:
    """Amplitudes of the orbital velocity (m/s) and acceleration (m/s^2) of each component at depth z.

    Returns a dict with ``k`` (rad/m), ``u`` (horizontal velocity), ``w`` (vertical
    velocity), ``u_dot`` and ``w_dot`` (the accelerations): a omega f and a omega^2 f with the
    factors of :func:`depth_factors`.
    """
    w = np.asarray(omega, dtype=float)
    a = np.asarray(amplitude_m, dtype=float)
    k = wave_number(w, depth_m, g)
    fh, fv = depth_factors(k, point_depth_m, depth_m)
    fh = np.where(w > 0, fh, 0.0)
    return {"k": k, "u": a * w * fh, "w": a * w * fv, "u_dot": a * w * w * fh, "w_dot": a * w * w * fv}


def surface_elevation(phases_rad: np.ndarray | float, wave_number_rad_m: np.ndarray | float,
                      amplitude_m: np.ndarray | float, direction_rad: np.ndarray | float,
                      north_m: np.ndarray | float, east_m: np.ndarray | float) -> np.ndarray:
    """Free-surface elevation eta (m, up) of a sum of Airy components around a point.

    eta(p) = sum_i a_i cos(theta_i - k_i (p - p_ref) . e_i),   e_i = (cos chi_i, sin chi_i)

    (e.g. Faltinsen 1990, eqs. (2.1) and (2.7); Dean & Dalrymple 1991, ch. 3: the linear
    elevation a cos(omega t - k x + eps) summed over components), with theta_i the phase of
    component i at the reference point p_ref (the plant's :meth:`odrc.plant.Plant.wave_phases`
    at the hull, eps_i + omega_i t - k_i S) and (north, east) = p - p_ref in NED.  A point
    down-wave of p_ref (larger (p - p_ref) . e_i) sees the crest later: the waves travel along
    e_i.  One chi for all components is a long-crested sea, one per component a short-crested
    one.

    Parameters
    ----------
    phases_rad : (N,) array_like
        theta_i at the reference point (rad).
    wave_number_rad_m : (N,) array_like
        k_i (rad/m), >= 0 (from :func:`wave_number`; 0 makes the component uniform in space).
    amplitude_m : (N,) array_like
        Elevation amplitudes a_i (m).
    direction_rad : float or (N,) array_like
        chi_i, the direction the waves propagate to (rad, NED: 0 north, pi/2 east): one for
        every component, or one per component.
    north_m, east_m : array_like
        Offsets of the points from p_ref (m), broadcast against each other; any shape.

    Returns
    -------
    ndarray
        eta at every point, the broadcast shape of ``north_m`` and ``east_m``; zeros for N = 0.
    """
    th = np.atleast_1d(np.asarray(phases_rad, dtype=float))
    k = np.atleast_1d(np.asarray(wave_number_rad_m, dtype=float))
    a = np.atleast_1d(np.asarray(amplitude_m, dtype=float))
    if not (th.ndim == k.ndim == a.ndim == 1 and th.size == k.size == a.size):
        raise ConfigError(f"surface_elevation: phases, wave numbers and amplitudes must be 1-D of one length, "
                          f"got shapes {th.shape}, {k.shape} and {a.shape}")
    dn, de = np.broadcast_arrays(np.asarray(north_m, dtype=float), np.asarray(east_m, dtype=float))
    chi = np.asarray(direction_rad, dtype=float)
    if chi.ndim == 0:
        along = (dn * np.cos(chi) + de * np.sin(chi)).reshape(1, -1)           # (p - p_ref) . e, (1, points)
    elif chi.shape == th.shape:
        along = np.cos(chi)[:, None] * dn.reshape(1, -1) + np.sin(chi)[:, None] * de.reshape(1, -1)  # (N, points)
    else:
        raise ConfigError(f"surface_elevation: direction_rad must be one angle or one per component "
                          f"({th.size}), got shape {chi.shape}")
    arg = th[:, None] - k[:, None] * along                                     # (N, points)
    return (a @ np.cos(arg)).reshape(dn.shape)
