"""Sweeps: grid parsing, the CSV and --resume, the local and Dask backends (same rows), figures."""

from __future__ import annotations

import csv
import math

import pytest

from odrc.cli import main
from odrc.errors import ConfigError
from odrc.scenario import load_scenario
from odrc.sweep import COLUMNS, Grid, RunSpec, parse_values, run_point, run_sweep
from odrc.sweep.grid import grid_from_options
from odrc.sweep.point import TIMING_COLUMNS, scenario_for
from odrc.sweep.results import ResultsFile, read_rows


# --- the grid -------------------------------------------------------------------------------

def test_parse_values():
    assert parse_values("--hs", "0:6:0.5") == tuple(0.5 * i for i in range(13))
    assert parse_values("--hs", "0:1:0.1")[3] == 0.3  # no 0.30000000000000004
    assert parse_values("--wave-dir", "0:330:30")[-1] == 330.0
    assert parse_values("--hs", "1,2.5,4") == (1.0, 2.5, 4.0)
    assert parse_values("--hs", "2") == (2.0,)
    assert parse_values("--hs", "0:1:0.4") == (0.0, 0.4, 0.8)  # stop is included only when on the grid


@pytest.mark.parametrize("text", ["0:6:-1", "0:6:0", "6:0:1", "0:6", "a:b:c", "1,,2", "", "nan", "0:6:1:2"])
def test_bad_values_name_the_option(text):
    with pytest.raises(ConfigError, match=r"^--hs = "):
        parse_values("--hs", text, 0.0, 20.0)


def test_out_of_range_values():
    with pytest.raises(ConfigError, match="--hs = '0:30:10': value 30 outside"):
        parse_values("--hs", "0:30:10", 0.0, 20.0)


def test_grid_defaults_from_the_scenario_and_order():
    sc = load_scenario("waves")
    g = grid_from_options(sc, controllers=["odrc", "lqr"], duration_s=10.0, hs="1:2:1", seeds=2)
    assert g.wave_dir_deg == (60.0,) and g.current_m_s == (0.3,) and g.current_dir_deg == (45.0,)
    specs = g.specs()
    assert len(specs) == len(g) == 8
    assert len({s.run_id for s in specs}) == 8
    # Seed outermost, controller innermost.
    assert [s.seed for s in specs] == [0] * 4 + [1] * 4
    assert [s.controller for s in specs[:2]] == ["odrc", "lqr"]
    assert specs[0].params()["run_id"] == specs[0].run_id


def test_grid_refuses_what_has_no_effect_or_is_unknown():
    with pytest.raises(ConfigError, match="--hs: scenario 'paper' has wave.gains"):
        grid_from_options(load_scenario("paper"), controllers=["lqr"], duration_s=10.0, hs="1:2:1")
    with pytest.raises(ConfigError, match="--hs: scenario 'calm' has wave.spectrum = none"):
        grid_from_options(load_scenario("calm"), controllers=["lqr"], duration_s=10.0, hs="1")
    with pytest.raises(ConfigError, match="--controllers: 'zigzag10'"):
        grid_from_options(load_scenario("moderate"), controllers=["zigzag10"], duration_s=10.0)
    with pytest.raises(ConfigError, match="--seeds = 0"):
        grid_from_options(load_scenario("moderate"), controllers=["lqr"], duration_s=10.0, seeds=0)


def test_point_overrides_are_relative_to_the_heading():
    base = load_scenario("heading-steps")  # reference steps survive the overrides
    spec = RunSpec("heading-steps", "lqr", 3.0, 200.0, 0.4, -90.0, 1, 5.0)
    sc = scenario_for(spec, base)
    assert sc.get("wave", "significant_height_m") == 3.0
    assert sc.get("wave", "direction_deg") == -160.0  # heading 0 + 200, wrapped
    assert sc.get("current", "speed_m_s") == 0.4 and sc.get("current", "direction_deg") == -90.0
    assert sc.get("reference", "steps") == base.get("reference", "steps")


