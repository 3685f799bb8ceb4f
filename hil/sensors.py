"""Sensor synthesis: from the plant's MuJoCo sensors to what PX4's HIL_SENSOR / HIL_GPS carry.

Inputs are the raw MuJoCo sensor arrays of :class:`odrc.plant.Measurement` (gyro, accel in
body FLU; framequat of FLU in NWU; framepos and framelinvel in NWU), converted to FRD / NED
at this boundary by :mod:`hil.frames`.  Outputs (PX4 units, ``SimulatorMavlink.cpp``
``handle_message_hil_sensor``):

=========== ========= ============================================================
quantity    unit      model
=========== ========= ============================================================
gyro        rad/s     omega_FRD + b_g + n_g
accel       m/s^2     specific force f_FRD (about -9.81 on z at rest) + b_a + n_a
mag         gauss     R_nb^T B_NED + b_m + n_m, B_NED from :data:`EARTH_FIELD`
abs_press.  hPa       "height" (default): ISA air pressure at altitude -depth + n_p;
                      "water": p_atm + rho g depth (hydrostatics) + n_p
temperature degC      :data:`WATER`.temperature_c
GPS pos.    degE7, mm flat-earth offset of the NED position from :class:`GeoOrigin` + n_pos
GPS vel.    cm/s NED  V_NED + n_vel (over ground)
=========== ========= ============================================================

b are constant biases drawn once from N(0, bias_std) at construction, n white noise
N(0, std) drawn at each sample; one ``numpy.random.default_rng(seed)`` in a fixed order, so
a run is repeatable from its seed.  Rates: the IMU every physics step, the magnetometer,
barometer and GPS at 100, 50 and 5 Hz by default (those of PX4-SITL_gazebo-classic), each
on the first step at or after each multiple of its period (:func:`due_steps`) and flagged in
``fields_updated`` only on the steps it updated.

Barometer.  A firmware's barometer converts pressure to altitude with the standard
atmosphere: the true water pressure at 5 m (1516 hPa) reads as about -3.5 km, and 1 m of
depth as ~840 m (PX4, measured).  ``baro = "height"`` (the default) sends the pressure the
ISA atmosphere has at altitude -depth (:func:`isa_pressure_hpa`), so the firmware's baro
altitude is exactly the hull's height (-depth, m; the noise ``baro_std`` is in hPa, and
1 hPa is about 8.3 m of height near sea level), a depth sensor in the units a firmware
expects; ``pressure_alt`` carries -depth.  ``"water"`` keeps the physical
hydrostatic pressure (for a peer that reads depth from pressure, like a real AUV).

Magnetic field model.  :data:`EARTH_FIELD` is the World Magnetic Model WMM2025 (NOAA NCEI /
BGS, main field, coefficients ``WMM_2025.COF``) evaluated at the default origin, 36.80 N,
121.90 W (Monterey Bay), sea level, decimal year 2026.0, and held constant for the run
(a run covers a few kilometres and minutes):

    B_NED = (22 656.2, 5 072.4, 40 798.8) nT, declination +12.62 deg, inclination 60.36 deg,
    total intensity 46 942 nT.

PX4's field.  PX4's EKF2 does not know that field: it takes the declination, inclination and
strength at its origin from its own coarse table of the world magnetic model (``Ekf::
updateWorldMagneticModel`` in ``src/modules/ekf2/EKF/aid_sources/magnetometer/mag_control.cpp``,
bilinear in a 10 deg grid, ``src/lib/world_magnetic_model/geo_mag_declination.cpp``), and PX4's
own simulated magnetometer (``src/modules/simulation/sensor_mag_sim/SensorMagSim.cpp``) builds
its field from the same lookup.  :func:`px4_table_field` does that lookup on the tables PX4
ships (:mod:`hil.px4_mag_tables`, numbers only): at the default origin

    declination +12.618 deg, inclination 60.300 deg, total intensity 47 117.7 nT,
    B_NED = (22 781.2, 5 099.8, 40 927.8) nT,

0.002 deg, 0.06 deg and 0.4 % from WMM2025 above.  The bridge sends PX4 that field by default
(``BridgeConfig.mag_field = None``: the table at ``BridgeConfig.origin``; ``--mag-field px4``),
so a ``--origin`` elsewhere gets the field PX4 expects there too; ``--mag-field wmm`` keeps
:data:`EARTH_FIELD` and ``--mag-field N,E,D`` takes a field of your own (docs/px4.md, "The
magnetic field").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from odrc.errors import ConfigError, check_range
from odrc.model import GRAVITY_M_S2, RHO_SEAWATER_KG_M3

from .frames import GeoOrigin, flu_to_frd, nwu_to_ned, quat_nwu_flu_to_ned_frd, quat_to_dcm

NT_PER_GAUSS = 1e5


@dataclass(frozen=True)
class MagneticField:
    """A constant geomagnetic field in NED (gauss), with where it comes from.

    Attributes
    ----------
    ned_gauss : (3,) tuple
        North, east, down components (gauss; 1 gauss = 1e5 nT).
    source : str
        The model, location and date it was evaluated for.
    """

    ned_gauss: tuple[float, float, float]
    source: str = ""

    def __post_init__(self) -> None:
        v = tuple(check_range(f"mag_field[{i}]", x, -2.0, 2.0) for i, x in enumerate(self.ned_gauss))
        if len(v) != 3 or math.hypot(v[0], v[1]) <= 0.0:
            raise ConfigError(f"mag_field = {self.ned_gauss!r}: expected 3 components (gauss) with a "
                              "non-zero horizontal part")
        object.__setattr__(self, "ned_gauss", v)

    @property
    def declination_rad(self) -> float:
        """Angle from true north to the horizontal field, positive east (rad)."""
        return math.atan2(self.ned_gauss[1], self.ned_gauss[0])

    @property
    def inclination_rad(self) -> float:
        """Dip angle below the horizontal (rad)."""
        n, e, d = self.ned_gauss
        return math.atan2(d, math.hypot(n, e))


#: WMM2025 at 36.80 N, 121.90 W, sea level, 2026.0 (module docstring).
EARTH_FIELD = MagneticField((22656.2 / NT_PER_GAUSS, 5072.4 / NT_PER_GAUSS, 40798.8 / NT_PER_GAUSS),
                            "WMM2025 main field at 36.80 N, 121.90 W, sea level, decimal year 2026.0")


def px4_table_lookup(lat_deg: float, lon_deg: float) -> tuple[float, float, float]:
    """Declination (deg, east), inclination (deg, down) and total intensity (nT) that PX4's
    world-magnetic-model tables give at ``lat_deg``, ``lon_deg`` (deg).

    The lookup PX4 documents for its tables: latitude clamped to [-90, 90], longitude wrapped
    into [-180, 180]; the grid cell is the one whose south-west corner is the point rounded down
    to the 10 deg grid (the last row and column belong to the cell below them); the value is
    bilinear between the cell's four corners, times the table's scale.
    """
    from . import px4_mag_tables as tab

    lat = min(max(float(lat_deg), -90.0), 90.0)
    lon = float(lon_deg)
    if lon > 180.0:
        lon -= 360.0
    if lon < -180.0:
        lon += 360.0
    res = tab.RESOLUTION_DEG
    lat0 = min(max(math.floor(lat / res) * res, -90.0), 90.0 - res)
    lon0 = min(max(math.floor(lon / res) * res, -180.0), 180.0 - res)
    i, j = int(round((lat0 + 90.0) / res)), int(round((lon0 + 180.0) / res))
    fy = min(max((lat - lat0) / res, 0.0), 1.0)
    fx = min(max((lon - lon0) / res, 0.0), 1.0)

    def cell(table) -> float:
        south = table[i][j] + fx * (table[i][j + 1] - table[i][j])
        north = table[i + 1][j] + fx * (table[i + 1][j + 1] - table[i + 1][j])
        return south + fy * (north - south)

    return (cell(tab.DECLINATION) * tab.DECLINATION_SCALE_DEG, cell(tab.INCLINATION) * tab.INCLINATION_SCALE_DEG,
            cell(tab.INTENSITY) * tab.INTENSITY_SCALE_NT)


def field_from_angles(declination_deg: float, inclination_deg: float, intensity_nt: float,
                      source: str = "") -> MagneticField:
    """The NED field of a declination, inclination and intensity: F (cos I cos D, cos I sin D,
    sin I), as PX4 builds it (``Dcmf(Eulerf(0, -I, D)) * (F, 0, 0)``)."""
    d, i = math.radians(declination_deg), math.radians(inclination_deg)
    f = intensity_nt / NT_PER_GAUSS
    return MagneticField((f * math.cos(i) * math.cos(d), f * math.cos(i) * math.sin(d), f * math.sin(i)), source)


def px4_table_field(lat_deg: float, lon_deg: float) -> MagneticField:
    """The field PX4's EKF2 expects at ``lat_deg``, ``lon_deg``: :func:`px4_table_lookup`."""
    d, i, f = px4_table_lookup(lat_deg, lon_deg)
    return field_from_angles(d, i, f, f"PX4 world-magnetic-model table (WMM-2020 at 2024.41) at {lat_deg:.4f}, "
                             f"{lon_deg:.4f}: declination {d:+.3f} deg, inclination {i:.3f} deg, {f:.1f} nT")


