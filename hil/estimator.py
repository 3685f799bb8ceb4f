"""State estimation of the MAVLink autopilot from sensor messages only (``--state estimated``).

Inputs: HIL_SENSOR (gyro rad/s, accel m/s^2 specific force, mag gauss; body FRD) at every
physics step, HIL_GPS (NED velocity, cm/s) at 5 Hz.  Outputs the controller's measurement
(:class:`odrc.controllers.base.Measurement`): heading psi, yaw rate r, sway v.

Tilt.  Roll and pitch from the gravity direction in the accelerometer, after removing the
centripetal term of a steady turn (lateral a = u r, u from GPS), low-passed with time constant
``tau_tilt_s`` and propagated with the gyro in between (a first-order complementary filter).

Heading (mag + gyro complementary filter, PI form as in Mahony et al., IEEE TAC 53(5), 2008):

    psi_m = atan2(-m_y', m_x') + declination            (tilt-compensated magnetic heading)
    psi_hat' = psi_dot_gyro - b_hat + k_psi ssa(psi_m - psi_hat)
    b_hat'   = -k_bias ssa(psi_m - psi_hat)

with psi_dot_gyro = (q sin(phi) + r cos(phi)) / cos(theta) the Euler yaw rate and m' the
field in the levelled frame.  The transfer from psi_m to psi_hat is a low-pass of bandwidth
about k_psi; from the gyro a high-pass; a constant gyro bias is removed by b_hat.

Sway (accelerometer + GPS complementary filter):

    v_hat' = (f_y + g sin(phi) cos(theta) - u r) - b_a + k_v (v_gps - v_hat),
    b_a'   = -k_ba (v_gps - v_hat)

with v_gps = -sin(psi_hat) v_N + cos(psi_hat) v_E the GPS velocity rotated into the body
(over ground: the water-relative sway the controller's model wants only when there is no
current).  All gains in 1/s.  Nothing here reads ground truth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from odrc.controllers.heading_reference import ssa
from odrc.model import GRAVITY_M_S2

from .sensors import EARTH_FIELD, MagneticField


@dataclass(frozen=True)
class EstimatorGains:
    """Gains of :class:`HeadingSwayEstimator` (1/s) and the tilt time constant (s)."""

    k_psi: float = 0.5
    k_bias: float = 0.02
    k_v: float = 0.5
    k_ba: float = 0.05
    tau_tilt_s: float = 2.0


@dataclass
class ControllerMeasurement:
    """What the autopilot's controller reads, in truth and in estimated mode alike
    (duck-typed :class:`odrc.controllers.base.Measurement`)."""

    t: float
    psi: float
    r: float
    v: float
    rudder: float
    roll: float = 0.0
    pitch: float = 0.0
    u: float = 0.0
    v_dot: float | None = None
    r_dot: float | None = None


#: The estimator's output (kept as a name of its own for readers of this module).
EstimatedState = ControllerMeasurement


class HeadingSwayEstimator:
    """The complementary filters of the module docstring.

    Parameters
    ----------
    mag_field : MagneticField
        Supplies the declination (as PX4 takes it from its WMM table at the GPS position).
    speed_m_s : float
        Surge speed used until the first GPS fix (m/s).
    gains : EstimatorGains
    """

    def __init__(self, mag_field: MagneticField = EARTH_FIELD, speed_m_s: float = 0.0,
                 gains: EstimatorGains | None = None) -> None:
        self.field = mag_field
        self.g = gains or EstimatorGains()
        self.decl = mag_field.declination_rad
        self.u = float(speed_m_s)
        self.reset()

    def reset(self) -> None:
        self.t: float | None = None
        self.psi: float | None = None
        self.bias = 0.0
        self.roll = 0.0
        self.pitch = 0.0
        self.r = 0.0
        self.v = 0.0
        self.b_a = 0.0
        self._psi_m: float | None = None
        self._tilt_init = False

    def mag_heading(self, mag) -> float:
        """Tilt-compensated heading (rad, true north) from a body-FRD field and the tilt estimate."""
        mx, my, mz = (float(c) for c in mag)
        cr, sr = math.cos(self.roll), math.sin(self.roll)
        cp, sp = math.cos(self.pitch), math.sin(self.pitch)
        xh = mx * cp + my * sr * sp + mz * cr * sp
        yh = my * cr - mz * sr
        return ssa(math.atan2(-yh, xh) + self.decl)

    def update_imu(self, t: float, gyro, accel, mag=None) -> None:
        """One HIL_SENSOR: gyro (rad/s), accel (m/s^2), mag (gauss) or None when not updated."""
        p, q, r = (float(c) for c in gyro)
        fx, fy, fz = (float(c) for c in accel)
        h = 0.0 if self.t is None else max(0.0, t - self.t)
        self.t = t
        g = self.g
        r_corr = r - self.bias
        # tilt: gravity direction from the accelerometer minus the centripetal u r
        fy_c = fy - self.u * r_corr
        roll_a = math.atan2(-fy_c, -fz) if (fy_c or fz) else 0.0
        pitch_a = math.atan2(fx, math.hypot(fy_c, fz))
        if not self._tilt_init:
            self.roll, self.pitch, self._tilt_init = roll_a, pitch_a, True
        else:
            a = min(1.0, h / g.tau_tilt_s)
            self.roll += h * p + a * ssa(roll_a - self.roll)
            self.pitch += h * q + a * ssa(pitch_a - self.pitch)
        if mag is not None:
            self._psi_m = self.mag_heading(mag)
        if self.psi is None:
            if self._psi_m is None:
                return
            self.psi = self._psi_m
        cr, sr = math.cos(self.roll), math.sin(self.roll)
        cp = math.cos(self.pitch)
        psi_dot = (q * sr + r * cr) / cp if abs(cp) > 1e-6 else r
        e = ssa(self._psi_m - self.psi) if self._psi_m is not None else 0.0
        self.psi = ssa(self.psi + h * (psi_dot - self.bias + g.k_psi * e))
        self.bias -= h * g.k_bias * e
        self.r = r - self.bias
        # sway: lateral acceleration (gravity and centripetal removed) integrated
        a_lat = fy + GRAVITY_M_S2 * math.sin(self.roll) * cp - self.u * self.r
        self.v += h * (a_lat - self.b_a)

    def update_gps(self, vn_m_s: float, ve_m_s: float, dt_s: float) -> None:
        """One GPS velocity (NED, m/s); ``dt_s`` the time since the previous fix."""
        if self.psi is None:
            return
        c, s = math.cos(self.psi), math.sin(self.psi)
        v_gps = -s * vn_m_s + c * ve_m_s
        self.u = c * vn_m_s + s * ve_m_s
        e = v_gps - self.v
        a = min(1.0, self.g.k_v * dt_s)
        self.v += a * e
        self.b_a -= self.g.k_ba * dt_s * e

    @property
    def ready(self) -> bool:
        return self.psi is not None

    def state(self, t: float, rudder: float) -> EstimatedState:
        return EstimatedState(t=t, psi=float(self.psi if self.psi is not None else 0.0), r=self.r, v=self.v,
                              rudder=rudder, roll=self.roll, pitch=self.pitch, u=self.u)
