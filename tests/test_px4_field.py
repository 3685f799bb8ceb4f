"""The magnetic field the bridge sends PX4: the one PX4's EKF2 expects (issue 17, part 4).

PX4's EKF2 takes the declination, inclination and strength at its origin from its own
world-magnetic-model tables (``src/lib/world_magnetic_model/geo_magnetic_tables.hpp``, bilinear
in a 10 deg grid); the bridge sends PX4 the field of those tables at the origin by default
(:func:`hil.sensors.px4_table_field`, the numbers in :mod:`hil.px4_mag_tables`).  The lookup
tests need no firmware; the flight test runs the real PX4 SITL named by ``ODRC_PX4_DIR``
(skipped without it) on ``heading-steps`` in calm water and measures PX4's yaw estimate against
the true heading on each leg (docs/px4.md, "The magnetic field").
"""

import math
import os
import struct

import numpy as np
import pytest

from firmware_builds import px4_dir_or_skip
from hil import px4_mag_tables as tab
from hil.bridge import BridgeConfig
from hil.frames import GeoOrigin
from hil.sensors import (EARTH_FIELD, PX4_FIELD, MagneticField, field_from_angles, mag_field_for, px4_table_field,
                         px4_table_lookup)
from odrc.errors import ConfigError


# -- the table lookup, against values worked out by hand from the table --------------------------
def test_lookup_at_the_default_origin_is_the_bilinear_value_worked_out_by_hand():
    # 36.80 N, 121.90 W lies in the cell with corners 30/40 N, 130/120 W (rows 12, 13; columns 5, 6),
    # 0.68 of the way north and 0.81 of the way east.  Declination corners 2221 2017 / 2622 2393:
    # south 2221 + 0.81 (2017 - 2221) = 2055.76, north 2622 + 0.81 (2393 - 2622) = 2436.51,
    # 2055.76 + 0.68 (2436.51 - 2055.76) = 2314.67 units x 0.00545143529 = 12.6183 deg.
    # Inclination 19547 20295 / 22747 23519 -> 22342.10 x 0.00269892697 = 60.2997 deg;
    # intensity 20491 21341 / 23247 24138 -> 23076.16 x 2.04183477 = 47117.7 nT.
    assert [tab.DECLINATION[r][c] for r, c in ((12, 5), (12, 6), (13, 5), (13, 6))] == [2221, 2017, 2622, 2393]
    assert [tab.INCLINATION[r][c] for r, c in ((12, 5), (12, 6), (13, 5), (13, 6))] == [19547, 20295, 22747, 23519]
    assert [tab.INTENSITY[r][c] for r, c in ((12, 5), (12, 6), (13, 5), (13, 6))] == [20491, 21341, 23247, 24138]
    d, i, f = px4_table_lookup(36.80, -121.90)
    assert d == pytest.approx(12.6183, abs=1e-4)
    assert i == pytest.approx(60.2997, abs=1e-4)
    assert f == pytest.approx(47117.7, abs=0.1)
    # the field of those angles, in NED, as PX4 builds it: F (cos I cos D, cos I sin D, sin I)
    assert PX4_FIELD.ned_gauss == pytest.approx((0.227812, 0.050998, 0.409278), abs=1e-6)
    assert math.degrees(PX4_FIELD.declination_rad) == pytest.approx(d, abs=1e-9)
    assert math.degrees(PX4_FIELD.inclination_rad) == pytest.approx(i, abs=1e-9)
    assert np.linalg.norm(PX4_FIELD.ned_gauss) == pytest.approx(f * 1e-5, rel=1e-12)
    # ... and against WMM2025 at the same place: 0.002 deg, 0.06 deg, +0.4 %
    assert math.degrees(PX4_FIELD.declination_rad - EARTH_FIELD.declination_rad) == pytest.approx(-0.002, abs=1e-3)


