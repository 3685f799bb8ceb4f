"""PX4 SITL runs repeat to the bit (issue 17, part 2).

The same build, scenario and seed give a byte-identical ``log.csv`` (every column, PX4's own
estimate in ``px4_*`` too) and the same ``metrics.json`` but for the fields below, each named
with why it may differ.  How (strict lockstep on PX4's controller timer, the boot settled,
commands on a grid of PX4's clock and taken before the next step, one shared CPU):
``docs/px4.md``, "Repeatable runs".  The test finds the build through ``ODRC_PX4_DIR`` and is
skipped, naming it, only when it is unset.  About 2 x 6 s of wall time.
"""

from __future__ import annotations


import pytest

from repeat_check import assert_same_run, one_run

#: Entries of ``metrics.json`` that are not part of the run's result, by dotted path.
#: Wall clock (they measure the machine, not the run):
WALL_CLOCK = {
    "wall_s": "wall time of the scenario part of the run loop",
    "rtf": "sim_s / wall_s",
    "startup_wall_s": "wall time of the warm-up (PX4's start-up before t = 0)",
    "bridge.round_trips_per_s": "answers / wall_s",
    "bridge.round_trips_per_s_waiting": "answers / wall time spent waiting for them",
    "px4.cpu_s.px4": "CPU seconds PX4 used (/proc, 10 ms ticks)",
    "px4.cpu_s.odrc": "CPU seconds this process used",
    "px4.offboard.link.bytes_received": "bytes of PX4's telemetry to the ground-station client: MAVLink 2 "
                                        "trims each payload's trailing zero bytes, and some of PX4's telemetry "
                                        "holds wall-clock values (SYS_STATUS's CPU load); the message count is compared",
}
#: Chosen by the machine or the caller, not by the run:
MACHINE = {
    "px4.shared_cpu": "the CPU both processes are pinned to: the idlest one when the run starts",
    "px4.instance": "PX4's instance number: the first free one (lock file, ports)",
    "px4.firmware.run_dir": "the run's own folder (<out>/px4)",
    "px4.firmware.console": "the run's own folder (<out>/px4/px4.out)",
    "px4.firmware.log_dir": "the run's own folder (<out>/px4/work/log)",
    "px4.firmware.ulogs": "PX4 names its ULog by the wall-clock date and time",
    "px4.offboard.statustext": "PX4's logger names its file (wall-clock date and time) in a status text",
}
EXCLUDED = {**WALL_CLOCK, **MACHINE}


def test_two_heading_steps_runs_are_identical(px4_build, tmp_path):
    """heading-steps, seed 1, its first 40 s (the hold and the +30 deg step), with PX4's ULog on
    as ``odrc run`` has it: ``log.csv`` byte for byte, and every entry of ``metrics.json`` equal
    but the :data:`EXCLUDED` ones (which must exist: a renamed field would otherwise leave the
    comparison silently)."""
    a = one_run(tmp_path / "a", "px4", "heading-steps", 1, 40.0)
    b = one_run(tmp_path / "b", "px4", "heading-steps", 1, 40.0)
    m_a = a[1]
    assert m_a["status"] == "completed" and m_a["lockstep_faults"] == 0, m_a.get("message")
    assert_same_run(a, b, EXCLUDED)
    # the mechanism held: the boot settled, every command taken on the grid, no hang guard fired
    p = "px4."
    assert m_a[p + "settle_timeouts"] == 0 and m_a[p + "offboard.barrier_timeouts"] == 0
    assert m_a["bridge.faults.lockstep_timeouts"] == 0 and m_a["bridge.faults.stale_actuators"] == 0
    ms = p + "offboard.milestones."
    assert m_a[ms + "armed_ack_s"] == pytest.approx(m_a["startup_s"], abs=0.005)
    assert m_a[ms + "offboard_ack_s"] < m_a[ms + "armed_ack_s"]
