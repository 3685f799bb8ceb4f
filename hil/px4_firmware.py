"""Find and start PX4 SITL (``bin/px4``) as a child process in a run folder.

The build is found from an explicit folder or the environment variable ``ODRC_PX4_DIR``
(:data:`ENV_VAR`): a folder with ``bin/px4`` and ``etc/`` (PX4's ``build/px4_sitl_default``
after ``make px4_sitl``; a PX4 checkout whose ``build/px4_sitl_default`` holds them is
accepted too).  Nothing else is searched.  A run folder ``<out>/px4/`` gets:

* ``etc/``: a writable copy of the build's ``etc`` (PX4's ROMFS, read-only in a shared
  install) with the project's airframe :data:`AIRFRAME` copied in as
  ``init.d-posix/airframes/<AIRFRAME_ID>_odrc_auv`` (plus ``param set-default`` lines of the
  run: ``SDLOG_MODE``, the caller's ``extra_params``);
* ``bin/``: ``px4`` (a symbolic link to the build's binary), ``px4-alias.sh`` and one
  ``px4-<module>`` symbolic link per module that ``px4-alias.sh`` names (the start-up
  scripts call the modules through them; copies of a build often lose those links);
* ``work/``: PX4's working directory (``parameters.bson``, ``dataman``, ``log/`` with the
  ULog when it is on); beside it ``px4.out`` / ``px4.err`` (its console), ``px4.cmd`` (the
  command line) and ``px4.pid``.

It runs as ``PX4_SYS_AUTOSTART=<id> PX4_SIMULATOR=mavlink PX4_SIM_HOST_ADDR=127.0.0.1
bin/px4 -i N -d etc -w work`` in its own process group: instance N (a lock file held for
the life of the process, so parallel runs differ) connects to the bridge on TCP
127.0.0.1:4560+N and opens its GCS link on UDP 18570+N.  :meth:`Px4Sitl.stop`: SIGTERM
to the process group, SIGKILL after a bound.
"""

from __future__ import annotations

import os
import re
import shutil
from pathlib import Path
from odrc.errors import ConfigError

from .child_process import FirmwareProcess, InstanceLock, firmware_location

ENV_VAR = "ODRC_PX4_DIR"
#: The project's own airframe (package data; a PX4 start-up script fragment).
AIRFRAME = Path(__file__).resolve().parent / "params" / "px4-odrc-auv.airframe"
#: SYS_AUTOSTART of the project's airframe (free in PX4's numbering of July 2025).
AIRFRAME_ID = 22000
AIRFRAME_NAME = f"{AIRFRAME_ID}_odrc_auv"
#: Instances tried by :meth:`Px4Sitl.claim_instance` (PX4's ports 4560 + N, 18570 + N ...).
MAX_INSTANCE = 100
SIM_PORT_BASE = 4560
GCS_PORT_BASE = 18570


def find_px4(path: str | os.PathLike | None = None) -> Path:
    """The PX4 SITL build folder (``bin/px4`` and ``etc/``): ``path`` if given, else ``$ODRC_PX4_DIR``.

    Raises
    ------
    ConfigError
        Neither is set, or the folder lacks ``bin/px4`` or ``etc/`` (one line).
    """
    p, src, path = firmware_location(
        path, ENV_VAR, f"px4: no build given; pass --firmware DIR or set {ENV_VAR} to PX4's SITL build folder "
                       "(build/px4_sitl_default after make px4_sitl: bin/px4 and etc/)")
    if not p.is_dir():
        raise ConfigError(f"{src} = {path!r}: no such folder; expected PX4's SITL build folder (bin/px4, etc/)")
    if not (p / "bin" / "px4").is_file() and (p / "build" / "px4_sitl_default" / "bin" / "px4").is_file():
        p = p / "build" / "px4_sitl_default"
    px4 = p / "bin" / "px4"
    if not px4.is_file():
        raise ConfigError(f"{src} = {path!r}: no bin/px4 in it; expected PX4's SITL build folder "
                          "(build/px4_sitl_default after make px4_sitl)")
    if not os.access(px4, os.X_OK):
        raise ConfigError(f"{src} = {path!r}: bin/px4 is not executable")
    if not (p / "etc" / "init.d-posix" / "rcS").is_file():
        raise ConfigError(f"{src} = {path!r}: no etc/init.d-posix/rcS in it; expected PX4's SITL build folder")
    return p.resolve()