#: Choices of ``--mag-field`` besides N,E,D (gauss): PX4's table at the origin, WMM2025 at Monterey.
MAG_FIELD_MODELS = ("px4", "wmm")


def mag_field_for(spec: "str | MagneticField | None", origin: GeoOrigin | None = None) -> MagneticField:
    """The field of ``--mag-field``: None or "px4" = :func:`px4_table_field` at ``origin``
    (default: :class:`GeoOrigin`), "wmm" = :data:`EARTH_FIELD` (only for the default origin,
    where it was evaluated), "N,E,D" = that field in gauss, or a :class:`MagneticField` as is."""
    if isinstance(spec, MagneticField):
        return spec
    origin = GeoOrigin() if origin is None else origin
    text = "px4" if spec is None else str(spec).strip().lower()
    if text == "px4":
        return px4_table_field(origin.lat_deg, origin.lon_deg)
    if text == "wmm":
        home = GeoOrigin()
        if abs(origin.lat_deg - home.lat_deg) > 1e-6 or abs(origin.lon_deg - home.lon_deg) > 1e-6:
            raise ConfigError(f"--mag-field wmm with --origin {origin.lat_deg:.4f},{origin.lon_deg:.4f}: the WMM2025 "
                              f"field is evaluated for {home.lat_deg:.2f}, {home.lon_deg:.2f} only; give the field "
                              "at your site as --mag-field N,E,D (gauss, from NOAA's calculator) or use px4")
        return EARTH_FIELD
    try:
        parts = [float(x) for x in text.split(",")]
    except ValueError:
        parts = []
    if len(parts) != 3:
        raise ConfigError(f"--mag-field = {spec!r}: expected {' or '.join(MAG_FIELD_MODELS)}, or N,E,D in gauss")
    return MagneticField(tuple(parts), "given with --mag-field")  # type: ignore[arg-type]


