"""Heading controllers behind one small interface (see :mod:`odrc.controllers.base`).

``update(t, meas) -> rudder command (rad)``, ``reset()``, ``name``.  No controller imports
mujoco or :mod:`odrc.plant`; the measurement is duck-typed.

* :class:`OdrcController` -- the ODRC law (29) with oracle or observed wave state and
  optional receding-horizon nonlinear compensation.
* :class:`LqrController` -- its feedback part u = -K x (with or without the integral state).
* :class:`PidController` -- PID autopilot with gains placed on the model.
* :class:`RudderStep`, :class:`ZigZag` -- open-loop manoeuvres.
* :mod:`.registry` -- every controller name and what it is; :func:`make_controller` builds
  any in-process one by name.

The names below load on first use (PEP 562), so that importing :mod:`.registry` alone (the
scenario schema does) does not load SciPy and every controller.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

#: Public name -> the submodule that defines it.
_SOURCES: dict[str, str] = {
    "Controller": "base", "DEFAULT_RUDDER_LIMIT_RAD": "base", "HeadingIntegrator": "base", "Measurement": "base",
    "CONTROLLER_NAMES": "registry", "REGISTRY": "registry", "ControllerSpec": "registry",
    "make_controller": "factory", "controller_spec": "factory", "GIVEN_ARGUMENTS": "plugins",
    "ENTRY_POINT_GROUP": "plugins",
    "LqrController": "lqr", "reduced_gain": "lqr",
    "ResidualDisturbance": "observer", "WaveObserver": "observer",
    "DEFAULT_COMPENSATION": "odrc_controller", "OdrcController": "odrc_controller", "ReplanStats": "odrc_controller",
    "select_order": "odrc_controller",
    "RudderStep": "openloop", "ZigZag": "openloop", "ZigZagSwitch": "openloop",
    "PidController": "pid", "PidGains": "pid", "nomoto_first_order": "pid", "pid_gains": "pid",
    "HeadingReference": "heading_reference", "as_reference": "heading_reference", "ssa": "heading_reference",
}

__all__ = sorted(_SOURCES)


def __getattr__(name: str) -> Any:
    if name not in _SOURCES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(f"{__name__}.{_SOURCES[name]}"), name)
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_SOURCES))
