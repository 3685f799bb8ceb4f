"""ArduPilot Rover SITL runs repeat to the bit (issue 17, part 1).

The same binary, scenario and seed give a byte-identical ``log.csv`` and the same
``metrics.json`` but for the fields below, each named with why it may differ.  How runs are
made repeatable (what is tied to which simulated time, what evidence the client waits for):
``docs/ardupilot.md``, "Repeatable runs".  The test finds the binary through
``ODRC_ARDUPILOT_ROVER`` and is skipped, naming it, only when it is unset.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from hil.ardupilot_firmware import ENV_VAR
from odrc.cli import main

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


@pytest.fixture
def firmware():
    path = os.environ.get(ENV_VAR)
    if not path:
        pytest.skip(f"{ENV_VAR} is not set: the path of ArduPilot's ardurover SITL binary")
    return path


def flatten(obj, prefix: str = "") -> dict:
    """``{dotted path: value}`` of a JSON object (lists kept whole)."""
    if isinstance(obj, dict):
        out = {}
        for k, v in obj.items():
            out.update(flatten(v, f"{prefix}{k}."))
        return out
    return {prefix[:-1]: obj}


def one_run(out: Path, scenario: str, seed: int, duration_s: float | None) -> tuple[bytes, dict]:
    args = ["run", "--scenario", scenario, "--controller", "ardupilot", "--seed", str(seed), "--out", str(out),
            "--no-plots", "--quiet"]
    if duration_s is not None:
        args += ["--duration", f"{duration_s:g}"]
    assert main(args) == 0
    return (out / "log.csv").read_bytes(), flatten(json.loads((out / "metrics.json").read_text()))


def test_excluded_fields_exist_and_nothing_else_is_left_out(firmware, tmp_path):
    """Two runs of heading-steps with the same seed: ``log.csv`` byte for byte, and every entry
    of ``metrics.json`` equal but the :data:`EXCLUDED` ones (which must exist: a renamed field
    would otherwise leave the comparison silently).  heading-steps' whole 100 s, its steps of
    30 and -45 deg included, about 143 s simulated per run with the start-up."""
    log_a, m_a = one_run(tmp_path / "a", "heading-steps", 3, None)
    log_b, m_b = one_run(tmp_path / "b", "heading-steps", 3, None)
    assert m_a["status"] == "completed" and m_a["lockstep_faults"] == 0, m_a.get("message")
    assert m_a["steps"] == 25000 and m_a["startup_s"] > 30
    missing = sorted(k for k in EXCLUDED if k not in m_a)
    assert not missing, f"excluded fields not in metrics.json: {missing}"
    assert log_a == log_b, "log.csv differs: " + first_difference(log_a, log_b)
    assert set(m_a) == set(m_b)
    differ = {k: (m_a[k], m_b[k]) for k in m_a if k not in EXCLUDED and m_a[k] != m_b[k]}
    assert not differ, differ
    # what the client saw of ArduPilot, on its clock, is compared too (above): the milestones,
    # the ACKs that ended each command's wait, ArduPilot's status texts
    gcs = "ardupilot.gcs."
    for name in ("guided_sent", "guided_ack", "guided", "arm_sent", "armed_ack", "armed"):
        assert m_a[gcs + "milestones." + name] > 30, name
    assert m_a[gcs + "milestones.armed"] == pytest.approx(m_a["startup_s"], abs=0.01)
    assert m_a[gcs + "refusals"] == [] and 0 < m_a[gcs + "connected_s"] < 1.0


def test_moderate_sea_repeats_too(firmware, tmp_path):
    """The issue's case (moderate, seed 1), shortened to 30 s: a sea that moves the hull from
    the first frame, the same bits twice."""
    log_a, m_a = one_run(tmp_path / "a", "moderate", 1, 30.0)
    log_b, m_b = one_run(tmp_path / "b", "moderate", 1, 30.0)
    assert m_a["status"] == "completed" and m_a["lockstep_faults"] == 0
    assert log_a == log_b, "log.csv differs: " + first_difference(log_a, log_b)
    assert {k: v for k, v in m_a.items() if k not in EXCLUDED} == {k: v for k, v in m_b.items() if k not in EXCLUDED}


def first_difference(a: bytes, b: bytes) -> str:
    la, lb = a.decode().splitlines(), b.decode().splitlines()
    for i, (x, y) in enumerate(zip(la, lb)):
        if x != y:
            cols = la[0].split(",")
            d = [f"{c}: {u} != {v}" for c, u, v in zip(cols, x.split(","), y.split(",")) if u != v]
            return f"line {i + 1}: " + "; ".join(d)
    return f"{len(la)} lines against {len(lb)}"
