"""The controller registry: every controller name odrc knows, what it is and how it is built.

One entry per name.  Everything else that lists controllers derives from here: the scenario
schema (``run.controller``), :func:`odrc.controllers.make_controller`, the choices of ``odrc
run``, ``view``, ``compare``, ``regress`` and ``sweep``, and the controllers our MAVLink
autopilot can fly (:data:`hil.autopilot.AUTOPILOT_CONTROLLERS`).  Adding a controller is
adding an entry (and its builder) here.

Shipped entries are listed below; plug-ins join them (:mod:`.plugins`): every installed
``odrc.controllers`` entry point becomes a name like the shipped ones, and any ``MODULE:ATTR``
is accepted wherever a closed-loop in-process name is (:class:`Names`, :func:`spec_of`).

Two kinds of entry:

* an **in-process** controller has a builder: :func:`make_controller` calls it and the run
  loop asks it for a rudder command every control period;
* an **external pilot** (``build=None``) computes the rudder in another program, reached over
  a link (``mavlink``: our autopilot in a second process).  The command line supplies how to
  run it (:class:`odrc.cli_common.PeerPilot`); odrc itself never imports the bridge.

The module imports no controller at load time (the builders import theirs when called), so
the scenario schema can check names against it without loading SciPy.
"""

from __future__ import annotations

import math

from ..errors import ConfigError
from .spec import CLOSED_LOOP, KINDS, MANOEUVRE, Builder, ControllerSpec  # noqa: F401  (re-exported)

#: Rudder step of ``step`` when ``angle_rad`` is not given (rad).
DEFAULT_STEP_RAD = math.radians(10.0)


# --- builders (each imports its controller when called) -------------------------------------

_ODRC_OPTIONS = ("compensation", "replan_s", "horizon_s", "plan_dt_s", "eps", "max_iterations", "rudder_penalty")


def _odrc(mode: str, compensation: str | None = None) -> Builder:
    """ODRC in ``mode``; ``compensation`` the entry's default (None: the controller's own)."""
    def build(name, design, *, dt, reference, wave_state, rudder_limit_rad, **options):
        from .odrc_controller import OdrcController

        if compensation is not None:
            options.setdefault("compensation", compensation)
        return OdrcController(design, reference, dt=dt, mode=mode, wave_state=wave_state,
                              rudder_limit_rad=rudder_limit_rad, name=name, **options)
    return build


def _lqr(name, design, *, dt, reference, wave_state, rudder_limit_rad, integral=True):
    import numpy as np

    from .lqr import LqrController

    if not isinstance(integral, (bool, np.bool_)):
        raise ConfigError(f"lqr.integral = {integral!r}: expected true or false")
    return LqrController(design, reference, integral=bool(integral), rudder_limit_rad=rudder_limit_rad)


def _pid(name, design, *, dt, reference, wave_state, rudder_limit_rad, **options):
    from .pid import PidController

    return PidController(design.model, reference, rudder_limit_rad=rudder_limit_rad, **options)


def _step(name, design, *, dt, reference, wave_state, rudder_limit_rad, angle_rad=DEFAULT_STEP_RAD,
          t_start=0.0):
    from .openloop import RudderStep

    return RudderStep(angle_rad, t_start, rudder_limit_rad=rudder_limit_rad)


def _turn_sign(design) -> int | None:
    """Sign of the heading change a positive rudder causes, from the model's Nomoto gain."""
    if design is None:
        return None
    from .pid import nomoto_first_order

    K, _ = nomoto_first_order(design.model)
    return 1 if K > 0 else -1


def _zigzag(name, design, *, dt, reference, wave_state, rudder_limit_rad, **options):
    from .openloop import ZigZag

    for req in ("rudder_rad", "heading_rad"):
        if req not in options:
            raise ConfigError(f"zigzag.{req}: missing; expected a number > 0 (rad), or use zigzag10 / zigzag20")
    zz = {"turn_sign": _turn_sign(design), **options}
    return ZigZag(zz.pop("rudder_rad"), zz.pop("heading_rad"), rudder_limit_rad=rudder_limit_rad, **zz)


def _zigzag_of(deg: float) -> Builder:
    def build(name, design, *, dt, reference, wave_state, rudder_limit_rad, **options):
        from .openloop import ZigZag

        zz = {"turn_sign": _turn_sign(design), **options}
        return ZigZag(math.radians(deg), math.radians(deg), rudder_limit_rad=rudder_limit_rad, name=name, **zz)
    return build


