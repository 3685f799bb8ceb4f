"""Find and start ArduPilot Rover SITL (``ardurover``) as a child process in a run folder.

The binary is found from an explicit path or the environment variable
``ODRC_ARDUPILOT_ROVER`` (:data:`ENV_VAR`); nothing else is searched.  It runs with:

* ``--model JSON:127.0.0.1`` and ``--sim-port-out PORT``: servo packets go to *our* UDP
  socket (:class:`hil.ardupilot_json.ArduPilotJson`, bound first on a free port);
* ``--serial0 none --serial1 tcpclient:127.0.0.1:PORT``: its MAVLink link connects out to
  *our* TCP listener (:class:`hil.ardupilot_gcs.ArduPilotGcs`), so ArduPilot opens no
  listening port on 0.0.0.0 (its default ``tcp:5760`` and ``tcp:5762``) and parallel runs
  share nothing.  SERIAL1, not SERIAL0: SITL's ``SITL_State::wait_clock``
  (``libraries/AP_HAL_SITL/SITL_State.cpp``), with ``--speedup`` > 1, checks SERIAL0's
  outbound TCP queue after every wait and, while 1024 bytes or more are not yet acknowledged by
  our kernel, sleeps 1 ms of wall time and pulls SERIAL0's input into its read buffer
  (``handle_reading_from_device_to_readbuffer``) outside the io tick, so a command of ours
  could reach the MAVLink parser a scheduler loop earlier or later depending on when our
  kernel's delayed ACK fired (wall clock; measured: that queue reached 901 bytes on SERIAL0 in a
  20 s run).  The check looks at SERIAL0 only, so with SERIAL0 unconnected (``none``: the
  queue reads 0) ArduPilot reads our bytes only in its io tick, every 10 ms of simulated
  time (``Scheduler::stop_clock``), and a run does not depend on the machine's timing;
* ``-I N``: an instance number, held by a lock file for the life of the process, so the
  remaining per-instance ports (``--sim-port-in`` 9003 + 10 N and the like) of parallel runs
  differ too;
* ``--rate`` = the physics rate (one JSON frame = one physics step), ``--speedup`` large
  (in lockstep the physics sets the pace; a small speedup would make ArduPilot sleep),
  ``--home LAT,LON,ALT,YAW``, ``-w`` (fresh parameters every run);
* ``--defaults`` = ArduPilot's SITL rover defaults (``rover.parm``, if found beside the
  binary or in its ArduPilot checkout) then the project's boat file
  :data:`BOAT_PARAMS` (later files win);
* working directory = the run folder (``eeprom.bin``, ``logs/``, ``terrain/`` land there),
  stdout / stderr to ``ardurover.out`` / ``ardurover.err`` in it.

:meth:`ArduRover.stop` sends SIGTERM to the process group, then SIGKILL after a bound
(:class:`hil.child_process.FirmwareProcess`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from odrc.errors import ConfigError, check_range

from .child_process import FirmwareProcess, firmware_location

ENV_VAR = "ODRC_ARDUPILOT_ROVER"
#: The project's own boat parameters (package data).
BOAT_PARAMS = Path(__file__).resolve().parent / "params" / "ardurover-boat.parm"
#: Instances tried by :meth:`ArduRover.claim_instance` (ports 9003 + 10 N etc. stay below 65535).
MAX_INSTANCE = 200


def find_ardurover(path: str | os.PathLike | None = None) -> Path:
    """The ``ardurover`` binary: ``path`` if given, else ``$ODRC_ARDUPILOT_ROVER``.

    Raises
    ------
    ConfigError
        Neither is set, or the file is missing or not executable (one line).
    """
    p, src, path = firmware_location(
        path, ENV_VAR, f"ardurover: no binary given; pass --firmware PATH or set {ENV_VAR} to the path of "
                       "ArduPilot's SITL binary (build/sitl/bin/ardurover after ./waf rover)")
    if not p.is_file():
        raise ConfigError(f"{src} = {path!r}: no such file; expected the path of the ardurover SITL binary")
    if not os.access(p, os.X_OK):
        raise ConfigError(f"{src} = {path!r}: not executable; expected the path of the ardurover SITL binary")
    return p.resolve()


def rover_defaults_for(binary: Path) -> Path | None:
    """ArduPilot's own SITL rover defaults for ``binary``: ``rover.parm`` beside it, or
    ``Tools/autotest/default_params/rover.parm`` of the checkout it was built in
    (``<checkout>/build/sitl/bin/ardurover``); None if neither exists."""
    beside = binary.parent / "rover.parm"
    if beside.is_file():
        return beside
    for up in binary.parents[:4]:
        cand = up / "Tools" / "autotest" / "default_params" / "rover.parm"
        if cand.is_file():
            return cand
    return None


@dataclass(frozen=True)
class Home:
    """``--home``: WGS84 latitude, longitude (deg), altitude of the surface (m), heading (deg)."""

    lat_deg: float = 36.80
    lon_deg: float = -121.90
    alt_m: float = 0.0
    heading_deg: float = 0.0

    def __post_init__(self) -> None:
        check_range("home.lat_deg", self.lat_deg, -90.0, 90.0)
        check_range("home.lon_deg", self.lon_deg, -180.0, 180.0)
        check_range("home.alt_m", self.alt_m, -1000.0, 10000.0)
        check_range("home.heading_deg", self.heading_deg, -360.0, 360.0)

    def arg(self) -> str:
        return f"{self.lat_deg:.7f},{self.lon_deg:.7f},{self.alt_m:.2f},{self.heading_deg % 360.0:.1f}"


class ArduRover(FirmwareProcess):
    """One ``ardurover`` child process (module docstring).

    :meth:`stop` (:class:`hil.child_process.FirmwareProcess`): ardurover acts on SIGTERM
    between two JSON frames only: while its physics answers it exits cleanly (code 0) within
    a few frames, but blocked in its receive loop it never does (measured), so the caller
    passes ``keep_alive`` (:meth:`hil.ardupilot_json.ArduPilotJson.keep_alive`) to keep the
    frames going meanwhile.

    Parameters
    ----------
    binary : path of ardurover (see :func:`find_ardurover`).
    run_dir : folder to run in (created).
    json_port : our UDP port for servo packets (``--sim-port-out``).
    mavlink_port : our TCP listener for its SERIAL1 (``--serial1 tcpclient:127.0.0.1:PORT``; SERIAL0 is
        ``none``, see the module docstring).
    rate_hz : ``--rate`` (integer Hz; the physics rate).
    home : ``--home``.
    speedup : ``--speedup``.
    extra_defaults : parameter files loaded between ArduPilot's rover defaults and ours.
    use_rover_defaults : load ArduPilot's ``rover.parm`` when found (:func:`rover_defaults_for`).
    """

    def __init__(self, binary: Path, run_dir: str | os.PathLike, *, json_port: int, mavlink_port: int,
                 rate_hz: int, home: Home = Home(), speedup: float = 1000.0,
                 extra_defaults: tuple[Path, ...] = (), use_rover_defaults: bool = True) -> None:
        self.binary = Path(binary)
        self.run_dir = Path(run_dir)
        if not (isinstance(rate_hz, int) and 10 <= rate_hz <= 10000):
            raise ConfigError(f"rate_hz = {rate_hz!r}: expected a whole number of Hz in 10..10000")
        check_range("speedup", speedup, 0.0, 1e6, low_open=True)
        for name, port in (("json_port", json_port), ("mavlink_port", mavlink_port)):
            if not (isinstance(port, int) and 1 <= port <= 65535):
                raise ConfigError(f"{name} = {port!r}: expected 1..65535")
        self.json_port, self.mavlink_port, self.rate_hz = json_port, mavlink_port, rate_hz
        self.home, self.speedup = home, float(speedup)
        defaults = []
        if use_rover_defaults:
            rd = rover_defaults_for(self.binary)
            if rd is not None:
                defaults.append(rd)
        defaults += [Path(p) for p in extra_defaults]
        defaults.append(BOAT_PARAMS)
        for p in defaults:
            if "," in str(p):
                raise ConfigError(f"defaults file {str(p)!r}: a path with a comma cannot be passed to --defaults")
        self.defaults = tuple(defaults)

    def command(self, instance: int) -> list[str]:
        """The command line for instance ``instance``."""
        return [str(self.binary), "--model", "JSON:127.0.0.1", "--speedup", f"{self.speedup:g}",
                "--rate", str(self.rate_hz), "-I", str(instance), "--home", self.home.arg(),
                "--defaults", ",".join(str(p) for p in self.defaults), "-w",
                "--sim-port-out", str(self.json_port),
                "--serial0", "none", "--serial1", f"tcpclient:127.0.0.1:{self.mavlink_port}"]  # why: module docstring

    name = "ardurover"
    console_label = "stderr line"
    kind = "ardurover"
    max_instance = MAX_INSTANCE

    @property
    def stdout_path(self) -> Path:
        return self.run_dir / "ardurover.out"

    @property
    def stderr_path(self) -> Path:
        return self.run_dir / "ardurover.err"

    def start(self) -> "ArduRover":
        """Start the process (its own process group); returns self."""
        if self.proc is not None:
            return self
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.instance = self.claim_instance()
        cmd = self.command(self.instance.n)
        (self.run_dir / "ardurover.cmd").write_text(" ".join(cmd) + "\n")
        try:
            self.spawn(cmd, cwd=self.run_dir, what=str(self.binary))
        except ConfigError:
            self.instance.release()
            self.instance = None
            raise
        return self
