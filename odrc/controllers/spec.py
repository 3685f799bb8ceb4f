"""What one controller name is (:class:`ControllerSpec`): shared by the registry of names
(:mod:`.registry`) and the plug-ins that join it (:mod:`.plugins`), which import it from here."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

CLOSED_LOOP = "closed-loop"
MANOEUVRE = "manoeuvre"
KINDS: tuple[str, ...] = (CLOSED_LOOP, MANOEUVRE)

#: ``build(name, design, *, dt, reference, wave_state, rudder_limit_rad, **options)``; the
#: arguments are checked by :func:`~odrc.controllers.make_controller` before the call.
Builder = Callable[..., Any]


@dataclass(frozen=True)
class ControllerSpec:
    """What one controller name is.

    Attributes
    ----------
    name : str
        The name users write (``--controller``, ``run.controller``).
    kind : str
        ``closed-loop`` (follows a heading reference) or ``manoeuvre`` (open-loop rudder
        programme that characterises the hull: a regression case runs it alone and judges
        its metrics two-sided).
    options : tuple of str
        Options it accepts besides dt, reference, wave_state and rudder_limit_rad.
    needs_design : bool
        Whether it needs the scenario's :class:`~odrc.design.OdrcDesign`.
    needs_wave_state : bool
        Whether it reads the plant's true wave state (an oracle).
    on_autopilot : bool
        Whether our MAVLink autopilot (``odrc autopilot``) can fly it.
    in_suite : bool
        Whether ``odrc regress`` runs it when no ``--controllers`` are given.
    build : callable or None
        Its builder; None for an external pilot (see the module docstring).
    description : str
        One line: what it is (``odrc controllers``).
    origin : str
        ``shipped``, ``entry point`` (an installed package's), ``import path`` (``MODULE:ATTR``)
        or ``object`` (handed to :func:`odrc.simulate`).
    package : str
        The distribution it comes from (``odrc`` for the shipped ones; '' when unknown).
    takes_rudder_rate : bool
        Whether its builder also takes ``rudder_rate_rad_s`` (the plug-ins' builders do).

    ``options`` is None for a builder that takes any keyword (``**kwargs``), or for an entry
    point not loaded yet (its builder checks them once loaded).
    """

    name: str
    kind: str
    options: tuple[str, ...] | None = ()
    needs_design: bool = False
    needs_wave_state: bool = False
    on_autopilot: bool = False
    in_suite: bool = False
    build: Builder | None = None
    description: str = ""
    origin: str = "shipped"
    package: str = "odrc"
    takes_rudder_rate: bool = False

    def __post_init__(self) -> None:
        if self.kind not in KINDS:  # a programming error in the table below, caught at import
            raise ValueError(f"{self.name}: kind = {self.kind!r}: expected one of {', '.join(KINDS)}")

    @property
    def in_process(self) -> bool:
        """Whether odrc builds it (False: an external pilot on a link)."""
        return self.build is not None
