"""Turn a validated :class:`~odrc.scenario.Scenario` into the pure objects of the mathematics.

This is the one place that knows both the scenario's keys and the model, wave and design
functions; everything downstream (CLI, plant, controllers) receives built objects.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import waves, wave_kinematics
from .design import OdrcDesign, design_odrc, observer_poles
from .errors import ConfigError
from .model import HULL_MASS_KG, RHO_SEAWATER_KG_M3, SwayYawModel, coefficient_model, printed_model
from .scenario import Scenario


#: Components whose gain is below this fraction of the largest are dropped (spectrum tails).
MIN_RELATIVE_GAIN = 1e-3


@dataclass(frozen=True)
class Sea:
    """The discretised sea of a scenario.

    Attributes
    ----------
    omega : (N,) wave frequencies (rad/s)
    design_frequencies : (N,) frequencies the exosystem uses (rad/s): omega itself when the
        scenario's encounter is "none", else |omega_e| at u0 and the nominal encounter angle
        (each component's own, chi_i - psi, in a short-crested sea)
    gains : (N,) contribution of each unit oscillator to d (units of d)
    phases : (N,) initial phases eps_i (rad)
    direction_rad : propagation direction (world, rad); the mean direction theta0 of a
        short-crested sea
    encounter : "none" | "fixed" | "follow"
    amplitude_scale : amplitude a of the unit oscillators, w(0) = a [cos eps_i, -omega_i sin eps_i]
        (the scenario's ``initial.wave_state_scale``): the plant's sea is d = a sum gain_i cos theta_i,
        so the design's H stays as given while the sea itself is scaled
    amplitudes : (N,) elevation amplitudes of the components (m), from the spectrum; empty for a
        sea given by its gains alone (the paper's)
    load : the plant's load mode, "disturbance" (d from the gains) or "strip" (strip theory
        from the amplitudes; the gains are then the design's nominal model of the load)
    strips : strips of the strip-theory load
    directions_rad : (N,) propagation direction chi_i of each component (world, rad); default
        (None) ``direction_rad`` for every component, the long-crested sea
    spreading : the scenario's ``wave.spreading``, "none" (long-crested) or "cos-power"
    """

    omega: np.ndarray
    design_frequencies: np.ndarray
    gains: np.ndarray
    phases: np.ndarray
    direction_rad: float
    encounter: str
    amplitude_scale: float = 1.0
    amplitudes: np.ndarray = field(default_factory=lambda: np.zeros(0))
    load: str = "disturbance"
    strips: int = 20
    directions_rad: np.ndarray | None = None
    spreading: str = "none"

    def __post_init__(self) -> None:
        if self.directions_rad is None:
            object.__setattr__(self, "directions_rad", np.full(self.omega.size, float(self.direction_rad)))
        else:
            chi = np.asarray(self.directions_rad, dtype=float)
            if chi.shape != self.omega.shape:
                raise ConfigError(f"sea directions: expected shape {self.omega.shape} like the frequencies, "
                                  f"got {chi.shape}")
            object.__setattr__(self, "directions_rad", chi)

    @property
    def long_crested(self) -> bool:
        """Every component travels along ``direction_rad`` (``spreading`` "none")."""
        return self.spreading == "none"

    def encounter_angles(self, heading_rad: float) -> np.ndarray | float:
        """beta = chi - psi (rad) of the components at heading psi: one float for a long-crested
        sea (the angle of every component, computed as before spreading existed), else (N,)."""
        if self.long_crested:
            return self.direction_rad - heading_rad
        return self.directions_rad - heading_rad

    @property
    def n(self) -> int:
        return int(self.omega.size)


def build_model(sc: Scenario) -> SwayYawModel:
    """The sway-yaw model the scenario names, with its reading and nonlinearity scale."""
    m = sc.sections["model"]
    if m["kind"] == "printed":
        model = printed_model(m["reading"])
    else:
        hull = {} if m["yaw_inertia_kg_m2"] is None else {"yaw_inertia_kg_m2": m["yaw_inertia_kg_m2"]}
        model = coefficient_model(m["speed_m_s"], reading=m["reading"], **hull)
    return model if m["nonlinear_scale"] == 1.0 else model.scaled_nonlinearity(m["nonlinear_scale"])


def nominal_heading_rad(sc: Scenario) -> float:
    """The heading the scenario starts on: the reference at t = 0 minus the initial error."""
    ref = sc.sections["reference"]
    psi_ref = math.radians(ref["steps"][0][1] if ref["steps"] and ref["steps"][0][0] == 0.0 else ref["heading_deg"])
    return psi_ref - math.radians(sc.sections["initial"]["heading_error_deg"])


def build_sea(sc: Scenario, seed: int | None = None) -> Sea:
    """Components of eq. (11) and the exosystem frequencies and gains of (13)-(15).

    ``seed`` replaces the scenario's ``wave.seed`` (random phases) when given; phases the
    scenario states explicitly are kept.

    ``wave.spreading = "cos-power"``: a short-crested sea, one direction per frequency
    component (:func:`odrc.waves.cos_power_directions`, DNV-RP-C205 sec. 3.5.8), assigned in
    a random order drawn from the wave seed's generator after the phases (so a seed's phases
    are those of the long-crested sea).  The design frequencies and the Froude-Krylov gains
    then use each component's own encounter angle chi_i - psi.
    """
    w = dict(sc.sections["wave"])
    if seed is not None:
        w["seed"] = seed
    scale = sc.sections["initial"]["wave_state_scale"]
    speed = sc.sections["model"]["speed_m_s"]
    water_depth = sc.sections["plant"]["seabed_depth_m"]
    direction = math.radians(w["direction_deg"])
    spreading = w["spreading"]
    empty = np.zeros(0)
    if w["spectrum"] == "none" or (w["significant_height_m"] == 0.0 and w["gains"] is None):
        return Sea(empty, empty, empty, empty, direction, w["encounter"], scale, spreading=spreading)
    rng = np.random.default_rng(w["seed"])      # phases first, then the directions' order
    if w["frequencies_rad_s"] is not None:
        omega = np.asarray(w["frequencies_rad_s"], float)
        d_omega = np.gradient(omega) if omega.size > 1 else np.array([w["omega_max_rad_s"] - w["omega_min_rad_s"]])
        spec = waves.pierson_moskowitz if w["spectrum"] == "pm" else \
            (lambda om, hs: waves.jonswap(om, hs, gamma=w["gamma"]))
        amplitude = np.sqrt(2.0 * spec(omega, w["significant_height_m"]) * np.abs(d_omega))
        phases = rng.uniform(0.0, 2 * np.pi, omega.size)
    else:
        comps = waves.discretise_spectrum(None, w["omega_min_rad_s"], w["omega_max_rad_s"], w["components"],
                                          rng, significant_height_m=w["significant_height_m"],
                                          kind=w["spectrum"], gamma=w["gamma"])
        omega, amplitude, phases = comps.omega, comps.amplitude_m, comps.phase_rad
    if w["phases_deg"] is not None:
        phases = np.radians(w["phases_deg"])
    if spreading == "none":
        directions = np.full(omega.size, direction)
        beta = direction - nominal_heading_rad(sc)              # one angle: the long-crested sea as before
    else:
        directions = waves.cos_power_directions(omega.size, direction, w["spreading_exponent"], rng)
        beta = directions - nominal_heading_rad(sc)
    if w["encounter"] == "none":
        design_freq = omega
    else:
        # finite depth: the wave numbers of the seabed depth the plant uses
        k = wave_kinematics.wave_number(omega, water_depth)
        design_freq = np.abs(wave_kinematics.encounter_frequency(omega, k, speed, beta))
    if w["gains"] is not None:
        gains = np.asarray(w["gains"], float)
    elif w["load"] in ("froude-krylov", "strip"):
        # The beam component of the load at the nominal heading and load_depth_m, in water of
        # the seabed's depth.  "froude-krylov": the plant's d; "strip": the design's nominal
        # model of the load, while the plant computes it by strip theory at the live pose.
        gains = waves.froude_krylov_gains(omega, amplitude, w["load_depth_m"], HULL_MASS_KG / RHO_SEAWATER_KG_M3,
                                          encounter_angle_rad=beta,
                                          water_depth_m=water_depth)
        if spreading != "none":
            # the athwartships force of a component from the other side of the heading points the
            # other way: |sin beta| of the long-crested gain, with the sign of sin beta per component
            gains = gains * np.where(np.sin(beta) < 0.0, -1.0, 1.0)
    else:
        gains = amplitude
    # Components in the spectrum's far tail carry nothing and make the exosystem unobservable.
    # (|gain|: a spread sea's components from the other side of the heading have negative gains)
    keep = np.abs(gains) > MIN_RELATIVE_GAIN * np.max(np.abs(gains)) if gains.size else gains.astype(bool)
    if w["gains"] is not None:
        keep[:] = True
    amplitudes = np.zeros(0) if w["gains"] is not None else np.asarray(amplitude, float)[keep]
    return Sea(omega[keep], design_freq[keep], gains[keep], np.asarray(phases, float)[keep], direction,
               w["encounter"], scale, amplitudes, "strip" if w["load"] == "strip" else "disturbance",
               w["strips"], directions[keep], spreading)


def strip_disturbance_model(sc: Scenario, model: SwayYawModel, sea: Sea) -> tuple[np.ndarray, np.ndarray]:
    """H (2, 2N) and D (4, 2) of the design's disturbance d = [Y, N] = H w for load = "strip".

    The plant's strip theory linearised about the nominal run (heading of
    :func:`nominal_heading_rad`, surge u0, the start depth, level hull, no rates;
    :func:`odrc.strip_theory.nominal_load_gains`) gives per component Y_i = Yc_i cos theta_i
    + Ys_i sin theta_i and N_i likewise.  With the exosystem state w = [cos theta_i,
    -omega_e,i sin theta_i] (13)-(15) (omega_e,i = omega_i - k_i u0 cos beta_i, signed, the rate of
    theta_i; beta_i = chi_i - psi, one angle for a long-crested sea), H = [[Yc, -Ys / omega_e], [Nc, -Ns / omega_e]], and the load enters (v', r') as
    T^-1 [Y, N] like in the plant: D = [T^-1; 0], so E = D H replaces the paper's D H of (7).

    With six degrees of freedom the plant's Table 2 forces act on the sway velocity relative
    to the waves' orbital velocity (:mod:`odrc.six_dof`), so the waves also force sway and yaw
    through the linear terms, -A1(u0) [v_orb; 0] = -T A[:2, 0] v_orb
    (``relative_sway`` of :func:`odrc.strip_theory.nominal_load_gains`): part of the load the
    exosystem models.
    """
    from .hull_geometry import neutral_spheroid
    from .strip_theory import nominal_load_gains, strip_parameters

    if model.T is None:
        raise ConfigError(f"model: load = 'strip' needs a model with its inertia matrix T ({model.name})")
    depth = sc.sections["plant"]["seabed_depth_m"]
    speed = sc.sections["model"]["speed_m_s"]
    heading = nominal_heading_rad(sc)
    # the plant's block (odrc.plant.kernel.parameters): the hull's spheroid, the CG on its axis
    ca, cv, relative = 1.0, None, None
    if sc.dof == 6:
        # the 6-DOF plant's diffraction mass is the hull's added mass (odrc.plant.kernel.parameters)
        from .six_dof import diffraction_coefficients, six_dof_params
        ca, cv = diffraction_coefficients(six_dof_params(speed_m_s=speed))
        # A1(u0) = T A[:2, :2]: its first column, the forces per unit relative sway
        relative = tuple(float(x) for x in np.asarray(model.T) @ np.asarray(model.A)[:2, 0])
    # per-component directions chi_i (short-crested); the one float of a long-crested sea as before
    chi = sea.direction_rad if sea.long_crested else sea.directions_rad
    block = strip_parameters(neutral_spheroid(), sea.amplitudes, sea.omega, sea.phases, chi,
                             depth, n_strips=sea.strips, z_axis_m=0.0, added_mass_coefficient=ca,
                             vertical_added_mass_coefficient=cv)
    Yc, Ys, Nc, Ns = nominal_load_gains(block, heading, speed, sc.sections["plant"]["start_depth_m"],
                                        relative_sway=relative)
    k = wave_kinematics.wave_number(sea.omega, depth)
    we = wave_kinematics.encounter_frequency(sea.omega, k, speed, sea.encounter_angles(heading))
    if np.any(np.abs(we) < 1e-9):
        raise ConfigError("wave: a component is seen at encounter frequency 0 on the nominal run; "
                          "the exosystem cannot represent it (change direction_deg or the frequencies)")
    H = np.block([[Yc, -Ys / we], [Nc, -Ns / we]])
    D = np.zeros((4, 2))
    D[:2] = np.linalg.inv(model.T)
    return H, D


def build_design(sc: Scenario, model: SwayYawModel | None = None, sea: Sea | None = None) -> OdrcDesign:
    """P, P_bar, K, Kw and L for the scenario (eqs (20), (21), (28)).

    Load "disturbance" (and "froude-krylov"): the paper's scalar d = H w through the model's D.
    Load "strip": d = [Y, N] of :func:`strip_disturbance_model`, E = D H with D = [T^-1; 0].
    """
    model = build_model(sc) if model is None else model
    sea = build_sea(sc) if sea is None else sea
    F, H = waves.exosystem(sea.design_frequencies, sea.gains)
    D = None
    if sea.load == "strip" and sea.n:
        H, D = strip_disturbance_model(sc, model, sea)
    obs = sc.sections["observer"]
    poles = observer_poles(sea.design_frequencies, obs["damping"], obs["speedup"]) if sea.n else None
    return design_odrc(model, sc.Q, sc.R, F, H, poles, D)


def initial_wave_state(sc: Scenario, sea: Sea | None = None) -> np.ndarray:
    """w(0) = a [cos eps_i, -omega_i sin eps_i] (oscillators of amplitude a, see :class:`Sea`)."""
    sea = build_sea(sc) if sea is None else sea
    return sea.amplitude_scale * waves.exosystem_state(0.0, sea.design_frequencies, sea.phases)


def run_seeds(seed: int | None) -> dict[str, int | None]:
    """Seeds of the random parts of a run derived from one run seed (None: the scenario's own)."""
    if seed is None:
        return {"wave": None, "current": None, "sensors": None}
    return {"wave": seed, "current": seed + 1, "sensors": seed + 2}


def build_plant_config(sc: Scenario, seed: int | None = None, sea: Sea | None = None):
    """The :class:`odrc.plant.PlantConfig` of a scenario (imports the plant, hence MuJoCo)."""
    from .current import CurrentConfig
    from .plant import PlantConfig, WaveConfig

    seeds = run_seeds(seed)
    sea = build_sea(sc, seeds["wave"]) if sea is None else sea
    c, r, p, ini = (sc.sections[k] for k in ("current", "rudder", "plant", "initial"))
    current = CurrentConfig(speed_m_s=c["speed_m_s"], direction_rad=math.radians(c["direction_deg"]),
                            speed_std_m_s=c["variation_std_m_s"], direction_std_rad=math.radians(c["direction_std_deg"]),
                            time_constant_s=c["variation_time_constant_s"],
                            seed=c["seed"] if seeds["current"] is None else seeds["current"])
    wave = WaveConfig(frequencies_rad_s=tuple(sea.omega), gains=tuple(sea.amplitude_scale * sea.gains),
                      phases_rad=tuple(sea.phases), direction_rad=sea.direction_rad, encounter=sea.encounter,
                      amplitudes_m=tuple(sea.amplitude_scale * sea.amplitudes), load=sea.load,
                      strips=sea.strips,
                      # long-crested: () so the config stays that of a sea without spreading
                      directions_rad=() if sea.long_crested else tuple(sea.directions_rad),
                      ramp_s=sc.sections["wave"]["ramp_s"])
    return PlantConfig(model=build_model(sc), physics_dt_s=p["physics_dt_s"], integrator=p["integrator"],
                       wave=wave, current=current, rudder_limit_rad=math.radians(r["limit_deg"]),
                       rudder_rate_rad_s=math.radians(r["rate_deg_s"]), seabed_depth_m=p["seabed_depth_m"],
                       start_depth_m=p["start_depth_m"], psi0_rad=nominal_heading_rad(sc),
                       v0_m_s=ini["sway_m_s"], r0_rad_s=math.radians(ini["yaw_rate_deg_s"]), dof=sc.dof)


def exosystem_state_of(plant, sea: Sea):
    """The true w of the design's exosystem, from the plant's unit oscillators (for the oracle)."""
    scale = sea.amplitude_scale
    if scale == 1.0:
        return plant.wave_state
    return lambda: scale * plant.wave_state()