@pytest.mark.parametrize("argv, field", [
    (["--hs", "0:6:-1"], "--hs"), (["--wave-dir", "x"], "--wave-dir"), (["--current", "5"], "--current"),
    (["--seeds", "0"], "--seeds"), (["--controllers", "odrc,bogus"], "--controllers"),
    (["--workers", "0"], "--workers"), (["--duration", "-1"], "--duration"),
    (["--scenario", "calm", "--hs", "1"], "--hs"), (["--backend", "local", "--address", "tcp://x:1"], "--address"),
    (["--retry-errors"], "--retry-errors"),
])
def test_cli_bad_grid_exits_2_with_one_line(argv, field, tmp_path, capsys):
    rc = main(["sweep", "--out", str(tmp_path / "s.csv"), "--quiet", *argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1 and err[0].startswith("odrc: error:") and field in err[0]
    assert not (tmp_path / "s.csv").exists()


# --- the CSV --------------------------------------------------------------------------------

def _row(run_id: str, status: str = "completed") -> dict:
    return {"run_id": run_id, "status": status, "rms_psi_e": 0.1 + 1e-17, "controller": "lqr"}


def test_results_file_resume_drops_cut_lines_and_duplicates(tmp_path):
    path = tmp_path / "s.csv"
    with ResultsFile(path) as f:
        for i in range(3):
            f.append(_row(f"r{i}"))
        f.append(_row("r3", "error"))
    with open(path, "a", encoding="utf-8") as fh:  # a duplicate and a line cut by a kill
        fh.write(",".join(["r1"] + ["completed" if c == "status" else "" for c in COLUMNS[1:]]) + "\n")
        fh.write("r4,moderate,lqr,1.0")
    with pytest.raises(ConfigError, match="--out = .*the file exists"):
        ResultsFile(path)
    f = ResultsFile(path, resume=True)
    assert f.finished == {"r0", "r1", "r2", "r3"} and f.dropped == 2
    f.close()
    f = ResultsFile(path, resume=True, retry_errors=True)
    assert f.finished == {"r0", "r1", "r2"}
    f.append(_row("r3"))
    f.close()
    rows = read_rows(path)
    assert [r["run_id"] for r in rows] == ["r0", "r1", "r2", "r3"]
    assert rows[0]["rms_psi_e"] == 0.1 + 1e-17  # repr round trip
    with open(path, newline="") as fh:
        assert next(csv.reader(fh)) == list(COLUMNS)


def test_resume_refuses_a_foreign_csv(tmp_path):
    path = tmp_path / "other.csv"
    path.write_text("a,b\n1,2\n")
    with pytest.raises(ConfigError, match="--resume: .* has columns a, b"):
        ResultsFile(path, resume=True)


# --- backends -------------------------------------------------------------------------------

# wave directions off the bow and stern axis: the beam-component load vanishes at 0 and 180 deg
SMALL = dict(controllers=["odrc", "lqr"], duration_s=5.0, hs="1:2:1", wave_dir="45:90:45", seeds=1)


def _comparable(rows):
    return {r["run_id"]: {k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in rows}


@pytest.fixture(scope="module")
def local_rows(tmp_path_factory):
    sc = load_scenario("moderate")
    path = tmp_path_factory.mktemp("local") / "s.csv"
    out = run_sweep(grid_from_options(sc, **SMALL), sc, path, workers=2, progress=False)
    assert out.status == "completed" and out.done == 8 and out.errors == 0
    return read_rows(path)


def test_local_rows_hold_every_metric(local_rows):
    assert len(local_rows) == 8 and len({r["run_id"] for r in local_rows}) == 8
    for r in local_rows:
        assert r["status"] == "completed" and r["sim_s"] == pytest.approx(5.0)
        assert math.isfinite(r["rms_psi_e"]) and r["rms_psi_e"] > 0
        assert r["rows"] == 126 and r["steps"] == 1250


def test_the_row_of_a_process_is_the_row_of_this_process(local_rows):
    sc = load_scenario("moderate")
    spec = Grid("moderate", 5.0, ("odrc",), (2.0,), (90.0,), (0.0,), (0.0,), (0,)).specs()[0]
    mine = run_point(spec, sc)
    theirs = next(r for r in local_rows if r["run_id"] == spec.run_id)
    for k in ("J", "rms_psi_e", "max_abs_psi_e", "rms_rudder", "rows", "status"):
        assert mine[k] == theirs[k], k


def test_a_failing_point_is_an_error_row_and_the_sweep_goes_on(tmp_path):
    sc = load_scenario("moderate")
    spec = RunSpec("moderate", "lqr", 25.0, 0.0, 0.0, 0.0, 0, 5.0)  # H1/3 beyond the schema's 20 m
    row = run_point(spec, sc)
    assert row["status"] == "error" and "significant_height_m" in row["message"]


def test_dask_backend_gives_the_same_rows(local_rows, tmp_path):
    """A real local Dask cluster (two worker processes) runs the same per-run function."""
    pytest.importorskip("distributed")
    sc = load_scenario("moderate")
    path = tmp_path / "dask.csv"
    out = run_sweep(grid_from_options(sc, **SMALL), sc, path, backend="dask", workers=2, progress=False)
    assert out.status == "completed" and out.backend == "dask" and out.done == 8
    assert _comparable(read_rows(path)) == _comparable(local_rows)


def test_dask_bad_address_is_a_config_error(tmp_path):
    pytest.importorskip("distributed")
    from odrc.sweep.cluster import DaskBackend

    with pytest.raises(ConfigError, match="--address = 'tcp://127.0.0.1:9'"):
        with DaskBackend(1, "tcp://127.0.0.1:9", timeout_s=2):
            pass


def test_figures(local_rows, tmp_path):
    from odrc.sweep import plots

    paths = plots.sweep_figures(local_rows, tmp_path, "s")
    assert [p.name for p in paths] == ["s_heatmaps.png", "s_odrc-minus-lqr.png"]
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000
    table = plots.summary_by_hs(local_rows, "odrc", "lqr")
    assert "odrc-lqr" in table and len(table.splitlines()) == 4


def test_controller_columns_follow_the_given_order_not_the_finishing_order():
    """Rows arrive as runs finish; the table's and the heat maps' controller order is the one
    asked for (``--controllers``), the others after it in order of appearance."""
    from odrc.sweep.plots import axes_of, summary_by_hs

    rows = [{"controller": c, "hs_m": 1.0, "wave_dir_deg": 0.0, "current_m_s": 0.0, "current_dir_deg": 0.0,
             "seed": 0, "rms_psi_e": 0.01, "rms_rudder": 0.02, "status": "completed"} for c in ("pid", "lqr", "odrc")]
    assert axes_of(rows)[2] == ["pid", "lqr", "odrc"]
    assert axes_of(rows, ("odrc", "lqr"))[2] == ["odrc", "lqr", "pid"]
    head = summary_by_hs(rows, "odrc", "lqr", controllers=("odrc", "lqr", "pid")).splitlines()[1].split()
    assert [w for w in head if w in ("odrc", "lqr", "pid")] == ["odrc", "lqr", "pid"]


def test_paired_difference_is_per_point():
    from odrc.sweep.plots import paired_differences

    rows = [{"controller": c, "hs_m": 1.0, "wave_dir_deg": 0.0, "current_m_s": 0.0, "current_dir_deg": 0.0,
             "seed": s, "rms_psi_e": v} for c, s, v in
            [("odrc", 0, 1.0), ("lqr", 0, 3.0), ("odrc", 1, 2.0), ("lqr", 1, 2.5), ("odrc", 2, 9.0)]]
    d = paired_differences(rows, "rms_psi_e", "odrc", "lqr")
    assert sorted(d.values()) == [-2.0, -0.5]  # seed 2 has no partner


def test_cli_sweep_writes_csv_and_figures(tmp_path, capsys):
    out = tmp_path / "cli.csv"
    argv = ["sweep", "--hs", "1", "--wave-dir", "0,180", "--controllers", "lqr,pid", "--duration", "3",
            "--workers", "1", "--out", str(out), "--quiet"]
    assert main(argv) == 0
    assert len(read_rows(out)) == 4
    assert (tmp_path / "cli_heatmaps.png").exists()
    assert main(argv) == 2  # the file exists: --resume or --overwrite
    assert "--resume" in capsys.readouterr().err
    assert main(argv + ["--resume"]) == 0  # nothing left to run
    assert len(read_rows(out)) == 4
