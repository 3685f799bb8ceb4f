"""Irregular sea: spectra (10), components (11), directional spreading, encounter frequency,
exosystem (13)-(15).

The sea is long-crested (every component travels one way) unless a directional spreading
gives each component its own direction (:func:`cos_power_directions`, a short-crested sea).

Conventions
-----------
* Frequencies in rad/s, elevations in m, spectra in m^2 s/rad.
* ``encounter_angle_rad`` (beta) is the angle between the wave propagation direction and the
  vehicle's heading, beta = wave_direction - psi: beta = 0 is a following sea, pi a head sea
  (Fossen's convention), so omega_e = omega - omega^2 u0 / g cos(beta).
* A component i contributes ``gain_i * cos(theta_i)`` to d, theta_i = omega_e,i t + eps_i.
  For an elevation, gain_i = T_i = sqrt(2 S(omega_i) d_omega) (eq. (11)).  The paper's ``H``
  holds the gains directly (it scales them in a way it does not print).

The exosystem holds one unit-amplitude oscillator per component:
w = [cos theta_1 .. cos theta_N, d/dt cos theta_1 .. d/dt cos theta_N], so that
w' = F w with F = [[0, I], [-Omega, 0]], Omega = diag(omega_e,i^2) and d = H w with
H = [gain_1 .. gain_N, 0 .. 0] (eqs (13)-(15)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from scipy.special import betaincinv, gamma as gamma_function

from .errors import ConfigError, check_range
from .model import GRAVITY_M_S2
from .wave_kinematics import depth_factors, wave_number

#: Phillips constant of the Pierson-Moskowitz spectrum, A_pm = 8.1e-3 g^2 (eq. (10)).
PM_ALPHA = 8.1e-3
#: B_pm = PM_BETA / H_1/3^2 (eq. (10)), rad^4/s^4 m^2.
PM_BETA = 3.11


def pierson_moskowitz(omega: np.ndarray, significant_height_m: float,
                      g: float = GRAVITY_M_S2) -> np.ndarray:
    """Pierson-Moskowitz spectrum S(omega) = A/omega^5 exp(-B/omega^4), eq. (10).

    A = 8.1e-3 g^2, B = 3.11 / H_1/3^2.  Its zeroth moment is A / (4 B) ~= H_1/3^2 / 16
    (the 3.11 is rounded: 0.26 % above with g = 9.81) and it peaks at (4 B / 5)^(1/4).

    Parameters
    ----------
    omega : array_like
        Wave frequencies (rad/s), > 0.
    significant_height_m : float
        H_1/3 (m), >= 0; 0 gives a calm sea.
    """
    omega = np.asarray(omega, dtype=float)
    if significant_height_m <= 0.0:
        return np.zeros_like(omega)
    A = PM_ALPHA * g**2
    B = PM_BETA / significant_height_m**2
    with np.errstate(over="ignore", divide="ignore"):
        return np.where(omega > 0, A / omega**5 * np.exp(-B / np.maximum(omega, 1e-12) ** 4), 0.0)


def pm_peak_frequency(significant_height_m: float) -> float:
    """Peak frequency (rad/s) of the PM spectrum, (4 B_pm / 5)^(1/4)."""
    return (4.0 * PM_BETA / (5.0 * significant_height_m**2)) ** 0.25


def jonswap(omega: np.ndarray, significant_height_m: float, peak_frequency_rad_s: float | None = None,
            gamma: float = 3.3, sigma_a: float = 0.07, sigma_b: float = 0.09) -> np.ndarray:
    """JONSWAP spectrum for fetch-limited seas, normalised to the given H_1/3.

    S_J(omega) = C(gamma) S_PM*(omega) gamma^exp(-(omega - omega_p)^2 / (2 sigma^2 omega_p^2)),
    with S_PM* = 5/16 H_1/3^2 omega_p^4 omega^-5 exp(-5/4 (omega_p/omega)^4) (the two-parameter
    PM form), sigma = sigma_a below the peak and sigma_b above, and C(gamma) = 1 - 0.287 ln gamma
    (DNV-RP-C205 3.5.5), which keeps m0 within about 1 % of H_1/3^2 / 16 for 1 <= gamma <= 7.
    gamma = 1 gives the PM spectrum with the same H_1/3 and peak.

    Parameters
    ----------
    peak_frequency_rad_s : float, optional
        omega_p; default the PM peak for this H_1/3 (:func:`pm_peak_frequency`).
    gamma : float
        Peak enhancement factor, 1..7 (3.3 is the JONSWAP mean).
    """
    check_range("gamma", gamma, 1.0, 7.0)
    omega = np.asarray(omega, dtype=float)
    if significant_height_m <= 0.0:
        return np.zeros_like(omega)
    wp = pm_peak_frequency(significant_height_m) if peak_frequency_rad_s is None else peak_frequency_rad_s
    safe = np.maximum(omega, 1e-12)
    sigma = np.where(omega <= wp, sigma_a, sigma_b)
    pm = 5.0 / 16.0 * significant_height_m**2 * wp**4 / safe**5 * np.exp(-1.25 * (wp / safe) ** 4)
    peak = gamma ** np.exp(-((omega - wp) ** 2) / (2.0 * sigma**2 * wp**2))
    return np.where(omega > 0, (1.0 - 0.287 * np.log(gamma)) * pm * peak, 0.0)


def encounter_frequency(omega: np.ndarray, speed_m_s: float, encounter_angle_rad: np.ndarray | float,
                        g: float = GRAVITY_M_S2) -> np.ndarray:
    """Frequency of encounter omega_e = omega - omega^2 U / g cos(beta) (rad/s), below eq. (11).

    ``encounter_angle_rad``: one beta, or one per component (a short-crested sea), broadcast
    against ``omega``.  Note omega_e can be negative or zero in following seas at speed;
    callers that build an exosystem take its magnitude (the oscillator only sees omega_e^2).
    """
    omega = np.asarray(omega, dtype=float)
    return omega - omega**2 * speed_m_s / g * np.cos(encounter_angle_rad)


def cos_power_normalisation(exponent: float) -> float:
    """C(n) = Gamma(1 + n/2) / (sqrt(pi) Gamma(1/2 + n/2)) of the cos-power spreading function.

    The constant that makes C(n) cos^n(theta) integrate to 1 over |theta| <= pi/2
    (DNV-RP-C205, 2010, sec. 3.5.8, the directional spreading of short-crested seas; see
    :func:`cos_power_spreading`).
    """
    n = check_range("wave.spreading_exponent", exponent, 0.0, None, low_open=True)
    return float(gamma_function(1.0 + 0.5 * n) / (math.sqrt(math.pi) * gamma_function(0.5 + 0.5 * n)))


def cos_power_spreading(theta_rad: np.ndarray | float, mean_direction_rad: float,
                        exponent: float) -> np.ndarray:
    """Directional spreading function D(theta) = C(n) cos^n(theta - theta0) (1/rad), 0 beyond pi/2.

    The short-crested sea's spectrum is S(omega, theta) = S(omega) D(theta - theta0)
    (DNV-RP-C205, 2010, sec. 3.5.8: "Directional distribution of wind sea and swell";
    n = 2 for wind sea, n >= 6 for swell), C(n) from :func:`cos_power_normalisation`.

    Parameters
    ----------
    theta_rad : array_like
        Propagation directions theta (rad, NED).
    mean_direction_rad : float
        theta0, the main (mean) direction of propagation (rad, NED).
    exponent : float
        n > 0.
    """
    c = cos_power_normalisation(exponent)
    x = np.asarray(theta_rad, dtype=float) - float(mean_direction_rad)
    x = np.remainder(x + np.pi, 2.0 * np.pi) - np.pi          # wrapped to [-pi, pi)
    inside = np.abs(x) <= 0.5 * np.pi
    return np.where(inside, c * np.abs(np.cos(x)) ** float(exponent), 0.0)


def cos_power_quantile(q: np.ndarray | float, exponent: float) -> np.ndarray:
    """F^-1(q): the offset x from the mean direction (rad, |x| <= pi/2) below which a fraction q
    of the cos-power spreading's energy lies, F(x) = int_{-pi/2}^{x} C(n) cos^n(t) dt.

    With u = sin^2 x the spreading becomes a Beta(1/2, (n + 1)/2) distribution of u, so
    F(x) = 1/2 + sign(x) I_{sin^2 x}(1/2, (n + 1)/2) / 2 with I the regularised incomplete beta
    function, and x = sign(q - 1/2) arcsin(sqrt(I^-1(|2 q - 1|))) (``scipy.special.betaincinv``,
    exact to rounding).

    Parameters
    ----------
    q : array_like
        Fractions in [0, 1].
    exponent : float
        n > 0 of :func:`cos_power_spreading`.
    """
    n = check_range("wave.spreading_exponent", exponent, 0.0, None, low_open=True)
    q = np.asarray(q, dtype=float)
    if np.any(~np.isfinite(q)) or np.any((q < 0.0) | (q > 1.0)):
        raise ConfigError("cos_power_quantile: expected fractions q in [0, 1]")
    u = betaincinv(0.5, 0.5 * (n + 1.0), np.abs(2.0 * q - 1.0))
    return np.sign(q - 0.5) * np.arcsin(np.sqrt(u))


def cos_power_directions(n_components: int, mean_direction_rad: float, exponent: float,
                         rng: np.random.Generator) -> np.ndarray:
    """One propagation direction per frequency component of a short-crested sea (rad, NED).

    The "single direction per frequency" discretisation of S(omega, theta) = S(omega)
    D(theta - theta0): component i keeps its frequency and amplitude (the N components of the
    long-crested sea, so no phase locking of components that share a frequency) and travels in
    chi_i.  The N directions are the mid-quantiles theta0 + F^-1((j + 1/2) / N), j = 0 .. N-1,
    of the cos-power spreading D of :func:`cos_power_spreading` (DNV-RP-C205, 2010, sec.
    3.5.8; :func:`cos_power_quantile`), so that the set of directions has the distribution of
    D (mean theta0, all within theta0 +- pi/2), assigned to the frequencies in the random
    order ``rng.permutation(N)``.

    Parameters
    ----------
    n_components : int
        N >= 0.
    mean_direction_rad : float
        theta0 (rad, NED), the mean direction of propagation.
    exponent : float
        n of the spreading, [1, 50]: 2 for wind sea, >= 6 for swell.
    rng : numpy.random.Generator
        Draws the permutation (one ``permutation`` call).

    Returns
    -------
    ndarray (N,)
        chi_i, in the frequencies' order.
    """
    n = int(n_components)
    if n < 0 or n != n_components:
        raise ConfigError(f"wave.components = {n_components!r}: expected an integer >= 0")
    check_range("wave.spreading_exponent", exponent, 1.0, 50.0)
    offsets = cos_power_quantile((np.arange(n) + 0.5) / max(n, 1), exponent)
    return float(mean_direction_rad) + offsets[rng.permutation(n)]


@dataclass(frozen=True)
class WaveComponents:
    """A discretised sea: frequencies, elevation amplitudes and random phases, eq. (11).

    Attributes
    ----------
    omega : ndarray (N,)
        Component frequencies (rad/s), midpoints of equal bins.
    amplitude_m : ndarray (N,)
        T_i = sqrt(2 S(omega_i) d_omega) (m).
    phase_rad : ndarray (N,)
        eps_i ~ U(0, 2 pi).
    d_omega : float
        Bin width (rad/s).
    """

    omega: np.ndarray
    amplitude_m: np.ndarray
    phase_rad: np.ndarray
    d_omega: float

    @property
    def significant_height_m(self) -> float:
        """4 sqrt(m0) of the discretised spectrum, m0 = sum T_i^2 / 2."""
        return float(4.0 * np.sqrt(0.5 * np.sum(self.amplitude_m**2)))


def discretise_spectrum(spectrum: np.ndarray | None, omega_min: float, omega_max: float, n: int,
                        seed: int | np.random.Generator | None, *, significant_height_m: float | None = None,
                        kind: str = "pm", gamma: float = 3.3,
                        peak_frequency_rad_s: float | None = None) -> WaveComponents:
    """Split a spectrum into ``n`` equal bins on [omega_min, omega_max] with seeded phases, eq. (11).

    Either pass ``spectrum`` (a callable omega -> S) or ``kind`` ("pm" or "jonswap") with
    ``significant_height_m``.  Phases come from ``numpy.random.default_rng(seed)``: one
    ``uniform`` draw of n values; a Generator passed as ``seed`` is used (and advanced) as it is.
    """
    n = int(n)
    if n < 1:
        raise ConfigError(f"wave.components = {n}: expected an integer >= 1")
    check_range("wave.omega_min_rad_s", omega_min, 0.0, None, low_open=True)
    if not omega_max > omega_min:
        raise ConfigError(f"wave.omega_max_rad_s = {omega_max!r}: expected a number > omega_min ({omega_min:g})")
    dw = (omega_max - omega_min) / n
    omega = omega_min + dw * (np.arange(n) + 0.5)
    if spectrum is not None:
        S = np.asarray(spectrum(omega), dtype=float)
    elif kind == "pm":
        S = pierson_moskowitz(omega, significant_height_m or 0.0)
    elif kind == "jonswap":
        S = jonswap(omega, significant_height_m or 0.0, peak_frequency_rad_s, gamma)
    else:
        raise ConfigError(f"wave.spectrum = {kind!r}: expected one of pm, jonswap")
    amplitude = np.sqrt(2.0 * S * dw)
    phase = np.random.default_rng(seed).uniform(0.0, 2.0 * np.pi, n)
    return WaveComponents(omega, amplitude, phase, dw)


def wave_elevation(t: np.ndarray, components: WaveComponents, speed_m_s: float = 0.0,
                   encounter_angle_rad: float = 0.0) -> np.ndarray:
    """zeta(t) = sum T_i cos(omega_e,i t + eps_i) (m), eq. (11), at fixed speed and angle."""
    we = encounter_frequency(components.omega, speed_m_s, encounter_angle_rad)
    t = np.asarray(t, dtype=float)
    return np.cos(np.multiply.outer(t, we) + components.phase_rad) @ components.amplitude_m


def exosystem(frequencies_rad_s: np.ndarray, gains: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """F and H of the wave exosystem, eqs (13)-(15).

    Parameters
    ----------
    frequencies_rad_s : array (N,)
        The frequencies the components are seen at (encounter frequencies), rad/s; only
        their squares enter.
    gains : array (N,)
        Contribution of each unit oscillator to d.

    Returns
    -------
    F : ndarray (2N, 2N)
        [[0, I], [-Omega, 0]], Omega = diag(omega_i^2).
    H : ndarray (1, 2N)
        [gains, 0 ... 0].
    """
    w = np.atleast_1d(np.asarray(frequencies_rad_s, dtype=float))
    gains = np.atleast_1d(np.asarray(gains, dtype=float))
    if w.shape != gains.shape or w.ndim != 1:
        raise ConfigError(f"wave gains: expected shape {w.shape} like the frequencies, got {gains.shape}")
    n = w.size
    F = np.zeros((2 * n, 2 * n))
    F[:n, n:] = np.eye(n)
    F[n:, :n] = -np.diag(w**2)
    H = np.zeros((1, 2 * n))
    H[0, :n] = gains
    return F, H


def exosystem_state(t: np.ndarray | float, frequencies_rad_s: np.ndarray,
                    phases_rad: np.ndarray) -> np.ndarray:
    """w(t) = [cos(omega_i t + eps_i), -omega_i sin(omega_i t + eps_i)], shape (..., 2N).

    This is the exact solution of w' = F w from w(0) = exosystem_state(0, ...).
    """
    w = np.asarray(frequencies_rad_s, dtype=float)
    theta = np.multiply.outer(np.asarray(t, dtype=float), w) + np.asarray(phases_rad, dtype=float)
    return np.concatenate([np.cos(theta), -w * np.sin(theta)], axis=-1)


def froude_krylov_gains(omega: np.ndarray, amplitude_m: np.ndarray, depth_m: float,
                        displaced_volume_m3: float, rho_kg_m3: float = 1025.0,
                        added_mass_coefficient: float = 1.0, g: float = GRAVITY_M_S2,
                        encounter_angle_rad: np.ndarray | float = math.pi / 2,
                        water_depth_m: float | None = None) -> np.ndarray:
    """Sway force per wave component (N) on a small submerged body: the Morison inertia term.

    F_i = rho V (1 + C_a) omega_i^2 T_i F_h(k_i, z) |sin beta|: the athwartships component of
    the horizontal orbital acceleration at the body's depth ``z`` = ``depth_m`` times its
    displaced plus added mass (G.I. Taylor 1928).  In water of depth h = ``water_depth_m``,
    k_i solves omega_i^2 = g k tanh(k h) and F_h = cosh(k (h - z)) / sinh(k h)
    (:func:`odrc.wave_kinematics.depth_factors`); ``water_depth_m = None`` is deep water,
    k_i = omega_i^2 / g and F_h = exp(-k_i z), the limit of the former for k h -> inf.  beta
    is the encounter angle (0 following, pi/2 beam, pi head seas), so head and following
    seas push the hull sideways only little; one angle for all components, or an (N,) array
    of one per component (a short-crested sea, beta_i = chi_i - psi).  This gives the coefficient model's d (a force,
    as in eq. (3)) a physical scale; the paper's printed model uses its own gains instead.
    """
    omega = np.asarray(omega, dtype=float)
    if water_depth_m is None:
        k = omega**2 / g
        factor = np.exp(-k * depth_m)
    else:
        factor, _ = depth_factors(wave_number(omega, water_depth_m, g), depth_m, water_depth_m)
    if np.ndim(encounter_angle_rad) == 0:
        beam = abs(math.sin(float(encounter_angle_rad)))
    else:
        beam = np.abs(np.sin(np.asarray(encounter_angle_rad, dtype=float)))
    return rho_kg_m3 * displaced_volume_m3 * (1.0 + added_mass_coefficient) * omega**2 \
        * np.asarray(amplitude_m, dtype=float) * factor * beam
