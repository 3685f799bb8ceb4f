"""Heading-tracking metrics of a run, computed from its log columns (pure functions).

Every metric is in SI units and radians.  ``J`` is the paper's average index (16) on the
run: (1/T) int (x^T Q x + R delta^2) dt with x = [v, r, psi_e, psi_I] from the log and delta
the actual rudder angle (the input the hull received); the integrand is written once,
:func:`index_integrand` (the Gymnasium environment's reward is made of it too), and the
integral is the trapezoid rule over the logged rows.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import scipy.integrate

#: Band around zero heading error that counts as settled (rad), 2 degrees.
SETTLING_BAND_RAD = math.radians(2.0)

#: The log columns :func:`tracking_metrics` reads.
METRIC_COLUMNS = ("t", "v", "r", "psi_e", "psi_i", "psi_ref", "rudder", "rudder_cmd")

#: The keys :func:`tracking_metrics` returns.
TRACKING_KEYS = ("J", "rms_psi_e", "max_abs_psi_e", "iae_psi_e", "rms_rudder", "rms_rudder_rate",
                 "saturated_fraction", "settling_time_s")


def index_integrand(v: Any, r: Any, psi_e: Any, psi_i: Any, rudder: Any, Q: np.ndarray, R: float) -> np.ndarray:
    """The integrand of index (16), x^T Q x + R delta^2, row by row.

    Parameters
    ----------
    v, r, psi_e, psi_i : arrays (n,) or floats
        The state x = [v, r, psi_e, psi_I] of (6): sway (m/s), yaw rate (rad/s), heading
        error (rad), its integral (rad s), as the log's columns hold them.
    rudder : array (n,) or float
        delta, the actual rudder angle (rad).
    Q : (4, 4), R : float
        Weights of (16).

    Returns
    -------
    ndarray (n,)
        One value per row (n = 1 for floats).  :func:`tracking_metrics` averages it over the
        run by the trapezoid rule: J = (1/T) int f dt.
    """
    x = np.column_stack([np.atleast_1d(v), np.atleast_1d(r), np.atleast_1d(psi_e), np.atleast_1d(psi_i)])
    rudder = np.atleast_1d(np.asarray(rudder, float))
    return np.einsum("ni,ij,nj->n", x, Q, x) + R * rudder**2


def _rms(a: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(a)))) if a.size else float("nan")


def settling_time(t: np.ndarray, psi_e: np.ndarray, psi_ref: np.ndarray,
                  band_rad: float = SETTLING_BAND_RAD) -> float:
    """Time (s) from the last change of the reference until |psi_e| stays inside ``band_rad``.

    NaN when the error is outside the band at the end of the run (never settled).
    """
    if t.size == 0:
        return float("nan")
    changes = np.flatnonzero(np.abs(np.diff(psi_ref)) > 1e-12)
    i0 = int(changes[-1] + 1) if changes.size else 0
    outside = np.flatnonzero(np.abs(psi_e[i0:]) > band_rad)
    if outside.size == 0:
        return 0.0
    last = i0 + int(outside[-1])
    if last == t.size - 1:
        return float("nan")
    return float(t[last + 1] - t[i0])


def tracking_metrics(log: dict[str, np.ndarray], Q: np.ndarray, R: float,
                     rudder_limit_rad: float) -> dict[str, float]:
    """The metrics of :data:`TRACKING_KEYS` from log columns.

    Parameters
    ----------
    log : dict of arrays
        Needs the columns of :data:`METRIC_COLUMNS`.
    Q : (4, 4), R : float
        Weights of index (16).
    rudder_limit_rad : float
        A row counts as saturated when |rudder_cmd| is at the limit.
    """
    t = np.asarray(log["t"], float)
    out: dict[str, float] = {k: float("nan") for k in TRACKING_KEYS}
    if t.size < 2:
        return out
    rudder = np.asarray(log["rudder"], float)
    psi_e = np.asarray(log["psi_e"], float)
    T = t[-1] - t[0]
    integrand = index_integrand(log["v"], log["r"], psi_e, log["psi_i"], rudder, Q, R)
    out["J"] = float(scipy.integrate.trapezoid(integrand, t) / T)
    out["rms_psi_e"] = _rms(psi_e)
    out["max_abs_psi_e"] = float(np.max(np.abs(psi_e)))
    out["iae_psi_e"] = float(scipy.integrate.trapezoid(np.abs(psi_e), t))
    out["rms_rudder"] = _rms(rudder)
    out["rms_rudder_rate"] = _rms(np.diff(rudder) / np.diff(t))
    out["saturated_fraction"] = float(np.mean(np.abs(np.asarray(log["rudder_cmd"], float))
                                              >= rudder_limit_rad * (1 - 1e-9)))
    out["settling_time_s"] = settling_time(t, psi_e, np.asarray(log["psi_ref"], float))
    return out
