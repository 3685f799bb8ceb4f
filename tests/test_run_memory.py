"""Runs kept in memory, the steppable run and the clipped-command count: real MuJoCo, real files.

A run in memory (``out_dir=None``) must be the run with files minus the files: the same rows
to the bit (the CSV's repr(float) reads back to the values themselves), the same metrics.
"""

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

from odrc.metrics import METRIC_COLUMNS, index_integrand, tracking_metrics
from odrc.recorder import LOG_COLUMNS, RunRecorder, read_log
from odrc.run_loop import Cadence, Run, run_loop
from odrc.runner import ControllerSource, prepare_run
from odrc.scenario import load_scenario

#: Metrics that are the wall clock's, not the run's.
WALL = ("wall_s", "rtf")


def _same_metrics(a: dict, b: dict) -> None:
    assert set(a) == set(b)
    for k in a:
        if k not in WALL:
            assert a[k] == b[k], k                                      # ==, not approx


def _run(setup, source, out_dir, **kw):
    return run_loop(setup, source, out_dir=out_dir, title="t", labels={"scenario": "waves", "controller": "lqr"},
                    plots=False, progress=False, **kw)


def test_a_run_in_memory_is_the_run_with_files_minus_the_files(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)                # a stray file would land here
    sc = load_scenario("waves")
    on_disk = _run(prepare_run(sc, seed=3, duration_s=4.0), ControllerSource("lqr"), tmp_path / "files")
    in_memory = _run(prepare_run(sc, seed=3, duration_s=4.0), ControllerSource("lqr"), None)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["files"]
    assert in_memory.out_dir is None and in_memory.log_path is None and in_memory.status == "completed"
    log = read_log(on_disk.log_path)
    assert list(in_memory.columns) == list(log) == [*LOG_COLUMNS, "psi_i_ctrl"]
    for c, values in log.items():
        assert in_memory.columns[c].dtype == np.float64
        np.testing.assert_array_equal(in_memory.columns[c], values, err_msg=c)   # to the bit
    _same_metrics(in_memory.metrics, on_disk.metrics)
    _same_metrics(json.loads((tmp_path / "files" / "metrics.json").read_text()), in_memory.metrics)
    assert on_disk.columns is None


def test_the_recorder_in_memory_computes_the_metrics_of_the_values_recorded(tmp_path):
    from conftest import random_log_rows

    n = 3001                                           # more rows than the first allocation
    t, cols, psi_ref, psi_i, rudder_cmd, Q, R = random_log_rows(n)
    recs = [RunRecorder(out, Q=Q, R=R, rudder_limit_rad=0.6, physics_dt_s=0.004, extra_columns=("k",))
            for out in (None, tmp_path)]
    assert recs[0].in_memory and recs[0].log_path is None and not recs[1].in_memory
    for i in range(n):
        meas = SimpleNamespace(t=float(t[i]), **{k: float(v[i]) for k, v in cols.items()})
        for rec in recs:
            rec.record(meas, psi_ref=float(psi_ref[i]), psi_i=float(psi_i[i]), rudder_cmd=float(rudder_cmd[i]),
                       extra={"k": i})
    mem, disk = recs
    assert mem.rows == disk.rows == n
    a, b = mem.columns_as_arrays(), disk.columns_as_arrays()
    assert list(a) == list(b)
    for c in a:
        np.testing.assert_array_equal(a[c], b[c], err_msg=c)
    with pytest.raises(ValueError, match="no column bogus"):
        mem.columns_as_arrays(["t", "bogus"])
    m_mem, m_disk = mem.close(plots=False), disk.close(plots=False)
    assert m_mem == m_disk
    direct = tracking_metrics(a, Q, R, 0.6)
    for k, v in direct.items():
        assert (math.isnan(v) and m_mem[k] is None) or m_mem[k] == v, k     # NaN is None, as in metrics.json
    assert sorted(p.name for p in tmp_path.iterdir()) == ["log.csv", "metrics.json"]   # memory wrote nothing


def test_the_index_integrand_is_the_one_J_averages():
    rng = np.random.default_rng(7)
    log = {c: rng.standard_normal(50) for c in METRIC_COLUMNS}
    log["t"] = np.arange(50) * 0.1
    Q, R = np.diag([1.0, 2.0, 3.0, 0.5]) + 0.1, 5.0
    f = index_integrand(log["v"], log["r"], log["psi_e"], log["psi_i"], log["rudder"], Q, R)
    x = np.column_stack([log["v"], log["r"], log["psi_e"], log["psi_i"]])
    np.testing.assert_allclose(f, np.sum((x @ Q) * x, axis=1) + R * log["rudder"] ** 2, rtol=1e-14)
    T = log["t"][-1] - log["t"][0]
    assert tracking_metrics(log, Q, R, 1.0)["J"] == pytest.approx(np.trapezoid(f, log["t"]) / T, rel=1e-15)
    one = index_integrand(0.1, -0.2, 0.3, 0.4, 0.05, Q, R)                  # floats: one value
    assert one.shape == (1,)