#: PX4's table at the default origin (module docstring).
PX4_FIELD = px4_table_field(GeoOrigin().lat_deg, GeoOrigin().lon_deg)
#: The field written in mjcf/auv.xml (<option magnetic>, NWU tesla), as NED gauss.
MJCF_FIELD = MagneticField((0.20, 0.0, 0.45), "mjcf/auv.xml option magnetic (2e-5, 0, -4.5e-5) T NWU")


@dataclass(frozen=True)
class Water:
    """Hydrostatics of the barometer: p = p_atm + rho g depth."""

    rho_kg_m3: float = RHO_SEAWATER_KG_M3
    g_m_s2: float = GRAVITY_M_S2
    p_atm_hpa: float = 1013.25          # ISA sea-level pressure
    temperature_c: float = 12.0         # Monterey Bay at 5-20 m, typical


WATER = Water()


def pressure_hpa(depth_m: float, water: Water = WATER) -> float:
    """Absolute pressure (hPa) at ``depth_m`` below the surface: p_atm + rho g depth / 100."""
    return water.p_atm_hpa + water.rho_kg_m3 * water.g_m_s2 * float(depth_m) / 100.0


#: Barometer models of :class:`SensorSuite` (module docstring).
BARO_MODELS = ("height", "water")
#: ISA troposphere, as PX4 converts pressure to altitude (``vehicle_air_data``).
ISA_P0_HPA = 1013.25
ISA_T0_K = 288.15
ISA_LAPSE_K_M = 0.0065
ISA_EXPONENT = 5.25588


