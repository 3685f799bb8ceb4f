"""Command line of the HIL bridge: ``odrc hil``, ``odrc autopilot``, and ``run_mavlink`` for
``odrc run --controller mavlink``.

Wiring (odrc/cli.py, the one odrc module that imports hil)::

    from hil.cli import MAVLINK_PILOT, add_hil_commands
    add_run_commands(sub, peers=(MAVLINK_PILOT,))   # odrc run --controller mavlink [--state ...]
    add_hil_commands(sub)                           # registers 'hil' and 'autopilot' (handler= set)
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any, Sequence, TextIO

from odrc.cli_common import PeerPilot, add_scenario_argument, check_controllers, check_duration, report_errors
from odrc.controllers.registry import AUTOPILOT_NAMES, check_name
from odrc.errors import ConfigError

from . import bridge_defaults as D
from .placement import AUTOPILOT_CPU_CHOICES, check_autopilot_cpu

#: What our autopilot may see (:data:`hil.autopilot.STATES`; from :mod:`hil.bridge_defaults`,
#: so that building the parser does not import pymavlink, nor do the defaults below).
STATE_CHOICES = D.AUTOPILOT_STATES
DEFAULT_LISTEN = f"tcp:127.0.0.1:{D.PX4_SIM_PORT}"
DEFAULT_GCS = "udp:127.0.0.1:14550"
DEFAULT_JSON_LISTEN = "udp:127.0.0.1:9002"
#: Simulator protocols of ``odrc hil``.
PROTOCOLS = ("px4", "ardupilot-json")
#: ``odrc hil`` options of PX4's simulator protocol (MAVLink, sensors, lockstep): with
#: ``--protocol ardupilot-json`` they are refused rather than silently ignored (argparse dests).
PX4_ONLY_OPTIONS = ("signing_key", "steering_channel", "steering_reversed", "mag_field", "no_px4_fifo_rounding",
                    "spin_us", "lockstep",
                    "timeout", "bound_ms", "first_actuator_wait", "failsafe", "failsafe_timeout", "speed", "no_wait",
                    "connect_timeout", "throttle_channel", "noise", "origin", "log_period", "no_tlog")


# -- scenario passing -------------------------------------------------------------------------
def load_any_scenario(name_or_path: str):
    """A shipped name, a TOML file, or a JSON dump written by :func:`write_scenario_json`."""
    from odrc.scenario import load_scenario, scenario_from_dict

    if str(name_or_path).endswith(".json"):
        try:
            raw = json.loads(Path(name_or_path).read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise ConfigError(f"--scenario = {name_or_path!r}: cannot read the JSON scenario ({exc})") from None
        return scenario_from_dict(raw, source=str(name_or_path))
    return load_scenario(name_or_path)


def scenario_as_dict(sc) -> dict:
    """The scenario's values (file units) as a dict :func:`odrc.scenario.scenario_from_dict` accepts."""
    raw: dict[str, Any] = {}
    for sec, vals in sc.sections.items():
        clean = {k: (list(map(list, v)) if k == "steps" and v is not None else v)
                 for k, v in vals.items() if v is not None}
        if sec == "":
            raw.update(clean)
        else:
            raw[sec] = clean
    raw.setdefault("name", sc.name)
    return raw


def write_scenario_json(sc, path: str | Path) -> Path:
    p = Path(path)
    p.write_text(json.dumps(scenario_as_dict(sc), indent=1), encoding="utf-8")
    return p


# -- option parsing helpers -------------------------------------------------------------------
def _origin(text: str):
    from .frames import GeoOrigin

    try:
        lat, lon = (float(x) for x in text.split(","))
    except ValueError:
        raise ConfigError(f"--origin = {text!r}: expected LAT,LON in degrees") from None
    if not (-90 <= lat <= 90 and -180 <= lon <= 180):
        raise ConfigError(f"--origin = {text!r}: expected latitude in [-90, 90] and longitude in [-180, 180]")
    return GeoOrigin(lat, lon, 0.0, f"{lat:.4f}, {lon:.4f}")


