"""Pure reference integrator of the plant's planar motion (scipy, no MuJoCo).

It integrates the same equations the MuJoCo plant imposes, written independently in the
plant's own variables (NED / FRD):

    u'  = (u0 - u) / tau_u                           surge speed hold, relative to the water
    v', r' = SwayYawModel.sway_yaw_acceleration(v, r, delta(t), d)     rows 1-2 of (7)
    psi' = r
    x' = u cos psi - v sin psi + c_n(t)               north (m)
    y' = u sin psi + v cos psi + c_e(t)               east (m)
    theta_i' = omega_e,i                              wave phases, d = sum gain_i cos theta_i

with omega_e,i constant ("none", "fixed") or omega_i - k_i (V_rel . e_i) ("follow"), k_i
the finite-depth wave number (:func:`odrc.wave_kinematics.wave_number`, h = the seabed
depth) and e_i the component's direction.  Load mode "strip": d is replaced by the
strip-theory load of :func:`odrc.strip_theory.wave_loads` (the same function: it is the
physics; this reference checks its coupling to MuJoCo) on the level hull at the start depth,
heading psi, rates (0, 0, r), at the position relative to the water (x, y before the current's
drift is added), and v', r' get T^-1 [Y, N];
``d`` of the result is then Y (N).  Roll, pitch and heave stay at trim and are not integrated.  u, v are relative to
the water: the current moves the position only.  ``delta(t)`` is the logged actual rudder
angle (the plant's servo is not modelled here), so the comparison checks the hydrodynamics
and the MuJoCo coupling, not the servo.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy.integrate import solve_ivp

from ..current import Current
from ..errors import SimulationError
from ..hull_geometry import neutral_spheroid
from ..strip_theory import rotation_ned, strip_parameters, wave_loads
from ..wave_kinematics import wave_number
from .config import PlantConfig


@dataclass(frozen=True)
class ReferenceResult:
    """Reference trajectory on ``t`` (shape (T,)); ``theta`` has shape (N, T)."""

    t: np.ndarray
    u: np.ndarray
    v: np.ndarray
    r: np.ndarray
    psi: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    d: np.ndarray


class SampledCurrent:
    """(c_n, c_e)(t) as the plant sees it: the Current stepped at physics_dt_s, linear in between.

    ``integral(t)`` is the exact integral of that piecewise-linear current from 0 (m).
    """

    def __init__(self, config: PlantConfig, t_end: float) -> None:
        cur = Current(config.current)
        h = config.physics_dt_s
        n = int(np.ceil(t_end / h)) + 2 if config.current.varying else 1
        self.h = h
        self.c = np.array([cur.velocity()] + [cur.step(h) for _ in range(n)])  # (n + 1, 2)
        self.slope = np.diff(self.c, axis=0) / h
        seg = h * 0.5 * (self.c[1:] + self.c[:-1])
        self.cum = np.vstack([np.zeros((1, 2)), np.cumsum(seg, axis=0)])

    def _index(self, t):
        return np.clip(np.floor(np.asarray(t) / self.h).astype(int), 0, len(self.slope) - 1)

    def __call__(self, t: float) -> tuple[float, float]:
        k = int(self._index(t))
        c = self.c[k] + self.slope[k] * (t - k * self.h)
        return float(c[0]), float(c[1])

    def integral(self, t: np.ndarray) -> np.ndarray:
        """(T, 2) integral of (c_n, c_e) from 0 to each t (m)."""
        t = np.asarray(t, dtype=float)
        k = self._index(t)
        s = (t - k * self.h)[:, None]
        return self.cum[k] + self.c[k] * s + 0.5 * self.slope[k] * s * s


def reference_trajectory(config: PlantConfig, t_grid: np.ndarray, rudder_of_t: Callable[[float], float], *,
                         current_of_t: Callable[[float], tuple[float, float]] | None = None,
                         rtol: float = 1e-10, atol: float = 1e-12, max_step: float = 0.5) -> ReferenceResult:
    """Integrate the plant's planar equations with ``solve_ivp`` (DOP853) on ``t_grid``.

    Parameters
    ----------
    config : PlantConfig
        Same config as the plant run (initial state, model, waves, current, speed hold).
    t_grid : array (T,)
        Increasing output times (s), t_grid[0] = start time (0 for a fresh plant).
    rudder_of_t : callable t -> rad
        Actual rudder angle, e.g. ``lambda t: np.interp(t, t_log, rudder_log)``.
    current_of_t : callable t -> (c_n, c_e), optional
        Default: :class:`SampledCurrent` of the config (same seed, same stepping as the
        plant), whose exact integral is added to the position after the integration (the
        current does not feed back into the relative-velocity equations).
    """
    t_grid = np.asarray(t_grid, dtype=float)
    if t_grid.ndim != 1 or t_grid.size < 2 or np.any(np.diff(t_grid) <= 0):
        raise ValueError(f"t_grid: expected an increasing 1-D array of >= 2 times, got shape {t_grid.shape}")
    model = config.model
    wv = config.wave
    n = wv.n
    gains = np.array(wv.gains, dtype=float)
    follow = wv.encounter == "follow"
    omega = np.array(wv.frequencies_rad_s, dtype=float)
    w_e = omega if follow else config.encounter_frequencies()
    kappa = wave_number(omega, config.seabed_depth_m)
    chi = wv.component_directions_rad
    ex, ey = np.cos(chi), np.sin(chi)
    strip = wv.load == "strip"
    if strip and current_of_t is not None:
        # the strip load's phases need the position relative to the water, which the states
        # hold only when the current's drift is added after the integration (the default)
        raise ValueError("reference_trajectory: load 'strip' takes the config's own current (current_of_t=None)")
    if strip:
        block = strip_parameters(neutral_spheroid(), wv.amplitudes_m, omega, wv.phases_rad, chi,
                                 config.seabed_depth_m, n_strips=wv.strips, ramp_s=wv.effective_ramp_s).tolist()
        t_inv = np.linalg.inv(model.T)
        eps = np.array(wv.phases_rad, dtype=float)
        depth = config.start_depth_m

        def strip_yn(t: float, dn: float, de: float, psi: float, r: float, vn: float, ve: float) -> tuple[float, float]:
            loads = wave_loads(block, 0, t, dn, de, rotation_ned(psi), depth, vn, ve, 0.0, 0.0, 0.0, r)
            return loads[1], loads[5]
    u0, ku = config.speed_m_s, 1.0 / config.speed_time_constant_s
    sampled = SampledCurrent(config, float(t_grid[-1])) if current_of_t is None else None
    cur = (lambda t: (0.0, 0.0)) if sampled is not None else current_of_t

    def rhs(t: float, s: np.ndarray) -> np.ndarray:
        u, v, r, psi = s[0], s[1], s[2], s[3]
        th = s[6:6 + n]
        cp, sp = np.cos(psi), np.sin(psi)
        vn, ve = u * cp - v * sp, u * sp + v * cp
        if strip:
            fy, fn = strip_yn(t, s[4], s[5], psi, r, vn, ve)
            vdot, rdot = model.sway_yaw_acceleration(v, r, float(rudder_of_t(t)), 0.0)
            vdot, rdot = vdot + t_inv[0, 0] * fy + t_inv[0, 1] * fn, rdot + t_inv[1, 0] * fy + t_inv[1, 1] * fn
        else:
            d = float(gains @ np.cos(th)) if n else 0.0
            vdot, rdot = model.sway_yaw_acceleration(v, r, float(rudder_of_t(t)), d)
        cn, ce = cur(t)
        out = np.empty_like(s)
        out[0] = ku * (u0 - u)
        out[1], out[2], out[3] = vdot, rdot, r
        out[4], out[5] = vn + cn, ve + ce
        out[6:6 + n] = w_e - kappa * (vn * ex + ve * ey) if follow else w_e
        return out

    s0 = np.concatenate([[u0, config.v0_m_s, config.r0_rad_s, config.psi0_rad, 0.0, 0.0],
                         np.array(wv.phases_rad, dtype=float)])
    sol = solve_ivp(rhs, (t_grid[0], t_grid[-1]), s0, method="DOP853", t_eval=t_grid,
                    rtol=rtol, atol=atol, max_step=max_step)
    if not sol.success:
        raise SimulationError(f"reference_trajectory: solve_ivp failed ({sol.message})")
    y = sol.y
    yw = y.copy()       # the displacement relative to the water, before the current's drift is added
    if sampled is not None:
        y[4:6] += (sampled.integral(t_grid) - sampled.integral(t_grid[:1])).T
    theta = y[6:6 + n]
    if strip:
        d = np.array([strip_yn(t, dn, de, psi, r, u * np.cos(psi) - v * np.sin(psi), u * np.sin(psi) + v * np.cos(psi))[0]
                      for t, dn, de, psi, r, u, v in zip(t_grid, yw[4], yw[5], y[3], y[2], y[0], y[1])])
    else:
        d = gains @ np.cos(theta) if n else np.zeros(t_grid.size)
    return ReferenceResult(t_grid, y[0], y[1], y[2], y[3], y[4], y[5], theta, d)
