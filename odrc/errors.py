"""Exception hierarchy of odrc: small subclasses of builtins, one per kind of failure."""

from __future__ import annotations


class OdrcError(Exception):
    """Base class of every error odrc raises on purpose."""


class ConfigError(OdrcError, ValueError):
    """A scenario, option or argument is outside what odrc accepts.

    The message is one line naming the field, the value received and what is accepted.
    """


class DesignError(OdrcError, ArithmeticError):
    """A controller design step failed (no stabilising Riccati solution, singular Sylvester, ...)."""


class SimulationError(OdrcError, RuntimeError):
    """A simulation stopped on a numerical blow-up (NaN, runaway state)."""


def check_range(name: str, value: float, low: float | None = None, high: float | None = None,
                *, low_open: bool = False, high_open: bool = False, strict: bool = False,
                integer: bool = False) -> float:
    """Return ``float(value)`` or raise :class:`ConfigError` naming ``name`` and the range.

    Parameters
    ----------
    name : str
        Field name as the user wrote it (``"wave.significant_height_m"``).
    value : float
        The value received.
    low, high : float or None
        Bounds; ``None`` means unbounded on that side.
    low_open, high_open : bool
        Whether the bound itself is excluded.
    strict : bool
        Refuse a value that is not a number already (a string, a bool), as ``float`` would
        not: for values read from a file, where ``"2"`` or ``true`` is a slip.
    integer : bool
        Expect an integer (strictly: ``2.0`` is refused) and return it as ``int``.
    """
    import math

    what = "an integer" if integer else "a number"
    expected = f"{name} = {value!r}: expected {what} in {range_text(low, high, low_open, high_open)}"
    kinds = int if integer else (int, float)
    if (strict or integer) and (isinstance(value, bool) or not isinstance(value, kinds)):
        raise ConfigError(expected)
    try:
        x = float(value)
    except (TypeError, ValueError, OverflowError):
        raise ConfigError(expected) from None
    bad = not math.isfinite(x)
    if low is not None:
        bad |= x <= low if low_open else x < low
    if high is not None:
        bad |= x >= high if high_open else x > high
    if bad:
        raise ConfigError(expected)
    return int(value) if integer else x


def range_text(low: float | None, high: float | None, low_open: bool = False, high_open: bool = False) -> str:
    """An interval as the error messages write it: ``[0, 20]``, ``(0, inf)``."""
    lo = "(-inf" if low is None else ("(" if low_open else "[") + f"{low:g}"
    hi = "inf)" if high is None else f"{high:g}" + (")" if high_open else "]")
    return f"{lo}, {hi}"