def _channels(args) -> Any:
    from .protocol import ChannelMap

    return ChannelMap(steering=args.steering_channel, throttle=getattr(args, "throttle_channel", D.THROTTLE_CHANNEL),
                      steering_reversed=args.steering_reversed)


def _signing(args) -> bytes | None:
    from .link import load_signing_key

    return load_signing_key(args.signing_key) if args.signing_key else None


def _mag(args, default: str = "px4"):
    """``--mag-field``: px4 (PX4's own table at ``--origin``), wmm (WMM2025 at Monterey Bay) or N,E,D."""
    from .frames import GeoOrigin
    from .sensors import mag_field_for

    origin = _origin(args.origin) if getattr(args, "origin", None) else GeoOrigin()
    return mag_field_for(args.mag_field or default, origin)


def _spin(args) -> float:
    if not (0.0 <= args.spin_us <= 1e6):
        raise ConfigError(f"--spin-us = {args.spin_us}: expected 0..1000000 microseconds")
    return args.spin_us * 1e-6


def _common(p: argparse.ArgumentParser) -> None:
    add_scenario_argument(p)
    p.add_argument("--allow-remote", action="store_true",
                   help="allow a non-loopback address (prints a warning; consider --signing-key)")
    p.add_argument("--signing-key", metavar="FILE", default=None,
                   help="MAVLink 2 signing: 64 hex digits or a passphrase (SHA-256); unsigned input is refused")
    p.add_argument("--seed", type=int, default=None, metavar="N", help="run seed (waves, current, sensor noise)")
    p.add_argument("--steering-channel", type=int, default=D.STEERING_CHANNEL, metavar="I",
                   help="index of steering in HIL_ACTUATOR_CONTROLS.controls (default 0: PWM_MAIN_FUNC1 = 201)")
    p.add_argument("--steering-reversed", action="store_true", help="negate the steering (like PWM_MAIN_REV bit)")
    p.add_argument("--mag-field", default=None, metavar="px4|wmm|N,E,D",
                   help="geomagnetic field: px4 = PX4's own world-magnetic-model table at --origin (what its "
                        "EKF2 expects; default of odrc hil), wmm = WMM2025 at Monterey Bay, 2026.0 (default of "
                        "odrc autopilot, whose estimator adds its declination), or N,E,D in gauss")
    p.add_argument("--no-px4-fifo-rounding", action="store_true",
                   help="send the gyro and accelerometer as synthesized; by default each is moved half a step "
                        "of PX4's int16 IMU FIFO away from zero, so that PX4's truncation into it rounds "
                        "(docs/px4.md, 'The gyro PX4 integrates')")
    p.add_argument("--spin-us", type=float, default=0.0, metavar="US",
                   help="busy-poll the link this long before sleeping (lower lockstep latency on VMs, more CPU)")


