"""The bridge's choices and defaults, in one place that imports nothing (no pymavlink): the
bridge's configuration (:class:`hil.bridge.BridgeConfig`, :class:`hil.protocol.ChannelMap`), our
autopilot and the command line (:mod:`hil.cli`, whose parser is built without pymavlink) all
read them from here.
"""

from __future__ import annotations

#: Lockstep modes of PX4's simulator protocol: wait for every answer, wait a bounded time, or none.
LOCKSTEP_MODES: tuple[str, ...] = ("strict", "bounded", "off")
#: What the rudder does while no valid command arrives.
FAILSAFES: tuple[str, ...] = ("neutral", "hold")
#: What our autopilot may see: the true state, or what it estimates from HIL_SENSOR and HIL_GPS.
AUTOPILOT_STATES: tuple[str, ...] = ("truth", "estimated")

#: PX4 instance i connects to 4560 + i.
PX4_SIM_PORT = 4560
LOCKSTEP = "bounded"
STRICT_TIMEOUT_S = 1.0
#: Gazebo-classic HEAD's bound of one wait (s).
BOUNDED_WAIT_S = 0.010
FIRST_ACTUATOR_WAIT_S = 0.0
FAILSAFE = "neutral"
FAILSAFE_TIMEOUT_S = 0.2
#: Pace of the free-running phases, x real time.
SPEED_FACTOR = 1.0
#: HIL_ACTUATOR_CONTROLS indices of PX4's Rover-Ackermann airframes: Servo1 on channel 1, Motor1 on 2.
STEERING_CHANNEL = 0
THROTTLE_CHANNEL = 1
