"""One CPU for the bridge and our autopilot (hil.placement), on the real OS scheduler."""

import os
import subprocess
import sys
import time

import pytest

from hil import placement
from hil.placement import check_autopilot_cpu, idlest_cpu, shared_cpu
from odrc.errors import ConfigError

linux_only = pytest.mark.skipif(not hasattr(os, "sched_setaffinity"), reason="needs os.sched_setaffinity")

CHILD_MASK = "import os; print(sorted(os.sched_getaffinity(0)))"


@linux_only
def test_shared_cpu_pins_this_thread_and_its_children_then_restores():
    before = os.sched_getaffinity(0)
    with shared_cpu() as cpu:
        assert cpu in before
        assert os.sched_getaffinity(0) == {cpu}
        out = subprocess.run([sys.executable, "-c", CHILD_MASK], capture_output=True, text=True, check=True).stdout
        assert out.strip() == f"[{cpu}]"                   # inherited at fork
    assert os.sched_getaffinity(0) == before


@linux_only
def test_shared_cpu_restores_after_an_exception():
    before = os.sched_getaffinity(0)
    with pytest.raises(RuntimeError):
        with shared_cpu():
            raise RuntimeError("boom")
    assert os.sched_getaffinity(0) == before


def test_disabled_changes_nothing():
    before = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    with shared_cpu(False) as cpu:
        assert cpu is None
        if before is not None:
            assert os.sched_getaffinity(0) == before


def test_bad_choice_is_one_line_naming_the_field():
    assert check_autopilot_cpu("same") == "same" and check_autopilot_cpu("any") == "any"
    with pytest.raises(ConfigError) as e:
        check_autopilot_cpu("both")
    msg = str(e.value)
    assert "\n" not in msg and "autopilot_cpu" in msg and "'both'" in msg and "same, any" in msg


def test_cli_refuses_a_bad_choice_before_writing_anything(tmp_path):
    out = tmp_path / "never"
    p = subprocess.run([sys.executable, "-m", "odrc", "run", "--controller", "mavlink", "--autopilot-cpu", "both",
                        "--out", str(out)], capture_output=True, text=True, timeout=60)
    assert p.returncode == 2
    assert "--autopilot-cpu" in p.stderr and "'both'" in p.stderr
    assert not out.exists()


def _fake_ticks(monkeypatch, samples):
    it = iter(samples)
    monkeypatch.setattr(placement, "_idle_ticks", lambda: next(it))


def test_idlest_cpu_takes_the_cpu_that_was_idle_longest(monkeypatch):
    _fake_ticks(monkeypatch, [{0: 100, 1: 100, 2: 100}, {0: 110, 1: 101, 2: 105}])
    assert idlest_cpu([0, 1, 2], window_s=0.0) == 0
    _fake_ticks(monkeypatch, [{0: 100, 1: 100}, {0: 101, 1: 110}])
    assert idlest_cpu([0, 1], window_s=0.0) == 1
    _fake_ticks(monkeypatch, [{0: 100, 1: 100, 2: 100}, {0: 110, 1: 101, 2: 105}])
    assert idlest_cpu([1, 2], window_s=0.0) == 2               # only the allowed ones


def test_ties_are_spread_by_process_id(monkeypatch):
    picks = set()
    for pid in range(4):
        monkeypatch.setattr(placement.os, "getpid", lambda pid=pid: pid)
        _fake_ticks(monkeypatch, [{0: 5, 1: 5}, {0: 5, 1: 5}])
        picks.add(idlest_cpu([0, 1], window_s=0.0))
    assert picks == {0, 1}


def test_without_proc_stat_there_is_no_wait(monkeypatch):
    monkeypatch.setattr(placement, "_idle_ticks", lambda: {})
    t0 = time.monotonic()
    assert idlest_cpu([0, 1], window_s=600.0) in (0, 1)
    # A hang guard, not a timing test: the answer takes microseconds, waiting the window
    # would take 600 s; 60 s is far above the one and far below the other.
    assert time.monotonic() - t0 < 60.0


def test_a_refused_affinity_runs_unpinned(monkeypatch):
    def refuse(pid, mask):
        raise PermissionError("not here")
    monkeypatch.setattr(placement.os, "sched_setaffinity", refuse, raising=False)
    monkeypatch.setattr(placement.os, "sched_getaffinity", lambda pid: {0, 1}, raising=False)
    monkeypatch.setattr(placement, "_idle_ticks", lambda: {})
    with shared_cpu() as cpu:
        assert cpu is None


@linux_only
def test_idle_ticks_of_this_machine_cover_every_allowed_cpu_and_grow():
    a = placement._idle_ticks()
    time.sleep(0.05)
    b = placement._idle_ticks()
    allowed = os.sched_getaffinity(0)
    assert allowed <= set(a) and set(a) == set(b)
    assert all(b[c] >= a[c] for c in a)
    assert idlest_cpu(allowed, window_s=0.05) in allowed


def test_spin_with_a_shared_cpu_is_refused_before_anything_runs(tmp_path):
    from hil.cli import run_mavlink
    from odrc.scenario import load_scenario

    with pytest.raises(ConfigError) as e:
        run_mavlink(load_scenario("calm"), duration_s=1.0, out_dir=tmp_path / "never", spin_us=50.0)
    assert "\n" not in str(e.value) and "spin_us" in str(e.value) and "autopilot_cpu" in str(e.value)
    assert not (tmp_path / "never").exists()
