"""A firmware as a child process: instance locks, its own process group, its console, its stop.

What every child a run starts (:mod:`hil.ardupilot_firmware` for ArduPilot,
:mod:`hil.px4_firmware` for PX4, :class:`hil.autopilot_source.AutopilotProcess` for our own
autopilot) needs the same way:

* :meth:`FirmwareProcess.claim_instance` (the one :func:`claim_instance`): the lowest
  instance number no other odrc run holds, by an exclusive ``flock`` on
  ``odrc-<kind>-<N>.lock`` in the temp folder (held for the life of the process, so parallel
  runs get different ports);
* :class:`FirmwareProcess`: start the command in its own session (process group) with
  stdout / stderr to files in the run folder, say why it ended (exit code or signal and the
  last console line), and stop it: SIGTERM to the group, SIGKILL after a bound, then
  SIGKILL to whatever is left in the group (helpers a firmware forks).
"""

from __future__ import annotations

import fcntl
import os
import signal
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Callable, Sequence

from odrc.errors import ConfigError


def firmware_location(path: str | os.PathLike | None, env_var: str, missing: str) -> tuple[Path, str, str]:
    """Where a firmware is: ``path`` (from ``--firmware``) if given, else ``$env_var``.

    Returns the path (``~`` expanded), where it came from (``--firmware`` or the variable's
    name) and the text as given, for the caller's one-line errors; raises
    :class:`ConfigError` with ``missing`` when neither is set."""
    src = "--firmware"
    if path is None:
        path = os.environ.get(env_var) or None
        src = env_var
    if path is None:
        raise ConfigError(missing)
    return Path(path).expanduser(), src, str(path)


class InstanceLock:
    """An exclusive ``flock`` on one instance number's lock file; :meth:`release` frees it."""

    def __init__(self, n: int, fh) -> None:
        self.n, self._fh = n, fh

    def release(self) -> None:
        if self._fh is not None:
            try:
                fcntl.flock(self._fh, fcntl.LOCK_UN)
            finally:
                self._fh.close()
                self._fh = None


def claim_instance(kind: str, max_instance: int, first: int = 0,
                   usable: Callable[[int], bool] | None = None) -> InstanceLock:
    """The lowest instance number in ``first .. max_instance - 1`` that no other odrc run holds
    for ``kind`` (and for which ``usable(n)``, if given, is true)."""
    folder = Path(tempfile.gettempdir())
    for n in range(first, max_instance):
        fh = open(folder / f"odrc-{kind}-{n}.lock", "a+")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            continue
        lock = InstanceLock(n, fh)
        if usable is None or usable(n):
            return lock
        lock.release()
    raise ConfigError(f"{kind} instance: all of {first}..{max_instance - 1} are in use by other runs")


