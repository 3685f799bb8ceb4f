"""Where the bridge and our autopilot run: one CPU for both, for strict lockstep.

In strict lockstep the two processes never compute at the same time: the bridge sends
HIL_SENSOR and sleeps until the autopilot answers, and the autopilot sleeps until the next
HIL_SENSOR.  One CPU is therefore enough, and sharing it makes each hand-off a plain context
switch.  On two CPUs a hand-off can be a cross-CPU wake-up (an inter-processor interrupt),
which is slow on virtual machines: on the 2-CPU VM this was measured on, sharing one CPU gave
1.7-2.1 x the strict round trips per second (``bench/hil_speed.py``).

Linux only (``os.sched_setaffinity``); elsewhere :func:`shared_cpu` changes nothing.
"""

from __future__ import annotations

import os
import time
from contextlib import contextmanager
from typing import Iterable, Iterator

from odrc.errors import ConfigError

#: ``same``: the autopilot runs on the bridge's CPU; ``any``: wherever the OS puts it.
AUTOPILOT_CPU_CHOICES = ("same", "any")


def check_autopilot_cpu(choice: str) -> str:
    """``choice`` if it is one of :data:`AUTOPILOT_CPU_CHOICES`, else a one-line ConfigError."""
    if choice not in AUTOPILOT_CPU_CHOICES:
        raise ConfigError(f"autopilot_cpu = {choice!r}: expected one of {', '.join(AUTOPILOT_CPU_CHOICES)}")
    return choice


def _idle_ticks() -> dict[int, int]:
    """Idle + iowait clock ticks per CPU since boot, from /proc/stat ({} where unreadable)."""
    ticks = {}
    try:
        with open("/proc/stat", encoding="ascii") as fh:
            for line in fh:
                name, *fields = line.split()
                if name.startswith("cpu") and name[3:].isdigit() and len(fields) >= 5:
                    ticks[int(name[3:])] = int(fields[3]) + int(fields[4])
    except (OSError, ValueError):
        return {}
    return ticks


def idlest_cpu(allowed: Iterable[int], window_s: float = 0.1) -> int:
    """The CPU of ``allowed`` that was idle longest over the next ``window_s`` seconds.

    Ties (an idle machine, or 10 ms ticks too coarse to tell) are broken by the process id,
    so that two runs started together spread over the CPUs.  Without /proc/stat the answer
    comes at once, by the same rule; a CPU missing from it counts as never idle.
    """
    cpus = sorted(allowed)
    if len(cpus) == 1:
        return cpus[0]
    before = _idle_ticks()
    if before:
        time.sleep(window_s)
    after = _idle_ticks() if before else {}
    pid, n = os.getpid(), len(cpus)
    return max(cpus, key=lambda c: (after.get(c, 0) - before.get(c, 0), (cpus.index(c) + pid) % n))


@contextmanager
def shared_cpu(enabled: bool = True) -> Iterator[int | None]:
    """Run the calling thread, and every process it starts meanwhile, on one CPU.

    The CPU is the idlest of those the thread may use (:func:`idlest_cpu`, 0.1 s of
    /proc/stat), so that a CPU already busy with other work is avoided; the pinning is for
    the whole run and does not follow load that starts later.  A child process inherits the
    mask at ``fork`` and keeps it; so does a thread started inside the block.  The calling
    thread gets its old mask back on exit.  Pinning is only an optimisation: where the OS
    refuses it (a sandbox, a cpuset that changed), the run goes on unpinned.

    Yields
    ------
    int or None
        The CPU, or None when nothing was changed (``enabled`` false, no
        ``sched_setaffinity`` on this OS, or the OS refused).
    """
    if not enabled or not hasattr(os, "sched_setaffinity"):
        yield None
        return
    cpu: int | None = None
    try:
        before = os.sched_getaffinity(0)      # pid 0 = the calling thread
        cpu = idlest_cpu(before)
        os.sched_setaffinity(0, {cpu})
    except OSError:
        cpu = None
    try:
        yield cpu
    finally:
        if cpu is not None:
            try:
                os.sched_setaffinity(0, before)
            except OSError:                   # the cpuset shrank meanwhile: keep what we have
                pass