def _param_line(name: str, value) -> str:
    if not re.fullmatch(r"[A-Z][A-Z0-9_]{0,15}", str(name)):
        raise ConfigError(f"px4 parameter name {name!r}: expected PX4's upper-case name (at most 16 characters)")
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"px4 parameter {name} = {value!r}: expected a number")
    return f"param set-default {name} {value:g}" if isinstance(value, float) else f"param set-default {name} {value}"


class Px4Sitl(FirmwareProcess):
    """One PX4 SITL child process (module docstring).

    Parameters
    ----------
    build : PX4 build folder (see :func:`find_px4`).
    run_dir : folder to run in (created).
    instance : an :class:`InstanceLock` (its number sets PX4's ports); released by ``stop``.
    ulog : keep PX4's ULog (``SDLOG_MODE`` 2, from boot to shutdown) or not (-1).  Not 0 (from
        arming): the logger, a lockstep component PX4's simulator waits for before each
        HIL_ACTUATOR_CONTROLS, would then open its file and write its header on the wall clock
        at arming, which held PX4's first answers back by more than 0.1 s (a run's repeatability,
        docs/px4.md "Repeatable runs").
    extra_params : further ``param set-default`` values appended to the airframe copy.
    """

    def __init__(self, build: Path, run_dir: str | os.PathLike, instance: InstanceLock, *, ulog: bool = True,
                 extra_params: dict | None = None) -> None:
        self.build = Path(build)
        # absolute: PX4 runs in work/, so a relative bin/px4 (``--out runs/x``, the default
        # ``runs/<scenario>-px4-<time>``) would not be found from there
        self.run_dir = Path(os.path.abspath(run_dir))
        self.instance = instance
        self.n = instance.n
        self.ulog = bool(ulog)
        self.extra_lines = [_param_line("SDLOG_MODE", 2 if self.ulog else -1)]
        self.extra_lines += [_param_line(k, v) for k, v in (extra_params or {}).items()]

    @property
    def work_dir(self) -> Path:
        return self.run_dir / "work"

    @property
    def log_dir(self) -> Path:
        return self.work_dir / "log"

    name = "px4"
    stop_timeout_s = 5.0
    kind = "px4"
    max_instance = MAX_INSTANCE

    def console_paths(self):
        return (self.stderr_path, self.stdout_path)

    @property
    def stdout_path(self) -> Path:
        return self.run_dir / "px4.out"

    @property
    def stderr_path(self) -> Path:
        return self.run_dir / "px4.err"

    def prepare_folder(self) -> None:
        """etc copy with the airframe, bin with the module links, work dir."""
        rd = self.run_dir
        rd.mkdir(parents=True, exist_ok=True)
        etc = rd / "etc"
        if etc.exists():
            shutil.rmtree(etc)
        shutil.copytree(self.build / "etc", etc, symlinks=True)
        for p in [etc, *etc.rglob("*")]:               # the shared build is read-only: make the copy writable
            if not p.is_symlink():
                p.chmod(p.stat().st_mode | 0o200)
        frame = etc / "init.d-posix" / "airframes" / AIRFRAME_NAME
        frame.write_text(AIRFRAME.read_text() + "\n# added by odrc for this run\n" + "\n".join(self.extra_lines) + "\n")
        frame.chmod(0o644)
        bindir = rd / "bin"
        if bindir.exists():
            shutil.rmtree(bindir)
        bindir.mkdir()
        real = (self.build / "bin" / "px4").resolve()
        (bindir / "px4").symlink_to(real)
        alias = self.build / "bin" / "px4-alias.sh"
        if alias.is_file():
            text = alias.read_text()
            (bindir / "px4-alias.sh").write_text(text)
            for mod in sorted(set(re.findall(r"px4-([A-Za-z0-9_]+)", text))):
                if mod != "alias":
                    (bindir / f"px4-{mod}").symlink_to("px4")
        self.work_dir.mkdir(exist_ok=True)

    def command(self) -> list[str]:
        return [str(self.run_dir / "bin" / "px4"), "-i", str(self.n), "-d", str(self.run_dir / "etc"),
                "-w", str(self.work_dir)]

    def start(self) -> "Px4Sitl":
        if self.proc is not None:
            return self
        self.prepare_folder()
        cmd = self.command()
        path = f"{self.run_dir / 'bin'}{os.pathsep}{os.environ.get('PATH', '')}"
        env = dict(os.environ, PX4_SYS_AUTOSTART=str(AIRFRAME_ID), PX4_SIMULATOR="mavlink",
                   PX4_SIM_HOST_ADDR="127.0.0.1", PATH=path)
        env.pop("PX4_SIM_HOSTNAME", None)
        env.pop("PX4_SIM_MODEL", None)
        (self.run_dir / "px4.cmd").write_text(f"PX4_SYS_AUTOSTART={AIRFRAME_ID} PX4_SIMULATOR=mavlink "
                                              f"PX4_SIM_HOST_ADDR=127.0.0.1 " + " ".join(cmd) + "\n")
        self.spawn(cmd, cwd=self.work_dir, env=env, what=str(self.build / "bin" / "px4"))
        (self.run_dir / "px4.pid").write_text(f"{self.proc.pid}\n")
        return self

    def cpu_s(self) -> float | None:
        """CPU seconds (user + system, all threads) PX4 has used so far; None once it exited."""
        if self.proc is None or self.proc.poll() is not None:
            return None
        try:
            fields = Path(f"/proc/{self.proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
            return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
        except (OSError, ValueError, IndexError):
            return None

    def runnable_threads(self) -> int | None:
        """How many threads of PX4 and of its child processes (the start-up script's shell and
        the ``px4-<module>`` clients it runs: PX4 runs ``rcS`` in a shell of its own) are
        running, runnable or in a disk wait now (state ``R`` or ``D`` in
        ``/proc/<pid>/task/<tid>/stat``); None once PX4 exited (or off Linux).  Zero means
        every one of them waits: on PX4's lockstep clock, a socket or a lock.  The task and
        children lists are read again on each call; the open stat files are kept."""
        if self.proc is None or self.proc.poll() is not None:
            return None
        fds = self.__dict__.setdefault("_stat_fds", {})
        n = 0
        stack, seen = [self.proc.pid], set()
        while stack:
            pid = stack.pop()
            if pid in seen:
                continue
            seen.add(pid)
            try:
                tids = os.listdir(f"/proc/{pid}/task")
            except OSError:
                continue
            for tid in tids:
                for what in ("stat", "children"):
                    key = (pid, tid, what)
                    fd = fds.get(key)
                    try:
                        if fd is None:
                            fd = fds[key] = os.open(f"/proc/{pid}/task/{tid}/{what}", os.O_RDONLY)
                        data = os.pread(fd, 4096, 0)
                    except OSError:
                        if fd is not None:
                            os.close(fds.pop(key))
                        data = b""
                    if what == "stat":
                        i = data.rfind(b")")
                        if i >= 0 and data[i + 2:i + 3] in (b"R", b"D"):
                            n += 1
                    else:
                        stack.extend(int(c) for c in data.split())
        return n

    def close_stat_files(self) -> None:
        for fd in self.__dict__.pop("_stat_fds", {}).values():
            try:
                os.close(fd)
            except OSError:
                pass

    def stop(self, *args, **kwargs):
        self.close_stat_files()
        return super().stop(*args, **kwargs)

    def ulogs(self) -> list[str]:
        """The ULog files PX4 wrote (paths), oldest first."""
        if not self.log_dir.is_dir():
            return []
        return sorted(str(p) for p in self.log_dir.rglob("*.ulg"))