def test_lookup_on_grid_nodes_edges_and_wrapping():
    # on a node the value is the node's: 40 N, 120 W
    d, i, f = px4_table_lookup(40.0, -120.0)
    assert (d, i, f) == pytest.approx((2393 * tab.DECLINATION_SCALE_DEG, 23519 * tab.INCLINATION_SCALE_DEG,
                                       24138 * tab.INTENSITY_SCALE_NT), rel=1e-12)
    # the last row and column belong to the cell below them: 90 N, 180 E is the node [18][36]
    assert px4_table_lookup(90.0, 180.0)[0] == pytest.approx(tab.DECLINATION[18][36] * tab.DECLINATION_SCALE_DEG)
    # beyond the poles the latitude is clamped; 190 E is 170 W
    assert px4_table_lookup(95.0, 10.0) == px4_table_lookup(90.0, 10.0)
    assert px4_table_lookup(10.0, 190.0) == pytest.approx(px4_table_lookup(10.0, -170.0))
    # PX4's default SITL home (Zurich, 47.397742 N, 8.545594 E): cell 40/50 N, 0/10 E
    y, x = 0.7397742, 0.8545594
    corners = [tab.DECLINATION[r][c] for r, c in ((13, 18), (13, 19), (14, 18), (14, 19))]
    s, n = corners[0] + x * (corners[1] - corners[0]), corners[2] + x * (corners[3] - corners[2])
    assert px4_table_lookup(47.397742, 8.545594)[0] == pytest.approx((s + y * (n - s)) * tab.DECLINATION_SCALE_DEG)
    assert px4_table_lookup(47.397742, 8.545594)[0] == pytest.approx(3.41, abs=0.01)
    # the table's shape and its extremes (PX4's WMM_*_MIN/MAX comments: 88.4 deg at 80 N, 110 E)
    for t in (tab.DECLINATION, tab.INCLINATION, tab.INTENSITY):
        assert len(t) == 19 and all(len(row) == 37 and row[0] == row[-1] for row in t)
    assert tab.INCLINATION[17][29] * tab.INCLINATION_SCALE_DEG == pytest.approx(88.4, abs=0.05)


def test_tables_are_the_ones_inside_the_px4_build():
    """The three tables, as int16, and the three scales, as float32, are in ``bin/px4``."""
    path = px4_dir_or_skip()
    binary = (os.path.join(path, "bin", "px4"))
    data = open(binary, "rb").read()
    for table in (tab.DECLINATION, tab.INCLINATION, tab.INTENSITY):
        flat = [v for row in table for v in row]
        assert struct.pack(f"<{len(flat)}h", *flat) in data
    for scale in (tab.DECLINATION_SCALE_DEG, tab.INCLINATION_SCALE_DEG, tab.INTENSITY_SCALE_NT):
        assert struct.pack("<f", scale) in data


def test_field_choices_of_the_bridge():
    assert BridgeConfig().mag_field is None                                 # PX4's table at the origin
    assert mag_field_for(None) == mag_field_for("px4") == PX4_FIELD
    assert mag_field_for("wmm") is EARTH_FIELD
    assert BridgeConfig(mag_field="wmm").mag_field is EARTH_FIELD
    own = mag_field_for("0.2,0.01,0.4")
    assert own.ned_gauss == (0.2, 0.01, 0.4) and own.source == "given with --mag-field"
    given = MagneticField((0.1, 0.0, 0.3))
    assert mag_field_for(given) is given
    away = GeoOrigin(47.397742, 8.545594, 0.0, "Zurich")
    assert mag_field_for("px4", away) == px4_table_field(47.397742, 8.545594)
    with pytest.raises(ConfigError, match="wmm"):
        mag_field_for("wmm", away)
    with pytest.raises(ConfigError, match="N,E,D"):
        BridgeConfig(mag_field="0.2,0.4")
    f = field_from_angles(0.0, 0.0, 50000.0)
    assert f.ned_gauss == pytest.approx((0.5, 0.0, 0.0))


def test_odrc_hil_mag_field_option():
    import argparse

    from hil.cli import _mag

    ns = argparse.Namespace
    assert _mag(ns(mag_field=None, origin=None)) == PX4_FIELD
    assert _mag(ns(mag_field=None, origin="47.397742,8.545594")) == px4_table_field(47.397742, 8.545594)
    assert _mag(ns(mag_field="wmm", origin=None)) is EARTH_FIELD
    assert _mag(ns(mag_field=None), "wmm") is EARTH_FIELD                    # odrc autopilot's default
    with pytest.raises(ConfigError, match="wmm"):
        _mag(ns(mag_field="wmm", origin="10,10"))


