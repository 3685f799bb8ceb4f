"""Sway-yaw manoeuvring model of the AUV, eqs (3), (6), (7) and the printed model (30).

State and input (paper eq. (6)):

    x = [v, r, psi_e, psi_I]      v sway speed relative to the water (m/s, body frame),
                                  r yaw rate (rad/s), psi_e = psi_ref - psi (rad),
                                  psi_I = integral of psi_e (rad s)
    u = delta_r                   rudder angle (rad)
    xdot = A x + B u + D d + f(x)  (7)

``d`` is the wave disturbance; the same ``d`` enters the sway and the yaw row (eq. (3)).

The nonlinear term is quadratic in (v, r).  It is stored as a 2 x 4 coefficient matrix
``G`` (already multiplied by T^-1) acting on a basis ``phi(v, r)`` whose form is the
model's *reading*:

``"signed"``   phi = [v|v|, r|r|, v|r|, |v|r]   (the modulus terms of eq. (3))
``"squares"``  phi = [v^2,  r^2,  v r,  v r ]   (eq. (30) exactly as printed)

The printed f of (30) loses the sign that the v|v| and r|r| terms of (3) carry, which gives
the open loop a finite escape (see the paper notes); both readings are offered and every
scenario names one.  Both readings share the same ``G`` layout so that switching the reading
changes nothing else.

Everything here is pure: functions return new arrays and never mutate their inputs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from .errors import ConfigError

Reading = Literal["signed", "squares"]
READINGS: tuple[str, ...] = ("signed", "squares")

#: Standard gravity (m/s^2) used throughout.
GRAVITY_M_S2 = 9.81
#: Sea-water density of Table 2 (kg/m^3).
RHO_SEAWATER_KG_M3 = 1025.0

#: Hull of Table 2: mass (kg) and length (m).
HULL_MASS_KG = 6783.1
HULL_LENGTH_M = 5.720
#: Yaw radius of gyration chosen as a fraction of the length (see :func:`default_yaw_inertia`).
YAW_GYRATION_FRACTION = 0.25

#: Dimensionless coefficients of Table 2 (units of 1e-3 already applied).  Y'v|r| and N'|v|r
#: appear in (3) but not in Table 2 and are taken as 0.
TABLE2_COEFFICIENTS: dict[str, float] = {
    "Yvdot": -39.854e-3, "Yrdot": 12.567e-3, "Yvv": -25.704e-3, "Yrr": 9.981e-3,
    "Yuv": -41.858e-3, "Yur": 10.435e-3, "Yd": 18.509e-3, "Yvr": 0.0,
    "Nvdot": -3.872e-3, "Nrdot": -2.105e-3, "Nvv": 17.480e-3, "Nrr": -6.463e-3,
    "Nuv": -2.878e-3, "Nur": -9.436e-3, "Nd": -9.754e-3, "Nvr": 0.0,
}

#: The printed model (30) at u0 = 2 m/s.
PRINTED_A2 = np.array([[-0.1966, -1.1472], [-0.0780, -0.6558]])
PRINTED_B2 = np.array([0.1962, 0.2165])
PRINTED_D2 = np.array([0.0002, 0.0273])
#: f of (30): rows (f1, f2), columns the basis terms (v v, r r, v r, unused).
PRINTED_G = np.array([[-1.6977, 2.4396, -2.6767, 0.0],
                      [0.0458, -0.5541, -0.0365, 0.0]])
PRINTED_SPEED_M_S = 2.0


def default_yaw_inertia(mass_kg: float = HULL_MASS_KG, length_m: float = HULL_LENGTH_M) -> float:
    """Yaw moment of inertia Iz (kg m^2) of the hull, not given in Table 2.

    Iz = m (k_z L)^2 with k_z = 0.25, the naval-architecture rule of thumb for the yaw radius
    of gyration of slender hulls.  For the 5.72 m, 6783.1 kg hull this gives 13 871 kg m^2.
    It lies between the two uniform-density bounds of a neutrally buoyant hull of this mass
    (displaced volume m / rho = 6.62 m^3): a prolate spheroid (semi-axes 2.86 m and 0.74 m,
    Iz = m (a^2 + b^2) / 5 = 11 850 kg m^2) and a solid cylinder (diameter 1.21 m,
    Iz = m (L^2/12 + R^2/4) = 19 120 kg m^2); real AUVs carry their mass (batteries,
    ballast) nearer the middle than a cylinder does.
    """
    return mass_kg * (YAW_GYRATION_FRACTION * length_m) ** 2


def nonlinear_basis(v: np.ndarray, r: np.ndarray, reading: Reading) -> np.ndarray:
    """Basis phi(v, r) of the quadratic term, shape ``v.shape + (4,)``."""
    v = np.asarray(v, dtype=float)
    r = np.asarray(r, dtype=float)
    if reading == "signed":
        return np.stack([v * np.abs(v), r * np.abs(r), v * np.abs(r), np.abs(v) * r], axis=-1)
    if reading == "squares":
        return np.stack([v * v, r * r, v * r, v * r], axis=-1)
    raise ConfigError(f"reading = {reading!r}: expected one of {', '.join(READINGS)}")


def nonlinear_basis_jacobian(v: np.ndarray, r: np.ndarray, reading: Reading) -> np.ndarray:
    """d phi / d(v, r), shape ``v.shape + (4, 2)``.

    For the signed reading, d(v|v|)/dv = 2|v| is continuous; d(v|r|)/dr = v sign(r) uses
    sign(0) = 0, the mean of the one-sided derivatives.
    """
    v = np.asarray(v, dtype=float)
    r = np.asarray(r, dtype=float)
    z = np.zeros(np.broadcast(v, r).shape)
    if reading == "signed":
        av, ar, sv, sr = np.abs(v), np.abs(r), np.sign(v), np.sign(r)
        rows = [(2 * av + z, z), (z, 2 * ar + z), (ar + z, v * sr), (sv * r, av + z)]
    elif reading == "squares":
        rows = [(2 * v + z, z), (z, 2 * r + z), (r + z, v + z), (r + z, v + z)]
    else:
        raise ConfigError(f"reading = {reading!r}: expected one of {', '.join(READINGS)}")
    return np.stack([np.stack(row, axis=-1) for row in rows], axis=-2)


@dataclass(frozen=True)
class SwayYawModel:
    """Linear part (A, B, D) and quadratic part (G, reading) of eq. (7).

    Attributes
    ----------
    A : ndarray, shape (4, 4)
    B : ndarray, shape (4,)
        Input vector (per rad of rudder).
    D : ndarray, shape (4,)
        Disturbance vector (per unit of d).
    G : ndarray, shape (2, 4)
        Coefficients of phi(v, r) in (f1, f2), already multiplied by T^-1.
    reading : {"signed", "squares"}
    name : str
        ``"printed"`` or ``"coefficients"``.
    speed_m_s : float
        Surge speed u0 the model was linearised at.
    T : ndarray, shape (2, 2) or None
        Mass matrix of (6) including added mass (kg, kg m, kg m^2); None for the printed
        model, which does not give it.
    """

    A: np.ndarray
    B: np.ndarray
    D: np.ndarray
    G: np.ndarray
    reading: Reading
    name: str
    speed_m_s: float
    T: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.reading not in READINGS:
            raise ConfigError(f"model.reading = {self.reading!r}: expected one of {', '.join(READINGS)}")
        for nm, shape in (("A", (4, 4)), ("B", (4,)), ("D", (4,)), ("G", (2, 4))):
            arr = np.array(getattr(self, nm), dtype=float)
            if arr.shape != shape:
                raise ConfigError(f"model.{nm}: expected shape {shape}, got {arr.shape}")
            arr.setflags(write=False)
            object.__setattr__(self, nm, arr)

    @property
    def A2(self) -> np.ndarray:
        """Sway-yaw block [[a11, a12], [a21, a22]] of A."""
        return self.A[:2, :2]

    def f(self, x: np.ndarray) -> np.ndarray:
        """Nonlinear term f(x) of (7); ``x`` shape (..., 4) -> (..., 4)."""
        x = np.asarray(x, dtype=float)
        out = np.zeros(x.shape)
        out[..., :2] = nonlinear_basis(x[..., 0], x[..., 1], self.reading) @ self.G.T
        return out

    def f_x(self, x: np.ndarray) -> np.ndarray:
        """Jacobian df/dx of (18); ``x`` shape (..., 4) -> (..., 4, 4), rows = f components."""
        x = np.asarray(x, dtype=float)
        out = np.zeros(x.shape[:-1] + (4, 4))
        out[..., :2, :2] = np.einsum("ik,...kj->...ij", self.G,
                                     nonlinear_basis_jacobian(x[..., 0], x[..., 1], self.reading))
        return out

    def f_x_transpose_times(self, x: np.ndarray, lam: np.ndarray) -> np.ndarray:
        """f_x(x)^T lam, the costate term of (18) and (25), without forming the Jacobians.

        ``x`` and ``lam`` shape (..., 4) -> (..., 4).  Equals ``einsum("...ji,...j->...i",
        f_x(x), lam)`` at a fraction of the cost on long trajectories.
        """
        x = np.asarray(x, dtype=float)
        a = np.asarray(lam, dtype=float)[..., :2] @ self.G  # weights of the basis terms
        v, r = x[..., 0], x[..., 1]
        out = np.zeros(np.broadcast_shapes(x.shape, np.shape(lam)))
        if self.reading == "signed":
            av, ar = np.abs(v), np.abs(r)
            out[..., 0] = 2 * av * a[..., 0] + ar * a[..., 2] + np.sign(v) * r * a[..., 3]
            out[..., 1] = 2 * ar * a[..., 1] + v * np.sign(r) * a[..., 2] + av * a[..., 3]
        else:
            out[..., 0] = 2 * v * a[..., 0] + r * (a[..., 2] + a[..., 3])
            out[..., 1] = 2 * r * a[..., 1] + v * (a[..., 2] + a[..., 3])
        return out

    def sway_yaw_acceleration(self, v: float, r: float, rudder_rad: float,
                              d: float = 0.0) -> tuple[float, float]:
        """(v_dot, r_dot) of rows 1-2 of (7) in m/s^2 and rad/s^2.

        This is what the plant imposes on the hull: the right-hand side of (3) premultiplied
        by T^-1, for sway ``v`` relative to the water (m/s), yaw rate ``r`` (rad/s), rudder
        angle ``rudder_rad`` and wave disturbance ``d``.
        """
        phi = nonlinear_basis(v, r, self.reading)
        a = self.A[:2, :2] @ np.array([v, r]) + self.B[:2] * rudder_rad + self.D[:2] * d + self.G @ phi
        return float(a[0]), float(a[1])

    def derivative(self, x: np.ndarray, u: float, d: float = 0.0) -> np.ndarray:
        """xdot = A x + B u + D d + f(x), eq. (7), for one state ``x`` (shape (4,))."""
        x = np.asarray(x, dtype=float)
        return self.A @ x + self.B * u + self.D * d + self.f(x)

    def with_reading(self, reading: Reading) -> "SwayYawModel":
        """The same model with the other reading of the quadratic term."""
        return SwayYawModel(self.A, self.B, self.D, self.G, reading, self.name, self.speed_m_s, self.T)

    def scaled_nonlinearity(self, scale: float) -> "SwayYawModel":
        """The same model with G multiplied by ``scale`` (0 gives the linear model)."""
        return SwayYawModel(self.A, self.B, self.D, self.G * scale, self.reading, self.name,
                            self.speed_m_s, self.T)


def _assemble(a2: np.ndarray, b2: np.ndarray, d2: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Embed the sway-yaw blocks into the 4-state matrices of (7), with psi_e' = -r, psi_I' = psi_e."""
    A = np.zeros((4, 4))
    A[:2, :2] = a2
    A[2, 1] = -1.0
    A[3, 2] = 1.0
    B = np.zeros(4)
    B[:2] = b2
    D = np.zeros(4)
    D[:2] = d2
    return A, B, D


