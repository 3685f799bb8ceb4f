"""PID heading autopilot with gains placed on the model's own yaw dynamics.

Control law (model sign convention, psi_e = ssa(psi_ref - psi), psi_e' = -r):

    u = Kp psi_e + Ki psi_I - Kd r,     psi_I = integral of psi_e (anti-windup),
    |u| <= rudder limit

The derivative acts on the measured yaw rate, not on the error, so a reference step does
not kick the rudder.

Gains.  The linear sway-yaw block of (7) is exactly a second-order Nomoto model,

    r / delta = C (s I - A2)^-1 B2 = (n1 s + n0) / (s^2 - tr(A2) s + det(A2)),
              = K_n (1 + T3 s) / ((1 + T1 s)(1 + T2 s)),

and closing u = Kp psi_e + Ki psi_I - Kd r around it (psi' = r) gives the quartic

    s^4 + (-tr + n1 Kd) s^3 + (det + n0 Kd + n1 Kp) s^2 + (n0 Kp + n1 Ki) s + n0 Ki.

``method="exact"`` (default) makes it equal to (s^2 + 2 zeta wn s + wn^2)(s + p)(s + q) with
p = integral_ratio * wn: four equations linear in (Kd, Kp, Ki, q), so three poles are placed
exactly and the fourth, -q, is what the PID structure leaves (reported; must be stable).
``method="nomoto1"`` is the textbook rule on the first-order Nomoto approximation
K_n / (s (T_n s + 1)), K_n = -C A2^-1 B2, T_n = T1 + T2 - T3 = C A2^-2 B2 / K_n (the first
two terms of the low-frequency expansion): T_n s^3 + (1 + K_n Kd) s^2 + K_n Kp s + K_n Ki
= T_n (s^2 + 2 zeta wn s + wn^2)(s + p).  On the printed model (30) the zero at -1/T3 lies
between the poles, so the nomoto1 poles land well away from the requested ones (about
half the requested wn); it is kept for comparison.

Either way the gains follow the sign of K_n, so no sign is assumed; the closed loop on the
4-state linear model is checked to be Hurwitz (DesignError otherwise).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ConfigError, DesignError, check_range
from ..model import SwayYawModel
from .base import DEFAULT_RUDDER_LIMIT_RAD, HeadingFeedback, clip

PID_METHODS: tuple[str, ...] = ("exact", "nomoto1")
#: Default closed-loop natural frequency (rad/s) and damping of the dominant pole pair.
PID_NATURAL_FREQUENCY_RAD_S = 0.3
PID_DAMPING = 0.9
#: Default integral pole p as a fraction of wn.
PID_INTEGRAL_RATIO = 0.25


def nomoto_first_order(model: SwayYawModel) -> tuple[float, float]:
    """(K_n, T_n) of the first-order Nomoto approximation r/delta = K_n / (T_n s + 1).

    K_n = -C A2^-1 B2 (1/s, the steady turn rate per rad of rudder, its sign is the sign of
    the heading change a positive rudder causes), T_n = C A2^-2 B2 / K_n (s), with C = [0, 1].
    """
    A2, B2 = model.A2, model.B[:2]
    try:
        Ai = np.linalg.inv(A2)
    except np.linalg.LinAlgError as exc:
        raise DesignError("Nomoto model: A2 is singular (no steady turn rate)") from exc
    K = float(-(Ai @ B2)[1])
    if K == 0.0:
        raise DesignError("Nomoto model: the rudder has no steady effect on the yaw rate (K_n = 0)")
    T = float((Ai @ Ai @ B2)[1] / K)
    return K, T


@dataclass(frozen=True)
class PidGains:
    """Gains of u = Kp psi_e + Ki psi_I - Kd r and the closed-loop poles on the linear model.

    Kp (rad/rad), Ki (rad/(rad s)), Kd (rad/(rad/s)); ``poles`` are the eigenvalues of the
    4-state linear closed loop A - B [0, Kd, -Kp, -Ki].
    """

    Kp: float
    Ki: float
    Kd: float
    poles: np.ndarray


def pid_gains(model: SwayYawModel, natural_frequency_rad_s: float = PID_NATURAL_FREQUENCY_RAD_S,
              damping: float = PID_DAMPING, integral_ratio: float = PID_INTEGRAL_RATIO,
              method: str = "exact") -> PidGains:
    """PID gains by pole placement on the model's yaw dynamics (module docstring).

    Parameters
    ----------
    model : SwayYawModel
    natural_frequency_rad_s : float
        wn of the dominant pair (rad/s), > 0.
    damping : float
        zeta of the dominant pair, in (0, 2].
    integral_ratio : float
        Integral pole p = integral_ratio * wn, in (0, 1].
    method : {"exact", "nomoto1"}
    """
    wn = check_range("pid.natural_frequency_rad_s", natural_frequency_rad_s, 0.0, None, low_open=True)
    z = check_range("pid.damping", damping, 0.0, 2.0, low_open=True)
    p = wn * check_range("pid.integral_ratio", integral_ratio, 0.0, 1.0, low_open=True)
    A2, B2 = model.A2, model.B[:2]
    if method == "exact":
        tr, det = float(np.trace(A2)), float(np.linalg.det(A2))
        n1, n0 = float(B2[1]), float(A2[1, 0] * B2[0] - A2[0, 0] * B2[1])
        M = np.array([[n1, 0.0, 0.0, -1.0],
                      [n0, n1, 0.0, -(2 * z * wn + p)],
                      [0.0, n0, n1, -(wn**2 + 2 * z * wn * p)],
                      [0.0, 0.0, n0, -(wn**2 * p)]])
        rhs = np.array([2 * z * wn + p + tr, wn**2 + 2 * z * wn * p - det, wn**2 * p, 0.0])
        if abs(np.linalg.det(M)) < 1e-12 * max(1.0, np.linalg.norm(M)) ** 4:
            raise DesignError(f"pid: pole placement is singular at natural_frequency_rad_s = {wn:g}")
        Kd, Kp, Ki, _q = np.linalg.solve(M, rhs)
    elif method == "nomoto1":
        K, T = nomoto_first_order(model)
        if T <= 0:
            raise DesignError(f"pid: first-order Nomoto time constant T_n = {T:g} s is not positive")
        Kp = T * (wn**2 + 2 * z * wn * p) / K
        Kd = (T * (2 * z * wn + p) - 1.0) / K
        Ki = T * wn**2 * p / K
    else:
        raise ConfigError(f"pid.method = {method!r}: expected one of {', '.join(PID_METHODS)}")
    Acl = model.A - np.outer(model.B, [0.0, Kd, -Kp, -Ki])
    poles = np.linalg.eigvals(Acl)
    if np.max(poles.real) >= 0.0:
        raise DesignError(f"pid: closed loop on the linear model is not stable (poles {np.round(poles, 4).tolist()}); "
                          f"change natural_frequency_rad_s = {wn:g} or damping = {z:g}")
    return PidGains(float(Kp), float(Ki), float(Kd), poles)


class PidController(HeadingFeedback):
    """PID heading autopilot u = Kp psi_e + Ki psi_I - Kd r, clipped to the rudder limit.

    Parameters
    ----------
    model : SwayYawModel
        The gains are placed on its linear part (:func:`pid_gains`).
    reference : float, list of (t_s, psi_rad) or callable
    natural_frequency_rad_s, damping, integral_ratio, method
        See :func:`pid_gains`.
    gains : PidGains, optional
        Use these instead of placing poles.
    rudder_limit_rad : float
        |command| limit (rad), default 35 deg; the integrator holds while the command is on
        the limit and the error would push it further (:class:`~odrc.controllers.base.HeadingIntegrator`).
    """

    def __init__(self, model: SwayYawModel, reference: Any = 0.0, *,
                 natural_frequency_rad_s: float = PID_NATURAL_FREQUENCY_RAD_S, damping: float = PID_DAMPING,
                 integral_ratio: float = PID_INTEGRAL_RATIO, method: str = "exact",
                 gains: PidGains | None = None, rudder_limit_rad: float = DEFAULT_RUDDER_LIMIT_RAD,
                 name: str = "pid") -> None:
        self.gains = gains or pid_gains(model, natural_frequency_rad_s, damping, integral_ratio, method)
        self.name = name
        self._init_heading(reference, rudder_limit_rad)
        self.reset()

    def update(self, t: float, meas: Any) -> float:
        t, _, e = self._tick(t, meas)
        g = self.gains
        u_rest = g.Kp * e - g.Kd * float(meas.r)
        psi_I = self._integrator.update(t, e, u_rest, g.Ki, self.rudder_limit_rad)
        return clip(u_rest + g.Ki * psi_I, self.rudder_limit_rad)
