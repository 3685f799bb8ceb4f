"""Scenarios: TOML files that fix the model, sea, current, weights, rudder, run and design.

A scenario is read, validated against :data:`SCHEMA` and turned into a frozen
:class:`Scenario`.  Every unknown key, wrong type or out-of-range value is refused with one
line that names the key, the value and what is accepted (:class:`~odrc.errors.ConfigError`).
Angles are in degrees in the files (the user's edge) and in radians everywhere after loading.

Shipped scenarios live in ``odrc/scenarios/*.toml``; ``load_scenario(name_or_path)`` takes a
shipped name or a path to a file.  Keys that a file leaves out take the defaults of
:data:`SCHEMA`, so a scenario only states what differs.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .controllers.registry import CONTROLLER_NAMES, check_name
from .errors import ConfigError, check_range, range_text

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

_Check = Callable[[str, Any], Any]


def _num(lo=None, hi=None, lo_open=False, hi_open=False) -> _Check:
    def check(key, v):
        return check_range(key, v, lo, hi, low_open=lo_open, high_open=hi_open, strict=True)
    return check


def _int(lo=None, hi=None) -> _Check:
    def check(key, v):
        return check_range(key, v, lo, hi, integer=True)
    return check


def _choice(*options) -> _Check:
    def check(key, v):
        if v not in options:
            raise ConfigError(f"{key} = {v!r}: expected one of {', '.join(options)}")
        return v
    return check


def _text(key, v):
    if not isinstance(v, str):
        raise ConfigError(f"{key} = {v!r}: expected a string")
    return v


def _numlist(length=None, lo=None, hi=None, minlen=0) -> _Check:
    elem = _num(lo, hi)

    def check(key, v):
        what = f"a list of {length} numbers" if length else f"a list of at least {minlen} numbers"
        if not isinstance(v, list) or (length is not None and len(v) != length) or len(v) < minlen:
            raise ConfigError(f"{key} = {v!r}: expected {what}" + (f" in {range_text(lo, hi)}" if lo is not None or hi is not None else ""))
        return [elem(f"{key}[{i}]", x) for i, x in enumerate(v)]
    return check


def _dof(key, v):
    if isinstance(v, bool) or v not in (3, 6):
        raise ConfigError(f"{key} = {v!r}: expected 3 or 6")
    return int(v)


def _controller_name(key, v):
    """A controller name of the registry, or ``MODULE:ATTR`` (checked for syntax; imported at run time)."""
    return check_name(key, v, CONTROLLER_NAMES)


def _controller_table(raw: Any) -> dict[str, Any]:
    """The ``[controller]`` table: options (keyword arguments) of ``run.controller``, and
    ``[controller."NAME"]`` subtables of options for the controller NAME whenever it runs.

    Values are checked by the controller's builder, not here: only their TOML types are."""
    if not isinstance(raw, dict):
        raise ConfigError(f"[controller] = {raw!r}: expected a table of options")
    out: dict[str, Any] = {}
    for key, value in raw.items():
        if not isinstance(key, str) or not key.isidentifier() and not isinstance(value, dict):
            raise ConfigError(f"controller.{key} = {value!r}: expected an option name (a Python identifier)")
        if isinstance(value, dict):
            _controller_name(f"[controller.{key}]", key)
            for opt, v in value.items():
                if not opt.isidentifier():
                    raise ConfigError(f"controller.{key}.{opt}: expected an option name (a Python identifier)")
            out[key] = dict(value)
        else:
            out[key] = value
    return out


def _optional(inner) -> _Check:
    def check(key, v):
        return None if v is None else inner(key, v)
    return check


def _steps(key, v):
    if not isinstance(v, (list, tuple)) or not all(isinstance(p, (list, tuple)) and len(p) == 2 for p in v):
        raise ConfigError(f"{key} = {v!r}: expected a list of [time_s, heading_deg] pairs")
    out, last = [], -math.inf
    for i, (t, h) in enumerate(v):
        t = check_range(f"{key}[{i}][0]", t, 0.0, strict=True)
        h = check_range(f"{key}[{i}][1]", h, -360.0, 360.0, strict=True)
        if t <= last:
            raise ConfigError(f"{key}[{i}][0] = {t!r}: expected times in increasing order")
        last = t
        out.append((t, h))
    return out


