"""Controllers from outside odrc: ``MODULE:ATTR`` import paths, the ``odrc.controllers``
entry-point group, and Python objects handed to :func:`odrc.simulate`.

Each becomes a :class:`~odrc.controllers.spec.ControllerSpec` like the shipped ones, so
every command, the scenario schema, the regression suite, sweeps and our MAVLink autopilot
treat it the same way.

What a plug-in is, and what it is given (frozen: see ``docs/your-controller.md``):

* ATTR is a **class** implementing :class:`~odrc.controllers.base.Controller` (``update(t,
  meas) -> rudder command (rad)`` and ``reset()``), a **builder** (any callable that returns
  such an object, for instance one with the registry's signature ``build(name, design, *, dt,
  reference, wave_state, rudder_limit_rad, **options)``) or, from Python only, an **instance**.
* The class or builder is called with keyword arguments.  Of :data:`GIVEN_ARGUMENTS` it
  receives those its signature names; every other parameter it has is an *option*, set from
  the scenario's ``[controller]`` table (unknown options are refused, naming the accepted
  ones; a ``**kwargs`` parameter accepts any).
* Plug-ins are closed-loop heading controllers: ``odrc regress`` judges them as it judges LQR,
  and our MAVLink autopilot (``odrc autopilot``) can fly them.

Bad plug-ins fail with one :class:`~odrc.errors.ConfigError` line before a run starts: a
module that does not import (named, with its ImportError), a missing ATTR, an object without
``update``/``reset``, an unknown option, a builder that raises.
"""

from __future__ import annotations

import functools
import importlib
import importlib.metadata
import inspect
import math
import os
import re
import sys
from typing import Any, Callable

from ..errors import ConfigError
from .spec import CLOSED_LOOP, ControllerSpec

#: The entry-point group an installed package declares its controllers in.
ENTRY_POINT_GROUP = "odrc.controllers"

#: What odrc hands a plug-in's class or builder, each passed when its signature names it:
#:
#: ================== ==================================================================
#: name               the controller's name (the ``--controller`` value)
#: design             the scenario's :class:`odrc.design.OdrcDesign`: model (A, B, D),
#:                    Q, R, F, H, P, Pbar, K, Kw, L, E (what ``odrc design --json`` prints)
#: dt                 the control period (s): ``update`` is called every ``dt``
#: reference          psi_ref(t): the heading reference (rad, NED), a callable of time (s)
#: wave_state         () -> w, the plant's true exosystem state (an oracle; None from a link)
#: rudder_limit_rad   the rudder's travel limit (rad); commands beyond it are clipped
#: rudder_rate_rad_s  the rudder servo's rate limit (rad/s)
#: ================== ==================================================================
GIVEN_ARGUMENTS: tuple[str, ...] = ("name", "design", "dt", "reference", "wave_state", "rudder_limit_rad",
                                    "rudder_rate_rad_s")

_PATH = re.compile(r"^[A-Za-z_]\w*(\.[A-Za-z_]\w*)*:[A-Za-z_]\w*(\.[A-Za-z_]\w*)*$")


def is_import_path(name: Any) -> bool:
    """Whether ``name`` is written ``MODULE:ATTR`` (syntax only; nothing is imported)."""
    return isinstance(name, str) and _PATH.match(name) is not None


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text and text[0] else type(exc).__name__


def _has_protocol(obj: Any) -> bool:
    return callable(getattr(obj, "update", None)) and callable(getattr(obj, "reset", None))


def _what(obj: Any) -> str:
    return getattr(obj, "__qualname__", None) or type(obj).__name__


def import_object(path: str) -> Any:
    """The object ``MODULE:ATTR`` names.

    The working directory is put on ``sys.path`` first (as ``python -m`` does), so a module
    beside the user's files imports without being installed.
    """
    if not is_import_path(path):
        raise ConfigError(f"controller = {path!r}: expected MODULE:ATTR (e.g. mypkg.steering:MyController)")
    module_name, attr = path.split(":", 1)
    cwd = os.getcwd()
    if cwd not in sys.path and "" not in sys.path:
        sys.path.insert(0, cwd)
    try:
        obj: Any = importlib.import_module(module_name)
    except Exception as exc:  # noqa: BLE001 - any failure of the user's module is reported, one line
        raise ConfigError(f"controller = {path!r}: module {module_name!r} does not import "
                          f"({_first_line(exc)})") from None
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise ConfigError(f"controller = {path!r}: module {module_name!r} has no attribute {attr!r}") from None
    return obj


