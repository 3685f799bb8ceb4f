"""Configuration of the MuJoCo plant: :class:`WaveConfig` and :class:`PlantConfig`.

All angles in radians, all headings and directions NED (from north, positive towards east,
i.e. clockwise seen from above).  Every field is checked on construction; a bad value raises
:class:`odrc.errors.ConfigError` with one line naming the field, the value and the range.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from ..current import CurrentConfig
from ..errors import ConfigError, check_range
from ..model import SwayYawModel

Encounter = Literal["none", "fixed", "follow"]
ENCOUNTERS: tuple[str, ...] = ("none", "fixed", "follow")
Integrator = Literal["rk4", "euler"]
INTEGRATORS: tuple[str, ...] = ("rk4", "euler")
Callback = Literal["auto", "python", "compiled"]
CALLBACKS: tuple[str, ...] = ("auto", "python", "compiled")
Load = Literal["disturbance", "strip"]
LOADS: tuple[str, ...] = ("disturbance", "strip")
DOFS: tuple[int, ...] = (3, 6)
#: Ramp-in time of a strip-theory sea (s), about three peak periods of the shipped seas
#: (WaveConfig.ramp_s)
DEFAULT_STRIP_RAMP_S = 30.0
#: the planar plant's (dof 3) prescribed heave, roll and pitch: field -> default
PLANAR_DEFAULTS = {"roll_period_s": 6.0, "pitch_period_s": 8.0, "roll_pitch_damping_ratio": 0.7,
                   "heave_time_constant_s": 3.0}


def _float_tuple(name: str, values, low=None, high=None, low_open=False) -> tuple[float, ...]:
    if values is None:
        return ()
    try:
        arr = np.atleast_1d(np.asarray(values, dtype=float))
    except (TypeError, ValueError):
        raise ConfigError(f"{name} = {values!r}: expected a sequence of numbers") from None
    if arr.ndim != 1:
        raise ConfigError(f"{name}: expected a 1-D sequence, got shape {arr.shape}")
    return tuple(check_range(f"{name}[{i}]", float(x), low, high, low_open=low_open) for i, x in enumerate(arr))


@dataclass(frozen=True)
class WaveConfig:
    """The sea: wave disturbance d(t) = sum_i gain_i cos(theta_i), theta_i' = omega_e,i (eq. (11)),
    or strip-theory wave loads (``load = "strip"``) from the elevation amplitudes.

    Wave numbers are those of finite depth, omega^2 = g k tanh(k h) with h =
    ``PlantConfig.seabed_depth_m`` (:func:`odrc.wave_kinematics.wave_number`).

    Attributes
    ----------
    frequencies_rad_s : sequence of float
        omega_i (rad/s, > 0): the *wave* (intrinsic) frequencies for ``encounter`` "fixed" and
        "follow", the frequencies used as they are for "none".  Empty = calm water.
    gains : sequence of float
        Contribution of each unit oscillator to d, in the units of d (N for the coefficient
        model, the paper's own unit for the printed one).  Same length as the frequencies.
    phases_rad : sequence of float
        eps_i = theta_i(0) (rad); empty = all zero.
    direction_rad : float
        Direction the waves propagate to (rad, NED); for a short-crested sea
        (``directions_rad`` given) their mean direction.
    encounter : {"none", "fixed", "follow"}
        "none": omega_e,i = omega_i (the printed paper model gives frequencies that are
        already encounter frequencies).  "fixed": omega_e,i = omega_i - k_i U cos(beta)
        with U = PlantConfig speed and beta = ``fixed_encounter_angle_rad``
        (:func:`odrc.wave_kinematics.encounter_frequency`).  "follow": omega_e,i = omega_i -
        k_i (V . e), V the hull's horizontal velocity relative to the water (waves ride on a
        uniform current) and e the propagation direction: U cos(beta) with the actual
        heading and speed, integrated with the hull state.  k_i: finite depth (above).
    fixed_encounter_angle_rad : float or None
        beta = wave direction - heading for "fixed", one angle for every component; None =
        chi_i - ``psi0_rad`` per component, chi_i of :attr:`component_directions_rad`.
    amplitudes_m : sequence of float
        Elevation amplitude a_i of each component (m, >= 0): eta = sum a_i cos(theta_i) at the
        hull's centre.  Empty allowed (a gain-only sea such as the paper's); needed by
        ``load = "strip"``.
    load : {"disturbance", "strip"}
        "disturbance": d(t) above enters sway and yaw through D (eq. (7)).  "strip": the
        strip-theory load of :mod:`odrc.strip_theory` on the hull at its live pose and
        heading, [v', r'] += T^-1 [Y, N]; needs encounter "follow", ``amplitudes_m`` and a
        model with T (the coefficient model).  The gains are then unused by the plant.
    strips : int
        Number of strips of load "strip", [1, 1000].
    directions_rad : sequence of float
        chi_i, the direction each component propagates to (rad, NED, range like
        ``direction_rad``): a short-crested (directionally spread) sea, e.g. from
        :func:`odrc.waves.cos_power_directions`.  Empty (default) = every component travels
        along ``direction_rad``, the long-crested sea.  See :attr:`component_directions_rad`.
    ramp_s : float or None
        Load "strip": the sea is brought in over the first ``ramp_s`` seconds, [0, 1e4]
        (:func:`odrc.strip_theory.strip_parameters`); None = :data:`DEFAULT_STRIP_RAMP_S` for
        load "strip", 0 otherwise.  Only load "strip" has a ramp (the paper's d(t) starts in
        full, as printed).  See :attr:`effective_ramp_s`.
    """

    frequencies_rad_s: tuple[float, ...] = ()
    gains: tuple[float, ...] = ()
    phases_rad: tuple[float, ...] = ()
    direction_rad: float = 0.0
    encounter: Encounter = "none"
    fixed_encounter_angle_rad: float | None = None
    amplitudes_m: tuple[float, ...] = ()
    load: Load = "disturbance"
    strips: int = 20
    directions_rad: tuple[float, ...] = ()
    ramp_s: float | None = None

    def __post_init__(self) -> None:
        w = _float_tuple("wave.frequencies_rad_s", self.frequencies_rad_s, 0.0, 100.0, low_open=True)
        g = _float_tuple("wave.gains", self.gains, -1e12, 1e12)
        p = _float_tuple("wave.phases_rad", self.phases_rad, -1e3, 1e3)
        if len(g) != len(w):
            raise ConfigError(f"wave.gains: expected {len(w)} values like wave.frequencies_rad_s, got {len(g)}")
        if not p:
            p = (0.0,) * len(w)
        if len(p) != len(w):
            raise ConfigError(f"wave.phases_rad: expected {len(w)} values like wave.frequencies_rad_s (or none), got {len(p)}")
        object.__setattr__(self, "frequencies_rad_s", w)
        object.__setattr__(self, "gains", g)
        object.__setattr__(self, "phases_rad", p)
        object.__setattr__(self, "direction_rad", check_range("wave.direction_rad", self.direction_rad, -100.0, 100.0))
        if self.encounter not in ENCOUNTERS:
            raise ConfigError(f"wave.encounter = {self.encounter!r}: expected one of {', '.join(ENCOUNTERS)}")
        amp = _float_tuple("wave.amplitudes_m", self.amplitudes_m, 0.0, 1e3)
        if amp and len(amp) != len(w):
            raise ConfigError(f"wave.amplitudes_m: expected {len(w)} values like wave.frequencies_rad_s (or none), "
                              f"got {len(amp)}")
        object.__setattr__(self, "amplitudes_m", amp)
        if self.load not in LOADS:
            raise ConfigError(f"wave.load = {self.load!r}: expected one of {', '.join(LOADS)}")
        if isinstance(self.strips, bool) or not isinstance(self.strips, (int, np.integer)) \
                or not 1 <= self.strips <= 1000:
            raise ConfigError(f"wave.strips = {self.strips!r}: expected an integer in [1, 1000]")
        object.__setattr__(self, "strips", int(self.strips))
        if self.load == "strip":
            if self.encounter != "follow":
                raise ConfigError(f"wave.encounter = {self.encounter!r}: load \"strip\" needs \"follow\" "
                                  "(the loads are those of the live heading and speed)")
            if len(amp) != len(w):
                raise ConfigError(f"wave.amplitudes_m: load \"strip\" needs {len(w)} amplitudes, got {len(amp)}")
        if self.fixed_encounter_angle_rad is not None:
            object.__setattr__(self, "fixed_encounter_angle_rad",
                               check_range("wave.fixed_encounter_angle_rad", self.fixed_encounter_angle_rad, -100.0, 100.0))
        chi = _float_tuple("wave.directions_rad", self.directions_rad, -100.0, 100.0)
        if chi and len(chi) != len(w):
            raise ConfigError(f"wave.directions_rad: expected {len(w)} values like wave.frequencies_rad_s (or none), "
                              f"got {len(chi)}")
        object.__setattr__(self, "directions_rad", chi)
        if self.ramp_s is not None:
            object.__setattr__(self, "ramp_s", check_range("wave.ramp_s", self.ramp_s, 0.0, 1e4))
            if self.ramp_s > 0.0 and self.load != "strip":
                raise ConfigError(f"wave.ramp_s = {self.ramp_s!r}: only load \"strip\" has a ramp; expected 0 or none "
                                  f"with load {self.load!r}")

    @property
    def n(self) -> int:
        """Number of components."""
        return len(self.frequencies_rad_s)

    @property
    def effective_ramp_s(self) -> float:
        """The ramp-in time the plant uses (s): ``ramp_s``, or its default for the load mode."""
        if self.ramp_s is not None:
            return float(self.ramp_s)
        return DEFAULT_STRIP_RAMP_S if self.load == "strip" else 0.0

    @property
    def component_directions_rad(self) -> np.ndarray:
        """chi_i (rad, NED), shape (N,): ``directions_rad``, or ``direction_rad`` for every
        component when it is empty (the long-crested sea)."""
        if self.directions_rad:
            return np.array(self.directions_rad, dtype=float)
        return np.full(self.n, self.direction_rad, dtype=float)


@dataclass(frozen=True)
class PlantConfig:
    """Everything the MuJoCo plant needs for one run.

    Attributes
    ----------
    model : SwayYawModel
        Sway-yaw dynamics imposed on the hull (odrc.model.printed_model() or coefficient_model()).
    speed_m_s : float or None
        Surge speed u0 relative to the water that the speed hold keeps (m/s); None = the
        model's ``speed_m_s``.  Must equal the model's speed (its matrices are linearised there).
    physics_dt_s : float
        MuJoCo timestep (s), (0, 0.05]; 0.004 s = 250 Hz, PX4's IMU rate.  Written into
        ``model.opt.timestep``; everything else reads it back from there.
    integrator : {"rk4", "euler"}
        MuJoCo integrator.  RK4 (default) meets the 1e-3 validation; semi-implicit Euler does
        not for the wave cases (see odrc.plant docs).
    wave : WaveConfig
    current : odrc.current.CurrentConfig
    rudder_limit_rad : float
        Servo angle limit (rad), (0, pi/2); default 35 deg.
    rudder_rate_rad_s : float
        Servo rate limit (rad/s), (0, 20]; default 15 deg/s.
    seabed_depth_m : float
        Depth of the seabed plane below the surface (m), (1, 1e4].
    start_depth_m : float
        Initial depth of the hull origin (m), [0, seabed_depth_m].
    psi0_rad, v0_m_s, r0_rad_s : float
        Initial NED heading (rad), sway relative to the water (m/s, + starboard) and yaw rate
        (rad/s, + starboard).
    speed_time_constant_s : float
        Time constant of the surge speed hold (s): dof 3, the first-order hold; dof 6, the
        thrust law's (:func:`odrc.six_dof.thrust_law`).
    dof : {3, 6}
        3 (default): the planar plant, sway and yaw from the model (6)-(7), surge held at u0,
        heave, roll and pitch prescribed by the four planar-only fields below.  6: the
        six-degree-of-freedom hull of :mod:`odrc.six_dof` (thrust law holding u0, Table 2 at
        the actual speed, heave-pitch mirror, Lamb's added mass, restoring from the weight and
        the buoyancy at the MJCF site "buoyancy", BG above the CG); needs the coefficient
        model; ``speed_m_s`` may then differ from the model's (0: the hull at rest).  The
        planar-only fields must be left unset (None) with dof 6.
    depth_hold : bool
        dof 6: the stern planes hold ``start_depth_m`` (:func:`odrc.six_dof.stern_plane_angle`,
        the plant's depth autopilot, as the thrust law is its speed controller; no authority
        at rest); False: planes at zero, the hull drifts in depth and pitch in a seaway.
    roll_period_s, pitch_period_s : float or None
        dof 3 only (default 6 s, 8 s): natural periods of the prescribed roll and pitch
        restoring (s); equivalent BG = (2 pi / T)^2 I / W.
    roll_pitch_damping_ratio : float or None
        dof 3 only (default 0.7): damping ratio of roll and pitch, (0, 2].
    heave_time_constant_s : float or None
        dof 3 only (default 3 s): time constant of the linear heave damping (s).
    net_buoyancy_n : float
        Buoyancy minus weight (N); 0 = neutrally buoyant, < 0 sinks.
    callback : {"auto", "python", "compiled"}
        Implementation of the hydrodynamics callback, one kernel (odrc.plant.kernel): "python"
        = run as Python (odrc.plant.hydro); "compiled" = odrc.plant.fastpath (numba, several times
        faster; the plant raises if numba is missing); "auto" = compiled when numba is
        importable, else python (with a one-line warning when numba is there but the compiled
        callback cannot be set up).
    """

    model: SwayYawModel
    speed_m_s: float | None = None
    physics_dt_s: float = 0.004
    integrator: Integrator = "rk4"
    wave: WaveConfig = field(default_factory=WaveConfig)
    current: CurrentConfig = field(default_factory=CurrentConfig)
    rudder_limit_rad: float = math.radians(35.0)
    rudder_rate_rad_s: float = math.radians(15.0)
    seabed_depth_m: float = 20.0
    start_depth_m: float = 5.0
    psi0_rad: float = 0.0
    v0_m_s: float = 0.0
    r0_rad_s: float = 0.0
    speed_time_constant_s: float = 2.0
    roll_period_s: float | None = None
    pitch_period_s: float | None = None
    roll_pitch_damping_ratio: float | None = None
    heave_time_constant_s: float | None = None
    net_buoyancy_n: float = 0.0
    callback: Callback = "auto"
    dof: int = 3
    depth_hold: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.model, SwayYawModel):
            raise ConfigError(f"model = {type(self.model).__name__}: expected an odrc.model.SwayYawModel")
        if isinstance(self.dof, bool) or self.dof not in DOFS:
            raise ConfigError(f"dof = {self.dof!r}: expected one of {', '.join(map(str, DOFS))}")
        six = self.dof == 6
        object.__setattr__(self, "dof", int(self.dof))
        if not isinstance(self.depth_hold, (bool, np.bool_)):
            raise ConfigError(f"depth_hold = {self.depth_hold!r}: expected true or false")
        speed = self.model.speed_m_s if self.speed_m_s is None else self.speed_m_s
        speed = check_range("speed_m_s", speed, 0.0, 20.0, low_open=not six)
        if six and self.model.T is None:
            raise ConfigError(f"dof = 6: needs a model with its mass matrix T (the coefficient model), "
                              f"not {self.model.name!r}")
        if not six and abs(speed - self.model.speed_m_s) > 1e-9:
            raise ConfigError(f"speed_m_s = {self.speed_m_s!r}: expected the model's speed "
                              f"{self.model.speed_m_s:g} (its matrices are linearised there)")
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731
        set_("speed_m_s", speed)
        set_("physics_dt_s", check_range("physics_dt_s", self.physics_dt_s, 0.0, 0.05, low_open=True))
        if self.integrator not in INTEGRATORS:
            raise ConfigError(f"integrator = {self.integrator!r}: expected one of {', '.join(INTEGRATORS)}")
        if not isinstance(self.wave, WaveConfig):
            raise ConfigError(f"wave = {type(self.wave).__name__}: expected an odrc.plant.WaveConfig")
        if not isinstance(self.current, CurrentConfig):
            raise ConfigError(f"current = {type(self.current).__name__}: expected an odrc.current.CurrentConfig")
        set_("rudder_limit_rad", check_range("rudder_limit_rad", self.rudder_limit_rad, 0.0, math.pi / 2,
                                             low_open=True, high_open=True))
        set_("rudder_rate_rad_s", check_range("rudder_rate_rad_s", self.rudder_rate_rad_s, 0.0, 20.0, low_open=True))
        set_("seabed_depth_m", check_range("seabed_depth_m", self.seabed_depth_m, 1.0, 1e4, low_open=True))
        set_("start_depth_m", check_range("start_depth_m", self.start_depth_m, 0.0, self.seabed_depth_m))
        set_("psi0_rad", check_range("psi0_rad", self.psi0_rad, -100.0, 100.0))
        set_("v0_m_s", check_range("v0_m_s", self.v0_m_s, -10.0, 10.0))
        set_("r0_rad_s", check_range("r0_rad_s", self.r0_rad_s, -5.0, 5.0))
        set_("speed_time_constant_s", check_range("speed_time_constant_s", self.speed_time_constant_s,
                                                  0.0, 1e4, low_open=True))
        for k, default in PLANAR_DEFAULTS.items():
            value = getattr(self, k)
            if six:
                if value is not None:
                    raise ConfigError(f"{k} = {value!r}: not used with dof = 6 (roll and pitch restoring come "
                                      "from BG in mjcf/auv.xml, heave from the hull's hydrodynamics); leave it unset")
                continue
            high = 2.0 if k == "roll_pitch_damping_ratio" else 1e4
            set_(k, check_range(k, default if value is None else value, 0.0, high, low_open=True))
        set_("net_buoyancy_n", check_range("net_buoyancy_n", self.net_buoyancy_n, -1e6, 1e6))
        if self.wave.load == "strip" and self.model.T is None:
            raise ConfigError(f"wave.load = 'strip': needs a model with its mass matrix T (the coefficient "
                              f"model), not {self.model.name!r}")
        if self.callback not in CALLBACKS:
            raise ConfigError(f"callback = {self.callback!r}: expected one of {', '.join(CALLBACKS)}")

    @property
    def fixed_encounter_angle_rad(self) -> float:
        """beta used by encounter "fixed" (rad): the explicit angle, else that of the mean
        direction, ``direction_rad - psi0_rad`` (see :meth:`encounter_frequencies` for a
        short-crested sea)."""
        a = self.wave.fixed_encounter_angle_rad
        return self.wave.direction_rad - self.psi0_rad if a is None else a

    def encounter_frequencies(self) -> np.ndarray:
        """omega_e,i = omega_i - k_i U cos(beta_i) (rad/s) for "none" (omega_i) and "fixed"; for
        "follow", the values at u0 and psi0.  k_i: finite depth, h = ``seabed_depth_m``.

        beta_i = ``wave.fixed_encounter_angle_rad`` when given (one angle for every component),
        else chi_i - psi0 with chi_i = ``wave.component_directions_rad`` (per component in a
        short-crested sea; ``direction_rad - psi0`` for all in a long-crested one)."""
        from ..wave_kinematics import encounter_frequency, wave_number

        w = np.array(self.wave.frequencies_rad_s, dtype=float)
        if self.wave.encounter == "none":
            return w
        if self.wave.fixed_encounter_angle_rad is None and self.wave.directions_rad:
            beta = self.wave.component_directions_rad - self.psi0_rad
        else:
            beta = self.fixed_encounter_angle_rad
        return encounter_frequency(w, wave_number(w, self.seabed_depth_m), self.speed_m_s, beta)