#: Every section, key, check and default a scenario may hold.  None means "not set".
SCHEMA: dict[str, dict[str, tuple[_Check, Any]]] = {
    "": {
        "name": (_text, None),
        "description": (_text, ""),
    },
    "model": {
        "kind": (_choice("printed", "coefficients"), "printed"),
        "reading": (_choice("signed", "squares"), "signed"),
        "speed_m_s": (_num(0.0, 10.0, lo_open=True), 2.0),
        "yaw_inertia_kg_m2": (_optional(_num(1.0, 1e7)), None),
        "nonlinear_scale": (_num(0.0, 10.0), 1.0),
        # degrees of freedom of the MuJoCo plant: 3 (planar) or 6; None = 6 for "coefficients",
        # 3 for "printed" (the paper's reproduction stays planar), see Scenario.dof
        "dof": (_optional(_dof), None),
    },
    "weights": {
        "Q_diag": (_numlist(4, 0.0, 1e6), [1.0, 1.0, 1.0, 1.0]),
        "R": (_num(0.0, 1e6, lo_open=True), 5.0),
    },
    "wave": {
        "spectrum": (_choice("pm", "jonswap", "none"), "pm"),
        "significant_height_m": (_num(0.0, 20.0), 4.0),
        "components": (_int(1, 200), 2),
        "omega_min_rad_s": (_num(0.05, 5.0), 0.3),
        "omega_max_rad_s": (_num(0.1, 10.0), 2.0),
        "frequencies_rad_s": (_optional(_numlist(None, 0.01, 10.0, minlen=1)), None),
        "gains": (_optional(_numlist(None, 0.0, 1e9, minlen=1)), None),
        "phases_deg": (_optional(_numlist(None, -360.0, 360.0, minlen=1)), None),
        "seed": (_int(0, 2**31 - 1), 1),
        "gamma": (_num(1.0, 7.0), 3.3),
        "direction_deg": (_num(-360.0, 360.0), 0.0),
        # directional spreading: "none" = long-crested (every component along direction_deg),
        # "cos-power" = short-crested, D(theta) = C(n) cos^n(theta - theta0) (DNV-RP-C205 3.5.8)
        "spreading": (_choice("none", "cos-power"), "none"),
        "spreading_exponent": (_num(1.0, 50.0), 2.0),
        # load "strip": the sea is brought in over this time (s); none = 30 s (WaveConfig.ramp_s)
        "ramp_s": (_optional(_num(0.0, 1e4)), None),
        "encounter": (_choice("none", "fixed", "follow"), "none"),
        "load": (_choice("elevation", "froude-krylov", "strip"), "elevation"),
        "load_depth_m": (_num(0.0, 200.0), 5.0),
        "strips": (_int(1, 1000), 20),
    },
    "initial": {
        "sway_m_s": (_num(-5.0, 5.0), 0.0),
        "yaw_rate_deg_s": (_num(-90.0, 90.0), 0.0),
        "heading_error_deg": (_num(-180.0, 180.0), 0.0),
        "heading_integral_deg_s": (_num(-1e4, 1e4), 0.0),
        "wave_state_scale": (_num(0.0, 100.0), 1.0),
    },
    "approx": {
        "horizon_s": (_num(1.0, 3600.0), 100.0),
        "dt_s": (_num(1e-4, 1.0), 0.01),
        "iterations": (_int(1, 50), 5),
        "epsilon": (_num(0.0, 1.0, lo_open=True), 0.05),
    },
    "observer": {
        "damping": (_num(0.0, 1.0, lo_open=True, hi_open=True), 0.7),
        "speedup": (_num(0.0, 20.0, lo_open=True), 1.0),
    },
    "current": {
        "speed_m_s": (_num(0.0, 3.0), 0.0),
        "direction_deg": (_num(-360.0, 360.0), 0.0),
        "variation_std_m_s": (_num(0.0, 1.0), 0.0),
        "variation_time_constant_s": (_num(0.1, 1e5), 300.0),
        "direction_std_deg": (_num(0.0, 90.0), 0.0),
        "seed": (_int(0, 2**31 - 1), 2),
    },
    "rudder": {
        "limit_deg": (_num(1.0, 89.0), 35.0),
        "rate_deg_s": (_num(0.1, 1000.0), 15.0),
    },
    "plant": {
        "physics_dt_s": (_num(1e-4, 0.05), 0.004),
        "control_dt_s": (_num(1e-3, 1.0), 0.04),
        "seabed_depth_m": (_num(1.0, 1000.0), 20.0),
        "start_depth_m": (_num(0.5, 1000.0), 5.0),
        "integrator": (_choice("rk4", "euler"), "rk4"),
    },
    "reference": {
        "heading_deg": (_num(-360.0, 360.0), 0.0),
        "steps": (_optional(_steps), None),
    },
    "run": {
        "duration_s": (_num(0.0, 86400.0, lo_open=True), 100.0),
        "controller": (_controller_name, "odrc"),
        "seed": (_int(0, 2**31 - 1), 0),
    },
}


