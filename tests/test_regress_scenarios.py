"""The scenario library of the regression suite: each file says what the issue asks of it."""

from __future__ import annotations

import math

import pytest

from odrc.scenario_objects import build_sea
from odrc.cli import main
from odrc.scenario import load_scenario, shipped_scenarios

LIBRARY = ("paper", "calm", "moderate", "rough", "storm", "beam-current", "heading-steps", "shallow",
           "zigzag10", "zigzag20")
PHYSICAL = ("moderate", "rough", "storm", "beam-current", "heading-steps", "shallow")


def test_every_library_scenario_is_listed_with_a_one_line_description(capsys):
    listing = shipped_scenarios()
    for name in LIBRARY:
        assert name in listing, name
        desc = listing[name]
        assert desc and "\n" not in desc and len(desc) < 200, name
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert {line.split()[0] for line in out} >= set(LIBRARY)


@pytest.mark.parametrize("name", PHYSICAL)
def test_physical_scenarios_use_six_dof_and_strip_theory_waves(name):
    sc = load_scenario(name)
    assert sc.get("model", "kind") == "coefficients"
    assert sc.dof == 6
    assert sc.get("wave", "load") == "strip"
    assert sc.get("wave", "encounter") == "follow"
    assert sc.name == name


@pytest.mark.parametrize("name, hs, spectrum, min_components", [
    ("moderate", 2.0, "pm", 1), ("rough", 4.0, "pm", 10), ("storm", 6.0, "jonswap", 1)])
def test_sea_states(name, hs, spectrum, min_components):
    sc = load_scenario(name)
    assert sc.get("wave", "significant_height_m") == hs
    assert sc.get("wave", "spectrum") == spectrum
    assert sc.get("wave", "components") >= min_components
    assert build_sea(sc).n >= min_components  # none dropped as a negligible tail
    assert sc.get("current", "speed_m_s") == 0.0


def test_calm_has_no_waves_and_no_current():
    sc = load_scenario("calm")
    assert build_sea(sc).n == 0 and sc.get("current", "speed_m_s") == 0.0


def test_beam_current_flows_across_the_track():
    sc = load_scenario("beam-current")
    assert sc.get("current", "speed_m_s") == 0.5
    across = math.remainder(sc.get("current", "direction_deg") - sc.get("reference", "heading_deg"), 180.0)
    assert abs(abs(across) - 90.0) < 1e-9


def test_heading_steps_schedule():
    steps = load_scenario("heading-steps").get("reference", "steps")
    assert [h for _, h in steps] == [0.0, 30.0, -45.0]
    assert all(t1 < t2 for (t1, _), (t2, _) in zip(steps, steps[1:]))


def test_shallow_has_the_seabed_close_under_the_keel():
    p = load_scenario("shallow").sections["plant"]
    hull_radius_m = 0.6  # collision capsule, mjcf/auv.xml
    clearance = p["seabed_depth_m"] - p["start_depth_m"] - hull_radius_m
    assert 0.0 < clearance < 1.0
    assert load_scenario("shallow").get("wave", "load_depth_m") == p["start_depth_m"]


@pytest.mark.parametrize("name", ["zigzag10", "zigzag20"])
def test_zigzag_scenarios_run_their_manoeuvre_in_calm_water(name):
    sc = load_scenario(name)
    assert sc.get("run", "controller") == name
    assert build_sea(sc).n == 0