def isa_pressure_hpa(height_m: float) -> float:
    """Air pressure (hPa) of the ISA standard atmosphere at ``height_m`` above sea level."""
    return ISA_P0_HPA * (1.0 - ISA_LAPSE_K_M * float(height_m) / ISA_T0_K) ** ISA_EXPONENT


def isa_height_m(p_hpa: float) -> float:
    """Inverse of :func:`isa_pressure_hpa` (m): what PX4 reads as the baro altitude."""
    return ISA_T0_K / ISA_LAPSE_K_M * (1.0 - (float(p_hpa) / ISA_P0_HPA) ** (1.0 / ISA_EXPONENT))


def depth_from_pressure_m(p_hpa: float, water: Water = WATER) -> float:
    """Inverse of :func:`pressure_hpa` (m)."""
    return (float(p_hpa) - water.p_atm_hpa) * 100.0 / (water.rho_kg_m3 * water.g_m_s2)


def mag_body_frd(q_ned_frd, field_: MagneticField) -> np.ndarray:
    """The field in body FRD (gauss): R_nb^T B_NED for a body-to-NED quaternion."""
    return quat_to_dcm(q_ned_frd).T @ np.asarray(field_.ned_gauss)


@dataclass(frozen=True)
class SensorNoise:
    """Standard deviations of white noise (per sample) and of the constant biases.

    Units: gyro rad/s, accel m/s^2, mag gauss, baro hPa, GPS position m, GPS velocity m/s.
    The defaults are a navigation-grade MEMS IMU and a survey GPS at the surface.
    """

    gyro_std: float = 1e-3
    gyro_bias_std: float = 2e-4
    accel_std: float = 0.02
    accel_bias_std: float = 0.01
    mag_std: float = 2e-3
    mag_bias_std: float = 1e-3
    baro_std: float = 0.05
    gps_pos_std: float = 0.3
    gps_vel_std: float = 0.02

    def __post_init__(self) -> None:
        for k in self.__dataclass_fields__:
            object.__setattr__(self, k, check_range(f"noise.{k}", getattr(self, k), 0.0, 1e3))

    @classmethod
    def none(cls) -> "SensorNoise":
        """No noise and no bias."""
        return cls(**{k: 0.0 for k in cls.__dataclass_fields__})

    def scaled(self, factor: float) -> "SensorNoise":
        """Every standard deviation times ``factor``."""
        return replace(self, **{k: getattr(self, k) * factor for k in self.__dataclass_fields__})


@dataclass(frozen=True)
class SensorRates:
    """Update rates (Hz) of the slower sensors; the IMU runs at the physics rate."""

    mag_hz: float = 100.0
    baro_hz: float = 50.0
    gps_hz: float = 5.0

    def periods_s(self) -> tuple[float, float, float]:
        """Update periods (s) of mag, baro and GPS."""
        return tuple(1.0 / check_range(f"rates.{k}", getattr(self, k), 0.0, 1e4, low_open=True)
                     for k in ("mag_hz", "baro_hz", "gps_hz"))  # type: ignore[return-value]


def due_steps(step: int, dt_s: float, period_s: float) -> bool:
    """Whether a sensor of update period ``period_s`` samples at physics step ``step``.

    It samples at the first step at or after each multiple of its period, as Gazebo's
    sensor plugins do (``t - t_last >= period``), so the average rate is exact even when the
    period is not a whole number of steps (100 Hz at 250 Hz steps: 3, 2, 3, 2, ... steps).
    """
    if period_s <= dt_s:
        return True
    eps = 1e-9
    return step == 0 or math.floor(step * dt_s / period_s + eps) > math.floor((step - 1) * dt_s / period_s + eps)


