"""Both firmwares in one sweep, two workers: PX4 and ArduPilot SITL instances side by side on
one machine, with no port clash (each claims its own instance number, so its own ports).

The real builds, found through ``ODRC_PX4_DIR`` and ``ODRC_ARDUPILOT_ROVER``; skipped, naming
the variable, only when one is unset (``.ci/run`` sets both from ../shared/firmware).
"""

from __future__ import annotations

import csv

import pytest

from odrc.cli import main


@pytest.fixture
def firmwares(px4_build, ardupilot_rover):
    """Both builds (conftest: each skips, naming its variable, when unset)."""


@pytest.mark.parametrize("controllers", ["px4,ardupilot", "px4"])
def test_a_sweep_runs_firmware_instances_side_by_side(firmwares, tmp_path, controllers):
    """Two workers: PX4 beside ArduPilot, and two PX4 at once; every run completes and its
    heading error is that of a steered hull (a clash would leave a run waiting for its peer,
    or two firmwares on one link)."""
    out = tmp_path / "sweep.csv"
    rc = main(["sweep", "--scenario", "moderate", "--hs", "1,2", "--controllers", controllers, "--workers", "2",
               "--duration", "15", "--out", str(out), "--no-plots", "--quiet"])
    assert rc == 0
    rows = list(csv.DictReader(out.open()))
    names = controllers.split(",")
    assert sorted((r["controller"], float(r["hs_m"])) for r in rows) == sorted(
        (c, h) for c in names for h in (1.0, 2.0))
    for r in rows:
        assert r["status"] == "completed", r["message"]
        assert 0 < float(r["rms_psi_e"]) < 0.1, r           # rad: the firmware held the heading
