"""Receding-horizon ODRC (``odrc-rh``, ``odrc-rh-oracle``) on the MuJoCo plant.

Every closed-loop check runs the real plant through :func:`odrc.runner.run_scenario`, the k = 1
law (``odrc-linear[-oracle]``) beside it with the same seed.  No timing is asserted here (the
cost is printed by ``bench/replan_speed.py``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from odrc.approx import exosystem_trajectory
from odrc.controllers import make_controller
from odrc.controllers.registry import REGISTRY, names
from odrc.errors import ConfigError
from odrc.recorder import read_log
from odrc.runner import run_scenario
from odrc.scenario import load_scenario
from odrc.scenario_objects import build_design, build_sea, initial_wave_state

SEED = 1
DURATION_S = 60.0


def _run(tmp_path, scenario: str, controller: str, duration_s: float = DURATION_S, **options):
    res = run_scenario(load_scenario(scenario), controller=controller, seed=SEED, duration_s=duration_s,
                       out_dir=tmp_path / f"{scenario}-{controller}", plots=False, progress=False,
                       controller_options=options or None)
    assert res.status == "completed", res.message
    return res


@pytest.fixture(scope="module")
def paper_runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("paper")
    return {c: _run(tmp, "paper", c) for c in ("odrc-linear-oracle", "odrc-rh-oracle", "odrc-linear", "odrc-rh")}


@pytest.mark.parametrize("mode, required", [("oracle", 0.15), ("observer", 0.10)])
def test_paper_index_falls_against_the_k1_law(paper_runs, mode, required):
    """On the paper's case the convergent replans lower the run's index J by the margins the
    issue asks for (measured: 30-32 % over 100 s, docs/controllers.md)."""
    suffix = "-oracle" if mode == "oracle" else ""
    J1 = paper_runs[f"odrc-linear{suffix}"].metrics["J"]
    Jrh = paper_runs[f"odrc-rh{suffix}"].metrics["J"]
    print(f"\npaper {mode}: J k=1 {J1:.4f}, receding horizon {Jrh:.4f} ({100 * (Jrh / J1 - 1):+.1f} %)")
    assert Jrh <= (1.0 - required) * J1


def test_paper_gain_is_rudder_effort(paper_runs):
    """Where the paper's gain goes: the R u^2 part of (16) falls by more than the state part
    grows (the plan stops fighting the wave with the rudder where the nonlinear hull does it)."""
    parts = {}
    for c in ("odrc-linear-oracle", "odrc-rh-oracle"):
        log = read_log(paper_runs[c].log_path)
        t = log["t"]
        T = t[-1] - t[0]
        state = sum(np.trapezoid(log[k] ** 2, t) for k in ("v", "r", "psi_e", "psi_i")) / T
        parts[c] = (state, 5.0 * np.trapezoid(log["rudder"] ** 2, t) / T)
    (s1, u1), (s2, u2) = parts["odrc-linear-oracle"], parts["odrc-rh-oracle"]
    assert u2 < 0.5 * u1 and (u1 - u2) > 2.0 * (s2 - s1)


def test_replan_statistics_reach_metrics_json(paper_runs):
    m = paper_runs["odrc-rh-oracle"].metrics
    # 60 s replanned at the first 0.04 s step at or after 0.5 s: every 0.52 s, and at t = 0
    assert m["controller_replans"] == math.floor(DURATION_S / 0.52 + 1e-9) + 1
    assert m["controller_safeguard_events"] == 0
    assert 0.0 < m["controller_wall_s_mean"] < 1.0
    # the whole of the controller's statistics, not only the three keys of the paper's option
    assert m["controller_fallbacks"] == 0 and 1.0 <= m["controller_iterations_mean"] <= 8.0
    assert m["controller_wall_s_mean"] <= m["controller_wall_s_p99"] <= m["controller_wall_s_max"]
    assert m["controller_plan_cost_mean"] <= m["controller_plan_cost_start_mean"]
    # the k = 1 law has no replans, so its metrics (and the regress baselines of odrc) carry no such keys
    assert not any(k.startswith("controller_") for k in paper_runs["odrc-linear-oracle"].metrics)


def test_default_odrc_is_still_the_k1_law(tmp_path):
    """``odrc`` and ``odrc-linear`` are the same law: identical logs for the same seed."""
    a = read_log(_run(tmp_path, "paper", "odrc", 10.0).log_path)
    b = read_log(_run(tmp_path, "paper", "odrc-linear", 10.0).log_path)
    np.testing.assert_array_equal(a["rudder_cmd"], b["rudder_cmd"])
    c = read_log(_run(tmp_path, "paper", "odrc-rh", 10.0).log_path)
    assert np.max(np.abs(c["rudder_cmd"] - b["rudder_cmd"])) > 1e-3


def test_odrc_rh_is_odrc_with_newton_compensation(tmp_path):
    """Same law through either name: ``odrc-linear`` with compensation="newton" is ``odrc-rh``."""
    a = read_log(_run(tmp_path, "paper", "odrc-rh-oracle", 8.0).log_path)
    b = read_log(_run(tmp_path, "paper", "odrc-linear-oracle", 8.0, compensation="newton").log_path)
    np.testing.assert_array_equal(a["rudder_cmd"], b["rudder_cmd"])


@pytest.fixture(scope="module")
def paper_design():
    sc = load_scenario("paper")
    sea = build_sea(sc)
    return build_design(sc, sea=sea), sc.x0, initial_wave_state(sc, sea)


class _Meas:
    def __init__(self, t, psi, v=0.0, r=0.0):
        self.t, self.psi, self.v, self.r, self.u, self.rudder = t, psi, v, r, 2.0, 0.0


def test_rudder_limit_is_inside_the_optimisation(paper_design):
    """With a 10 deg limit the plan itself keeps |u| within the limit (to the penalty's margin),
    where the k = 1 law's planned rudder goes far beyond it; the clip is not what holds it.
    (A cold start this deep in saturation needs about 12 laws, hence max_iterations.)"""
    d, x0, w0 = paper_design
    limit = math.radians(10.0)
    ctrl = make_controller("odrc-rh-oracle", d, dt=0.04, reference=0.3, wave_state=lambda: w0,
                           rudder_limit_rad=limit, max_iterations=30)
    ctrl.update(0.0, _Meas(0.0, 0.0))
    plan = ctrl.last_plan
    assert plan is not None and plan.converged and plan.C[-1] < plan.C[0]
    Kw_w = plan.w @ d.Kw[0]
    u_k1 = -(plan.x[0] @ d.K[0]) - Kw_w
    u_plan = -(plan.x[-1] @ d.K[0]) - Kw_w - plan.nu[-1]
    assert np.max(np.abs(u_k1)) > 1.5 * limit
    assert np.max(np.abs(u_plan)) < 1.01 * limit


def test_warm_start_is_the_previous_plan_shifted(paper_design):
    """The second replan starts from the first plan shifted by the time between them; when the
    plant does what the plan predicted, that start is already near the new optimum."""
    d, x0, w0 = paper_design
    clock = [0.0]
    wt = np.linspace(0.0, 20.0, 201)
    w_true = exosystem_trajectory(d.F, w0, wt)          # the oracle's w(t) of (12)
    ctrl = make_controller("odrc-rh-oracle", d, dt=0.04, reference=0.3, rudder_limit_rad=math.radians(89.0),
                           wave_state=lambda: np.array([np.interp(clock[0], wt, col) for col in w_true.T]))
    ctrl.update(0.0, _Meas(0.0, 0.0))
    first = ctrl.last_plan
    grid = first.t
    warm = ctrl._warm_start(0.52, grid)
    inside = grid + 0.52 <= grid[-1]
    np.testing.assert_allclose(warm[inside], np.interp(grid[inside] + 0.52, grid, first.nu[-1]), rtol=0, atol=1e-15)
    assert np.all(warm[~inside] == 0.0)
    # replay the plan's own prediction up to the next replan at 0.52 s
    X = first.x[-1]
    for k in range(1, 14):
        t = 0.04 * k
        clock[0] = t
        v, r, e = (float(np.interp(t, grid, X[:, i])) for i in range(3))
        ctrl.update(t, _Meas(t, 0.3 - e, v, r))
    second = ctrl.last_plan
    assert ctrl.plan_stats.replans == 2 and second is not first
    cold_gain = (first.C[0] - first.C[-1]) / abs(first.C[-1])
    warm_gain = (second.C[0] - second.C[-1]) / abs(second.C[-1])
    print(f"\nrelative cost decrease in the replan: cold start {cold_gain:.3g}, warm start {warm_gain:.3g}")
    assert cold_gain > 0.2 and warm_gain < 0.01 * cold_gain


def test_replan_metrics_cover_iterations_cost_wall_and_fallbacks(paper_design):
    d, x0, w0 = paper_design
    ctrl = make_controller("odrc-rh-oracle", d, dt=0.04, reference=0.3, wave_state=lambda: w0)
    for k in range(30):
        ctrl.update(0.04 * k, _Meas(0.04 * k, 0.0))
    m = ctrl.metrics()
    for key in ("replans", "safeguard_events", "wall_s_mean", "wall_s_p99", "wall_s_max", "fallbacks",
                "iterations_mean", "plan_cost_start_mean", "plan_cost_mean", "not_converged"):
        assert f"controller_{key}" in m, key
    assert m["controller_replans"] == 3 and m["controller_fallbacks"] == 0
    assert m["controller_plan_cost_mean"] < m["controller_plan_cost_start_mean"]
    assert m["controller_iterations_mean"] >= 1.0
    assert make_controller("odrc-linear", d, dt=0.04).metrics() == {}


def test_fallback_keeps_the_k1_law_when_the_model_escapes(paper_design):
    """The printed squares reading has a finite escape (docs/paper.md): from a state past it
    the model's closed loop diverges whatever g, and the replan falls back to g = 0."""
    d, x0, w0 = paper_design
    sq = d.__class__(**{**d.__dict__, "model": d.model.with_reading("squares")})
    ctrl = make_controller("odrc-rh", sq, dt=0.04, reference=0.0)
    u = ctrl.update(0.0, _Meas(0.0, 0.0, v=-3.0, r=0.5))
    lin = make_controller("odrc-linear", sq, dt=0.04, reference=0.0).update(0.0, _Meas(0.0, 0.0, v=-3.0, r=0.5))
    assert ctrl.plan_stats.fallbacks == 1 and ctrl.plan_stats.safeguard_events == 1 and ctrl.last_plan is None
    assert u == lin


def test_registry_entries():
    assert {"odrc-linear", "odrc-linear-oracle", "odrc-rh", "odrc-rh-oracle"} <= set(names(in_process=True))
    assert REGISTRY["odrc-linear-oracle"].needs_wave_state and REGISTRY["odrc-rh-oracle"].needs_wave_state
    assert not REGISTRY["odrc-linear"].needs_wave_state and not REGISTRY["odrc-rh"].needs_wave_state
    assert "rudder_penalty" in REGISTRY["odrc-rh"].options


@pytest.mark.parametrize("options, field", [
    (dict(rudder_penalty=0.0), "odrc.rudder_penalty"),
    (dict(horizon_s=0.5), "odrc.horizon_s"),
    (dict(replan_s=-1.0), "odrc.replan_s"),
    (dict(max_iterations=0), "odrc.max_iterations"),
    (dict(compensation="paper"), "odrc.compensation"),
])
def test_bad_options_are_one_line_config_errors(paper_design, options, field):
    d, _, _ = paper_design
    with pytest.raises(ConfigError) as info:
        make_controller("odrc-rh", d, dt=0.04, **options)
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith(field) and "expected" in msg, msg
