"""Pure reference integration of the hull's six-degree-of-freedom equations (scipy, no MuJoCo).

It integrates Fossen's form of :mod:`odrc.six_dof`,

    eta' = J(eta) nu,    M nu' + C(nu) nu + D(nu) nu + g(eta) = tau(nu, delta(t)) + tau_ext(t, eta, nu),

with Euler-angle kinematics, the matrix functions of :mod:`odrc.six_dof` (not the scalar form a
kernel uses, so a kernel checked against this is checked against independent code) and
``solve_ivp`` at a tight tolerance.  ``delta(t)`` is a rudder time series (e.g. the logged
actual rudder angle of a plant run), ``tau_ext`` an optional external load (6 values, body
FRD about CG: a wave load, or the paper's d as (0, d, 0, 0, 0, d)).  No current: nu is the
velocity relative to still water.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
from scipy.integrate import solve_ivp

from ..errors import SimulationError
from ..six_dof import SixDofParams, six_dof_derivative, straight_run_state

ExternalLoad = Callable[[float, np.ndarray, np.ndarray], Sequence[float]]


@dataclass(frozen=True)
class SixDofResult:
    """Reference trajectory on ``t`` (T,): ``eta`` (T, 6) = (x, y, z (m), phi, theta, psi (rad))
    NED, ``nu`` (T, 6) = (u, v, w (m/s), p, q, r (rad/s)) FRD."""

    t: np.ndarray
    eta: np.ndarray
    nu: np.ndarray


def reference_6dof(params: SixDofParams, t_grid: np.ndarray, rudder_of_t: Callable[[float], float], *,
                   eta0: Sequence[float] | None = None, nu0: Sequence[float] | None = None,
                   tau_ext: ExternalLoad | None = None, rtol: float = 1e-10, atol: float = 1e-12,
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

    def rhs(t: float, s: np.ndarray) -> np.ndarray:
        load = None if tau_ext is None else np.asarray(tau_ext(t, s[:6], s[6:]), dtype=float).reshape(6)
        return six_dof_derivative(params, t, s, float(rudder_of_t(t)), load)

    sol = solve_ivp(rhs, (t_grid[0], t_grid[-1]), s0, method=method, t_eval=t_grid, rtol=rtol,
                    atol=atol, max_step=max_step)
    if not sol.success:
        raise SimulationError(f"reference_6dof: solve_ivp failed: {sol.message}")
    return SixDofResult(sol.t, sol.y[:6].T.copy(), sol.y[6:].T.copy())
