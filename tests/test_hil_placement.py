"""One CPU for the bridge and our autopilot (hil.placement), on the real OS scheduler."""

import os
import subprocess
import sys

import pytest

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


HOG = "import os, sys; os.sched_setaffinity(0, {int(sys.argv[1])}); print('ready', flush=True)\nwhile True: pass"


@linux_only
def test_idlest_cpu_avoids_a_cpu_kept_busy():
    allowed = sorted(os.sched_getaffinity(0))
    if len(allowed) == 1:
        assert idlest_cpu(allowed) == allowed[0]
        return
    for busy in allowed[:2]:
        hog = subprocess.Popen([sys.executable, "-c", HOG, str(busy)], stdout=subprocess.PIPE, text=True)
        try:
            assert hog.stdout.readline().strip() == "ready"
            assert idlest_cpu(allowed, window_s=0.3) != busy
        finally:
            hog.kill()
            hog.wait()