def printed_model(reading: Reading = "signed") -> SwayYawModel:
    """The model printed as eq. (30) of the paper (u0 = 2 m/s).

    Parameters
    ----------
    reading : {"signed", "squares"}
        How to read the squares of the printed f (module docstring).
    """
    A, B, D = _assemble(PRINTED_A2, PRINTED_B2, PRINTED_D2)
    return SwayYawModel(A, B, D, PRINTED_G, reading, "printed", PRINTED_SPEED_M_S)


@dataclass(frozen=True)
class CoefficientMatrices:
    """Dimensional matrices of eq. (6): T (mass incl. added mass), A1, B1 and N (quadratic).

    ``N`` holds the coefficients of phi = [v|v|, r|r|, v|r|, |v|r] in (n_Y, n_N).
    """

    T: np.ndarray
    A1: np.ndarray
    B1: np.ndarray
    N: np.ndarray


def coefficient_matrices(speed_m_s: float, coefficients: dict[str, float] | None = None, *,
                         mass_kg: float = HULL_MASS_KG, length_m: float = HULL_LENGTH_M,
                         rho_kg_m3: float = RHO_SEAWATER_KG_M3,
                         yaw_inertia_kg_m2: float | None = None) -> CoefficientMatrices:
    """T, A1, B1 and the quadratic coefficients of eqs (3) and (6) from dimensionless coefficients.

    Parameters
    ----------
    speed_m_s : float
        Surge speed u0 (m/s).
    coefficients : dict, optional
        Dimensionless hydrodynamic derivatives keyed as :data:`TABLE2_COEFFICIENTS`
        (default Table 2).
    mass_kg, length_m, rho_kg_m3 : float
        m, L and rho of Table 2.
    yaw_inertia_kg_m2 : float, optional
        Iz; default :func:`default_yaw_inertia`.
    """
    c = dict(TABLE2_COEFFICIENTS if coefficients is None else coefficients)
    missing = sorted(set(TABLE2_COEFFICIENTS) - set(c))
    if missing:
        raise ConfigError(f"coefficients: missing {', '.join(missing)}")
    m, L, u0 = mass_kg, length_m, speed_m_s
    Iz = default_yaw_inertia(m, L) if yaw_inertia_kg_m2 is None else yaw_inertia_kg_m2
    q = 0.5 * rho_kg_m3  # the 1/2 rho of every term of (3)
    T = np.array([[m - q * L**3 * c["Yvdot"], -q * L**4 * c["Yrdot"]],
                  [-q * L**4 * c["Nvdot"], Iz - q * L**5 * c["Nrdot"]]])
    A1 = np.array([[q * L**2 * c["Yuv"] * u0, q * L**3 * c["Yur"] * u0 - m * u0],
                   [q * L**3 * c["Nuv"] * u0, q * L**4 * c["Nur"] * u0]])
    B1 = np.array([q * L**2 * c["Yd"] * u0**2, q * L**3 * c["Nd"] * u0**2])
    # n_Y = q L^2 Y'v|v| v|v| + q L^4 Y'r|r| r|r| + q L^3 Y'v|r| v|r|   (W = B: neutral buoyancy)
    # n_N = q L^3 N'v|v| v|v| + q L^5 N'r|r| r|r| + q L^4 N'|v|r |v|r
    N = np.array([[q * L**2 * c["Yvv"], q * L**4 * c["Yrr"], q * L**3 * c["Yvr"], 0.0],
                  [q * L**3 * c["Nvv"], q * L**5 * c["Nrr"], 0.0, q * L**4 * c["Nvr"]]])
    return CoefficientMatrices(T, A1, B1, N)


def coefficient_model(speed_m_s: float = PRINTED_SPEED_M_S, coefficients: dict[str, float] | None = None,
                      *, reading: Reading = "signed", **hull: float) -> SwayYawModel:
    """The state-space model (6)-(7) built from dimensionless coefficients (default Table 2).

    A = T^-1 A1, B = T^-1 B1, D = T^-1 [1 1]^T and f = T^-1 [n_Y n_N]^T (eq. (7)).
    ``reading="signed"`` is the physics of (3); ``"squares"`` drops the moduli as (30) does.
    ``hull`` passes ``mass_kg``, ``length_m``, ``rho_kg_m3``, ``yaw_inertia_kg_m2`` through to
    :func:`coefficient_matrices`.
    """
    mats = coefficient_matrices(speed_m_s, coefficients, **hull)
    Tinv = np.linalg.inv(mats.T)
    A, B, D = _assemble(Tinv @ mats.A1, Tinv @ mats.B1, Tinv @ np.ones(2))
    return SwayYawModel(A, B, D, Tinv @ mats.N, reading, "coefficients", speed_m_s, mats.T)
