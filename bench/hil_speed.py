"""Strict-lockstep round trips per second between the bridge and our autopilot, and the
real-time factor of a bridged run beside the in-process run's.

Run: ``python bench/hil_speed.py [--scenario paper] [--seconds 60] [--repeat 3] [--spin-us 0]``

Measured, each the best of ``--repeat`` runs, one after the other on this machine:

* in-process: ``odrc run`` (:func:`odrc.runner.run_scenario`), controller ``odrc``;
* bridged, ``--state truth`` and ``--state estimated``: :func:`hil.cli.run_mavlink`, i.e. the
  bridge in this process and ``python -m hil autopilot`` in a second one, over loopback TCP
  with ``TCP_NODELAY``, strict lockstep (one HIL_SENSOR -> one HIL_ACTUATOR_CONTROLS per
  4 ms physics step), both on one CPU (``autopilot_cpu="same"``, the default).  Round
  trips/s = answered steps / wall time of the run (all of it: physics, sensor synthesis,
  logging and both processes' MAVLink work);
* bridged truth with ``autopilot_cpu="any"`` (the OS places the two processes): what the
  shared CPU buys;
* baseline: a bare TCP ping-pong of HIL_SENSOR-sized and HIL_ACTUATOR_CONTROLS-sized
  packets between two processes (no MAVLink, no physics): the ceiling of the transport,
  free and with both processes on one CPU.

Prints the numbers and the ratios bridged / in-process, round trips / the 2,000/s goal, and
same CPU / any CPU, and each run's rms heading error (the same from run to run: a check that
the speed was not bought with a different result).
The machine's load average is printed too: on a shared machine the numbers move with it.
"""

from __future__ import annotations

import argparse
import os
import socket
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

GOAL_RT_S = 2000.0


def ping_pong(n: int = 20000, one_cpu: bool = False) -> float:
    """Round trips/s of a bare TCP ping-pong (77-byte / 93-byte packets) between two processes."""
    from hil.placement import shared_cpu

    with shared_cpu(one_cpu):            # the forked child inherits the mask
        return _ping_pong(n)


def _ping_pong(n: int) -> float:
    srv = socket.socket()
    srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    port = srv.getsockname()[1]
    pid = os.fork()
    if pid == 0:  # child: the "autopilot"
        c = socket.socket()
        c.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        c.connect(("127.0.0.1", port))
        reply = b"a" * 93
        while c.recv(4096):
            c.sendall(reply)
        os._exit(0)
    s, _ = srv.accept()
    s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    msg = b"s" * 77
    t0 = time.perf_counter()
    for _ in range(n):
        s.sendall(msg)
        s.recv(4096)
    dt = time.perf_counter() - t0
    s.close()
    srv.close()
    os.waitpid(pid, 0)
    return n / dt


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--seconds", type=float, default=60.0, help="simulated seconds per run")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--spin-us", type=float, default=0.0, help="busy-poll of both sides (hil --spin-us)")
    args = ap.parse_args(argv)
    os.environ.setdefault("MPLBACKEND", "Agg")

    from hil.cli import run_mavlink
    from odrc.runner import run_scenario
    from odrc.scenario import load_scenario

    sc = load_scenario(args.scenario)
    print(f"scenario {sc.name}, {args.seconds:g} s simulated per run, best of {args.repeat}; "
          f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    best: dict[str, dict] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.repeat):
            r = run_scenario(sc, controller="odrc", duration_s=args.seconds, out_dir=Path(tmp) / f"in{i}",
                             plots=False, progress=False)
            m = {"rtf": r.metrics["rtf"], "rt_s": None, "rms_psi_e": r.metrics["rms_psi_e"]}
            if "in-process" not in best or m["rtf"] > best["in-process"]["rtf"]:
                best["in-process"] = m
            # a busy-polling side would hold the one CPU its peer needs: with --spin-us, any CPU only
            runs = (("truth", "same"), ("estimated", "same"), ("truth", "any")) if args.spin_us == 0 else \
                (("truth", "any"), ("estimated", "any"))
            for state, cpu in runs:
                devnull = open(os.devnull, "w")
                h = run_mavlink(sc, state=state, duration_s=args.seconds, out_dir=Path(tmp) / f"{state}-{cpu}{i}",
                                plots=False, progress=False, spin_us=args.spin_us, autopilot_cpu=cpu,
                                stream=devnull)
                devnull.close()
                m = {"rtf": h.metrics["rtf"], "rt_s": h.metrics["round_trips_per_s"],
                     "timeouts": h.metrics["faults"]["lockstep_timeouts"], "rms_psi_e": h.metrics["rms_psi_e"]}
                key = f"bridged {state}" + (", any CPU" if cpu == "any" else "")
                if key not in best or m["rt_s"] > best[key]["rt_s"]:
                    best[key] = m
        pp = max(ping_pong() for _ in range(args.repeat))
        pp_one = max(ping_pong(one_cpu=True) for _ in range(args.repeat))
    base = best["in-process"]["rtf"]
    print(f"{'run':<24} {'round trips/s':>14} {'RTF':>9} {'RTF / in-process':>17} {'rt/s / 2000':>12}")
    for key, m in best.items():
        rt = "" if m["rt_s"] is None else f"{m['rt_s']:.0f}"
        goal = "" if m["rt_s"] is None else f"{m['rt_s'] / GOAL_RT_S:.2f}"
        print(f"{key:<24} {rt:>14} {m['rtf']:>9.2f} {m['rtf'] / base:>17.3f} {goal:>12}")
    print(f"{'bare TCP ping-pong':<24} {pp:>14.0f} {'':>9} {'':>17} {pp / GOAL_RT_S:>12.2f}")
    print(f"{'  same, one CPU':<24} {pp_one:>14.0f} {'':>9} {'':>17} {pp_one / GOAL_RT_S:>12.2f}")
    if "bridged truth" in best:
        same, free = best["bridged truth"]["rt_s"], best["bridged truth, any CPU"]["rt_s"]
        print(f"one CPU / any CPU: bridged truth x{same / free:.2f}, bare ping-pong x{pp_one / pp:.2f}")
    # the result, not the speed: strict lockstep makes it the same on every run and machine
    print("rms psi_e (rad): " + ", ".join(f"{k} {m['rms_psi_e']:.6f}" for k, m in best.items()))
    print("lockstep timeouts: " + ", ".join(f"{k} {m.get('timeouts', 0)}" for k, m in best.items() if m["rt_s"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