# -- the real firmware: PX4's yaw estimate on each leg of heading-steps, calm and moderate -------
# The issue's target: the mean of PX4's yaw estimate minus the true heading within +-0.2 deg on
# every leg (docs/px4.md, "The magnetic field" and "The gyro PX4 integrates").


@pytest.fixture(scope="module", params=["calm", "moderate"])
def steps_run(request, tmp_path_factory):
    """heading-steps (0 -> +30 deg at 10 s -> -45 deg at 50 s, 100 s) with the sea of ``calm`` or
    ``moderate``, PX4 flying, the bridge's defaults (PX4's table field, the FIFO rounding), ULog
    off: about 10 s of wall time each."""
    path = px4_dir_or_skip()
    from hil.px4_source import run_px4
    from odrc.recorder import read_log
    from odrc.scenario import load_scenario

    sc = load_scenario("heading-steps").with_overrides({"wave": dict(load_scenario(request.param).sections["wave"])})
    result = run_px4(sc, firmware=path, out_dir=tmp_path_factory.mktemp(f"px4-{request.param}"), plots=False,
                     progress=False, ulog=False)
    log = read_log(result.log_path)
    err = np.degrees(np.angle(np.exp(1j * (log["px4_yaw"] - log["psi"]))))
    legs = {}
    for t0, t1 in ((0.0, 10.0), (10.0, 50.0), (50.0, 100.0 + 1e-6)):
        w = (log["t"] >= t0) & (log["t"] < t1) & np.isfinite(err)
        legs[(t0, round(t1))] = float(err[w].mean())
    print(f"\n{request.param}: mean px4_yaw - psi per leg (deg): {legs}")
    return result, legs


def test_px4_is_sent_its_own_table_field(steps_run):
    result, _ = steps_run
    b = result.metrics["bridge"]
    assert result.status == "completed", result.message
    assert b["mag_field_ned_gauss"] == pytest.approx(list(PX4_FIELD.ned_gauss))
    assert b["mag_field_source"].startswith("PX4 world-magnetic-model table")


def test_px4_yaw_estimate_within_0_2_deg_on_every_leg(steps_run):
    """The issue's target (measured: calm -0.01 / -0.15 / -0.02 deg, moderate +0.05 / -0.08 /
    -0.03; before the FIFO rounding the -45 deg leg was +0.28 to +0.49)."""
    result, legs = steps_run
    assert result.status == "completed", result.message
    assert all(abs(m) < 0.2 for m in legs.values()), legs


def test_the_fifo_rounding_makes_px4s_truncation_round():
    """What PX4's simulator_mavlink does with HIL_SENSOR's gyro and accelerometer (a C float to
    int16 conversion: toward zero, in units of its FIFO scale) applied to what the bridge sends:
    with the rounding, the nearest step; without, half a step short on average."""
    from pymavlink.dialects.v20 import common as mavlink2

    from hil import protocol as P
    from hil.sensors import SensorSample

    rng = np.random.default_rng(3)
    mav = mavlink2.MAVLink(None)
    for _ in range(200):
        gyro = tuple(rng.normal(0.0, 0.1, 3))
        accel = tuple(rng.normal(0.0, 5.0, 3))
        s = SensorSample(accel, gyro, (0.2, 0.0, 0.4), 1013.0, 0.0, 15.0, 0, None, None, None)
        for rounding in (True, False):
            msg = P.hil_sensor(mav, 1_000_000, s, px4_fifo_rounding=rounding)
            got = mav.decode(bytearray(msg.pack(mav)))
            for sent, true, scale in ((got.xgyro, gyro[0], P.PX4_GYRO_FIFO_SCALE), (got.zgyro, gyro[2], P.PX4_GYRO_FIFO_SCALE),
                                      (got.xacc, accel[0], P.PX4_ACCEL_FIFO_SCALE)):
                px4 = np.trunc(np.float32(sent) / np.float32(scale))
                if rounding:
                    assert px4 == np.round(true / scale), (sent, true)
                else:
                    assert px4 == np.trunc(true / scale)
