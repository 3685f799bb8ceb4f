"""A PD heading autopilot placed on the first-order Nomoto model, with a notch at the sea's
dominant encounter frequency so that the rudder does not chase the first-order wave yaw.

Model (Nomoto 1957): T r' + r = K delta, psi' = r, with (K, T) from the scenario's linear
sway-yaw model (``odrc.controllers.nomoto_first_order``).  The PD law

    delta = Kp e - Kd r,   e = ssa(psi_ref - psi),
    Kp = wn^2 T / K,  Kd = (2 zeta wn T - 1) / K,

gives the closed loop T psi'' + (1 + K Kd) psi' + K Kp psi = K Kp psi_ref, that is
s^2 + 2 zeta wn s + wn^2.  Both e and r pass through a second-order IIR notch
(``scipy.signal.iirnotch``) at the wave component that loads the yaw most (largest gain in
the design's H), so the wave-frequency part of the heading is not fed to the rudder.
"""

from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np
import scipy.signal

from odrc.controllers import nomoto_first_order
from odrc.errors import ConfigError


def nomoto_pd_gains(K: float, T: float, natural_frequency_rad_s: float, damping: float) -> tuple[float, float]:
    """(Kp, Kd) placing s^2 + 2 zeta wn s + wn^2 on K / (s (T s + 1))."""
    wn, zeta = natural_frequency_rad_s, damping
    return wn * wn * T / K, (2.0 * zeta * wn * T - 1.0) / K


def wave_notch_frequency(F: np.ndarray, H: np.ndarray) -> float | None:
    """The frequency (rad/s) of the exosystem component with the largest gain in H, or None
    for a sea without components.  F = [[0, I], [-diag(w^2), 0]] on w = [cos, d/dt cos]."""
    n = F.shape[0] // 2
    if n == 0:
        return None
    omega = np.sqrt(np.maximum(-np.diag(F[n:, :n]), 0.0))
    weight = np.linalg.norm(np.atleast_2d(H)[:, :n], axis=0)
    i = int(np.argmax(weight))
    return float(omega[i]) if omega[i] > 0 and weight[i] > 0 else None


class _Notch:
    """One second-order IIR section, direct form II transposed, one sample per call."""

    def __init__(self, b: np.ndarray, a: np.ndarray) -> None:
        self.b = [float(x) / float(a[0]) for x in b]
        self.a = [float(x) / float(a[0]) for x in a]
        self.reset()

    def reset(self) -> None:
        self.z1 = self.z2 = 0.0
        self.primed = False

    def __call__(self, x: float) -> float:
        b0, b1, b2 = self.b
        _, a1, a2 = self.a
        if not self.primed:        # start in steady state on the first sample: no start-up kick
            gain = (b0 + b1 + b2) / (1.0 + a1 + a2)
            y0 = gain * x
            self.z1 = y0 - b0 * x
            self.z2 = b2 * x - a2 * y0
            self.primed = True
        y = b0 * x + self.z1
        self.z1 = b1 * x - a1 * y + self.z2
        self.z2 = b2 * x - a2 * y
        return y


class NomotoNotchPD:
    """Nomoto-model PD heading autopilot with a notch at the dominant wave frequency."""

    def __init__(self, design: Any, dt: float, reference: Callable[[float], float], rudder_limit_rad: float,
                 natural_frequency_rad_s: float = 0.25, damping: float = 1.0, notch_quality: float = 1.0,
                 notch: bool = True, name: str = "nomoto-notch") -> None:
        for key, value, lo, hi in (("natural_frequency_rad_s", natural_frequency_rad_s, 0.0, 5.0),
                                   ("damping", damping, 0.0, 5.0), ("notch_quality", notch_quality, 0.05, 50.0)):
            if not (isinstance(value, (int, float)) and lo < float(value) <= hi):
                raise ConfigError(f"{name}.{key} = {value!r}: expected a number in ({lo:g}, {hi:g}]")
        self.name = name
        self.reference = reference
        self.limit = float(rudder_limit_rad)
        K, T = nomoto_first_order(design.model)
        self.Kp, self.Kd = nomoto_pd_gains(K, T, float(natural_frequency_rad_s), float(damping))
        w0 = wave_notch_frequency(np.asarray(design.F), np.asarray(design.H)) if notch else None
        fs = 1.0 / float(dt)
        self.notch_frequency_rad_s = w0 if w0 is not None and w0 / (2 * math.pi) < 0.5 * fs else None
        if self.notch_frequency_rad_s is None:
            self._filters = None
        else:
            b, a = scipy.signal.iirnotch(self.notch_frequency_rad_s / (2 * math.pi), float(notch_quality), fs=fs)
            self._filters = (_Notch(b, a), _Notch(b, a))
        self.reset()

    def reset(self) -> None:
        if self._filters is not None:
            for f in self._filters:
                f.reset()

    def update(self, t: float, meas: Any) -> float:
        e = math.remainder(self.reference(t) - float(meas.psi), 2.0 * math.pi)
        r = float(meas.r)
        if self._filters is not None:
            e, r = self._filters[0](e), self._filters[1](r)
        u = self.Kp * e - self.Kd * r
        return min(max(u, -self.limit), self.limit)