_ZIGZAG_OPTIONS = ("t_start", "first_side", "turn_sign")

#: The shipped controllers, in the order the command line lists them.
SHIPPED: dict[str, ControllerSpec] = {spec.name: spec for spec in (
    ControllerSpec("odrc", CLOSED_LOOP, _ODRC_OPTIONS + ("derivative", "rudder_signal"), needs_design=True,
                   on_autopilot=True, in_suite=True, build=_odrc("observer"),
                   description="ODRC (29): Riccati feedback, Sylvester feed-forward, compensation; wave observer (28)"),
    ControllerSpec("odrc-oracle", CLOSED_LOOP, _ODRC_OPTIONS, needs_design=True, needs_wave_state=True,
                   build=_odrc("oracle"), description="ODRC handed the true wave state (an oracle, for comparison)"),
    # The k = 1 law (g = 0) under its own names, and the convergent receding-horizon ODRC.
    ControllerSpec("odrc-linear", CLOSED_LOOP, _ODRC_OPTIONS + ("derivative", "rudder_signal"), needs_design=True,
                   build=_odrc("observer", "none"), description="ODRC without the nonlinear compensation (k = 1, g = 0)"),
    ControllerSpec("odrc-linear-oracle", CLOSED_LOOP, _ODRC_OPTIONS, needs_design=True, needs_wave_state=True,
                   build=_odrc("oracle", "none"), description="odrc-linear handed the true wave state"),
    ControllerSpec("odrc-rh", CLOSED_LOOP, _ODRC_OPTIONS + ("derivative", "rudder_signal"), needs_design=True,
                   build=_odrc("observer", "newton"),
                   description="ODRC with a receding-horizon compensation found by a convergent (Newton) iteration"),
    ControllerSpec("odrc-rh-oracle", CLOSED_LOOP, _ODRC_OPTIONS, needs_design=True, needs_wave_state=True,
                   build=_odrc("oracle", "newton"), description="odrc-rh handed the true wave state"),
    ControllerSpec("lqr", CLOSED_LOOP, ("integral",), needs_design=True, on_autopilot=True, in_suite=True,
                   build=_lqr, description="LQR: the Riccati state feedback u = -K x of the ODRC design, no feed-forward"),
    ControllerSpec("pid", CLOSED_LOOP, ("natural_frequency_rad_s", "damping", "integral_ratio", "method"),
                   needs_design=True, on_autopilot=True, in_suite=True, build=_pid,
                   description="PID heading autopilot, gains placed on the first-order Nomoto model"),
    ControllerSpec("step", MANOEUVRE, ("angle_rad", "t_start"), build=_step,
                   description="open loop: a rudder step (10 deg by default)"),
    ControllerSpec("zigzag", MANOEUVRE, ("rudder_rad", "heading_rad") + _ZIGZAG_OPTIONS, build=_zigzag,
                   description="open loop: a zig-zag of given rudder and heading angles"),
    ControllerSpec("zigzag10", MANOEUVRE, _ZIGZAG_OPTIONS, build=_zigzag_of(10.0),
                   description="open loop: the 10/10 zig-zag manoeuvre"),
    ControllerSpec("zigzag20", MANOEUVRE, _ZIGZAG_OPTIONS, build=_zigzag_of(20.0),
                   description="open loop: the 20/20 zig-zag manoeuvre"),
    # External pilots: no builder; the command line is given how to run them (hil.cli's
    # MAVLINK_PILOT: our autopilot; ARDUPILOT_PILOT: ArduPilot Rover SITL firmware).
    ControllerSpec("mavlink", CLOSED_LOOP, description="our MAVLink autopilot in a second process (odrc autopilot)"),
    ControllerSpec("ardupilot", CLOSED_LOOP, description="ArduPilot Rover SITL firmware over its JSON protocol"),
    ControllerSpec("px4", CLOSED_LOOP, description="PX4 SITL firmware over its simulator MAVLink protocol"),
)}


def _with_plugins() -> tuple[dict[str, ControllerSpec], tuple[str, ...]]:
    from .plugins import entry_point_specs

    specs, refused = entry_point_specs(set(SHIPPED))
    return {**SHIPPED, **specs}, tuple(refused)


