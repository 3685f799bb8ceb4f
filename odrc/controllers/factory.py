"""make_controller: one entry point from a controller name and options to a controller."""

from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np

from ..design import OdrcDesign
from ..errors import ConfigError
from .base import DEFAULT_RUDDER_LIMIT_RAD, check_options, check_period, check_rudder_limit
from .lqr import LqrController
from .odrc_controller import OdrcController
from .openloop import RudderStep, ZigZag
from .pid import PidController, nomoto_first_order

#: Options each name accepts (besides dt, reference, wave_state, rudder_limit_rad).
OPTIONS: dict[str, tuple[str, ...]] = {
    "odrc": ("compensation", "replan_s", "horizon_s", "plan_dt_s", "eps", "max_iterations", "derivative",
             "rudder_signal"),
    "odrc-oracle": ("compensation", "replan_s", "horizon_s", "plan_dt_s", "eps", "max_iterations"),
    "lqr": ("integral",),
    "pid": ("natural_frequency_rad_s", "damping", "integral_ratio", "method"),
    "step": ("angle_rad", "t_start"),
    "zigzag": ("rudder_rad", "heading_rad", "t_start", "first_side", "turn_sign"),
    "zigzag10": ("t_start", "first_side", "turn_sign"),
    "zigzag20": ("t_start", "first_side", "turn_sign"),
}
CONTROLLER_NAMES: tuple[str, ...] = tuple(OPTIONS)
#: Rudder step used when ``angle_rad`` is not given (rad).
DEFAULT_STEP_RAD = math.radians(10.0)


def _turn_sign(design: OdrcDesign | None) -> int | None:
    """Sign of the heading change a positive rudder causes, from the model's Nomoto gain."""
    if design is None:
        return None
    K, _ = nomoto_first_order(design.model)
    return 1 if K > 0 else -1


def make_controller(name: str, design: OdrcDesign | None, *, dt: float, reference: Any = 0.0,
                    wave_state: Callable[[], np.ndarray] | None = None,
                    rudder_limit_rad: float = DEFAULT_RUDDER_LIMIT_RAD, **options: Any):
    """Build a controller by name.

    Parameters
    ----------
    name : str
        ``odrc`` (observer), ``odrc-oracle``, ``lqr``, ``pid``, ``step``, ``zigzag``,
        ``zigzag10``, ``zigzag20``.
    design : OdrcDesign
        The designed law and its model; may be None only for ``step`` and the zig-zags
        (whose turn direction is then detected from the response).
    dt : float
        Control period (s).
    reference : float, list of (t_s, psi_rad) or callable
        Heading reference (rad); ignored by the open-loop manoeuvres.
    wave_state : callable () -> w
        The plant's true exosystem state; required by ``odrc-oracle``.
    rudder_limit_rad : float
        Command limit (rad), default 35 deg.
    **options
        Per name, :data:`OPTIONS`; the keyword arguments of the class built.

    Raises
    ------
    ConfigError
        Unknown name or option, missing design or wave_state, bad values.
    """
    if name not in OPTIONS:
        raise ConfigError(f"controller = {name!r}: expected one of {', '.join(CONTROLLER_NAMES)}")
    check_options(name, options, OPTIONS[name])
    dt = check_period(f"{name}.dt", dt)
    limit = check_rudder_limit(rudder_limit_rad)
    if design is None and name in ("odrc", "odrc-oracle", "lqr", "pid"):
        raise ConfigError(f"{name}.design = None: expected an OdrcDesign")
    if name in ("odrc", "odrc-oracle"):
        mode = "observer" if name == "odrc" else "oracle"
        return OdrcController(design, reference, dt=dt, mode=mode, wave_state=wave_state,
                              rudder_limit_rad=limit, name=name, **options)
    if name == "lqr":
        integral = options.get("integral", True)
        if not isinstance(integral, (bool, np.bool_)):
            raise ConfigError(f"lqr.integral = {integral!r}: expected true or false")
        return LqrController(design, reference, integral=bool(integral), rudder_limit_rad=limit)
    if name == "pid":
        return PidController(design.model, reference, rudder_limit_rad=limit, **options)
    if name == "step":
        return RudderStep(options.get("angle_rad", DEFAULT_STEP_RAD), options.get("t_start", 0.0),
                          rudder_limit_rad=limit)
    zz = dict(options)
    zz.setdefault("turn_sign", _turn_sign(design))
    if name == "zigzag":
        for req in ("rudder_rad", "heading_rad"):
            if req not in zz:
                raise ConfigError(f"zigzag.{req}: missing; expected a number > 0 (rad), or use zigzag10 / zigzag20")
        return ZigZag(zz.pop("rudder_rad"), zz.pop("heading_rad"), rudder_limit_rad=limit, **zz)
    deg = 10.0 if name == "zigzag10" else 20.0
    return ZigZag(math.radians(deg), math.radians(deg), rudder_limit_rad=limit, name=name, **zz)
