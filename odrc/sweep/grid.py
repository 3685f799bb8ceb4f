"""The sweep grid: parameter values from the command line and the runs they make.

Directions are relative to the base scenario's heading, in degrees, measured like a heading
(clockwise seen from above): a wave direction of 0 is a following sea (waves propagate
along the heading), 180 a head sea, 90 waves propagating to starboard (coming from port).
A current direction is where the water flows to, relative to the heading the same way: 90
sets the hull to starboard.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from ..controllers.registry import CLOSED_LOOP_NAMES, accepted_text
from ..errors import ConfigError

#: Decimals grid values are rounded to, so that 0:1:0.1 gives 0.3 and not 0.30000000000000004.
_DECIMALS = 9


def parse_values(option: str, text: str, lo: float | None = None, hi: float | None = None) -> tuple[float, ...]:
    """Values of a grid option: ``start:stop:step`` (stop included), ``a,b,c`` or one number.

    >>> parse_values("--hs", "0:2:0.5")
    (0.0, 0.5, 1.0, 1.5, 2.0)

    Raises
    ------
    ConfigError
        One line naming the option, the text and what is accepted.
    """
    s = str(text).strip()
    expected = "expected start:stop:step (step > 0, stop >= start), a comma-separated list or one number"
    try:
        if ":" in s:
            parts = [float(p) for p in s.split(":")]
            if len(parts) != 3:
                raise ValueError
            start, stop, step = parts
            if not all(math.isfinite(p) for p in parts) or step <= 0 or stop < start:
                raise ValueError
            n = int(math.floor((stop - start) / step + 1e-9)) + 1
            if n > 10_000:
                raise ConfigError(f"{option} = {text!r}: {n} values; expected at most 10000")
            values = [start + i * step for i in range(n)]
        else:
            values = [float(p) for p in s.split(",") if p.strip()]
            if not values or len(values) != len([p for p in s.split(",")]):
                raise ValueError
    except ValueError:
        raise ConfigError(f"{option} = {text!r}: {expected}") from None
    out = []
    for v in values:
        if not math.isfinite(v) or (lo is not None and v < lo) or (hi is not None and v > hi):
            lo_s = "-inf" if lo is None else f"{lo:g}"
            hi_s = "inf" if hi is None else f"{hi:g}"
            raise ConfigError(f"{option} = {text!r}: value {v:g} outside [{lo_s}, {hi_s}]")
        v = round(v, _DECIMALS) + 0.0  # + 0.0 turns -0.0 into 0.0
        if v not in out:
            out.append(v)
    return tuple(out)


def parse_count(option: str, value: int, lo: int = 1, hi: int = 100_000) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise ConfigError(f"{option} = {value!r}: expected an integer in [{lo}, {hi}]")
    return value


def wrap_deg(a: float) -> float:
    """Angle in degrees wrapped to [-180, 180]."""
    return round(math.remainder(a, 360.0), _DECIMALS) + 0.0


def _fmt(x: float) -> str:
    return repr(float(x))


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep.  Angles in degrees relative to the heading, speeds in m/s."""

    scenario: str
    controller: str
    hs_m: float
    wave_dir_deg: float
    current_m_s: float
    current_dir_deg: float
    seed: int
    duration_s: float

    @property
    def run_id(self) -> str:
        """A key that names the run uniquely; the CSV's first column, what ``--resume`` matches."""
        return (f"{self.scenario}|{self.controller}|hs={_fmt(self.hs_m)}|wdir={_fmt(self.wave_dir_deg)}"
                f"|cur={_fmt(self.current_m_s)}|cdir={_fmt(self.current_dir_deg)}|seed={self.seed}"
                f"|T={_fmt(self.duration_s)}")

    def params(self) -> dict:
        return {"run_id": self.run_id, "scenario": self.scenario, "controller": self.controller,
                "hs_m": self.hs_m, "wave_dir_deg": self.wave_dir_deg, "current_m_s": self.current_m_s,
                "current_dir_deg": self.current_dir_deg, "seed": self.seed, "duration_s": self.duration_s}


