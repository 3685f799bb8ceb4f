"""LQR heading controller: the feedback part u = -K x of the ODRC law, no wave feed-forward."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..design import OdrcDesign, solve_riccati
from .base import DEFAULT_RUDDER_LIMIT_RAD, HeadingFeedback, as_gain_row, clip


def reduced_gain(design: OdrcDesign) -> np.ndarray:
    """K (3,) of the LQR on [v, r, psi_e] without the integral state.

    Solves the Riccati equation (20) for A[:3, :3], B[:3], Q[:3, :3] and the same R, and
    returns R^-1 B^T P.  A - B K is then Hurwitz on the 3-state model (checked by
    :func:`odrc.design.solve_riccati`).
    """
    A, B = design.model.A[:3, :3], design.model.B[:3]
    P3 = solve_riccati(A, B, design.Q[:3, :3], design.R)
    return np.linalg.solve(design.R, B.reshape(1, -1) @ P3).reshape(-1)


class LqrController(HeadingFeedback):
    """u = -K x with x = [v, r, psi_e, psi_I] and K = R^-1 B^T P of (20), clipped to the rudder limit.

    Parameters
    ----------
    design : OdrcDesign
        Supplies K (the same K as the ODRC law) and the model.
    reference : float, list of (t_s, psi_rad) or callable
        Heading reference psi_ref(t) (rad).
    integral : bool
        True: K of the 4-state model, psi_I integrated with anti-windup
        (:class:`~odrc.controllers.base.HeadingIntegrator`).  False: K of the 3-state model
        [v, r, psi_e] (:func:`reduced_gain`), no integral; a constant disturbance then leaves
        a steady heading error.
    rudder_limit_rad : float
        |command| limit (rad), default 35 deg.
    """

    def __init__(self, design: OdrcDesign, reference: Any = 0.0, *, integral: bool = True,
                 rudder_limit_rad: float = DEFAULT_RUDDER_LIMIT_RAD, name: str | None = None) -> None:
        self.design = design
        self.integral = bool(integral)
        self._init_heading(reference, rudder_limit_rad)
        if self.integral:
            self.K = as_gain_row("design.K", design.K, 4)
        else:
            self.K = np.concatenate([reduced_gain(design), [0.0]])
        self.name = name or ("lqr" if self.integral else "lqr-nointegral")
        self.reset()

    def reset(self) -> None:
        super().reset()
        self.x = np.zeros(4)

    def update(self, t: float, meas: Any) -> float:
        t, _, e = self._tick(t, meas)
        x = np.array([float(meas.v), float(meas.r), e, 0.0])
        u_rest = -float(self.K[:3] @ x[:3])
        if self.integral:
            x[3] = self._integrator.update(t, e, u_rest, -float(self.K[3]), self.rudder_limit_rad)
        self.x = x
        return clip(u_rest - float(self.K[3]) * x[3], self.rudder_limit_rad)
