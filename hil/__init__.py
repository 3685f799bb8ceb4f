"""MAVLink hardware-in-the-loop bridge and autopilot for the odrc plant (see hil/README.md).

Modules
-------
``hil.bridge``     the bridge: PX4's simulator protocol served over TCP (``odrc hil``)
``hil.autopilot``  our heading autopilot as a MAVLink client of the bridge (``odrc autopilot``)
``hil.cli``        ``add_hil_commands(subparsers)``, ``MAVLINK_PILOT`` and ``run_mavlink`` (``odrc run
                   --controller mavlink``)
``hil.protocol``   message construction, actuator validation, steering sign
``hil.sensors``    sensor synthesis, field model, hydrostatic pressure
``hil.frames``     NWU/FLU <-> NED/FRD conversions, geodetic position
``hil.estimator``  heading and sway estimation from sensor messages only
``hil.gcs``        the autopilot's ground-station link (UDP)
``hil.link``       the MAVLink link over our own sockets: counters, signing, .tlog
``hil.placement``  one CPU for the bridge and our autopilot in strict lockstep
``hil.testing``    test doubles: a fake PX4, a raw client, a bridge thread
``hil.px4_firmware``, ``hil.px4_source``  PX4 SITL as a child process, and as a rudder source
                   (``odrc run --controller px4``)
``hil.ardupilot_json``  ArduPilot's SITL JSON backend (servo packets in, state out, lockstep)
``hil.ardupilot_gcs``   the GUIDED client of ArduPilot (arm, heading targets)
``hil.ardupilot_firmware``, ``hil.ardupilot_source``  ArduPilot Rover SITL as a child process, and as a
                   rudder source (``odrc run --controller ardupilot``, ``odrc hil --protocol
                   ardupilot-json``)
``hil.child_process``  what every child process shares: instance locks, the process group,
                   exit reason, stop
``hil.firmware_source``  one rudder source for a child in the loop (life, CPU pinning, warm-up,
                   exit reason, metrics, ``lockstep_faults``) and ``run_source``
``hil.autopilot_source``  our autopilot as a child behind the bridge (``odrc run --controller mavlink``)
"""