def add_hil_commands(sub: argparse._SubParsersAction) -> None:
    """Register ``odrc hil`` and ``odrc autopilot`` (each with ``handler=``)."""
    p = sub.add_parser("hil", help="serve the plant to PX4 SITL (or odrc autopilot) over MAVLink, or to ArduPilot SITL",
                       description="HIL bridge: the simulator side of PX4's simulator protocol "
                                   "(TCP server; HIL_SENSOR, HIL_GPS, HIL_STATE_QUATERNION out; "
                                   "HIL_ACTUATOR_CONTROLS in), or with --protocol ardupilot-json of ArduPilot's "
                                   "SITL JSON backend (UDP; the lockstep and sensor options are PX4's).")
    _common(p)
    p.add_argument("--protocol", choices=PROTOCOLS, default="px4",
                   help="px4 (default): PX4's simulator protocol, MAVLink over TCP; ardupilot-json: ArduPilot's "
                        "SITL JSON backend (servo packets in, JSON state out over UDP, lockstep on frame_count) "
                        "for an ArduPilot you start with --model JSON")
    p.add_argument("--listen", default=None, metavar="tcp:HOST:PORT|udp:HOST:PORT",
                   help=f"where to listen (default {DEFAULT_LISTEN} for px4, PX4 instance i connects to 4560+i; "
                        f"{DEFAULT_JSON_LISTEN} for ardupilot-json, instance i sends to 9002+10 i)")
    p.add_argument("--lockstep", choices=D.LOCKSTEP_MODES, default=D.LOCKSTEP,
                   help="strict: wait for an answer to every step; bounded (default): wait at most --bound-ms, "
                        "for PX4's rover that answers at 100 Hz; off: real time, no waiting")
    p.add_argument("--timeout", type=float, default=D.STRICT_TIMEOUT_S, metavar="S",
                   help=f"strict: longest wait for one answer (s, default {D.STRICT_TIMEOUT_S:g})")
    p.add_argument("--bound-ms", type=float, default=1e3 * D.BOUNDED_WAIT_S, metavar="MS",
                   help=f"bounded: longest wait (ms, default {1e3 * D.BOUNDED_WAIT_S:g})")
    p.add_argument("--first-actuator-wait", type=float, default=D.FIRST_ACTUATOR_WAIT_S, metavar="S",
                   help="per-step wait for a client's first actuator message (s, default 0: free-wheel)")
    p.add_argument("--failsafe", choices=D.FAILSAFES, default=D.FAILSAFE,
                   help=f"rudder while no valid command arrives (default {D.FAILSAFE})")
    p.add_argument("--failsafe-timeout", type=float, default=D.FAILSAFE_TIMEOUT_S, metavar="S",
                   help=f"simulated seconds without a valid command before the failsafe (default {D.FAILSAFE_TIMEOUT_S:g})")
    p.add_argument("--speed", type=float, default=D.SPEED_FACTOR, metavar="X",
                   help="pace of free-running phases (no client, PX4 booting, --lockstep off), x real time; "
                        "0 = as fast as possible")
    p.add_argument("--no-wait", action="store_true", help="start the physics without waiting for a client")
    p.add_argument("--connect-timeout", type=float, default=None, metavar="S",
                   help="give up if no client connects within S (default: wait)")
    p.add_argument("--throttle-channel", type=int, default=D.THROTTLE_CHANNEL, metavar="I",
                   help="throttle index (-1: none)")
    p.add_argument("--noise", type=float, default=1.0, metavar="SCALE",
                   help="sensor noise and bias scale (0 = perfect sensors, default 1)")
    p.add_argument("--origin", default=None, metavar="LAT,LON", help="geodetic origin (default Monterey Bay)")
    p.add_argument("--log-period", type=float, default=None, metavar="S",
                   help="log row period (default: the scenario's control period)")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="simulated seconds")
    p.add_argument("--out", default=None, metavar="DIR", help="output folder (default runs/<scenario>-hil-<time>)")
    p.add_argument("--no-tlog", action="store_true", help="do not write link.tlog")
    p.add_argument("--no-plots", action="store_true")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(handler=hil_main, px4_option_defaults={d: p.get_default(d) for d in PX4_ONLY_OPTIONS})

    p = sub.add_parser("autopilot", help="our heading autopilot as a MAVLink client of 'odrc hil'",
                       description="Plays PX4's side: connects (retrying), heartbeats, arms, answers every "
                                   "HIL_SENSOR with HIL_ACTUATOR_CONTROLS in lockstep; GCS link over UDP.")
    _common(p)
    p.add_argument("--connect", default=DEFAULT_LISTEN, metavar="tcp:HOST:PORT",
                   help=f"the bridge (default {DEFAULT_LISTEN})")
    p.add_argument("--controller", choices=AUTOPILOT_NAMES, default=None, metavar="NAME|MODULE:ATTR",
                   help=f"controller: {', '.join(AUTOPILOT_NAMES)}, or MODULE:ATTR (default: the scenario's, if "
                        "one of these, else odrc)")
    p.add_argument("--state", choices=STATE_CHOICES, default="truth",
                   help="truth: HIL_STATE_QUATERNION + odrc_truth array; estimated: HIL_SENSOR + HIL_GPS only")
    p.add_argument("--gcs", default=DEFAULT_GCS, metavar="udp:HOST:PORT|none",
                   help=f"ground station to send to (default {DEFAULT_GCS}; 'none' disables)")
    p.add_argument("--gcs-bind", default="127.0.0.1", metavar="HOST", help="local address of the GCS socket")
    p.add_argument("--no-arm", action="store_true", help="stay disarmed until a GCS arms (MAV_CMD_COMPONENT_ARM_DISARM)")
    p.add_argument("--connect-timeout", type=float, default=60.0, metavar="S")
    p.add_argument("--idle-timeout", type=float, default=10.0, metavar="S",
                   help="exit if the simulator sends nothing for S seconds")
    p.set_defaults(handler=autopilot_main)


