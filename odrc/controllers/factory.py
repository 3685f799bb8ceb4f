"""make_controller: one entry point from a controller name and options to a controller."""

from __future__ import annotations

from typing import Any, Callable

import numpy as np

from ..design import OdrcDesign
from ..errors import ConfigError
from .base import DEFAULT_RUDDER_LIMIT_RAD, check_options, check_period, check_rudder_limit
from .registry import IN_PROCESS_NAMES, spec_of


def make_controller(name: str, design: OdrcDesign | None, *, dt: float, reference: Any = 0.0,
                    wave_state: Callable[[], np.ndarray] | None = None,
                    rudder_limit_rad: float = DEFAULT_RUDDER_LIMIT_RAD, **options: Any):
    """Build a controller by name.

    Parameters
    ----------
    name : str
        An in-process name of :mod:`odrc.controllers.registry`: ``odrc`` (observer),
        ``odrc-oracle``, ``lqr``, ``pid``, ``step``, ``zigzag``, ``zigzag10``, ``zigzag20``.
    design : OdrcDesign
        The designed law and its model; may be None for a name whose entry does not need it
        (``step`` and the zig-zags, whose turn direction is then detected from the response).
    dt : float
        Control period (s).
    reference : float, list of (t_s, psi_rad) or callable
        Heading reference (rad); ignored by the open-loop manoeuvres.
    wave_state : callable () -> w
        The plant's true exosystem state; required by the oracles (``odrc-oracle``).
    rudder_limit_rad : float
        Command limit (rad), default 35 deg.
    **options
        Per name, the entry's ``options``; the keyword arguments of the class built.

    Raises
    ------
    ConfigError
        Unknown name or option, missing design or wave_state, bad values.
    """
    spec = spec_of(name, accepted=IN_PROCESS_NAMES)
    check_options(name, options, spec.options)
    dt = check_period(f"{name}.dt", dt)
    limit = check_rudder_limit(rudder_limit_rad)
    if design is None and spec.needs_design:
        raise ConfigError(f"{name}.design = None: expected an OdrcDesign")
    if spec.needs_wave_state and not callable(wave_state):
        raise ConfigError(f"{name}.wave_state = {wave_state!r}: expected a callable () -> w, the plant's true "
                          f"wave state")
    return spec.build(name, design, dt=dt, reference=reference, wave_state=wave_state, rudder_limit_rad=limit,
                      **options)
