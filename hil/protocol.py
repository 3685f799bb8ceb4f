"""PX4's simulator protocol: constants, the per-step messages, actuator validation.

What PX4 expects and sends is summarised in ``hil/README.md``; the authority is PX4's
``src/modules/simulation/simulator_mavlink/SimulatorMavlink.cpp`` and the Gazebo-classic
plugin ``src/mavlink_interface.cpp`` / ``gazebo_mavlink_interface.cpp``.

Time.  ``HIL_SENSOR.time_usec`` is PX4's only clock in lockstep; it must start above 0 and
strictly increase.  The bridge sends ``time_usec = TIME_OFFSET_US + k * dt_us`` for physics
step k (t = k dt), so both sides recover the simulation time exactly as
``t = (time_usec - TIME_OFFSET_US) / 1e6`` (:func:`sim_time_s`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

from odrc.errors import ConfigError

from .bridge_defaults import STEERING_CHANNEL, THROTTLE_CHANNEL
from .sensors import SensorSample

#: time_usec of t = 0 (1 s, so that PX4 never sees 0).
TIME_OFFSET_US = 1_000_000

MSG_HEARTBEAT = mavlink2.MAVLINK_MSG_ID_HEARTBEAT
MSG_HIL_ACTUATOR_CONTROLS = mavlink2.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS          # 93
MSG_HIL_SENSOR = mavlink2.MAVLINK_MSG_ID_HIL_SENSOR                                # 107
MSG_HIL_GPS = mavlink2.MAVLINK_MSG_ID_HIL_GPS                                      # 113
MSG_HIL_STATE_QUATERNION = mavlink2.MAVLINK_MSG_ID_HIL_STATE_QUATERNION            # 115
MSG_DEBUG_FLOAT_ARRAY = mavlink2.MAVLINK_MSG_ID_DEBUG_FLOAT_ARRAY                  # 350

MODE_FLAG_SAFETY_ARMED = mavlink2.MAV_MODE_FLAG_SAFETY_ARMED                       # 128
MODE_FLAG_CUSTOM_MODE_ENABLED = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED         # 1
ACTUATOR_FLAG_LOCKSTEP = 1                                                         # HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP

#: Streams the bridge sends and their default interval in physics steps (0 = off until a
#: SET_MESSAGE_INTERVAL asks).  HIL_STATE_QUATERNION every step, as Gazebo-classic does
#: whatever PX4 asks; DEBUG_FLOAT_ARRAY "odrc_truth" (:func:`odrc_truth`) only when asked.
STREAM_DEFAULTS = {MSG_HIL_STATE_QUATERNION: 1, MSG_DEBUG_FLOAT_ARRAY: 0}

#: DEBUG_FLOAT_ARRAY name, id and layout of the ground-truth extras (float32 each).
TRUTH_NAME = b"odrc_truth"
TRUTH_ARRAY_ID = 1
TRUTH_FIELDS = ("v", "r", "v_dot", "r_dot", "rudder", "rudder_setpoint", "u", "psi")


def sim_time_s(time_usec: int) -> float:
    """Simulation time (s) of a bridge ``time_usec``."""
    return (int(time_usec) - TIME_OFFSET_US) * 1e-6


def physics_dt_us(dt_s: float) -> int:
    """The physics step in whole microseconds; a step that is not a whole number is refused."""
    us = float(dt_s) * 1e6
    n = int(round(us))
    if n < 1 or abs(us - n) > 1e-6 * max(1.0, us):
        raise ConfigError(f"physics_dt_s = {dt_s!r}: expected a whole number of microseconds "
                          "(HIL_SENSOR.time_usec is an integer clock)")
    return n


#: PX4's simulated IMU 0 (``SimulatorMavlink::update_sensors``,
#: ``src/modules/simulation/simulator_mavlink/SimulatorMavlink.cpp``, v1.14 to main of 2025) is a
#: FIFO of int16 samples: ``x[0] = xgyro / GYRO_FIFO_SCALE`` with ``GYRO_FIFO_SCALE =
#: radians(2000 / 32768)`` rad/s, and ``xacc / ACCEL_FIFO_SCALE`` with ``CONSTANTS_ONE_G / 2048``
#: m/s^2.  The float-to-int16 conversion truncates toward zero, which takes half a step
#: (5.3e-4 rad/s, 0.031 deg/s) off every turning rate: a 75 deg turn came out 0.6 deg short in
#: PX4's gyro integral, the yaw-estimate bias after each turn of docs/px4.md.
PX4_GYRO_FIFO_SCALE = math.radians(2000.0 / 32768.0)
PX4_ACCEL_FIFO_SCALE = 9.80665 / 2048.0


def away_from_zero(x: float, step: float) -> float:
    """``x`` moved half a ``step`` away from zero, so that a conversion that truncates toward
    zero in units of ``step`` (PX4's int16 FIFO) rounds to the nearest step instead."""
    return x + math.copysign(0.5 * step, x)


def hil_sensor(mav, time_usec: int, s: SensorSample, *, px4_fifo_rounding: bool = False):
    """HIL_SENSOR (107), id 0 (the instance that steps PX4's lockstep clock).

    ``px4_fifo_rounding``: send the gyro and the accelerometer moved half a step of PX4's int16
    FIFO away from zero (:data:`PX4_GYRO_FIFO_SCALE`, :data:`PX4_ACCEL_FIFO_SCALE`), so that PX4's
    truncation rounds them to the nearest step, as an IMU's converter does; for PX4 only (a peer
    that reads the floats, such as our autopilot, would see the half step)."""
    if px4_fifo_rounding:
        accel = [away_from_zero(float(x), PX4_ACCEL_FIFO_SCALE) for x in s.accel]
        gyro = [away_from_zero(float(x), PX4_GYRO_FIFO_SCALE) for x in s.gyro]
    else:
        accel, gyro = [float(x) for x in s.accel], [float(x) for x in s.gyro]
    return mav.hil_sensor_encode(int(time_usec), *accel, *gyro,
                                 *(float(x) for x in s.mag), float(s.abs_pressure_hpa), 0.0,
                                 float(s.pressure_alt_m), float(s.temperature_c), int(s.fields_updated), 0)


def hil_gps(mav, time_usec: int, s: SensorSample):
    """HIL_GPS (113): 3D fix, 10 satellites, eph = epv = 100 cm (what Gazebo-classic sends)."""
    g = s.gps
    return mav.hil_gps_encode(int(time_usec), 3, g["lat"], g["lon"], g["alt"], 100, 100, g["vel"],
                              g["vn"], g["ve"], g["vd"], g["cog"], 10, 0, 0)


def hil_state_quaternion(mav, time_usec: int, s: SensorSample):
    """HIL_STATE_QUATERNION (115): ground truth, attitude FRD->NED [w,x,y,z], rates FRD, cm/s NED."""
    tr = s.truth
    v = tr["vel"]
    clip16 = lambda x: int(max(-32768, min(32767, round(x))))  # noqa: E731
    acc = [clip16(a * 1000.0) for a in tr["acc_ned"]]   # (m/s^2 NED) x 1000, as Gazebo-classic
    return mav.hil_state_quaternion_encode(int(time_usec), [float(x) for x in tr["q"]],
                                           *(float(x) for x in tr["rates"]), tr["lat"], tr["lon"], tr["alt"],
                                           clip16(v[0] * 100), clip16(v[1] * 100), clip16(v[2] * 100),
                                           0, 0, *acc)


def odrc_truth(mav, time_usec: int, meas):
    """DEBUG_FLOAT_ARRAY "odrc_truth": what no standard message carries in float32 (layout
    :data:`TRUTH_FIELDS`): sway v and surge u relative to the water (m/s, FRD), yaw rate r
    (rad/s), the plant's measured v_dot (m/s^2) and r_dot (rad/s^2), the rudder joint angle and
    servo setpoint (rad, the model's sign), heading psi (rad).  Only our autopilot asks for it
    (``--state truth``); HIL_STATE_QUATERNION's velocities are int16 cm/s and there is no
    standard field for the rudder angle or the accelerations."""
    vals = [float(getattr(meas, k)) for k in TRUTH_FIELDS]
    return mav.debug_float_array_encode(int(time_usec), TRUTH_NAME, TRUTH_ARRAY_ID, vals + [0.0] * (58 - len(vals)))


def decode_truth(msg) -> dict[str, float] | None:
    """The fields of an "odrc_truth" DEBUG_FLOAT_ARRAY, or None for any other array."""
    name = msg.name if isinstance(msg.name, bytes) else str(msg.name).encode()
    if name.rstrip(b"\x00") != TRUTH_NAME or int(msg.array_id) != TRUTH_ARRAY_ID:
        return None
    return {k: float(msg.data[i]) for i, k in enumerate(TRUTH_FIELDS)}


@dataclass(frozen=True)
class ChannelMap:
    """Where steering and throttle sit in ``HIL_ACTUATOR_CONTROLS.controls``.

    Attributes
    ----------
    steering : int
        Index 0..15 (PX4 channel ``PWM_MAIN_FUNCn`` = 201, Servo1, lands in controls[n-1];
        PX4's Rover-Ackermann airframes put steering on channel 1, so 0).
    throttle : int
        Index 0..15, or -1 for none (Rover-Ackermann: channel 2, Motor1, so 1).
    steering_reversed : bool
        Negate the steering (like setting bit n-1 of ``PWM_MAIN_REV`` in PX4).
    throttle_reversible : bool
        Throttle in [-1, 1] (``CA_R_REV``) instead of [0, 1].
    """

    steering: int = STEERING_CHANNEL
    throttle: int = THROTTLE_CHANNEL
    steering_reversed: bool = False
    throttle_reversible: bool = True

    def __post_init__(self) -> None:
        if not (isinstance(self.steering, int) and 0 <= self.steering <= 15):
            raise ConfigError(f"steering channel = {self.steering!r}: expected an index 0..15")
        if not (isinstance(self.throttle, int) and -1 <= self.throttle <= 15) or self.throttle == self.steering:
            raise ConfigError(f"throttle channel = {self.throttle!r}: expected an index 0..15 other than the "
                              f"steering channel ({self.steering}), or -1 for none")


#: |control| up to this far beyond 1 is rounding and is clipped; further is out of range.
RANGE_TOLERANCE = 1e-4


@dataclass(frozen=True)
class ActuatorCommand:
    """A validated HIL_ACTUATOR_CONTROLS."""

    time_usec: int
    steering: float           # [-1, 1], positive = turn to starboard (heading increases)
    throttle: float
    armed: bool
    lockstep: bool


def validate_actuators(msg, channels: ChannelMap) -> tuple[ActuatorCommand | None, str | None]:
    """(command, None) for a usable HIL_ACTUATOR_CONTROLS, (None, fault kind) otherwise.

    Fault kinds: ``nonfinite_actuator`` (NaN or +-inf on a mapped channel),
    ``out_of_range_actuator`` (|steering| > 1, throttle outside [0, 1] or [-1, 1]; values
    within :data:`RANGE_TOLERANCE` of the range are clipped).  Unmapped channels are
    ignored.  Disarmed (mode without bit 128) commands are valid and mean rudder neutral.
    """
    controls = msg.controls
    steer = float(controls[channels.steering])
    thr = float(controls[channels.throttle]) if channels.throttle >= 0 else 0.0
    if not (math.isfinite(steer) and math.isfinite(thr)):
        return None, "nonfinite_actuator"
    lo_thr = -1.0 if channels.throttle_reversible else 0.0
    if abs(steer) > 1.0 + RANGE_TOLERANCE or not (lo_thr - RANGE_TOLERANCE <= thr <= 1.0 + RANGE_TOLERANCE):
        return None, "out_of_range_actuator"
    steer = max(-1.0, min(1.0, steer))
    thr = max(lo_thr, min(1.0, thr))
    if channels.steering_reversed:
        steer = -steer
    armed = bool(int(msg.mode) & MODE_FLAG_SAFETY_ARMED)
    if not armed:
        steer, thr = 0.0, 0.0
    return ActuatorCommand(int(msg.time_usec), steer, thr, armed, bool(int(msg.flags) & ACTUATOR_FLAG_LOCKSTEP)), None


def steering_sign(model) -> int:
    """+1 if a positive rudder angle (the model's delta) increases the heading, else -1.

    From the sign of the first-order Nomoto gain K_n = -C A2^-1 B2 of the sway-yaw model
    (:func:`odrc.controllers.nomoto_first_order`): the steady turn rate per rad of rudder.
    The printed model (30) has K_n > 0 (positive rudder turns to starboard); the
    coefficient model of Table 2 has K_n < 0.  The bridge applies
    ``rudder = steering_sign * steering * rudder_limit`` so that positive PX4 steering
    always turns to starboard, as PX4's ``RoverSteeringSetpoint`` defines.
    """
    from odrc.controllers import nomoto_first_order

    K, _ = nomoto_first_order(model)
    return 1 if K > 0 else -1