def _check_port(text: str, name: str, scheme: str) -> tuple[str, int]:
    from .link import parse_endpoint

    sch, host, port = parse_endpoint(text, scheme, "127.0.0.1", 4560 if scheme == "tcp" else 14550, name)
    if sch not in (scheme, scheme + "in", scheme + "out"):
        raise ConfigError(f"{name} = {text!r}: expected a {scheme}: address")
    return host, port


def bridge_config_from_args(args) -> Any:
    from .bridge import BridgeConfig
    from .frames import GeoOrigin
    from .sensors import SensorNoise

    host, port = _check_port(args.listen or DEFAULT_LISTEN, "--listen", "tcp")
    if not (args.noise >= 0 and math.isfinite(args.noise)):
        raise ConfigError(f"--noise = {args.noise}: expected a scale >= 0")
    return BridgeConfig(host=host, port=port, allow_remote=args.allow_remote, lockstep=args.lockstep,
                        strict_timeout_s=args.timeout, bounded_wait_s=args.bound_ms / 1e3,
                        first_actuator_wait_s=args.first_actuator_wait, failsafe=args.failsafe,
                        failsafe_timeout_s=args.failsafe_timeout,
                        speed_factor=math.inf if args.speed == 0 else args.speed,
                        wait_for_peer=not args.no_wait, connect_timeout_s=args.connect_timeout,
                        channels=_channels(args), log_period_s=args.log_period,
                        noise=SensorNoise().scaled(args.noise), mag_field=_mag(args),
                        px4_fifo_rounding=not args.no_px4_fifo_rounding,
                        origin=_origin(args.origin) if args.origin else GeoOrigin(),
                        signing_key=_signing(args), tlog=not args.no_tlog, spin_s=_spin(args))


def hil_main(args) -> int:
    """Handler of ``odrc hil``."""
    from odrc.runner import summary_table

    sc = load_any_scenario(args.scenario)
    check_duration("--duration", args.duration)
    if args.protocol == "ardupilot-json":
        result = _serve_ardupilot_json(sc, args)
    else:
        result = _serve_px4(sc, args)
    if not args.quiet:
        print(summary_table(result))
    return 0 if result.status == "completed" else (130 if result.status == "interrupted" else 1)


def _serve_px4(sc, args):
    from .bridge import run_bridge

    cfg = bridge_config_from_args(args)
    return run_bridge(sc, cfg, duration_s=args.duration, out_dir=args.out, seed=args.seed,
                        plots=not args.no_plots, progress=False if args.quiet else None, controller_label="hil")


def _serve_ardupilot_json(sc, args):
    """``odrc hil --protocol ardupilot-json``: the plant behind ArduPilot's JSON backend."""
    from .ardupilot_json import JsonConfig
    from .ardupilot_source import ArduPilotJsonSource
    from .firmware_source import run_source
    from .link import parse_endpoint

    given = [d for d, default in args.px4_option_defaults.items() if getattr(args, d) != default]
    if given:
        raise ConfigError(f"--{given[0].replace('_', '-')}: applies to --protocol px4 only (ArduPilot's JSON "
                          "backend synthesises its sensors itself and runs in strict lockstep on frame_count)")
    scheme, host, port = parse_endpoint(args.listen or DEFAULT_JSON_LISTEN, "udp", "127.0.0.1", 9002, "--listen")
    if scheme not in ("udp", "udpin"):
        raise ConfigError(f"--listen = {args.listen!r}: expected a udp: address for --protocol ardupilot-json")
    source = ArduPilotJsonSource(JsonConfig(host=host, port=port, allow_remote=args.allow_remote))
    return run_source(sc, source, "ardupilot-json", duration_s=args.duration, out_dir=args.out, seed=args.seed,
                      plots=not args.no_plots, progress=False if args.quiet else None)