#: HIL_SENSOR.fields_updated groups (PX4 SimulatorMavlink.hpp SensorSource): PX4 takes a
#: group only when all of its bits are set.
ACCEL_BITS = 0x7
GYRO_BITS = 0x38
MAG_BITS = 0x1C0
BARO_BITS = 0x1A00          # abs_pressure (9), pressure_alt (11), temperature (12)


class SensorSample:
    """One step's synthesised sensors (see the module table); ``truth`` is computed on demand.

    Attributes
    ----------
    accel, gyro, mag : tuple of 3 floats (FRD; m/s^2, rad/s, gauss)
    abs_pressure_hpa, pressure_alt_m, temperature_c : float
    fields_updated : int (HIL_SENSOR bits)
    gps : dict or None -- HIL_GPS fields (degE7, mm, cm/s) on GPS steps
    truth : dict -- ground truth for HIL_STATE_QUATERNION: q (NED<-FRD), rates (FRD), pos/vel
        (NED), acc_ned, lat/lon (degE7), alt (mm)
    """

    __slots__ = ("accel", "gyro", "mag", "abs_pressure_hpa", "pressure_alt_m", "temperature_c", "fields_updated",
                 "gps", "_meas", "_suite", "_truth")

    def __init__(self, accel, gyro, mag, abs_pressure_hpa, pressure_alt_m, temperature_c, fields_updated, gps,
                 meas=None, suite=None) -> None:
        self.accel, self.gyro, self.mag = accel, gyro, mag
        self.abs_pressure_hpa, self.pressure_alt_m, self.temperature_c = abs_pressure_hpa, pressure_alt_m, temperature_c
        self.fields_updated, self.gps = fields_updated, gps
        self._meas, self._suite, self._truth = meas, suite, None

    @property
    def truth(self) -> dict[str, Any]:
        if self._truth is None:
            self._truth = self._suite.truth(self._meas)
        return self._truth


#: White-noise samples drawn from the generator at a time (the sequence depends on the seed only).
_BLOCK = 1024
#: Columns of one step's noise row: gyro 3, accel 3, mag 3, baro 1, GPS position 3, velocity 3.
_NCOL = 16


