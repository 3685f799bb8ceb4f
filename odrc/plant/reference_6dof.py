"""Pure reference integration of the hull's six-degree-of-freedom equations (scipy, no MuJoCo).

It integrates Fossen's form of :mod:`odrc.six_dof`,

    eta' = J(eta) nu,    M nu' + C(nu) nu + D(nu) nu + g(eta) = tau(nu, delta(t)) + tau_ext(t, eta, nu),

with Euler-angle kinematics, the matrix functions of :mod:`odrc.six_dof` (not the scalar form a
kernel uses, so a kernel checked against this is checked against independent code) and
``solve_ivp`` at a tight tolerance.  ``delta(t)`` is a rudder time series (e.g. the logged
actual rudder angle of a plant run), ``tau_ext`` an optional external load (6 values, body
FRD about CG: a wave load, or the paper's d as (0, d, 0, 0, 0, d)).  No current: nu is the
velocity relative to still water.

Strip-theory wave loads (``strip_block``): the load of :func:`odrc.strip_theory.wave_loads`
(the physics, shared with the plant; this reference checks its coupling to MuJoCo's six
degrees of freedom) at the reference's own state: rotation from the Euler angles
(:func:`odrc.six_dof.rotation_matrix`), depth z, velocity J(eta) nu, rates (p, q, r), and the
displacement relative to the water, the position less the start's (no current); and the
hydrodynamic forces act on the velocity relative to the waves' orbital velocity at the CG
(the last values of :func:`odrc.strip_theory.wave_loads` at the same state, the matrix
form's ``nu_orb``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
from scipy.integrate import solve_ivp

from ..errors import SimulationError
from ..six_dof import SixDofParams, rotation_matrix, six_dof_derivative, straight_run_state
from ..strip_theory import wave_loads

ExternalLoad = Callable[[float, np.ndarray, np.ndarray], Sequence[float]]


@dataclass(frozen=True)
class SixDofResult:
    """Reference trajectory on ``t`` (T,): ``eta`` (T, 6) = (x, y, z (m), phi, theta, psi (rad))
    NED, ``nu`` (T, 6) = (u, v, w (m/s), p, q, r (rad/s)) FRD, ``depth_integral`` (T,) the
    depth hold's integrator (m s, :func:`odrc.six_dof.depth_integral_rate`)."""

    t: np.ndarray
    eta: np.ndarray
    nu: np.ndarray
    depth_integral: np.ndarray | None = None


def strip_load_at(block: Sequence[float], t: float, displacement: Sequence[float], eta: np.ndarray,
                  nu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The strip-theory load (6,) (N, N m; body FRD about CG) on the hull at pose ``eta`` and
    velocity ``nu`` with its ``displacement`` (dn, de) relative to the water (m, NED), and the
    waves' orbital velocity (3,) at the CG (m/s, body FRD) (:func:`odrc.strip_theory.wave_loads`)."""
    R = rotation_matrix(float(eta[3]), float(eta[4]), float(eta[5]))
    vel = R @ np.asarray(nu[:3], dtype=float)
    out = wave_loads(block, 0, t, float(displacement[0]), float(displacement[1]), R.ravel().tolist(),
                     float(eta[2]), float(vel[0]), float(vel[1]), float(vel[2]),
                     float(nu[3]), float(nu[4]), float(nu[5]))
    return np.array(out[:6]), np.array(out[6:])


def reference_6dof(params: SixDofParams, t_grid: np.ndarray, rudder_of_t: Callable[[float], float], *,
                   eta0: Sequence[float] | None = None, nu0: Sequence[float] | None = None,
                   tau_ext: ExternalLoad | None = None, strip_block: Sequence[float] | None = None,
                   rtol: float = 1e-10, atol: float = 1e-12,
                   max_step: float = 0.5, method: str = "DOP853") -> SixDofResult:
    """Integrate (1) of :mod:`odrc.six_dof` with ``solve_ivp`` on ``t_grid``.

    Parameters
    ----------
    params : SixDofParams
    t_grid : array (T,)
        Increasing output times (s); the integration starts at t_grid[0].
    rudder_of_t : callable t -> rad
        Rudder angle, e.g. ``lambda t: np.interp(t, t_log, rudder_log)``.
    eta0, nu0 : 6 values, optional
        Initial pose (NED) and body velocity (FRD); default the straight level run at u0
        from the origin.
    tau_ext : callable (t, eta, nu) -> 6 values, optional
        External generalised force (N, N m), body FRD about CG.
    strip_block : float sequence, optional
        A block of :func:`odrc.strip_theory.strip_parameters` (built with z_axis_m = -BG, so
        that its moments are about the CG): its load is added to ``tau_ext``, with the
        phases of the displacement from eta0 (the hull starts at the phase origin, as the
        plant's), and the hydrodynamic forces act on the velocity relative to its orbital
        velocity.
    rtol, atol, max_step, method
        Passed to ``solve_ivp``; ``max_step`` keeps the step below the rudder series'
        features.
    """
    t_grid = np.asarray(t_grid, dtype=float)
    if t_grid.ndim != 1 or t_grid.size < 2 or np.any(np.diff(t_grid) <= 0):
        raise ValueError(f"t_grid: expected an increasing 1-D array of >= 2 times, got shape {t_grid.shape}")
    s0 = straight_run_state(params)
    if eta0 is not None:
        s0[:6] = np.asarray(eta0, dtype=float).reshape(6)
    if nu0 is not None:
        s0[6:] = np.asarray(nu0, dtype=float).reshape(6)
    block = None if strip_block is None else [float(x) for x in strip_block]
    n0, e0 = float(s0[0]), float(s0[1])
    s0 = np.append(s0, 0.0)             # the depth hold's integrator, from 0 as the plant's

    def rhs(t: float, s: np.ndarray) -> np.ndarray:
        eta, nu = s[:6], s[6:12]
        load = None if tau_ext is None else np.asarray(tau_ext(t, eta, nu), dtype=float).reshape(6)
        orb = None
        if block is not None:
            strip, orb = strip_load_at(block, t, (s[0] - n0, s[1] - e0), eta, nu)
            load = strip if load is None else load + strip
        return six_dof_derivative(params, t, s, float(rudder_of_t(t)), load, orb)

    sol = solve_ivp(rhs, (t_grid[0], t_grid[-1]), s0, method=method, t_eval=t_grid, rtol=rtol,
                    atol=atol, max_step=max_step)
    if not sol.success:
        raise SimulationError(f"reference_6dof: solve_ivp failed: {sol.message}")
    return SixDofResult(sol.t, sol.y[:6].T.copy(), sol.y[6:12].T.copy(), sol.y[12].copy())