def autopilot_config_from_args(args, sc) -> Any:
    from .autopilot import AutopilotConfig

    host, port = _check_port(args.connect, "--connect", "tcp")
    gcs = None
    if args.gcs and args.gcs.lower() != "none":
        gcs = _check_port(args.gcs, "--gcs", "udp")
    name = args.controller
    if name is None:
        name = sc.sections["run"]["controller"]
        name = name if name in AUTOPILOT_NAMES else "odrc"
    return AutopilotConfig(host=host, port=port, allow_remote=args.allow_remote, controller=name, state=args.state,
                           auto_arm=not args.no_arm, connect_timeout_s=args.connect_timeout,
                           idle_timeout_s=args.idle_timeout, gcs=gcs, gcs_bind=args.gcs_bind,
                           signing_key=_signing(args), channels=_channels(args), mag_field=_mag(args, "wmm"),
                           spin_s=_spin(args))


def autopilot_main(args) -> int:
    """Handler of ``odrc autopilot``."""
    from .autopilot import MavlinkAutopilot

    sc = load_any_scenario(args.scenario)
    cfg = autopilot_config_from_args(args, sc)
    if cfg.allow_remote and not all(_is_lo(h) for h in (cfg.host, cfg.gcs_bind, *(cfg.gcs[:1] if cfg.gcs else ()))):
        print("odrc autopilot: WARNING: talking to a non-loopback address; anyone on that network can see and "
              "command the vehicle" + ("" if cfg.signing_key else " (no --signing-key)"), file=sys.stderr)
    return MavlinkAutopilot(sc, cfg, seed=args.seed).run()


def _is_lo(host: str) -> bool:
    from .link import is_loopback

    return is_loopback(host)


