"""Open-loop manoeuvres: a rudder step and the zig-zag test (ITTC 7.5-04-02-01, IMO MSC.137(76)).

Rudder angles are in the model's sign (the sign of B in (7)); no sign is flipped here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from ..errors import ConfigError, check_range
from .base import DEFAULT_RUDDER_LIMIT_RAD, check_rudder_limit, check_time, clip
from .heading_reference import reached, ssa


class RudderStep:
    """delta(t) = 0 for t < t_start, ``angle_rad`` from ``t_start`` on (s), clipped to the limit."""

    def __init__(self, angle_rad: float, t_start: float = 0.0, *,
                 rudder_limit_rad: float = DEFAULT_RUDDER_LIMIT_RAD, name: str = "step") -> None:
        self.angle_rad = check_range("step.angle_rad", angle_rad)
        self.t_start = check_range("step.t_start", t_start)
        self.rudder_limit_rad = check_rudder_limit(rudder_limit_rad)
        self.name = name

    def reset(self) -> None:
        """Stateless; nothing to forget."""

    def update(self, t: float, meas: Any) -> float:
        return clip(self.angle_rad, self.rudder_limit_rad) if reached(t, self.t_start) else 0.0


@dataclass(frozen=True)
class ZigZagSwitch:
    """One rudder reversal: time (s), heading change from the initial heading (rad) at the
    sample that triggered it, and the new rudder command (rad)."""

    t: float
    heading_change_rad: float
    rudder_rad: float


class ZigZag:
    """Zig-zag manoeuvre rudder_rad / heading_rad (e.g. 10 deg / 10 deg, 20 deg / 20 deg).

    At ``t_start`` the initial heading psi0 is recorded and the rudder is put to
    ``first_side * rudder_rad``.  Each time the heading change ssa(psi - psi0) reaches
    ``heading_rad`` on the side the current rudder turns the vehicle to, the rudder is
    reversed.  Switches are detected at the control samples, so each one happens within one
    control period of the heading crossing (a late detection of at most r dt).

    Parameters
    ----------
    rudder_rad, heading_rad : float
        Rudder amplitude and heading-change threshold (rad), > 0.
    turn_sign : {+1, -1} or None
        Sign of the heading change a *positive* rudder causes, e.g. the sign of the Nomoto
        gain K_n of the model (:func:`odrc.controllers.pid.nomoto_first_order`).  None:
        detected from the response, as the sign of the heading change once it exceeds
        ``detect_fraction * heading_rad`` under the first rudder.
    t_start : float
        Start time (s); rudder 0 before.
    first_side : {+1, -1}
        Sign of the first rudder (+1: positive rudder first).

    Attributes
    ----------
    switches : list of ZigZagSwitch
    """

    def __init__(self, rudder_rad: float, heading_rad: float, *, turn_sign: int | None = None,
                 t_start: float = 0.0, first_side: int = 1, detect_fraction: float = 0.1,
                 rudder_limit_rad: float = DEFAULT_RUDDER_LIMIT_RAD, name: str | None = None) -> None:
        self.rudder_rad = check_range("zigzag.rudder_rad", rudder_rad, 0.0, None, low_open=True)
        self.heading_rad = check_range("zigzag.heading_rad", heading_rad, 0.0, math.pi, low_open=True, high_open=True)
        for nm, val, ok in (("zigzag.turn_sign", turn_sign, (1, -1, None)), ("zigzag.first_side", first_side, (1, -1))):
            if val not in ok:
                raise ConfigError(f"{nm} = {val!r}: expected one of {', '.join(map(str, ok))}")
        self._turn_sign0 = turn_sign
        self.first_side = first_side
        self.t_start = check_range("zigzag.t_start", t_start)
        self.detect_fraction = check_range("zigzag.detect_fraction", detect_fraction, 0.0, 1.0, low_open=True)
        self.rudder_limit_rad = check_rudder_limit(rudder_limit_rad)
        self.name = name or f"zigzag{round(math.degrees(self.rudder_rad)):g}"
        self.reset()

    def reset(self) -> None:
        self.turn_sign = self._turn_sign0
        self.switches: list[ZigZagSwitch] = []
        self._psi0: float | None = None
        self._side = self.first_side
        self._t: float | None = None

    @property
    def initial_heading_rad(self) -> float | None:
        """psi0, recorded at the first update at or after t_start."""
        return self._psi0

    def update(self, t: float, meas: Any) -> float:
        t = check_time(self.name, t, self._t)
        self._t = t
        if not reached(t, self.t_start):
            return 0.0
        psi = float(meas.psi)
        if self._psi0 is None:
            self._psi0 = psi
        change = ssa(psi - self._psi0)
        if self.turn_sign is None and abs(change) >= self.detect_fraction * self.heading_rad:
            self.turn_sign = (1 if change > 0 else -1) * self._side
        if self.turn_sign is not None and self.turn_sign * self._side * change >= self.heading_rad:
            self._side = -self._side
            self.switches.append(ZigZagSwitch(t, change, self._side * self.rudder_rad))
        return clip(self._side * self.rudder_rad, self.rudder_limit_rad)
