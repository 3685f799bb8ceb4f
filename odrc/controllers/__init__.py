"""Heading controllers behind one small interface (see :mod:`odrc.controllers.base`).

``update(t, meas) -> rudder command (rad)``, ``reset()``, ``name``.  No controller imports
mujoco or :mod:`odrc.plant`; the measurement is duck-typed.

* :class:`OdrcController` -- the ODRC law (29) with oracle or observed wave state and
  optional receding-horizon nonlinear compensation.
* :class:`LqrController` -- its feedback part u = -K x (with or without the integral state).
* :class:`PidController` -- PID autopilot with gains placed on the model.
* :class:`RudderStep`, :class:`ZigZag` -- open-loop manoeuvres.
* :func:`make_controller` -- build any of them by name.
"""

from .base import DEFAULT_RUDDER_LIMIT_RAD, Controller, HeadingIntegrator, Measurement
from .factory import CONTROLLER_NAMES, OPTIONS, make_controller
from .lqr import LqrController, reduced_gain
from .observer import ResidualDisturbance, WaveObserver
from .odrc_controller import DEFAULT_COMPENSATION, OdrcController, ReplanStats, select_order
from .openloop import RudderStep, ZigZag, ZigZagSwitch
from .pid import PidController, PidGains, nomoto_first_order, pid_gains
from .heading_reference import HeadingReference, as_reference, ssa

__all__ = [
    "CONTROLLER_NAMES", "DEFAULT_COMPENSATION", "DEFAULT_RUDDER_LIMIT_RAD", "OPTIONS", "Controller",
    "HeadingIntegrator", "HeadingReference", "LqrController", "Measurement", "OdrcController", "PidController",
    "PidGains", "ReplanStats", "ResidualDisturbance", "RudderStep", "WaveObserver", "ZigZag", "ZigZagSwitch",
    "as_reference", "make_controller", "nomoto_first_order", "pid_gains", "reduced_gain", "select_order", "ssa",
]
