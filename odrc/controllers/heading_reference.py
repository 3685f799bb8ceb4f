"""Heading reference psi_ref(t) and the smallest signed angle.

Angles are in radians, NED convention (heading positive clockwise seen from above).  The
reference itself is not wrapped; every controller forms the heading error with
:func:`ssa`, so a reference of 179 deg and a heading of -179 deg give an error of -2 deg.
"""

from __future__ import annotations

import math
from typing import Callable, Iterable, Sequence, Union

import numpy as np

from ..errors import ConfigError


def ssa(angle_rad: float) -> float:
    """Smallest signed angle: ``angle_rad`` mapped to (-pi, pi].

    ``ssa(a) == a`` for a in (-pi, pi]; ``ssa(a + 2 pi k) == ssa(a)`` for every integer k;
    ``ssa(pi) == pi`` and ``ssa(-pi) == pi``.  Use it for every difference of headings.
    """
    a = math.remainder(float(angle_rad), 2.0 * math.pi)  # in [-pi, pi]
    return math.pi if a <= -math.pi else a


#: An event scheduled at t_i (a reference step, a manoeuvre's start) happens from
#: t_i - EVENT_TIME_TOLERANCE_S on (s): half a microsecond, the resolution of MAVLink's
#: time_usec.  MuJoCo's clock is a running sum of the physics step, so at the 10 s exchange it
#: reads 9.99999999999 s; without the tolerance the event would come one control period late in
#: process, and on time for a pilot that reads the link's whole microseconds.
EVENT_TIME_TOLERANCE_S = 5e-7
#: (the name the reference schedule documents)
STEP_TIME_TOLERANCE_S = EVENT_TIME_TOLERANCE_S


def reached(t: float, t_event: float) -> bool:
    """Whether the time ``t`` (s) has reached the event time ``t_event`` (s), within
    :data:`EVENT_TIME_TOLERANCE_S`."""
    return float(t) + EVENT_TIME_TOLERANCE_S >= t_event


class HeadingReference:
    """A piecewise-constant heading reference psi_ref(t) (rad).

    Parameters
    ----------
    steps : sequence of (t_i, psi_i)
        From time ``t_i`` (s) on, the reference is ``psi_i`` (rad), until the next step.
        Times must be finite and non-decreasing.  Before ``t_0`` the reference is
        ``psi_0`` (so a single pair is a constant reference).  A step is taken from
        ``t_i - STEP_TIME_TOLERANCE_S`` on, so a clock that sums its steps takes it on time.

    Examples
    --------
    >>> ref = HeadingReference([(0.0, 0.0), (10.0, math.radians(30))])
    >>> ref(5.0), round(math.degrees(ref(10.0)), 6)
    (0.0, 30.0)
    """

    def __init__(self, steps: Sequence[tuple[float, float]]) -> None:
        try:
            arr = np.array([(float(t), float(p)) for t, p in steps], dtype=float)
        except (TypeError, ValueError):
            raise ConfigError(f"reference = {steps!r}: expected a heading (rad) or a list of (t_s, psi_rad) pairs") from None
        if arr.shape[0] < 1:
            raise ConfigError("reference = []: expected at least one (t_s, psi_rad) pair")
        if not np.all(np.isfinite(arr)):
            raise ConfigError(f"reference = {arr.tolist()}: expected finite times and headings")
        if np.any(np.diff(arr[:, 0]) < 0):
            raise ConfigError(f"reference times = {arr[:, 0].tolist()}: expected non-decreasing times")
        self._t = arr[:, 0].copy()
        self._psi = arr[:, 1].copy()

    @classmethod
    def constant(cls, psi_rad: float) -> "HeadingReference":
        """The constant reference ``psi_rad``."""
        return cls([(0.0, psi_rad)])

    @property
    def steps(self) -> list[tuple[float, float]]:
        """The schedule as a list of (t_s, psi_rad)."""
        return list(zip(self._t.tolist(), self._psi.tolist()))

    def __call__(self, t: float) -> float:
        """psi_ref(t) in rad; right-continuous at the step times (within STEP_TIME_TOLERANCE_S)."""
        i = int(np.searchsorted(self._t, t + EVENT_TIME_TOLERANCE_S, side="right")) - 1
        return float(self._psi[max(i, 0)])

    def __repr__(self) -> str:
        return f"HeadingReference({self.steps!r})"


ReferenceLike = Union[float, HeadingReference, Iterable[tuple[float, float]], Callable[[float], float]]


def as_reference(reference: ReferenceLike) -> Callable[[float], float]:
    """Coerce a heading (rad), a list of (t_s, psi_rad) steps or a callable into psi_ref(t)."""
    if isinstance(reference, HeadingReference):
        return reference
    if isinstance(reference, (int, float, np.floating, np.integer)) and not isinstance(reference, bool):
        if not math.isfinite(float(reference)):
            raise ConfigError(f"reference = {reference!r}: expected a finite heading (rad)")
        return HeadingReference.constant(float(reference))
    if callable(reference):
        return reference
    return HeadingReference(reference)  # type: ignore[arg-type]