@dataclass(frozen=True)
class Scenario:
    """A validated scenario: ``sections[section][key]`` holds every value, defaults filled in.

    Use the accessors below rather than raw keys where one exists; they return SI units and
    radians.  ``source`` is the file it came from (``None`` for a dict).
    """

    name: str
    description: str
    sections: dict
    source: str | None = None

    def get(self, section: str, key: str) -> Any:
        return self.sections[section][key]

    # --- derived, SI / radians ----------------------------------------------------------
    @property
    def x0(self) -> np.ndarray:
        """Initial state [v (m/s), r (rad/s), psi_e (rad), psi_I (rad s)]."""
        s = self.sections["initial"]
        return np.array([s["sway_m_s"], math.radians(s["yaw_rate_deg_s"]),
                         math.radians(s["heading_error_deg"]), math.radians(s["heading_integral_deg_s"])])

    @property
    def Q(self) -> np.ndarray:
        return np.diag(self.sections["weights"]["Q_diag"])

    @property
    def R(self) -> float:
        return float(self.sections["weights"]["R"])

    @property
    def dof(self) -> int:
        """Degrees of freedom of the plant: ``[model] dof``, default 6 for the coefficient model
        and 3 for the printed one (which has no mass matrix, and whose reproduction of the
        paper stays planar)."""
        d = self.sections["model"]["dof"]
        if d is None:
            return 6 if self.sections["model"]["kind"] == "coefficients" else 3
        return int(d)

    def controller_options(self, controller: str) -> dict[str, Any]:
        """Keyword arguments for ``controller`` from the ``[controller]`` table: its flat keys
        when ``controller`` is ``run.controller``, then its ``[controller."NAME"]`` subtable."""
        table = self.sections.get("controller", {})
        opts = {k: v for k, v in table.items() if not isinstance(v, dict)} \
            if controller == self.sections["run"]["controller"] else {}
        opts.update(table.get(controller, {}) if isinstance(table.get(controller), dict) else {})
        return opts

    def with_overrides(self, overrides: dict[str, dict[str, Any]]) -> "Scenario":
        """A new scenario with ``{section: {key: value}}`` replaced (values in file units), revalidated."""
        raw = {sec: dict(vals) for sec, vals in self.sections.items() if sec}
        raw.update(self.sections[""])
        for sec, vals in overrides.items():
            if sec == "":
                raw.update(vals)
            else:
                raw.setdefault(sec, {}).update(vals)
        return scenario_from_dict(raw, source=self.source)


def shipped_scenarios() -> dict[str, str]:
    """Names of the scenarios shipped in ``odrc/scenarios`` with their one-line descriptions."""
    out = {}
    for entry in sorted(resources.files("odrc.scenarios").iterdir(), key=lambda p: p.name):
        if entry.name.endswith(".toml"):
            data = tomllib.loads(entry.read_text(encoding="utf-8"))
            out[entry.name[:-5]] = str(data.get("description", ""))
    return out


