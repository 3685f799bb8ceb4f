"""The hull as a prolate spheroid: its sections, volume and Lamb's added-mass coefficients.

Pure functions (numpy only), SI units.  The hull of Table 2 (length L = 5.72 m, mass
m = 6783.1 kg) is neutrally buoyant, so it displaces m / rho = 6.618 m^3; the spheroid of
that length and volume has semi-axes a = L / 2 = 2.86 m and b = sqrt(3 m / (4 pi rho a)) =
0.743 m (length-to-diameter ratio a / b = 3.85).  The strip theory of the wave loads and the
six-degree-of-freedom hull both use this one shape.

Lamb's coefficients of a prolate spheroid moving in ideal fluid (H. Lamb, *Hydrodynamics*,
6th ed., 1932, sec. 373; also Fossen, *Handbook of Marine Craft Hydrodynamics and Motion
Control*, 2nd ed., 2021, sec. 8.4.2; Imlay, DTMB report 1528, 1961), with eccentricity
e = sqrt(1 - (b / a)^2):

    alpha0 = 2 (1 - e^2) / e^3 (ln((1 + e) / (1 - e)) / 2 - e)
    beta0  = 1 / e^2 - (1 - e^2) / (2 e^3) ln((1 + e) / (1 - e))
    k1 = alpha0 / (2 - alpha0)                      longitudinal (surge)
    k2 = beta0 / (2 - beta0)                        lateral (sway, heave)
    k' = e^4 (beta0 - alpha0) / ((2 - e^2) (2 e^2 - (2 - e^2) (beta0 - alpha0)))   rotation (pitch, yaw)

The added masses are then A11 = k1 m_f, A22 = A33 = k2 m_f and A55 = A66 = k' I_f, with
m_f = rho (4/3) pi a b^2 the displaced mass and I_f = m_f (a^2 + b^2) / 5 the moment of
inertia of the displaced fluid about a transverse axis through the centre.  Roll has no added
inertia (a body of revolution turning about its axis displaces no fluid).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import ConfigError
from .model import HULL_LENGTH_M, HULL_MASS_KG, RHO_SEAWATER_KG_M3


@dataclass(frozen=True)
class Spheroid:
    """A prolate spheroid hull: semi-axes ``a`` (half length, m) > ``b`` (max radius, m)."""

    a: float
    b: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.a) and math.isfinite(self.b) and self.a > self.b > 0.0):
            raise ConfigError(f"spheroid semi-axes a = {self.a!r}, b = {self.b!r} m: expected a > b > 0")

    @property
    def length_m(self) -> float:
        """Overall length 2 a (m)."""
        return 2.0 * self.a

    @property
    def volume_m3(self) -> float:
        """Volume (4/3) pi a b^2 (m^3)."""
        return 4.0 / 3.0 * math.pi * self.a * self.b**2

    @property
    def eccentricity(self) -> float:
        """e = sqrt(1 - (b / a)^2) of the meridian ellipse."""
        return math.sqrt(1.0 - (self.b / self.a) ** 2)

    def radius(self, x_m: np.ndarray | float) -> np.ndarray:
        """Section radius R(x) = b sqrt(1 - (x / a)^2) (m) at x (m from the centre, |x| <= a)."""
        x = np.asarray(x_m, dtype=float)
        return self.b * np.sqrt(np.clip(1.0 - (x / self.a) ** 2, 0.0, None))

    def section_area(self, x_m: np.ndarray | float) -> np.ndarray:
        """Section area pi R(x)^2 (m^2)."""
        return math.pi * self.radius(x_m) ** 2


def neutral_spheroid(mass_kg: float = HULL_MASS_KG, length_m: float = HULL_LENGTH_M,
                     rho_kg_m3: float = RHO_SEAWATER_KG_M3) -> Spheroid:
    """The spheroid of length ``length_m`` that displaces ``mass_kg / rho_kg_m3`` (neutral buoyancy)."""
    a = 0.5 * float(length_m)
    return Spheroid(a, math.sqrt(3.0 * float(mass_kg) / (4.0 * math.pi * float(rho_kg_m3) * a)))


@dataclass(frozen=True)
class LambCoefficients:
    """Lamb's k-factors of a prolate spheroid (dimensionless)."""

    k1: float        # longitudinal
    k2: float        # lateral
    k_rot: float     # rotation about a transverse axis (Lamb's k')


def lamb_coefficients(spheroid: Spheroid) -> LambCoefficients:
    """k1, k2 and k' of Lamb (1932, sec. 373) for ``spheroid`` (formulas in the module docstring)."""
    e = spheroid.eccentricity
    e2 = e * e
    log_term = math.log((1.0 + e) / (1.0 - e))
    alpha0 = 2.0 * (1.0 - e2) / e**3 * (0.5 * log_term - e)
    beta0 = 1.0 / e2 - (1.0 - e2) / (2.0 * e**3) * log_term
    k1 = alpha0 / (2.0 - alpha0)
    k2 = beta0 / (2.0 - beta0)
    k_rot = e**4 * (beta0 - alpha0) / ((2.0 - e2) * (2.0 * e2 - (2.0 - e2) * (beta0 - alpha0)))
    return LambCoefficients(k1, k2, k_rot)


def spheroid_added_mass(spheroid: Spheroid, rho_kg_m3: float = RHO_SEAWATER_KG_M3) -> np.ndarray:
    """Diagonal added-mass matrix diag(A11, A22, A33, A44, A55, A66) (kg, kg m^2) of ``spheroid``.

    A11 = k1 m_f, A22 = A33 = k2 m_f, A44 = 0, A55 = A66 = k' I_f (module docstring).
    """
    k = lamb_coefficients(spheroid)
    m_f = rho_kg_m3 * spheroid.volume_m3
    i_f = m_f * (spheroid.a**2 + spheroid.b**2) / 5.0
    return np.array([k.k1 * m_f, k.k2 * m_f, k.k2 * m_f, 0.0, k.k_rot * i_f, k.k_rot * i_f])