# -- odrc run --controller mavlink ------------------------------------------------------------
def run_mavlink(scenario, *, state: str = "truth", duration_s: float | None = None, out_dir: str | Path | None = None,
                seed: int | None = None, plots: bool = True, progress: bool | None = None,
                controller: str | None = None, lockstep: str = "strict", signing_key_file: str | None = None,
                noise_scale: float = 1.0, gcs: str | None = None, strict_timeout_s: float = 5.0,
                spin_us: float = 0.0, autopilot_cpu: str = "same", stream: TextIO | None = None):
    """Run ``scenario`` with our autopilot in a second process over MAVLink (``odrc run --controller mavlink``).

    Starts the bridge in this process on a free loopback port (strict lockstep by default),
    then ``sys.executable -m hil autopilot --connect tcp:127.0.0.1:PORT --state STATE ...``
    as a child; the child's output goes to ``autopilot.log`` in the output folder.  Writes the
    usual ``log.csv``, ``metrics.json`` and figures, plus ``link.tlog`` and ``scenario.json``
    (the exact scenario both processes ran).  Ctrl-C / SIGTERM: both processes stop, every
    log is kept, status ``interrupted``.

    Parameters
    ----------
    scenario : odrc.scenario.Scenario
    state : "truth" | "estimated"
        What the autopilot sees (see :mod:`hil.autopilot`).
    controller : "odrc" | "lqr" | "pid", optional
        Default the scenario's ``run.controller`` if it is one of these, else ``odrc``.
    gcs : "udp:HOST:PORT", optional
        Ground-station link of the autopilot (default none).
    autopilot_cpu : "same" | "any"
        ``same``: the bridge (this thread) and the autopilot share one CPU for the run
        (:func:`hil.placement.shared_cpu`; strict lockstep alternates, and a cross-CPU
        hand-off is slow on VMs); ``any``: leave placement to the OS.  metrics.json records
        ``autopilot_cpu`` and the ``shared_cpu`` used (null for none).  ``same`` needs
        ``spin_us = 0``: a busy-polling side would hold the CPU its peer needs.

    Returns
    -------
    odrc.runner.RunResult
    """
    from odrc.runner import default_out_dir

    from .autopilot import STATES
    from .autopilot_source import AutopilotSource, autopilot_command
    from .bridge import BridgeConfig, raise_no_client
    from .firmware_source import run_source
    from .link import load_signing_key
    from .sensors import EARTH_FIELD, SensorNoise

    if state not in STATES:
        raise ConfigError(f"--state = {state!r}: expected one of {', '.join(STATES)}")
    check_autopilot_cpu(autopilot_cpu)
    if spin_us > 0 and autopilot_cpu == "same":
        raise ConfigError(f"spin_us = {spin_us:g} with autopilot_cpu = 'same': a busy-polling side would hold the "
                          f"CPU its peer needs; expected spin_us = 0, or autopilot_cpu = 'any'")
    name = controller or scenario.sections["run"]["controller"]
    if name not in AUTOPILOT_NAMES:
        if controller is not None:
            check_name("controller", controller, AUTOPILOT_NAMES)
        name = "odrc"
    check_controllers([name], [scenario])    # a bad plug-in is refused here, not in the child
    out = Path(out_dir) if out_dir is not None else default_out_dir(scenario, f"mavlink-{state}")
    out.mkdir(parents=True, exist_ok=True)
    sc_path = write_scenario_json(scenario, out / "scenario.json")
    key = load_signing_key(signing_key_file) if signing_key_file else None
    cfg = BridgeConfig(host="127.0.0.1", port=0, lockstep=lockstep, strict_timeout_s=strict_timeout_s,
                       first_actuator_wait_s=strict_timeout_s, connect_timeout_s=60.0,
                       noise=SensorNoise().scaled(noise_scale), signing_key=key, spin_s=spin_us * 1e-6,
                       mag_field=EARTH_FIELD,    # our autopilot's estimator adds WMM2025's declination
                       px4_fifo_rounding=False)  # and reads the floats
    cmd = autopilot_command(sc_path, state=state, controller=name, gcs=gcs, spin_us=spin_us, seed=seed,
                            signing_key_file=signing_key_file)
    source = AutopilotSource(cfg, cmd, out / "autopilot.log", one_cpu=autopilot_cpu == "same",
                             autopilot_cpu=autopilot_cpu, stream=stream)
    return raise_no_client(run_source(scenario, source, f"mavlink-{name}-{state}", duration_s=duration_s,
                                      out_dir=out, seed=seed, plots=plots, progress=progress, stream=stream))


# -- the peer pilot odrc run offers ----------------------------------------------------------
def _add_mavlink_run_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--state", choices=STATE_CHOICES, default="truth",
                   help="with --controller mavlink: what the autopilot sees")
    p.add_argument("--autopilot-cpu", choices=AUTOPILOT_CPU_CHOICES, default="same",
                   help="with --controller mavlink: same = the autopilot shares the bridge's CPU (strict "
                        "lockstep alternates; about 2x the round trips on a VM), any = the OS decides")
    p.add_argument("--autopilot-controller", choices=AUTOPILOT_NAMES, default=None, metavar="NAME|MODULE:ATTR",
                   help=f"with --controller mavlink: what our autopilot flies: {', '.join(AUTOPILOT_NAMES)}, or "
                        "MODULE:ATTR (default: the scenario's run.controller if it can, else odrc)")


def _run_mavlink_from_args(sc, args: argparse.Namespace):
    return run_mavlink(sc, state=args.state, duration_s=args.duration, out_dir=args.out, seed=args.seed,
                       plots=not args.no_plots, progress=None if not args.quiet else False,
                       autopilot_cpu=args.autopilot_cpu, controller=args.autopilot_controller)


