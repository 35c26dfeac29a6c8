"""Anomaly rules: each says why, with its figures."""

from pathlib import Path

import pytest

from codels.supervisor.mission.automaton import load
from codels.supervisor.mission.monitor import component_lost_reason, early_transition, rule_fired, transition_reason

FILE = Path(__file__).resolve().parents[4] / "deploy" / "missions" / "blackboard.toml"


@pytest.fixture(scope="module")
def mission():
    return load(FILE)


def test_a_controlled_variable_far_from_its_plan_fires_its_rule(mission):
    q = mission.quantities()
    assert rule_fired(mission, "PREPARE", {"speed_error_mps": 0.004}, q) is None
    reason = rule_fired(mission, "PREPARE", {"speed_error_mps": 0.04}, q)
    assert reason == "the approach speed is far from the plan's (speed_error_mps 4.00 cm/s > 1.50 cm/s)"
    assert rule_fired(mission, "WRITE", {"force_error_n": 4.5, "position_error_m": 0.001}, q).startswith(
        "the writing force is far from f*")
    assert rule_fired(mission, "MOVE", {"force_error_n": 4.5, "position_error_m": 0.001}, q) is None  # not watched there
    assert "far from its planned path" in rule_fired(mission, "MOVE", {"position_error_m": 0.05}, q)


def test_a_windowed_transition_before_its_window_is_an_anomaly(mission):
    contact = next(t for t in mission.transitions if t.source == "PREPARE" and t.target == "PRESS")
    q = {"window_start_s": 2.0, "window_end_s": 9.0}
    assert early_transition(contact, 2.5, q) is None
    assert early_transition(contact, 1.0, q).startswith("PREPARE -> PRESS [contact & speed_not_too_high] before its window")
    unwindowed = next(t for t in mission.transitions if t.source == "PRESS")
    assert early_transition(unwindowed, 0.0, q) is None


def test_a_premature_transition_gives_the_files_reason_and_its_figures(mission):
    too_fast = next(t for t in mission.transitions if t.source == "PREPARE" and "speed_too_high" in t.when)
    reason = transition_reason(mission, too_fast, {"normal_force_n": 1.2, "normal_speed_mps": 0.025}, mission.quantities())
    assert reason == ("contact at too high a speed (normal_force_n 1.20 N > 1.00 N, "
                      "normal_speed_mps 2.50 cm/s > 1.80 cm/s)")


def test_a_lost_port_names_the_component_behind_it():
    assert component_lost_reason("joint_state", 0.12) == "component lost: arm (joint_state stale for 0.12 s)"
    assert component_lost_reason("wrench", None) == "component lost: force (wrench never written)"
    assert component_lost_reason("joint_state", None, gone=True) == \
        "component lost: arm (its liveliness token is gone, joint_state with it)"
    assert component_lost_reason("odometry", -1.0).startswith("component lost: locomotion")