def description_of(obj: Any) -> str:
    """The first line of ``obj``'s docstring (its class's for an instance), or ''."""
    target = obj if isinstance(obj, type) or not _has_protocol(obj) else type(obj)
    doc = inspect.getdoc(target)
    return doc.strip().splitlines()[0] if doc else ""


def _signature(factory: Callable, name: str) -> tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...], bool]:
    """(given names it takes, option names, required option names, accepts **kwargs)."""
    try:
        sig = inspect.signature(factory)
    except (TypeError, ValueError):
        raise ConfigError(f"controller = {name!r}: cannot read the signature of {_what(factory)}") from None
    given, options, required, var_kw = [], [], [], False
    for p in sig.parameters.values():
        if p.kind is p.VAR_KEYWORD:
            var_kw = True
        elif p.kind is p.VAR_POSITIONAL:
            continue
        elif p.kind is p.POSITIONAL_ONLY:
            raise ConfigError(f"controller = {name!r}: {_what(factory)} has a positional-only parameter "
                              f"{p.name!r}; expected keyword parameters (of {', '.join(GIVEN_ARGUMENTS)} "
                              f"and its options)")
        elif p.name in GIVEN_ARGUMENTS:
            given.append(p.name)
        else:
            options.append(p.name)
            if p.default is p.empty:
                required.append(p.name)
    return tuple(given), tuple(options), tuple(required), var_kw


def _takes_nothing(factory: Callable) -> bool:
    """A class whose ``__init__`` is object's, or the placeholder that ``typing.Protocol``
    gives a subclass of :class:`~odrc.controllers.base.Controller` without one."""
    if not isinstance(factory, type):
        return False
    init = factory.__init__
    return init is object.__init__ or getattr(init, "__name__", "") == "_no_init_or_replace_init"


def spec_of_object(name: str, obj: Any, *, origin: str, package: str = "",
                   description: str | None = None) -> ControllerSpec:
    """The :class:`~odrc.controllers.spec.ControllerSpec` of a class, builder or instance.

    Raises
    ------
    ConfigError
        ``obj`` is neither a class with ``update`` and ``reset``, nor a callable, nor an
        object with both; or its signature cannot be read.
    """
    if isinstance(obj, type):
        if not _has_protocol(obj):
            missing = [m for m in ("update", "reset") if not callable(getattr(obj, m, None))]
            raise ConfigError(f"controller = {name!r}: class {_what(obj)} has no {'/'.join(m + '()' for m in missing)}; "
                              "expected a class implementing odrc.controllers.Controller (update(t, meas) -> rad, "
                              "reset()) or a builder returning one")
        factory: Callable | None = obj
    elif _has_protocol(obj):
        factory = None                     # an instance: used as it is, reset before the run
    elif callable(obj):
        factory = obj
    else:
        raise ConfigError(f"controller = {name!r}: {type(obj).__name__} object has no update()/reset() and is not "
                          "callable; expected a Controller class, a builder or a Controller object")
    if factory is None or _takes_nothing(factory):
        given, options, required, var_kw = (), (), (), False
    else:
        given, options, required, var_kw = _signature(factory, name)

    def build(_name, design, *, dt, reference, wave_state, rudder_limit_rad, rudder_rate_rad_s=math.inf,
              **opts):
        if factory is None:
            if opts:
                raise ConfigError(f"{name}.{next(iter(opts))}: unknown option; a Controller object takes none")
            obj.reset()
            return obj
        if not var_kw:
            from .base import check_options

            check_options(name, opts, options)
        missing = [o for o in required if o not in opts]
        if missing:
            raise ConfigError(f"{name}.{missing[0]}: missing; {_what(factory)} needs it (set it in the "
                              f"scenario's [controller] table)")
        values = {"name": _name, "design": design, "dt": dt, "reference": reference, "wave_state": wave_state,
                  "rudder_limit_rad": rudder_limit_rad, "rudder_rate_rad_s": rudder_rate_rad_s}
        try:
            ctrl = factory(**{k: values[k] for k in given}, **opts)
        except ConfigError:
            raise
        except Exception as exc:  # noqa: BLE001 - the user's code may raise anything
            raise ConfigError(f"controller = {name!r}: {_what(factory)}(...) raised {_first_line(exc)}") from None
        if not _has_protocol(ctrl):
            raise ConfigError(f"controller = {name!r}: {_what(factory)}(...) returned a {type(ctrl).__name__}, "
                              "which has no update()/reset(); expected an odrc.controllers.Controller")
        return ctrl

    return ControllerSpec(name, CLOSED_LOOP, options=None if var_kw else options, needs_design=factory is not None,
                          on_autopilot=True, build=build, origin=origin, package=package,
                          description=description_of(obj) if description is None else description,
                          takes_rudder_rate=True)


