"""Wave-disturbance estimation for the ODRC law: d from the model residual, w from observer (28).

Reconstruction of d
-------------------
Rows 1-2 of (7) read D2 d = x2' - A2 x2 - B2 delta - f2(x2) with x2 = (v, r), delta the
*actual* rudder angle.  D2 is a single column, so the least-squares d is

    d_hat = D2^T (x2' - A2 x2 - B2 delta - f2(x2)) / |D2|^2.

A disturbance vector d (p x 1) through a D2 of p columns (the design's
:attr:`odrc.design.OdrcDesign.disturbance_input`, e.g. d = [Y, N] of strip theory with
D2 = T^-1) is reconstructed the same way by least squares, d_hat = D2^+ (...) (= T (...) for
p = 2), and every formula below holds per component.

The derivative x2' must be causal.  Default (``derivative="difference"``): integrate the rows
over the last control interval [t0, t1] of length h and use the trapezoid rule for the
right-hand side,

    d_bar = D2^T ((x2(t1) - x2(t0)) / h - (rhs(t0) + rhs(t1)) / 2) / |D2|^2,   rhs = A2 x2 + B2 delta + f2,

which is the mean of d over the interval to O(h^2) (the difference quotient is the exact
mean of x2' over the interval; there is no separate low-pass and so no phase lag to
correct for).  The trapezoid suits a rudder that moves continuously between samples (a
servo).  For an ideal zero-order-hold actuator, whose angle jumps at the samples and is
reported after the jump, the trapezoid is off by half the jump, an error of
D2^T B2 (delta(t1) - delta(t0)) / (2 |D2|^2) in d_bar (about 4 per rad of jump on the printed
model); ``rudder_signal="held"`` then uses delta(t1), the angle held over the interval.  That mean is exactly the held input the ZOH observer step over the same
interval wants, so reconstruction and observer are aligned in time.  Noise on (v, r) is
amplified by sqrt(2) / (h |D2|) in d_bar (about 1000 for the printed model at h = 0.05 s)
and then filtered by the observer itself, whose transfer from d to w_hat rolls off as
1/s above the wave band.
With measured accelerations (``meas.v_dot``, ``meas.r_dot``, e.g. from an IMU; used by
``derivative="measured"``, and by ``"auto"`` when present and not None) d is formed at
each sample and the held input is the mean of the interval's two end values.

Observer
--------
w_hat' = (F - L H) w_hat + L d (28), discretised exactly for an input held over the step:
w_hat(t1) = Phi w_hat(t0) + Gamma L d_bar (L of p columns for a d of p components) with Phi = e^{(F - L H) h},
Gamma = int_0^h e^{(F - L H) s} ds (:func:`odrc.approx.zoh_matrices`).  Phi and Gamma are
computed once for the control period and again only for a step of another length.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..approx import zoh_matrices
from ..errors import ConfigError, DesignError
from ..model import SwayYawModel, nonlinear_basis

DERIVATIVES: tuple[str, ...] = ("auto", "difference", "measured")
RUDDER_SIGNALS: tuple[str, ...] = ("continuous", "held")


class ResidualDisturbance:
    """Least-squares d from the residual of rows 1-2 of (7) (module docstring).

    Parameters
    ----------
    model : SwayYawModel
        A2, B2, D2 and f2 of the controller's model.
    D : (4, p) array, optional
        Input of a disturbance vector d (p components); default the model's D (p = 1, d a
        float).  With p > 1 the methods return arrays of p.
    """

    def __init__(self, model: SwayYawModel, D: np.ndarray | None = None) -> None:
        if D is None:
            D2 = np.array(model.D[:2], dtype=float)
            n2 = float(D2 @ D2)
            if not n2 > 0.0:
                raise DesignError("disturbance reconstruction: D2 = 0, d does not act on sway or yaw")
            self._ls = D2 / n2
            self.p = 1
        else:
            D2 = np.asarray(D, dtype=float)[:2]
            if np.linalg.matrix_rank(D2) < D2.shape[1]:
                raise DesignError(f"disturbance reconstruction: D2 {D2.tolist()} has rank below its {D2.shape[1]} "
                                  f"columns, d is not determined by sway and yaw")
            self._ls = np.linalg.pinv(D2)
            self.p = D2.shape[1]
        self._A2 = np.array(model.A2)
        self._B2 = np.array(model.B[:2])
        self._G = np.array(model.G)
        self._reading = model.reading

    def rhs(self, v: float, r: float, rudder: float) -> np.ndarray:
        """A2 x2 + B2 delta + f2(x2), shape (2,): rows 1-2 of (7) without the disturbance."""
        return (self._A2 @ np.array([v, r]) + self._B2 * rudder
                + self._G @ nonlinear_basis(v, r, self._reading))

    def _out(self, d: np.ndarray):
        return float(d) if self.p == 1 else d

    def at_sample(self, v_dot: float, r_dot: float, v: float, r: float, rudder: float):
        """d_hat at one sample from measured accelerations (m/s^2, rad/s^2)."""
        return self._out(self._ls @ (np.array([v_dot, r_dot]) - self.rhs(v, r, rudder)))

    def over_interval(self, h: float, s0: tuple[float, float, float], s1: tuple[float, float, float],
                      rudder_held: bool = False):
        """Mean of d over an interval of length h (s) from the end samples s = (v, r, rudder).

        ``rudder_held``: the rudder was s1's angle over the whole interval (ZOH actuator)
        instead of moving continuously from s0's to s1's.
        """
        x0, x1 = np.array(s0[:2]), np.array(s1[:2])
        if rudder_held:
            s0 = (s0[0], s0[1], s1[2])
        mean_rhs = 0.5 * (self.rhs(*s0) + self.rhs(*s1))
        return self._out(self._ls @ ((x1 - x0) / h - mean_rhs))


class WaveObserver:
    """Luenberger observer (28) for the exosystem state, exact ZOH step (module docstring).

    Parameters
    ----------
    F : (2N, 2N), H : (p, 2N), L : (2N, p)
        Exosystem and gain of :class:`odrc.design.OdrcDesign` (p = 1 in the paper).
    dt : float
        Nominal step (s), the control period.
    """

    def __init__(self, F: np.ndarray, H: np.ndarray, L: np.ndarray, dt: float) -> None:
        F = np.asarray(F, float)
        H = np.atleast_2d(np.asarray(H, float))
        L = np.asarray(L, float).reshape(-1, H.shape[0])
        if not (F.shape[0] == F.shape[1] == H.shape[1] == L.shape[0]):
            raise ConfigError(f"observer: expected F (n, n), H (p, n), L (n, p), got {F.shape}, {H.shape}, {L.shape}")
        self._Ao = F - L @ H
        # Calm water has no exosystem (n = 0): the observer then estimates nothing.
        if self._Ao.size and np.max(np.linalg.eigvals(self._Ao).real) >= 0.0:
            raise DesignError("observer (28): F - L H is not Hurwitz")
        self._L = L[:, 0] if L.shape[1] == 1 else L
        self.dt = float(dt)
        self._cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        if self._Ao.size:
            self._matrices(self.dt)
        self.reset()

    def _matrices(self, h: float) -> tuple[np.ndarray, np.ndarray]:
        key = round(h, 12)
        if key not in self._cache:
            if len(self._cache) > 8:      # irregular steps: keep the nominal one only
                self._cache = {round(self.dt, 12): self._cache[round(self.dt, 12)]}
            Phi, Gam = zoh_matrices(self._Ao, h)
            self._cache[key] = (Phi, Gam @ self._L)
        return self._cache[key]

    def reset(self, w0: np.ndarray | None = None) -> None:
        """w_hat = w0 (default 0)."""
        n = self._Ao.shape[0]
        self.w_hat = np.zeros(n) if w0 is None else np.array(w0, dtype=float).reshape(n)

    def step(self, d_held, h: float) -> np.ndarray:
        """Advance w_hat by h (s) with d held at ``d_held`` (float, or p values); returns the new w_hat."""
        if not self.w_hat.size:
            return self.w_hat
        Phi, GL = self._matrices(h)
        self.w_hat = Phi @ self.w_hat + (GL * d_held if GL.ndim == 1 else GL @ np.asarray(d_held, float))
        return self.w_hat


def measured_acceleration(meas: Any) -> tuple[float, float] | None:
    """(v_dot, r_dot) from ``meas`` if both are present and not None, else None."""
    vd, rd = getattr(meas, "v_dot", None), getattr(meas, "r_dot", None)
    if vd is None or rd is None:
        return None
    return float(vd), float(rd)
