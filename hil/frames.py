"""Frame conversions at the MuJoCo / MAVLink boundary, and the geodetic position of the hull.

MuJoCo (``mjcf/auv.xml``): world NWU (x north, y west, z up), body FLU (x forward, y port,
z up).  PX4 and MAVLink: world NED, body FRD.  Both pairs differ by a rotation of pi about
x, so every conversion here is ``(x, y, z) -> (x, -y, -z)`` on vectors and, on a body-to-world
quaternion, conjugation by ``q_x(pi) = (0, 1, 0, 0)``:

    q_NED<-FRD = q_x(pi) * q_NWU<-FLU * q_x(pi)^-1 = (w, x, -y, -z)

(Hamilton convention, [w, x, y, z], body to world, as MuJoCo, PX4 ``matrix::Quatf`` and
MAVLink ``attitude_quaternion``).  Compare PX4-SITL_gazebo-classic ``include/common.h``,
whose ENU<->NED and FLU<->FRD rotations play the same role for a z-up ENU world.

All functions are pure; none mutates its input.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: WGS84 semi-major axis (m) and first eccentricity squared (NIMA TR8350.2, table 3.1).
WGS84_A_M = 6378137.0
WGS84_E2 = 6.69437999014e-3


def flu_to_frd(v) -> np.ndarray:
    """Body vector FLU -> FRD: (x, y, z) -> (x, -y, -z).  Its own inverse."""
    x, y, z = (float(c) for c in v)
    return np.array([x, -y, -z])


def nwu_to_ned(v) -> np.ndarray:
    """World vector NWU -> NED: (x, y, z) -> (x, -y, -z).  Its own inverse."""
    x, y, z = (float(c) for c in v)
    return np.array([x, -y, -z])


def quat_nwu_flu_to_ned_frd(q) -> np.ndarray:
    """Body-to-world quaternion [w, x, y, z] of FLU in NWU -> of FRD in NED: (w, x, -y, -z).

    Normalised on the way out (MuJoCo's framequat is unit to rounding already).
    """
    w, x, y, z = (float(c) for c in q)
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not n > 0.0:
        raise ValueError(f"q = {list(q)!r}: expected a non-zero quaternion")
    return np.array([w, x, -y, -z]) / n


def quat_to_dcm(q) -> np.ndarray:
    """Rotation matrix R (3, 3) of a unit quaternion [w, x, y, z]: v_world = R v_body."""
    w, x, y, z = (float(c) for c in q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def quat_to_euler(q) -> tuple[float, float, float]:
    """(roll, pitch, yaw) in rad, ZYX, of a body-to-world unit quaternion [w, x, y, z].

    For a NED/FRD quaternion, yaw is the heading psi (from north, positive to starboard), in
    (-pi, pi].
    """
    w, x, y, z = (float(c) for c in q)
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def euler_to_quat(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Unit quaternion [w, x, y, z] of ZYX Euler angles (rad); inverse of :func:`quat_to_euler`."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return np.array([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy])


@dataclass(frozen=True)
class GeoOrigin:
    """Geodetic position of the NED origin (the hull's start point at the surface).

    Attributes
    ----------
    lat_deg, lon_deg : float
        WGS84 latitude and longitude (deg, north and east positive).
    alt_m : float
        Height of the sea surface above the ellipsoid/MSL (m); the hull's altitude is
        ``alt_m - depth``.
    name : str
        Where this is, for the docs and metrics.
    """

    lat_deg: float = 36.80
    lon_deg: float = -121.90
    alt_m: float = 0.0
    name: str = "Monterey Bay, California"

    def radii_m(self) -> tuple[float, float]:
        """(meridian radius M, prime-vertical radius N) of WGS84 at this latitude (m)."""
        s2 = math.sin(math.radians(self.lat_deg)) ** 2
        den = 1.0 - WGS84_E2 * s2
        n = WGS84_A_M / math.sqrt(den)
        return n * (1.0 - WGS84_E2) / den, n

    def geodetic(self, north_m: float, east_m: float, down_m: float) -> tuple[float, float, float]:
        """(lat_deg, lon_deg, alt_m) of a NED offset from the origin, flat-earth approximation.

        lat = lat0 + north / M, lon = lon0 + east / (N cos lat0): exact to first order, an
        error below 1e-3 m for the few kilometres a run covers.
        """
        m_r, n_r = self.radii_m()
        lat = self.lat_deg + math.degrees(north_m / m_r)
        lon = self.lon_deg + math.degrees(east_m / (n_r * math.cos(math.radians(self.lat_deg))))
        return lat, lon, self.alt_m - down_m