class FirmwareProcess:
    """A firmware child process; subclasses set the paths and build the command.

    Attributes
    ----------
    name : str
        What the messages call it (``ardurover``, ``px4``).
    console_label : str
        How :meth:`exit_reason` names the line it quotes (``stderr line``, ``console line``).
    instance : InstanceLock or None
        Released by :meth:`stop`.
    """

    name = "firmware"
    console_label = "console line"
    stop_timeout_s = 2.0
    #: wall seconds :meth:`stop` first waits for the process to end by itself (our autopilot
    #: exits when the bridge closes its link)
    exit_wait_s = 0.0
    #: its own session and process group (signals go to the group); False: a plain child,
    #: in our process group (Ctrl-C reaches it too), signalled alone
    own_group = True
    #: the lock files' name (``odrc-<kind>-<N>.lock``) and the instances tried by
    #: :meth:`claim_instance`; set by each firmware that takes an instance number
    kind = "firmware"
    max_instance = 0

    proc: subprocess.Popen | None = None
    instance: InstanceLock | None = None

    @classmethod
    def claim_instance(cls, first: int = 0, usable: Callable[[int], bool] | None = None) -> InstanceLock:
        """The lowest instance number >= ``first`` (below :attr:`max_instance`) that no other
        odrc run holds for :attr:`kind` and for which ``usable(n)``, if given, is true."""
        return claim_instance(cls.kind, cls.max_instance, first, usable)

    @property
    def stdout_path(self) -> Path:
        raise NotImplementedError

    @property
    def stderr_path(self) -> Path:
        raise NotImplementedError

    #: the files :meth:`exit_reason` quotes the last line of, the first non-empty one wins
    def console_paths(self) -> Sequence[Path]:
        return (self.stderr_path,)

    def spawn(self, cmd: Sequence[str], *, cwd: Path, env: dict | None = None, what: str) -> None:
        """Start ``cmd`` (in its own session if :attr:`own_group`), stdout / stderr to
        :attr:`stdout_path` / :attr:`stderr_path` (one file, interleaved, when they are the same).

        ``what``: the path named by the one-line :class:`ConfigError` when it cannot start.
        """
        out = open(self.stdout_path, "wb")
        merged = self.stderr_path == self.stdout_path
        err = subprocess.STDOUT if merged else open(self.stderr_path, "wb")
        try:
            self.proc = subprocess.Popen(list(cmd), cwd=cwd, env=env, stdin=subprocess.DEVNULL, stdout=out,
                                         stderr=err, start_new_session=self.own_group)
        except OSError as exc:
            raise ConfigError(f"{self.name} = {what!r}: cannot start ({exc.strerror})") from None
        finally:
            out.close()
            if not merged:
                err.close()

    @property
    def pid(self) -> int | None:
        return None if self.proc is None else self.proc.pid

    def exit_reason(self) -> str | None:
        """None while running; otherwise why it is not (exit code or signal, last console line)."""
        if self.proc is None:
            return "not started"
        code = self.proc.poll()
        if code is None:
            return None
        how = f"killed by signal {-code}" if code < 0 else f"exited with code {code}"
        tail = ""
        for path in self.console_paths():
            try:
                lines = [ln for ln in path.read_text(errors="replace").splitlines() if ln.strip()]
            except OSError:
                continue
            if lines:
                tail = f" (last {self.console_label}: {lines[-1][:200]})"
                break
        return f"{self.name} {how}{tail}"

    def _signal(self, sig: int) -> None:
        if self.own_group:
            os.killpg(self.proc.pid, sig)
        else:
            self.proc.send_signal(sig)

    def stop(self, timeout_s: float | None = None, keep_alive: Callable[[], object] | None = None) -> int | None:
        """After waiting up to :attr:`exit_wait_s` for it to end by itself: SIGTERM to the
        process group, SIGKILL after ``timeout_s`` (default :attr:`stop_timeout_s`), then
        SIGKILL to anything left in the group; releases the instance; returns the exit code.
        ``keep_alive`` is called meanwhile, for a firmware that acts on SIGTERM only while its
        simulator keeps answering (ArduPilot).  (Without :attr:`own_group` the signals go to
        the process alone.)"""
        proc = self.proc
        timeout_s = self.stop_timeout_s if timeout_s is None else timeout_s
        try:
            if proc is None:
                return None
            if self.exit_wait_s > 0:
                try:
                    proc.wait(timeout=self.exit_wait_s)
                except subprocess.TimeoutExpired:
                    pass
            if proc.poll() is None:
                for sig, wait in ((signal.SIGTERM, timeout_s), (signal.SIGKILL, 5.0)):
                    try:
                        self._signal(sig)
                    except ProcessLookupError:
                        break
                    deadline = time.monotonic() + wait
                    while proc.poll() is None and time.monotonic() < deadline:
                        if keep_alive is not None and sig == signal.SIGTERM:
                            keep_alive()
                        else:
                            time.sleep(0.02)
                    if proc.poll() is not None:
                        break
            if self.own_group:
                try:                               # anything left in its group (module helpers)
                    os.killpg(proc.pid, signal.SIGKILL)
                except (ProcessLookupError, PermissionError):
                    pass
            return proc.poll()
        finally:
            if self.instance is not None:
                self.instance.release()
                self.instance = None

    def gone(self, wait_s: float = 0.0) -> str | None:
        """:meth:`exit_reason`, waiting up to ``wait_s`` (wall) for an exit to show: a killed
        firmware's sockets can close before its exit is visible to ``poll``."""
        deadline = time.monotonic() + wait_s
        why = self.exit_reason()
        while why is None and time.monotonic() < deadline:
            time.sleep(0.01)
            why = self.exit_reason()
        return why

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def start(self):
        raise NotImplementedError