#: Every controller name: the shipped ones, then the installed entry points' (:mod:`.plugins`).
REGISTRY, REFUSED_PLUGINS = _with_plugins()
#: (REFUSED_PLUGINS: one line per installed plug-in refused, e.g. for taking a shipped name.)


class Names(tuple):
    """A tuple of controller names that also contains every ``MODULE:ATTR`` import path when
    ``import_paths`` is set (plug-ins are closed-loop in-process controllers): argparse's
    ``choices``, ``in`` tests and the error messages all take it as they take a tuple."""

    import_paths: bool = False

    def __new__(cls, items=(), import_paths: bool = False) -> "Names":
        obj = super().__new__(cls, items)
        obj.import_paths = import_paths
        return obj

    def __contains__(self, name: object) -> bool:
        from .plugins import is_import_path

        return tuple.__contains__(self, name) or (self.import_paths and is_import_path(name))

    def __add__(self, other) -> "Names":
        return Names(tuple(self) + tuple(other), self.import_paths or getattr(other, "import_paths", False))

    def __radd__(self, other) -> "Names":
        return Names(tuple(other) + tuple(self), self.import_paths or getattr(other, "import_paths", False))

    def accepted_text(self) -> str:
        """The names, comma-separated, and ``or MODULE:ATTR`` when import paths are accepted."""
        return ", ".join(self) + (", or MODULE:ATTR" if self.import_paths else "")


def names(*, kind: str | None = None, in_process: bool | None = None, on_autopilot: bool | None = None,
          in_suite: bool | None = None) -> Names:
    """The registered names that match every filter given (None: any), in registry order; the
    result contains ``MODULE:ATTR`` paths too when a plug-in would match the filters."""
    plugin_fits = (kind in (None, CLOSED_LOOP) and in_process in (None, True) and on_autopilot in (None, True)
                   and in_suite in (None, False))
    return Names((s.name for s in REGISTRY.values()
                  if (kind is None or s.kind == kind) and (in_process is None or s.in_process == in_process)
                  and (on_autopilot is None or s.on_autopilot == on_autopilot)
                  and (in_suite is None or s.in_suite == in_suite)), import_paths=plugin_fits)


#: Every name a scenario's ``run.controller`` may hold.
CONTROLLER_NAMES: Names = names()
#: Names :func:`~odrc.controllers.make_controller` builds.
IN_PROCESS_NAMES: Names = names(in_process=True)
#: In-process closed-loop controllers (what ``regress --controllers`` and sweeps accept).
CLOSED_LOOP_NAMES: Names = names(kind=CLOSED_LOOP, in_process=True)
MANOEUVRE_NAMES: Names = names(kind=MANOEUVRE)
#: What our MAVLink autopilot (``odrc autopilot``) can fly.
AUTOPILOT_NAMES: Names = names(on_autopilot=True)


def accepted_text(accepted: tuple[str, ...]) -> str:
    """The names of ``accepted``, comma-separated (``or MODULE:ATTR`` for a :class:`Names`
    that takes import paths): the one way every error message lists controller names."""
    return accepted.accepted_text() if isinstance(accepted, Names) else ", ".join(accepted)


def check_name(field: str, name: object, accepted: tuple[str, ...], expected: str = "one of") -> str:
    """``name`` if ``accepted`` takes it, else :class:`ConfigError`
    ``<field> = <name>: expected <expected> <the accepted names>`` (one line)."""
    if not isinstance(name, str) or name not in accepted:
        raise ConfigError(f"{field} = {name!r}: expected {expected} {accepted_text(accepted)}")
    return name


def spec_of(name: str, accepted: tuple[str, ...] = CONTROLLER_NAMES) -> ControllerSpec:
    """The entry of ``name`` (a registered name, or ``MODULE:ATTR`` if ``accepted`` takes
    import paths: imported here), or a :class:`ConfigError` that lists the ``accepted`` names."""
    check_name("controller", name, accepted)
    if name in REGISTRY:
        return REGISTRY[name]
    from .plugins import spec_of_import_path

    return spec_of_import_path(name)


def file_stem(name: str) -> str:
    """A controller name as a piece of a file or folder name: ``MODULE:ATTR``'s ':' (which
    Windows refuses) and any other character but letters, digits, '-', '_' and '.' become '_'."""
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)


def is_manoeuvre(name: str) -> bool:
    """Whether ``name`` is a registered open-loop manoeuvre."""
    spec = REGISTRY.get(name)
    return spec is not None and spec.kind == MANOEUVRE