@functools.lru_cache(maxsize=None)
def spec_of_import_path(path: str) -> ControllerSpec:
    """The spec of ``MODULE:ATTR`` (imported once per process)."""
    obj = import_object(path)
    module = path.split(":", 1)[0]
    return spec_of_object(path, obj, origin="import path", package=_package_of(module))


def _package_of(module: str) -> str:
    """The distribution that installs ``module``'s top-level package ('' when none does)."""
    try:
        dists = importlib.metadata.packages_distributions().get(module.split(".")[0], [])
    except Exception:  # noqa: BLE001 - broken metadata must not stop a run
        dists = []
    return dists[0] if dists else ""


def entry_points() -> list[importlib.metadata.EntryPoint]:
    """The installed ``odrc.controllers`` entry points (metadata only; nothing is imported)."""
    try:
        return list(importlib.metadata.entry_points(group=ENTRY_POINT_GROUP))
    except Exception:  # noqa: BLE001 - broken metadata of another package must not stop odrc
        return []


def entry_point_specs(taken: set[str]) -> tuple[dict, list[str]]:
    """Specs of the installed entry points, loaded when first built, and the refusals.

    A plug-in whose name is ``taken`` (a shipped name), is not a plain name, or repeats
    another plug-in's is refused with one line; the name keeps its first meaning.
    """
    specs: dict[str, Any] = {}
    refused: list[str] = []
    for ep in entry_points():
        dist = getattr(getattr(ep, "dist", None), "name", "") or ""
        where = f"entry point {ep.name} = {ep.value!r} of package {dist or '?'}"
        if ep.name in taken:
            refused.append(f"controller plug-in {ep.name!r} ({where}) takes a shipped controller name; refused")
            continue
        if not re.match(r"^[A-Za-z0-9][\w.\-]*$", ep.name):
            refused.append(f"controller plug-in {ep.name!r} ({where}): expected a name of letters, digits, "
                           "'.', '-' and '_'; refused")
            continue
        if ep.name in specs:
            refused.append(f"controller plug-in {ep.name!r} ({where}) repeats the name of "
                           f"{specs[ep.name].package or 'another package'}'s; refused")
            continue
        specs[ep.name] = ControllerSpec(ep.name, CLOSED_LOOP, options=None, needs_design=True, on_autopilot=True,
                                        build=_lazy_build(ep), origin="entry point", package=dist,
                                        takes_rudder_rate=True)
    return specs, refused


@functools.lru_cache(maxsize=None)
def loaded_entry_point_spec(name: str, value: str, package: str) -> ControllerSpec:
    """The spec of an entry point's object, once it is imported."""
    ep = importlib.metadata.EntryPoint(name, value, ENTRY_POINT_GROUP)
    try:
        obj = ep.load()
    except Exception as exc:  # noqa: BLE001 - the plug-in's import may fail in any way
        raise ConfigError(f"controller = {name!r}: entry point {value!r} of package {package or '?'} does not "
                          f"load ({_first_line(exc)})") from None
    return spec_of_object(name, obj, origin="entry point", package=package)


def _lazy_build(ep: importlib.metadata.EntryPoint) -> Callable:
    dist = getattr(getattr(ep, "dist", None), "name", "") or ""

    def build(name, design, **kwargs):
        return loaded_entry_point_spec(ep.name, ep.value, dist).build(name, design, **kwargs)
    return build
