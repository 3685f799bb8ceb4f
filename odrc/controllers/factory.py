"""make_controller: one entry point from a controller name and options to a controller."""

from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np

from ..design import OdrcDesign
from ..errors import ConfigError
from .base import DEFAULT_RUDDER_LIMIT_RAD, check_options, check_period, check_rudder_limit
from .registry import IN_PROCESS_NAMES, ControllerSpec, spec_of


def controller_spec(controller: Any) -> ControllerSpec:
    """The spec of what a user may hand odrc as a controller.

    ``controller`` is an in-process name (shipped, or an installed plug-in's), a ``MODULE:ATTR``
    import path, a :class:`ControllerSpec`, or a Python object: a Controller class, a builder
    or a Controller instance (:mod:`odrc.controllers.plugins`).
    """
    if isinstance(controller, ControllerSpec):
        return controller
    if isinstance(controller, str):
        return spec_of(controller, accepted=IN_PROCESS_NAMES)
    from .plugins import spec_of_object

    name = getattr(controller, "name", None)
    if not isinstance(name, str) or not name:
        name = getattr(controller, "__name__", None) or type(controller).__name__
    return spec_of_object(name, controller, origin="object")


def loaded_spec(controller: Any) -> ControllerSpec:
    """:func:`controller_spec`, with an entry point's object imported: what a command calls
    before it starts runs, so that a plug-in that does not load is refused, one line, first."""
    spec = controller_spec(controller)
    if spec.origin == "entry point":
        from .plugins import loaded_entry_point_spec

        ep = next((e for e in _entry_points() if e.name == spec.name), None)
        if ep is not None:
            return loaded_entry_point_spec(ep.name, ep.value, spec.package)
    return spec


def _entry_points():
    from .plugins import entry_points

    return entry_points()


def make_controller(name: Any, design: OdrcDesign | None, *, dt: float, reference: Any = 0.0,
                    wave_state: Callable[[], np.ndarray] | None = None,
                    rudder_limit_rad: float = DEFAULT_RUDDER_LIMIT_RAD, rudder_rate_rad_s: float = math.inf,
                    **options: Any):
    """Build a controller by name.

    Parameters
    ----------
    name : str, ControllerSpec or object
        An in-process name of :mod:`odrc.controllers.registry`: ``odrc`` (observer),
        ``odrc-oracle``, ``lqr``, ``pid``, ``step``, ``zigzag``, ``zigzag10``, ``zigzag20``,
        an installed plug-in's name or ``MODULE:ATTR``; or what :func:`controller_spec` takes.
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
    rudder_rate_rad_s : float
        The servo's rate limit (rad/s), handed to the plug-ins that ask for it.
    **options
        Per name, the entry's ``options``; the keyword arguments of the class built.

    Raises
    ------
    ConfigError
        Unknown name or option, missing design or wave_state, bad values.
    """
    spec = controller_spec(name)
    name = spec.name
    if spec.options is not None:
        check_options(name, options, spec.options)
    dt = check_period(f"{name}.dt", dt)
    limit = check_rudder_limit(rudder_limit_rad)
    if design is None and spec.needs_design:
        raise ConfigError(f"{name}.design = None: expected an OdrcDesign")
    if spec.needs_wave_state and not callable(wave_state):
        raise ConfigError(f"{name}.wave_state = {wave_state!r}: expected a callable () -> w, the plant's true "
                          f"wave state")
    if spec.takes_rudder_rate:
        options = {"rudder_rate_rad_s": float(rudder_rate_rad_s), **options}
    return spec.build(name, design, dt=dt, reference=reference, wave_state=wave_state, rudder_limit_rad=limit,
                      **options)
