"""The controller interface, the measurement it reads, and the pieces the feedback laws share.

Every controller has ``name``, ``reset()`` and ``update(t, meas) -> rudder command (rad)``.
``update`` is called once per control period with the simulation time ``t`` (s, from the
model, never a wall clock); the command is held by the plant until the next call.

The measurement is duck-typed (the plant's dataclass).  Fields read here, SI units and
radians, body frame FRD, heading NED (positive clockwise seen from above):

======== ======== =====================================================================
field    unit     meaning
======== ======== =====================================================================
psi      rad      heading, may be wrapped to (-pi, pi]
r        rad/s    yaw rate (psi' = r)
v        m/s      sway speed relative to the water
rudder   rad      actual rudder angle, in the model's sign (the sign of B in (7))
v_dot    m/s^2    optional: measured sway acceleration (absent or None: not measured)
r_dot    rad/s^2  optional: measured yaw acceleration (absent or None: not measured)
wave_d   --       true disturbance d; diagnostics only, no controller reads it
======== ======== =====================================================================

Model convention (eq. (6)): x = [v, r, psi_e, psi_I], psi_e = ssa(psi_ref - psi),
psi_I = integral of psi_e (held by the controller), u = rudder angle.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Mapping, Protocol, runtime_checkable

import numpy as np

from ..errors import ConfigError, OdrcError, check_range
from .heading_reference import as_reference, ssa

#: Default rudder limit (rad): 35 deg, the usual mechanical stop of a spade rudder.
DEFAULT_RUDDER_LIMIT_RAD = math.radians(35.0)


class Measurement(Protocol):
    """What a controller reads (see the module table)."""

    t: float
    psi: float
    r: float
    v: float
    rudder: float


@runtime_checkable
class Controller(Protocol):
    """The interface every controller implements."""

    name: str

    def reset(self) -> None:
        """Forget all internal state (integrators, observer, plan, manoeuvre phase)."""

    def update(self, t: float, meas: Any) -> float:
        """Rudder command (rad) for time ``t`` (s) from measurement ``meas``."""


class ControllerError(OdrcError, RuntimeError):
    """A controller raised, or returned a command that is not a finite number: the run ends
    with status ``error`` and this message (in process and in our MAVLink autopilot alike)."""


def _first_line(exc: BaseException) -> str:
    lines = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {lines[0]}" if lines and lines[0] else type(exc).__name__


def checked_command(ctrl: Any, t: float, meas: Any, name: str) -> float:
    """``ctrl.update(t, meas)`` as a finite float (rad), or :class:`ControllerError` naming
    the controller, the time and what went wrong (one line)."""
    try:
        u = ctrl.update(t, meas)
    except Exception as exc:  # noqa: BLE001 - a user's controller may raise anything
        raise ControllerError(f"controller {name!r} raised at t = {float(t):.3f} s: {_first_line(exc)}") from exc
    if isinstance(u, (bool, np.bool_)) or not isinstance(u, (int, float, np.integer, np.floating)) \
            and not (isinstance(u, np.ndarray) and u.size == 1):
        raise ControllerError(f"controller {name!r} returned {type(u).__name__} {u!r:.40} at t = {float(t):.3f} s: "
                              "expected a finite number (rad)")
    u = float(u)
    if not math.isfinite(u):
        raise ControllerError(f"controller {name!r} returned rudder command {u!r} at t = {float(t):.3f} s: "
                              "expected a finite number (rad)")
    return u


def check_rudder_limit(value: float) -> float:
    """The rudder limit (rad), > 0; ``math.inf`` means no limit."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        x = float("nan")
    if not x > 0.0 or math.isnan(x):
        raise ConfigError(f"rudder_limit_rad = {value!r}: expected a number > 0 (rad) or inf")
    return x


def check_period(name: str, value: float) -> float:
    """A time period (s), finite and > 0."""
    return check_range(name, value, 0.0, None, low_open=True)


