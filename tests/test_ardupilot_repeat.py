"""ArduPilot Rover SITL runs repeat to the bit (issue 17, part 1).

The same binary, scenario and seed give a byte-identical ``log.csv`` and the same
``metrics.json`` but for the fields below, each named with why it may differ.  How runs are
made repeatable (what is tied to which simulated time, what evidence the client waits for):
``docs/ardupilot.md``, "Repeatable runs".  The test finds the binary through
``ODRC_ARDUPILOT_ROVER`` and is skipped, naming it, only when it is unset.
"""

from __future__ import annotations


import pytest

from repeat_check import assert_same_run, one_run

#: Entries of ``metrics.json`` that are not part of the run's result, by dotted path.
#: Wall clock (they measure the machine, not the run):
WALL_CLOCK = {
    "wall_s": "wall time of the scenario part of the run loop",
    "rtf": "sim_s / wall_s",
    "startup_wall_s": "wall time of the warm-up (ArduPilot's start-up before t = 0)",
    "ardupilot.json.wall_s": "wall time since the JSON link's first exchange",
    "ardupilot.json.frames_per_s": "JSON frames / ardupilot.json.wall_s",
    "ardupilot.json.wait_wall_s": "wall time spent blocked waiting for ArduPilot's servo packets",
}
#: Chosen by the machine or the caller, not by the run (no wall clock, but not the result either):
MACHINE = {
    "ardupilot.cpu": "the CPU both processes are pinned to: the idlest one when the run starts "
                     "(hil.placement.idlest_cpu, from /proc/stat)",
    "ardupilot.json.peer": "ArduPilot's UDP source address: an ephemeral port the kernel assigns",
    "ardupilot.firmware.run_dir": "the run's own folder (<out>/ardurover)",
    "ardupilot.firmware.logs": "the run's own folder (<out>/ardurover/logs)",
}
EXCLUDED = {**WALL_CLOCK, **MACHINE}


def test_excluded_fields_exist_and_nothing_else_is_left_out(ardupilot_rover, tmp_path):
    """Two runs of heading-steps with the same seed: ``log.csv`` byte for byte, and every entry
    of ``metrics.json`` equal but the :data:`EXCLUDED` ones (which must exist: a renamed field
    would otherwise leave the comparison silently).  heading-steps' whole 100 s, its steps of
    30 and -45 deg included, about 143 s simulated per run with the start-up."""
    a = one_run(tmp_path / "a", "ardupilot", "heading-steps", 3, None)
    b = one_run(tmp_path / "b", "ardupilot", "heading-steps", 3, None)
    m_a = a[1]
    assert m_a["status"] == "completed" and m_a["lockstep_faults"] == 0, m_a.get("message")
    assert m_a["steps"] == 25000 and m_a["startup_s"] > 30
    assert_same_run(a, b, EXCLUDED)
    # what the client saw of ArduPilot, on its clock, is compared too (above): the milestones,
    # the ACKs that ended each command's wait, ArduPilot's status texts
    gcs = "ardupilot.gcs."
    for name in ("guided_sent", "guided_ack", "guided", "arm_sent", "armed_ack", "armed"):
        assert m_a[gcs + "milestones." + name] > 30, name
    assert m_a[gcs + "milestones.armed"] == pytest.approx(m_a["startup_s"], abs=0.01)
    assert m_a[gcs + "refusals"] == [] and 0 < m_a[gcs + "connected_s"] < 1.0


def test_moderate_sea_repeats_too(ardupilot_rover, tmp_path):
    """The issue's case (moderate, seed 1), shortened to 30 s: a sea that moves the hull from
    the first frame, the same bits twice."""
    a = one_run(tmp_path / "a", "ardupilot", "moderate", 1, 30.0)
    b = one_run(tmp_path / "b", "ardupilot", "moderate", 1, 30.0)
    assert a[1]["status"] == "completed" and a[1]["lockstep_faults"] == 0
    assert_same_run(a, b, EXCLUDED)