@dataclass(frozen=True)
class Grid:
    """The Cartesian product of the parameter values, for one base scenario and duration.

    :meth:`specs` orders the runs with the seed outermost and the controller innermost, so
    that an interrupted sweep has covered the whole (H1/3, direction) plane with its first
    seeds, and each controller's run of a point sits next to the others'.
    """

    scenario: str
    duration_s: float
    controllers: tuple[str, ...]
    hs_m: tuple[float, ...]
    wave_dir_deg: tuple[float, ...]
    current_m_s: tuple[float, ...]
    current_dir_deg: tuple[float, ...]
    seeds: tuple[int, ...]
    #: External pilots accepted besides the in-process controllers (those the command line
    #: can run, :func:`odrc.cli_common.case_runners`).
    external: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        accepted = CLOSED_LOOP_NAMES + tuple(n for n in self.external if n not in CLOSED_LOOP_NAMES)
        for c in self.controllers:
            if c not in accepted:
                raise ConfigError(f"--controllers: {c!r} is not accepted; expected names from "
                                  f"{accepted_text(accepted)}")
        if not self.controllers:
            raise ConfigError("--controllers: empty; expected at least one controller")
        if not (math.isfinite(self.duration_s) and self.duration_s > 0):
            raise ConfigError(f"--duration = {self.duration_s!r}: expected a number of seconds > 0")

    def __len__(self) -> int:
        return (len(self.controllers) * len(self.hs_m) * len(self.wave_dir_deg) * len(self.current_m_s)
                * len(self.current_dir_deg) * len(self.seeds))

    def specs(self) -> list[RunSpec]:
        return [RunSpec(self.scenario, c, h, w, cu, cd, s, self.duration_s)
                for s in self.seeds for h in self.hs_m for w in self.wave_dir_deg
                for cu in self.current_m_s for cd in self.current_dir_deg for c in self.controllers]


def grid_from_options(scenario, *, controllers: Sequence[str], duration_s: float, hs: str | None = None,
                      wave_dir: str | None = None, current: str | None = None, current_dir: str | None = None,
                      seeds: int = 1, seed_base: int = 0, external: Sequence[str] = ()) -> Grid:
    """A :class:`Grid` from command-line texts; an option left out takes the scenario's value.

    ``scenario`` is a loaded :class:`~odrc.scenario.Scenario`.  Refuses a wave height sweep on
    a scenario whose waves do not depend on H1/3 (no spectrum, or explicit gains).
    """
    from ..scenario_objects import nominal_heading_rad

    heading = math.degrees(nominal_heading_rad(scenario))
    w, c = scenario.sections["wave"], scenario.sections["current"]
    if hs is not None and (w["spectrum"] == "none" or w["gains"] is not None):
        why = "wave.spectrum = none" if w["spectrum"] == "none" else "wave.gains are given explicitly"
        raise ConfigError(f"--hs: scenario {scenario.name!r} has {why}, so H1/3 has no effect; "
                          f"expected a scenario with a wave spectrum and no explicit gains (e.g. moderate)")
    hs_v = parse_values("--hs", hs, 0.0, 20.0) if hs is not None else (w["significant_height_m"],)
    wd_v = parse_values("--wave-dir", wave_dir, -360.0, 360.0) if wave_dir is not None \
        else (wrap_deg(w["direction_deg"] - heading),)
    cu_v = parse_values("--current", current, 0.0, 3.0) if current is not None else (c["speed_m_s"],)
    cd_v = parse_values("--current-dir", current_dir, -360.0, 360.0) if current_dir is not None \
        else (wrap_deg(c["direction_deg"] - heading),)
    parse_count("--seeds", seeds)
    parse_count("--seed-base", seed_base, 0, 2**31 - 200_000)
    return Grid(scenario.name, float(duration_s), tuple(controllers), hs_v, wd_v, cu_v, cd_v,
                tuple(range(seed_base, seed_base + seeds)), tuple(external))