class SensorSuite:
    """Synthesises HIL_SENSOR / HIL_GPS contents from plant measurements.

    Parameters
    ----------
    physics_dt_s : float
        Plant step (s); with the rates, sets the steps the slower sensors sample on (:func:`due_steps`).
    noise : SensorNoise
    rates : SensorRates
    mag_field : MagneticField
    origin : GeoOrigin
    water : Water
    seed : int or None
        Seed of the noise generator.  Each step consumes one row of 16 normals whether or
        not the slower sensors update, so the noise of a step depends on the seed and the
        step number only.
    """

    def __init__(self, physics_dt_s: float, *, noise: SensorNoise | None = None, rates: SensorRates | None = None,
                 mag_field: MagneticField = EARTH_FIELD, origin: GeoOrigin | None = None, water: Water = WATER,
                 seed: int | None = 0, baro: str = "height") -> None:
        if baro not in BARO_MODELS:
            raise ConfigError(f"baro = {baro!r}: expected one of {', '.join(BARO_MODELS)}")
        self.baro = baro
        self.dt = float(physics_dt_s)
        self.noise = SensorNoise() if noise is None else noise
        self.rates = SensorRates() if rates is None else rates
        self.mag_field = mag_field
        self.origin = GeoOrigin() if origin is None else origin
        self.water = water
        self.mag_period, self.baro_period, self.gps_period = self.rates.periods_s()
        self._rng = np.random.default_rng(seed)
        n = self.noise
        self.gyro_bias = tuple((self._rng.normal(0.0, 1.0, 3) * n.gyro_bias_std).tolist())
        self.accel_bias = tuple((self._rng.normal(0.0, 1.0, 3) * n.accel_bias_std).tolist())
        self.mag_bias = tuple((self._rng.normal(0.0, 1.0, 3) * n.mag_bias_std).tolist())
        self._std = np.array([n.gyro_std] * 3 + [n.accel_std] * 3 + [n.mag_std] * 3 + [n.baro_std]
                             + [n.gps_pos_std] * 3 + [n.gps_vel_std] * 3)
        self._noiseless = not np.any(self._std)
        self._block: list = []
        self._row = _BLOCK
        self._mag = (0.0, 0.0, 0.0)
        self._baro = (pressure_hpa(0.0, water) if baro == "water" else ISA_P0_HPA, 0.0)

    def _noise_row(self) -> list:
        if self._noiseless:
            return [0.0] * _NCOL
        if self._row >= _BLOCK:
            self._block = (self._rng.standard_normal((_BLOCK, _NCOL)) * self._std).tolist()
            self._row = 0
        row = self._block[self._row]
        self._row += 1
        return row

    def sample(self, meas: Any, step: int) -> SensorSample:
        """Sensors at plant step ``step`` (0, 1, ...) from ``meas`` (odrc.plant.Measurement)."""
        w = self._noise_row()
        gx, gy, gz = meas.gyro.tolist()
        ax, ay, az = meas.accel.tolist()
        bg, ba = self.gyro_bias, self.accel_bias
        # FLU -> FRD: (x, y, z) -> (x, -y, -z)  (hil.frames.flu_to_frd)
        gyro = (gx + bg[0] + w[0], -gy + bg[1] + w[1], -gz + bg[2] + w[2])
        accel = (ax + ba[0] + w[3], -ay + ba[1] + w[4], -az + ba[2] + w[5])
        fields = ACCEL_BITS | GYRO_BITS
        if due_steps(step, self.dt, self.mag_period):
            m = mag_body_frd(quat_nwu_flu_to_ned_frd(meas.quat), self.mag_field).tolist()
            bm = self.mag_bias
            self._mag = (m[0] + bm[0] + w[6], m[1] + bm[1] + w[7], m[2] + bm[2] + w[8])
            fields |= MAG_BITS
        if due_steps(step, self.dt, self.baro_period):
            depth = -float(meas.pos[2])
            if self.baro == "water":
                p = pressure_hpa(depth, self.water) + w[9]
                self._baro = (p, -depth_from_pressure_m(p, self.water))
            else:
                p = isa_pressure_hpa(-depth) + w[9]
                self._baro = (p, isa_height_m(p))
            fields |= BARO_BITS
        gps = None
        if due_steps(step, self.dt, self.gps_period):
            px, py, pz = meas.pos.tolist()
            vx, vy, vz = meas.linvel.tolist()
            # NWU -> NED (hil.frames.nwu_to_ned)
            pn, pe, pd = px + w[10], -py + w[11], -pz + w[12]
            vn, ve, vd = vx + w[13], -vy + w[14], -vz + w[15]
            lat, lon, alt = self.origin.geodetic(pn, pe, pd)
            gps = {"lat": int(round(lat * 1e7)), "lon": int(round(lon * 1e7)), "alt": int(round(alt * 1e3)),
                   "vn": _int16(vn * 100), "ve": _int16(ve * 100), "vd": _int16(vd * 100),
                   "vel": min(65534, int(round(math.hypot(vn, ve) * 100))),
                   "cog": int(round(math.degrees(math.atan2(ve, vn)) * 100)) % 36000}
        return SensorSample(accel, gyro, self._mag, self._baro[0], self._baro[1], self.water.temperature_c,
                            fields, gps, meas, self)

    def truth(self, meas: Any) -> dict[str, Any]:
        """Ground truth of ``meas`` in NED / FRD (for HIL_STATE_QUATERNION)."""
        q = quat_nwu_flu_to_ned_frd(meas.quat)
        pos = nwu_to_ned(meas.pos)
        vel = nwu_to_ned(meas.linvel)
        acc_ned = quat_to_dcm(q) @ flu_to_frd(meas.accel) + np.array([0.0, 0.0, self.water.g_m_s2])
        lat, lon, alt = self.origin.geodetic(*pos)
        return {"q": q, "rates": np.array([meas.p, meas.q, meas.r]), "pos": pos, "vel": vel, "acc_ned": acc_ned,
                "lat": int(round(lat * 1e7)), "lon": int(round(lon * 1e7)), "alt": int(round(alt * 1e3))}


def _int16(x: float) -> int:
    return int(max(-32768, min(32767, round(x))))