class _Rudder:
    """A rudder source of its own: a command per exchange from a list, cycled (rad)."""

    extra_columns = ()
    swallowed = ()

    def __init__(self, commands):
        self.commands = commands

    def prepare(self, plant, setup):
        self.reference = setup.reference
        return Cadence(setup.control_dt_s, int(round(setup.control_dt_s / setup.plant.physics_dt_s)))

    def start(self, out_dir, stop):
        return None

    def exchange(self, meas, k, last):
        return self.commands[k % len(self.commands)]

    def row(self, meas):
        return self.reference(meas.t), {}

    def metrics(self, wall_s):
        return {}

    def finish(self, status, message):
        pass


def test_commands_beyond_the_rudder_limit_are_counted(tmp_path):
    setup = prepare_run(load_scenario("calm"), duration_s=2.0)               # 50 exchanges + the last
    lim = setup.plant.rudder_limit_rad
    # per 5 exchanges: inside, at the limit (not clipped), beyond, beyond negative, just beyond
    commands = [0.5 * lim, lim, 2.0 * lim, -1.5 * lim, math.nextafter(lim, math.inf)]
    res = _run(setup, _Rudder(commands), tmp_path)
    assert res.metrics["rudder_clipped_steps"] == 30                        # 3 of 5, 50 exchanges
    assert json.loads((tmp_path / "metrics.json").read_text())["rudder_clipped_steps"] == 30
    # the last exchange only reports: a command beyond the limit there is not counted
    res = _run(prepare_run(load_scenario("calm"), duration_s=0.04), _Rudder([0.0, 5.0]), None)
    assert res.metrics["rudder_clipped_steps"] == 0 and res.metrics["rows"] == 2
    # and every run has the count, 0 for a controller that clips its own command
    res = _run(prepare_run(load_scenario("calm"), duration_s=1.0), ControllerSource("lqr"), None)
    assert res.metrics["rudder_clipped_steps"] == 0


def test_a_steppable_run_is_the_run_of_the_loop():
    sc = load_scenario("heading-steps")
    pushed = _run(prepare_run(sc, seed=1, duration_s=3.0), ControllerSource("odrc"), None)
    run = Run(prepare_run(sc, seed=1, duration_s=3.0), ControllerSource("odrc"), out_dir=None, title="t",
              labels={"scenario": "waves", "controller": "lqr"}, plots=False, progress=False)
    with pytest.raises(RuntimeError, match="never opened"):
        run.close()
    with run:
        assert run.state == "open" and run.start() and run.k == 0 and run.n == 75
        assert run.measurement.t == 0.0
        steps = 0
        while run.exchange():
            steps += 1
            assert run.measurement.t == pytest.approx(0.04 * run.k, abs=1e-9)   # the next exchange's state
        assert steps == 75 and run.ended and not run.exchange()
    pulled = run.result
    assert run.close() is pulled                                           # closing twice: the same result
    for c in pushed.columns:
        np.testing.assert_array_equal(pulled.columns[c], pushed.columns[c], err_msg=c)
    _same_metrics(pulled.metrics, pushed.metrics)


def test_a_run_closed_before_its_end_is_interrupted_and_a_blow_up_diverges():
    setup = prepare_run(load_scenario("calm"), duration_s=2.0)
    with Run(setup, ControllerSource("lqr"), out_dir=None, title="t", labels={}, signals=False) as run:
        run.start()
        for _ in range(10):
            run.exchange()
    assert run.result.status == "interrupted" and "before the end" in run.result.message
    assert run.result.metrics["rows"] == 10 and run.result.metrics["sim_s"] == pytest.approx(0.4)
    # a NaN command: the plant refuses it, the run ends diverged with every row kept
    res = _run(prepare_run(load_scenario("calm"), duration_s=2.0), _Rudder([0.0] * 7 + [math.nan]), None)
    assert res.status == "diverged" and "rudder_cmd_rad = nan" in res.message
    assert res.metrics["rows"] == 8 and res.columns["t"].size == 8


def test_without_signal_handlers_ctrl_c_ends_the_run_and_propagates():
    class CtrlC(_Rudder):
        def exchange(self, meas, k, last):
            if k == 3:
                raise KeyboardInterrupt
            return 0.0

    setup = prepare_run(load_scenario("calm"), duration_s=1.0)
    run = Run(setup, CtrlC([0.0]), out_dir=None, title="t", labels={}, signals=False)
    with pytest.raises(KeyboardInterrupt):
        with run:
            run.start()
            while run.exchange():
                pass
    assert run.result.status == "interrupted" and run.result.metrics["rows"] == 3
    # the loop's own run (signals handled) swallows it, as before
    res = _run(prepare_run(load_scenario("calm"), duration_s=1.0), CtrlC([0.0]), None)
    assert res.status == "interrupted" and res.message == "stopped by Ctrl-C"