#: ``odrc run --controller mavlink``: our autopilot in a second process over MAVLink.
MAVLINK_PILOT = PeerPilot("mavlink", "our autopilot in a second process over MAVLink",
                          _add_mavlink_run_options, _run_mavlink_from_args)


def _add_firmware_option(p: argparse.ArgumentParser) -> None:
    """``--firmware``, one option for every firmware pilot (the one that runs reads it)."""
    try:
        p.add_argument("--firmware", metavar="PATH", default=None,
                       help="with --controller ardupilot: the ardurover binary (default: $ODRC_ARDUPILOT_ROVER); "
                            "with --controller px4: PX4's SITL build folder, bin/px4 and etc/ (default: $ODRC_PX4_DIR)")
    except argparse.ArgumentError:
        pass        # the other firmware pilot has added it to this parser


def _add_ardupilot_run_options(p: argparse.ArgumentParser) -> None:
    _add_firmware_option(p)


def _run_ardupilot_from_args(sc, args: argparse.Namespace):
    from .ardupilot_source import run_ardupilot

    return run_ardupilot(sc, firmware=args.firmware, duration_s=args.duration, out_dir=args.out, seed=args.seed,
                         plots=not args.no_plots, progress=None if not args.quiet else False)


def _run_ardupilot_case(sc, **kw):
    """``odrc compare / regress / sweep`` runs of ardupilot (module level: pickled by reference
    into their worker processes; each call starts its own ardurover instance and ports)."""
    from .ardupilot_source import run_ardupilot_case

    return run_ardupilot_case(sc, **kw)


#: ``odrc run --controller ardupilot``: ArduPilot Rover SITL as a child process (JSON physics link).
ARDUPILOT_PILOT = PeerPilot("ardupilot", "ArduPilot Rover SITL (ardurover) in GUIDED, started as a child process",
                            _add_ardupilot_run_options, _run_ardupilot_from_args, run_case=_run_ardupilot_case)


def _add_px4_run_options(p: argparse.ArgumentParser) -> None:
    _add_firmware_option(p)
    p.add_argument("--px4-ulog", choices=("on", "off"), default="on",
                   help="with --controller px4: PX4's own ULog in <out>/px4/work/log (on, default) or SDLOG_MODE -1")


def _run_px4_from_args(sc, args: argparse.Namespace):
    from .px4_source import run_px4

    return run_px4(sc, firmware=args.firmware, duration_s=args.duration, out_dir=args.out, seed=args.seed,
                   plots=not args.no_plots, progress=None if not args.quiet else False,
                   ulog=getattr(args, "px4_ulog", "on") == "on")


def _run_px4_case(sc, **kw):
    """``odrc compare / regress / sweep`` runs of px4 (module level: pickled by reference into
    their worker processes; each call starts its own PX4 instance and ports; no ULog).

    Settled on every step (``settle="always"``: each step waits until no PX4 thread runs), not
    only in the warm-up as ``odrc run`` is: about 2 to 5 in 100 fast runs on a loaded machine
    parted from the others (PX4's estimate first, 60 s in, no lockstep fault counted), which a
    regression judged to 0.1 % must not see; a settled run gives the same log as the fast
    runs that did not part (docs/px4.md, "Repeatable runs"), at about a third of their speed."""
    from .px4_source import run_px4

    return run_px4(sc, ulog=False, settle="always", **kw)


#: ``odrc run --controller px4``: PX4 SITL as a child process in Offboard (PX4's simulator protocol).
PX4_PILOT = PeerPilot("px4", "PX4 SITL (bin/px4, Ackermann rover stack) in Offboard, started as a child process",
                      _add_px4_run_options, _run_px4_from_args, run_case=_run_px4_case)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m hil hil|autopilot ...``: the two commands without odrc's own CLI (same exit codes)."""
    parser = argparse.ArgumentParser(prog="python -m hil", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    add_hil_commands(sub)
    args = parser.parse_args(argv)
    return report_errors(args.handler, args)
