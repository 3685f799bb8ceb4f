"""Ocean current: constant, optionally with first-order Gauss-Markov variation.

Conventions
-----------
* Horizontal NED, m/s: ``vx`` = north component, ``vy`` = east component.
* ``direction_rad`` is the direction the water flows TO, measured like a heading: from north,
  positive towards east (clockwise seen from above).  direction 0 flows north, pi/2 east.
* The current enters the hull dynamics only through the velocity relative to the water
  (odrc.plant); it is uniform in space.

Gauss-Markov variation (Fossen, Handbook of Marine Craft Hydrodynamics, 2011, sec. 8.3):
speed and direction each follow x' = -(x - x_mean) / tau + w, whose exact discretisation is

    x_{k+1} = x_mean + a (x_k - x_mean) + std sqrt(1 - a^2) n_k,   a = exp(-dt / tau),

n_k ~ N(0, 1), so ``std`` is the stationary standard deviation whatever the step.  The
process starts at the mean.  The speed is not clipped: a negative speed is a flow in the
opposite direction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import ConfigError, check_range

#: Normals drawn from the generator at a time (the sequence depends on the seed only).
_BLOCK = 512


@dataclass(frozen=True)
class CurrentConfig:
    """Parameters of :class:`Current`.

    Attributes
    ----------
    speed_m_s : float
        Mean speed (m/s), >= 0.
    direction_rad : float
        Mean direction the water flows to (rad, from north, positive towards east).
    speed_std_m_s : float
        Stationary standard deviation of the speed (m/s), >= 0; 0 = constant speed.
    direction_std_rad : float
        Stationary standard deviation of the direction (rad), >= 0; 0 = constant direction.
    time_constant_s : float
        Correlation time tau of both Gauss-Markov processes (s), > 0.
    seed : int or None
        Seed of ``numpy.random.default_rng``; ``None`` is not deterministic.
    """

    speed_m_s: float = 0.0
    direction_rad: float = 0.0
    speed_std_m_s: float = 0.0
    direction_std_rad: float = 0.0
    time_constant_s: float = 300.0
    seed: int | None = 0

    def __post_init__(self) -> None:
        check_range("current.speed_m_s", self.speed_m_s, 0.0, 10.0)
        check_range("current.direction_rad", self.direction_rad, -100.0, 100.0)
        check_range("current.speed_std_m_s", self.speed_std_m_s, 0.0, 10.0)
        check_range("current.direction_std_rad", self.direction_std_rad, 0.0, math.pi)
        check_range("current.time_constant_s", self.time_constant_s, 0.0, None, low_open=True)
        if self.seed is not None and (not isinstance(self.seed, (int, np.integer)) or self.seed < 0):
            raise ConfigError(f"current.seed = {self.seed!r}: expected None or an integer >= 0")

    @property
    def varying(self) -> bool:
        """Whether speed or direction varies in time."""
        return self.speed_std_m_s > 0.0 or self.direction_std_rad > 0.0


class Current:
    """A uniform current whose speed and direction may wander (Gauss-Markov).

    ``velocity()`` gives the current now; ``step(dt)`` advances it by ``dt`` seconds and
    returns the new velocity.  The same config (with an integer seed) and the same sequence
    of ``dt`` give the same velocities.

    Examples
    --------
    >>> c = Current(CurrentConfig(speed_m_s=0.5, direction_rad=math.pi / 2))
    >>> [round(x, 12) for x in c.velocity()]
    [0.0, 0.5]
    """

    def __init__(self, config: CurrentConfig | None = None) -> None:
        self.config = CurrentConfig() if config is None else config
        self._speed = self.config.speed_m_s
        self._direction = self.config.direction_rad
        self._rng = np.random.default_rng(self.config.seed) if self.config.varying else None
        self._normals: list[float] = []
        self._time_s = 0.0
        self._ab: tuple[float, float, float] = (math.nan, 0.0, 0.0)  # (dt, a, sqrt(1 - a^2))

    @property
    def speed_m_s(self) -> float:
        """Current speed now (m/s)."""
        return self._speed

    @property
    def direction_rad(self) -> float:
        """Direction the water flows to now (rad, NED)."""
        return self._direction

    @property
    def time_s(self) -> float:
        """Sum of the ``dt`` stepped so far (s)."""
        return self._time_s

    def velocity(self) -> tuple[float, float]:
        """(north, east) velocity of the water now (m/s)."""
        return self._speed * math.cos(self._direction), self._speed * math.sin(self._direction)

    def _normal(self) -> float:
        if not self._normals:
            self._normals = self._rng.standard_normal(_BLOCK).tolist()[::-1]
        return self._normals.pop()

    def step(self, dt: float) -> tuple[float, float]:
        """Advance by ``dt`` seconds (> 0) and return the new (north, east) velocity (m/s)."""
        if not dt > 0.0:
            raise ConfigError(f"dt = {dt!r}: expected a number > 0")
        self._time_s += dt
        if self._rng is not None:
            cfg = self.config
            dt_c, a, b = self._ab
            if dt != dt_c:
                a = math.exp(-dt / cfg.time_constant_s)
                b = math.sqrt(1.0 - a * a)
                self._ab = (dt, a, b)
            if cfg.speed_std_m_s > 0.0:
                self._speed = cfg.speed_m_s + a * (self._speed - cfg.speed_m_s) + cfg.speed_std_m_s * b * self._normal()
            if cfg.direction_std_rad > 0.0:
                self._direction = (cfg.direction_rad + a * (self._direction - cfg.direction_rad)
                                   + cfg.direction_std_rad * b * self._normal())
        return self.velocity()
