"""Our MAVLink autopilot as the run loop's rudder source: the bridge + ``odrc autopilot`` as a child.

``odrc run --controller mavlink``: a :class:`hil.firmware_source.ChildSource` (no warm-up: our
autopilot steers from its first answer) whose link is the bridge (:class:`hil.bridge.HilBridge`,
strict lockstep, a free loopback port) and whose child is ``sys.executable -m hil autopilot
--connect tcp:127.0.0.1:PORT ...`` (:class:`AutopilotProcess`), started once the port is bound
(the bridge's ``on_open``), its output in ``autopilot.log``.  At the end (``metrics``, which the
loop calls before ``finish``) the bridge closes the link, the autopilot exits by itself (waited
for up to 10 s, then SIGTERM, then SIGKILL), and its exit code goes into the metrics the loop
writes: ``metrics.json`` is written once.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any, Sequence, TextIO

from .bridge import BridgeConfig, HilBridge
from .child_process import FirmwareProcess
from .firmware_source import ChildSource
from .link import LinkClosed


class AutopilotProcess(FirmwareProcess):
    """``odrc autopilot`` as a child process: in our process group (Ctrl-C reaches it too), stdout
    and stderr interleaved in ``autopilot.log``; :meth:`stop` first waits for it to exit by itself."""

    name = "autopilot"
    own_group = False
    exit_wait_s = 10.0
    stop_timeout_s = 5.0

    def __init__(self, cmd: Sequence[str], log_path: Path) -> None:
        self.cmd = list(cmd)
        self.log_path = Path(log_path)

    @property
    def stdout_path(self) -> Path:
        return self.log_path

    @property
    def stderr_path(self) -> Path:
        return self.log_path

    def start(self) -> "AutopilotProcess":
        if self.proc is None:
            self.spawn(self.cmd, cwd=Path.cwd(), what=self.cmd[0])
        return self


class AutopilotSource(ChildSource):
    """The bridge and our autopilot in a child process (module docstring).

    Parameters
    ----------
    config : the bridge's options (a free loopback port: ``port=0``).
    command : the autopilot's command line without ``--connect`` (added once the port is bound).
    log_path : ``autopilot.log``.
    one_cpu : the bridge (this thread) and the autopilot on one CPU for the run.
    autopilot_cpu : recorded in the metrics (``same`` or ``any``).
    """

    name = "autopilot"
    metrics_key = "autopilot"

    def __init__(self, config: BridgeConfig, command: Sequence[str], log_path: Path, *, one_cpu: bool,
                 autopilot_cpu: str, stream: TextIO | None = None) -> None:
        super().__init__(one_cpu=one_cpu, stream=stream)
        self.command = list(command)
        self.log_path = Path(log_path)
        self.autopilot_cpu = autopilot_cpu
        self.link = HilBridge(config, stream=self.stream, on_open=self._start_child)
        self.extra_columns = self.link.extra_columns
        self.swallowed = tuple(self.link.swallowed) + (LinkClosed,)

    def prepare(self, plant, setup):
        return self.link.prepare(plant, setup)

    def make_firmware(self, out_dir: Path) -> AutopilotProcess:
        return AutopilotProcess(self.command, self.log_path)

    def start(self, out_dir: Path, stop: Any = None) -> None:
        """Pin the CPU, then the bridge: it binds, starts the autopilot (``on_open``), waits for it."""
        self.firmware = self.make_firmware(Path(out_dir))
        self.cpu = self._stack.enter_context(self._pin())
        self.connect(out_dir, stop)

    def _pin(self):
        from .placement import shared_cpu

        return shared_cpu(self.one_cpu)

    def _start_child(self, port: int) -> None:
        self.firmware.cmd = self.command + ["--connect", f"tcp:127.0.0.1:{port}"]
        self.firmware.start()

    def exchange(self, meas, k: int, last: bool) -> float:
        rudder = self.link.exchange(meas, k, last)
        if self.link.link is None and not last:
            # the autopilot closed the link: if it exited (its controller failed, say), the run
            # ends with status error and its last line, as a failing in-process controller does
            why = self.gone(2.0)
            if why is not None:
                raise LinkClosed(why)
        return rudder

    def row(self, meas):
        return self.link.row(meas)

    def metrics(self, wall_s: float) -> dict[str, Any]:
        """The bridge's entries, ``autopilot_cpu``, the ``shared_cpu`` used and
        ``autopilot_exit_code``: the bridge's link is closed here, so the autopilot ends (by
        itself, or stopped) and how it ended is in the metrics the loop writes, once.
        (``finish`` then finishes the bridge and finds the child stopped.)"""
        m = self.link.metrics(wall_s)
        m.update({"autopilot_cpu": self.autopilot_cpu, "shared_cpu": self.cpu})
        self.link.close()                        # the autopilot exits when its link closes
        fw = self.firmware
        if fw is not None and fw.proc is not None:
            fw.stop()
            m["autopilot_exit_code"] = fw.proc.returncode
        return m

    def firmware_exit(self) -> dict[str, Any]:
        return {}


def autopilot_command(sc_path: Path, *, state: str, controller: str, gcs: str | None, spin_us: float,
                      seed: int | None, signing_key_file: str | None) -> list[str]:
    """``python -m hil autopilot ...`` for ``odrc run --controller mavlink`` (without ``--connect``)."""
    cmd = [sys.executable, "-m", "hil", "autopilot", "--scenario", str(sc_path), "--state", state,
           "--controller", controller, "--gcs", gcs or "none", "--connect-timeout", "60", "--spin-us", str(spin_us)]
    if seed is not None:
        cmd += ["--seed", str(seed)]
    if signing_key_file:
        cmd += ["--signing-key", str(signing_key_file)]
    return cmd