def scenario_from_dict(raw: dict[str, Any], source: str | None = None) -> Scenario:
    """Validate a parsed TOML document against :data:`SCHEMA` and fill in the defaults."""
    sections: dict[str, dict[str, Any]] = {}
    raw = dict(raw)
    controller_table = _controller_table(raw.pop("controller", {}))
    for sec, keys in SCHEMA.items():
        if sec == "":
            given = {k: v for k, v in raw.items() if not isinstance(v, dict)}
        else:
            given = raw.get(sec, {})
            if not isinstance(given, dict):
                raise ConfigError(f"[{sec}] = {given!r}: expected a table of keys {', '.join(keys)}")
        unknown = sorted(set(given) - set(keys))
        if unknown:
            prefix = f"{sec}." if sec else ""
            raise ConfigError(f"{prefix}{unknown[0]}: unknown key; accepted keys are {', '.join(keys)}")
        vals = {}
        for key, (check, default) in keys.items():
            full = f"{sec}.{key}" if sec else key
            vals[key] = check(full, given[key]) if key in given else default
        sections[sec] = vals
    unknown_sections = sorted(k for k, v in raw.items() if isinstance(v, dict) and k not in SCHEMA)
    if unknown_sections:
        raise ConfigError(f"[{unknown_sections[0]}]: unknown section; accepted sections are "
                          f"{', '.join(s for s in SCHEMA if s)}, controller")
    sections["controller"] = controller_table
    _cross_check(sections)
    name = sections[""]["name"] or (Path(source).stem if source else "scenario")
    return Scenario(name, sections[""]["description"], sections, source)


def _cross_check(s: dict[str, dict[str, Any]]) -> None:
    """Checks that involve more than one key."""
    m = s["model"]
    if m["dof"] == 6 and m["kind"] != "coefficients":
        raise ConfigError(f"model.dof = 6: expected model.kind = \"coefficients\" (the 6-DOF hull needs the mass "
                          f"matrix of Table 2), got {m['kind']!r}")
    w = s["wave"]
    if w["omega_max_rad_s"] <= w["omega_min_rad_s"]:
        raise ConfigError(f"wave.omega_max_rad_s = {w['omega_max_rad_s']!r}: expected a number > "
                          f"wave.omega_min_rad_s ({w['omega_min_rad_s']:g})")
    n = w["components"]
    freqs = w["frequencies_rad_s"]
    if freqs is not None:
        n = len(freqs)
        if len(set(freqs)) != n:
            raise ConfigError(f"wave.frequencies_rad_s = {freqs!r}: expected distinct frequencies")
    for key in ("gains", "phases_deg"):
        if w[key] is not None and len(w[key]) != n:
            raise ConfigError(f"wave.{key} = {w[key]!r}: expected a list of {n} numbers, one per component")
    if w["gains"] is not None and freqs is None:
        raise ConfigError("wave.gains: given without wave.frequencies_rad_s; accepted: both or neither")
    p = s["plant"]
    ratio = p["control_dt_s"] / p["physics_dt_s"]
    if abs(ratio - round(ratio)) > 1e-9 * ratio:
        raise ConfigError(f"plant.control_dt_s = {p['control_dt_s']!r}: expected a whole multiple of "
                          f"plant.physics_dt_s ({p['physics_dt_s']:g})")
    if p["start_depth_m"] >= p["seabed_depth_m"]:
        raise ConfigError(f"plant.start_depth_m = {p['start_depth_m']!r}: expected a depth above the seabed "
                          f"(< plant.seabed_depth_m = {p['seabed_depth_m']:g})")
    a = s["approx"]
    if a["horizon_s"] < 10 * a["dt_s"]:
        raise ConfigError(f"approx.horizon_s = {a['horizon_s']!r}: expected at least 10 approx.dt_s ({a['dt_s']:g})")


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a shipped scenario by name, or a TOML file by path.

    Raises
    ------
    ConfigError
        Unknown name, unreadable file, TOML syntax error, or a value the schema refuses.
    """
    text, source = _read(str(name_or_path))
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML ({exc})") from None
    return scenario_from_dict(raw, source=source)


def _read(name: str) -> tuple[str, str]:
    path = Path(name)
    if path.suffix == ".toml" or path.exists() or "/" in name:
        try:
            return path.read_text(encoding="utf-8"), str(path)
        except OSError as exc:
            raise ConfigError(f"scenario = {name!r}: cannot read the file ({exc.strerror})") from None
    shipped = resources.files("odrc.scenarios") / f"{name}.toml"
    if not shipped.is_file():
        raise ConfigError(f"scenario = {name!r}: unknown; expected a file path or one of "
                          f"{', '.join(shipped_scenarios())}")
    return shipped.read_text(encoding="utf-8"), name
