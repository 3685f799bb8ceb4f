"""MAVLink hardware-in-the-loop bridge and autopilot for the odrc plant."""