def check_options(controller: str, options: Mapping[str, Any], accepted: tuple[str, ...] | None) -> None:
    """Raise :class:`ConfigError` for the first option of ``options`` not in ``accepted``
    (None: any option is accepted)."""
    if accepted is None:
        return
    for key in options:
        if key not in accepted:
            raise ConfigError(f"{controller}.{key} = {options[key]!r}: unknown option; accepted: "
                              f"{', '.join(accepted) if accepted else '(none)'}")


def clip(u: float, limit: float) -> float:
    """``u`` clipped to [-limit, limit]."""
    return min(max(u, -limit), limit)


def check_time(name: str, t: float, t_prev: float | None) -> float:
    """``t`` as float; it must not run backwards (call ``reset()`` to start again)."""
    t = float(t)
    if not math.isfinite(t):
        raise ConfigError(f"{name}: t = {t!r}: expected a finite time (s)")
    if t_prev is not None and t < t_prev:
        raise ConfigError(f"{name}: t = {t!r}: expected t >= previous t ({t_prev!r}); call reset() to restart")
    return t


class HeadingIntegrator:
    """psi_I = integral of psi_e dt by the trapezoid rule, with conditional-integration anti-windup.

    The controller's unsaturated command is ``u = u_rest + gain * psi_I``.  An increment of
    psi_I is rejected (psi_I held) when the command with the increment is beyond the rudder
    limit *and* the increment pushes it further out (``gain * increment`` has the sign of
    ``u``); increments that pull the command back inside are always accepted.  So psi_I
    never winds up while the rudder is on its stop, and it is not frozen when the error
    reverses.

    Attributes
    ----------
    value : float
        psi_I (rad s).
    held_steps : int
        Number of updates whose increment was rejected.
    """

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.value = 0.0
        self.held_steps = 0
        self._t: float | None = None
        self._e = 0.0

    def update(self, t: float, psi_e: float, u_rest: float, gain: float, limit: float) -> float:
        """Integrate from the previous sample to (t, psi_e); returns psi_I."""
        if self._t is not None and t > self._t:
            # psi_e is wrapped: take the continuous continuation of the last sample across +-pi
            inc = 0.5 * (self._e + (self._e + ssa(psi_e - self._e))) * (t - self._t)
            cand = self.value + inc
            u_cand = u_rest + gain * cand
            if abs(u_cand) > limit and gain * inc * u_cand > 0.0:
                self.held_steps += 1
            else:
                self.value = cand
        self._t, self._e = t, psi_e
        return self.value


def heading_error(psi_ref: float, psi: float) -> float:
    """psi_e = ssa(psi_ref - psi) (rad), the third state of (6)."""
    return ssa(psi_ref - psi)


def as_gain_row(name: str, value: Any, n: int) -> np.ndarray:
    """A (n,) float gain vector from a (1, n) or (n,) array."""
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name}: expected {n} finite gains, got shape {np.shape(value)}")
    return arr


class HeadingFeedback:
    """What the heading feedback laws (ODRC, LQR, PID) share.

    The reference psi_ref(t), the rudder limit, a clock that must not run backwards, the
    heading error psi_e and the anti-windup integral psi_I (:class:`HeadingIntegrator`).
    Subclasses call :meth:`_init_heading` in their constructor, extend :meth:`reset` with
    ``super().reset()`` and start ``update`` with :meth:`_tick`.
    """

    name: str

    def _init_heading(self, reference: Any, rudder_limit_rad: float) -> None:
        self.reference: Callable[[float], float] = as_reference(reference)
        self.rudder_limit_rad = check_rudder_limit(rudder_limit_rad)
        self._integrator = HeadingIntegrator()

    def reset(self) -> None:
        self._integrator.reset()
        self._t: float | None = None

    @property
    def psi_I(self) -> float:
        """The integral state (rad s)."""
        return self._integrator.value

    def _tick(self, t: float, meas: Any) -> tuple[float, float | None, float]:
        """Check and store the time; returns (t, seconds since the last update or None, psi_e)."""
        t = check_time(self.name, t, self._t)
        h = None if self._t is None else t - self._t
        self._t = t
        return t, h, heading_error(self.reference(t), float(meas.psi))
